"""Frequency grids that know the poles, and refinement of minima over frequency.

A sweep over ``omega`` must not miss a narrow violation band. :func:`frequency_grid` places a
log-spaced base grid over a range derived from the network's pole and zero magnitudes, adds
dense clusters around every characteristic frequency (where lightly damped resonances make
narrow features), and includes very low and very high end points that stand in for
``s -> 0`` and ``s -> infinity`` (the criteria treat those limits analytically where the
network is rational). A delay ``exp(-s T)`` makes the values nearly periodic in ``omega`` with
period ``2 pi / T``, with a dip per period that a log grid misses: :func:`delay_grid` adds points
across every period (near its multiples ``k 2 pi / T`` densest) up to the band edge.
:func:`refine_minima` then polishes every local minimum of a vectorized function with a batched
golden-section search in ``log omega``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = [
    "IMAG_FLOOR",
    "pole_frequencies",
    "pole_condition",
    "base_range",
    "frequency_grid",
    "delay_grid",
    "refine_minima",
    "zoom_minima",
    "minimize_over_frequency",
]

_CLUSTER = np.concatenate([-np.logspace(-6, -0.5, 12)[::-1], [0.0], np.logspace(-6, -0.5, 12)])


IMAG_FLOOR = 1e-3
"""A pole's imaginary part counts as a frequency of its own only when it is at least this fraction
of the pole's magnitude (:func:`pole_frequencies`)."""


def pole_frequencies(p: np.ndarray) -> np.ndarray:
    """The characteristic frequencies of poles (or zeros) ``p`` along the last axis: ``|p|`` and
    ``|Im p|`` concatenated, ``NaN`` where ``|Im p| < IMAG_FLOOR |p|``.

    A resonance sits near ``|Im p|`` only for a pole whose imaginary part is comparable with its
    magnitude; below ``1e-3 |p|`` (damping ratio above ``0.9999995``) ``|Im p|`` marks no feature, and
    is where rounding puts a real pole's cluster (three equal filter poles come out ``+-1.9e-13 j``),
    which as a frequency would stretch a grid's band down to ``1e-17 rad/s``.
    """
    p = np.asarray(p, dtype=complex)
    mag, im = np.abs(p), np.abs(p.imag)
    return np.concatenate([mag, np.where(im >= IMAG_FLOOR * mag, im, np.nan)], axis=-1)


