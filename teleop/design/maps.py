"""Stability maps: the exact verdict and damping margin of many control laws on one set of devices.

Every cell of a sweep is one :class:`~controllers.linear.LinearLaw` closed around the same device
impedance ``Z_dev`` (``Z = (I + G)^-1 (Z_dev + C)``, as :func:`controllers.port_impedance.close_loop`).
The per-cell work is small (stacking the law's realization, two small pencils); the analysis over
frequency is batched over cells:

1. **Pencils** per cell (delay-free, since ``exp(-sT)`` moves no pole of ``Z``): the device
   descriptor, the position integrators and the law's realization closed by a unit damper on every
   DOF (its finite eigenvalues: the unit-damper loop), and the same with ``V = 0`` (the poles of
   ``Z``). See :func:`_pencils`.
2. **Grid.** One shared grid: ``points`` log-spaced frequencies over
   :func:`analysis.frequency.base_range` of the union of every cell's characteristic frequencies
   (device and law frequencies, magnitudes and imaginary parts of the unit-damper poles), merged to
   1/10 decade, each with a cluster at ``+-3 %``; each cell with delays adds the points of
   :func:`analysis.frequency.delay_grid` for its own delays (across every period ``2 pi / T`` up
   to its band edge, where ``exp(-j w T)`` puts a dip per period), as the exact test does.
3. **Values.** ``Z(jw)`` from the stacked realizations of the laws (the device evaluated once per
   distinct frequency), delays exactly as ``exp(-s T)``, formed :data:`CELLS_PER_BLOCK` cells at a
   time (``(block, F, n, n)``) with their margin, candidate minima and typical size, so that only
   ``(cells, F)`` real arrays are ever held.
4. **Margin.** :func:`analysis.mu.damping_margin_batch` per block (closed forms for three scalar
   ports); per cell the eight deepest local minima and the grid minimum are refined by one batched
   golden section in ``log w``, every distinct candidate once (missing minima repeat the global one).
5. **Terminated stability** per cell, as :func:`analysis.exact.absolute_stability` decides it:
   the unit-damper pencil (no delay) or, for cells with delays, the exact test's own argument
   principle on ``det(Z + I)`` (its ``unit_damper_loop``, on the cell's closed loop); an RHP pole of
   ``Z`` itself makes the cell unstable too.

Verdict per cell: ``unstable`` when the unit-damper loop is unstable, ``Z`` has an RHP pole, or the
margin is negative beyond the zero threshold; ``marginal`` when the margin is zero within
``max(tol * median_w ||Z||_F, 1e-13 ||Z||_F)`` (the threshold of the exact test away from lossless
poles, where the exact test also allows the rounding their condition amplifies); ``stable``
otherwise, with the median taken over the cell's own band of the shared grid. For up to three
port blocks the D-scaled margin is exact, so these are the exact test's verdicts on the shared grid
(no witness is constructed, the limits ``s -> 0, inf`` are represented by the band's end points
rather than extrapolated, and a divergence beside an imaginary-axis pole, which the exact test takes
from the pole's residue (:func:`analysis.exact.axis_poles`, margin ``-inf``), by the grid's samples
near the pole: the same sign, a finite value). The exact test's median runs over its own grid
(clusters of 25 points at every pole and zero), so a margin within about ``1e-6`` of zero can be
called ``marginal`` here and ``unstable`` there (or the reverse): a tolerance call, not a different
value.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as sla

from analysis import descriptor as cl
from analysis import mu as mumod
from analysis.exact import ROUNDING, unit_damper_loop
from analysis.frequency import base_range, delay_grid
from analysis.network import NetworkError, NPort
from analysis.results import jsonable
from controllers.linear import LinearLaw
from controllers.port_impedance import close_loop

__all__ = ["CELLS_PER_BLOCK", "CellStack", "MapResult", "stability_map", "union_grid", "VERDICTS"]

VERDICTS: tuple[str, str, str] = ("stable", "marginal", "unstable")
_CLUSTER = np.log10(1.0 + np.array([-0.03, 0.0, 0.03]))
_REFINE_ITERS = 20
_CANDIDATES = 8  # local minima refined per cell (plus the global grid minimum)
CELLS_PER_BLOCK = 100
"""Cells whose values and margins are formed at once (about 35k matrices on a 345-point grid)."""


@dataclass(frozen=True)
class CellStack:
    """The laws of all cells as one batch of realizations (padded to common sizes).

    Attributes
    ----------
    a, b
        ``(N, k, k)`` and ``(N, k, 3n)`` (padding states are decoupled, ``a = -1``).
    c, d
        ``(N, G, n, k)`` and ``(N, G, n, 3n)``, one group per delay (unused groups are zero).
    delays
        ``(N, G)`` seconds.
    force
        Whether any cell has a force channel.
    ports
        Port sizes of every cell's law.
    chars
        Per cell the law's characteristic frequencies
        (:meth:`~controllers.linear.LinearLaw.characteristic_frequencies`).
    laws
        The law of every cell where it was built (needed for cells with delays); ``None`` for a
        stack assembled from probes (:func:`teleop.design.cells.sweep_stack`, delay-free only).
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    delays: np.ndarray
    force: bool
    ports: tuple[int, ...] = ()
    chars: tuple[np.ndarray, ...] = ()
    laws: tuple[LinearLaw, ...] | None = None

    @property
    def size(self) -> int:
        """Number of cells."""
        return self.a.shape[0]

    @classmethod
    def of(cls, laws: Sequence[LinearLaw]) -> CellStack:
        """Stack the realizations of ``laws`` (all on the same port layout)."""
        reals = [law.realization() for law in laws]
        n = laws[0].n
        if any(law.n != n for law in laws):
            raise NetworkError("every cell's law must act on the same number of DOFs")
        k = max(r.n_states for r in reals)
        g = max(r.delays.size for r in reals)
        N = len(reals)
        a = np.broadcast_to(-np.eye(k), (N, k, k)).copy()
        b = np.zeros((N, k, 3 * n))
        c = np.zeros((N, g, n, k))
        d = np.zeros((N, g, n, 3 * n))
        t = np.zeros((N, g))
        for i, r in enumerate(reals):
            ks, gs = r.n_states, r.delays.size
            a[i, :ks, :ks], b[i, :ks] = r.a, r.b
            c[i, :gs, :, :ks], d[i, :gs], t[i, :gs] = r.c, r.d, r.delays
        return cls(
            a,
            b,
            c,
            d,
            t,
            any(law.has_force_channel for law in laws),
            tuple(int(m) for m in laws[0].ports),
            tuple(law.characteristic_frequencies() for law in laws),
            tuple(laws),
        )

    def take(self, cells: np.ndarray | slice) -> CellStack:
        """The realizations of the given cells (repeats allowed), for :meth:`closed_loop` only (without
        the characteristic frequencies and laws)."""
        return CellStack(
            self.a[cells],
            self.b[cells],
            self.c[cells],
            self.d[cells],
            self.delays[cells],
            self.force,
            self.ports,
        )

    def closed_loop(self, z_dev: np.ndarray, s: np.ndarray) -> np.ndarray:
        """``Z = (I + G)^-1 (Z_dev + C)`` at per-cell frequencies.

        Parameters
        ----------
        z_dev
            Device impedance at ``s``, shape ``(N, F, n, n)`` (or broadcastable).
        s
            Complex frequencies, shape ``(N, F)``.
        """
        n = self.d.shape[-2]
        k = self.a.shape[-1]
        if k:
            pencil = s[..., None, None] * np.eye(k) - self.a[:, None]
            x = np.linalg.solve(pencil, np.broadcast_to(self.b[:, None], pencil.shape[:-1] + (3 * n,)))
        z = np.array(np.broadcast_to(z_dev, s.shape + (n, n)), dtype=complex)
        hf = np.zeros_like(z) if self.force else None
        for j in range(self.delays.shape[1]):
            t = self.delays[:, j, None]
            delayed = bool(np.any(t))
            e = np.exp(-s * t)[..., None, None] if delayed else None  # (no delay: e = 1 exactly)
            d = self.d[:, j, None]
            term = (1.0 / s if e is None else e[..., 0, 0] / s)[..., None, None] * d[..., :n]
            term += d[..., n : 2 * n] if e is None else e * d[..., n : 2 * n]
            z -= term
            if k:
                cx = self.c[:, j, None] @ x
                term = cx[..., :n] / s[..., None, None] + cx[..., n : 2 * n]
                z -= term if e is None else e * term
            if hf is not None:
                term = d[..., 2 * n :] + (cx[..., 2 * n :] if k else 0.0)
                hf += term if e is None else e * term
        return z if hf is None else np.linalg.solve(np.eye(n) + hf, z)


