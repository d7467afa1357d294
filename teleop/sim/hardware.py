"""The hardware stages of the loop: sensing before the law, actuation after it (:mod:`teleop.hardware`).

Step ``k`` of a plan with hardware effects is (:meth:`teleop.sim.loop.Simulation.advance`, and the
same vectorized over samples in :mod:`teleop.sim.batch`):

1. **sensing** (:meth:`HardwareStage.sense`, before the fused map): with encoders the law reads the
   joint angle rounded to whole counts, ``q_s = r round(q / r)`` (``r = 2 pi / (counts ratio)``, the
   encoder zero at the model's zero), and the backward difference ``(q_s[k] - q_s[k - 1]) / dt`` as
   the velocity (zero at the first step; ports on sites and joints without encoders are read
   exactly). The law's optional first-order velocity filter (``controller.velocity_cutoff``) is part
   of the law, in its transfer view and in the fused map alike. Without quantization the backward
   difference *is* MuJoCo's velocity (its semi-implicit step moves a hinge by ``dt V[k]``), so the
   linear analysis, which reads quantization as the identity, sees the same law. Force sensors add a
   bias and white noise (standard deviation ``force_noise``, seeded by the scenario's ``seed``) to
   the port force the law reads, where the law uses force.
2. the fused map (law, terminations, ``J^T``), unchanged;
3. **actuation** (:meth:`HardwareStage.actuate`, before MuJoCo's step): per motor joint (the
   device's independent coordinates) the demand is the law's output on that joint plus the gravity
   compensation ``(1 + e) T^T g(q_s)`` (``g`` from MuJoCo's own bias forces, ``mj_rne`` at zero
   velocity, at the measured configuration; ``T`` the linearization's basis of independent
   coordinates, constant for the parallelogram devices shipped); with saturation the applied torque
   is the demand clipped to the peak limit (the actuator's ``ctrlrange`` times its gear), or to the
   continuous limit while the first-order thermal model ``theta' = (tau^2 / tau_c^2 - theta) /
   t_thermal`` (normalized: ``theta = 1`` is the steady state at the continuous torque) is at or above
   1. The generalized forces of the step then carry the applied torque instead of the law's demand.
   A site port's Cartesian force ``U`` enters the demand as the motor torques ``T^T J^T U`` (``J`` the
   site's Jacobian at the current state) and is clipped with the rest; the site then carries the
   port's own force only.
4. **electrical lag** (``[hardware] electrical``, after the clip): the motor torque ``tau`` follows
   the applied torque ``m`` (held over the step) with the winding's time constant ``t_e = L / R``,
   ``t_e tau' = m - tau``. Over a step, exactly, ``tau(t) = m_k + (tau_k - m_k) exp(-(t - t_k) / t_e)``:
   the next value is ``tau_{k+1} = a tau_k + (1 - a) m_k`` with ``a = exp(-dt / t_e)``, and MuJoCo,
   which holds a generalized force over its step, gets the one of the same impulse, the mean
   ``m_k + beta (tau_k - m_k)`` with ``beta = (t_e / dt) (1 - a)`` (:func:`electrical_lag`). The
   motor starts in steady state (``tau_0 = m_0``). The linear step of the gate
   (:class:`teleop.sim.linear.LinearStep`) carries the same recursion as a state per motor.

The recorded history keeps the law's demand in its ``control`` columns and the applied generalized
forces in ``qfrc``; :class:`HardwareStage` keeps per actuator the demand, the applied torque and the
steps spent saturated (``|demand| > limit``). Nothing is allocated per step.

How the analysis sees it: the electrical lag exactly (the same coefficients); gravity compensation
exactly (the linearization and the gate's sampled step are of the compensated dynamics, gravity
scaled by ``-e``, so a model error's residual gravity stiffness appears in ``Z``); the velocity
filter exactly; viscous friction exactly. Saturation, dry (Coulomb) friction, quantization and
sensor noise are nonlinear or exogenous: outside the linear guarantee (the gate says so).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from analysis.hardware import MotorLag, dither_condition, electrical_lag
from teleop.errors import UserError
from teleop.sim.plan import StepPlan
from teleop.system import System

__all__ = [
    "Actuator",
    "electrical_lag",
    "HardwareStage",
    "actuators",
    "actuator_summary",
    "hardware_notes",
    "port_hardware",
    "port_lag",
    "dither_friction",
]


@dataclass(frozen=True)
class Actuator:
    """A motor joint of a device with saturation or gravity compensation.

    Attributes
    ----------
    label
        ``device.joint``.
    device, dof
        Device index and DOF index in its simulated model.
    column
        Row column of the DOF's generalized force.
    port_dof
        The port DOF whose law output drives it, or ``-1`` (no joint port on it).
    peak, continuous
        Peak and continuous torque limits (``inf``: none, or saturation off).
    thermal
        Thermal time constant (s), ``inf`` without a thermal model.
    electrical
        The winding's electrical time constant (s) when the lag acts, else 0.
    """

    label: str
    device: int
    dof: int
    column: int
    port_dof: int
    peak: float
    continuous: float
    thermal: float
    electrical: float = 0.0


def _motor_limit(model: mujoco.MjModel, jid: int) -> float:
    """Largest joint torque the joint's limited motor gives (``inf`` without one)."""
    best = np.inf
    trn = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    for i in range(model.nu):
        if int(model.actuator_trntype[i]) in trn and int(model.actuator_trnid[i, 0]) == jid:
            if model.actuator_ctrllimited[i]:
                lim = float(np.max(np.abs(model.actuator_ctrlrange[i]))) * abs(
                    float(model.actuator_gear[i, 0])
                )
                best = lim if not np.isfinite(best) else max(best, lim)
    return best


