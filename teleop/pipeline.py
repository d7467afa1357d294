"""One pipeline from a scenario to a run: load -> build -> check -> simulate.

Every front end goes through these functions, so a scenario is gated and run the same way
everywhere: ``teleop run`` and ``teleop check`` (the command line), ``teleop reproduce``
(:mod:`teleop.reproduce`) and the sweeps of ``teleop batch`` (:mod:`teleop.study`).

* :func:`load`: a scenario by bundled name, path or object, with ``--set`` overrides and a duration;
* :func:`build`: the devices, the law and the teleoperator n-port (:func:`teleop.system.build_system`);
* :func:`check`: the stability gate (:func:`teleop.gate.evaluate_gate`) and, for a scenario with a
  scripted ``[task]``, the gate in contact (:func:`teleop.peg.contact_gate`), as a :class:`Check`;
* :func:`simulate`: the MuJoCo run of a checked scenario, the task's operator attached, as a
  :class:`Run`; a scenario the gate refuses runs only with ``allow_unstable`` (else :class:`Refused`);
* :func:`run`: all four in one call.

Many variants of one scenario (``--set`` lists) go through the same stages in bulk:
:func:`gate_variants` (the exact test once per distinct controller setting, the sampled loop per
variant, the one decision rule :func:`teleop.gate.decide`) and :func:`run_variants` (the variants the
gate passes simulated in lockstep by :class:`teleop.sim.batch.BatchSimulation`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

from analysis.exact import ExactResult, Witness, absolute_stability
from analysis.verdicts import Analysis
from teleop.errors import TeleopError, UserError
from teleop.gate import GateReport, SampledCheck, decide, evaluate_gate, sampled_check
from teleop.scenario import Scenario, load_scenario, with_overrides
from teleop.sim import SimResult, Simulation, StepPlan, compile_plan
from teleop.sim.sampled import NPortVerdict, nport_verdict, sampled_verdict
from teleop.system import System, build_system

if TYPE_CHECKING:  # imported where used: a scripted task (teleop.peg) and the batch are not every command's
    from teleop.peg import PegTask

__all__ = [
    "Check",
    "Run",
    "Refused",
    "load",
    "build",
    "check",
    "simulate",
    "run",
    "gate_variants",
    "run_variants",
]

Progress = Callable[[int, int], None]


class Refused(TeleopError):
    """The gate refuses a scenario that was asked to run without ``allow_unstable``.

    Attributes
    ----------
    check
        The refusing :class:`Check`.
    """

    def __init__(self, check: Check) -> None:
        super().__init__(check.refusal or "the gate refuses the scenario")
        self.check = check


def load(
    scenario: str | Path | Scenario, overrides: Sequence[str] = (), *, duration: float | None = None
) -> Scenario:
    """The validated scenario.

    Parameters
    ----------
    scenario
        A bundled scenario name, a path to a TOML file, or a :class:`teleop.scenario.Scenario`.
    overrides
        ``--set`` lines (``"controller.alpha=0.4"``), applied in order.
    duration
        Simulated time (s); replaces the scenario's (applied after ``overrides``).

    Raises
    ------
    teleop.errors.UserError
        A scenario that does not exist or does not validate (one line).
    """
    sets = list(overrides) + ([] if duration is None else [f"duration={duration!r}"])
    sources = [f"--set {o}" for o in overrides] + ([] if duration is None else [f"--duration {duration:g}"])
    if isinstance(scenario, Scenario):
        return with_overrides(scenario, sets, sources=sources)
    return load_scenario(str(scenario), sets, sources=sources)


def build(
    scenario: str | Path | Scenario | System,
    overrides: Sequence[str] = (),
    linearized: dict[tuple, Any] | None = None,
) -> System:
    """The devices, the control law and the teleoperator of ``scenario`` (loaded by :func:`load`).

    ``linearized``: device linearizations to reuse and extend (:func:`teleop.system.build_system`).
    """
    if isinstance(scenario, System):
        if overrides:
            return build_system(load(scenario.scenario, overrides), linearized)
        return scenario
    return build_system(load(scenario, overrides), linearized)


@dataclass(frozen=True, eq=False)
class Check:
    """The gate's decision on a built scenario, and everything behind it.

    Attributes
    ----------
    system
        What was checked.
    gate
        The gate on the scenario as written (:class:`teleop.gate.GateReport`).
    plan
        The compiled step plan (:class:`teleop.sim.StepPlan`): the gate's sampled model is derived
        from it and :func:`simulate` steps it, so what is gated is what runs.
    """

    system: System
    gate: GateReport
    plan: StepPlan

    @property
    def scenario(self) -> Scenario:
        return self.system.scenario

    @cached_property
    def contact(self) -> GateReport | None:
        """For a scenario with a scripted ``[task]``: the gate in contact (computed when first asked)."""
        if not self.scenario.task:
            return None
        from teleop.peg import contact_gate

        return contact_gate(self.scenario)

    @property
    def decision(self) -> str:
        """``pass``, ``pass-marginal`` or ``refuse`` (a refusal in contact refuses too)."""
        if self.contact is not None and self.contact.decision == "refuse":
            return "refuse"
        return self.gate.decision

    @property
    def reason(self) -> str:
        """One sentence: why that decision."""
        if self.gate.decision != "refuse" and self.contact is not None and self.contact.decision == "refuse":
            return f"in contact: {self.contact.reason}"
        return self.gate.reason

    @property
    def passes(self) -> bool:
        return self.decision != "refuse"

    @property
    def refusal(self) -> str | None:
        """``"the gate refuses NAME: REASON"`` (``"... in contact: ..."``), or ``None`` when it passes."""
        if self.gate.decision == "refuse":
            return f"the gate refuses {self.scenario.name}: {self.gate.reason}"
        if self.contact is not None and self.contact.decision == "refuse":
            return f"the gate refuses {self.scenario.name} in contact: {self.contact.reason}"
        return None

    @property
    def verdict(self) -> str:
        """The exact absolute-stability verdict (``stable``, ``marginal``, ``unstable``, ``inconclusive``)."""
        return self.gate.verdict

    @property
    def exact(self) -> ExactResult:
        return self.gate.analysis.exact

    @property
    def damping_margin(self) -> float:
        """The structured damping margin (N s/m) of the teleoperator."""
        return float(self.gate.damping_margin)

    @property
    def passive(self) -> bool:
        """Whether the teleoperator n-port is passive."""
        return bool(self.gate.passive)

    @property
    def witness(self) -> Witness | None:
        """For an ``unstable`` verdict: passive terminations with a right-half-plane closed-loop pole."""
        return self.gate.witness

    @property
    def warnings(self) -> tuple[str, ...]:
        return self.gate.warnings

    @property
    def analysis(self) -> Analysis:
        """Every verdict about the teleoperator n-port (criteria included)."""
        return self.gate.analysis

    @property
    def sampled(self) -> SampledCheck:
        """The sampled-data loop as simulated (spectral radius, growth over the run)."""
        return self.gate.sampled

    def __repr__(self) -> str:
        contact = "" if self.contact is None else f", in contact {self.contact.decision}"
        return f"<Check {self.scenario.name}: {self.decision}{contact}; {self.gate!r}>"

    def to_json(self) -> dict[str, Any]:
        """The gate's JSON (:meth:`teleop.gate.GateReport.to_json`) plus ``gate_contact`` for a task."""
        out = self.gate.to_json()
        if self.contact is not None:
            out["gate_contact"] = _contact_json(self.contact)
        return out


