"""Absolute stability of a nonreciprocal three-port (paper 000, Theorem 1, corrected).

Symmetrization condition (15): ``Z13 Z21 Z32 - Z12 Z23 Z31 = 0``. Under it the complex symmetric

``Z_eq = [[Z11, p12, p13], [p12, Z22, p23], [p13, p23, Z33]]``

with ``p12^2 = Z12 Z21``, ``p23^2 = Z23 Z32``, ``p13^2 = Z13 Z31`` has the principal minors of
``Z`` -- hence ``det(Z_eq + T) = det(Z + T)`` for every diagonal termination ``T`` -- exactly
when ``p12 p23 p13`` equals the cycle product ``Z12 Z23 Z31`` (ERRATA: only four of the eight
sign choices of (18) are valid; a diagonal similarity keeps the cycle product). The branches are
``p12 = sqrt(Z12 Z21)``, ``p23 = sqrt(Z23 Z32)`` and ``p13 = Z12 Z23 Z31 / (p12 p23)``, computed
as the root ``+-sqrt(Z13 Z31)`` whose product ``p12 p23 p13`` is nearer the cycle product.
Zero couplings: a zero product is a zero entry; when ``p12`` or ``p23`` is zero the cycle product
vanishes by (15) (``Z12 = 0`` or ``Z21 = 0`` zeroes one cycle, (15) the other), the determinant
term ``2 p12 p23 p13`` is zero for either sign, and the principal root of ``Z13 Z31`` is taken.

The network is absolutely stable iff ``Z_eq`` is passive (Youla, reciprocal networks): no
right-half-plane poles, imaginary-axis poles (0 and infinity included) simple with a Hermitian
positive semidefinite symmetrized residue, and ``Re Z_eq(j omega)`` (real symmetric) positive
semidefinite for all ``omega`` -- by eigenvalues, which covers every principal minor (the weak
form of (16a)-(16e) needs all of them, not only the leading ones). The same holds, with the same
formulas, for admittance and hybrid matrices (Remark 1; (23d)-(23e) read ``Re(H12 H21)``, not
``Re(H12 Z21)``).

:func:`three_port_printed` evaluates the printed (16a)-(16e) (principal square roots, leading
minors, no pole conditions) so that their failure on ERRATA's counterexample can be shown.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from analysis.criteria.frequency_sweep import (
    SYM_RTOL,
    run_sweep,
    tolerance,
)
from analysis.criteria.llewellyn import coupling_term
from analysis.criteria.outcome import assemble, check_poles, not_applicable
from analysis.criteria.poles import RTOL_RESIDUE, AxisPole, check_psd, setup, symmetrized_residue
from analysis.network import NPort
from analysis.results import CriterionResult

__all__ = ["symmetrization_residual", "symmetric_equivalent", "three_port", "three_port_printed"]

_LABELS = {"rhp": "RHP pole", "order": "pole order", "residue": "residue"}


def _cycles(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two cycle products ``Z12 Z23 Z31`` and ``Z13 Z32 Z21``."""
    return z[..., 0, 1] * z[..., 1, 2] * z[..., 2, 0], z[..., 0, 2] * z[..., 2, 1] * z[..., 1, 0]


def symmetrization_residual(values: np.ndarray) -> np.ndarray:
    """Relative residual of (15), ``|Z13 Z21 Z32 - Z12 Z23 Z31| / (|Z12 Z23 Z31| + |Z13 Z21 Z32|)``.

    Cycle products below ``1e-12 ||Z||_F^3`` count as zero. ``values`` is ``(..., 3, 3)``.
    """
    with np.errstate(over="ignore"):  # |Z| beyond 1e102 at a far grid point: inf, as the products
        c1, c2 = _cycles(values)
        floor = 1e-12 * np.linalg.norm(values, axis=(-2, -1)) ** 3
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.abs(c2 - c1) / np.maximum(np.abs(c1) + np.abs(c2), floor)


