"""The hardware basis of a scenario: its continuous devices around the sampled law, and a fine-step rig
that checks it.

:func:`hardware_check` takes the devices' linearization (:mod:`analysis.linearize`: ``M``, ``D`` at the
ports) and the law's own discrete transfer (:meth:`controllers.discrete.DiscreteLaw.channel_transfer`,
with the velocity a backward difference of the sampled positions, as an encoder-based rig estimates
it) and applies :func:`analysis.hardware.hardware_passivity`. A ``not_passive`` verdict comes with a
witness (an energy-drawing motion of the ports) that :class:`FineStepRig` re-checks by a second route:
MuJoCo integrates the devices at ``dt / substeps`` while the scenario's :class:`DiscreteLaw` runs at
``dt`` and its forces are held in between (zero-order hold), and the energy the ports take in is summed
at the fine step.

What the model covers
---------------------
Position and velocity channels. A law that feeds back measured force is outside it (a point-sampled
force can be made anything at no energy cost by a short force pulse at the sample instant, so no
passivity guarantee holds without the sensor's own dynamics): ``inconclusive``. Ports that do not
cover their device's independent DOFs (``statespace`` linearizations) use the least dissipation
compatible with the port motion (:func:`analysis.hardware.effective_damping`): sufficient only.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from analysis.hardware import (
    HardwareResult,
    HardwareWitness,
    MotorLag,
    TransferFn,
    effective_damping,
    hardware_passivity,
)
from analysis.linearize import Linearization
from controllers.linear import LinearLaw
from teleop.sim.hardware import port_lag
from teleop.sim.plan import StepPlan
from teleop.system import System

__all__ = [
    "DeviceBlock",
    "FineStepRig",
    "law_position_transfer",
    "port_dynamics",
    "hardware_condition",
    "hardware_check",
    "verify_witness",
]

SUBSTEPS = 50
"""Fine steps per controller sample of the rig."""
WITNESS_RTOL = 0.02
"""Relative agreement of the simulated and predicted mean power that verifies a witness."""

_SMOOTH_OFF = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT
    | mujoco.mjtDisableBit.mjDSBL_LIMIT
    | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
)


@dataclass(frozen=True, eq=False)
class DeviceBlock:
    """One device: its linearization and the global port DOFs its ports occupy (in its port order)."""

    lin: Linearization
    index: np.ndarray


def _blocks(system: System) -> list[DeviceBlock]:
    off = np.concatenate([[0], np.cumsum(system.port_sizes)]).astype(int)
    where = {p: i for i, p in enumerate(system.port_names)}
    out = []
    for dev in system.devices:
        idx = [np.arange(off[where[p]], off[where[p] + 1]) for p in dev.port_names]
        out.append(DeviceBlock(dev.lin, np.concatenate(idx).astype(int)))
    return out


def port_dynamics(blocks: Sequence[DeviceBlock], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """``(M, D, K, sufficient_only)`` at all ``n`` port DOFs (block-diagonal by device).

    Rigid linearizations give the exact port matrices; otherwise ``D`` is the least dissipation
    compatible with the port motion and ``M``, ``K`` are ``NaN`` (no witness is built from them).
    """
    M, D, K = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    partial = False
    for b in blocks:
        ix = np.ix_(b.index, b.index)
        if b.lin.form == "rigid":
            M[ix], D[ix], K[ix] = b.lin.port_M, b.lin.port_B, b.lin.port_K
        else:
            partial = True
            D[ix] = effective_damping(b.lin.B, b.lin.jacobian)
            M[ix], K[ix] = np.nan, np.nan
    return M, D, K, partial


def law_position_transfer(law: LinearLaw, dt: float) -> tuple[TransferFn, np.ndarray, int]:
    """``(H, poles, max_delay)`` of the law sampled at ``dt`` with backward-difference velocities.

    ``H(z) = -(H_x(z) + H_v(z) (1 - z^-1) / dt)`` from the discrete law's channel transfer (the law's
    ``U = H_x x + H_v v + ...``; ``H`` is an impedance, ``u = -H x``).
    """
    dl = law.discretize(dt)
    n = dl.n

    def h(z: np.ndarray) -> np.ndarray:
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        ch = dl.channel_transfer(z)
        return -(ch[..., :n] + ch[..., n : 2 * n] * ((1 - 1 / z) / dt)[:, None, None])

    poles = np.linalg.eigvals(dl.ad) if dl.n_states else np.zeros(0)
    return h, poles, int(dl.lags.max(initial=0))


def hardware_condition(
    law: LinearLaw,
    dt: float,
    blocks: Sequence[DeviceBlock],
    *,
    verify: bool = True,
    substeps: int = SUBSTEPS,
    quantization: float | np.ndarray | None = None,
    coulomb: float | np.ndarray | None = None,
    lag: float | np.ndarray | None = None,
) -> HardwareResult:
    """The hardware verdict of ``law`` at ``dt`` on the devices ``blocks`` (see the module docstring);
    a witness is checked by :func:`verify_witness` when ``verify``. ``lag``: the motors' electrical
    time constants per port DOF (s), :class:`analysis.hardware.MotorLag`."""
    n = law.n
    if law.has_force_channel:
        return HardwareResult(
            "hardware",
            "inconclusive",
            False,
            float("nan"),
            0.0,
            None,
            "the law feeds back measured force: a point-sampled force sensor gives no passivity guarantee "
            "at the continuous port (the hardware basis covers position and velocity channels)",
            dt,
        )
    M, D, K, partial = port_dynamics(blocks, n)
    h, poles, delay = law_position_transfer(law, dt)
    res = hardware_passivity(
        h,
        dt,
        D,
        poles=poles,
        sufficient_only=partial,
        max_delay=delay,
        quantization=quantization,
        coulomb=coulomb,
        stiffness=None if partial else K,
        lag=lag,
    )
    if res.witness is not None and verify:
        if res.witness.kind == "dither":
            wit = verify_dither(
                law,
                dt,
                res.witness,
                np.broadcast_to(quantization, (n,)),
                np.broadcast_to(coulomb, (n,)),
                D,
                lag=lag,
            )
        else:
            rig = FineStepRig(law, dt, blocks, substeps=substeps, lag=lag)
            wit = verify_witness(rig, res.witness)
        res = replace(res, witness=wit)
        if not wit.verified:
            res = replace(
                res,
                verdict="inconclusive",
                detail=res.detail + f"; the fine-step simulation did not confirm the witness "
                f"(measured {wit.measured:.6g} W vs predicted {wit.power:.6g} W)",
            )
    return res


def encoder_data(system: System, blocks: Sequence[DeviceBlock]) -> tuple[np.ndarray, np.ndarray] | None:
    """``(resolution, coulomb)`` per port DOF from the devices' hardware data (:mod:`teleop.hardware`)
    where the scenario's encoders are on: the joint's count (``2 pi / (counts ratio)`` or the given
    resolution) and, with ``friction`` on, its ``frictionloss``; ``None`` when no port DOF has an
    encoder (site ports are read exactly)."""
    n = int(sum(system.port_sizes))
    q, fc = np.zeros(n), np.zeros(n)
    found = False
    for dev, b in zip(system.devices, blocks, strict=True):
        hw = dev.hardware
        if hw is None or not hw.quantization:
            continue
        k = 0
        for port in dev.lin.ports:
            loc = b.index[k : k + port.size]
            k += port.size
            if port.kind != "joint":
                continue
            for i, j in zip(loc, port.targets, strict=True):
                jh = hw.joints.get(j)
                if jh is None:
                    continue
                q[i], found = jh.resolution, True
                if hw.friction:
                    jid = mujoco.mj_name2id(dev.model, mujoco.mjtObj.mjOBJ_JOINT, j)
                    fc[i] = float(dev.model.dof_frictionloss[int(dev.model.jnt_dofadr[jid])])
    return (q, fc) if found else None


def hardware_check(system: System, plan: StepPlan | None = None, *, verify: bool = True) -> HardwareResult:
    """The hardware-basis verdict of a scenario (:class:`analysis.hardware.HardwareResult`).

    Parameters
    ----------
    system
        The scenario's devices and law (:func:`teleop.system.build_system`).
    plan
        Its compiled plan, if at hand: only its ``dt`` is read (the hardware basis ignores the
        scenario's own terminations and the simulator's model edits: it holds for every hand).
    verify
        Re-check a witness by the fine-step rig (the dither witness by the law stepped on quantized
        positions, :func:`verify_dither`).

    Where the scenario's encoders are on (``[hardware] quantization``), the port joints' resolution
    and dry friction add Abbott & Okamura's dither condition (:func:`encoder_data`); where the motors'
    electrical lag is on (``[hardware] electrical``), the condition takes the torque's lag
    (:class:`analysis.hardware.MotorLag`, the time constants of :func:`teleop.sim.hardware.port_lag`).
    """
    dt = float(plan.dt if plan is not None else system.scenario.dt)
    blocks = _blocks(system)
    enc = encoder_data(system, blocks)
    q, fc = (None, None) if enc is None else enc
    lag = port_lag(system)
    if not np.any(lag):
        return hardware_condition(system.law, dt, blocks, verify=verify, quantization=q, coulomb=fc)
    res = hardware_condition(system.law, dt, blocks, verify=verify, quantization=q, coulomb=fc, lag=lag)
    lagged = sorted({float(t) for t in lag if t > 0})
    times = ", ".join(f"{t * 1e3:.3g} ms" for t in lagged)
    return replace(
        res,
        detail=f"{res.detail}; with the motors' electrical lag (t_e = {times})",
        extra={**res.extra, "electrical_lag": lag},
    )


# ---------------------------------------------------------------------- the fine-step rig
@dataclass
class _PortIO:
    """Read and drive one device's ports in MuJoCo (positions relative to the operating point)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    index: np.ndarray
    joints: list[tuple[int, int, int]]  # (local DOF, qpos address, dof address)
    sites: list[tuple[np.ndarray, int, tuple[int, ...]]]  # (local DOFs, site id, axes)
    x0: np.ndarray
    hold: np.ndarray
    jac: np.ndarray

    qpos: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray

    def reset(self) -> None:
        """Back to rest at the operating point."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:], d.ctrl[:] = self.qpos, self.ctrl
        if self.model.na:
            d.act[:] = self.act
        mujoco.mj_forward(self.model, d)

    def read(self, x: np.ndarray, v: np.ndarray) -> None:
        d = self.data
        for i, qa, da in self.joints:
            x[i], v[i] = d.qpos[qa] - self.x0[i], d.qvel[da]
        for loc, sid, axes in self.sites:
            mujoco.mj_jacSite(self.model, d, self.jac, None, sid)
            x[loc] = d.site_xpos[sid, list(axes)] - self.x0[loc]
            v[loc] = self.jac[list(axes)] @ d.qvel

    def drive(self, f: np.ndarray) -> None:
        d = self.data
        d.qfrc_applied[:] = self.hold
        for i, _qa, da in self.joints:
            d.qfrc_applied[da] += f[i]
        for loc, sid, axes in self.sites:
            mujoco.mj_jacSite(self.model, d, self.jac, None, sid)
            d.qfrc_applied += self.jac[list(axes)].T @ f[loc]


class FineStepRig:
    """The devices in MuJoCo at ``dt / substeps``, the scenario's sampled law at ``dt`` (zero-order hold).

    The law reads the port positions at every sample and their backward difference as velocity (no
    force channel); a ``hand`` callable sets the port forces at every fine step. Contacts, joint limits
    and dry friction are off (as linearized); each device is held at its operating point by the
    linearization's holding force.

    Parameters
    ----------
    law, dt
        The law and its sample period (s).
    blocks
        The devices and their global port DOFs.
    substeps
        Fine steps per sample.
    lag
        The motors' electrical time constants per port DOF (s), or ``None``: the held force then reaches
        the device through the lag ``t_e u' = u_c - u``, its mean over each fine step applied
        (:class:`analysis.hardware.MotorLag`); :attr:`transient` is the current sample's ``w[k] =
        u(kT) - u_c[k]``.
    """

    def __init__(
        self,
        law: LinearLaw,
        dt: float,
        blocks: Sequence[DeviceBlock],
        substeps: int = SUBSTEPS,
        lag: float | np.ndarray | None = None,
    ):
        self.law, self.dt, self.substeps = law, float(dt), int(substeps)
        self.h = self.dt / self.substeps
        self.n = law.n
        self.blocks = tuple(blocks)
        self.motor = MotorLag.of(lag, self.dt, self.n)
        self.transient = np.zeros(self.n)
        self._io: list[_PortIO] = []
        for b in self.blocks:
            lin = b.lin
            model = copy.copy(lin.model)
            model.opt.timestep = self.h
            model.opt.disableflags |= _SMOOTH_OFF
            model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
            data = mujoco.MjData(model)
            data.qpos[:], data.ctrl[:] = lin.qpos, lin.ctrl
            if model.na:
                data.act[:] = lin.act
            mujoco.mj_forward(model, data)
            joints, sites, x0 = [], [], np.zeros(self.n)
            k = 0
            for port in lin.ports:
                loc = b.index[k : k + port.size]
                if port.kind == "joint":
                    for i, j in zip(loc, port.targets, strict=True):
                        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                        qa, da = int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])
                        joints.append((int(i), qa, da))
                        x0[i] = data.qpos[qa]
                else:
                    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, port.targets[0])
                    sites.append((np.asarray(loc), sid, tuple(port.axes)))
                    x0[loc] = data.site_xpos[sid, list(port.axes)]
                k += port.size
            self._io.append(
                _PortIO(
                    model,
                    data,
                    b.index,
                    joints,
                    sites,
                    x0,
                    np.array(lin.hold, float),
                    np.zeros((3, model.nv)),
                    np.array(lin.qpos, dtype=float),
                    np.array(lin.ctrl, dtype=float),
                    np.array(lin.act, dtype=float),
                )
            )

    def run(
        self,
        hand: Callable[[int, int, np.ndarray, np.ndarray, np.ndarray], np.ndarray],
        samples: int,
        measure_from: int = 0,
    ) -> tuple[float, np.ndarray]:
        """Run ``samples`` samples; returns ``(energy, E)``: the energy the ports took in from the hand
        from sample ``measure_from`` on (J), and its running value at every sample end (``(samples,)``).

        ``hand(k, j, x, v, u)`` -> port forces ``F`` (``(n,)``) for fine step ``j`` of sample ``k`` from
        the port positions and velocities and the law force ``u`` acting over the fine step (the held
        force, or with a lag its mean over the fine step).

        The energy is the continuous balance on MuJoCo's trajectory, ``Delta(kinetic + potential)``
        (MuJoCo's own energies) ``+`` the dampers' dissipation (``-qvel . qfrc_damper``) ``-`` the work of
        the held law force and of the holding force: a hand force concentrated in one fine step (a
        velocity jump) does the work of the jump, ``Delta`` kinetic energy, not the semi-implicit
        step's ``M Delta v . v'``.
        """
        n, dt, h = self.n, self.dt, self.h
        dl = self.law.discretize(dt)
        x, v, xprev = np.zeros(n), np.zeros(n), np.zeros(n)
        u, zero = np.zeros(n), np.zeros(n)
        xa, va = np.zeros(n), np.zeros(n)
        if self.motor is None:
            shape, decay = np.zeros((self.substeps, n)), np.zeros(n)
        else:
            shape, decay = self.motor.profile(self.substeps), self.motor.coefficients[0]
        torque, applied = np.zeros(n), np.zeros(n)  # the motors' torque at the sample instant; this step's
        self.transient[:] = 0.0
        energy, trace = 0.0, np.zeros(samples)
        for io in self._io:
            io.reset()
            io.read(x, v)
        xprev[:] = x

        def mech() -> float:
            return float(sum(io.data.energy[0] + io.data.energy[1] for io in self._io))

        e_mech = mech()
        for k in range(samples):
            for io in self._io:
                io.read(x, v)
            dl.step(x, (x - xprev) / dt, zero, u)
            xprev[:] = x
            self.transient[:] = np.where(decay > 0, torque - u, 0.0)
            if k == measure_from:
                energy, e_mech = 0.0, mech()
            for j in range(self.substeps):
                for io in self._io:
                    io.read(xa, va)
                applied[:] = u + self.transient * shape[j]
                f = np.asarray(hand(k, j, xa, va, applied), dtype=float)
                before = xa.copy()
                loss = 0.0
                for io in self._io:
                    io.drive(f + applied)
                    q0 = io.data.qpos.copy()
                    mujoco.mj_step(io.model, io.data)
                    mujoco.mj_forward(io.model, io.data)  # energies and damper forces at the new state
                    dq = np.zeros(io.model.nv)
                    mujoco.mj_differentiatePos(io.model, dq, 1.0, q0, io.data.qpos)
                    loss += float(-io.data.qvel @ io.data.qfrc_damper) * h - float(io.hold @ dq)
                for io in self._io:
                    io.read(xa, va)
                energy += loss - float(applied @ (xa - before))
            torque[:] = u + self.transient * decay
            e_now = mech()
            trace[k] = energy + e_now - e_mech
        return float(trace[-1]) if samples else 0.0, trace


def verify_witness(
    rig: FineStepRig, witness: HardwareWitness, amplitude: float | None = None
) -> HardwareWitness:
    """Drive the rig's ports along ``witness`` (velocity constant within each sample, forces from the
    rigid port model: an impulse at the sample instant, then ``D v + K x - u``) and compare the mean
    power the ports take in with the prediction (:data:`WITNESS_RTOL`); for a ``resonance`` witness the
    coefficient ``c`` of ``E(N) = c N^2 + b N`` (from the energies after ``N`` and ``N / 2`` samples).

    With the motors' electrical lag the velocity within a sample is the hand's best against the
    torque's transient, ``Delta x / T + D_s^-1 (psi(s) o w[k]) / 2`` (:class:`analysis.hardware.MotorLag`;
    ``w[k]`` the rig's :attr:`FineStepRig.transient`), so that the prediction's harvest is realized."""
    n, dt, hstep = rig.n, rig.dt, rig.h
    M, D, K, partial = port_dynamics(rig.blocks, n)
    if partial:
        return replace(witness, verified=False, measured=float("nan"))
    amp = amplitude if amplitude is not None else 1e-3 * dt  # 1 mm/s (1 mrad/s) of port velocity
    w = witness.direction
    if witness.kind == "resonance":  # from rest; E(N) = c N^2 + b N: c from N and N / 2
        total = 2 * (witness.samples // 2)
        k = np.arange(total)
        steps = (amp * w[None, :] * np.exp(1j * witness.theta * k)[:, None]).real
        vr = steps / dt

        def push(k: int, j: int, x: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
            return M @ (vr[k] - v) / hstep + D @ vr[k] + K @ x - u

        _, trace = rig.run(push, total)
        coeff = 2.0 * (trace[-1] - 2.0 * trace[total // 2 - 1]) / total**2 / amp**2
        ok = coeff < 0 and abs(coeff - witness.power) <= WITNESS_RTOL * abs(witness.power)
        return replace(witness, verified=bool(ok), measured=float(coeff))
    if witness.kind == "sinusoid":
        lead = witness.samples * max(1, int(np.ceil(40 / witness.samples)))  # whole periods
        total = lead + witness.samples
        k = np.arange(total)
        steps = (amp * w[None, :] * np.exp(1j * witness.theta * k)[:, None]).real
    else:  # a drift of 1 mm (1 mrad) in all
        amp = amplitude if amplitude is not None else 1e-3
        lead, total = 0, witness.samples
        steps = np.tile(amp * w.real / witness.samples, (total, 1))
    vt = steps / dt
    if rig.motor is None:
        best = np.zeros((rig.substeps, n, n))
    else:  # v gains D_s^-1 (psi_j o w) / 2: the matrix of w per fine step
        psi = rig.motor.profile(rig.substeps) - rig.motor.coefficients[1]
        best = 0.5 * np.linalg.inv((D + D.T) / 2)[None] * psi[:, None, :]

    def hand(k: int, j: int, x: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        target = vt[k] + best[j] @ rig.transient
        return M @ (target - v) / hstep + D @ target + K @ x - u

    energy, _ = rig.run(hand, total, measure_from=lead)
    measured = energy / (witness.samples * dt) / amp**2
    if witness.kind == "sinusoid":
        ok = abs(measured - witness.power) <= WITNESS_RTOL * abs(witness.power)
    else:  # the ramp's prediction neglects the law's transients: the sign decides
        ok = measured < 0 and witness.power < 0
    return replace(witness, verified=bool(ok), measured=float(measured))


def verify_dither(
    law: LinearLaw,
    dt: float,
    witness: HardwareWitness,
    quantization: np.ndarray,
    coulomb: np.ndarray,
    D: np.ndarray,
    lag: float | np.ndarray | None = None,
) -> HardwareWitness:
    """Step the scenario's :class:`DiscreteLaw` on encoder-quantized positions dithering across an edge at
    0 (the witness's DOF by ``1e-6`` of a count, the others by ``1e-12`` of theirs, in its signs; the
    velocity the backward difference of the quantized positions) and sum the energy the ports take in:
    ``f_c |Delta x| + Delta x^T D Delta x / T - u . Delta x`` per sample. Agrees with ``witness.power``
    (per unit amplitude) within :data:`WITNESS_RTOL` when the dither draws energy as predicted. With
    the motors' electrical ``lag`` (s per DOF) ``u`` is the torque's mean over the sample, the lag
    stepped exactly (:func:`analysis.hardware.electrical_lag`)."""
    n = law.n
    dl = law.discretize(dt)
    motor = MotorLag.of(lag, dt, n)
    a, beta = (np.zeros(n), np.zeros(n)) if motor is None else motor.coefficients
    torque = np.zeros(n)
    q = np.asarray(quantization, dtype=float)
    fc = np.broadcast_to(np.asarray(coulomb, dtype=float), (n,))
    sgn = witness.direction.real
    i = int(np.flatnonzero(sgn == 1.0)[0])
    amp = np.where(q > 0, 1e-12 * q, 0.0)
    amp[i] = 1e-6 * q[i]
    lead, total = 40, 40 + witness.samples
    u, zero, xq_prev = np.zeros(n), np.zeros(n), np.zeros(n)
    safe = np.where(q > 0, q, 1.0)
    energy = 0.0
    for k in range(total):
        x = sgn * amp * (0.5 if k % 2 == 0 else -0.5)
        xq = np.where(q > 0, q * np.floor(x / safe), x)
        dl.step(xq, (xq - xq_prev) / dt if k else zero, zero, u)
        xq_prev = xq
        mean = u + beta * (torque - u)  # the held command, or its lagged torque's mean over the sample
        torque = np.where(a > 0, u + a * (torque - u), u)
        dx = -2.0 * x  # to the other side of the edge
        if k >= lead:
            energy += float(fc @ np.abs(dx)) + float(dx @ D @ dx) / dt - float(mean @ dx)
    measured = energy / (witness.samples * dt) / amp[i]
    ok = measured < 0 and abs(measured - witness.power) <= WITNESS_RTOL * abs(witness.power)
    return replace(witness, verified=bool(ok), measured=float(measured))