def pole_condition(poles: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``kappa(omega) = max(1, max_p |p| / |j omega - p|)``: how much evaluating a rational function at
    ``s = j omega`` amplifies its realization's rounding next to its poles ``p``.

    ``poles`` ``(..., k)`` (``NaN`` entries are ignored: padding of a batch), ``omega`` ``(..., F)``
    with the same leading axes (or none); returns ``(..., F)``. At relative distance ``delta`` from a
    simple pole the relative rounding is about ``eps / delta``.
    """
    p = np.asarray(poles, dtype=complex)
    w = np.asarray(omega, dtype=float)
    if p.shape[-1] == 0:
        return np.ones(w.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.abs(p[..., None, :]) / np.abs(1j * w[..., None] - p[..., None, :])
    k = np.where(np.isnan(p[..., None, :]), 0.0, np.nan_to_num(k, nan=np.inf))
    return np.maximum(1.0, np.max(k, axis=-1))


def base_range(
    char_freqs: np.ndarray | None = None,
    *,
    decades_beyond: float = 4.0,
    default_range: tuple[float, float] = (1e-3, 1e4),
) -> tuple[float, float]:
    """The base band of :func:`frequency_grid` (rad/s): ``decades_beyond`` decades beyond the
    outermost characteristic frequency, and at least ``default_range``."""
    c = np.asarray(char_freqs if char_freqs is not None else [], dtype=float)
    c = c[np.isfinite(c) & (c > 0)]
    if not c.size:
        return default_range
    return min(c.min() / 10**decades_beyond, default_range[0]), max(
        c.max() * 10**decades_beyond, default_range[1]
    )


def frequency_grid(
    char_freqs: np.ndarray | None = None,
    *,
    points: int = 400,
    decades_beyond: float = 4.0,
    default_range: tuple[float, float] = (1e-3, 1e4),
    extremes: float = 1e6,
) -> np.ndarray:
    """A sorted grid of positive frequencies (rad/s) designed around ``char_freqs``.

    Parameters
    ----------
    char_freqs
        Magnitudes of poles, zeros and other characteristic frequencies (rad/s).
    points
        Points of the log-spaced base grid.
    decades_beyond
        How far the base grid extends below the smallest and above the largest
        characteristic frequency.
    default_range
        Base range when no characteristic frequency is known.
    extremes
        Factor beyond the base range of the two end points standing in for 0 and infinity.

    Returns
    -------
    numpy.ndarray
        Strictly increasing positive frequencies.
    """
    c = np.asarray(char_freqs if char_freqs is not None else [], dtype=float)
    c = c[np.isfinite(c) & (c > 0)]
    lo, hi = base_range(c, decades_beyond=decades_beyond, default_range=default_range)
    base = np.logspace(np.log10(lo), np.log10(hi), points)
    clusters = (c[:, None] * 10.0 ** _CLUSTER[None, :]).ravel() if c.size else np.zeros(0)
    grid = np.concatenate([[lo / extremes], base, clusters, [hi * extremes]])
    grid = np.unique(grid[grid > 0])
    # drop points that sit exactly on a characteristic frequency (possible jw-axis poles)
    if c.size:
        keep = np.all(np.abs(grid[:, None] - c[None, :]) > 1e-12 * c[None, :], axis=1)
        grid = grid[keep]
    return grid


_PHASES = np.concatenate([np.linspace(0.0, 1.0, 8, endpoint=False), [0.01, 0.03, 0.97, 0.99]])


def delay_grid(
    delays: np.ndarray,
    band: tuple[float, float],
    *,
    dense_periods: int = 48,
    per_decade: int = 24,
) -> np.ndarray:
    """Frequencies (rad/s) that resolve the periodic structure delays put into ``Z(j omega)``.

    For each distinct delay ``T > 0`` (period ``P = 2 pi / T``), every period ``[k P, (k+1) P]``
    with ``k < dense_periods``, and beyond that ``per_decade`` periods per decade of ``k`` up to
    the band's upper edge, each sampled at 8 equally spaced phases and at 1 % and 3 % on either
    side of its multiple ``k P`` (where the dips sit). Between the sampled periods far out the
    values repeat nearly exactly (the delayed terms dominate less and less), so a log-spaced
    subset of periods follows the trend of the dips. Points outside ``band`` are dropped.

    Parameters
    ----------
    delays
        Delays in seconds (any shape; zeros and repeats ignored).
    band
        ``(lo, hi)`` of the grid the points join.
    dense_periods, per_decade
        See above.
    """
    t = np.unique(np.asarray(delays, dtype=float).ravel())
    t = t[np.isfinite(t) & (t > 0)]
    lo, hi = band
    out = [np.zeros(0)]
    for tk in t:
        period = 2.0 * np.pi / tk
        kmax = int(hi // period)
        if kmax < 0:
            continue
        ks = np.arange(min(dense_periods, kmax + 1))
        if kmax >= dense_periods:
            far = np.geomspace(
                dense_periods, kmax + 1, max(2, int(per_decade * np.log10((kmax + 1) / dense_periods)))
            )
            ks = np.unique(np.concatenate([ks, np.round(far).astype(int)]))
        w = ((ks[:, None] + _PHASES[None, :]) * period).ravel()
        out.append(w[(w >= lo) & (w <= hi) & (w > 0)])
    return np.unique(np.concatenate(out))


def _brackets(grid: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Indices of the interior local minima of ``v`` and their brackets ``[log grid[k-1], log grid[k+1]]``."""
    interior = np.flatnonzero((v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:])) + 1
    return interior, np.log(grid[interior - 1]), np.log(grid[interior + 1])


