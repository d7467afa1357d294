"""Frequency sweeps shared by the criteria: grids, evaluation, refinement, tolerance and verdict.

Every frequency condition of a criterion is written as one real function ``v(omega)`` that is
``>= 0`` exactly where the condition holds (a smallest eigenvalue, Llewellyn's damping margin,
...), together with a tolerance ``tol(omega)`` (:func:`tolerance`):

``tol = RTOL * ||H(j omega)||_F + (noise + eps_mach kappa(omega)) * ||M(j omega)||_F``,

where ``H`` is the tested Hermitian (or real symmetric) matrix -- ``He Z``, ``Re Z_eq``, ... --
and ``M`` the immittance matrix. The first term is the documented relative tolerance
:data:`RTOL` (1e-9 of the scale of the tested real part); the second is a floor for the
rounding noise of evaluating ``M``, so that a lossless network (``H = 0`` up to rounding) is
recognised: :data:`NOISE_EXACT` for networks evaluated in reduced zero-pole-gain form from exact
coefficients, :data:`NOISE_EVALUATED` for networks known only through an evaluator or samples,
plus the growth of that rounding next to a pole (``kappa = |p| / |j omega - p|``, the pole
condition of :meth:`analysis.network.NPort.pole_condition`: at relative distance ``delta`` from a
lossless pole the rounding of ``H`` grows like ``||M|| eps / delta``, while a genuine loss or
gain grows like ``||M||``; see :meth:`analysis.criteria.poles.Setup.noise_at`).
With ``g = v / tol``:

* ``g < -1`` somewhere: the condition **fails** there;
* otherwise ``g <= 1`` somewhere: it holds with zero margin (**marginal**: lossless
  networks, undamped common modes; the margin is reported as exactly 0);
* otherwise it holds **strictly**, with margin ``min v``.

The grid is :func:`analysis.frequency.frequency_grid` of the network's characteristic
frequencies (for an exactly known network: the magnitudes of its reduced poles and zeros). For a
rational network the two far end points that stand in for ``s -> 0`` and ``s -> infinity`` are
left out (``extremes=1``): there the limits are treated from the Laurent
coefficients (pole and residue conditions, and the constant terms where a criterion is linear in
the matrix), and the noise floor against ``||M||`` would wrongly call, e.g., ``R + M s``
marginal at ``omega = 1e10``. A sampled network is swept on its own frequencies, without
refinement. The lowest local minima of ``g`` and of ``v`` (at most :data:`MAX_REFINED` of each)
are polished by the batched golden-section search of :func:`analysis.frequency.refine_minima`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from analysis.frequency import frequency_grid, refine_minima
from analysis.network import NetworkError, NPort

__all__ = [
    "RTOL",
    "NOISE_EXACT",
    "NOISE_EVALUATED",
    "SYM_RTOL",
    "MAX_REFINED",
    "Sweep",
    "default_grid",
    "tolerance",
    "run_sweep",
]

RTOL = 1e-9
"""Relative tolerance (of the tested real part) separating 'fails' from 'holds with zero margin'."""

NOISE_EXACT = 1e-12
"""Rounding-noise floor (of ``||M||_F``) for the reduced zero-pole-gain evaluation of exact networks."""

NOISE_EVALUATED = 1e-8
"""Rounding-noise floor (of ``||M||_F``) for networks known only by evaluation or samples."""

SYM_RTOL = 1e-7
"""Relative residual below which a symmetrization condition counts as met (at every grid frequency)."""

MAX_REFINED = 16
"""Local minima refined per swept function."""

Evaluate = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def tolerance(tested: np.ndarray, full: np.ndarray, noise: float) -> np.ndarray:
    """``RTOL * tested + noise * full`` (norms of the tested real part and of the matrix)."""
    return RTOL * np.asarray(tested) + noise * np.asarray(full)


def default_grid(net: NPort, exact_freqs: np.ndarray | None = None) -> np.ndarray:
    """The default sweep frequencies of ``net`` (rad/s).

    Parameters
    ----------
    net
        The network.
    exact_freqs
        Magnitudes of the reduced poles and zeros when the network is known exactly; they replace
        ``net.characteristic_frequencies()`` (which keeps cancelled roots), and the far end points
        of the grid are left out (the limits ``s -> 0`` and ``s -> infinity`` are treated from
        Laurent coefficients).
    """
    if net.is_sampled:
        return np.asarray(net.omega, dtype=float)
    if exact_freqs is None:
        return frequency_grid(net.characteristic_frequencies())
    c = exact_freqs
    if net.has_delay:
        d = net.rational.delay
        c = np.concatenate([c, np.pi / d[d > 0].ravel()])
    return frequency_grid(c, extremes=1.0)


@dataclass
class Sweep:
    """Outcome of one swept condition.

    Attributes
    ----------
    status
        ``"fails"``, ``"marginal"`` or ``"holds"``.
    omega
        Where the condition fails worst (``fails``), where the margin is zero (``marginal``) or
        where the margin is attained (``holds``).
    margin
        ``min v`` (``holds``), ``0.0`` (``marginal``) or the most negative ``v`` (``fails``).
    g_min
        Smallest normalized value ``v / tol``.
    """

    status: str
    omega: float
    margin: float
    g_min: float


def _sanitize(x: np.ndarray) -> np.ndarray:
    return np.where(np.isfinite(x), x, np.inf)


def _ratio(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return a / np.maximum(b, np.finfo(float).tiny)


def _refine_lowest(
    f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, values: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Refine the :data:`MAX_REFINED` lowest interior local minima of ``values`` over ``grid``."""
    if grid.size < 3:
        return np.zeros(0), np.zeros(0)
    v = values
    inner = np.flatnonzero((v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:]) & np.isfinite(v[1:-1])) + 1
    inner = inner[grid[inner - 1] > 0]
    if inner.size == 0:
        return np.zeros(0), np.zeros(0)
    inner = inner[np.argsort(v[inner], kind="stable")[:MAX_REFINED]]
    # One bracket per selected minimum: (left, centre, right), with the ends marked +inf so that
    # refine_minima sees exactly the centres as interior minima.
    g3 = np.stack([grid[inner - 1], grid[inner], grid[inner + 1]], axis=1).ravel()
    v3 = np.stack([np.full(inner.size, np.inf), v[inner], np.full(inner.size, np.inf)], axis=1).ravel()
    return refine_minima(lambda w: _sanitize(f(w)), g3, v3, iters=24)


