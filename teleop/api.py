"""The Python interface: load a scenario, check it, simulate it, linearize it.

These functions are what the command line does, without the printing: ``teleop check --json``
prints :meth:`GateReport.to_json` of :func:`check`, and ``teleop run --summary`` writes
:attr:`RunResult.summary` of :func:`simulate`. Units are SI throughout (s, m, rad, N, N m, J,
N s/m); see the conventions page of the documentation.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.errors import UserError
from analysis.network import NPort
from analysis.results import jsonable
from teleop.gate import GateReport, evaluate_gate
from teleop.scenario import Scenario, apply_overrides, list_scenarios, load_scenario, validate
from teleop.sim import SimResult
from teleop.system import System, build_system

__all__ = [
    "RunResult",
    "StabilityMap",
    "check",
    "linearize",
    "load",
    "scenarios",
    "simulate",
    "stability_map",
]

ScenarioLike = Scenario | str | os.PathLike[str]


def scenarios() -> list[str]:
    """The names of the bundled scenarios (``teleop list``), sorted."""
    return [name for name, _ in list_scenarios()]


def load(scenario: str | os.PathLike[str], **overrides: Any) -> Scenario:
    """Read and validate a scenario.

    Parameters
    ----------
    scenario
        A bundled scenario name (see :func:`scenarios`) or the path to a scenario TOML file.
    **overrides
        Dotted keys and Python values, the same rules as the command line's ``--set KEY=VALUE``:
        ``teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5], "duration": 1.0})``. A key
        ``a.b.1`` sets entry 1 of the list ``a.b``.

    Returns
    -------
    teleop.scenario.Scenario
        Validated: devices, ports with terminations and inputs, controller table, ``duration`` and
        ``dt`` (s).

    Raises
    ------
    UserError
        An unknown scenario, a missing file, an unknown key or a value out of range (one line naming
        the key).
    """
    if isinstance(scenario, Scenario):
        raise UserError("load() takes a scenario name or path; this is already a loaded Scenario")
    return load_scenario(scenario, list(overrides.items()))


def _scenario(scenario: ScenarioLike) -> Scenario:
    return scenario if isinstance(scenario, Scenario) else load(scenario)


def _system(scenario: ScenarioLike) -> System:
    return build_system(_scenario(scenario))


def check(scenario: ScenarioLike) -> GateReport:
    """The stability gate of a scenario: every verdict and whether it may run.

    Parameters
    ----------
    scenario
        A :class:`~teleop.scenario.Scenario` from :func:`load`, a bundled name or a TOML path.

    Returns
    -------
    teleop.gate.GateReport
        ``.decision`` (``"pass"``, ``"pass-marginal"`` or ``"refuse"``), ``.verdict`` (absolute
        stability of the closed-loop teleoperator: ``stable``, ``marginal``, ``unstable``,
        ``inconclusive``), ``.damping_margin`` (N s/m), ``.passive``, ``.witness`` (for ``unstable``),
        ``.analysis`` (all criteria), ``.sampled`` (the 1 kHz loop as simulated) and
        ``.to_json()``, the dictionary ``teleop check --json`` prints.

    Raises
    ------
    UserError
        Bad scenario input.
    """
    return evaluate_gate(_system(scenario))


class RunResult:
    """A simulated run, by port (what :func:`simulate` returns).

    The outcomes map onto the command line's exit statuses: a completed run (0), a run the gate
    refused (1: :attr:`status` ``"refused"``, nothing simulated, the arrays hold the initial
    instant only), a diverged run (3: :attr:`diverged`). Bad input (2) raises :class:`UserError`.

    Attributes
    ----------
    t
        Step boundaries ``k dt``, s, shape ``(K + 1,)``.
    position, velocity
        Port name -> array ``(K + 1, m)``: position relative to the operating point (m or rad) and
        velocity (m/s or rad/s) of the port's ``m`` DOFs.
    force
        Port name -> array ``(K, m)``: the force the outside applies to the teleoperator at the port
        over step ``k`` (N or N m).
    energy
        Port name -> array ``(K + 1,)``: energy into the teleoperator through that port (J), and
        ``"total"``, their sum. ``E(0) = 0``.
    summary
        The JSON-able summary that ``teleop run --summary`` writes (energies, peak forces,
        tracking errors, the gate's decision, timing); for a refused run, the gate's decision only.
    report
        The gate's report (:class:`teleop.gate.GateReport`; the gate runs before every simulation).
    result
        The underlying :class:`teleop.sim.SimResult` (all arrays by DOF, the simulated models), or
        ``None`` when the gate refused.
    """

    def __init__(
        self, result: SimResult | None, summary: dict[str, Any], report: GateReport, ports: Mapping[str, int]
    ) -> None:
        self.result = result
        self.summary = summary
        self.report = report
        names = list(ports)
        if result is None:
            self.t = np.zeros(1)
            self.position = {n: np.zeros((1, m)) for n, m in ports.items()}
            self.velocity = {n: np.zeros((1, m)) for n, m in ports.items()}
            self.force = {n: np.zeros((0, m)) for n, m in ports.items()}
            self.energy = {n: np.zeros(1) for n in names}
            self.energy["total"] = np.zeros(1)
            return
        self.t = result.time
        sl = [result.port_slice(i) for i in range(len(names))]
        self.position = {n: result.position[:, s] for n, s in zip(names, sl, strict=True)}
        self.velocity = {n: result.velocity[:, s] for n, s in zip(names, sl, strict=True)}
        self.force = {n: result.force[:, s] for n, s in zip(names, sl, strict=True)}
        self.energy = {n: result.energy[:, i] for i, n in enumerate(names)}
        self.energy["total"] = result.total_energy

    @property
    def status(self) -> str:
        """``"completed"``, ``"diverged"``, ``"interrupted"`` or ``"refused"`` (by the gate)."""
        return "refused" if self.result is None else self.result.status

    @property
    def diverged(self) -> bool:
        """Whether the run stopped because a bound was exceeded (the scenario's ``[bounds]``)."""
        return self.status == "diverged"

    @property
    def refused(self) -> bool:
        """Whether the gate refused the scenario, so that nothing was simulated."""
        return self.result is None

    def to_json(self) -> dict[str, Any]:
        """The summary (the schema of ``teleop run --summary``)."""
        return self.summary

    def plot(self, axes: Any = None) -> Any:
        """Energy per port (and total) and port positions over time, as ``teleop reproduce`` draws them.

        Parameters
        ----------
        axes
            Two matplotlib axes ``(ax_energy, ax_position)``; by default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
            For a refused run, the two empty axes titled with the gate's reason.
        """
        from teleop.plots import plot_refused, plot_run

        if self.result is None:
            return plot_refused(self.report.scenario, self.report.reason, axes)
        return plot_run(self.result, axes)

    def __repr__(self) -> str:
        r = self.result
        if r is None:
            return f"<RunResult {self.report.scenario}: refused by the gate ({self.report.reason})>"
        e = self.summary["energy"]
        return (
            f"<RunResult {r.scenario}: {r.status} after {r.steps * r.dt:.6g} s of {r.n_steps * r.dt:.6g} s "
            f"(dt = {r.dt:g} s), ports {list(r.port_names)}, total energy final {e['final']:.6g} J, "
            f"min {e['min']:.6g} J>"
        )


def simulate(
    scenario: ScenarioLike,
    duration: float | None = None,
    record: str | os.PathLike[str] | None = None,
    allow_unstable: bool = False,
) -> RunResult:
    """Gate a scenario and simulate it in MuJoCo (what ``teleop run`` does).

    Parameters
    ----------
    scenario
        A :class:`~teleop.scenario.Scenario`, a bundled name or a TOML path.
    duration
        Simulated time, s (default: the scenario's own).
    record
        Write a rerun recording to this path (``.rrd``); ``None`` writes nothing.
    allow_unstable
        Run even when the gate refuses. Otherwise a refused scenario is not simulated: the result's
        ``status`` is ``"refused"`` (the command line's exit status 1) and a warning says why.

    Returns
    -------
    RunResult
        Arrays by port, energies, ``.diverged``, ``.summary``, ``.report``.

    Raises
    ------
    UserError
        Bad scenario input, a non-positive duration, a recording path in a missing directory.
    """
    from teleop.summary import summarize

    scn = _scenario(scenario)
    if duration is not None:
        if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration > 0:
            raise UserError(f"duration must be a positive number of seconds, got {duration!r}")
        raw, _ = apply_overrides(scn.raw, [("duration", float(duration))])
        scn = validate(raw, path=scn.path)
    if record is not None and not Path(record).resolve().parent.is_dir():
        raise UserError(f"record {record}: directory {Path(record).resolve().parent} does not exist")
    system = build_system(scn)
    report = evaluate_gate(system)
    ports = dict(zip(system.port_names, system.port_sizes, strict=True))
    if not report.passes and not allow_unstable:
        warnings.warn(
            f"the gate refuses {scn.name}: {report.reason}; nothing was simulated "
            "(allow_unstable=True runs it anyway)",
            stacklevel=2,
        )
        gate = {"decision": report.decision, "verdict": report.verdict, "reason": report.reason}
        summary = jsonable({"scenario": scn.name, "status": "refused", "gate": gate})
        return RunResult(None, summary, report, ports)
    result, task = _run(system)
    summary = summarize(result, system.law, report)
    if task is not None:
        summary["task"] = task.metrics(result)
    if record is not None:
        from teleop.record import write_recording

        write_recording(record, result)
    return RunResult(result, summary, report, ports)


def _run(system: System) -> tuple[SimResult, Any]:
    from teleop.sim import Simulation

    sim = Simulation(system)
    task = None
    if system.scenario.task:
        from teleop.peg import PegTask

        task = PegTask.attach(system, sim)
    return sim.run(operator=task.operator if task is not None else None), task


def linearize(
    target: ScenarioLike,
    port: str | Sequence[str] | None = None,
    *,
    qpos: str | Mapping[str, float] | Sequence[float] | None = None,
    lock: Sequence[str] = (),
) -> NPort:
    """The impedance of a scenario's closed-loop teleoperator, or of a MuJoCo device at its ports.

    Parameters
    ----------
    target
        A :class:`~teleop.scenario.Scenario`, a bundled scenario name or a TOML path: the closed
        loop of its linearized devices and control law (what the gate analyses). Or an MJCF model
        file (``.xml``) with ``port``: the device alone.
    port
        Model files only: the declared port names or joint names, in matrix order.
    qpos
        Model files only: the operating point (a keyframe name, ``{joint: value}`` or all ``nq``
        values; default ``qpos0``).
    lock
        Model files only: joints to remove, welded at the operating point.

    Returns
    -------
    analysis.NPort
        Impedance form (``F = Z(s) V``: N from m/s, N m from rad/s), exact rational entries, port
        names set. ``.to_control()`` gives the python-control transfer matrix.

    Raises
    ------
    UserError
        Unknown scenario or model, unknown port or joint, ports without independent motion;
        ``port`` given for a scenario or missing for a model.
    """
    path = None if isinstance(target, Scenario) else Path(target)
    if path is not None and path.suffix.lower() == ".xml":
        from analysis.linearize import linearize as linearize_model

        if port is None:
            raise UserError("linearize: a model file needs port=... (declared ports or joint names)")
        ports = [port] if isinstance(port, str) else list(port)
        if not path.is_file():
            raise UserError(f"model file not found: {path}")
        q = qpos
        if isinstance(qpos, Sequence) and not isinstance(qpos, str):
            q = np.asarray(qpos, dtype=float)
        return linearize_model(path, ports, qpos=q, lock=list(lock)).network
    if port is not None or qpos is not None or lock:
        raise UserError("linearize: port, qpos and lock apply to model files; a scenario has its own")
    return _system(target).teleoperator


class StabilityMap:
    """The exact verdict and damping margin over a grid of scenario values (:func:`stability_map`).

    Attributes
    ----------
    scenario
        Scenario name.
    axes
        ``(dotted key, values)`` per swept axis, in order.
    verdict
        ``"stable"``, ``"marginal"`` or ``"unstable"`` per cell, shape ``(len(values_1), ...)``.
    margin
        Damping margin per cell, N s/m (0 where marginal, may be ``-inf``).
    nominal
        The scenario's own value of each key (``None`` where it has none).
    result
        The underlying :class:`teleop.design.maps.MapResult`.
    """

    def __init__(
        self, scenario: str, axes: list[tuple[str, np.ndarray]], result: Any, nominal: list[float | None]
    ) -> None:
        self.scenario, self.axes, self.result, self.nominal = scenario, axes, result, nominal
        self.verdict = result.verdict
        self.margin = result.margin

    def to_json(self) -> dict[str, Any]:
        """The schema of ``teleop sweep --json`` (without its timing)."""
        from teleop.design.plots import unit_of

        return jsonable(
            {
                "scenario": self.scenario,
                "axes": [{"key": k, "unit": unit_of(k), "values": v} for k, v in self.axes],
                "nominal": self.nominal,
                **self.result.to_json(),
            }
        )

    def plot(self, ax: Any = None) -> Any:
        """Draw the map as ``teleop sweep --png`` does: margin colours, verdict regions outlined.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from teleop.design.plots import draw_map

        return draw_map(self.scenario, self.axes, self.result, self.nominal, ax)

    def __repr__(self) -> str:
        kinds = ("stable", "marginal", "unstable")
        counts = ", ".join(f"{v}: {int(np.sum(self.verdict == v))}" for v in kinds)
        keys = " x ".join(f"{k} ({len(v)})" for k, v in self.axes)
        return f"<StabilityMap {self.scenario} over {keys}: {counts}>"


def stability_map(scenario: ScenarioLike, **axes: Sequence[float]) -> StabilityMap:
    """Exact absolute stability over a grid of controller values (what ``teleop sweep`` computes).

    Parameters
    ----------
    scenario
        A :class:`~teleop.scenario.Scenario`, a bundled name or a TOML path.
    **axes
        One or two dotted keys with the values to sweep, the same keys as :func:`load`'s overrides:
        ``stability_map("dual-user-peb", **{"controller.Kp.1": np.linspace(1, 100, 30)})``.

    Returns
    -------
    StabilityMap
        Verdicts and damping margins (N s/m) per cell; every cell is the exact test of the closed
        loop of the scenario's devices with that cell's law (batched over cells).

    Raises
    ------
    UserError
        No axis or more than two, a key that changes the devices, a cell without a valid law.
    """
    from teleop.design.maps import key_value, sweep_laws
    from teleop.design.maps import stability_map as compute_map

    if not 1 <= len(axes) <= 2:
        raise UserError("stability_map: give one or two keys to sweep")
    grid = [(k, np.asarray(v, dtype=float).ravel()) for k, v in axes.items()]
    if any(v.size < 2 or not np.all(np.isfinite(v)) for _, v in grid):
        raise UserError("stability_map: every axis needs at least two finite values")
    scn = _scenario(scenario)
    system = build_system(scn)
    laws = sweep_laws(scn, grid, system.port_sizes)
    res = compute_map(system.device_impedance, laws, tuple(v.size for _, v in grid))
    return StabilityMap(scn.name, grid, res, [key_value(scn.raw, k) for k, _ in grid])