def refine_minima(
    f: Callable[[np.ndarray], np.ndarray],
    grid: np.ndarray,
    values: np.ndarray,
    *,
    iters: int = 48,
) -> tuple[np.ndarray, np.ndarray]:
    """Polish every local minimum of ``values`` over ``grid`` by golden section in ``log omega``.

    Parameters
    ----------
    f
        Vectorized function of frequency: ``f(omega (k,)) -> (k,)``.
    grid, values
        Sorted frequencies and the function values there.
    iters
        Golden-section iterations (each shrinks the bracket by 0.618).

    Returns
    -------
    (omega, value)
        Refined minimizers and their values (one per interior local minimum; end points are
        kept as they are).
    """
    v = np.asarray(values, dtype=float)
    if grid.size < 3:
        return grid.copy(), v.copy()
    interior, a, b = _brackets(grid, v)
    if interior.size == 0:
        return np.zeros(0), np.zeros(0)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    x1 = b - g * (b - a)
    x2 = a + g * (b - a)
    f1 = f(np.exp(x1))
    f2 = f(np.exp(x2))
    for _ in range(iters):
        left = f1 <= f2
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x2n = np.where(left, x1, a + g * (b - a))
        x1n = np.where(left, b - g * (b - a), x2)
        new = np.where(left, x1n, x2n)
        fn = f(np.exp(new))
        f1, f2 = np.where(left, fn, f2), np.where(left, f1, fn)
        x1, x2 = x1n, x2n
    xs = np.where(f1 <= f2, x1, x2)
    fs = np.minimum(f1, f2)
    # never report worse than the grid point we started from
    better = fs <= v[interior]
    return np.where(better, np.exp(xs), grid[interior]), np.where(better, fs, v[interior])


def zoom_minima(
    f: Callable[[np.ndarray], np.ndarray],
    grid: np.ndarray,
    values: np.ndarray,
    *,
    levels: int = 4,
    points: int = 15,
) -> tuple[np.ndarray, np.ndarray]:
    """Polish every local minimum of ``values`` over ``grid`` by nested dense sampling in ``log omega``.

    The batched counterpart of :func:`refine_minima` for expensive, per-call-heavy ``f``: each
    level evaluates ``points`` equally spaced interior points of every bracket in *one* call of
    ``f`` and keeps the two neighbours of the best one as the next bracket (shrinking it by
    ``(points + 1) / 2``), so ``levels`` calls replace the sequential golden-section steps. Same
    assumption (``f`` unimodal on each bracket ``[grid[k - 1], grid[k + 1]]``), same contract.

    Parameters
    ----------
    f
        Vectorized function of frequency: ``f(omega (k,)) -> (k,)``.
    grid, values
        Sorted frequencies and the function values there.
    levels, points
        Zoom levels and samples per bracket and level; the final bracket is
        ``(2 / (points + 1)) ** levels`` of the first (``4`` x ``15``: ``2.4e-4``, finer than 14
        golden-section steps, ``1.2e-3``).

    Returns
    -------
    (omega, value)
        Refined minimizers and their values (one per interior local minimum), never worse than
        the grid point each started from.
    """
    v = np.asarray(values, dtype=float)
    if grid.size < 3:
        return grid.copy(), v.copy()
    interior, a, b = _brackets(grid, v)
    if interior.size == 0:
        return np.zeros(0), np.zeros(0)
    best_x, best_f = np.log(grid[interior]), v[interior].copy()
    t = np.arange(1, points + 1) / (points + 1.0)
    rows = np.arange(interior.size)
    for _ in range(levels):
        xs = a[:, None] + (b - a)[:, None] * t[None, :]  # (k, points)
        fs = np.asarray(f(np.exp(xs.ravel())), dtype=float).reshape(xs.shape)
        j = np.argmin(np.where(np.isnan(fs), np.inf, fs), axis=1)
        fj = fs[rows, j]
        better = fj < best_f
        best_x, best_f = np.where(better, xs[rows, j], best_x), np.where(better, fj, best_f)
        lo = np.where(j > 0, xs[rows, np.maximum(j - 1, 0)], a)
        hi = np.where(j < points - 1, xs[rows, np.minimum(j + 1, points - 1)], b)
        a, b = lo, hi
    return np.exp(best_x), best_f


def minimize_over_frequency(
    f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray
) -> tuple[float, float, np.ndarray]:
    """Global minimum over ``grid`` of a vectorized ``f``, with every local minimum refined.

    Returns
    -------
    (omega_min, f_min, values_on_grid)
    """
    vals = np.asarray(f(grid), dtype=float)
    w_ref, v_ref = refine_minima(f, grid, vals)
    allw = np.concatenate([grid, w_ref])
    allv = np.concatenate([vals, v_ref])
    k = int(np.nanargmin(allv))
    return float(allw[k]), float(allv[k]), vals
