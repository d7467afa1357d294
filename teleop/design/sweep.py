"""Stability maps of a scenario over one or two of its keys: the axes, one law per cell, the map.

Keys are the dotted keys of ``--set`` with list entries by index: ``controller.Kp.1`` is master 2's
position gain of a PEB law (``Kp = [m1, m2, s]``), ``controller.alpha``, ``controller.delay``,
``controller.Bd.0``. A sweep varies controller keys over the scenario's devices (linearized once);
a key outside ``[controller]`` is validated per cell and must leave the devices unchanged
(terminations do not enter an absolute-stability verdict, so the map is constant along them).

:func:`sweep` computes (:class:`SweepResult`); :func:`teleop.design.plots.sweep_plot` draws it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from analysis.exact import ExactResult, absolute_stability
from analysis.hardware import HardwareResult
from analysis.results import jsonable
from controllers.errors import GainError
from controllers.linear import LinearLaw
from controllers.registry import build_law
from teleop.design.maps import CELLS_PER_BLOCK, VERDICTS, CellStack, MapResult, stability_map
from teleop.errors import UserError
from teleop.limits import (
    SWEEP_BYTES_PER_CELL_FREQUENCY,
    SWEEP_BYTES_PER_VALUE,
    SWEEP_FREQUENCIES,
    check_job,
)
from teleop.pipeline import build, load
from teleop.scenario import Scenario, apply_overrides, validate

__all__ = [
    "BASES",
    "basis_result",
    "Axis",
    "SweepResult",
    "parse_grid",
    "key_value",
    "unit_of",
    "check_basis",
    "setting",
    "cell_law",
    "sweep_laws",
    "sweep_stack",
    "sweep",
]

BASES: tuple[str, ...] = ("continuous", "sampled", "hardware")
"""The bases a sweep or a design can be decided on (docs/conventions.md, "Sampled data"):
``continuous`` (the papers' idealization, batched over cells), ``sampled`` (the discrete n-port as
simulated at the scenario's ``dt``, the gate's sampled verdict: :mod:`teleop.design.sampled_map`,
batched over cells for controller keys) and ``hardware`` (the continuous devices around the sampled
law, passive at their ports: :func:`teleop.sim.hardware_basis.hardware_check`, the verdict
``teleop check`` reports as ``hardware``; :mod:`teleop.design.hardware_map`)."""

_CONFIRM = 4  # random cells built directly to confirm an assembled stack (besides the far corner)
_UNITS = {
    "Kp": "N/m",
    "Kv": "N s/m",
    "Bd": "N s/m",
    "alpha": "-",
    "delay": "s",
    "dt": "s",
    "velocity_cutoff": "rad/s",
}


@dataclass(frozen=True, eq=False)
class Axis:
    """One swept key: its name and values."""

    key: str
    values: np.ndarray

    @property
    def unit(self) -> str:
        return unit_of(self.key)


def parse_grid(text: str) -> Axis:
    """``"controller.Kp.1=0.5:100:50"`` -> an :class:`Axis` of 50 values from 0.5 to 100.

    Raises
    ------
    UserError
        Not ``KEY=LO:HI:N`` with finite bounds and ``N >= 2``.
    """
    key, sep, rng = text.partition("=")
    parts = rng.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise UserError(f"--grid {text}: expected KEY=LO:HI:N") from None
    if not sep or not key.strip() or len(parts) != 3 or n < 2 or not (np.isfinite(lo) and np.isfinite(hi)):
        raise UserError(f"--grid {text}: expected KEY=LO:HI:N with N >= 2")
    check_job(
        f"{n} grid points",
        "--grid",
        memory=float(n) * SWEEP_FREQUENCIES * SWEEP_BYTES_PER_VALUE,
        lower="use fewer grid points",
    )
    return Axis(key.strip(), np.linspace(lo, hi, n))


def key_value(raw: dict[str, Any], key: str) -> float | None:
    """The number at a dotted key of the scenario tree (``None`` when absent or not a number)."""
    node: Any = raw
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return float(node) if isinstance(node, (int, float)) and not isinstance(node, bool) else None


def unit_of(key: str) -> str:
    """The unit of a key, from its name (``controller.Kp.1`` -> ``N/m``); ``SI`` when unknown."""
    for part in reversed(key.split(".")):
        if part in _UNITS:
            return _UNITS[part]
    return "SI"


def setting(key: str, value: float) -> str:
    """The ``--set`` line ``KEY=VALUE`` (the value written exactly)."""
    return f"{key}={value!r}"


def cell_law(scn: Scenario, axes: Sequence[Axis], values: Sequence[float], sizes: Sequence[int]) -> LinearLaw:
    """The law of one cell: the scenario tree with each axis' key set to its value (bad values: UserError)."""
    sets = [setting(a.key, float(v)) for a, v in zip(axes, values, strict=True)]
    raw, _ = apply_overrides(scn.raw, sets)
    if not all(a.key.startswith("controller.") for a in axes):
        cell = validate(raw, path=scn.path)
        if cell.devices != scn.devices:
            raise UserError(f"--grid {axes[0].key}: sweeping device keys is not supported")
    try:
        return build_law(raw["controller"], sizes)
    except GainError as exc:
        raise UserError(f"{exc} (at {', '.join(sets)})") from None


