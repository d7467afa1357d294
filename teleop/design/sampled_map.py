"""The ``sampled`` basis gain map, batched over cells: the discrete n-port of every cell as simulated.

``teleop check`` decides the sampled basis per scenario (:func:`teleop.sim.sampled.sampled_verdict`):
the force-source plan's linear step (:meth:`teleop.sim.linear.LinearStep.port_admittance`) gives the
admittance ``Y_d``; its minimal impedance ``Z_d`` is mapped to the Cayley domain
(:func:`analysis.sampled.bilinear`, the eigenvalues within ``UNIT_SNAP`` of ``z = 1`` put at 1 and
their residue made symmetric) and decided by :func:`analysis.exact.absolute_stability`; the verdict
is ``unstable`` also when the scenario's own terminated loop grows (``own_loop_radius > 1 + RHO_TOL``)
or a mode of ``Y_d`` grows (``> 1 + HIDDEN_TOL``). The map computes the same for every cell:

1. **Steps.** For controller keys only the law changes between cells, and the plan's step is
   linear in its fused map, so every entry of the force-source admittance ``(A, B, C, D)`` and of
   the own terminated loop's step matrix is a sum of one function per axis. Those functions come
   from cells built along each axis (three per axis where the entries are affine in the key, all of
   them otherwise), each cell's plan compiled and linearized exactly as the gate does (the devices'
   linearized steps shared); the sum is confirmed on the far corner and a few random cells built
   directly (relative ``1e-12``). Where it is not confirmed every cell is built.
2. **Growth.** The spectral radii of every cell's own loop and of ``A``: batched eigenvalues.
3. **Modal impedance.** States that neither act on another state nor on the output, or that nothing
   drives, are dropped (exactly: they are zero in every cell); ``Z_d = Y_d^-1`` (as
   :meth:`analysis.sampled.DiscreteNPort.impedance`); its eigenvalues within ``UNIT_SNAP`` of 1 and 0
   are put there and the residue at 1 is made symmetric within ``RESIDUE_SYMMETRY`` (as
   :func:`analysis.sampled.bilinear`), so that at ``s' = j w'``
   ``Z'(s') = D + sum_i r_i (1 - s') / ((1 - l_i) + (1 + l_i) s')``: the Cayley image's values.
4. **Margin** as :func:`analysis.exact.absolute_stability` computes it with ``margin_only``: on the
   exact test's grid (:func:`analysis.frequency.frequency_grid` of the image's poles; the union of
   the cells' poles merged to 1/20 decade where they differ), every genuine local minimum of
   ``eps(w')`` refined by the same golden section (14 steps), three samples a factor 10 outward
   from each end of the band with the same Aitken limit, the same zero threshold
   (``tol`` times the smallest port's median ``|Z_kk|``, or the rounding allowance); the unit-damper
   loop, the poles of ``Z'`` and the damped loop that decides a ``-inf`` margin from batched
   eigenvalues of the discrete loops, mapped by ``s' = (z - 1) / (z + 1)``.

Every decision that falls within a safety band of its threshold (the margin within 100 times the
zero threshold, a pole's real part within a factor 100 of its tolerance, a spectral radius near
``1 + RHO_TOL`` or ``1 + HIDDEN_TOL``, an eigenvalue near the snap radius, ill-conditioned
eigenvectors, a pole of ``Z'`` in the right half-plane or on the imaginary axis away from 0, more
than three port blocks, no impedance form), and every cell of a sweep over other keys, is computed
by the gate's own per-cell route (:func:`teleop.sim.sampled.nport_exact` and the own loop of the
cell's compiled plan), so the map's verdicts are the gate's, and its margins equal within the
refinement's accuracy.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from analysis import mu as mumod
from analysis.exact import POLE_ROUNDING, POLE_TOL, REFINE_ITERS, ROUNDING, ZERO_TOL, aitken_limit
from analysis.frequency import base_range, frequency_grid, golden_section, pole_condition, pole_frequencies
from analysis.sampled import RESIDUE_SYMMETRY, UNIT_SNAP, theta_of
from teleop.design.maps import CELLS_PER_BLOCK, VERDICTS, MapResult
from teleop.limits import (
    SWEEP_BYTES_PER_CELL_FREQUENCY,
    SWEEP_BYTES_PER_VALUE,
    SWEEP_FREQUENCIES,
    check_job,
)
from teleop.pipeline import build
from teleop.scenario import Scenario, with_overrides
from teleop.sim.linear import DeviceTransition, LinearStep
from teleop.sim.plan import compile_plan
from teleop.sim.sampled import HIDDEN_TOL, RHO_TOL, force_source_system, nport_exact
from teleop.system import System

__all__ = ["sampled_map", "per_cell_map", "cell_steps", "CellSteps"]

_CONFIRM = 4  # random cells built directly to confirm the substituted steps (besides the far corner)
_SUBST_RTOL = 1e-12
_CANDIDATES = 8  # genuine local minima refined per cell
_SAFETY = 100.0  # decisions within this factor of their threshold go the gate's own way
_COND = 1e8  # eigenvector condition beyond which a cell goes the gate's own way
_STEP_COPIES = (
    3  # copies of a cell's steps held (measured: 510 MB resident for 40000 cells of 15 + 18 states)
)
_CHUNK = 2000  # cells decided at once (bounds the (cells, F) arrays)
_VALUE_TOL = 1e5  # times cond(V) times the rounding allowance 1e-13 ||Z||: the values' accuracy (1e-8)


# ---------------------------------------------------------------------- 1. the steps of every cell
class CellSteps:
    """Per cell: the force-source admittance ``(a, b, c, d)`` and the own terminated loop's step.

    Attributes
    ----------
    a, b, c, d
        ``(N, k, k)``, ``(N, k, n)``, ``(N, n, k)``, ``(N, n, n)``
        (:meth:`teleop.sim.linear.LinearStep.port_admittance` of each cell's force-source plan).
    own
        ``(N, m, m)``: :meth:`teleop.sim.linear.LinearStep.matrix` of each cell's own plan.
    system
        The first cell's system (devices, ports, ``dt``).
    transitions
        The devices' linearized steps of the force-source and of the own plan (shared by the cells).
    built
        Cells built directly (probes and confirmations).
    substituted
        Whether the steps come from the per-axis probes (else every cell was built).
    """

    def __init__(
        self,
        arrays: Sequence[np.ndarray],
        system: System,
        transitions: tuple[tuple[DeviceTransition, ...], tuple[DeviceTransition, ...]],
        built: int,
        substituted: bool,
    ) -> None:
        self.a, self.b, self.c, self.d, self.own = arrays
        self.system, self.transitions, self.built, self.substituted = system, transitions, built, substituted

    @property
    def size(self) -> int:
        return int(self.a.shape[0])


def _cell_system(scn: Scenario, keys: Sequence[str], values: Sequence[float], linearized: dict) -> System:
    from teleop.design.sweep import setting

    return build(
        with_overrides(scn, [setting(k, float(v)) for k, v in zip(keys, values, strict=True)]), [], linearized
    )


def _steps(
    system: System, transitions: tuple[Any, Any] | None
) -> tuple[list[np.ndarray], tuple[tuple[DeviceTransition, ...], tuple[DeviceTransition, ...]]]:
    """The gate's two linear steps of one cell: its force-source admittance and its own loop."""
    fs = LinearStep(
        compile_plan(force_source_system(system)), None if transitions is None else transitions[0]
    )
    own = LinearStep(compile_plan(system), None if transitions is None else transitions[1])
    return [*fs.port_admittance(), own.matrix()], (fs.transitions, own.transitions)


def _close(x: np.ndarray, y: np.ndarray) -> bool:
    scale = max(1.0, float(np.max(np.abs(y), initial=0.0)))
    return x.shape == y.shape and bool(np.all(np.abs(x - y) <= _SUBST_RTOL * scale))


def cell_steps(
    scn: Scenario,
    keys: Sequence[str],
    axes: Sequence[np.ndarray],
    linearized: dict | None = None,
    *,
    substitute: bool = True,
) -> CellSteps | None:
    """:class:`CellSteps` of every cell (C order over ``axes``) of a sweep of controller ``keys``
    (module docstring, step 1); ``substitute=False`` builds every cell. ``None`` where the cells'
    steps differ in size (a delay axis)."""
    linearized = {} if linearized is None else linearized
    values = [np.asarray(v, dtype=float) for v in axes]
    shape = tuple(v.size for v in values)
    first = [float(v[0]) for v in values]
    base = _cell_system(scn, keys, first, linearized)
    x0, trans = _steps(base, None)
    built = 1
    n = int(sum(base.port_sizes))
    check_job(  # the steps of every cell (stacked, the modal form, temporaries), a chunk's arrays
        f"{int(np.prod(shape))} cells of {x0[0].shape[0]} + {x0[-1].shape[0]} sampled states",
        "--grid",
        memory=float(np.prod(shape)) * _STEP_COPIES * sum(x.nbytes for x in x0)
        + _CHUNK * SWEEP_FREQUENCIES * SWEEP_BYTES_PER_CELL_FREQUENCY
        + CELLS_PER_BLOCK * SWEEP_FREQUENCIES * n * n * SWEEP_BYTES_PER_VALUE,
        lower="use fewer grid points",
    )

    def at(idx: Sequence[int]) -> list[np.ndarray]:
        nonlocal built
        built += 1
        return _steps(
            _cell_system(scn, keys, [v[i] for v, i in zip(values, idx, strict=True)], linearized), trans
        )[0]

    def every_cell() -> CellSteps | None:
        rows = [x0] + [at(idx) for idx in list(np.ndindex(shape))[1:]]
        if any(r[k].shape != x0[k].shape for r in rows for k in range(len(x0))):
            return None  # the cells' steps differ in size (delays in whole samples): cell by cell
        stacked = [np.stack([r[k] for r in rows]) for k in range(len(x0))]
        return CellSteps(stacked, base, trans, built, False)

    if not substitute:
        return every_cell()
    # per axis: the change of every array along it, the other keys at their first values
    deltas: list[list[np.ndarray]] = []
    for ax, v in enumerate(values):
        n = v.size
        idx = [0] * len(values)

        def probe(i: int, ax: int = ax, idx: list[int] = idx) -> list[np.ndarray]:
            j = list(idx)
            j[ax] = i
            return at(j)

        last = probe(n - 1)
        if any(x.shape != y.shape for x, y in zip(last, x0, strict=True)):
            return None
        slope = [y - x for x, y in zip(x0, last, strict=True)]
        t = (v - v[0]) / (v[-1] - v[0]) if v[-1] != v[0] else np.zeros(n)
        affine = True
        if n > 2:
            mid = n // 2
            got = probe(mid)
            affine = all(_close(x + t[mid] * s, y) for x, s, y in zip(x0, slope, got, strict=True))
        if affine:
            deltas.append([t.reshape((n,) + (1,) * x.ndim) * s for x, s in zip(x0, slope, strict=True)])
        else:  # every value along this axis built
            made = {n - 1: last, mid: got}
            rows = [x0] + [made[i] if i in made else probe(i) for i in range(1, n)]
            deltas.append([np.stack([r[k] - x0[k] for r in rows]) for k in range(len(x0))])
    cells = int(np.prod(shape))
    arrays = []
    for k, x in enumerate(x0):
        total = np.broadcast_to(x, shape + x.shape).copy()
        for ax, d in enumerate(deltas):
            view = [1] * len(shape)
            view[ax] = shape[ax]
            total += d[k].reshape(tuple(view) + x.shape)
        arrays.append(total.reshape((cells,) + x.shape))
    rng = np.random.default_rng(0)
    picks = {tuple(s - 1 for s in shape)} | {
        tuple(int(rng.integers(0, s)) for s in shape) for _ in range(_CONFIRM)
    }
    for idx in sorted(picks):  # confirmed on cells built directly
        cell = int(np.ravel_multi_index(idx, shape))
        got = at(idx)
        if not all(_close(arr[cell], y) for arr, y in zip(arrays, got, strict=True)):
            return every_cell()
    return CellSteps(arrays, base, trans, built, True)


# ---------------------------------------------------------------------- 2-4. the batched analysis
def _radius(mats: np.ndarray) -> np.ndarray:
    """Spectral radius of each matrix of a stack (0 for empty ones)."""
    if mats.shape[-1] == 0:
        return np.zeros(mats.shape[0])
    return np.max(np.abs(np.linalg.eigvals(mats)), axis=-1)


def _live(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The states to keep: dropped are those that act on no other state and not on the output, or
    that no other state and no input drives, in every cell (iterated; exact)."""
    keep = np.ones(a.shape[-1], dtype=bool)
    mag = np.any(a != 0, axis=0)  # (k, k): entry nonzero in some cell
    np.fill_diagonal(mag, False)
    out, inp = np.any(c != 0, axis=(0, 1)), np.any(b != 0, axis=(0, 2))
    while True:
        acts = np.any(mag[keep][:, keep], axis=0) | out[keep]
        driven = np.any(mag[keep][:, keep], axis=1) | inp[keep]
        ok = acts & driven
        if ok.all():
            return keep
        keep[np.flatnonzero(keep)[~ok]] = False


def _cayley(z: np.ndarray) -> np.ndarray:
    """``s' = (z - 1) / (z + 1)`` (``z = -1``: infinite)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (z - 1.0) / (z + 1.0)


def _rhp(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of s'-domain poles: in the open RHP by the exact test's rule, and whether that
    decision is a close call (the largest real part within ``_SAFETY`` of the tolerance)."""
    finite = np.where(np.isfinite(poles), poles, 0.0)
    mag = np.max(np.abs(finite), axis=-1, initial=0.0)
    re = np.max(finite.real, axis=-1, initial=-np.inf)
    tol = POLE_TOL * np.maximum(1.0, mag)
    inf = ~np.all(np.isfinite(poles), axis=-1)
    close = inf | ((re > tol / _SAFETY) & (re <= tol * _SAFETY))
    return re > tol, close


def _loop_poles(az: np.ndarray, bz: np.ndarray, cz: np.ndarray, dz: np.ndarray, r: np.ndarray) -> np.ndarray:
    """s'-domain poles of ``Z_d`` closed by a damper ``r`` (per cell) on every DOF."""
    n = dz.shape[-1]
    k = np.linalg.solve(dz + r[:, None, None] * np.eye(n), cz)
    return _cayley(np.linalg.eigvals(az - bz @ k))


class _Modal:
    """The cells' Cayley-image impedances in modal form (module docstring, step 3)."""

    def __init__(self, steps: CellSteps, ports: tuple[int, ...]) -> None:
        keep = _live(steps.a, steps.b, steps.c)
        a, b, c, d = steps.a[:, keep][:, :, keep], steps.b[:, keep], steps.c[:, :, keep], steps.d
        N, n = d.shape[0], d.shape[-1]
        self.ports = ports
        cond_d = np.linalg.cond(d) if n else np.ones(N)
        self.bad = ~(cond_d <= 1e10)  # no impedance form (or nearly): the gate's own way
        d = np.where(self.bad[:, None, None], np.eye(n), d)
        dinv = np.linalg.inv(d)
        self.az, self.bz = a - b @ dinv @ c, b @ dinv
        self.cz, self.dz = -dinv @ c, dinv
        lam, vec = np.linalg.eig(self.az)
        raw = lam.copy()
        cond = np.linalg.cond(vec) if vec.shape[-1] else np.ones(N)
        self.cond = np.where(np.isfinite(cond), cond, np.inf)
        self.bad |= ~(cond <= _COND)  # defective or nearly (a Jordan block): the gate's own way
        vec = np.where(self.bad[:, None, None], np.eye(vec.shape[-1]), vec)
        win = np.linalg.inv(vec)
        unit, zero = np.abs(lam - 1.0) <= UNIT_SNAP, np.abs(lam) <= UNIT_SNAP
        # the snapped clusters must be simple (a Jordan block, or nearly one, goes the gate's way):
        # the part of (A - I) on the unit eigenspace and of A on the origin's within UNIT_SNAP
        eye = np.eye(lam.shape[1])
        for sel, at in ((unit, 1.0), (zero, 0.0)):
            proj = (vec * sel[:, None, :]) @ win
            self.bad |= np.linalg.norm((self.az - at * eye) @ proj, axis=(-1, -2)) > UNIT_SNAP
        near = lambda x: (x > UNIT_SNAP / _SAFETY) & (x <= UNIT_SNAP * _SAFETY)  # noqa: E731
        self.bad |= np.any(near(np.abs(lam - 1.0)) | near(np.abs(lam)), axis=1)
        self.bad |= np.any(np.abs(lam + 1.0) <= 1e-6, axis=1)  # a pole near the Nyquist frequency
        lam = np.where(unit, 1.0, np.where(zero, 0.0, lam))
        # residues r_i = (C v_i)(w_i B), (N, m, n, n)
        res = np.einsum("nai,nib->niab", self.cz @ vec, win @ self.bz)
        r1 = np.sum(np.where(unit[:, :, None, None], res, 0.0), axis=1).real
        sym = np.linalg.norm(
            r1 - np.swapaxes(r1, -1, -2), axis=(-1, -2)
        ) <= RESIDUE_SYMMETRY * np.linalg.norm(r1, axis=(-1, -2))
        r1 = np.where(sym[:, None, None], (r1 + np.swapaxes(r1, -1, -2)) / 2.0, r1)
        res = np.where(unit[:, :, None, None], 0.0, res)
        first = np.argmax(unit, axis=1)
        has = unit.any(axis=1)
        res[has, first[has]] = r1[has]
        self.lam, self.res = lam, res.reshape(N, lam.shape[1], n * n)
        big = np.max(np.abs(self.res), axis=(1, 2), initial=0.0)
        seen = np.max(np.abs(self.res), axis=2) > 1e-12 * np.maximum(big, 1e-300)[:, None]
        p = _cayley(lam.astype(complex))
        # the image's known poles (NaN-padded) for the rounding allowance's pole condition
        self.known = np.where(seen & np.isfinite(p) & (p != 0), p, np.nan)
        # characteristic frequencies (as NPort.characteristic_frequencies: pole_frequencies of the
        # image's poles, those with a residue), sorted per cell, NaN-padded
        w = pole_frequencies(p)
        ok = np.concatenate([seen, seen], axis=1) & np.isfinite(w) & (w > 0)
        self.char_table = np.sort(np.where(ok, w, np.nan), axis=1)
        self.net_rhp, close = _rhp(_cayley(raw))
        self.bad |= close | self.net_rhp  # an RHP pole of Z': its witness decides (the gate's own way)
        # a pole of Z' on the imaginary axis (w > 0): its Laurent term decides the margin there
        # (analysis.exact.axis_poles), the gate's own way
        pz = _cayley(raw)
        finite = np.where(np.isfinite(pz), pz, 0.0)
        tol = POLE_TOL * np.maximum(1.0, np.max(np.abs(finite), axis=-1, initial=0.0))[:, None]
        self.bad |= np.any((np.abs(finite.real) <= tol * _SAFETY) & (finite.imag > tol), axis=1)
        self.n = n

    def chars(self, i: int) -> np.ndarray:
        """Cell ``i``'s characteristic frequencies (as ``NPort.characteristic_frequencies``)."""
        c = self.char_table[i]
        return np.unique(c[np.isfinite(c)])

    def values(self, cells: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``Z'(j w')`` of ``cells`` at ``w`` (``(len(cells), F)`` or ``(F,)``) -> ``(..., F, n, n)``."""
        s = 1j * np.broadcast_to(w, (cells.size,) + np.shape(w)[-1:]) if np.ndim(w) == 1 else 1j * w
        lam = self.lam[cells][:, None, :]
        with np.errstate(divide="ignore", invalid="ignore"):
            g = (1.0 - s[..., None]) / ((1.0 - lam) + (1.0 + lam) * s[..., None])
        z = g @ self.res[cells]
        n = self.n
        return z.reshape(z.shape[:-1] + (n, n)) + self.dz[cells][:, None]


def _eps(modal: _Modal, cells: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``eps(w')`` and its rounding allowance (the exact test's, :func:`_allowance`; ``-inf`` where not
    finite)."""
    z = modal.values(cells, w)
    finite = np.all(np.isfinite(z), axis=(-1, -2))
    z = np.where(finite[..., None, None], z, 0.0)
    scale = np.linalg.norm(z, axis=(-1, -2))
    e, _ = mumod.damping_margin_batch(z, modal.ports)
    return np.where(finite, e, -np.inf), np.where(finite, _allowance(modal, cells, w, scale), np.inf)


def _allowance(modal: _Modal, cells: np.ndarray, w: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The exact test's rounding allowance of ``eps(w')``, ``(ROUNDING + POLE_ROUNDING kappa) ||Z||_F``
    with ``kappa`` the pole condition of each cell's known poles
    (:func:`analysis.frequency.pole_condition`)."""
    w = np.broadcast_to(w, scale.shape)
    return (ROUNDING + POLE_ROUNDING * pole_condition(modal.known[cells], w)) * scale


def _golden(
    modal: _Modal, cell: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The golden section of :func:`analysis.frequency.refine_minima`
    (:func:`~analysis.frequency.golden_section`) in ``log w`` on the brackets ``[lo, hi]`` (one per
    entry, of cell ``cell``), all at once; returns ``(w, eps, allowance)``."""

    def f(x: np.ndarray) -> np.ndarray:
        return _eps(modal, cell, np.exp(x)[:, None])[0][:, 0]

    xs, _ = golden_section(f, lo, hi, REFINE_ITERS)
    e, al = _eps(modal, cell, np.exp(xs)[:, None])
    return np.exp(xs), e[:, 0], al[:, 0]


def _grid(modal: _Modal, cells: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every cell's own grid, the exact test's (:func:`analysis.frequency.frequency_grid` of its
    characteristic frequencies), as ``(N, F)`` rows padded at their end by repeating their last
    frequency (one shared row, broadcast, where every cell's frequencies are the first's); the pad
    mask ``(N, F)``; each cell's band ``(N, 2)`` (:func:`base_range`, clipped to its grid)."""
    table = modal.char_table[cells]
    first = table[:1]
    same = bool(
        np.all(np.isnan(table) == np.isnan(first))
        and np.all(np.isnan(table) | (np.abs(table - first) <= 1e-9 * np.abs(first)))
    )
    N = cells.size
    if same:
        g = frequency_grid(modal.chars(int(cells[0])))
        grids = np.broadcast_to(g, (N, g.size))
        pad = np.broadcast_to(np.zeros(g.size, dtype=bool), (N, g.size))
    else:  # one grid per distinct set of frequencies
        made: dict[bytes, np.ndarray] = {}
        rows = []
        for i in range(N):
            c = modal.chars(int(cells[i]))
            key = c.tobytes()
            if key not in made:
                made[key] = frequency_grid(c)
            rows.append(made[key])
        width = max(r.size for r in rows)
        sizes = np.array([r.size for r in rows])
        grids = np.array([np.concatenate([r, np.full(width - r.size, r[-1])]) for r in rows])
        pad = np.arange(width)[None, :] >= sizes[:, None]
    # base_range per cell: 4 decades beyond its outermost frequency, at least the default range
    dlo, dhi = base_range(None)
    with np.errstate(all="ignore"):
        lo = np.fmin(np.nanmin(table, axis=1, initial=np.inf) / 10**4.0, dlo)
        hi = np.fmax(np.nanmax(table, axis=1, initial=-np.inf) * 10**4.0, dhi)
    lo, hi = np.maximum(lo, grids[:, 0]), np.minimum(hi, grids[:, -1])
    bad = lo >= hi
    band = np.stack([np.where(bad, grids[:, 0], lo), np.where(bad, grids[:, -1], hi)], axis=1)
    return grids, pad, band


def _margins(
    modal: _Modal, cells: np.ndarray, progress: Callable[[int], None] | None
) -> dict[str, np.ndarray]:
    """The exact test's margin decision (module docstring, step 4) for ``cells``, a chunk at a time."""
    if cells.size == 0:
        empty = np.zeros(0)
        return {
            "negative": empty.astype(bool),
            "zero": empty.astype(bool),
            "eps": empty,
            "omega": empty,
            "close": empty.astype(bool),
            "grid_points": np.array(0),
        }
    grids, pad, band = _grid(modal, cells)
    parts = []
    for i in range(0, max(cells.size, 1), _CHUNK):
        sl = slice(i, i + _CHUNK)
        parts.append(_decide(modal, cells[sl], grids[sl], pad[sl], band[sl]))
        if progress is not None:
            progress(min(i + _CHUNK, cells.size))
    out = {k: np.concatenate([p[k] for p in parts]) for k in ("negative", "zero", "eps", "omega", "close")}
    out["grid_points"] = np.array(int(np.max(np.sum(~pad, axis=1))))
    return out


def _decide(
    modal: _Modal, cells: np.ndarray, grid: np.ndarray, pad: np.ndarray, band: np.ndarray
) -> dict[str, np.ndarray]:
    """:func:`_margins` for one chunk of cells on their grids ``(N, F)`` (``pad``: padding)."""
    N, F, ports = cells.size, grid.shape[1], modal.ports
    eps, allow = np.empty((N, F)), np.empty((N, F))
    zero_scale, close = np.empty(N), np.zeros(N, dtype=bool)
    blocks = mumod.block_index(ports)
    for i in range(0, N, CELLS_PER_BLOCK):
        sl = slice(i, i + CELLS_PER_BLOCK)
        z = modal.values(cells[sl], grid[sl])
        finite = np.all(np.isfinite(z), axis=(-1, -2))
        zz = np.where(finite[..., None, None], z, 0.0)
        scale = np.linalg.norm(zz, axis=(-1, -2))
        e, _ = mumod.damping_margin_batch(zz, ports, scale=scale)
        eps[sl] = np.where(finite, e, -np.inf)
        allow[sl] = np.where(finite, _allowance(modal, cells[sl], grid[sl], scale), np.inf)
        # the zero scale: the smallest port's median |Z_kk|_F (the whole median where all are zero)
        real = ~pad[sl]

        def median(x: np.ndarray, real: np.ndarray = real) -> np.ndarray:
            """Per row of ``(B, F, K)``, the median over its real points (as ``np.median``)."""
            if real.all():
                return np.median(x, axis=1)
            srt = np.sort(np.where(real[..., None], x, np.inf), axis=1)
            c = np.sum(real, axis=1)[:, None]
            lo = np.take_along_axis(srt, ((c - 1) // 2)[:, None], axis=1)[:, 0]
            hi = np.take_along_axis(srt, (c // 2)[:, None], axis=1)[:, 0]
            return 0.5 * (lo + hi)

        if all(m == 1 for m in ports):  # scalar ports: |Z_kk| are the diagonal's magnitudes
            diag = np.abs(np.diagonal(z, axis1=-2, axis2=-1))
        else:
            diag = np.stack(
                [
                    np.linalg.norm(z[:, :, blocks == k][:, :, :, blocks == k], axis=(-1, -2))
                    for k in range(len(ports))
                ],
                axis=-1,
            )
        both = median(np.concatenate([diag, scale[..., None]], axis=-1))
        sizes, whole = both[:, :-1], both[:, -1]
        nonzero = (sizes > 0) & np.isfinite(sizes)
        smallest = np.min(np.where(nonzero, sizes, np.inf), axis=1)
        fine = np.all(finite, axis=1)
        close[sl] |= ~fine | (whole > 1e12 * smallest / _SAFETY)  # the gate refuses a huge port spread
        zero_scale[sl] = np.where(
            nonzero.any(axis=1), smallest, np.where((whole > 0) & np.isfinite(whole), whole, 1.0)
        )
    # every genuine local minimum (a dip beyond rounding), the deepest _CANDIDATES of each cell
    mid = eps[:, 1:-1] + allow[:, 1:-1]
    with np.errstate(invalid="ignore"):
        genuine = np.isfinite(mid) & (mid < eps[:, :-2]) & (mid < eps[:, 2:])
    score = np.where(genuine, eps[:, 1:-1], np.inf)
    count = min(_CANDIDATES, score.shape[1])
    pick = np.argpartition(score, count - 1, axis=1)[:, :count]
    ok = np.isfinite(np.take_along_axis(score, pick, axis=1))
    close |= np.sum(genuine, axis=1) > _CANDIDATES  # more dips than refined: the gate's own way
    row, col = np.nonzero(ok)
    k = pick[row, col] + 1
    lg = np.log(grid[row])
    at = np.arange(row.size)
    w_r, e_r, a_r = _golden(modal, cells[row], lg[at, k - 1], lg[at, k + 1])
    keep = e_r <= eps[row, k]  # never worse than the grid point it started from
    w_r = np.where(keep, w_r, grid[row, k])
    e_r, a_r = np.where(keep, e_r, eps[row, k]), np.where(keep, a_r, allow[row, k])
    # three samples a factor 10 outward from each end of the band, and the limits
    out = 10.0 ** np.arange(3)
    pts = np.concatenate([band[:, :1] / out, band[:, 1:] * out], axis=1)  # (N, 6)
    e_o, a_o = _eps(modal, cells, pts)
    lims = [
        aitken_limit(e_o[:, s], np.max(np.where(np.isfinite(a_o[:, s]), a_o[:, s], 0.0), axis=1))
        for s in (slice(0, 3), slice(3, 6))
    ]
    # the decision over the candidates: grid inside the band, refined, outward, limits
    inside = (grid >= band[:, :1]) & (grid <= band[:, 1:]) & ~pad
    ev = np.where(inside, eps, np.inf)
    ea = np.where(inside, allow, 0.0)
    cand_w = [grid, pts, np.zeros((N, 1)), np.full((N, 1), np.inf)]
    cand_e = [ev, e_o, lims[0][:, None], lims[1][:, None]]
    cand_a = [ea, a_o, a_o[:, 2:3], a_o[:, 5:6]]
    R = _CANDIDATES
    rw, re_, ra = np.full((N, R), np.nan), np.full((N, R), np.inf), np.zeros((N, R))
    slot = np.cumsum(ok, axis=1) - 1
    rw[row, slot[row, col]], re_[row, slot[row, col]], ra[row, slot[row, col]] = w_r, e_r, a_r
    cand_w.append(rw), cand_e.append(re_), cand_a.append(ra)
    cw, ce, ca = (np.concatenate(x, axis=1) for x in (cand_w, cand_e, cand_a))
    thr = np.maximum(ZERO_TOL * zero_scale[:, None], np.where(np.isfinite(ca), ca, 0.0))
    with np.errstate(invalid="ignore"):
        rel = np.where(np.isnan(ce), 0.0, ce / thr)
    score = np.where(np.isfinite(ca), ce + ca, ce)
    kmin = np.argmin(np.where(np.isnan(score), np.inf, score), axis=1)
    e_min = ce[np.arange(N), kmin]
    w_min = cw[np.arange(N), kmin]
    rmin = np.min(rel, axis=1)
    close |= np.abs(rmin) <= _SAFETY
    # the values themselves are known to about 1e-8 cond(V) ||Z|| where |Z| is large against its
    # Hermitian part (a lightly damped mode, a pole near z = 1): a margin within that goes the gate's way
    a_min = ca[np.arange(N), kmin]
    close |= np.abs(e_min) <= _VALUE_TOL * modal.cond[cells] * np.where(np.isfinite(a_min), a_min, np.inf)
    return {
        "negative": rmin < -1.0,
        "zero": rmin <= 1.0,
        "eps": e_min,
        "omega": w_min,
        "close": close,
    }


def _gate_cell(system: System, transitions: Any) -> tuple[tuple[str, float, float, bool, bool], Any]:
    """One cell the gate's own way: :func:`teleop.sim.sampled.nport_exact` and the own loop's
    spectral radius; returns its map entries and the devices' linearized steps used."""
    ex, hidden, used = nport_exact(system, transitions[0])
    step = LinearStep(compile_plan(system), transitions[1])
    own = float(_radius(step.matrix()[None])[0])
    v = ex.verdict if ex.verdict in VERDICTS else "unstable"
    if hidden > 1.0 + HIDDEN_TOL or own > 1.0 + RHO_TOL:
        v = "unstable"
    omega = float(theta_of(ex.omega_margin)) / system.scenario.dt
    rhp = bool(ex.extra.get("network_rhp_pole", False))
    return (v, ex.damping_margin, omega, ex.terminated_stable, rhp), (used, step.transitions)


def sampled_map(
    scn: Scenario,
    keys: Sequence[str],
    axes: Sequence[np.ndarray],
    progress: Callable[[int, int], None] | None = None,
    *,
    substitute: bool = True,
) -> MapResult:
    """The ``sampled`` basis map of a sweep of controller ``keys`` over ``axes`` (module docstring):
    per cell the gate's sampled verdict (``inconclusive`` counted as ``unstable``), damping margin,
    where it is attained (rad/s), the unit-damper loop's stability and whether ``Z'`` has an RHP
    pole. ``extra["gate_cells"]``: how many cells went the gate's own per-cell way."""
    shape = tuple(int(np.size(v)) for v in axes)
    N = int(np.prod(shape))
    linearized: dict = {}
    steps = cell_steps(scn, keys, axes, linearized, substitute=substitute)
    if steps is None:
        return per_cell_map(scn, keys, axes, progress)
    if progress is not None:  # told monotonically: the batch's cells, then those decided one by one
        outer, seen = progress, [0]

        def progress(done: int, total: int) -> None:
            seen[0] = max(seen[0], done)
            outer(seen[0], total)

        progress(0, N)
    ports = tuple(int(m) for m in steps.system.port_sizes)
    dt = steps.system.scenario.dt
    own = _radius(steps.own)
    full = _radius(steps.a)
    grows = (own > 1.0 + RHO_TOL) | (full > 1.0 + HIDDEN_TOL)
    # near a threshold: the gate's own way (a free mode's Jordan block at z = 1 leaves A's radius
    # ~1e-9 above 1 by rounding, and ~1e-8 apart under a 1e-16 change: a band of 10x on A's)
    gate = ((own > 1.0 + RHO_TOL / _SAFETY) & (own <= 1.0 + RHO_TOL * _SAFETY)) | (
        (full > 1.0 + HIDDEN_TOL / 10.0) & (full <= 1.0 + HIDDEN_TOL * 10.0)
    )
    verdict = np.full(N, "unstable", dtype=object)
    margin, omega = np.full(N, np.nan), np.full(N, np.nan)
    term, rhp = np.zeros(N, dtype=bool), np.zeros(N, dtype=bool)
    grid_points = 0
    if len(ports) <= 3:
        modal = _Modal(steps, ports)
        gate |= modal.bad
        rhp = modal.net_rhp.copy()
        loop_rhp, loop_close = _rhp(_loop_poles(modal.az, modal.bz, modal.cz, modal.dz, np.ones(N)))
        gate |= loop_close
        term = ~loop_rhp
        cells = np.flatnonzero(~gate)
        res = _margins(modal, cells, None if progress is None else (lambda k: progress(k, N)))
        grid_points = int(res["grid_points"])
        gate[cells[res["close"]]] = True
        e_min, neg, zero = res["eps"], res["negative"], res["zero"]
        v = np.where(neg | ~term[cells], "unstable", np.where(zero, "marginal", "stable")).astype(object)
        m = np.where(v == "marginal", 0.0, e_min)
        # the largest eps with Z - eps I absolutely stable: -inf where the damped loop is unstable
        check = np.isfinite(m) & (~term[cells] | (m < 0))
        if check.any():
            r = 1.0 - np.minimum(m[check], 0.0)
            sub = cells[check]
            damped, dclose = _rhp(_loop_poles(modal.az[sub], modal.bz[sub], modal.cz[sub], modal.dz[sub], r))
            m[check] = np.where(damped, -np.inf, m[check])
            gate[sub[dclose]] = True
        verdict[cells], margin[cells] = v, m
        omega[cells] = theta_of(res["omega"]) / dt
    else:
        gate[:] = True
    verdict[grows] = "unstable"
    todo = np.flatnonzero(gate)
    if todo.size:
        values = [np.asarray(v, dtype=float) for v in axes]
        for j, cell in enumerate(todo):
            idx = np.unravel_index(int(cell), shape)
            system = _cell_system(scn, keys, [v[i] for v, i in zip(values, idx, strict=True)], linearized)
            out, _ = _gate_cell(system, steps.transitions)
            verdict[cell], margin[cell], omega[cell], term[cell], rhp[cell] = out
            if progress is not None:
                progress(min(N - todo.size + j + 1, N), N)
    if progress is not None:
        progress(N, N)
    extra = {
        "basis": "sampled",
        "gate_cells": int(todo.size),
        "built_cells": steps.built,
        "substituted": steps.substituted,
    }
    return MapResult(
        verdict.astype(str).reshape(shape),
        margin.reshape(shape),
        omega.reshape(shape),
        term.reshape(shape),
        rhp.reshape(shape),
        grid_points,
        extra,
    )


def per_cell_map(
    scn: Scenario,
    keys: Sequence[str],
    axes: Sequence[np.ndarray],
    progress: Callable[[int, int], None] | None = None,
) -> MapResult:
    """The ``sampled`` map cell by cell, the gate's own way: for keys outside ``[controller]``
    (``dt``, devices, hardware: every cell's devices linearized, each distinct one once) and for
    cells whose steps differ in size (a delay axis; the devices' linearized steps then shared)."""
    values = [np.asarray(v, dtype=float) for v in axes]
    shape = tuple(v.size for v in values)
    cells = int(np.prod(shape))
    verdict = np.empty(shape, dtype=object)
    margin, omega = np.zeros(shape), np.zeros(shape)
    term, rhp = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    linearized: dict[tuple, Any] = {}
    # the swept gains change only the law: the devices' linearized steps are the same in every cell
    reuse = all(k.startswith("controller.") for k in keys)
    transitions: Any = (None, None)
    for i, idx in enumerate(np.ndindex(shape)):
        cell = _cell_system(scn, keys, [v[j] for v, j in zip(values, idx, strict=True)], linearized)
        out, used = _gate_cell(cell, transitions)
        verdict[idx], margin[idx], omega[idx], term[idx], rhp[idx] = out
        transitions = used if reuse else (None, None)
        if progress is not None:
            progress(i + 1, cells)
    extra = {"basis": "sampled", "gate_cells": cells}
    return MapResult(verdict.astype(str), margin, omega, term, rhp, 0, extra)