def symmetric_equivalent(values: np.ndarray) -> np.ndarray:
    """``Z_eq`` of stacked 3x3 matrices meeting (15) (see the module docstring for the branches)."""
    z = np.asarray(values, dtype=complex)
    p12 = np.sqrt(z[..., 0, 1] * z[..., 1, 0])
    p23 = np.sqrt(z[..., 1, 2] * z[..., 2, 1])
    r13 = np.sqrt(z[..., 0, 2] * z[..., 2, 0])
    c1, c2 = _cycles(z)
    cyc = 0.5 * (c1 + c2)
    p13 = np.where((np.conj(cyc) * p12 * p23 * r13).real < 0, -r13, r13)
    out = z.copy()
    out[..., 0, 1] = out[..., 1, 0] = p12
    out[..., 1, 2] = out[..., 2, 1] = p23
    out[..., 0, 2] = out[..., 2, 0] = p13
    return out


def _minor_label(r: np.ndarray, tol: float) -> str:
    """Name of the first principal minor of the real symmetric ``r`` that is negative (paper's numbering).

    A minor of order ``k`` counts as negative below ``-tol * ||r||^(k-1)``.
    """
    scale = max(float(np.linalg.norm(r)), np.finfo(float).tiny)
    for i, lab in enumerate(("(16a)", "(16b)", "(16c)")):
        if r[i, i] < -tol:
            return lab
    for (i, j), lab in (
        ((0, 1), "(16d)"),
        ((0, 2), "(16d) for ports 1, 3"),
        ((1, 2), "(16d) for ports 2, 3"),
    ):
        if r[i, i] * r[j, j] - r[i, j] ** 2 < -tol * scale:
            return lab
    if np.linalg.det(r) < -tol * scale**2:
        return "(16e)"
    return "(19)"


def _residue_test(pole: AxisPole) -> tuple[bool, float, float, str]:
    ks, why = symmetrized_residue(pole, (1, 1, 1))
    if ks is None:
        return False, -np.inf, np.inf, why
    ok, lam, herm = check_psd(ks, pole.allowance)
    if ok:
        return True, lam, herm, ""
    what = "not Hermitian" if herm > RTOL_RESIDUE else "not positive semidefinite"
    return False, lam, herm, f"the residue of Z_eq at {pole.label} is {what} (smallest eigenvalue {lam:.6g})"


def _applicability(
    name: str, net: NPort, w: np.ndarray, ev: Callable[[np.ndarray], np.ndarray]
) -> CriterionResult | None:
    if tuple(net.ports) != (1, 1, 1):
        return not_applicable(name, f"Theorem 1 needs three scalar ports, not {list(net.ports)}.")
    res = symmetrization_residual(ev(w))
    res = np.where(np.isfinite(res), res, 0.0)
    k = int(np.argmax(res))
    if res[k] > SYM_RTOL:
        return not_applicable(
            name,
            f"symmetrization condition (15) fails: relative residual {res[k]:.3g} "
            f"at omega = {w[k]:.6g} rad/s.",
            failed="(15)",
            omega=float(w[k]),
            extra={"symmetrization_residual": float(res[k])},
        )
    return None