def actuators(plan: StepPlan) -> tuple[Actuator, ...]:
    """The motor joints of every device with saturation, gravity compensation or the electrical lag, in
    device order.

    Raises
    ------
    UserError
        The electrical lag on a device with site ports (their Cartesian force is not put through it).
    """
    out: list[Actuator] = []
    for d, (dv, dev) in enumerate(zip(plan.devices, plan.system.devices, strict=True)):
        hw = dv.hardware
        if hw is None or not (hw.saturation or hw.compensation or hw.electrical):
            continue
        if hw.electrical and dv.sites:
            raise UserError(
                f"hardware.electrical: device {dv.name!r} has site ports; the lag acts on motor joints, "
                "use its joint ports"
            )
        m = dv.model
        names = list(dev.lin.dofs)
        for name in dev.lin.coordinates:
            dof = names.index(name)
            jid = int(m.dof_jntid[dof])
            jname = m.joint(jid).name
            qa = int(m.jnt_qposadr[jid])
            port = -1
            for g in range(plan.n):
                if plan.xcol[g] == dv.qpos_cols.start + qa and plan.vcol[g] == dv.qvel_cols.start + dof:
                    port = g
            peak = _motor_limit(m, jid) if hw.saturation else np.inf
            jh = hw.joints.get(jname)
            cont = jh.continuous if (hw.saturation and jh is not None) else np.inf
            tau = jh.thermal if (hw.saturation and jh is not None) else np.inf
            lag = float(jh.electrical) if (hw.electrical and jh is not None and jh.electrical) else 0.0
            out.append(
                Actuator(f"{dv.name}.{jname}", d, dof, dv.qfrc.start + dof, port, peak, cont, tau, lag)
            )
    return tuple(out)


def port_hardware(system: System) -> tuple[np.ndarray, np.ndarray]:
    """Per port DOF: the encoder resolution the law reads (rad; 0 where it reads exactly) and the dry
    friction of the joint (N m; 0 without), as the scenario's ``[hardware]`` switches them."""
    res, fc = [], []
    for dev in system.devices:
        hw, m = dev.hardware, dev.lin.model
        for port in dev.lin.ports:
            for j in range(port.size):
                if port.kind != "joint" or hw is None:
                    res.append(0.0)
                    fc.append(0.0)
                    continue
                name = port.targets[j]
                jh = hw.joints.get(name)
                res.append(jh.resolution if (hw.quantization and jh is not None) else 0.0)
                dof = int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])
                fc.append(float(m.dof_frictionloss[dof]) if hw.friction else 0.0)
    return np.array(res), np.array(fc)


