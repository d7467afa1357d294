"""Raisbeck's passivity criterion for two scalar ports (paper 001, Section 2, eqs. (6)-(7)).

With ``p_ij = r_ij + j x_ij`` the immittance parameters (any immittance form):

1. no ``p_ij`` has a pole in the open right half-plane;
2. imaginary-axis poles (``s = 0`` and ``s = infinity`` included) are simple and the residues
   satisfy ``k11 >= 0``, ``k22 >= 0``, ``k21 = conj(k12)``, ``k11 k22 - k12 k21 >= 0`` (eq. (6));
3. for all ``omega``: ``r11 >= 0``, ``r22 >= 0`` and
   ``4 r11 r22 - (r12 + r21)^2 - (x12 - x21)^2 >= 0`` (eq. (7)).

Everything is evaluated in closed form (no eigen-solver): the margin is the smallest eigenvalue
of the 2x2 ``He Z(j omega)``,
``(r11 + r22)/2 - sqrt(((r11 - r22)/2)^2 + ((r12 + r21)^2 + (x12 - x21)^2)/4)``,
which is ``>= 0`` exactly when the three inequalities of 3 hold.
"""

from __future__ import annotations

import numpy as np

from analysis.criteria.frequency_sweep import run_sweep, tolerance
from analysis.criteria.outcome import assemble, check_poles, not_applicable
from analysis.criteria.poles import RTOL_RESIDUE, AxisPole, limit_matrices, setup
from analysis.network import NPort
from analysis.results import CriterionResult

__all__ = ["raisbeck"]

_LABELS = {"rhp": "1", "order": "2", "residue": "2"}


def _he_2x2(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form smallest eigenvalue and Frobenius norm of ``He M`` for stacked 2x2 matrices."""
    r, x = m.real, m.imag
    r11, r22 = r[..., 0, 0], r[..., 1, 1]
    off2 = ((r[..., 0, 1] + r[..., 1, 0]) ** 2 + (x[..., 0, 1] - x[..., 1, 0]) ** 2) / 4.0
    lam = 0.5 * (r11 + r22) - np.sqrt(0.25 * (r11 - r22) ** 2 + off2)
    return lam, np.sqrt(r11**2 + r22**2 + 2.0 * off2)


def _min_eig_2x2(m: np.ndarray) -> np.ndarray:
    return _he_2x2(m)[0]


def _residue_test(pole: AxisPole) -> tuple[bool, float, float, str]:
    """Condition (6) at one pole, in closed form: ``K`` Hermitian and ``lambda_min(K) >= 0``."""
    k = pole.residue
    scale = max(float(np.linalg.norm(k)), np.finfo(float).tiny)
    herm = float(np.linalg.norm(k - k.conj().T)) / scale
    lam = float(_min_eig_2x2(k))
    if herm > RTOL_RESIDUE:
        return (
            False,
            lam,
            herm,
            f"residue condition (6) k21 = conj(k12) with real k11, k22 fails at {pole.label}",
        )
    if lam >= -RTOL_RESIDUE * scale:
        return True, lam, herm, ""
    k11, k22 = k[0, 0].real, k[1, 1].real
    what = "k11 >= 0" if k11 < 0 else "k22 >= 0" if k22 < 0 else "k11 k22 - k12 k21 >= 0"
    return False, lam, herm, f"residue condition (6) {what} fails at {pole.label}"


def _which(m: np.ndarray, tol: float) -> str:
    r = m.real
    if r[0, 0] < -tol:
        return "3: Re p11 >= 0"
    if r[1, 1] < -tol:
        return "3: Re p22 >= 0"
    return "3: 4 r11 r22 - (r12 + r21)^2 - (x12 - x21)^2 >= 0 (7)"


def raisbeck(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Passivity of a two-port by Raisbeck's criterion.

    Parameters
    ----------
    net
        Two scalar ports (impedance, admittance or hybrid; scattering is converted).
    grid
        Sweep frequencies (rad/s); default: designed around the poles and zeros.

    Returns
    -------
    CriterionResult
        ``verdict`` ``"passive"`` / ``"not_passive"`` / ``"not_applicable"``; ``failed`` ``"1"``,
        ``"2"`` or ``"3: ..."``; ``margin`` the smallest eigenvalue of ``He Z`` over frequency.
    """
    if tuple(net.ports) != (1, 1):
        return not_applicable(
            "raisbeck", f"Raisbeck's criterion needs two scalar ports, not {list(net.ports)}."
        )
    st = setup(net, grid)
    net, exact, ev, w, noise = st.net, st.exact, st.ev, st.grid, st.noise

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = ev(om)
        lam, he = _he_2x2(m)
        return lam, tolerance(he, np.linalg.norm(m, axis=(-2, -1)), st.noise_at(om))

    notes: list[str] = []
    limits: list[tuple[float, float, float]] = []
    lim: dict[float, np.ndarray] = {}
    if exact is not None:
        poles = check_poles(exact, _residue_test)
        lim = dict(limit_matrices(exact))
        ends = {0.0: float(np.min(w)), np.inf: float(np.max(w))}
        for om, c in lim.items():
            lam, he = _he_2x2(c)
            tol = tolerance(he, np.linalg.norm(ev(np.array([ends[om]]))), noise)
            limits.append((om, float(lam), float(tol)))
    else:
        poles = None
        notes.append("No pole information: only condition 3 was checked, on the available frequencies.")
    sweep = run_sweep(value, w, refine=st.refine, limits=tuple(limits))
    label = "3"
    if sweep.status == "fails":
        om = sweep.omega
        m = lim[om] if om in lim else ev(np.array([om]))[0]
        label = _which(m, float(tolerance(_he_2x2(m)[1], np.linalg.norm(m), st.noise_at(om))))
    extra = {"min_eig": sweep.margin, "omega": sweep.omega}
    return assemble("raisbeck", "passivity", _LABELS, poles, sweep, label, notes, extra)