def _contact_json(report: GateReport) -> dict[str, Any]:
    return {"decision": report.decision, "verdict": report.verdict, "reason": report.reason}


def check(
    scenario: str | Path | Scenario | System,
    overrides: Sequence[str] = (),
    progress: Callable[[str, int, int], None] | None = None,
) -> Check:
    """Build (when needed) and gate ``scenario``; ``progress(what, done, total)`` is told what the
    gate is doing (:func:`teleop.gate.evaluate_gate`)."""
    system = build(scenario, overrides)
    plan = compile_plan(system)
    return Check(system, evaluate_gate(system, plan, progress), plan)


@dataclass(frozen=True, eq=False)
class Run:
    """A simulated scenario.

    Attributes
    ----------
    check
        The gate's decision it ran under.
    result
        The run (:class:`teleop.sim.SimResult`).
    task
        The scripted task attached to it, if the scenario has one.
    """

    check: Check
    result: SimResult
    task: PegTask | None = None

    @property
    def status(self) -> str:
        """``completed``, ``diverged`` or ``interrupted``."""
        return self.result.status

    @cached_property
    def metrics(self) -> dict[str, Any] | None:
        """The task's metrics (:meth:`teleop.peg.PegTask.metrics`), ``None`` without a task."""
        return None if self.task is None else self.task.metrics(self.result)

    def summary(self) -> dict[str, Any]:
        """The run's summary (:func:`teleop.summary.summarize`), with ``task`` and ``gate_contact``
        for a scenario with a scripted task."""
        from teleop.summary import summarize

        out = summarize(self.result, self.check.system.law, self.check.gate)
        if self.task is not None and self.check.contact is not None:
            out["task"] = self.metrics
            out["gate_contact"] = _contact_json(self.check.contact)
        return out