def port_lag(system: System) -> np.ndarray:
    """Per port DOF: the electrical time constant of its joint's motor where ``[hardware] electrical``
    acts on it (s), else 0."""
    out = []
    for dev in system.devices:
        hw = dev.hardware
        for port in dev.lin.ports:
            for j in range(port.size):
                jh = None if (hw is None or port.kind != "joint") else hw.joints.get(port.targets[j])
                tau = jh.electrical if (hw is not None and hw.electrical and jh is not None) else None
                out.append(float(tau or 0.0))
    return np.array(out)


def dither_friction(system: System) -> tuple[np.ndarray, np.ndarray] | None:
    """Abbott & Okamura's encoder-dither condition for the scenario's sampled law, per port DOF: the
    dry friction it needs (:func:`analysis.hardware.dither_condition`, with ``H(z)`` the map from sampled
    positions to the torque's mean over each sample: the law with backward-difference velocities,
    :func:`teleop.sim.hardware_basis.law_position_transfer`, through the motors' electrical lag where it
    acts, :meth:`analysis.hardware.MotorLag.mean`) and the friction the device has; ``None`` without
    encoders."""
    from teleop.sim.hardware_basis import law_position_transfer

    res, fc = port_hardware(system)
    if not np.any(res):
        return None
    dt, n = system.scenario.dt, system.law.n
    h, _, _ = law_position_transfer(system.law, dt)
    motor = MotorLag.of(port_lag(system), dt, n)
    return dither_condition(h if motor is None else motor.mean(h), res, n), fc


def hardware_notes(system: System) -> list[str]:
    """What of the hardware lies outside the linear analysis (for the gate's report), one line each."""
    out = []
    dither = dither_friction(system)
    if dither is not None:
        need, fc = dither
        short = [i for i in range(need.size) if need[i] > fc[i] and need[i] > 0]
        if short:
            labels = [
                name if m == 1 else f"{name}[{k}]"
                for name, m in zip(system.port_names, system.port_sizes, strict=True)
                for k in range(m)
            ]
            out.append(
                "encoder dither (Abbott & Okamura): passivity of the sampled law with quantized positions "
                "needs a dry friction of "
                + ", ".join(f"{need[i]:.3g} N m at {labels[i]} (the device has {fc[i]:.3g})" for i in short)
            )
    for dev in system.devices:
        hw = dev.hardware
        if hw is None:
            continue
        parts = []
        if hw.saturation:
            parts.append("motor saturation")
        if hw.friction and np.any(dev.lin.model.dof_frictionloss):
            parts.append("Coulomb friction")
        if hw.quantization:
            parts.append("encoder quantization")
        if hw.force_noise or hw.force_bias:
            parts.append("force-sensor noise and bias")
        if parts:
            out.append(
                f"{dev.spec.name}: {', '.join(parts)} act in the simulation and lie outside the linear "
                "guarantee (the analysis keeps viscous friction, the velocity filter and gravity "
                "compensation)"
            )
    return out


