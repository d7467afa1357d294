"""The compiled step plan: everything the closed loop needs, built once from a :class:`teleop.system.System`
and frozen, so that the single run (:mod:`teleop.sim.loop`), the batch (:mod:`teleop.sim.batch`) and the
gate's sampled model (:mod:`teleop.sim.linear`) read the same objects.

Model edits
-----------
A termination splits as ``T(s) = L s + d + (the strictly proper rest and the spring)``, realized by
:meth:`teleop.terminations.Termination.discrete` for a velocity held over the step. Under MuJoCo's
semi-implicit Euler the port moves by ``dt V_{k+1}`` during step ``k``, so the held velocity is
``V_{k+1}``; the termination force of the step is ``-(c zeta_k + d V_{k+1} + k0 x_k)`` and its state
advances with ``V_{k+1}``. The parts that act on the unknown ``V_{k+1}`` or its rate are put into
the simulated model, where MuJoCo's integrator treats them implicitly and exactly (on a spec copy,
compiled and locked like the original by :func:`analysis.linearize.linearize`):

* the mass-like part ``L`` (an operator's hand) as ``armature`` on the port joints (diagonal ``L``)
  or on fixed tendons along its eigenvectors (``L`` full): MuJoCo adds it to the mass matrix;
* the symmetric part of the feedthrough ``d`` as joint (or tendon) ``damping``, which ``implicitfast``
  integrates as ``-d V_{k+1}``; a skew part, if any, is applied explicitly with ``V_k``.

Site ports cannot carry MuJoCo armature or damping: their ``d`` acts explicitly on ``V_k`` and a
nonzero ``L`` is refused. The law sees the force known at the sample instant,
``F*_k - (c zeta_k + k0 x_k + d V_k)`` (without ``-L a``). The recorded port force and the energy use
the whole force of the step, ``F_k = F*_k - (c zeta_k + d V_{k+1} + k0 x_k) - L a_k`` with
``a_k = (V_{k+1} - V_k) / dt`` (:mod:`teleop.energy`).

The row and the fused map
-------------------------
Everything linear in the step (termination filters, the law with its delay groups, ``J^T`` of joint
ports) is fused into one matrix ``G`` (:attr:`StepPlan.G`) acting on one row of the history: row
``k`` holds the state at ``t_k`` (``qpos``, ``qvel``, site positions and velocities, law and
termination states), the input ``F*_k`` and, written by the previous step, ``U_{k-1}``, the held
force and the generalized forces. One step is ``W[k + 1, :R] = G @ W[k]``, a copy into
``qfrc_applied``, ``mj_step`` and copies of the new state (:class:`teleop.sim.loop.Simulation`).
Delay groups read their value ``N_g`` rows back in the same history (:attr:`StepPlan.delays`).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from analysis.linearize import operating_model
from analysis.mjcf import load_spec
from analysis.ports import ModelError, Port
from controllers.discrete import DiscreteLaw
from teleop.energy import port_matrix
from teleop.errors import UserError
from teleop.hardware import DeviceHardware
from teleop.system import Device, System, free_modes
from teleop.terminations import DiscreteTermination

__all__ = [
    "DEFAULT_MAX_ABS_POSITION",
    "DEFAULT_MAX_ABS_ENERGY",
    "Columns",
    "Delay",
    "SitePlan",
    "DevicePlan",
    "StepPlan",
    "compile_plan",
]

DEFAULT_MAX_ABS_POSITION = 1e3
"""Default bound on ``|x|`` of every port DOF (m or rad) when the scenario sets none."""

DEFAULT_MAX_ABS_ENERGY = 1e9
"""Default bound on ``|E|`` of every port and of the total (J) when the scenario sets none."""


# ---------------------------------------------------------------------- the frozen plan
@dataclass(frozen=True)
class Columns:
    """Column slices of one history row (the fused map's outputs are the first ``R`` columns).

    Attributes
    ----------
    law, term
        Law states and termination states.
    control, force
        ``U_{k-1}`` and the held port force of the previous step (both ``n``).
    ring
        One slice per delayed law group: its output of the previous step.
    R
        Number of columns the fused map writes.
    input, one
        The exogenous force ``F*_k`` (``n``) and the constant 1 (carries the operating point).
    line
        One slice per delayed law group: the delayed output that enters ``U_k``.
    width
        Columns of a row.
    sensed_x, sensed_v
        With encoder quantization (:mod:`teleop.sim.hardware`): the port positions and velocities
        the law reads (written before the step), else ``None`` (the law reads ``x`` and ``V``).
    force_error
        With force-sensor noise or bias: what is added to the force the law reads, else ``None``.
    """

    law: slice
    term: slice
    control: slice
    force: slice
    ring: tuple[slice, ...]
    R: int
    input: slice
    one: slice
    line: tuple[slice, ...]
    width: int
    sensed_x: slice | None = None
    sensed_v: slice | None = None
    force_error: slice | None = None


@dataclass(frozen=True)
class Delay:
    """A delayed law group: ``row[line] = W[k - lag + 1, ring]`` before step ``k`` (``k >= lag - 1``)."""

    lag: int
    line: slice
    ring: slice


@dataclass(frozen=True)
class SitePlan:
    """A site port of a device: MuJoCo site id, its axes, its port DOF columns and its row columns."""

    site: int
    axes: tuple[int, ...]
    dofs: slice
    pos: slice
    vel: slice
    force: slice


@dataclass(frozen=True, eq=False)
class DevicePlan:
    """A simulated device.

    Attributes
    ----------
    name
        The scenario's device name.
    model
        The simulated model: the device's, with the terminations' armature and damping, timestep ``dt``.
    qpos, ctrl, act
        The operating point the run starts from (at rest).
    qfrc, qpos_cols, qvel_cols
        Row columns of its generalized forces and state.
    sites
        Its site ports.
    hardware
        The hardware effects acting on it (:class:`teleop.hardware.DeviceHardware`), or ``None``.
    """

    name: str
    model: mujoco.MjModel
    qpos: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray
    qfrc: slice
    qpos_cols: slice
    qvel_cols: slice
    sites: tuple[SitePlan, ...]
    hardware: DeviceHardware | None = None

    def initial_data(self) -> mujoco.MjData:
        """A fresh ``MjData`` at rest at the operating point (``mj_forward`` done)."""
        data = mujoco.MjData(self.model)
        self.reset_data(data)
        return data

    def reset_data(self, data: mujoco.MjData) -> None:
        """``data`` (of this device's model) back to rest at the operating point, in place
        (``mj_resetData``: time, warnings and every state cleared; ``mj_forward`` done)."""
        mujoco.mj_resetData(self.model, data)
        data.qpos[:] = self.qpos
        data.ctrl[:] = self.ctrl
        if self.model.na:
            data.act[:] = self.act
        mujoco.mj_forward(self.model, data)


@dataclass(frozen=True, eq=False)
class StepPlan:
    """The compiled closed loop of a scenario (see the module docstring); arrays are read-only.

    Attributes
    ----------
    system
        What it was compiled from.
    dt, n_steps
        Time step (s) and steps of a run.
    n
        Port DOFs.
    labels
        One label per port DOF (:attr:`analysis.ports.Port.labels` under the scenario's port names).
    devices
        The simulated devices, in the scenario's order.
    columns
        The row layout.
    G
        ``(R, width)``: the fused map, ``W[k + 1, :R] = G @ W[k]``.
    law_part
        ``(R, width)``: the part of ``G`` that is the law's output; a common scale ``s`` of the law's
        gains gives ``G + (s - 1) law_part`` (used by the gate).
    X, V
        ``(n, width)``: port positions (relative to the operating point, through ``one``) and velocities
        of a row, ``x = X w``, ``V = V w``.
    xcol, vcol, xoff
        The same as gathers: ``x = w[xcol] + xoff``, ``V = w[vcol]``.
    delays
        The delayed law groups.
    mass, damping
        ``(n, n)``: the terminations' mass-like part ``L`` and the feedthrough integrated implicitly
        (both in the simulated models), for the port force (:func:`teleop.energy.measured_force`).
    ports
        ``(P, n)``: sums the DOFs of each port (:func:`teleop.energy.port_matrix`).
    max_abs_position, max_abs_energy, max_abs_velocity, max_abs_force
        The divergence bounds, one per quantity (velocity and force: ``inf`` unless the scenario
        bounds them).
    notes
        What was added to the models.
    free
        ``(n, r)`` orthonormal free (rigid-body) directions of the terminated loop
        (:func:`teleop.system.free_modes`): the position bound does not count a drift along them.
    """

    system: System
    dt: float
    n_steps: int
    n: int
    labels: tuple[str, ...]
    devices: tuple[DevicePlan, ...]
    columns: Columns
    G: np.ndarray
    law_part: np.ndarray
    X: np.ndarray
    V: np.ndarray
    xcol: np.ndarray
    vcol: np.ndarray
    xoff: np.ndarray
    delays: tuple[Delay, ...]
    mass: np.ndarray
    damping: np.ndarray
    ports: np.ndarray
    max_abs_position: float
    max_abs_energy: float
    notes: tuple[str, ...]
    free: np.ndarray | None = None
    max_abs_velocity: float = float("inf")
    max_abs_force: float = float("inf")

    @property
    def scenario(self) -> str:
        """Scenario name."""
        return self.system.scenario.name

    @property
    def port_names(self) -> tuple[str, ...]:
        """The scenario's ports, in order."""
        return self.system.port_names

    @property
    def port_sizes(self) -> tuple[int, ...]:
        """DOFs of each port."""
        return self.system.port_sizes

    def input_series(self, start: int = 0, stop: int | None = None) -> np.ndarray:
        """``(stop - start, n)``: the scenario's exogenous forces ``F*`` at the starts of steps
        ``start .. stop - 1`` (default: every step)."""
        return self.system.scenario.input_series(start, stop)

    def initial_row(self, datas: list[mujoco.MjData] | None = None) -> np.ndarray:
        """Row 0 of a run: every device's state from ``datas`` (default: :meth:`DevicePlan.initial_data`),
        ``one`` set, no input."""
        datas = datas if datas is not None else [dv.initial_data() for dv in self.devices]
        row = np.zeros(self.columns.width)
        row[self.columns.one] = 1.0
        for dv, data in zip(self.devices, datas, strict=True):
            row[dv.qpos_cols], row[dv.qvel_cols] = data.qpos, data.qvel
            for s in dv.sites:
                jac = np.zeros((3, dv.model.nv))
                mujoco.mj_jacSite(dv.model, data, jac, None, s.site)
                row[s.pos], row[s.vel] = data.site_xpos[s.site], jac @ data.qvel
        return row


# ---------------------------------------------------------------------- model edits
def _is_diagonal(a: np.ndarray) -> bool:
    return not np.any(a - np.diag(np.diag(a)))


def _tendons(joints: tuple[str, ...], mat: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Directions and values ``(u, lam)`` with ``mat = sum lam u u^T`` (symmetric PSD ``mat``)."""
    lam, vec = np.linalg.eigh((mat + mat.T) / 2)
    scale = max(float(np.abs(lam).max(initial=0.0)), 1e-300)
    return [(vec[:, i], float(lam[i])) for i in range(len(joints)) if lam[i] > 1e-12 * scale]


@dataclass(frozen=True)
class _PortEdit:
    """What a joint port adds to its device: ``L`` (armature) and the implicit damping ``d_sym``."""

    joints: tuple[str, ...]
    mass: np.ndarray
    damping: np.ndarray


def _edited_model(dev: Device, edits: list[_PortEdit], dt: float) -> tuple[mujoco.MjModel, list[str]]:
    """``dev.model`` with the ports' armature and damping added, timestep ``dt``.

    The edits go into a copy of the device's spec, compiled, locked and put at the operating point as
    :func:`teleop.system.build_system`'s linearization does (:func:`analysis.linearize.operating_model`,
    without linearizing again): writing ``dof_armature`` of a compiled model is silently ignored by
    MuJoCo 4 for bodies whose inertia it precomputes (``dof_M0``), so the compiler must see the armature.
    """
    notes: list[str] = []
    if not any(np.any(e.mass) or np.any(e.damping) for e in edits):
        model = copy.copy(dev.model)
        model.opt.timestep = dt
        return model, notes
    spec = load_spec(dev.spec.model_path)
    for e in edits:
        for mat, attr in ((e.mass, "armature"), (e.damping, "damping")):
            if not np.any(mat):
                continue
            if _is_diagonal(mat):
                for j, val in zip(e.joints, np.diag(mat), strict=True):
                    joint = spec.joint(j)
                    if attr == "armature":
                        joint.armature = joint.armature + float(val)
                    else:
                        joint.damping = joint.damping + np.array([float(val), 0.0, 0.0])
                notes.append(f"{dev.spec.name}: {attr} {np.diag(mat).tolist()} on {', '.join(e.joints)}")
                continue
            for i, (u, lam) in enumerate(_tendons(e.joints, mat)):
                t = spec.add_tendon()
                t.name = f"teleop_{attr}_{'_'.join(e.joints)}_{i}"
                for j, c in zip(e.joints, u, strict=True):
                    if c:
                        t.wrap_joint(j, float(c))
                if attr == "armature":
                    t.armature = lam
                else:
                    t.damping = np.array([lam, 0.0, 0.0])
                notes.append(f"{dev.spec.name}: {attr} {lam:.6g} on tendon {t.name} ({u.round(6).tolist()})")
    qpos = np.asarray(dev.spec.qpos, dtype=float) if dev.spec.qpos else None
    try:
        model, at = operating_model(spec, qpos=qpos, lock=list(dev.spec.lock))
    except ModelError as exc:
        raise UserError(f"devices.{dev.spec.name}: adding the terminations to the model: {exc}") from None
    if (model.nq, model.nv) != (dev.model.nq, dev.model.nv) or not np.allclose(at, dev.qpos):
        raise RuntimeError(f"device {dev.spec.name}: the edited model does not match the analysed one")
    model.opt.timestep = dt
    return model, notes


# ---------------------------------------------------------------------- compiling
class _Row:
    """Column slices of one history row, handed out in order."""

    def __init__(self) -> None:
        self.size = 0

    def take(self, k: int) -> slice:
        s = slice(self.size, self.size + k)
        self.size += k
        return s


def block_matrix(mats: list[np.ndarray]) -> np.ndarray:
    """Block-diagonal matrix of 2-D square or rectangular blocks (empty blocks allowed): what
    ``scipy.linalg.block_diag`` gives for such blocks, at a tenth of its cost on small ones."""
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in mats:
        out[r : r + m.shape[0], c : c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass
class _Builder:
    """The mutable state of :func:`compile_plan` (one per call)."""

    system: System
    dt: float
    offsets: np.ndarray

    def port_items(self) -> list[tuple[int, Device, str, Port, slice]]:
        """``(device index, device, scenario port name, port, DOF columns)`` in port order."""
        index = {p: i for i, p in enumerate(self.system.port_names)}
        off = self.offsets
        return [
            (d, dev, name, port, slice(off[index[name]], off[index[name] + 1]))
            for d, dev in enumerate(self.system.devices)
            for name, port in zip(dev.port_names, dev.lin.ports, strict=True)
        ]


def _models(
    b: _Builder, mass: np.ndarray, d_all: np.ndarray
) -> tuple[list[mujoco.MjModel], list[str], np.ndarray]:
    """The simulated models (terminations' mass and damping added), their notes, the implicit DOFs."""
    n = int(b.offsets[-1])
    implicit = np.zeros(n, dtype=bool)
    edits: list[list[_PortEdit]] = [[] for _ in b.system.devices]
    for d, _dev, name, port, sl in b.port_items():
        if port.kind == "site":
            if np.any(mass[sl, sl]):
                raise UserError(
                    f"ports.{name}.termination: a mass-like term (L s) on a site port cannot be added "
                    "to the model (MuJoCo armature is per joint); put the mass in the model"
                )
            continue
        implicit[sl] = True
        dsub = d_all[sl, sl]
        edits[d].append(_PortEdit(port.targets, mass[sl, sl], (dsub + dsub.T) / 2))
    models, notes = [], []
    for dev, dev_edits in zip(b.system.devices, edits, strict=True):
        model, more = _edited_model(dev, dev_edits, b.dt)
        _hardware_edits(dev, model, more)
        models.append(model)
        notes += more
    return models, notes, implicit


def _hardware_edits(dev: Device, model: mujoco.MjModel, notes: list[str]) -> None:
    """Gravity as simulated (the model's, or none) and dry friction only where ``hardware.friction``."""
    hw = dev.hardware
    if hw is None:
        return
    if dev.gravity is not None:
        model.opt.gravity[:] = dev.gravity
    if not hw.friction and np.any(model.dof_frictionloss):
        model.dof_frictionloss[:] = 0.0
    if hw.gravity and hw.compensation:
        e = hw.model_error
        notes.append(f"{dev.spec.name}: gravity compensated by the law, model error {e:+g}")


def compile_plan(system: System) -> StepPlan:
    """Compile the closed loop of ``system`` (model edits, row layout, fused map, selections, bounds).

    Raises
    ------
    UserError
        A termination the simulator cannot realize (a mass-like part on a site port).
    """
    scn = system.scenario
    dt = float(scn.dt)
    b = _Builder(system, dt, np.concatenate([[0], np.cumsum(system.port_sizes)]).astype(int))
    n = int(b.offsets[-1])
    terms = [scn.ports[p].termination for p in system.port_names]
    disc = [t.discrete(dt) for t in terms]
    mass = block_matrix([t.improper_part() for t in terms])
    d_all = block_matrix([dd.d for dd in disc])
    models, notes, implicit = _models(b, mass, d_all)
    damp = np.where(np.outer(implicit, implicit), (d_all + d_all.T) / 2, 0.0)
    law = system.law.discretize(dt)

    # the row layout: the fused map's outputs first, then the state and the inputs
    row = _Row()
    c_law, c_term = row.take(law.n_states), row.take(sum(dd.a.shape[0] for dd in disc))
    qfrc = [row.take(m.nv) for m in models]
    site_force = {}
    for _d, _dev, name, port, _sl in b.port_items():
        if port.kind == "site":
            site_force[name] = row.take(3)
    c_u, c_f = row.take(n), row.take(n)
    delayed = [g for g in range(len(law.lags)) if law.lags[g] > 0]
    ring = tuple(row.take(n) for _ in delayed)
    R = row.size
    state = [(row.take(m.nq), row.take(m.nv)) for m in models]
    sites: list[list[SitePlan]] = [[] for _ in models]
    for d, _dev, name, port, sl in b.port_items():
        if port.kind == "site":
            sid = mujoco.mj_name2id(models[d], mujoco.mjtObj.mjOBJ_SITE, port.targets[0])
            sites[d].append(SitePlan(sid, tuple(port.axes), sl, row.take(3), row.take(3), site_force[name]))
    c_in, c_one = row.take(n), row.take(1)
    line = tuple(row.take(n) for _ in delayed)
    hws = [dev.hardware for dev in system.devices]
    quantized = any(h is not None and h.quantization for h in hws)
    c_sx, c_sv = (row.take(n), row.take(n)) if quantized else (None, None)
    noisy = system.law.has_force_channel and any(
        h is not None and (h.force_noise or h.force_bias) for h in hws
    )
    c_fe = row.take(n) if noisy else None
    cols = Columns(c_law, c_term, c_u, c_f, ring, R, c_in, c_one, line, row.size, c_sx, c_sv, c_fe)
    devices = tuple(
        DevicePlan(
            dev.spec.name,
            model,
            _readonly(np.array(dev.qpos, dtype=float)),
            _readonly(np.array(dev.lin.ctrl, dtype=float)),
            _readonly(np.array(dev.lin.act, dtype=float)),
            qf,
            qp,
            qv,
            tuple(ss),
            dev.hardware,
        )
        for dev, model, qf, (qp, qv), ss in zip(system.devices, models, qfrc, state, sites, strict=True)
    )
    delays = tuple(Delay(int(law.lags[g]), dl, rg) for g, dl, rg in zip(delayed, line, ring, strict=True))

    # selections: x = X w, V = V w (X carries the operating point on `one`)
    width, one = cols.width, c_one.start
    X, V = np.zeros((n, width)), np.zeros((n, width))
    labels: list[str] = []
    joint_dofs: list[tuple[int, int]] = []  # (port DOF, row column of its generalized force)
    datas = [dv.initial_data() for dv in devices]
    for d, _dev, name, port, sl in b.port_items():
        labels += replace(port, name=name).labels
        dv = devices[d]
        if port.kind != "joint":
            continue
        for r, j in enumerate(port.targets):
            jid = mujoco.mj_name2id(dv.model, mujoco.mjtObj.mjOBJ_JOINT, j)
            qa, da = int(dv.model.jnt_qposadr[jid]), int(dv.model.jnt_dofadr[jid])
            X[sl.start + r, dv.qpos_cols.start + qa] = 1.0
            X[sl.start + r, one] = -dv.qpos[qa]
            V[sl.start + r, dv.qvel_cols.start + da] = 1.0
            joint_dofs.append((sl.start + r, dv.qfrc.start + da))
    for dv, data in zip(devices, datas, strict=True):
        for s in dv.sites:
            for r, a in enumerate(s.axes):
                X[s.dofs.start + r, s.pos.start + a] = 1.0
                X[s.dofs.start + r, one] = -data.site_xpos[s.site, a]
                V[s.dofs.start + r, s.vel.start + a] = 1.0
    G, law_part = _fused_map(law, disc, d_all - damp, damp, cols, X, V, joint_dofs, devices)
    bounds = scn.bounds
    return StepPlan(
        system=system,
        dt=dt,
        n_steps=scn.n_steps,
        n=n,
        labels=tuple(labels),
        devices=devices,
        columns=cols,
        G=_readonly(G),
        law_part=_readonly(law_part),
        X=_readonly(X),
        V=_readonly(V),
        xcol=_readonly(np.argmax(X[:, :one] != 0, axis=1)),
        vcol=_readonly(np.argmax(V != 0, axis=1)),
        xoff=_readonly(X[:, one].copy()),
        delays=delays,
        mass=_readonly(mass),
        damping=_readonly(damp),
        ports=_readonly(port_matrix(system.port_sizes)),
        max_abs_position=bounds.max_abs_position
        if bounds.max_abs_position is not None
        else DEFAULT_MAX_ABS_POSITION,
        max_abs_energy=bounds.max_abs_energy if bounds.max_abs_energy is not None else DEFAULT_MAX_ABS_ENERGY,
        notes=tuple(notes),
        free=_readonly(free_modes(system)),
        max_abs_velocity=_bound(bounds.max_abs_velocity),
        max_abs_force=_bound(bounds.max_abs_force),
    )


def _bound(value: float | None) -> float:
    return float("inf") if value is None else float(value)


def _fused_map(
    law: DiscreteLaw,
    disc: list[DiscreteTermination],
    d_exp: np.ndarray,
    damp: np.ndarray,
    cols: Columns,
    X: np.ndarray,
    V: np.ndarray,
    joint_dofs: list[tuple[int, int]],
    devices: tuple[DevicePlan, ...],
) -> tuple[np.ndarray, np.ndarray]:
    """The ``R x width`` matrix of one step (terminations, law, ``J^T`` of joint ports), and its part
    that is the law's output."""
    n, width = X.shape

    def sel(c: slice) -> np.ndarray:
        s = np.zeros((c.stop - c.start, width))
        s[np.arange(c.stop - c.start), np.arange(c.start, c.stop)] = 1.0
        return s

    # terminations: zeta_k = a zeta_{k-1} + b V_k (the row holds zeta_{k-1}); the known force
    nst = cols.term.stop - cols.term.start
    zeta = (
        block_matrix([dd.a for dd in disc]) @ sel(cols.term)
        + block_matrix([dd.b.reshape(dd.a.shape[0], dd.dof) for dd in disc]) @ V
    )
    ct, k0 = (
        block_matrix([dd.c.reshape(dd.dof, dd.a.shape[0]) for dd in disc]),
        block_matrix([dd.k0 for dd in disc]),
    )
    f_held = sel(cols.input) - ((ct @ zeta if nst else 0.0) + k0 @ X + d_exp @ V)
    # the law sees d V_k where MuJoCo has d V_k+1; with encoders it reads the sensed x and V, with force
    # sensors errors the sensing stage writes (teleop.sim.hardware)
    x_law = X if cols.sensed_x is None else sel(cols.sensed_x)
    v_law = V if cols.sensed_v is None else sel(cols.sensed_v)
    f_law = f_held - damp @ V if cols.force_error is None else f_held - damp @ V + sel(cols.force_error)
    u_in = np.vstack([x_law, v_law, f_law])
    zl = sel(cols.law)
    u = sum((sel(c) for c in cols.line), np.zeros((n, width)))
    u_law = np.zeros((n, width))
    rings = []
    for g in range(len(law.lags)):
        y = (law.c[g] @ zl if law.n_states else 0.0) + law.d[g] @ u_in
        if law.lags[g] == 0:
            u = u + y
            u_law = u_law + y
        else:
            rings.append(y)
    G = np.zeros((cols.R, width))
    if law.n_states:
        G[cols.law] = law.ad @ zl + law.bd @ u_in
    if nst:
        G[cols.term] = zeta
    G[cols.control], G[cols.force] = u, f_held
    part = np.zeros_like(G)
    part[cols.control] = u_law
    for out, push, ys in ((G, u + f_held, rings), (part, u_law, rings)):
        for g, col in joint_dofs:
            out[col] += push[g]
        for dv in devices:
            for s in dv.sites:
                for r, a in enumerate(s.axes):
                    out[s.force.start + a] = push[s.dofs.start + r]
        for c, y in zip(cols.ring, ys, strict=True):
            out[c] = y
    return G, part
