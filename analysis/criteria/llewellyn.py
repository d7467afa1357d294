"""Llewellyn's absolute-stability criterion for two scalar ports.

With ``p_ij = r_ij + j x_ij`` the immittance parameters (any immittance form) and
``P = p12 p21``, the two-port is absolutely stable if and only if

1. no ``p_ij`` has a pole in the open right half-plane;
2. imaginary-axis poles (``s = 0`` and ``s = infinity`` included) are simple in every entry, and
   the residues satisfy ``k11 >= 0``, ``k22 >= 0`` and, for the coupling, the symmetrized residue
   ``[[k11, sqrt(k12 k21)], [sqrt(k12 k21), k22]]`` is Hermitian positive semidefinite:
   ``k12 k21`` real and ``>= 0`` and ``k11 k22 - k12 k21 >= 0``;
3. for all ``omega``: ``r11 >= 0``, ``r22 >= 0``, ``2 r11 r22 - Re P - |P| >= 0``.

Residue condition, derivation: near a pole ``j w0`` with real ``k11``, ``k22`` the real parts
``r11``, ``r22`` stay bounded while ``P(j w) ~ -k12 k21 / (w - w0)^2``, so
``|P| + Re P ~ (|k12 k21| - Re(k12 k21)) / (w - w0)^2`` and 3 forces ``k12 k21`` real and
``>= 0``. The equivalent reciprocal two-port ``[[p11, sqrt P], [sqrt P, p22]]`` (same principal
minors, hence the same ``det(Z + T)`` for every diagonal termination) must then have a positive
semidefinite residue (Youla): ``k11 k22 >= k12 k21``. The form
``k11 k22 - Re(k12 k21) >= |k12 k21|`` sometimes quoted is off by a factor 2: it rejects the
passive shunt capacitor ``Z = [[1, 1], [1, 1]] / s``.

Margin. At each ``omega`` the largest ``eps`` for which ``Z - eps I`` meets 3 is the smallest
eigenvalue of ``R' = [[r11, rho], [rho, r22]]`` with ``rho^2 = (|P| + Re P) / 2 = (Re sqrt P)^2``
(``Z - eps I`` only shifts ``r11``, ``r22``; 3 is ``R' >= 0`` since ``r11 r22 >= rho^2`` is
``2 r11 r22 - Re P - |P| >= 0``):

``eps(omega) = (r11 + r22)/2 - sqrt(((r11 - r22)/2)^2 + (|P| + Re P)/2)``,

``>= 0`` iff 3 holds at ``omega``. The margin is its minimum over frequency (the damping margin
of ``docs/conventions.md``); the classic ``eta = (2 r11 r22 - Re P)/|P| - 1`` is not used because it blows up
as ``|P| -> 0``.
"""

from __future__ import annotations

import numpy as np

from analysis.criteria.frequency_sweep import run_sweep, tolerance
from analysis.criteria.outcome import assemble, check_poles, not_applicable
from analysis.criteria.poles import AxisPole, check_psd, setup, symmetrized_residue
from analysis.network import NPort
from analysis.results import CriterionResult

__all__ = ["coupling_term", "llewellyn", "llewellyn_eps"]

_LABELS = {"rhp": "1", "order": "2", "residue": "2"}


def coupling_term(prod: np.ndarray) -> np.ndarray:
    """``(|P| + Re P) / 2 = (Re sqrt P)^2`` of the coupling product ``P = p12 p21``, without cancellation.

    For ``Re P < 0`` (typical: ``P ~ -(k s)^2`` at high frequency) it uses the identity
    ``(|P| + Re P)(|P| - Re P) = (Im P)^2``; the plain difference loses all digits there.
    """
    p = np.asarray(prod, dtype=complex)
    mag, re = np.abs(p), p.real
    with np.errstate(invalid="ignore", divide="ignore"):
        neg = p.imag**2 / (2.0 * (mag - re))
    return np.where(re >= 0, 0.5 * (mag + re), np.where(mag > 0, neg, 0.0))