class HardwareStage:
    """Sensing and actuation of ``samples`` copies of a plan's loop (see the module docstring).

    Parameters
    ----------
    plans
        One plan per sample (same layout); hardware taken from the first.
    models
        Per sample, per device, the simulated model (for the gravity compensation's own data).
    record
        Steps to record per actuator (demand and applied torque of sample 0), 0 for none.
    site_jacobians
        Per device, the ``(3, nv)`` translational Jacobians of its site ports at the current state,
        kept up to date by the single run (:class:`teleop.sim.loop.Simulation`): with saturation the
        law's Cartesian force at a site port is turned into motor torques ``T^T J^T U`` and clipped
        with the rest (one sample only; the batch has no site ports).

    Attributes
    ----------
    actuators
        The motor joints it drives.
    demand, torque, limit
        ``(record, a)``: the demand, the applied torque and the limit in force of every step (sample 0).
    saturated
        ``(samples, a)``: steps with ``|demand| > limit``.
    peak_demand, peak_torque
        ``(samples, a)``: the largest ``|demand|`` and ``|applied|``.
    current, current_log
        With the electrical lag: ``(samples, a)`` the motor torque state ``tau_k`` (module docstring)
        and ``(record, a)`` its value at the start of every step (sample 0).
    """

    def __init__(
        self, plans: list[StepPlan], record: int = 0, site_jacobians: list[list[np.ndarray]] | None = None
    ) -> None:
        plan = plans[0]
        self.plan = plan
        N, n, dt = len(plans), plan.n, plan.dt
        self.N, self.dt = N, dt
        cols = plan.columns
        # sensing
        self.quantized = cols.sensed_x is not None
        res = np.ones(n)
        qmask = np.zeros(n)
        for dv in plan.devices:
            hw = dv.hardware
            if hw is None or not hw.quantization:
                continue
            for jname, jh in hw.joints.items():
                jid = mujoco.mj_name2id(dv.model, mujoco.mjtObj.mjOBJ_JOINT, jname)
                qa, da = int(dv.model.jnt_qposadr[jid]), int(dv.model.jnt_dofadr[jid])
                for g in range(n):
                    if plan.xcol[g] == dv.qpos_cols.start + qa and plan.vcol[g] == dv.qvel_cols.start + da:
                        res[g], qmask[g] = jh.resolution, 1.0
        self.resolution, self.qmask = res, qmask
        self._inv_res = 1.0 / res
        self._xa, self._sx, self._prev = np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, n))
        self._ve, self._vq = np.zeros((N, n)), np.zeros((N, n))
        # force sensors
        self.noisy = cols.force_error is not None
        if self.noisy:
            hw0 = next(dv.hardware for dv in plan.devices if dv.hardware is not None)
            self._bias, sigma = hw0.force_bias, hw0.force_noise
            seeds = [p.system.scenario.seed for p in plans]
            self._noise = np.stack(
                [sigma * np.random.default_rng(s).standard_normal((plan.n_steps, n)) for s in seeds], axis=1
            )
            self._noise += self._bias
        # actuation
        self.actuators = actuators(plan)
        acts = self.actuators
        a = len(acts)
        self.active = a > 0
        self._ucol = np.array([cols.control.start + max(x.port_dof, 0) for x in acts], dtype=int)
        self._umask = np.array([1.0 if x.port_dof >= 0 else 0.0 for x in acts])
        self._qcol = np.array([x.column for x in acts], dtype=int)
        self.peak = np.array([x.peak for x in acts])
        self.continuous = np.array([x.continuous for x in acts])
        self._thermal = bool(np.any(np.isfinite([x.thermal for x in acts])))
        tau = np.array([x.thermal for x in acts])
        self._rate = np.where(np.isfinite(tau), dt / np.where(np.isfinite(tau), tau, 1.0), 0.0)
        self._inv_c2 = np.where(np.isfinite(self.continuous), 1.0 / np.square(self.continuous), 0.0)
        self._u, self._dem, self._app = np.zeros((N, a)), np.zeros((N, a)), np.zeros((N, a))
        self._lim, self._q, self._abs = np.zeros((N, a)), np.zeros((N, a)), np.zeros((N, a))
        self._hot = np.zeros((N, a), dtype=bool)
        self.theta = np.zeros((N, a))
        self.saturated = np.zeros((N, a), dtype=np.int64)
        self.peak_demand, self.peak_torque = np.zeros((N, a)), np.zeros((N, a))
        self.demand, self.torque = np.zeros((record, a)), np.zeros((record, a))
        self.limit = np.zeros((record, a))
        lags = [electrical_lag(x.electrical, dt) for x in acts]
        self._lag_a = np.array([1.0 - la for la, _ in lags])  # 1 - a
        self._lag_b = np.array([b for _, b in lags])
        self.lagged = bool(np.any(self._lag_b))
        self.current = np.zeros((N, a))
        self.current_log = np.zeros((record if self.lagged else 0, a))
        self._dev = np.zeros((N, a))
        # gravity compensation: per device, its own data per sample and the map onto the actuators
        self._comp = []
        for d, (dv, dev) in enumerate(zip(plan.devices, plan.system.devices, strict=True)):
            hw = dv.hardware
            if hw is None or not hw.compensation:
                continue
            rows = [i for i, x in enumerate(acts) if x.device == d]
            names = list(dev.lin.dofs)
            idx = [names.index(c) for c in dev.lin.coordinates]
            tt = np.ascontiguousarray((1.0 + hw.model_error) * dev.lin.basis.T)  # (r, nv)
            models = [p.devices[d].model for p in plans]
            datas = [mujoco.MjData(m) for m in models]
            # the quantized port joints: (port DOF, qpos address)
            qsub = [
                (g, int(plan.xcol[g]) - dv.qpos_cols.start)
                for g in range(n)
                if self.qmask[g] and dv.qpos_cols.start <= plan.xcol[g] < dv.qpos_cols.stop
            ]
            assert [acts[i].dof for i in rows] == idx
            self._comp.append(
                (
                    models,
                    datas,
                    dv.qpos_cols,
                    tt,
                    np.zeros(len(idx)),
                    np.zeros(dv.model.nv),
                    slice(rows[0], rows[-1] + 1),
                    tuple(qsub),
                    plan.xoff,
                )
            )
        self.compensates = bool(self._comp)
        self._sites = []
        for d, (dv, dev) in enumerate(zip(plan.devices, plan.system.devices, strict=True)):
            hw = dv.hardware
            rows = [i for i, x in enumerate(acts) if x.device == d]
            if site_jacobians is None or hw is None or not hw.saturation or not dv.sites or not rows:
                continue
            tt = np.ascontiguousarray(dev.lin.basis.T)
            nv = dv.model.nv
            for st, jac in zip(dv.sites, site_jacobians[d], strict=True):
                axes = np.array(st.axes, dtype=int)
                self._sites.append(
                    (
                        jac,
                        axes,
                        slice(cols.control.start + st.dofs.start, cols.control.start + st.dofs.stop),
                        st.force.start + axes,
                        tt,
                        np.zeros((axes.size, nv)),
                        np.zeros(axes.size),
                        np.zeros(nv),
                        np.zeros(tt.shape[0]),
                        slice(rows[0], rows[-1] + 1),
                    )
                )

    @property
    def limits(self) -> np.ndarray:
        """``(samples, a)``: the torque limit in force at the step last actuated (peak, or continuous
        while hot; ``inf`` without saturation). Read-only view: a run-time guard that corrects the
        applied torque after :meth:`actuate` keeps it within these (:mod:`teleop.sim.guard`)."""
        view = self._lim.view()
        view.flags.writeable = False
        return view

    # ------------------------------------------------------------------ per step (no allocation)
    def reset(self, rows: np.ndarray) -> None:
        """Start a run from ``rows`` (``(N, width)``, step 0): the encoders read it, nothing moved."""
        self.theta[:] = 0.0
        self.saturated[:] = 0
        self.peak_demand[:] = 0.0
        self.peak_torque[:] = 0.0
        if self.quantized:
            self._quantize(rows)
            self._prev[:] = self._sx

    def _quantize(self, rows: np.ndarray) -> None:
        plan, xa, sx = self.plan, self._xa, self._sx
        np.take(rows, plan.xcol, axis=1, out=xa)
        np.multiply(xa, self._inv_res, out=sx)
        np.rint(sx, out=sx)
        np.multiply(sx, self.resolution, out=sx)
        np.subtract(sx, xa, out=sx)
        np.multiply(sx, self.qmask, out=sx)
        np.add(sx, xa, out=sx)
        np.add(sx, plan.xoff, out=sx)

    def sense(self, rows: np.ndarray, k: int) -> None:
        """Write what the law reads at step ``k`` into ``rows`` (``(N, width)``)."""
        cols = self.plan.columns
        if self.quantized:
            self._quantize(rows)
            vq, ve = self._vq, self._ve
            np.subtract(self._sx, self._prev, out=vq)
            np.multiply(vq, 1.0 / self.dt, out=vq)
            np.take(rows, self.plan.vcol, axis=1, out=ve)
            np.subtract(vq, ve, out=vq)
            np.multiply(vq, self.qmask, out=vq)
            np.add(vq, ve, out=vq)
            rows[:, cols.sensed_x] = self._sx
            rows[:, cols.sensed_v] = vq
            self._prev[:] = self._sx
        if self.noisy:
            rows[:, cols.force_error] = self._noise[k]

    def actuate(self, state: np.ndarray, rows: np.ndarray, k: int) -> None:
        """Replace the law's demand by the applied torques in the generalized forces of ``rows``
        (``(N, width)``, the new rows of step ``k``); the compensation is of the configuration in
        ``state`` (the rows of step ``k``)."""
        if not self.active:
            return
        u, dem, app, lim = self._u, self._dem, self._app, self._lim
        np.take(rows, self._ucol, axis=1, out=u)
        np.multiply(u, self._umask, out=u)
        dem[:] = u
        for jac, axes, ucols, fcols, tt, jbuf, us, nvbuf, rbuf, sl in self._sites:
            us[:] = rows[0, ucols]  # the law's Cartesian force at the site: motor torques T^T J^T U
            np.take(jac, axes, axis=0, out=jbuf)
            np.dot(jbuf.T, us, out=nvbuf)
            np.dot(tt, nvbuf, out=rbuf)
            dem[0, sl] += rbuf
            rows[0, fcols] -= us  # the site keeps the port's own force; the motors carry the law's
        for models, datas, qcols, tt, buf, rne, sl, qsub, xoff in self._comp:
            for i in range(self.N):
                m, d = models[i], datas[i]
                d.qpos[:] = state[i, qcols]
                for g, qa in qsub:
                    d.qpos[qa] = self._sx[i, g] - xoff[g]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_rne(m, d, 0, rne)
                np.dot(tt, rne, out=buf)
                dem[i, sl] += buf
        if self._thermal:
            np.greater_equal(self.theta, 1.0, out=self._hot)
            lim[:] = self.peak
            np.copyto(lim, self.continuous, where=self._hot)
        else:
            lim[:] = self.peak
        np.negative(lim, out=app)
        np.maximum(dem, app, out=app)
        np.minimum(app, lim, out=app)
        if self.lagged:  # the winding's lag: mean over the step, then the next state (exact)
            cur, dev = self.current, self._dev
            if k == 0:
                cur[:] = app  # steady state at the first step
            if k < self.current_log.shape[0]:
                self.current_log[k] = cur[0]
            np.subtract(cur, app, out=dev)  # tau_k - m_k
            np.multiply(dev, self._lag_a, out=self._abs)
            np.subtract(cur, self._abs, out=cur)  # tau_{k+1} = tau_k - (1 - a) (tau_k - m_k)
            np.multiply(dev, self._lag_b, out=dev)
            np.add(app, dev, out=app)  # m_k + beta (tau_k - m_k)
        np.abs(dem, out=self._abs)
        np.maximum(self.peak_demand, self._abs, out=self.peak_demand)
        np.greater(self._abs, lim, out=self._hot)
        np.add(self.saturated, self._hot, out=self.saturated)
        np.abs(app, out=self._abs)
        np.maximum(self.peak_torque, self._abs, out=self.peak_torque)
        # generalized forces: G wrote u + f on a port joint; put the applied torque in place of u
        q = self._q
        np.take(rows, self._qcol, axis=1, out=q)
        np.subtract(q, u, out=q)
        np.add(q, app, out=q)
        rows[:, self._qcol] = q
        if self._thermal:
            np.square(app, out=self._abs)
            np.multiply(self._abs, self._inv_c2, out=self._abs)
            np.subtract(self._abs, self.theta, out=self._abs)
            np.multiply(self._abs, self._rate, out=self._abs)
            np.add(self.theta, self._abs, out=self.theta)
        if k < self.demand.shape[0]:
            self.demand[k] = dem[0]
            self.torque[k] = app[0]
            self.limit[k] = lim[0]

    # ------------------------------------------------------------------ one sample: scalar steps
    def bind(self, history: np.ndarray) -> None:
        """Attach the single run's history (``(rows, width)``, C-contiguous) for :meth:`sense_at` and
        :meth:`actuate_at`. With one sample and no site port the stages then run on Python floats
        through memoryviews (a few numbers each: numpy's ~0.3-0.5 us per call dominated the step), with
        the same operations in the same order as :meth:`sense` and :meth:`actuate`, so bit-identical
        (tested); otherwise they call those on views of the rows."""
        self._W = history
        self._width = history.shape[1]
        self._scalar = self.N == 1 and not self._sites
        if not self._scalar:
            return
        plan, cols, n = self.plan, self.plan.columns, self.plan.n
        self._flat = memoryview(history.reshape(-1))

        def mv(a: np.ndarray) -> memoryview:
            flat = a.reshape(-1)  # a view of the C-contiguous (1, m) array: written in place
            assert flat.size == 0 or np.shares_memory(flat, a)
            return memoryview(flat)

        self._mv = {
            name: mv(getattr(self, name))
            for name in ("_sx", "_prev", "_lim", "theta", "current", "peak_demand", "peak_torque")
        }
        for name in ("saturated", "demand", "torque", "limit", "current_log"):
            self._mv[name] = mv(getattr(self, name))
        self._noise_flat = memoryview(self._noise.reshape(-1)) if self.noisy else None
        sxc = cols.sensed_x.start if self.quantized else 0
        svc = cols.sensed_v.start if self.quantized else 0
        self._sense_dofs = tuple(
            (
                g,
                int(plan.xcol[g]),
                int(plan.vcol[g]),
                float(self._inv_res[g]),
                float(self.resolution[g]),
                float(self.qmask[g]),
                float(plan.xoff[g]),
                sxc + g,
                svc + g,
            )
            for g in range(n)
        )
        self._force_error = (cols.force_error.start, cols.force_error.stop) if self.noisy else None
        self._acts = tuple(
            (
                i,
                int(self._ucol[i]),
                float(self._umask[i]),
                int(self._qcol[i]),
                float(self.peak[i]),
                float(self.continuous[i]),
                float(self._rate[i]),
                float(self._inv_c2[i]),
                float(self._lag_a[i]),
                float(self._lag_b[i]),
            )
            for i in range(len(self.actuators))
        )
        # gravity compensation: a device whose every coordinate the encoders give sees the same
        # configuration while no count changes; its torques are then the last ones (the same bits in,
        # the same computation): kept, with the configuration's bytes, ``None`` before the first step
        self._comp1 = tuple(
            (
                models[0],
                datas[0],
                memoryview(datas[0].qpos),
                qcols.start,
                qcols.stop,
                tt,
                memoryview(buf1 := np.zeros_like(buf)),  # its own: the vector path's is left alone
                rne,
                buf1,
                sl.start,
                qsub,
                xoff,
                memoryview(datas[0].qpos).cast("B"),
                memoryview(bytearray(datas[0].qpos.nbytes)),
                [False] if {qa for _, qa in qsub} == set(range(models[0].nq)) else None,
            )
            for models, datas, qcols, tt, buf, rne, sl, qsub, xoff in self._comp
        )
        self._dem1 = [0.0] * len(self.actuators)
        self._u1 = [0.0] * len(self.actuators)

    def sense_at(self, k: int) -> None:
        """:meth:`sense` of row ``k`` of the bound history (:meth:`bind`)."""
        if not self._scalar:
            self.sense(self._W[k : k + 1], k)
            return
        flat, o = self._flat, k * self._width
        if self.quantized:
            sx, prev, rate = self._mv["_sx"], self._mv["_prev"], 1.0 / self.dt
            for g, xc, vc, inv, res, mask, xoff, sxc, svc in self._sense_dofs:
                xa = flat[o + xc]
                if mask:
                    t = xa * inv
                    try:  # np.rint: round half to even; the sign of a zero kept; inf and NaN as they are
                        r = float(round(t))
                        t = r if r else math.copysign(0.0, t)
                    except (OverflowError, ValueError):
                        pass
                    t = (t * res - xa) * mask + xa + xoff
                else:  # (rint(xa) - xa) 0 + xa + xoff: rint(xa) - xa is +0 at xa = +-0, so it reads as
                    t = (xa - xa) * 0.0 + xa + xoff  # this: xa + 0 for a finite xa, NaN otherwise
                ve = flat[o + vc]
                flat[o + sxc] = t
                flat[o + svc] = ((t - prev[g]) * rate - ve) * mask + ve
                sx[g] = t
                prev[g] = t
        if self._force_error is not None:
            a, b = self._force_error
            n = b - a
            flat[o + a : o + b] = self._noise_flat[k * n : (k + 1) * n]

    def actuate_at(self, k: int) -> None:
        """:meth:`actuate` of rows ``k`` (the state) and ``k + 1`` (the new row) of the bound history."""
        if not self.active:
            return
        if not self._scalar:
            self.actuate(self._W[k : k + 1], self._W[k + 1 : k + 2], k)
            return
        flat, width, mvs = self._flat, self._width, self._mv
        os, on = k * width, (k + 1) * width
        dem, us = self._dem1, self._u1
        for i, uc, umask, *_ in self._acts:
            u = flat[on + uc] * umask
            us[i] = u
            dem[i] = u
        sx = mvs["_sx"]
        for m, d, mq, q0, q1, tt, mbuf, rne, buf, s0, qsub, xoff, now, last, held in self._comp1:
            mq[:] = flat[os + q0 : os + q1]
            for g, qa in qsub:
                mq[qa] = sx[g] - xoff[g]
            if held is None or not held[0] or now != last:
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                mujoco.mj_rne(m, d, 0, rne)
                np.dot(tt, rne, out=buf)
                if held is not None:
                    last[:] = now
                    held[0] = True
            for j in range(len(mbuf)):
                dem[s0 + j] += mbuf[j]
        lim_v, theta, cur = mvs["_lim"], mvs["theta"], mvs["current"]
        pd, pt, sat = mvs["peak_demand"], mvs["peak_torque"], mvs["saturated"]
        thermal, lagged = self._thermal, self.lagged
        log = k < self.demand.shape[0]
        clog = lagged and k < self.current_log.shape[0]
        na = len(self._acts)
        for i, _uc, _umask, qc, peak, cont, rate, inv_c2, lag_a, lag_b in self._acts:
            di = dem[i]
            lim = cont if (thermal and theta[i] >= 1.0) else peak
            lim_v[i] = lim
            a = -lim if di < -lim else di  # np.maximum(dem, -lim): NaN kept
            a = lim if a > lim else a  # np.minimum(., lim)
            if lagged:
                c = cur[i]
                if k == 0:
                    c = a
                if clog:
                    mvs["current_log"][k * na + i] = c
                dv = c - a
                cur[i] = c - dv * lag_a
                a = a + dv * lag_b
            ad = abs(di)
            if not ad <= pd[i]:  # np.maximum: NaN kept
                pd[i] = ad
            if ad > lim:
                sat[i] += 1
            aa = abs(a)
            if not aa <= pt[i]:
                pt[i] = aa
            flat[on + qc] = flat[on + qc] - us[i] + a
            if thermal:
                th = theta[i]
                theta[i] = th + (a * a * inv_c2 - th) * rate
            if log:
                mvs["demand"][k * na + i] = di
                mvs["torque"][k * na + i] = a
                mvs["limit"][k * na + i] = lim


def actuator_summary(
    labels: tuple[str, ...],
    dt: float,
    peak_demand: np.ndarray,
    peak_torque: np.ndarray,
    peak: np.ndarray,
    continuous: np.ndarray,
    saturated: np.ndarray,
) -> dict[str, Any]:
    """Per motor joint: the peak demand and applied torque, the limits (``None``: none) and the time
    spent saturated (s; steps with ``|demand|`` above the limit in force, times ``dt``)."""
    return {
        lab: {
            "peak_demand": float(peak_demand[i]),
            "peak_torque": float(peak_torque[i]),
            "limit": float(peak[i]) if np.isfinite(peak[i]) else None,
            "continuous": float(continuous[i]) if np.isfinite(continuous[i]) else None,
            "time_saturated": float(saturated[i]) * dt,
        }
        for i, lab in enumerate(labels)
    }