def sweep_laws(scn: Scenario, axes: Sequence[Axis], sizes: Sequence[int]) -> list[LinearLaw]:
    """One law per cell (C order over ``axes``), each from the scenario tree with the cell's values set."""
    mesh = np.meshgrid(*[a.values for a in axes], indexing="ij")
    cells = np.stack([m.ravel() for m in mesh], axis=1)
    return [cell_law(scn, axes, vals, sizes) for vals in cells]


def _arrays(law: LinearLaw) -> tuple[np.ndarray, ...]:
    r = law.realization()
    return r.a, r.b, r.c, r.d


def _assembled(scn: Scenario, axes: Sequence[Axis], sizes: Sequence[int]) -> CellStack | None:
    """The stack of a two-key sweep from the laws along each axis, or ``None`` where that does not apply.

    Each realization entry either stays at its value in the first cell, or varies along one axis
    only (then every cell takes it from the probe law of its row or column): bitwise the entry the
    cell's own law has. Checked on the probes, confirmed on cells built directly.
    """
    v, w = axes[0].values, axes[1].values
    rows = [cell_law(scn, axes, (x, w[0]), sizes) for x in v]  # (v_i, w_0)
    cols = [cell_law(scn, axes, (v[0], y), sizes) for y in w]  # (v_0, w_j)
    probes = rows + cols
    reals = [law.realization() for law in probes]
    if any(np.any(r.delays != 0) for r in reals):
        return None  # cells with delays need their laws (the argument principle per cell)
    if len({law.has_force_channel for law in probes}) != 1:
        return None
    per_row = [(r.a, r.b, r.c, r.d) for r in reals[: len(rows)]]
    per_col = [(r.a, r.b, r.c, r.d) for r in reals[len(rows) :]]
    ref = per_row[0]
    if any(x.shape != y.shape for p in per_row + per_col for x, y in zip(p, ref, strict=True)):
        return None
    n1, n2 = v.size, w.size
    full: list[np.ndarray] = []
    along: list[tuple[bool, bool]] = []
    for k in range(4):
        xr = np.stack([p[k] for p in per_row])  # (n1, ...)
        xc = np.stack([p[k] for p in per_col])  # (n2, ...)
        dr, dc = np.any(xr != xr[0], axis=0), np.any(xc != xr[0], axis=0)
        if np.any(dr & dc):
            return None  # an entry depends on both keys
        cell = np.where(dr, xr[:, None], np.where(dc, xc[None, :], xr[0]))  # (n1, n2, ...)
        full.append(cell.reshape((n1 * n2,) + xr.shape[1:]))
        along.append((bool(dr.any()), bool(dc.any())))
    a_row, a_col = along[0]  # the law's poles (its characteristic frequencies) follow its state matrix
    if a_row and a_col:
        return None
    chars_row = [law.characteristic_frequencies() for law in rows]
    chars_col = [law.characteristic_frequencies() for law in cols]
    chars = tuple(
        chars_row[i] if a_row else chars_col[j] if a_col else chars_row[0]
        for i in range(n1)
        for j in range(n2)
    )
    a, b, c, d = full
    ports = tuple(int(m) for m in probes[0].ports)
    stack = CellStack(a, b, c, d, np.zeros((n1 * n2, c.shape[1])), probes[0].has_force_channel, ports, chars)
    rng = np.random.default_rng(0)
    picks = {(n1 - 1, n2 - 1)} | set(
        zip(rng.integers(0, n1, _CONFIRM).tolist(), rng.integers(0, n2, _CONFIRM).tolist(), strict=True)
    )
    for i, j in sorted(picks):  # the far corner and a few cells at random, built directly
        law, cell = cell_law(scn, axes, (v[i], w[j]), sizes), i * n2 + j
        if not all(np.array_equal(x, y[cell]) for x, y in zip(_arrays(law), full, strict=True)):
            return None
        if not np.array_equal(law.characteristic_frequencies(), chars[cell]):
            return None
    return stack


