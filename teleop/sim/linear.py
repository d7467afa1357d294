"""The plan's step, linearized: the discrete closed loop that the gate analyses, derived from the very
objects that run.

State
-----
``s = [r, d_1 .. d_D, S]``: ``r`` the first ``R`` columns of a history row (law and termination
states, the previous step's forces and delayed-group outputs: :class:`teleop.sim.plan.Columns`);
``d_i = [dq, qvel, act]`` device ``i``'s state in MuJoCo's tangent coordinates about the operating
point (``dq`` as ``mj_differentiatePos``); ``S`` per delayed group of lag ``L >= 2`` the group's output
of the ``L - 1`` steps before the previous one (newest first). The exogenous input is zero.

Step
----
The row of a state is ``w = E s`` (``qpos`` columns ``Q dq`` with ``Q`` the tangent map of
``mj_integratePos``, site positions and velocities ``J dq`` and ``J qvel``, delay lines from ``r`` or
``S``); then, exactly as :meth:`teleop.sim.loop.Simulation.advance` steps:

* ``r' = G w`` with the plan's fused map ``G`` (:attr:`teleop.sim.plan.StepPlan.G`);
* ``d_i' = A_i d_i + B_i Q_i`` with ``Q_i`` the generalized forces of ``r'`` (``qfrc`` columns and
  ``J^T`` of site forces), ``A_i`` MuJoCo's own transition derivative of the plan's edited model
  at rest at the operating point (``mjd_transitionFD``, centred) and ``B_i = d d_i' / d qfrc_applied``
  by a centred difference of ``mj_step`` (the step is affine in ``qfrc_applied``). The position rows
  of both follow from the velocity rows, since the semi-implicit step moves ``q`` by ``h v'``
  (``dq' = dq + h dv'``): exact, and free of the rounding of differencing ``q`` itself;
* ``S`` shifts.

For the gate's bisections the law's outputs may be scaled (``G + (s - 1) law_part``) and an extra
viscous damping ``b`` put at every port DOF, integrated implicitly as MuJoCo integrates joint damping:
a force ``-P^T b P qvel'`` on the *new* velocity, solved for in closed form.

Hardware (:mod:`teleop.sim.hardware`): gravity compensation is in ``A_i`` (the device's model with
gravity scaled by ``-e``), encoders are read as the identity, saturation, dry friction and sensor
noise are left out (non-smooth or exogenous). With the motors' electrical lag, ``s`` gains per
lagged device its motor torque states ``c`` (one per motor joint, :class:`teleop.sim.hardware.Actuator`
order), and the motor demand ``m = u + K_c dq`` (the law's output on the joint, ``u`` from ``r'``,
plus the gravity compensation linearized at the operating point, ``K_c = (1 + e) T^T dg/dq``; the
device's own gravity is then kept in ``A_i``) goes through the lag of
:func:`teleop.sim.hardware.electrical_lag`: the joint gets ``(1 - beta) m + beta c`` in place of
``u``, and ``c' = a c + (1 - a) m``.

``mjd_transitionFD`` refuses the RK4 integrator and delayed actuators; such a model has no linear
step here (:class:`teleop.errors.UserError`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from teleop.errors import UserError
from teleop.sim.hardware import actuators, electrical_lag
from teleop.sim.plan import DevicePlan, StepPlan

__all__ = ["DeviceTransition", "LinearStep", "device_transition"]

_NONSMOOTH = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT
    | mujoco.mjtDisableBit.mjDSBL_LIMIT
    | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
)
"""Left out of the derivative: contacts, joint limits and dry friction (non-smooth; as
:func:`analysis.linearize.linearize`). Equality constraints stay, soft, as simulated."""
_EPS_STATE = 1e-6
_EPS_FORCE = 1.0
"""N (N m): the step is affine in ``qfrc_applied`` (no contacts or limits), so any size is exact."""


@dataclass(frozen=True, eq=False)
class DeviceTransition:
    """One device's simulated step linearized at rest at its operating point.

    Attributes
    ----------
    A
        ``(2 nv + na, 2 nv + na)``: ``d d'/d d`` (``mjd_transitionFD``).
    B
        ``(2 nv + na, nv)``: ``d d'/d qfrc_applied``.
    Q
        ``(nq, nv)``: ``d qpos / d dq`` at the operating point.
    site_jacobians
        ``(3, nv)`` per site port: the site's translational Jacobian at the operating point.
    compensation
        ``(r, nv)``: with the electrical lag on a compensated device, ``K_c`` (module docstring) on
        the device's independent coordinates, else ``None`` (the compensation is in ``A``).
    """

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    site_jacobians: tuple[np.ndarray, ...]
    compensation: np.ndarray | None = None


def _state(model: mujoco.MjModel, q0: np.ndarray, data: mujoco.MjData) -> np.ndarray:
    dq = np.zeros(model.nv)
    mujoco.mj_differentiatePos(model, dq, 1.0, q0, data.qpos)
    return np.concatenate([dq, data.qvel, data.act])


def device_transition(
    dv: DevicePlan, basis: np.ndarray | None = None, coordinates: tuple[int, ...] = ()
) -> DeviceTransition:
    """The linearized step of device ``dv`` (see the module docstring); ``basis`` (``(nv, r)``, the
    device's independent coordinates ``T``, on the DOFs ``coordinates``) with the electrical lag on
    a compensated device, whose compensation is then returned as ``K_c`` instead of being folded
    into ``A``; the step is then linearized at rest under its compensation's torques (the motors
    hold the device: with gravity and no holding force the configuration-dependent inertia would
    enter the derivative).

    Raises
    ------
    UserError
        An RK4 model or delayed actuators (``mjd_transitionFD`` refuses them).
    """
    model = dv.model
    if int(model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4) or model.nhistory:
        raise UserError(
            f"devices.{dv.name}: the sampled check linearizes MuJoCo's step with mjd_transitionFD, "
            "which supports neither the RK4 integrator nor delayed actuators"
        )
    model = copy.copy(model)
    model.opt.disableflags |= _NONSMOOTH
    lagged = basis is not None and dv.hardware is not None and dv.hardware.compensation
    if dv.hardware is not None and dv.hardware.compensation and not lagged:
        # the law's gravity compensation (1 + e) g(q) at the state of the step: the compensated
        # dynamics are the model's with gravity scaled by -e (teleop.sim.hardware)
        model.opt.gravity[:] = model.opt.gravity * dv.hardware.residual_gravity_scale
    nv, nx = model.nv, 2 * model.nv + model.na
    data = mujoco.MjData(model)
    data.qpos[:], data.ctrl[:], data.act[:] = dv.qpos, dv.ctrl, dv.act
    if lagged:
        hold = np.zeros(nv)
        d0 = mujoco.MjData(model)
        d0.qpos[:] = dv.qpos
        mujoco.mj_kinematics(model, d0)
        mujoco.mj_comPos(model, d0)
        mujoco.mj_rne(model, d0, 0, hold)
        data.qfrc_applied[list(coordinates)] = (1.0 + dv.hardware.model_error) * np.asarray(basis).T @ hold
    mujoco.mj_forward(model, data)
    A = np.zeros((nx, nx))
    mujoco.mjd_transitionFD(model, data, _EPS_STATE, True, A, None, None, None)
    h = model.opt.timestep
    A[:nv] = h * A[nv : 2 * nv]  # q' = q (+) h v' (below): exact, and free of the rounding of q
    A[:nv, :nv] += np.eye(nv)
    B = np.zeros((nx, nv))
    q0 = np.asarray(dv.qpos)
    d = mujoco.MjData(model)
    for j in range(nv):
        out = []
        for sign in (1.0, -1.0):
            mujoco.mj_copyData(d, model, data)
            d.qfrc_applied[j] = sign * _EPS_FORCE
            mujoco.mj_step(model, d)
            out.append(_state(model, q0, d))
        B[:, j] = (out[0] - out[1]) / (2 * _EPS_FORCE)
    B[:nv] = h * B[nv : 2 * nv]
    Q = np.zeros((model.nq, nv))
    for j in range(nv):
        cols = []
        for sign in (1.0, -1.0):
            q = q0.copy()
            step = np.zeros(nv)
            step[j] = sign * _EPS_STATE
            mujoco.mj_integratePos(model, q, step, 1.0)
            cols.append(q)
        Q[:, j] = (cols[0] - cols[1]) / (2 * _EPS_STATE)
    jacs = []
    for s in dv.sites:
        jac = np.zeros((3, nv))
        mujoco.mj_jacSite(model, data, jac, None, s.site)
        jacs.append(jac)
    comp = None
    if lagged:  # K_c = (1 + e) T^T dg/dq by centred differences of MuJoCo's bias at rest
        grad = np.zeros((nv, nv))
        rne = np.zeros(nv)
        d = mujoco.MjData(model)  # at rest: no velocity terms in the bias
        for j in range(nv):
            for sign in (1.0, -1.0):
                q = q0.copy()
                step = np.zeros(nv)
                step[j] = sign * _EPS_STATE
                mujoco.mj_integratePos(model, q, step, 1.0)
                d.qpos[:], d.qvel[:] = q, 0.0
                mujoco.mj_kinematics(model, d)
                mujoco.mj_comPos(model, d)
                mujoco.mj_rne(model, d, 0, rne)
                grad[:, j] += sign * rne / (2 * _EPS_STATE)
        comp = (1.0 + dv.hardware.model_error) * np.asarray(basis).T @ grad
    return DeviceTransition(A, B, Q, tuple(jacs), comp)


class LinearStep:
    """The linearized closed-loop step of a plan (see the module docstring).

    Parameters
    ----------
    plan
        The compiled loop.
    transitions
        The devices' :class:`DeviceTransition` when the caller has them: those of a plan with the
        same devices, ``dt`` and terminations (only the law differs, as along a sweep of controller
        gains); default: linearized here (:func:`device_transition`).

    Attributes
    ----------
    plan
        The plan.
    transitions
        :class:`DeviceTransition` per device.
    devices
        Per device, its slice of the state ``s``.
    registers
        Per delayed group, its slice of ``S`` in ``s`` (empty for ``lag = 1``).
    motors
        Per device with the electrical lag, ``(device, slice of c in s, actuator indices)`` (the
        indices into :func:`teleop.sim.hardware.actuators`' list, i.e. the columns of
        :attr:`teleop.sim.hardware.HardwareStage.current_log`).
    dim
        Length of ``s``.
    """

    def __init__(self, plan: StepPlan, transitions: Sequence[DeviceTransition] | None = None) -> None:
        self.plan = plan
        if transitions is not None and len(transitions) != len(plan.devices):
            raise ValueError(f"{len(transitions)} device transitions for {len(plan.devices)} devices")
        acts = (
            actuators(plan)
            if any(dv.hardware is not None and dv.hardware.electrical for dv in plan.devices)
            else ()
        )
        lag_dev = {x.device for x in acts if x.electrical > 0.0}
        self.transitions = (
            tuple(transitions)
            if transitions is not None
            else tuple(
                device_transition(
                    dv,
                    dev.lin.basis if i in lag_dev else None,
                    tuple(list(dev.lin.dofs).index(c) for c in dev.lin.coordinates),
                )
                for i, (dv, dev) in enumerate(zip(plan.devices, plan.system.devices, strict=True))
            )
        )
        cols, R = plan.columns, plan.columns.R
        off = R
        devices = []
        for dv in plan.devices:
            nx = 2 * dv.model.nv + dv.model.na
            devices.append(slice(off, off + nx))
            off += nx
        self.devices = tuple(devices)
        registers = []
        for d in plan.delays:
            registers.append(slice(off, off + (d.lag - 1) * plan.n))
            off += (d.lag - 1) * plan.n
        self.registers = tuple(registers)
        motors, self._lag = [], []
        for i in sorted(lag_dev):
            rows = [j for j, x in enumerate(acts) if x.device == i]
            motors.append((i, slice(off, off + len(rows)), tuple(rows)))
            nv = plan.devices[i].model.nv
            P = np.zeros((nv, len(rows)))  # motor j drives DOF dof_j
            Cu = np.zeros((len(rows), R))  # the law's output on it (control column of r')
            for c, j in enumerate(rows):
                P[acts[j].dof, c] = 1.0
                if acts[j].port_dof >= 0:
                    Cu[c, cols.control.start + acts[j].port_dof] = 1.0
            a, beta = np.array([electrical_lag(acts[j].electrical, plan.dt) for j in rows]).T
            Kc = self.transitions[i].compensation
            self._lag.append((P, Cu, a, beta, np.zeros((len(rows), nv)) if Kc is None else Kc))
            off += len(rows)
        self.motors = tuple(motors)
        self.dim = off
        # E: the row of a state (input and `one` zero)
        E = np.zeros((cols.width, off))
        E[:R, :R] = np.eye(R)
        self._force, self._pv = [], []  # per device: generalized forces from r', port velocities of qvel
        for dv, tr, sl in zip(plan.devices, self.transitions, self.devices, strict=True):
            nv = dv.model.nv
            dq, qv = slice(sl.start, sl.start + nv), slice(sl.start + nv, sl.start + 2 * nv)
            E[dv.qpos_cols, dq] = tr.Q
            E[dv.qvel_cols, qv] = np.eye(nv)
            F = np.zeros((nv, R))
            F[:, dv.qfrc] = np.eye(nv)
            for s, jac in zip(dv.sites, tr.site_jacobians, strict=True):
                E[s.pos, dq], E[s.vel, qv] = jac, jac
                F[:, s.force] = jac.T
            self._force.append(F)
            # port velocities of this device's qvel: the V rows that read its columns
            Vd = plan.V @ E[:, qv]
            self._pv.append(Vd[np.any(Vd != 0, axis=1)])
        for d, reg in zip(plan.delays, self.registers, strict=True):
            if d.lag == 1:
                E[d.line, d.ring] = np.eye(plan.n)
            else:
                E[d.line, reg.stop - plan.n : reg.stop] = np.eye(plan.n)
        if cols.sensed_x is not None:  # encoders read as the identity; sensor noise is exogenous (zero)
            E[cols.sensed_x] = plan.X @ E
            E[cols.sensed_v] = plan.V @ E
        self.E = E

    def matrix(self, gain_scale: float = 1.0, port_damping: float = 0.0) -> np.ndarray:
        """``(dim, dim)``: ``s[k + 1] = A s[k]``.

        Parameters
        ----------
        gain_scale
            Common factor on the law's outputs (1 = as designed).
        port_damping
            Extra viscous damping (N s/m or N m s/rad) at every port DOF, integrated implicitly.
        """
        plan, R, n = self.plan, self.plan.columns.R, self.plan.n
        G = plan.G if gain_scale == 1.0 else plan.G + (gain_scale - 1.0) * plan.law_part
        A = np.zeros((self.dim, self.dim))
        A[:R] = G @ self.E
        self._motor_rows(A[:R], A)
        for dv, tr, sl, F, pv in zip(
            plan.devices, self.transitions, self.devices, self._force, self._pv, strict=True
        ):
            nv = dv.model.nv
            rhs = tr.B @ F @ A[:R]
            rhs[:, sl] += tr.A
            if port_damping:
                lhs = np.eye(tr.A.shape[0])
                lhs[:, nv : 2 * nv] += port_damping * tr.B @ pv.T @ pv
                rhs = np.linalg.solve(lhs, rhs)
            A[sl] = rhs
        for d, reg in zip(plan.delays, self.registers, strict=True):
            if d.lag == 1:
                continue
            A[reg.start : reg.start + n, d.ring] = np.eye(n)
            A[reg.start + n : reg.stop, reg.start : reg.stop - n] = np.eye((d.lag - 2) * n)
        return A

    def _motor_rows(self, rnew: np.ndarray, out: np.ndarray, state: bool = True) -> None:
        """The electrical lag (module docstring) on new rows ``rnew`` (``(R, cols)``, a view into
        ``out``: of the state, or of the input): the generalized forces of the lagged joints become
        the applied ones (``+ P ((1 - beta) m + beta c - u)``, as the simulation records them) and the
        motor states' rows ``c'`` are written into ``out``. ``state``: the columns are the state's
        (``c`` and ``dq`` enter); else the input's (only ``u``)."""
        for (i, msl, _), (P, Cu, a, beta, Kc) in zip(self.motors, self._lag, strict=True):
            u = Cu @ rnew
            m = u.copy()
            c = np.zeros_like(u)
            if state:
                sl = self.devices[i]
                m[:, sl.start : sl.start + Kc.shape[1]] += Kc
                c[:, msl] = np.eye(msl.stop - msl.start)
            out[msl] = a[:, None] * c + (1.0 - a)[:, None] * m
            rnew[self.plan.devices[i].qfrc] += P @ ((1.0 - beta)[:, None] * m + beta[:, None] * c - u)

    def port_admittance(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The plan's sampled port admittance: ``s[k + 1] = A s[k] + B F*[k]``, ``v[k] = C s[k] + D F*[k]``.

        ``F*[k]`` is the exogenous force held over step ``k`` (the row's input columns) and
        ``v[k] = dx[k] / dt = V_{k+1}`` the port's displacement over that step divided by ``dt`` (the
        semi-implicit step moves a joint port by ``dt V_{k+1}``; a site port by ``J dt qvel'`` to first
        order). ``dt sum_k F*[k] . v[k]`` is what :func:`teleop.energy.step_work` sums. For a plan whose
        terminations are all force sources, ``F*`` is the whole port force and this is the sampled
        teleoperator n-port ``Y_d(z) = C (zI - A)^-1 B + D``.

        Returns
        -------
        A, B, C, D
            ``(dim, dim)``, ``(dim, n)``, ``(n, dim)``, ``(n, n)``.
        """
        plan, R = self.plan, self.plan.columns.R
        A = self.matrix()
        B = np.zeros((self.dim, plan.n))
        B[:R] = plan.G[:, plan.columns.input]
        self._motor_rows(B[:R], B, state=False)
        for tr, sl, F in zip(self.transitions, self.devices, self._force, strict=True):
            B[sl] = tr.B @ F @ B[:R]
        out = plan.V @ self.E
        return A, B, out @ A, out @ B

    def state(self, history: np.ndarray, k: int, currents: np.ndarray | None = None) -> np.ndarray:
        """The state ``s`` at step ``k`` of a run's ``history`` of rows (activations zero; rows before
        the first count as zero); the motor states from ``currents`` (the run's
        :attr:`teleop.sim.hardware.HardwareStage.current_log`) where the electrical lag acts."""
        plan, R, n = self.plan, self.plan.columns.R, self.plan.n
        s = np.zeros(self.dim)
        s[:R] = history[k, :R]
        for dv, sl in zip(plan.devices, self.devices, strict=True):
            nv = dv.model.nv
            mujoco.mj_differentiatePos(
                dv.model, s[sl.start : sl.start + nv], 1.0, dv.qpos, history[k, dv.qpos_cols]
            )
            s[sl.start + nv : sl.start + 2 * nv] = history[k, dv.qvel_cols]
        for d, reg in zip(plan.delays, self.registers, strict=True):
            for j in range(1, d.lag):
                if k - j >= 0:
                    s[reg.start + (j - 1) * n : reg.start + j * n] = history[k - j, d.ring]
        if currents is not None:
            for _, msl, rows in self.motors:
                s[msl] = currents[k, list(rows)]
        return s
