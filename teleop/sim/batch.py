"""Batched simulation: many variants of one scenario stepped together, in lockstep.

Each variant's closed loop is its own :class:`teleop.sim.plan.StepPlan` (its fused step matrix ``G``,
its edited models, its initial row and inputs), so nothing of the loop is re-derived here. The ``N``
step matrices are stacked ``(N, R, width)`` and the rows ``(N, width)``; one step for all samples is
one batched ``matmul``, a copy into the ``qfrc_applied`` of every simulation and one
``mujoco.batch.Batch.step`` per device (``set_models`` with each sample's own edited model: the
terminations' mass and damping are armature and joint damping, so they differ per sample, while the
``MjData`` layout is shared). The energies and divergence checks are made every
:data:`teleop.sim.checks.CHECK_EVERY` steps per sample with the functions and the chunking of
:meth:`teleop.sim.loop.Simulation.run` (:mod:`teleop.sim.checks`), so each sample's numbers are
bit-identical to the run alone (tested). A diverged sample is frozen (its ``G`` zeroed, its
simulation no longer stepped).

Scenarios with delayed channels or site ports use per-step paths of the single simulation that are
not batched here; they are refused (:class:`teleop.errors.UserError`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from teleop.errors import UserError
from teleop.sim.checks import CHECK_EVERY, first_bad, measure
from teleop.sim.guard import make_guard
from teleop.sim.hardware import HardwareStage, actuator_summary
from teleop.sim.plan import DevicePlan, StepPlan, compile_plan
from teleop.sim.stream import RunStats
from teleop.system import System

__all__ = ["BatchSimulation"]


@dataclass
class _Stats:
    """Running per-sample summary over the chunks: the status and the extremes of the single run
    (:class:`teleop.sim.stream.RunStats`, the one definition of the summary's numbers)."""

    run: RunStats
    steps: int = 0
    status: str = "completed"
    message: str | None = None


_STATE_FIELDS = ("qpos", "qvel", "ctrl", "act", "qacc_warmstart", "qfrc_applied")
"""The data fields a device batch starts from (each sample's initial ``MjData``)."""


def _start_batch(b: Any, start: dict[str, np.ndarray]) -> None:
    """Put every simulation of the batch ``b`` at its initial state ``start`` (per field ``(N, ...)``)."""
    for f in _STATE_FIELDS:
        view = b.bind(f)
        if view.shape[-1]:
            view[:] = start[f]
    b.forward()


class BatchSimulation:
    """``N`` variants of one scenario stepped together (see the module docstring).

    Parameters
    ----------
    systems
        One :class:`teleop.system.System` (or its compiled :class:`teleop.sim.plan.StepPlan`) per
        sample, all of the same scenario layout (devices, ports, law structure); terminations, gains
        and inputs may differ.
    nthread
        MuJoCo batch threads (0: all CPUs; per-tick stepping is fastest on one here, see the benchmark).

    Raises
    ------
    UserError
        Delayed channels or site ports, or variants whose loops do not share one layout.
    """

    def __init__(self, systems: Sequence[System | StepPlan], nthread: int = 1) -> None:
        if not systems:
            raise UserError("batch: no samples")
        plans = [s if isinstance(s, StepPlan) else compile_plan(s) for s in systems]
        first = plans[0]
        if first.delays or any(dv.sites for dv in first.devices):
            raise UserError("batch: delayed channels and site ports are not batched; use teleop run")
        if first.system.scenario.guard.type == "wave":  # (the wave channels need a delayed law)
            raise UserError("batch: the wave guard needs delayed channels (not batched); use teleop run")
        for plan in plans:
            if plan.G.shape != first.G.shape or plan.columns.width != first.columns.width:
                raise UserError(
                    "batch: the variants' closed loops differ in layout (law states, terminations)"
                )
            if plan.n_steps != first.n_steps:
                raise UserError("batch: every variant must have the same duration")
        self.plans = plans
        self.N, self.dt, self.n_steps = len(plans), first.dt, first.n_steps
        self.labels, self.P = first.labels, len(first.port_sizes)
        self.notes = [plan.notes for plan in plans]
        self._G = np.ascontiguousarray(np.stack([plan.G for plan in plans]))
        datas = [[dv.initial_data() for dv in plan.devices] for plan in plans]
        self._row0 = np.stack([plan.initial_row(d) for plan, d in zip(plans, datas, strict=True)])
        # the inputs are computed chunk by chunk (memory independent of the duration), once for all
        # samples when every sample's input is specified alike
        self._same_inputs = all(_same_inputs(first, plan) for plan in plans[1:])
        # per device the fields every sample's batch starts from (kept for a second run)
        self._start = [
            {f: np.stack([getattr(d[k], f) for d in datas]) for f in _STATE_FIELDS}
            for k in range(len(first.devices))
        ]
        self._devs = [
            self._device_batch([p.devices[k] for p in plans], self._start[k], nthread)
            for k in range(len(first.devices))
        ]
        hw = HardwareStage(plans)  # the same sensing and actuation stages as the single run
        self._hw = hw if (hw.active or hw.quantized or hw.noisy) else None
        self.guard = make_guard(plans, 0, self._hw)  # [guard]: one guard over every sample (teleop.sim.guard)
        self._G0, self._ran = self._G.copy(), False

    def _rewind(self) -> None:
        """Every sample back to rest at its operating point and every law restored (a diverged
        sample's is zeroed during a run), so that a second :meth:`run` is the first one again."""
        self._G[:] = self._G0
        for dev, start in zip(self._devs, self._start, strict=True):
            _start_batch(dev[0], start)

    def _device_batch(
        self, devs: list[DevicePlan], start: dict[str, np.ndarray], nthread: int
    ) -> tuple[Any, ...]:
        """One ``mujoco.batch.Batch`` for one device of every sample, at each sample's initial state.

        The samples' models differ only in parameters (armature, damping): those fields are
        expanded per simulation and ``set_const`` derives the rest. Every other field is equal to
        the base model's in every sample (that is how the expanded fields are chosen), so what
        remains to check is that ``set_const`` derives what the compiler did: one sample's batch
        model (the one whose parameters lie farthest from the base model's) is compared with its
        own compiled model field by field, and caller models (``set_models``, slower per step) are
        used when it differs.
        """
        base = devs[0].model
        b = mujoco.batch.Batch(base, self.N, nthread)
        fields = [f for f in mujoco.batch.MODEL_FIELDS if _differs(f, base, [dv.model for dv in devs])]
        for f in fields:
            b.expand(f)[:] = np.stack([_field(dv.model, f) for dv in devs])
        if fields:
            b.set_const()
            far = _farthest(fields, base, [dv.model for dv in devs])
            if not _same_model(b.get_model(far), devs[far].model):
                b = mujoco.batch.Batch(base, self.N, nthread)
                b.set_models([dv.model for dv in devs])
        _start_batch(b, start)
        dv = devs[0]
        return (
            b,
            b.bind("qfrc_applied"),
            b.bind("qpos"),
            b.bind("qvel"),
            dv.qfrc,
            dv.qpos_cols,
            dv.qvel_cols,
        )

    # ------------------------------------------------------------------ per-step path
    def _advance(self, W: np.ndarray, steps: int, active: np.ndarray | None, base: int = 0) -> None:
        """Steps ``0 .. steps - 1`` of the chunk buffer ``W`` (``(C + 1, N, width)``, row 0 given;
        ``base`` the run's step of row 0)."""
        R, G = self.plans[0].columns.R, self._G
        tmp = np.empty((self.N, R, 1))
        devs, hw = self._devs, self._hw
        ids = None if active is None else np.flatnonzero(active)
        matmul = np.matmul
        guard = self.guard

        def restep(k: int) -> None:  # a guard's correction: every sample again from row k - base
            row, nxt = W[k - base], W[k - base + 1]
            for b, qf, qp, qv, cf, cq, cv in devs:
                qp[:] = row[:, cq]
                qv[:] = row[:, cv]
                qf[:] = nxt[:, cf]
                b.step(ids)
                nxt[:, cq] = qp
                nxt[:, cv] = qv

        for j in range(steps):
            nxt = W[j + 1]
            if hw is not None:
                hw.sense(W[j], base + j)
            matmul(G, W[j][:, :, None], out=tmp)
            nxt[:, :R] = tmp[:, :, 0]
            if hw is not None:
                hw.actuate(W[j], nxt, base + j)
            for b, qf, qp, qv, cf, cq, cv in devs:
                qf[:] = nxt[:, cf]
                b.step(ids)
                nxt[:, cq] = qp
                nxt[:, cv] = qv
            if guard is not None:
                guard.step(W[j], nxt, base + j, restep)

    def run(self, progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
        """Simulate every sample; one summary dict per sample (``teleop run``'s numbers, see
        :func:`teleop.summary.summarize`: ``status``, ``message``, ``steps``, ``energy`` min / final /
        peak, per-port minimum energies, the largest tracking error)."""
        N, K, C = self.N, self.n_steps, CHECK_EVERY
        if self._ran:
            self._rewind()
        self._ran = True
        cols = self.plans[0].columns
        W = np.zeros((C + 1, N, cols.width))
        W[0] = self._row0
        x_last = [self._row0[i, p.xcol] + p.xoff for i, p in enumerate(self.plans)]
        v_last = [self._row0[i, p.vcol] for i, p in enumerate(self.plans)]
        e_last = [np.zeros(self.P) for _ in range(N)]
        stats = [
            _Stats(RunStats(p.system.law, p.port_sizes, x_last[i], e_last[i]))
            for i, p in enumerate(self.plans)
        ]
        active = np.ones(N, dtype=bool)
        if self._hw is not None:
            self._hw.reset(W[0])
        if self.guard is not None:
            self.guard.reset()
        done = 0
        while done < K and active.any():
            stop = min(done + C, K)
            steps = stop - done
            W[:steps, :, cols.input] = self._input_chunk(done, stop)
            W[:, :, cols.one] = 1.0
            self._advance(W, steps, None if active.all() else active, done)
            for i in np.flatnonzero(active):
                self._chunk(i, W[: steps + 1, i], done, x_last, v_last, e_last, stats[i])
                if stats[i].status != "completed":
                    active[i] = False
                    self._G[i] = 0.0
            W[0] = W[steps]
            done = stop
            if progress is not None:
                progress(done, K)
        return [self._summary(i, st) for i, st in enumerate(stats)]

    def _input_chunk(self, start: int, stop: int) -> np.ndarray:
        """``(stop - start, N or 1, n)``: every sample's exogenous forces over steps ``start .. stop - 1``."""
        if self._same_inputs:
            return self.plans[0].input_series(start, stop)[:, None, :]
        return np.stack([p.input_series(start, stop) for p in self.plans], axis=1)

    def _chunk(
        self,
        i: int,
        rows: np.ndarray,
        base: int,
        x_last: list[np.ndarray],
        v_last: list[np.ndarray],
        e_last: list[np.ndarray],
        st: _Stats,
    ) -> None:
        """Energies, checks and summary updates of sample ``i`` over one chunk, as ``Simulation.run``
        (``rows``: the chunk's rows after the row it starts from, which comes first)."""
        plan = self.plans[i]
        prev, rows = rows[0], rows[1:]
        chunk = measure(plan, rows, x_last[i], v_last[i], e_last[i])
        keep = rows.shape[0]
        bad = first_bad(plan, prev, chunk, rows, base)
        if bad is not None:
            stop, why = bad
            keep = stop - base
            st.status, st.message = "diverged", f"diverged at t = {stop * self.dt:.6g} s: {why}"
        x, e = chunk.position[: keep + 1], chunk.energy[:keep]
        st.steps = base + keep
        if keep:
            u = rows[:keep, plan.columns.control]
            st.run.update(base, x[1:], chunk.force[:keep], u, e, chunk.total[:keep])
            x_last[i], v_last[i], e_last[i] = x[-1].copy(), chunk.velocity[keep].copy(), e[-1].copy()

    def _summary(self, i: int, st: _Stats) -> dict[str, Any]:
        out = self._base_summary(i, st)
        hw = self._hw
        if hw is not None and hw.active:
            out["actuators"] = actuator_summary(
                tuple(a.label for a in hw.actuators),
                self.dt,
                hw.peak_demand[i],
                hw.peak_torque[i],
                hw.peak,
                hw.continuous,
                hw.saturated[i],
            )
        return out

    def _base_summary(self, i: int, st: _Stats) -> dict[str, Any]:
        r = st.run
        return {
            "status": st.status,
            "message": st.message,
            "steps": st.steps,
            "n_steps": self.n_steps,
            "energy_min": r.total_min,
            "t_energy_min": r.k_total_min * self.dt,
            "energy_final": r.total_final,
            "energy_peak": r.total_peak,
            "port_energy_min": [float(v) for v in r.energy_min],
            "max_position_error": max(r.error_max.values()) if r.error_max else None,
            **({} if self.guard is None else {"guard": self.guard.stats(i)}),
        }


def _field(model: mujoco.MjModel, name: str) -> np.ndarray:
    obj = model.opt if name.startswith("opt.") else model
    return np.asarray(getattr(obj, name.removeprefix("opt.")))


def _differs(name: str, base: mujoco.MjModel, models: Sequence[mujoco.MjModel]) -> bool:
    """Whether field ``name`` of any of ``models`` is not equal to ``base``'s (NaN unequal), compared
    in one operation over the stacked fields."""
    ref = _field(base, name)
    vals = [_field(m, name) for m in models]
    if any(v.shape != ref.shape for v in vals):
        return True
    return not np.array_equal(np.stack(vals), np.broadcast_to(ref, (len(vals), *ref.shape)))


def _farthest(fields: Sequence[str], base: mujoco.MjModel, models: Sequence[mujoco.MjModel]) -> int:
    """Index of the model whose ``fields`` differ most from ``base``'s (largest relative change)."""
    dist = np.zeros(len(models))
    for f in fields:
        ref = _field(base, f).astype(float)
        vals = np.stack([_field(m, f) for m in models]).astype(float)
        rel = np.abs(vals - ref) / (np.abs(ref) + 1.0)
        dist = np.maximum(dist, rel.reshape(len(models), -1).max(axis=1, initial=0.0))
    return int(np.argmax(dist))


def _same_model(a: mujoco.MjModel, b: mujoco.MjModel) -> bool:
    """Every batch model field of ``a`` equal to ``b``'s (NaN equal to NaN)."""
    return all(
        np.array_equal(_field(a, f), _field(b, f), equal_nan=np.issubdtype(_field(a, f).dtype, np.floating))
        for f in mujoco.batch.MODEL_FIELDS
    )


def _same_inputs(a: StepPlan, b: StepPlan) -> bool:
    """Whether two plans' scenarios specify the same input at every port (then the same series)."""
    pa, pb = a.system.scenario.ports, b.system.scenario.ports
    if list(pa) != list(pb):
        return False
    for name in pa:
        x, y = pa[name].input, pb[name].input
        if type(x) is not type(y) or not dataclasses.is_dataclass(x):
            return False
        for f in dataclasses.fields(x):
            u, v = getattr(x, f.name), getattr(y, f.name)
            same = np.array_equal(u, v) if isinstance(u, np.ndarray) or isinstance(v, np.ndarray) else u == v
            if not same:
                return False
    return True