@dataclass
class MapResult:
    """Outcome of :func:`stability_map` (arrays of the sweep's shape).

    Attributes
    ----------
    verdict
        ``"stable" | "marginal" | "unstable"`` per cell.
    margin
        Structured damping margin ``min_w eps(w)`` (N s/m; 0 where marginal).
    omega_margin
        Where it is attained (rad/s).
    terminated_stable
        The unit-damper loop is stable.
    network_rhp_pole
        ``Z`` has a pole in the open right half-plane.
    grid_points
        Size of the shared frequency grid.
    """

    verdict: np.ndarray
    margin: np.ndarray
    omega_margin: np.ndarray
    terminated_stable: np.ndarray
    network_rhp_pole: np.ndarray
    grid_points: int
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict of the arrays."""
        return jsonable(
            {
                "verdict": self.verdict.tolist(),
                "margin": self.margin,
                "omega_margin": self.omega_margin,
                "terminated_stable": self.terminated_stable,
                "network_rhp_pole": self.network_rhp_pole,
                "grid_points": self.grid_points,
            }
        )


def union_grid(chars: np.ndarray, *, points: int = 240) -> np.ndarray:
    """The shared grid: ``points`` log-spaced over the base band of ``chars`` plus short clusters.

    ``chars`` (rad/s) are merged to 1/20 decade before each gets its cluster of
    ``+-1, 3, 10 %``.
    """
    c = np.asarray(chars, dtype=float)
    c = c[np.isfinite(c) & (c > 0)]
    lo, hi = base_range(c)
    base = np.logspace(np.log10(lo), np.log10(hi), points)
    bins = np.unique(np.round(np.log10(c) * 10.0)) / 10.0 if c.size else np.zeros(0)
    cl_pts = 10.0 ** (bins[:, None] + _CLUSTER[None, :]).ravel()
    g = np.unique(np.concatenate([base, cl_pts]))
    return g[(g >= lo) & (g <= hi)]


def _pencils(dev: cl.Descriptor, stack: CellStack) -> tuple[np.ndarray, ...]:
    """The delay-free pencils of every cell: unit-damper loop ``(A, E)`` and ``Z``'s poles ``(A0, E)``.

    Unknowns ``[x_dev, x, x_law, V]`` with the device ``E x_dev' = A x_dev + B V``,
    ``F_dev = C x_dev + D V``, position integrators ``x' = V``, the law
    ``x_law' = a x_law + b [x; V; F]``, ``U = c x_law + d [x; V; F]`` (all delay groups summed,
    since ``exp(-sT)`` moves no pole of ``Z``) and the port balance ``F_dev = F + U``. The unit
    damper sets ``F = -V``; for the poles of ``Z`` the last unknown is ``F`` with ``V = 0``.
    Returns ``(damper, free, e)`` with shapes ``(N, M, M)``, ``(N, M, M)`` and ``(M, M)``.
    """
    n = dev.b.shape[1]
    N, k = stack.size, stack.a.shape[-1]
    c, d = stack.c.sum(axis=1), stack.d.sum(axis=1)
    b = stack.b
    nd = dev.nx
    eye = np.eye(n)
    e = sla.block_diag(dev.e, eye, np.eye(k), np.zeros((n, n)))
    m = nd + 2 * n + k
    rows = np.cumsum([0, nd, n, k, n])
    cols = rows  # blocks [x_dev, x, x_law, last]
    top = np.zeros((N, m, m))
    top[:, rows[0] : rows[1], cols[0] : cols[1]] = dev.a
    top[:, rows[2] : rows[3], cols[1] : cols[2]] = b[:, :, :n]
    top[:, rows[2] : rows[3], cols[2] : cols[3]] = stack.a
    top[:, rows[3] : rows[4], cols[0] : cols[1]] = dev.c
    top[:, rows[3] : rows[4], cols[1] : cols[2]] = -d[:, :, :n]
    top[:, rows[3] : rows[4], cols[2] : cols[3]] = -c
    bv, bf = b[:, :, n : 2 * n], b[:, :, 2 * n :]
    dv, df = d[:, :, n : 2 * n], d[:, :, 2 * n :]
    damper, free = top, top.copy()
    last = slice(cols[3], cols[4])
    damper[:, rows[0] : rows[1], last] = dev.b
    damper[:, rows[1] : rows[2], last] = eye
    damper[:, rows[2] : rows[3], last] = bv - bf
    damper[:, rows[3] : rows[4], last] = dev.d - dv + df + eye
    free[:, rows[2] : rows[3], last] = bf
    free[:, rows[3] : rows[4], last] = -(eye + df)
    return damper, free, e


def _padded(rows: Sequence[np.ndarray], dtype: type) -> tuple[np.ndarray, np.ndarray]:
    """Arrays of different lengths as one ``(N, max length)`` array (zeros) and its mask."""
    width = max((r.size for r in rows), default=0)
    out = np.zeros((len(rows), width), dtype=dtype)
    valid = np.zeros((len(rows), width), dtype=bool)
    for i, r in enumerate(rows):
        out[i, : r.size] = r
        valid[i, : r.size] = True
    return out, valid


def _bands(dev_chars: np.ndarray, *cell_chars: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """:func:`analysis.frequency.base_range` of every cell's characteristic frequencies, ``(N, 2)``:
    the device's (shared) and the masked ``(N, K)`` arrays of ``cell_chars``."""
    dev = dev_chars[np.isfinite(dev_chars) & (dev_chars > 0)]
    lo = np.full(cell_chars[0][0].shape[0], float(dev.min()) if dev.size else np.inf)
    hi = np.full(lo.shape, float(dev.max()) if dev.size else -np.inf)
    for c, valid in cell_chars:
        ok = valid & np.isfinite(c) & (c > 0)
        lo = np.minimum(lo, np.min(np.where(ok, c, np.inf), axis=1, initial=np.inf))
        hi = np.maximum(hi, np.max(np.where(ok, c, -np.inf), axis=1, initial=-np.inf))
    default = base_range(None)
    return np.stack([np.minimum(lo / 10**4.0, default[0]), np.maximum(hi * 10**4.0, default[1])], axis=1)


