"""The cells of a sweep: one control law per combination of swept scenario values.

:func:`sweep_laws` builds every cell's law from the scenario tree with the cell's values set
(``--set`` semantics), one at a time. :func:`sweep_stack` gives the same cells as one
:class:`~teleop.design.maps.CellStack` without building a law per cell where the two swept keys
enter the law's realization separately (disjoint entries, e.g. one robot's ``Kp`` and ``Kv``):
the laws along each axis (``n1 + n2`` of them) are built and each cell takes every realization
entry from the probe of the axis that entry depends on, which is bitwise what the cell's own law
would give. The structure is checked on the probes (no entry may depend on both keys, states,
delays and force channels must agree) and confirmed on cells built directly (the far corner and
random ones); otherwise, and for one axis or keys outside ``[controller]``, every cell is built.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.errors import GainError
from controllers.linear import LinearLaw
from controllers.registry import build_law
from teleop.design.maps import CellStack
from teleop.errors import UserError
from teleop.scenario import Scenario, apply_overrides, validate

__all__ = ["cell_law", "sweep_laws", "sweep_stack"]

_CHECKED_CELLS = 4  # cells built directly to confirm a stack assembled from probes (plus the corner)


def cell_law(scn: Scenario, keys: Sequence[str], values: Sequence[float], sizes: Sequence[int]) -> LinearLaw:
    """The law of one cell: the scenario tree with ``keys`` set to ``values`` (bad values: UserError)."""
    sets = [f"{k}={float(v)!r}" for k, v in zip(keys, values, strict=True)]
    raw, _ = apply_overrides(scn.raw, sets)
    if not all(k.startswith("controller.") for k in keys):
        cell = validate(raw, path=scn.path)
        if cell.devices != scn.devices:
            raise UserError(f"--grid {keys[0]}: sweeping device keys is not supported")
    try:
        return build_law(raw["controller"], sizes)
    except GainError as exc:
        raise UserError(f"{exc} (at {', '.join(sets)})") from None


def sweep_laws(
    scn: Scenario, keys: Sequence[str], axes: Sequence[np.ndarray], sizes: Sequence[int]
) -> list[LinearLaw]:
    """One law per cell, C order over ``axes`` (the values of each key)."""
    mesh = np.meshgrid(*axes, indexing="ij")
    cells = np.stack([m.ravel() for m in mesh], axis=1)
    return [cell_law(scn, keys, vals, sizes) for vals in cells]


def _arrays(law: LinearLaw) -> tuple[np.ndarray, ...]:
    r = law.realization()
    return r.a, r.b, r.c, r.d


def _assemble(
    scn: Scenario, keys: Sequence[str], axes: Sequence[np.ndarray], sizes: Sequence[int]
) -> CellStack | None:
    """The stack of a two-key sweep from the laws along each axis, or ``None`` when it does not apply."""
    v, w = (np.asarray(a, dtype=float) for a in axes)
    rows = [cell_law(scn, keys, (x, w[0]), sizes) for x in v]  # (v_i, w_0)
    cols = [cell_law(scn, keys, (v[0], y), sizes) for y in w]  # (v_0, w_j)
    probes = rows + cols
    reals = [law.realization() for law in probes]
    if any(np.any(r.delays != 0) or r.delays.size != 1 for r in reals):
        return None  # delayed cells need their laws (argument principle per cell)
    if len({law.has_force_channel for law in probes}) != 1:
        return None
    per_row = [_arrays(law) for law in rows]
    per_col = [_arrays(law) for law in cols]
    if any(x.shape != y.shape for p in per_row + per_col for x, y in zip(p, per_row[0], strict=True)):
        return None
    n1, n2 = v.size, w.size
    out = []
    dep = []
    for k in range(4):
        xr = np.stack([p[k] for p in per_row])  # (n1, ...)
        xc = np.stack([p[k] for p in per_col])  # (n2, ...)
        x0 = xr[0]
        dr = np.any(xr != x0, axis=0)
        dc = np.any(xc != x0, axis=0)
        if np.any(dr & dc) or not np.array_equal(xc[0], x0):
            return None
        full = np.where(dr, xr[:, None], np.where(dc, xc[None, :], x0))  # (n1, n2, ...)
        out.append(full.reshape((n1 * n2,) + x0.shape))
        dep.append((bool(dr.any()), bool(dc.any())))
    a_row, a_col = dep[0]
    chars_row = [law.characteristic_frequencies() for law in rows]
    chars_col = [law.characteristic_frequencies() for law in cols]
    if a_row and a_col:
        return None
    ch = [
        chars_row[i] if a_row else chars_col[j] if a_col else chars_row[0]
        for i in range(n1)
        for j in range(n2)
    ]
    a, b, c, d = out
    stack = CellStack(
        a,
        b,
        c,
        d,
        np.zeros((n1 * n2, 1)),
        probes[0].has_force_channel,
        tuple(int(m) for m in probes[0].ports),
        tuple(ch),
        None,
    )
    # confirm on cells built directly: the far corner and a few at random (fixed seed)
    rng = np.random.default_rng(0)
    picks = {(n1 - 1, n2 - 1)} | {
        (int(i), int(j))
        for i, j in zip(rng.integers(0, n1, _CHECKED_CELLS), rng.integers(0, n2, _CHECKED_CELLS), strict=True)
    }
    for i, j in sorted(picks):
        law = cell_law(scn, keys, (v[i], w[j]), sizes)
        cell = i * n2 + j
        got = (a[cell], b[cell], c[cell], d[cell])
        if not all(np.array_equal(x, y) for x, y in zip(_arrays(law), got, strict=True)):
            return None
        if not np.array_equal(law.characteristic_frequencies(), ch[cell]):
            return None
    return stack


def sweep_stack(
    scn: Scenario, keys: Sequence[str], axes: Sequence[np.ndarray], sizes: Sequence[int]
) -> CellStack:
    """Every cell of the sweep as one :class:`CellStack` (see the module docstring)."""
    if len(keys) == 2 and all(k.startswith("controller.") for k in keys):
        stack = _assemble(scn, keys, axes, sizes)
        if stack is not None:
            return stack
    return CellStack.of(sweep_laws(scn, keys, axes, sizes))
