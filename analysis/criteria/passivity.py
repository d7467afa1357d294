"""Passivity of an n-port (paper 001, Theorem 1, corrected).

The network (impedance, admittance or hybrid form; scattering is converted to impedance) is
passive if and only if

* **A** no entry has a pole in the open right half-plane;
* **B** every imaginary-axis pole, ``s = 0`` and ``s = infinity`` included, is simple in every
  entry and its residue matrix is Hermitian (a condition, not a consequence) and positive
  semidefinite -- tested by eigenvalues;
* **C** ``He Z(j omega) = (Z + Z^H)/2`` is positive semidefinite for every ``omega`` -- tested by
  eigenvalues (the printed pivot form breaks when a pivot is zero).

The margin is ``min_omega lambda_min(He Z(j omega))`` (``-inf`` when A or B fails: no added
damping repairs a pole condition). For a rational network the limits ``omega -> 0`` and
``omega -> infinity`` of ``He Z`` are included exactly, from the constant Laurent terms.
"""

from __future__ import annotations

import numpy as np

from analysis.criteria.frequency_sweep import run_sweep, tolerance
from analysis.criteria.outcome import assemble, check_poles
from analysis.criteria.poles import RTOL_RESIDUE, AxisPole, check_psd, limit_matrices, setup
from analysis.immittance import hermitian_part
from analysis.mu import lambda_min_herm3
from analysis.network import NPort
from analysis.results import CriterionResult

__all__ = ["hermitian_min_eig", "nport_passivity"]

_LABELS = {"rhp": "A", "order": "B", "residue": "B"}


def hermitian_min_eig(values: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of the Hermitian part of stacked matrices.

    Parameters
    ----------
    values
        ``(..., F, n, n)`` complex matrices (e.g. ``Z(j omega)`` over frequencies and parameter sets).

    Returns
    -------
    numpy.ndarray
        ``(..., F)`` real: ``lambda_min((M + M^H) / 2)`` (for ``3 x 3`` matrices the closed form of
        :func:`analysis.mu.lambda_min_herm3` where it is accurate, ``numpy.linalg.eigvalsh`` elsewhere).
    """
    h = hermitian_part(np.asarray(values))
    if h.ndim < 2 or h.shape[-1] != 3 or h.size == 0:
        return np.linalg.eigvalsh(h)[..., 0]
    flat = h.reshape((-1, 3, 3))
    lam, ok = lambda_min_herm3(flat)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        lam[bad] = np.linalg.eigvalsh(flat[bad])[:, 0]
    return lam.reshape(h.shape[:-2])


def _residue_test(pole: AxisPole) -> tuple[bool, float, float, str]:
    ok, lam, herm = check_psd(pole.residue, pole.allowance)
    if ok:
        return True, lam, herm, ""
    what = "not Hermitian" if herm > RTOL_RESIDUE else "not positive semidefinite"
    return (
        False,
        lam,
        herm,
        (
            f"the residue matrix at {pole.label} is {what} (smallest eigenvalue of its Hermitian part "
            f"{lam:.6g}, Hermitian residual {herm:.3g})"
        ),
    )


def nport_passivity(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Passivity of ``net`` by conditions A, B, C of paper 001 Theorem 1 (corrected).

    Parameters
    ----------
    net
        The network (one parameter set).
    grid
        Frequencies (rad/s) to sweep condition C; by default a grid built around the network's
        poles and zeros.

    Returns
    -------
    CriterionResult
        ``verdict`` ``"passive"`` / ``"not_passive"``; ``failed`` ``"A"``, ``"B"`` or ``"C"``;
        ``margin`` the smallest eigenvalue of ``He Z`` over frequency; ``extra["min_eig"]`` and
        ``extra["omega"]`` where it is attained.
    """
    st = setup(net, grid)
    net, exact, ev, w, noise = st.net, st.exact, st.ev, st.grid, st.noise

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = ev(om)
        he = hermitian_part(m)
        lam = np.linalg.eigvalsh(he)[..., 0]
        return lam, tolerance(
            np.linalg.norm(he, axis=(-2, -1)), np.linalg.norm(m, axis=(-2, -1)), st.noise_at(om)
        )

    notes: list[str] = []
    limits: list[tuple[float, float, float]] = []
    if exact is not None:
        poles = check_poles(exact, _residue_test)
        ends = {0.0: float(np.min(w)), np.inf: float(np.max(w))}
        for om, c in limit_matrices(exact):
            hc = hermitian_part(c)
            tol = tolerance(np.linalg.norm(hc), np.linalg.norm(ev(np.array([ends[om]]))), noise)
            limits.append((om, float(np.linalg.eigvalsh(hc)[0]), float(tol)))
        if exact.has_delay:
            notes.append("With delays, s = infinity is checked on the grid only.")
    else:
        poles = None
        notes.append("No pole information: only condition C was checked, on the available frequencies.")
    sweep = run_sweep(value, w, refine=st.refine, limits=tuple(limits))
    extra = {"min_eig": sweep.margin, "omega": sweep.omega, "checked": ["A", "B", "C"] if exact else ["C"]}
    return assemble("nport_passivity", "passivity", _LABELS, poles, sweep, "C", notes, extra)