def three_port(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Absolute stability of a three-port by the corrected Theorem 1 of paper 000.

    Parameters
    ----------
    net
        Three scalar ports, impedance, admittance or hybrid form (scattering is converted).
    grid
        Sweep frequencies (rad/s); default: designed around the poles and zeros.

    Returns
    -------
    CriterionResult
        ``verdict`` ``"stable"`` / ``"marginal"`` / ``"unstable"``, or ``"not_applicable"`` when
        (15) fails (``failed="(15)"``, with the largest residual and where). ``failed`` names the
        principal minor of ``Re Z_eq`` that is negative (``"(16a)"`` ... ``"(16e)"``) or the pole
        condition; ``margin`` is ``min_omega lambda_min(Re Z_eq(j omega))``.
    """
    st = setup(net, grid)
    net, exact, ev, w = st.net, st.exact, st.ev, st.grid
    na = _applicability("three_port", net, w, ev)
    if na is not None:
        return na

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = ev(om)
        zr = symmetric_equivalent(z).real
        tol = tolerance(np.linalg.norm(zr, axis=(-2, -1)), np.linalg.norm(z, axis=(-2, -1)), st.noise_at(om))
        return np.linalg.eigvalsh(zr)[..., 0], tol

    notes: list[str] = []
    poles = check_poles(exact, _residue_test) if exact is not None else None
    if poles is None:
        notes.append("No pole information: only Re Z_eq was checked, on the available frequencies.")
    sweep = run_sweep(value, w, refine=st.refine)
    label = "(19)"
    if sweep.status == "fails":
        z = ev(np.array([sweep.omega]))[0]
        zr = symmetric_equivalent(z).real
        label = _minor_label(
            zr, float(tolerance(np.linalg.norm(zr), np.linalg.norm(z), st.noise_at(sweep.omega)))
        )
    return assemble("three_port", "stability", _LABELS, poles, sweep, label, notes, {"min_eig": sweep.margin})


def _printed_conditions(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The printed (16a)-(16e) at stacked ``z`` (``(..., 3, 3)``).

    Returns the conditions, a minor of order ``k`` divided by ``T^(k-1)`` (units of ``Z``), and
    ``T``, the norm of the real matrix ``[[r11, Re sqrt(Z12 Z21), ...], ...]`` they are the
    leading minors of.
    """
    r = z.real
    q12, q13, q23 = z[..., 0, 1] * z[..., 1, 0], z[..., 0, 2] * z[..., 2, 0], z[..., 1, 2] * z[..., 2, 1]

    r11, r22, r33 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    d = r11 * r22 - coupling_term(q12)
    e = (
        r11 * r22 * r33
        - r11 * coupling_term(q23)
        - r22 * coupling_term(q13)
        - r33 * coupling_term(q12)
        + 2.0 * np.sqrt(q12).real * np.sqrt(q13).real * np.sqrt(q23).real
    )
    t = np.sqrt(
        r11**2 + r22**2 + r33**2 + 2.0 * (coupling_term(q12) + coupling_term(q13) + coupling_term(q23))
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        d_n, e_n = np.where(t > 0, d / t, 0.0), np.where(t > 0, e / t**2, 0.0)
    return np.stack([r11, r22, r33, d_n, e_n], axis=-1), t


_PRINTED = ("(16a)", "(16b)", "(16c)", "(16d)", "(16e)")


def three_port_printed(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Theorem 1 of paper 000 exactly as printed: (15), then (16a)-(16e) with principal square roots.

    Kept to exhibit the erratum: on the static three-port with diagonal 1.2 and couplings -1 it
    answers "stable" while the network is not absolutely stable. There are no pole conditions.

    Parameters
    ----------
    net
        Three scalar ports.
    grid
        Sweep frequencies (rad/s).

    Returns
    -------
    CriterionResult
        ``failed`` is the first of ``"(16a)"`` ... ``"(16e)"`` that fails; ``margin`` the smallest
        condition value, a minor of order ``k`` divided by ``T^(k-1)`` (units of ``Z``, see
        :func:`_printed_conditions`); ``extra["conditions"]`` the minimum of each over the grid.
    """
    st = setup(net, grid)
    net, ev, w = st.net, st.ev, st.grid
    na = _applicability("three_port_printed", net, w, ev)
    if na is not None:
        return na

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = ev(om)
        c, t = _printed_conditions(z)
        return c.min(axis=-1), tolerance(t, np.linalg.norm(z, axis=(-2, -1)), st.noise_at(om))

    sweep = run_sweep(value, w, refine=st.refine)
    conds, _ = _printed_conditions(ev(np.asarray(w, dtype=float)))
    mins = np.nanmin(np.where(np.isfinite(conds), conds, np.nan), axis=0)
    label = "(16e)"
    if sweep.status == "fails":
        z = ev(np.array([sweep.omega]))[0]
        at, t = _printed_conditions(z)
        bad = np.flatnonzero(at < -float(tolerance(t, np.linalg.norm(z), st.noise_at(sweep.omega))))
        label = _PRINTED[int(bad[0])] if bad.size else _PRINTED[int(np.argmin(at))]
    extra = {"conditions": dict(zip(_PRINTED, mins.tolist(), strict=True))}
    return assemble(
        "three_port_printed",
        "stability",
        _LABELS,
        None,
        sweep,
        label,
        ["Printed form: leading minors, principal square roots, no pole conditions."],
        extra,
    )
