"""The closed-loop simulation: the devices in MuJoCo, the sampled law, and a termination and an input
closing every port, at the scenario's time step, stepped as the plan (:mod:`teleop.sim.plan`) says.

The loop
--------
One ``MjData`` per device (a model used by two devices is simulated twice), on the plan's simulated
model (locked joints removed, the terminations' mass and damping added, ``opt.timestep`` the
scenario's ``dt``); every device starts at rest at its operating point, with its controls and
activations at their operating values. Step ``k`` (``t_k = k dt``):

1. the delayed law outputs of ``N_g`` steps ago are copied into the row, and an optional operator
   writes the exogenous forces ``F*_k`` from the port state;
2. ``W[k + 1, :R] = G @ W[k]``: the termination states and the known port force
   ``f_k = F*_k - T_k V``, the controller forces ``U_k`` of the sampled law
   (:class:`controllers.discrete.DiscreteLaw`) fed ``[x_k; V_k; f_k]``, and the generalized forces
   ``J^T (U_k + f_k)`` of joint ports;
3. ``qfrc_applied`` (plus ``J^T`` of site forces), one MuJoCo step, and the new state into row
   ``k + 1``.

Forces go in as generalized forces (``qfrc_applied``), not through the models' actuators (``ctrl``):
the analysis is linear and unsaturated, so actuator gains, control ranges and force limits do not
apply to the controller's output.

Speed and allocation
--------------------
One step is a matrix-vector product into preallocated history, a copy into ``qfrc_applied``,
``mj_step`` and two copies of the new state: no array is allocated (tested with :mod:`tracemalloc`).
The copies go through memoryviews of the flat history and of MuJoCo's arrays (a ``memcpy`` each, about
a third of the cost of numpy's slice assignment on a few numbers); without delays, an operator, hardware
stages, a guard, wave variables or site ports the step runs in a tight loop of exactly these calls (the
product into a fixed buffer that ``qfrc_applied`` is copied from, the buffer then into the history row);
with the hardware stages alone, in a loop that adds theirs (on Python floats for a single run,
:meth:`teleop.sim.hardware.HardwareStage.bind`). Every path gives the same bits as the plain numpy loop
of the module docstring (``tests/test_sim_reference.py``).
The fused map is checked against ``DiscreteLaw.step`` and ``DiscreteTermination.step`` in the tests.

Long runs
---------
A run whose history and series would take more than :data:`teleop.sim.stream.KEEP_BYTES` streams
(:mod:`teleop.sim.stream`): the history is a window slid after every check chunk (the longest delay
line's lag carried over, the inputs computed per chunk), the series keep every ``stride``-th sample,
and the summary's extremes are reduced over every step. Memory is bounded whatever the duration.

Divergence and determinism
--------------------------
Every :data:`teleop.sim.checks.CHECK_EVERY` steps the new rows are measured and checked
(:mod:`teleop.sim.checks`; here MuJoCo's warning counters are read as well). The run stops with
``diverged at t = ...`` and keeps everything up to the first offending sample. Ctrl-C stops it the
same way (``interrupted``). The loop has no randomness and a fixed operation order: the same
scenario gives bit-identical arrays.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np

from teleop.errors import UserError
from teleop.limits import check_job
from teleop.sim.checks import CHECK_EVERY, first_bad, measure
from teleop.sim.guard import make_guard
from teleop.sim.hardware import HardwareStage
from teleop.sim.plan import DevicePlan, StepPlan, compile_plan
from teleop.sim.result import SimResult
from teleop.sim.stream import KEEP_BYTES, Kept, Layout, RunStats, layout
from teleop.sim.wave import make_wave
from teleop.system import System

__all__ = ["Operator", "Simulation", "simulate", "check_memory"]


class Operator(Protocol):
    """A scripted operator: every step it turns the port state into the exogenous forces ``F*``."""

    def reset(self) -> None:
        """Return to the initial state (called at the start of :meth:`Simulation.run`)."""

    def step(self, t: float, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """Write ``F*`` of every port DOF at time ``t`` into ``out`` (prefilled with the scenario's
        input) from the port positions ``x`` and velocities ``v``; must not keep the arrays."""


class Simulation:
    """A scenario's closed loop, built once, run by :meth:`run`.

    Parameters
    ----------
    source
        The scenario's devices, law and analysis view (:func:`teleop.system.build_system`), or a plan
        already compiled from them (:func:`teleop.sim.plan.compile_plan`).
    stream
        ``None``: stream when the whole run would hold more than ``keep_bytes``
        (:func:`teleop.sim.stream.layout`); ``True`` or ``False`` to choose (a scripted operator
        needs ``False``).
    keep_bytes
        What a streamed run's kept series may take (bytes).

    Attributes
    ----------
    plan
        The compiled plan it steps.
    layout
        How the run holds its history and series (:class:`teleop.sim.stream.Layout`).
    history
        ``(n_steps + 1, width)``: the rows of the run (:class:`teleop.sim.plan.Columns`), inputs
        prefilled; when streaming, the window of ``layout.window`` rows.

    Raises
    ------
    UserError
        A termination the simulator cannot realize (a mass-like part on a site port).
    """

    def __init__(
        self, source: System | StepPlan, *, stream: bool | None = None, keep_bytes: float = KEEP_BYTES
    ) -> None:
        plan = source if isinstance(source, StepPlan) else compile_plan(source)
        self.plan = plan
        self.system, self.dt, self.n_steps, self.n = plan.system, plan.dt, plan.n_steps, plan.n
        self.labels, self.notes = plan.labels, list(plan.notes)
        cols = plan.columns
        lay = self.layout = check_memory(plan, stream, keep_bytes)
        self._datas = [dv.initial_data() for dv in plan.devices]
        self.history = np.zeros((lay.window, cols.width))
        self.history[0] = plan.initial_row(self._datas)
        if not lay.stream:
            self.history[: self.n_steps, cols.input] = plan.input_series()
        self.history[:, cols.one] = 1.0
        self._jac = [[np.zeros((3, dv.model.nv)) for _ in dv.sites] for dv in plan.devices]
        for dv, data, jacs in zip(plan.devices, self._datas, self._jac, strict=True):
            for s, jac in zip(dv.sites, jacs, strict=True):
                mujoco.mj_jacSite(dv.model, data, jac, None, s.site)
        self._tmp = [np.zeros(dv.model.nv) for dv in plan.devices]
        self._vtmp = np.zeros(3)
        self._op = (np.zeros(self.n), np.zeros(self.n), np.zeros(self.n))
        self._delays = tuple((d.lag, d.line, d.ring) for d in plan.delays)
        self._plain = tuple(
            (dv.model, data, data.qfrc_applied, data.qpos, data.qvel, dv.qfrc, dv.qpos_cols, dv.qvel_cols)
            for dv, data in zip(plan.devices, self._datas, strict=True)
            if not dv.sites
        )
        # the per-step copies of plain devices as memoryview slices of the flat history (a memcpy each,
        # a third of what numpy's slice assignment costs on arrays of a few numbers): per device the
        # model, data, its qfrc_applied, qpos and qvel as memoryviews, and the row offsets of the columns
        self._flat = memoryview(self.history.reshape(-1))
        self._outs = self.history[:, : cols.R]  # the fused map's outputs of every row
        self._fast = tuple(
            (m, d, memoryview(f), memoryview(q), memoryview(v), cf.start, cf.stop, cq.start, cq.stop)
            + (cv.start, cv.stop)
            for m, d, f, q, v, cf, cq, cv in self._plain
        )
        # the plain path's law output: a fixed buffer (no row view made per step), copied into the
        # history whole, and per plain device its generalized forces in it
        self._out = np.zeros(cols.R)
        self._mout = memoryview(self._out)
        self._out_f = tuple(self._mout[cf.start : cf.stop] for *_, cf, _cq, _cv in self._plain)
        self._devs = tuple(
            (m, d, f, q, v, q0, q1, v0, v1, fo)
            for (m, d, f, q, v, _f0, _f1, q0, q1, v0, v1), fo in zip(self._fast, self._out_f, strict=True)
        )
        self._with_sites = tuple(i for i, dv in enumerate(plan.devices) if dv.sites)
        self._warn0 = self._warning_counts()
        hw = HardwareStage([plan], record=self.n_steps, site_jacobians=self._jac)
        self._hw = hw if (hw.active or hw.quantized or hw.noisy) else None
        if self._hw is not None:
            self._hw.reset(self.history[0:1])
            self._hw.bind(self.history)
        self.guard = make_guard([plan], self.n_steps, self._hw)  # [guard]: teleop.sim.guard
        self.wave = make_wave([plan], self.n_steps)  # [guard] type = "wave": teleop.sim.wave
        self._ran = False

    def _rewind(self) -> None:
        """Back to the state the simulation was built in, so that a second :meth:`run` is the first one
        again: every device's data at rest at the operating point (in place: the per-step views point
        into it), row 0, the inputs (an operator writes its forces over them) and the site Jacobians."""
        plan, W, cols = self.plan, self.history, self.plan.columns
        for dv, data in zip(plan.devices, self._datas, strict=True):
            dv.reset_data(data)
        W[0] = plan.initial_row(self._datas)
        if not self.layout.stream:
            W[: self.n_steps, cols.input] = plan.input_series()
        for dv, data, jacs in zip(plan.devices, self._datas, self._jac, strict=True):
            for st, jac in zip(dv.sites, jacs, strict=True):
                mujoco.mj_jacSite(dv.model, data, jac, None, st.site)
        self._warn0 = self._warning_counts()

    def device_data(self, name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The simulated model and data of device ``name`` (for an operator that reads contacts)."""
        for dv, data in zip(self.plan.devices, self._datas, strict=True):
            if dv.name == name:
                return dv.model, data
        raise KeyError(name)

    @property
    def hardware(self) -> HardwareStage | None:
        """The run's hardware stages (:class:`teleop.sim.hardware.HardwareStage`: its actuators'
        records, the electrical lag's motor states), or ``None`` without hardware effects in the loop."""
        return self._hw

    # ------------------------------------------------------------------ the per-step path
    def advance(self, start: int, stop: int, operator: Operator | None = None) -> int:
        """Run steps ``start .. stop - 1`` (the per-step path; allocates nothing).

        With an ``operator``, step ``k`` first calls ``operator.step(t_k, x_k, v_k, out)`` with the
        port positions and velocities at ``t_k`` (preallocated arrays) and uses ``out`` (prefilled
        with the scenario's input) as the exogenous force ``F*_k`` of every port.

        Returns the number of steps completed (``stop`` unless interrupted by Ctrl-C).
        """
        plan = self.plan
        W, R, gdot = self.history, plan.columns.R, plan.G.dot  # bound: skips numpy's dispatch
        delays, fast, with_sites = self._delays, self._fast, self._with_sites
        xcol, vcol, xoff, cin, dt, add = plan.xcol, plan.vcol, plan.xoff, plan.columns.input, self.dt, np.add
        ox, ov, of = self._op
        before = bool(delays) or operator is not None
        hw = self._hw  # hardware stages (teleop.sim.hardware): sensing before the law, actuation after
        guard, restep, wave = self.guard, self._restep, self.wave
        step, flat, width = mujoco.mj_step, self._flat, W.shape[1]
        k, o = start, (start + 1) * width  # o: offset of row k + 1 in the flat history
        try:
            if not (before or hw is not None or wave is not None or guard is not None or with_sites):
                # the plain path: the law into the fixed buffer, every device stepped from it, then the
                # law's outputs and the devices' states into row k + 1
                obuf, mout = self._out, self._mout
                if len(fast) == 1:  # one device: its loop unrolled
                    ((m, d, f, q, v, _f0, _f1, q0, q1, v0, v1),) = fast
                    (fo,) = self._out_f
                    for row in W[start:stop]:
                        gdot(row, obuf)
                        f[:] = fo
                        step(m, d)
                        flat[o : o + R] = mout
                        flat[o + q0 : o + q1] = q
                        flat[o + v0 : o + v1] = v
                        o += width
                    return stop
                devs = self._devs
                for row in W[start:stop]:
                    gdot(row, obuf)
                    for m, d, f, q, v, q0, q1, v0, v1, fo in devs:
                        f[:] = fo
                        step(m, d)
                        flat[o + q0 : o + q1] = q
                        flat[o + v0 : o + v1] = v
                    flat[o : o + R] = mout
                    o += width
                return stop
            if hw is not None and not (before or wave is not None or guard is not None or with_sites):
                # the hardware path: sensing, the law, actuation, every device
                sense, actuate = hw.sense_at, hw.actuate_at
                for row, out in zip(W[start:stop], self._outs[start + 1 : stop + 1], strict=True):
                    sense(k)
                    gdot(row, out)
                    actuate(k)
                    for m, d, f, q, v, f0, f1, q0, q1, v0, v1 in fast:
                        f[:] = flat[o + f0 : o + f1]
                        step(m, d)
                        flat[o + q0 : o + q1] = q
                        flat[o + v0 : o + v1] = v
                    k += 1
                    o += width
                return stop
            row = W[start]
            for nxt in W[start + 1 : stop + 1]:
                if before:  # delay lines, then the operator, write into the row of step k
                    for lag, line, ring in delays:
                        if k >= lag - 1:
                            row[line] = W[k - lag + 1, ring]
                    if operator is not None:  # F*_k from x_k, V_k
                        row.take(xcol, out=ox)
                        add(ox, xoff, out=ox)
                        row.take(vcol, out=ov)
                        of[:] = row[cin]
                        operator.step(k * dt, ox, ov, of)
                        row[cin] = of
                if hw is not None:
                    hw.sense_at(k)
                if wave is not None:  # the delayed lines read from the wave channels' ends
                    wave.step(W[k, None], k)
                gdot(row, out=nxt[:R])
                if hw is not None:
                    hw.actuate_at(k)
                for m, d, f, q, v, f0, f1, q0, q1, v0, v1 in fast:
                    f[:] = flat[o + f0 : o + f1]
                    step(m, d)
                    flat[o + q0 : o + q1] = q
                    flat[o + v0 : o + v1] = v
                if with_sites:
                    for i in with_sites:
                        self._site_step(i, nxt)
                if guard is not None:  # may correct U_k and step the devices again (restep)
                    guard.step(W[k, None], W[k + 1, None], k, restep)  # (1, width) views
                row = nxt
                k += 1
                o += width
            return stop
        except KeyboardInterrupt:
            return o // width - 1

    def _restep(self, k: int) -> None:
        """Step the devices again from the state of row ``k`` with the forces of row ``k + 1`` (a
        guard's correction; joint ports only, so every device is plain). The copies go through the
        memoryviews of the per-step path (a memcpy each)."""
        flat, width, step = self._flat, self.history.shape[1], mujoco.mj_step
        o, p = k * width, (k + 1) * width  # offsets of rows k and k + 1 in the flat history
        for m, d, f, q, v, f0, f1, q0, q1, v0, v1 in self._fast:
            q[:] = flat[o + q0 : o + q1]
            v[:] = flat[o + v0 : o + v1]
            d.time -= m.opt.timestep
            f[:] = flat[p + f0 : p + f1]
            step(m, d)
            flat[p + q0 : p + q1] = q
            flat[p + v0 : p + v1] = v

    def _site_step(self, i: int, nxt: np.ndarray) -> None:
        dv: DevicePlan = self.plan.devices[i]
        m, d, tmp, jacs = dv.model, self._datas[i], self._tmp[i], self._jac[i]
        d.qfrc_applied[:] = nxt[dv.qfrc]
        for s, jac in zip(dv.sites, jacs, strict=True):
            np.dot(jac.T, nxt[s.force], out=tmp)
            d.qfrc_applied += tmp
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        nxt[dv.qpos_cols] = d.qpos
        nxt[dv.qvel_cols] = d.qvel
        for s, jac in zip(dv.sites, jacs, strict=True):
            mujoco.mj_jacSite(m, d, jac, None, s.site)
            nxt[s.pos] = d.site_xpos[s.site]
            np.dot(jac, d.qvel, out=self._vtmp)
            nxt[s.vel] = self._vtmp

    # ------------------------------------------------------------------ checks and results
    def _warning_counts(self) -> list[list[int]]:
        out = []
        for data in self._datas:
            w = data.warning  # index it: iterating the bound list is ~20x slower
            out.append([int(w[i].number) for i in range(len(w))])
        return out

    def _warnings(self) -> list[str]:
        """MuJoCo warnings raised since the start, one line each."""
        out = []
        for dv, now, before in zip(self.plan.devices, self._warning_counts(), self._warn0, strict=True):
            for i, (a, b) in enumerate(zip(now, before, strict=True)):
                if a > b:
                    out.append(f"{dv.name}: MuJoCo warning {mujoco.mjtWarning(i).name} ({a - b}x)")
        return out

    def _slide(self, done: int, stop: int, off: int) -> int:
        """Make room in the streamed window for steps ``done .. stop - 1`` and write their inputs.

        ``off`` is the step index of the window's row 0; when the chunk does not fit, the rows from
        ``done - lead`` to ``done`` move to the top and the rest is cleared as a new run's rows are.
        Returns the new ``off``.
        """
        W, lay, cols = self.history, self.layout, self.plan.columns
        at = done - off
        if stop - off > lay.window - 1:
            W[: lay.lead + 1] = W[at - lay.lead : at + 1]
            W[lay.lead + 1 :] = 0.0
            W[lay.lead + 1 :, cols.one] = 1.0
            off, at = done - lay.lead, lay.lead
        W[at : at + stop - done, cols.input] = self.plan.input_series(done, stop)
        return off

    def run(
        self,
        progress: Callable[[int, int], None] | None = None,
        operator: Operator | None = None,
        until: Callable[[], bool] | None = None,
    ) -> SimResult:
        """Simulate the whole scenario (or until divergence or Ctrl-C), from rest: a second call on
        the same simulation repeats the first.

        Parameters
        ----------
        progress
            Called as ``progress(steps_done, n_steps)`` after every :data:`CHECK_EVERY` steps.
        operator
            Turns the port state into the exogenous forces every step (see :meth:`advance`);
            ``operator.reset()`` is called first. The recorded history holds the forces it wrote.
        until
            Checked after every :data:`CHECK_EVERY` steps: when it returns True the run ends there
            (status ``completed``, ``stop_time`` set, ``message`` says so: a scripted task that is done).

        Raises
        ------
        UserError
            An operator on a streamed run (a scripted task keeps every step).
        """
        plan, W, lay = self.plan, self.history, self.layout
        if self._ran:
            self._rewind()
        self._ran = True
        if operator is not None:
            if lay.stream:
                raise UserError(
                    f"duration = {self.n_steps * self.dt:g} s: a scripted operator needs every step in "
                    "memory, and this run is too long to hold them (shorten --duration)"
                )
            operator.reset()
        if self._hw is not None:
            self._hw.reset(self.history[0:1])
        if self.guard is not None:
            self.guard.reset()
        if self.wave is not None:
            self.wave.reset(self.history[0:1])
        N = self.n_steps
        x, v, e = W[0, plan.xcol] + plan.xoff, W[0, plan.vcol].copy(), np.zeros(len(plan.port_sizes))
        kept = Kept(plan, lay.kept, lay.stride)
        kept.start(W[0], x, v, e)
        stats = RunStats(plan.system.law, plan.port_sizes, x, e)
        ctl = plan.columns.control
        done, off, status, message, stop_time = 0, 0, "completed", None, None
        start = time.perf_counter()
        try:
            while done < N:
                stop = min(done + CHECK_EVERY, N)
                if lay.stream:
                    off = self._slide(done, stop, off)
                reached = off + self.advance(done - off, stop - off, operator)
                rows = W[done + 1 - off : reached + 1 - off]
                chunk = measure(plan, rows, x, v, e)
                bad = first_bad(plan, W[done - off], chunk, rows, done, self._warnings())
                upto = reached - done if bad is None else bad[0] - done
                kept.add(done, chunk, rows, upto)
                x_new, e_new = chunk.position[1 : upto + 1], chunk.energy[:upto]
                stats.update(done, x_new, chunk.force[:upto], rows[:upto, ctl], e_new, chunk.total[:upto])
                x, v = chunk.position[upto], chunk.velocity[upto]
                e = chunk.energy[upto - 1] if upto else e
                if bad is not None:
                    done, why = bad
                    status, stop_time = "diverged", done * self.dt
                    message = f"diverged at t = {stop_time:.6g} s: {why}"
                    break
                done = reached
                if reached < stop:
                    status, stop_time = "interrupted", done * self.dt
                    message = f"interrupted at t = {stop_time:.6g} s"
                    break
                if progress is not None:
                    progress(done, N)
                if until is not None and done < N and until():
                    stop_time = done * self.dt
                    message = f"ended at t = {stop_time:.6g} s: the task is done"
                    break
        except KeyboardInterrupt:
            status, stop_time = "interrupted", done * self.dt
            message = f"interrupted at t = {stop_time:.6g} s"
        wall = time.perf_counter() - start
        kept.finish(done, W[done - off], x, v, e)
        c, k = kept.count, kept.steps

        def cut(a: np.ndarray, m: int) -> np.ndarray:  # the kept series are this run's own: a view
            return a[:m] if 2 * m >= a.shape[0] else a[:m].copy()  # unless mostly unused (stopped early)

        energy = cut(kept.energy, c)
        return SimResult(
            scenario=plan.scenario,
            dt=self.dt,
            port_names=plan.port_names,
            port_sizes=plan.port_sizes,
            labels=self.labels,
            time=kept.index[:c] * self.dt,
            position=cut(kept.position, c),
            velocity=cut(kept.velocity, c),
            force=cut(kept.force, k),
            control=cut(kept.control, k),
            energy=energy,
            total_energy=energy.sum(axis=1),
            qpos=tuple(cut(q, c) for q in kept.qpos),
            models=tuple(dv.model for dv in plan.devices),
            device_names=tuple(dv.name for dv in plan.devices),
            n_steps=N,
            status=status,
            message=message,
            stop_time=stop_time,
            wall_time=wall,
            notes=tuple(self.notes),
            stride=lay.stride,
            steps_done=done,
            stats=stats,
            **self._actuator_fields(done),
            guard=None if self.guard is None else self.guard.log(done),
            wave=None if self.wave is None else self.wave.log(done),
        )

    def _actuator_fields(self, K: int) -> dict:
        """The actuators' series of the first ``K`` steps (:class:`SimResult`), empty without any."""
        hw = self._hw
        if hw is None or not hw.active:
            return {}
        return {
            "actuators": tuple(a.label for a in hw.actuators),
            "actuator_demand": hw.demand[:K].copy(),
            "actuator_torque": hw.torque[:K].copy(),
            "actuator_limit": hw.limit[:K].copy(),
            "actuator_peak": hw.peak.copy(),
            "actuator_continuous": hw.continuous.copy(),
            "saturated_steps": hw.saturated[0].copy(),
        }


def check_memory(plan: StepPlan, stream: bool | None = None, keep_bytes: float = KEEP_BYTES) -> Layout:
    """The layout of a run of ``plan`` (:func:`teleop.sim.stream.layout`), refused when its memory
    is over the limit (:func:`teleop.limits.check_job`; what :class:`Simulation` checks first).

    Raises
    ------
    UserError
        One line naming the duration, the estimate and the limit.
    """
    lay = layout(plan, stream, keep_bytes)
    held = f"streamed, one sample in {lay.stride} kept" if lay.stream else "held in memory"
    check_job(
        f"{plan.n_steps} steps of dt = {plan.dt:g} s {held}",
        f"duration = {plan.n_steps * plan.dt:g} s",
        memory=lay.memory,
        lower="shorten --duration",
    )
    return lay


def simulate(system: System, progress: Callable[[int, int], None] | None = None) -> SimResult:
    """Build and run the closed loop of ``system`` (see :class:`Simulation`)."""
    return Simulation(system).run(progress)