def sweep_stack(scn: Scenario, axes: Sequence[Axis], sizes: Sequence[int]) -> CellStack:
    """Every cell of the sweep as one :class:`~teleop.design.maps.CellStack`.

    Two controller keys that enter the law's realization in separate entries (one robot's ``Kp``
    and ``Kv``, say) are substituted into it: only the ``n1 + n2`` laws along the axes are built
    (:func:`_assembled`). Otherwise (one axis, other keys, delays, an entry depending on both)
    every cell's law is built (:func:`sweep_laws`). A cell's gains are validated by the law when
    it is built, so an assembled stack validates each axis value (with the other axis at its first
    value) rather than every combination.
    """
    if len(axes) == 2 and all(a.key.startswith("controller.") for a in axes):
        stack = _assembled(scn, axes, sizes)
        if stack is not None:
            return stack
    return CellStack.of(sweep_laws(scn, axes, sizes))


@dataclass(frozen=True, eq=False)
class SweepResult:
    """A stability map of one scenario (:func:`sweep`).

    Attributes
    ----------
    scenario
        The scenario's name.
    axes
        The swept keys.
    map
        Verdict, damping margin and the rest per cell (:class:`teleop.design.maps.MapResult`).
    nominal
        The scenario's own value of each key (``None`` where it has none).
    elapsed
        Wall time of the sweep (s).
    basis
        ``"continuous"``, ``"sampled"`` or ``"hardware"`` (then the verdicts are
        :data:`teleop.design.hardware_map.HARDWARE_VERDICTS` and the margin is the damping to spare).
    """

    scenario: str
    axes: tuple[Axis, ...]
    map: MapResult
    nominal: tuple[float | None, ...]
    elapsed: float
    basis: str = "continuous"

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(a.values.size for a in self.axes)

    @property
    def verdicts(self) -> tuple[str, ...]:
        """The verdicts a cell of this basis can have, from best to worst."""
        if self.basis == "hardware":
            from teleop.design.hardware_map import HARDWARE_VERDICTS

            return HARDWARE_VERDICTS
        return VERDICTS

    def counts(self) -> dict[str, int]:
        """How many cells have each verdict."""
        return {v: int(np.sum(self.map.verdict == v)) for v in self.verdicts}

    def best(self) -> tuple[float, tuple[tuple[str, float], ...]]:
        """The largest damping margin of the map and the ``(key, value)`` pairs of its cell (a cell
        without a margin, ``NaN``: a hardware cell outside its model, counts as the lowest)."""
        margin = np.where(np.isnan(self.map.margin), -np.inf, self.map.margin)
        cell = np.unravel_index(int(np.argmax(margin)), self.shape)
        where = tuple((a.key, float(a.values[i])) for a, i in zip(self.axes, cell, strict=True))
        return float(self.map.margin[cell]), where

    def plot(self) -> Any:
        """The map as a matplotlib figure (:func:`teleop.design.plots.sweep_figure`)."""
        from teleop.design.plots import sweep_figure

        return sweep_figure(self)

    def __repr__(self) -> str:
        counts = ", ".join(f"{v}: {n}" for v, n in self.counts().items())
        keys = " x ".join(f"{a.key} ({a.values.size})" for a in self.axes)
        return f"<SweepResult {self.scenario} over {keys}: {counts}>"

    def to_json(self) -> dict[str, Any]:
        """``scenario``, ``axes`` (key, unit, values), ``nominal``, ``elapsed_s`` and the map's arrays."""
        out = {
            "scenario": self.scenario,
            "basis": self.basis,
            "axes": [{"key": a.key, "unit": a.unit, "values": a.values} for a in self.axes],
            "nominal": list(self.nominal),
            "elapsed_s": self.elapsed,
            **self.map.to_json(),
        }
        if (
            self.basis == "hardware"
        ):  # per cell: the summary line and whether the condition is sufficient only
            out["summary"] = self.map.extra["summary"].tolist()
            out["sufficient_only"] = self.map.extra["sufficient_only"]
        return jsonable(out)


def check_basis(basis: str) -> str:
    """``basis`` if it is one of :data:`BASES`, else a one-line :class:`UserError`."""
    if basis not in BASES:
        raise UserError(f"--basis {basis}: expected one of {', '.join(BASES)}")
    return basis


