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
from typing import TYPE_CHECKING, Any

import numpy as np

from analysis.errors import UserError
from analysis.network import NPort
from analysis.results import jsonable
from teleop import pipeline
from teleop.outputs import check_output
from teleop.pipeline import Check
from teleop.scenario import Scenario, list_scenarios
from teleop.sim import SimResult

if TYPE_CHECKING:  # pragma: no cover
    from teleop.design.sweep import SweepResult

__all__ = [
    "RunResult",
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


def load(scenario: ScenarioLike, **overrides: Any) -> Scenario:
    """Read and validate a scenario (:func:`teleop.pipeline.load`).

    Parameters
    ----------
    scenario
        A bundled scenario name (see :func:`scenarios`), the path to a scenario TOML file, or a
        loaded scenario to override further.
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
    return pipeline.load(scenario, list(overrides.items()))


def check(scenario: ScenarioLike) -> Check:
    """The stability gate of a scenario: every verdict and whether it may run (:func:`teleop.pipeline.check`).

    Parameters
    ----------
    scenario
        A :class:`~teleop.scenario.Scenario` from :func:`load`, a bundled name or a TOML path.

    Returns
    -------
    teleop.pipeline.Check
        ``.decision`` (``"pass"``, ``"pass-marginal"`` or ``"refuse"``), ``.verdict`` (absolute
        stability of the closed-loop teleoperator: ``stable``, ``marginal``, ``unstable``,
        ``inconclusive``), ``.damping_margin`` (N s/m), ``.passive``, ``.witness`` (for ``unstable``),
        ``.analysis`` (all criteria), ``.sampled`` (the 1 kHz loop as simulated), ``.gate`` (the
        gate's full report) and ``.to_json()``, the dictionary ``teleop check --json`` prints.

    Raises
    ------
    UserError
        Bad scenario input.
    """
    return pipeline.check(scenario)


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
        The gate's decision (:class:`teleop.pipeline.Check`; the gate runs before every simulation).
    result
        The underlying :class:`teleop.sim.SimResult` (all arrays by DOF, the simulated models), or
        ``None`` when the gate refused.
    """

    def __init__(
        self, result: SimResult | None, summary: dict[str, Any], report: Check, ports: Mapping[str, int]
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
            return plot_refused(self.report.scenario.name, self.report.reason, axes)
        return plot_run(self.result, axes)

    def __repr__(self) -> str:
        r = self.result
        if r is None:
            return f"<RunResult {self.report.scenario.name}: refused by the gate ({self.report.reason})>"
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
    if duration is not None and (
        isinstance(duration, bool) or not isinstance(duration, (int, float)) or not duration > 0
    ):
        raise UserError(f"duration must be a positive number of seconds, got {duration!r}")
    out = check_output(record, "record")  # checked before the work (teleop.outputs)
    chk = pipeline.check(pipeline.load(scenario, duration=None if duration is None else float(duration)))
    system = chk.system
    ports = dict(zip(system.port_names, system.port_sizes, strict=True))
    try:
        run = pipeline.simulate(chk, allow_unstable=allow_unstable)
    except pipeline.Refused:
        why = f"{chk.refusal}; nothing was simulated (allow_unstable=True runs it anyway)"
        warnings.warn(why, stacklevel=2)
        gate = {"decision": chk.decision, "verdict": chk.verdict, "reason": chk.reason}
        summary = jsonable({"scenario": chk.scenario.name, "status": "refused", "gate": gate})
        return RunResult(None, summary, chk, ports)
    summary = run.summary()
    if record is not None:
        from teleop.record import write_recording
        from teleop.scenario import scenario_digest

        assert out is not None
        write_recording(out, run.result, scenario_digest(chk.scenario))
    return RunResult(run.result, summary, chk, ports)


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
    return pipeline.build(target).teleoperator


def stability_map(scenario: ScenarioLike, basis: str = "sampled", **axes: Sequence[float]) -> SweepResult:
    """Exact absolute stability over a grid of controller values (:func:`teleop.design.sweep.sweep`).

    Parameters
    ----------
    scenario
        A :class:`~teleop.scenario.Scenario`, a bundled name or a TOML path.
    basis
        ``"sampled"`` (the loop as simulated at each cell's ``dt``, what the gate decides on; one cell
        at a time), ``"continuous"`` (the continuous-time idealization, batched over cells) or
        ``"hardware"`` (the continuous devices around the sampled law: ``passive``, ``not_passive``
        or ``inconclusive`` per cell, the margin the damping to spare; what ``teleop check`` reports
        as ``hardware``).
    **axes
        One or two dotted keys with the values to sweep, the same keys as :func:`load`'s overrides:
        ``stability_map("dual-user-peb", **{"controller.Kp.1": np.linspace(1, 100, 30)})``.

    Returns
    -------
    teleop.design.sweep.SweepResult
        ``.map.verdict`` and ``.map.margin`` (N s/m) per cell (arrays of the grid's shape, first key
        first), ``.best()``, ``.to_json()`` (what ``teleop sweep --json`` writes) and ``.plot()``.

    Raises
    ------
    UserError
        No axis or more than two, a key that changes the devices, a cell without a valid law.
    """
    from teleop.design.sweep import Axis, sweep

    if not 1 <= len(axes) <= 2:
        raise UserError("stability_map: give one or two keys to sweep")
    grid = [Axis(k, np.asarray(v, dtype=float).ravel()) for k, v in axes.items()]
    if any(a.values.size < 2 or not np.all(np.isfinite(a.values)) for a in grid):
        raise UserError("stability_map: every axis needs at least two finite values")
    return sweep(scenario, [], grid, basis=basis)