def _rhp_rows(poles: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per row of a masked ``(N, K)`` array of poles: one lies in the open right half-plane
    (real part above ``1e-9 max(1, max |p|)``, as the exact test decides)."""
    re = np.max(np.where(valid, poles.real, -np.inf), axis=1, initial=-np.inf)
    mag = np.max(np.where(valid, np.abs(poles), 0.0), axis=1, initial=0.0)
    return valid.any(axis=1) & (re > 1e-9 * np.maximum(1.0, mag))


def stability_map(
    z_dev: NPort,
    laws: Sequence[LinearLaw] | CellStack,
    shape: tuple[int, ...] | None = None,
    *,
    tol: float = 1e-9,
    points: int = 240,
    progress: Callable[[int, int], None] | None = None,
) -> MapResult:
    """Exact verdicts and damping margins of ``laws`` closed around ``z_dev`` (see the module docstring).

    Parameters
    ----------
    z_dev
        Device impedance at the port DOFs (single parameter set).
    laws
        One law per cell (same port layout), in C order of ``shape``, or their :class:`CellStack`.
    shape
        The sweep's shape (default ``(len(laws),)``).
    tol
        Relative zero threshold of the margin (as :func:`analysis.exact.absolute_stability`).
    points
        Base points of the shared grid.
    progress
        Called as ``progress(done, total)`` while the per-cell loops run.

    Returns
    -------
    MapResult
    """
    if not isinstance(laws, CellStack) and not laws:
        raise NetworkError("a sweep needs at least one cell")
    stack = laws if isinstance(laws, CellStack) else CellStack.of(laws)
    N = stack.size
    shape = (N,) if shape is None else tuple(shape)
    if int(np.prod(shape)) != N:
        raise NetworkError(f"{N} laws do not fill a sweep of shape {shape}")
    if z_dev.batch_shape:
        raise NetworkError("the device network must be a single parameter set")
    ports = stack.ports
    dev = cl.descriptor_of(z_dev)
    dev_chars = z_dev.characteristic_frequencies()
    damper, free, e = _pencils(dev, stack)
    p_loop, v_loop = _padded(cl.finite_eigenvalues_batch(damper, e), complex)
    p_net, v_net = _padded(cl.finite_eigenvalues_batch(free, e), complex)
    law_chars, v_law = _padded(stack.chars, float)
    # each cell's characteristic frequencies: the device's, the law's and the unit-damper poles'
    # magnitudes and imaginary parts (those above 1e-9 of the largest)
    mags = np.concatenate([np.abs(p_loop), np.abs(p_loop.imag)], axis=1)
    v_mags = np.concatenate([v_loop, v_loop], axis=1)
    top = np.max(np.where(v_mags, mags, 0.0), axis=1, initial=0.0)
    v_mags &= mags > 1e-9 * np.maximum(1.0, top)[:, None]
    band = _bands(dev_chars, (law_chars, v_law), (mags, v_mags))
    rhp = _rhp_rows(p_net, v_net)
    delayed = np.flatnonzero(np.any(stack.delays > 0, axis=1))
    if delayed.size and stack.laws is None:
        raise NetworkError("cells with delays need their laws (CellStack.of)")
    term = ~_rhp_rows(p_loop, v_loop)
    term[delayed] = True
    if progress is not None:
        progress(0, N + delayed.size)
    grid = union_grid(np.concatenate([dev_chars, law_chars[v_law], mags[v_mags]]), points=points)
    for j, i in enumerate(delayed):  # the argument principle on det(Z + I), as the exact test
        term[i] = unit_damper_loop(close_loop(z_dev, stack.laws[i]), grid, None).stable
        if progress is not None:
            progress(N + j, N + delayed.size)
    grids, pad = _cell_grids(grid, stack.delays, band)
    F = grids.shape[1]
    if delayed.size:  # the device at every distinct frequency once
        uw, where = np.unique(grids, return_inverse=True)
        zu, where = z_dev(1j * uw), where.reshape(N, F)
    else:
        zd = z_dev(1j * grid)[None]
    # Z, its margin, the candidate minima and the typical size of Z, a block of cells at a time
    # (the same values; the complex temporaries stay small and in cache)
    k = np.empty((N, _CANDIDATES + 1), dtype=int)
    e0, a0, typical = np.empty(k.shape), np.empty(k.shape), np.empty(N)
    for i in range(0, N, CELLS_PER_BLOCK):
        cells = slice(i, i + CELLS_PER_BLOCK)
        g, p = grids[cells], pad[cells]
        z = stack.take(cells).closed_loop(zu[where[cells]] if delayed.size else zd, 1j * g)
        scale = np.linalg.norm(z, axis=(-1, -2))
        eps = np.where(p, np.inf, mumod.damping_margin_batch(z, ports, scale=scale)[0])
        allow = np.where(p, 0.0, ROUNDING * scale)
        k[cells] = kb = _candidates(eps + allow, _CANDIDATES)
        e0[cells], a0[cells] = np.take_along_axis(eps, kb, axis=1), np.take_along_axis(allow, kb, axis=1)
        # the typical size of Z over each cell's own band (as the exact test's grid would see it)
        # (over the shared log grid only, as the exact test: not weighted by the delay points)
        inside = (g >= band[cells, :1]) & (g <= band[cells, 1:]) & ~p
        if delayed.size:
            inside &= np.isin(g, grid)
        typical[cells] = np.nanmedian(np.where(inside, scale, np.nan), axis=1)
    w_min, e_min, a_min = _refine(stack, z_dev, ports, grids, k, e0, a0)
    thr = np.maximum(tol * typical, a_min)
    verdict = np.where(e_min > thr, "stable", "marginal").astype(object)
    verdict[(e_min < -thr) | ~term | rhp] = "unstable"
    margin = np.where(verdict == "marginal", 0.0, e_min)
    if progress is not None:
        progress(N + delayed.size, N + delayed.size)
    return MapResult(
        verdict=verdict.astype(str).reshape(shape),
        margin=margin.reshape(shape),
        omega_margin=w_min.reshape(shape),
        terminated_stable=term.reshape(shape),
        network_rhp_pole=rhp.reshape(shape),
        grid_points=int(F),
    )


def _cell_grids(grid: np.ndarray, delays: np.ndarray, band: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: the shared grid plus the points its own delays need (:func:`delay_grid`).

    Returns ``(grids, pad)``, both ``(N, F)``: each row sorted, padded at its end by repeating its
    last frequency (``pad`` marks those entries, which never count as minima).
    """
    cells = delays.shape[0]
    if not np.any(delays > 0):  # no delay: every cell on the shared grid
        shape = (cells, grid.size)
        return np.broadcast_to(grid, shape), np.broadcast_to(np.zeros(grid.size, dtype=bool), shape)
    rows = [
        np.unique(np.concatenate([grid, delay_grid(delays[i], (float(grid[0]), float(band[i, 1])))]))
        if np.any(delays[i] > 0)
        else grid
        for i in range(cells)
    ]
    width = max(r.size for r in rows)
    grids = np.array([np.concatenate([r, np.full(width - r.size, r[-1])]) for r in rows])
    pad = np.arange(width)[None, :] >= np.array([r.size for r in rows])[:, None]
    return grids, pad


def _candidates(v: np.ndarray, count: int) -> np.ndarray:
    """Per cell, the grid indices of the ``count`` deepest interior local minima of ``v`` ``(N, F)``
    and of the global minimum (last column); missing minima repeat the global one."""
    glob = np.argmin(v, axis=1)
    inner = v[:, 1:-1]
    is_min = (inner <= v[:, :-2]) & (inner <= v[:, 2:])
    score = np.where(is_min, inner, np.inf)
    count = min(count, score.shape[1])
    part = np.argpartition(score, count - 1, axis=1)[:, :count] if count else score[:, :0].astype(int)
    order = np.take_along_axis(part, np.argsort(np.take_along_axis(score, part, axis=1), axis=1), axis=1)
    picked = np.where(np.isfinite(np.take_along_axis(score, order, axis=1)), order + 1, glob[:, None])
    return np.concatenate([picked, glob[:, None]], axis=1)


def _refine(
    stack: CellStack,
    z_dev: NPort,
    ports: tuple[int, ...],
    grid: np.ndarray,
    k: np.ndarray,
    e0: np.ndarray,
    a0: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Golden section in ``log w`` on the brackets ``[grid[k-1], grid[k+1]]`` of each cell's own grid
    (``grid`` and ``k`` of shapes ``(N, F)`` and ``(N, K)``)
    (every distinct candidate of every cell in one batch), and the best of each cell.

    Returns per cell the refined ``(omega, eps, rounding allowance)`` minimizing ``eps + allowance``
    over the candidates, each candidate keeping its grid value where refinement does not improve it.
    A candidate repeated within a cell (missing minima repeat the global one) is refined once.
    """
    last = grid.shape[1] - 1
    order = np.argsort(k, axis=1, kind="stable")
    ks = np.take_along_axis(k, order, axis=1)
    first = np.ones(k.shape, dtype=bool)
    first[:, 1:] = ks[:, 1:] != ks[:, :-1]
    cell, col = np.nonzero(first)  # the distinct (cell, grid index) pairs
    kk = ks[cell, col]
    lo = np.log(grid[cell, np.clip(kk - 1, 0, last)])
    hi = np.log(grid[cell, np.clip(kk + 1, 0, last)])
    sub = stack.take(cell)
    n = z_dev.n

    def f(logw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = np.exp(logw)[:, None]
        z = sub.closed_loop(z_dev(1j * w.ravel()).reshape(w.shape + (n, n)), 1j * w)
        scale = np.linalg.norm(z, axis=(-1, -2))
        e, _ = mumod.damping_margin_batch(z, ports, scale=scale)
        return e[:, 0], ROUNDING * scale[:, 0]

    gold = (np.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - gold * (hi - lo), lo + gold * (hi - lo)
    f1, f2 = f(x1)[0], f(x2)[0]
    for _ in range(_REFINE_ITERS):
        left = f1 <= f2  # the minimum lies in [lo, x2]: shrink from the right, else from the left
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x1, x2, f1, f2 = (
            np.where(left, hi - gold * (hi - lo), x2),
            np.where(left, x1, lo + gold * (hi - lo)),
            np.where(left, f1, f2),  # placeholder where left (evaluated below)
            np.where(left, f1, f2),  # placeholder where right
        )
        fn = f(np.where(left, x1, x2))[0]
        f1 = np.where(left, fn, f1)
        f2 = np.where(left, f2, fn)
    xm = 0.5 * (lo + hi)
    em_u, am_u = f(xm)
    # back to every candidate of every cell (a repeated candidate takes its first copy's values)
    slot = np.cumsum(first, axis=1) - 1 + (np.cumsum(first.sum(axis=1)) - first.sum(axis=1))[:, None]
    inv = np.empty_like(slot)
    np.put_along_axis(inv, order, slot, axis=1)
    em, am, wm = em_u[inv], am_u[inv], np.exp(xm)[inv]
    better = em + am < e0 + a0
    w = np.where(better, wm, np.take_along_axis(grid, k, axis=1))
    e = np.where(better, em, e0)
    a = np.where(better, am, a0)
    best = np.argmin(e + a, axis=1)[:, None]
    pick = (np.take_along_axis(x, best, axis=1)[:, 0] for x in (w, e, a))
    return tuple(pick)  # type: ignore[return-value]