def llewellyn_eps(values: np.ndarray) -> np.ndarray:
    """Frequency-wise damping margin of stacked two-port matrices.

    Parameters
    ----------
    values
        ``(..., 2, 2)`` complex immittance matrices at ``s = j omega``.

    Returns
    -------
    numpy.ndarray
        ``(...)``: ``(r11 + r22)/2 - sqrt(((r11 - r22)/2)^2 + (|p12 p21| + Re(p12 p21))/2)``.
    """
    m = np.asarray(values)
    r11, r22 = m[..., 0, 0].real, m[..., 1, 1].real
    return 0.5 * (r11 + r22) - np.sqrt(0.25 * (r11 - r22) ** 2 + coupling_term(m[..., 0, 1] * m[..., 1, 0]))


def _residue_test(pole: AxisPole) -> tuple[bool, float, float, str]:
    ks, why = symmetrized_residue(pole, (1, 1))
    if ks is None:
        return False, -np.inf, np.inf, why
    ok, lam, herm = check_psd(ks, pole.allowance)
    if ok:
        return True, lam, herm, ""
    k = pole.residue
    return (
        False,
        lam,
        herm,
        (
            f"residue condition fails at {pole.label}: k11 = {k[0, 0]:.6g}, k22 = {k[1, 1]:.6g}, "
            f"k12 k21 = {k[0, 1] * k[1, 0]:.6g} (needs k11, k22 >= 0, k12 k21 real in [0, k11 k22])"
        ),
    )


def _tested(m: np.ndarray) -> np.ndarray:
    """Frobenius norm of ``R' = [[r11, rho], [rho, r22]]``, the real matrix whose eigenvalue is eps."""
    r11, r22 = m[..., 0, 0].real, m[..., 1, 1].real
    return np.sqrt(r11**2 + r22**2 + 2.0 * coupling_term(m[..., 0, 1] * m[..., 1, 0]))


def _which(m: np.ndarray, tol: float) -> str:
    if m[0, 0].real < -tol:
        return "3: Re p11 >= 0"
    if m[1, 1].real < -tol:
        return "3: Re p22 >= 0"
    return "3: 2 Re p11 Re p22 - Re(p12 p21) - |p12 p21| >= 0"


def llewellyn(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Absolute stability of a two-port by Llewellyn's criterion.

    Parameters
    ----------
    net
        Two scalar ports (impedance, admittance or hybrid; scattering is converted).
    grid
        Sweep frequencies (rad/s); default: designed around the poles and zeros.

    Returns
    -------
    CriterionResult
        ``verdict`` ``"stable"`` / ``"marginal"`` / ``"unstable"`` / ``"not_applicable"``;
        ``failed`` ``"1"``, ``"2"`` or ``"3: ..."``; ``margin`` the minimum of ``eps(omega)``.
    """
    if tuple(net.ports) != (1, 1):
        return not_applicable(
            "llewellyn", f"Llewellyn's criterion needs two scalar ports, not {list(net.ports)}."
        )
    st = setup(net, grid)
    net, exact, ev, w = st.net, st.exact, st.ev, st.grid

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = ev(om)
        return llewellyn_eps(m), tolerance(_tested(m), np.linalg.norm(m, axis=(-2, -1)), st.noise_at(om))

    notes: list[str] = []
    poles = check_poles(exact, _residue_test) if exact is not None else None
    if poles is None:
        notes.append("No pole information: only condition 3 was checked, on the available frequencies.")
    sweep = run_sweep(value, w, refine=st.refine)
    label = "3"
    if sweep.status == "fails":
        m = ev(np.array([sweep.omega]))[0]
        label = _which(m, float(tolerance(_tested(m), np.linalg.norm(m), st.noise_at(sweep.omega))))
    return assemble("llewellyn", "stability", _LABELS, poles, sweep, label, notes, {"eps": sweep.margin})