def simulate(
    checked: Check | str | Path | Scenario | System,
    *,
    allow_unstable: bool = False,
    progress: Progress | None = None,
) -> Run:
    """Simulate a checked scenario (checked here first when given unchecked).

    Parameters
    ----------
    checked
        A :class:`Check`, or anything :func:`check` takes.
    allow_unstable
        Run even when the gate refuses.
    progress
        Called as ``progress(steps_done, n_steps)`` during the run.

    Raises
    ------
    Refused
        The gate refuses and ``allow_unstable`` is false.
    """
    chk = checked if isinstance(checked, Check) else check(checked)
    if not allow_unstable and not chk.passes:
        raise Refused(chk)
    if chk.scenario.task:
        from teleop.peg import run_task

        result, task = run_task(chk.plan, progress)
        return Run(chk, result, task)
    return Run(chk, Simulation(chk.plan).run(progress=progress))


def run(
    scenario: str | Path | Scenario,
    overrides: Sequence[str] = (),
    *,
    duration: float | None = None,
    allow_unstable: bool = False,
    progress: Progress | None = None,
) -> Run:
    """Load, build, gate and simulate ``scenario`` (:func:`load`, :func:`check`, :func:`simulate`)."""
    return simulate(
        check(load(scenario, overrides, duration=duration)), allow_unstable=allow_unstable, progress=progress
    )


# ---------------------------------------------------------------------- many variants
def _controller_key(overrides: Sequence[str]) -> tuple[str, ...]:
    """The overrides that can change the teleoperator (all but terminations and inputs of ports)."""
    return tuple(o for o in overrides if not o.startswith("ports."))