def basis_result(system: Any, basis: str) -> ExactResult | HardwareResult:
    """The result of ``system`` on ``basis``: the exact absolute-stability result of the continuous
    teleoperator, or of the sampled n-port (its Cayley image: frequencies ``w' = tan(theta / 2)``),
    or the hardware-basis passivity verdict (:func:`teleop.sim.hardware_basis.hardware_check`, as the
    gate reports it: no witness simulation)."""
    from teleop.sim.sampled import nport_verdict

    if check_basis(basis) == "continuous":
        return absolute_stability(system.teleoperator)
    if basis == "hardware":
        from teleop.sim.hardware_basis import hardware_check

        return hardware_check(system, verify=False)
    return nport_verdict(system).analysis.exact


def _sampled_map(
    scn: Scenario, axes: Sequence[Axis], progress: Callable[[int, int], None] | None
) -> MapResult:
    """The ``sampled`` basis map: the gate's sampled verdict of every cell (``inconclusive`` counts
    as ``unstable``; the own terminated loop and the hidden modes included), batched over cells for
    controller keys (:func:`teleop.design.sampled_map.sampled_map`), cell by cell otherwise
    (:func:`teleop.design.sampled_map.per_cell_map`: a ``dt``, device or hardware key)."""
    from teleop.design.sampled_map import per_cell_map, sampled_map

    if all(a.key.startswith("controller.") for a in axes):
        return sampled_map(scn, [a.key for a in axes], [a.values for a in axes], progress)
    return per_cell_map(scn, [a.key for a in axes], [a.values for a in axes], progress)


def sweep(
    scenario: str | Path | Scenario,
    overrides: Sequence[str],
    axes: Sequence[Axis],
    *,
    progress: Callable[[int, int], None] | None = None,
    basis: str = "sampled",
) -> SweepResult:
    """The exact verdict and damping margin of ``scenario`` on every cell of the grid ``axes``.

    ``basis="continuous"``: the devices are built once (:func:`teleop.pipeline.build`); every cell is
    one law (:func:`sweep_stack`) closed around them, all analysed in one batch
    (:func:`teleop.design.maps.stability_map`). ``basis="sampled"`` (the default, what the gate
    decides on): every cell's discrete n-port as simulated at its ``dt`` (a ``dt`` axis maps where a
    design stops being stable as the rate drops), batched over cells for controller keys
    (:func:`teleop.design.sampled_map.sampled_map`), cell by cell for the others.
    ``basis="hardware"``: every cell's hardware-basis passivity
    (:func:`teleop.design.hardware_map.hardware_map`).
    ``progress(done, total)`` is called as cells finish.
    """
    t0 = time.perf_counter()
    check_basis(basis)
    keys = [a.key for a in axes]
    if len(set(keys)) != len(keys):
        raise UserError(f"--grid {keys[-1]}: the same key twice (give different keys)")
    scn = load(scenario, overrides)
    if basis in ("sampled", "hardware"):
        if basis == "hardware":
            from teleop.design.hardware_map import hardware_map

            res = hardware_map(scn, axes, progress)
        else:
            res = _sampled_map(scn, axes, progress)
        nominal = tuple(key_value(scn.raw, a.key) for a in axes)
        return SweepResult(scn.name, tuple(axes), res, nominal, time.perf_counter() - t0, basis)
    system = build(scn)
    n = int(sum(system.port_sizes))
    cells = int(np.prod([a.values.size for a in axes]))
    # the real (cells, F) arrays, the complex values of one block of cells, every cell's candidates
    per_cell = SWEEP_FREQUENCIES * SWEEP_BYTES_PER_CELL_FREQUENCY + 9 * n * n * SWEEP_BYTES_PER_VALUE
    check_job(
        f"{cells} cells of {n} x {n} values at ~{SWEEP_FREQUENCIES} frequencies",
        "--grid",
        memory=float(cells) * per_cell + CELLS_PER_BLOCK * SWEEP_FREQUENCIES * n * n * SWEEP_BYTES_PER_VALUE,
        lower="use fewer grid points",
    )
    stack = sweep_stack(scn, axes, system.port_sizes)
    shape = tuple(a.values.size for a in axes)
    res = stability_map(system.device_impedance, stack, shape, progress=progress)
    nominal = tuple(key_value(scn.raw, a.key) for a in axes)
    return SweepResult(scn.name, tuple(axes), res, nominal, time.perf_counter() - t0, basis)