def run_sweep(
    evaluate: Evaluate,
    grid: np.ndarray,
    *,
    refine: bool = True,
    limits: tuple[tuple[float, float, float], ...] = (),
) -> Sweep:
    """Sweep one condition over ``grid`` and classify it.

    Parameters
    ----------
    evaluate
        ``omega (k,) -> (v (k,), tol (k,))``, see :func:`tolerance`.
    grid
        Sorted frequencies (rad/s).
    refine
        Polish local minima between grid points.
    limits
        Extra exact points ``(omega, v, tol)`` (e.g. the limits at 0 and infinity).

    Returns
    -------
    Sweep
    """
    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 1 or grid.size == 0:
        raise NetworkError("the frequency grid must be a non-empty 1-D array")
    v, sc = evaluate(grid)
    ws, vs, scs = [grid], [v], [sc]
    if refine:

        def g_of(w: np.ndarray) -> np.ndarray:
            return _ratio(*evaluate(w))

        def v_of(w: np.ndarray) -> np.ndarray:
            return evaluate(w)[0]

        for fn, vals in ((g_of, _sanitize(_ratio(v, sc))), (v_of, _sanitize(v))):
            w_ref, _ = _refine_lowest(fn, grid, vals)
            if w_ref.size:
                a, b = evaluate(w_ref)
                ws.append(w_ref)
                vs.append(a)
                scs.append(b)
    for w0, v0, s0 in limits:
        ws.append(np.array([w0]))
        vs.append(np.array([v0]))
        scs.append(np.array([s0]))
    w = np.concatenate(ws)
    v = np.concatenate(vs)
    sc = np.concatenate(scs)
    ok = np.isfinite(v) & np.isfinite(sc)
    if not np.any(ok):
        raise NetworkError("the network could not be evaluated at any sweep frequency")
    w, v, sc = w[ok], v[ok], np.maximum(sc[ok], np.finfo(float).tiny)
    g = v / sc
    kg = int(np.argmin(g))
    kv = int(np.argmin(v))
    g_min = float(g[kg])
    if g_min < -1.0:
        k = kv if g[kv] < -1.0 else kg
        return Sweep("fails", float(w[k]), float(v[k]), g_min)
    if g_min <= 1.0:
        return Sweep("marginal", float(w[kg]), 0.0, g_min)
    return Sweep("holds", float(w[kv]), float(v[kv]), g_min)