def gate_variants(
    systems: Sequence[System],
    overrides: Sequence[Sequence[str]],
    plans: Sequence[StepPlan] | None = None,
    progress: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """The gate's verdict and decision for every variant (``systems[i]`` built with ``overrides[i]``;
    ``plans[i]`` its compiled step plan, when the caller has it).

    The exact test quantifies over every passive termination, so it depends on the devices and the
    law only: it runs once per distinct controller setting (the overrides outside ``ports.``), on the
    grid the gate uses (:func:`analysis.exact.analysis_grid`); the sampled-loop check, which the
    terminations change, runs per variant; the sampled n-port (force-source ports) is analysed once
    per controller setting too, its own-loop part per variant. Returns ``verdict``,
    ``damping_margin`` (continuous), ``sampled_verdict``, ``sampled_damping_margin``,
    ``sampled_radius``, ``decision`` and ``reason`` per variant. ``progress(i)`` is called once
    variant ``i`` is gated.
    """
    cache: dict[tuple[str, ...], ExactResult] = {}
    ports: dict[tuple[str, ...], NPortVerdict] = {}
    out = []
    for i, (system, ov) in enumerate(zip(systems, overrides, strict=True)):
        key = _controller_key(ov)
        if key not in cache:
            cache[key] = absolute_stability(system.teleoperator)
            ports[key] = nport_verdict(system)
        plan = None if plans is None else plans[i]
        exact, samp = cache[key], sampled_check(system, plan)
        disc = sampled_verdict(system, plan, nport=ports[key], continuous=exact.witness)
        decision, reason = decide(exact, samp, disc)
        out.append(
            {
                "verdict": exact.verdict,
                "damping_margin": float(exact.damping_margin),
                "sampled_verdict": disc.verdict,
                "sampled_damping_margin": float(disc.damping_margin),
                "sampled_radius": samp.spectral_radius,
                "decision": decision,
                "reason": reason,
            }
        )
        if progress is not None:
            progress(i)
    return out


_BUILD_SHARE, _GATE_SHARE = 0.2, 0.3
"""Shares of a chunk's progress given to building and to gating its variants (the rest: the run)."""


def run_variants(
    scenario: str,
    overrides: Sequence[Sequence[str]],
    allow_unstable: bool = False,
    nthread: int = 1,
    progress: Callable[[float], None] | None = None,
) -> list[dict[str, Any]]:
    """Load, build, gate and simulate the variants ``scenario --set overrides[i]``, in one batch.

    Variants the gate refuses are simulated only with ``allow_unstable`` (else their ``status`` is
    ``"refused"``). Returns one JSON-able dict per variant: ``overrides``, the gate's fields
    (:func:`gate_variants`) and the run's (:meth:`teleop.sim.batch.BatchSimulation.run`). A module-level
    function of plain arguments, so that Dask can ship it to a worker (:mod:`teleop.study`).
    ``progress(fraction)`` is told how much of the chunk is done (building, gating, then every
    :data:`teleop.sim.CHECK_EVERY` steps of the run).
    """
    n = max(len(overrides), 1)
    tell = progress if progress is not None else (lambda fraction: None)
    linearized: dict[tuple, Any] = {}  # each distinct device linearized once for all variants
    systems = []
    for i, o in enumerate(overrides):
        systems.append(build(scenario, list(o), linearized))
        if systems[0].scenario.task:
            raise UserError(
                "batch: the scenario has a scripted [task] whose operator is not batched; "
                "its study is teleop reproduce (the peg-in-hole study)"
            )
        tell(_BUILD_SHARE * (i + 1) / n)
    plans = [compile_plan(s) for s in systems]  # compiled once: gated and simulated
    gates = gate_variants(
        systems, overrides, plans, progress=lambda i: tell(_BUILD_SHARE + _GATE_SHARE * (i + 1) / n)
    )
    out = [{"overrides": list(o), **g} for o, g in zip(overrides, gates, strict=True)]
    ran = [i for i, g in enumerate(gates) if allow_unstable or g["decision"] != "refuse"]
    if ran:
        from teleop.sim.batch import BatchSimulation

        run_share = 1.0 - _BUILD_SHARE - _GATE_SHARE
        results = BatchSimulation([plans[i] for i in ran], nthread).run(
            lambda done, total: tell(1.0 - run_share + run_share * done / max(total, 1))
        )
        for i, r in zip(ran, results, strict=True):
            out[i].update(r)
    for rec in out:
        rec.setdefault("status", "refused")
    return out
