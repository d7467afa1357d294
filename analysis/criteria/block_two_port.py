"""Absolute stability of a network with multi-DOF ports (paper 002, Theorem 9, corrected).

Ports are blocks of ``m_k`` DOFs terminated by arbitrary positive-real ``m_k x m_k`` blocks.
A similarity ``D`` preserves ``det(Z + T)`` for every block-diagonal ``T`` only when it is
scalar on each port block (ERRATA), ``D = diag(d_k I_{m_k})``. Symmetrization:

* the port graph has an edge ``k - l`` where ``Z_kl`` or ``Z_lk`` is non-zero; along a
  maximum-weight spanning tree the ratio ``rho = (d_k / d_l)^2`` solves ``rho Z_kl = Z_lk^T``
  (least squares, complex allowed), at every frequency;
* conditions A/B of the paper become: ``Z' = D Z D^-1`` is symmetric -- every block, diagonal
  blocks included -- to a relative residual :data:`~analysis.criteria.frequency_sweep.SYM_RTOL` at every
  grid frequency; otherwise the criterion does not apply.

Then ``Z'`` is complex symmetric with the absolute-stability characterization of ``Z`` (Youla:
reciprocal, so absolutely stable iff passive), and

* **C** no entry of ``Z`` has a pole in the open right half-plane;
* **D** imaginary-axis poles (``s = 0`` and ``s = infinity`` included) are simple in every entry
  and the residue of ``Z'`` -- the block-scalar symmetrization of the residue of ``Z``, with the
  ratios taken at the pole from the Laurent expansion -- is Hermitian positive semidefinite;
* **E** ``Re Z'(j omega)`` is positive semidefinite for all ``omega``.

D and E are tested by eigenvalues (the paper's leading principal minors ``>= 0`` do not test
semidefiniteness). The margin is ``min_omega lambda_min(Re Z'(j omega))``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from analysis.criteria.frequency_sweep import SYM_RTOL, run_sweep, tolerance
from analysis.criteria.outcome import assemble, check_poles, not_applicable
from analysis.criteria.poles import (
    RTOL_RESIDUE,
    AxisPole,
    block_norms,
    block_similarity,
    check_psd,
    coupling_components,
    setup,
    spanning_tree,
    symmetrized_residue,
)
from analysis.network import NPort
from analysis.results import CriterionResult

__all__ = ["block_two_port"]

_LABELS = {"rhp": "C", "order": "D", "residue": "D"}


def _residue_test(ports: tuple[int, ...]) -> Callable[[AxisPole], tuple[bool, float, float, str]]:
    """Condition D at one pole: the symmetrized residue is Hermitian positive semidefinite."""

    def test(pole: AxisPole) -> tuple[bool, float, float, str]:
        ks, why = symmetrized_residue(pole, ports)
        if ks is None:
            return False, -np.inf, np.inf, why
        ok, lam, herm = check_psd(ks, pole.allowance)
        if ok:
            return True, lam, herm, ""
        what = "not Hermitian" if herm > RTOL_RESIDUE else "not positive semidefinite"
        return (
            False,
            lam,
            herm,
            f"the residue of Z' at {pole.label} is {what} (smallest eigenvalue {lam:.6g})",
        )

    return test


def block_two_port(net: NPort, *, grid: np.ndarray | None = None) -> CriterionResult:
    """Absolute stability of a network with (multi-DOF) port blocks by the corrected Theorem 9 of paper 002.

    Parameters
    ----------
    net
        Two or more port blocks (``net.ports``), impedance, admittance or hybrid form
        (scattering is converted).
    grid
        Sweep frequencies (rad/s); default: designed around the poles and zeros.

    Returns
    -------
    CriterionResult
        ``verdict`` ``"stable"`` / ``"marginal"`` / ``"unstable"``, or ``"not_applicable"`` when no
        block-scalar similarity symmetrizes ``Z`` (``failed`` ``"A"`` off-diagonal blocks, ``"B"``
        a diagonal block not symmetric). ``failed`` ``"C"``, ``"D"``, ``"E"``; ``margin`` the
        smallest eigenvalue of ``Re Z'`` over frequency; ``extra["scaling"]`` the ratios
        ``d_k / d_0`` at the middle grid frequency ``extra["scaling_omega"]``.
    """
    ports = tuple(int(m) for m in net.ports)
    name = "block_two_port"
    if len(ports) < 2:
        return not_applicable(name, "Theorem 9 needs at least two port blocks.")
    st = setup(net, grid)
    net, exact, ev, w = st.net, st.exact, st.ev, st.grid
    offsets = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    z = ev(w)
    finite = np.all(np.isfinite(z), axis=(-2, -1))
    z, wf = z[finite], w[finite]
    scale = np.maximum(np.linalg.norm(z, axis=(-2, -1)), np.finfo(float).tiny)
    rel = block_norms(z, offsets) / scale[:, None, None]
    coupled = (rel.max(axis=0) if rel.size else np.zeros((len(ports),) * 2)) > 1e-12
    comp = coupling_components(coupled)
    same = comp[:, None] == comp[None, :]
    keep = np.repeat(np.repeat(same, ports, axis=0), ports, axis=1)
    weights = np.where(same & ~np.eye(len(ports), dtype=bool), rel.max(axis=0) if rel.size else 0.0, 0.0)
    edges = spanning_tree(np.where(weights > 1e-12, weights, 0.0))
    z = np.where(keep, z, 0.0)

    diag_res = np.zeros(wf.size)
    for k in range(len(ports)):
        blk = z[:, offsets[k] : offsets[k + 1], offsets[k] : offsets[k + 1]]
        diag_res = np.maximum(diag_res, np.linalg.norm(blk - np.swapaxes(blk, -1, -2), axis=(-2, -1)) / scale)
    zs, dd = block_similarity(z, ports, edges)
    with np.errstate(invalid="ignore"):
        res = np.linalg.norm(zs - np.swapaxes(zs, -1, -2), axis=(-2, -1)) / np.linalg.norm(zs, axis=(-2, -1))
    res = np.where(np.isfinite(res), res, np.inf)
    for which, r, what in (
        ("B", diag_res, "a diagonal block is not symmetric"),
        ("A", res, "no block-scalar similarity symmetrizes Z"),
    ):
        if r.size and r.max() > SYM_RTOL:
            k = int(np.argmax(r))
            return not_applicable(
                name,
                f"symmetrization condition {which} fails: {what} "
                f"(relative residual {r[k]:.3g} at omega = {wf[k]:.6g} rad/s).",
                failed=which,
                omega=float(wf[k]),
                extra={"symmetrization_residual": float(r[k])},
            )
    mid = wf.size // 2
    scaling = dd[mid, offsets[:-1]] / dd[mid, 0] if wf.size else np.ones(len(ports))

    def value(om: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = ev(om)
        ms, _ = block_similarity(np.where(keep, m, 0.0), ports, edges)
        sym = (0.5 * (ms + np.swapaxes(ms, -1, -2))).real
        good = np.all(np.isfinite(sym), axis=(-2, -1))
        lam = np.linalg.eigvalsh(np.where(good[..., None, None], sym, 0.0))[..., 0]
        tol = tolerance(
            np.linalg.norm(np.where(good[..., None, None], sym, 0.0), axis=(-2, -1)),
            np.linalg.norm(m, axis=(-2, -1)),
            st.noise_at(om),
        )
        return np.where(good, lam, np.nan), tol

    notes: list[str] = []
    poles = check_poles(exact, _residue_test(ports)) if exact is not None else None
    if poles is None:
        notes.append("No pole information: only condition E was checked, on the available frequencies.")
    sweep = run_sweep(value, w, refine=st.refine)
    extra = {
        "min_eig": sweep.margin,
        "scaling": scaling.tolist(),
        "scaling_omega": float(wf[mid]) if wf.size else None,
        "symmetrization_residual": float(res.max()) if res.size else 0.0,
        "tree": edges,
        "components": comp.tolist(),
    }
    return assemble(name, "stability", _LABELS, poles, sweep, "E", notes, extra)
