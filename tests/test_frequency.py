"""Refinement of minima over frequency: golden section and the batched zoom, on functions whose
minimizers are known by hand."""

from __future__ import annotations

import numpy as np

from analysis.frequency import refine_minima, zoom_minima


def _dips(w: np.ndarray) -> np.ndarray:
    """Two smooth dips in log w: minima at w = 3 (value -1) and w = 40 (value -0.5), by construction."""
    x = np.log(w)
    return np.minimum((x - np.log(3.0)) ** 2 - 1.0, 2.0 * (x - np.log(40.0)) ** 2 - 0.5)


def test_zoom_finds_the_known_minima_at_least_as_well_as_golden_section() -> None:
    grid = np.geomspace(0.1, 1000.0, 60)
    vals = _dips(grid)
    calls: list[int] = []

    def f(w: np.ndarray) -> np.ndarray:
        calls.append(w.size)
        return _dips(w)

    wz, vz = zoom_minima(f, grid, vals, levels=5)
    assert len(calls) == 5  # one call per level, every minimum at once
    wg, vg = refine_minima(_dips, grid, vals, iters=14)
    np.testing.assert_allclose(wz, [3.0, 40.0], rtol=1e-4)
    assert np.all(vz <= vg + 1e-15)  # finer final bracket than 14 golden-section steps
    np.testing.assert_allclose(vz, [-1.0, -0.5], atol=1e-8)
    assert np.all(np.abs(np.log(wz / [3.0, 40.0])) <= np.abs(np.log(wg / [3.0, 40.0])) + 1e-6)


def test_zoom_never_reports_worse_than_the_grid_and_handles_edges() -> None:
    grid = np.array([1.0, 2.0, 3.0, 4.0])
    vals = np.array([3.0, 1.0, 2.0, 0.5])  # interior minimum at 2; the end point 4 is not refined
    w, v = zoom_minima(lambda x: np.full(x.shape, 5.0), grid, vals)  # f worse everywhere
    assert w.tolist() == [2.0] and v.tolist() == [1.0]
    w, v = zoom_minima(np.log, np.array([1.0, 2.0, 3.0]), np.array([0.0, 1.0, 2.0]))
    assert w.size == 0 and v.size == 0
