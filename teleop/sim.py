"""The closed-loop simulation: the devices in MuJoCo, the sampled law, and a termination and an input
closing every port, at the scenario's time step.

The loop
--------
One ``MjData`` per device (a model used by two devices is simulated twice), on a copy of
``Device.model`` (locked joints removed) whose ``opt.timestep`` is the scenario's ``dt``; every device
starts at rest at its operating point, with its controls and activations at their operating values.
Step ``k`` (``t_k = k dt``):

1. port positions ``x_k`` relative to the operating point (joint ports: the joint coordinates; site
   ports: the site position) and velocities ``V_k = J qdot``;
2. the port force ``f_k = F*_k - T_k V`` (input series and termination filter; the force the outside
   applies *to* the robot) and the controller forces ``U_k`` of the sampled law
   (:class:`controllers.discrete.DiscreteLaw`) fed ``[x_k; V_k; f_k]``;
3. ``qfrc_applied = J^T (U_k + f_k)`` and one MuJoCo step.

Forces go in as generalized forces (``qfrc_applied``), not through the models' actuators (``ctrl``):
the analysis is linear and unsaturated, so actuator gains, control ranges and force limits do not
apply to the controller's output.

Terminations, exactly as the gate's sampled model (:func:`teleop.gate.sampled_step_matrix`)
---------------------------------------------------------------------------------------------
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
``F*_k - (c zeta_k + k0 x_k + d V_k)`` (as in the gate; without ``-L a``). The recorded port force
and the energy use the whole force of the step, ``F_k = F*_k - (c zeta_k + d V_{k+1} + k0 x_k) -
L a_k`` with ``a_k = (V_{k+1} - V_k) / dt`` (:mod:`teleop.energy`).

Speed and allocation
--------------------
Everything linear in the step (termination filters, the law with its delay groups, ``J^T`` of joint
ports) is fused at build time into one matrix ``G`` acting on one row of preallocated history:
row ``k`` holds the state at ``t_k`` (``qpos``, ``qvel``, site positions and velocities, law and
termination states), the input ``F*_k`` and, written by the previous step, ``U_{k-1}``, the held
force and the generalized forces. One step is ``W[k + 1, :R] = G @ W[k]``, a copy into
``qfrc_applied``, ``mj_step`` and two copies of the new state: no array is allocated (tested with
:mod:`tracemalloc`). Delay groups read their value ``N_g`` rows back in the same history. The fused
map is checked against ``DiscreteLaw.step`` and ``DiscreteTermination.step`` in the tests.

Divergence and determinism
--------------------------
Every :data:`CHECK_EVERY` steps the new rows are checked: non-finite values, any MuJoCo warning
(``MjData.warning`` counters: a bad acceleration resets MuJoCo's state), a port position or an
energy beyond the scenario's ``[bounds]`` (defaults :data:`DEFAULT_MAX_ABS_POSITION`,
:data:`DEFAULT_MAX_ABS_ENERGY`). The run stops with ``diverged at t = ...`` and keeps everything up to
the first offending sample. Ctrl-C stops it the same way (``interrupted``). The loop has no
randomness and a fixed operation order: the same scenario gives bit-identical arrays.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import mujoco
import numpy as np

from analysis.linearize import linearize
from analysis.mjcf import load_spec
from analysis.ports import AXES, ModelError, Port
from controllers.discrete import DiscreteLaw
from teleop.energy import accumulate, measured_force, port_matrix, step_work
from teleop.errors import UserError
from teleop.limits import check_job
from teleop.system import Device, System

__all__ = [
    "CHECK_EVERY",
    "DEFAULT_MAX_ABS_POSITION",
    "DEFAULT_MAX_ABS_ENERGY",
    "Operator",
    "SimResult",
    "Simulation",
    "simulate",
]

CHECK_EVERY = 1000
"""Steps between divergence checks and progress reports."""

DEFAULT_MAX_ABS_POSITION = 1e3
"""Default bound on ``|x|`` of every port DOF (m or rad) when the scenario sets none."""

DEFAULT_MAX_ABS_ENERGY = 1e9
"""Default bound on ``|E|`` of every port and of the total (J) when the scenario sets none."""


@dataclass(frozen=True, eq=False)
class SimResult:
    """What a run computed, up to where it stopped (``steps`` of ``n_steps``).

    Attributes
    ----------
    scenario
        Scenario name.
    dt
        Time step (s).
    port_names, port_sizes, labels
        The ports, their DOF counts and one label per DOF (``port`` or ``port.joint`` / ``port.x``).
    time
        ``(K + 1,)`` step boundaries ``k dt`` (s).
    position, velocity
        ``(K + 1, n)`` port positions (relative to the operating point) and velocities.
    force
        ``(K, n)`` port force ``F_k`` held over step ``k`` (applied *to* the robot).
    control
        ``(K, n)`` controller forces ``U_k``.
    energy
        ``(K + 1, P)`` energy into the teleoperator through each port (J), 0 at ``t = 0``.
    total_energy
        ``(K + 1,)`` the sum over ports.
    qpos
        Per device, ``(K + 1, nq)`` joint positions of the simulated model.
    models, device_names
        The simulated models (timestep, armature and damping set) and the devices' names.
    n_steps
        Steps requested.
    status
        ``"completed"``, ``"diverged"`` or ``"interrupted"``.
    message
        ``diverged at t = ... s: why`` or ``interrupted at t = ... s``; ``None`` when completed.
    stop_time
        Time of the offending sample (diverged) or of the last step (interrupted), else ``None``.
    wall_time
        Seconds spent in the loop and its checks.
    notes
        What was added to the models (armature, damping, tendons).
    """

    scenario: str
    dt: float
    port_names: tuple[str, ...]
    port_sizes: tuple[int, ...]
    labels: tuple[str, ...]
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    control: np.ndarray
    energy: np.ndarray
    total_energy: np.ndarray
    qpos: tuple[np.ndarray, ...]
    models: tuple[mujoco.MjModel, ...]
    device_names: tuple[str, ...]
    n_steps: int
    status: str
    message: str | None
    stop_time: float | None
    wall_time: float
    notes: tuple[str, ...] = field(default=())

    @property
    def steps(self) -> int:
        """Steps simulated (``K``)."""
        return self.force.shape[0]

    @property
    def partial(self) -> bool:
        """Whether the run stopped before ``n_steps``."""
        return self.status != "completed"

    @property
    def diverged(self) -> bool:
        return self.status == "diverged"

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.steps * self.dt / self.wall_time if self.wall_time > 0 else float("inf")

    def port_slice(self, port: int) -> slice:
        """The DOF columns of port number ``port``."""
        off = int(sum(self.port_sizes[:port]))
        return slice(off, off + self.port_sizes[port])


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

    The edits go into a copy of the device's spec, compiled, locked and put at the operating point by
    the same :func:`analysis.linearize.linearize` call as :func:`teleop.system.build_system` makes:
    writing ``dof_armature`` of a compiled model is silently ignored by MuJoCo 4 for bodies whose
    inertia it precomputes (``dof_M0``), so the compiler must see the armature.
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
        lin = linearize(spec, list(dev.spec.ports), qpos=qpos, lock=list(dev.spec.lock))
    except ModelError as exc:
        raise UserError(f"devices.{dev.spec.name}: adding the terminations to the model: {exc}") from None
    model = lin.model
    if (model.nq, model.nv) != (dev.model.nq, dev.model.nv) or not np.allclose(lin.qpos, dev.qpos):
        raise RuntimeError(f"device {dev.spec.name}: the edited model does not match the analysed one")
    model.opt.timestep = dt
    return model, notes


# ---------------------------------------------------------------------- layout of a history row
class _Row:
    """Column slices of one history row, handed out in order."""

    def __init__(self) -> None:
        self.size = 0

    def take(self, k: int) -> slice:
        s = slice(self.size, self.size + k)
        self.size += k
        return s


@dataclass
class _Dev:
    """A simulated device: model, data, where its state and forces live in the row."""

    name: str
    model: mujoco.MjModel
    data: mujoco.MjData
    qpos_op: np.ndarray
    qfrc: slice = field(default_factory=lambda: slice(0, 0))
    qpos: slice = field(default_factory=lambda: slice(0, 0))
    qvel: slice = field(default_factory=lambda: slice(0, 0))
    sites: list[tuple[int, slice, slice, slice]] = field(default_factory=list)  # (site id, pos, vel, force)


class Simulation:
    """A scenario's closed loop, built once, run by :meth:`run`.

    Parameters
    ----------
    system
        The scenario's devices, law and analysis view (:func:`teleop.system.build_system`).

    Raises
    ------
    UserError
        A termination the simulator cannot realize (a mass-like part on a site port).
    """

    def __init__(self, system: System) -> None:
        scn = system.scenario
        self.system, self.dt, self.n_steps = system, float(scn.dt), scn.n_steps
        self.n = int(sum(system.port_sizes))
        self._offsets = np.concatenate([[0], np.cumsum(system.port_sizes)]).astype(int)
        terms = [scn.ports[p].termination for p in system.port_names]
        disc = [t.discrete(self.dt) for t in terms]
        self._mass = _block([t.improper_part() for t in terms])
        d_all = _block([dd.d for dd in disc])
        implicit = self._make_devices(d_all)
        self._damp = np.where(np.outer(implicit, implicit), (d_all + d_all.T) / 2, 0.0)
        law = system.law.discretize(self.dt)
        cols = self._make_layout(law, sum(dd.a.shape[0] for dd in disc))
        self._make_selections(cols)
        self._G = self._fused_map(law, disc, d_all - self._damp, cols)
        nq = sum(int(d.model.nq) for d in system.devices)
        row = cols["width"] + 5 * self.n + len(system.port_sizes) + nq  # history, series, qpos
        check_job(
            f"{self.n_steps} steps of dt = {self.dt:g} s held in memory",
            f"duration = {scn.duration:g} s",
            memory=8.0 * (self.n_steps + 1) * row,
            lower="shorten --duration",
        )
        self._W = np.zeros((self.n_steps + 1, cols["width"]))  # the history, inputs prefilled
        self._W[: self.n_steps, cols["in"]] = scn.input_series()
        self._W[:, cols["one"]] = 1.0
        self._gather(self._W[0])
        self._op_x, self._op_v, self._op_f = np.zeros(self.n), np.zeros(self.n), np.zeros(self.n)
        self._warn0 = self._warning_counts()
        self._ports = port_matrix(system.port_sizes)
        b = scn.bounds
        self._max_x = b.max_abs_position if b.max_abs_position is not None else DEFAULT_MAX_ABS_POSITION
        self._max_e = b.max_abs_energy if b.max_abs_energy is not None else DEFAULT_MAX_ABS_ENERGY

    # ------------------------------------------------------------------ building
    def _port_items(self) -> list[tuple[int, Device, str, Port, slice]]:
        """``(device index, device, scenario port name, port, DOF columns)`` in port order."""
        index = {p: i for i, p in enumerate(self.system.port_names)}
        off = self._offsets
        return [
            (d, dev, name, port, slice(off[index[name]], off[index[name] + 1]))
            for d, dev in enumerate(self.system.devices)
            for name, port in zip(dev.port_names, dev.lin.ports, strict=True)
        ]

    def _make_devices(self, d_all: np.ndarray) -> np.ndarray:
        """Simulated models and data (terminations' mass and damping added); the implicit DOFs."""
        implicit = np.zeros(self.n, dtype=bool)
        edits: list[list[_PortEdit]] = [[] for _ in self.system.devices]
        for d, _dev, name, port, sl in self._port_items():
            if port.kind == "site":
                if np.any(self._mass[sl, sl]):
                    raise UserError(
                        f"ports.{name}.termination: a mass-like term (L s) on a site port cannot be added "
                        "to the model (MuJoCo armature is per joint); put the mass in the model"
                    )
                continue
            implicit[sl] = True
            dsub = d_all[sl, sl]
            edits[d].append(_PortEdit(port.targets, self._mass[sl, sl], (dsub + dsub.T) / 2))
        self._devs: list[_Dev] = []
        self.notes: list[str] = []
        for dev, dev_edits in zip(self.system.devices, edits, strict=True):
            model, notes = _edited_model(dev, dev_edits, self.dt)
            self.notes += notes
            dv = _Dev(dev.spec.name, model, mujoco.MjData(model), np.array(dev.qpos, dtype=float))
            dv.data.qpos[:] = dv.qpos_op  # at rest at the operating point
            dv.data.ctrl[:] = dev.lin.ctrl
            if model.na:
                dv.data.act[:] = dev.lin.act
            mujoco.mj_forward(model, dv.data)
            self._devs.append(dv)
        return implicit

    def _make_layout(self, law: DiscreteLaw, n_term: int) -> dict[str, Any]:
        """Column slices of a history row: the fused map's outputs first (``R`` columns), then the
        state and the inputs (see the module docstring)."""
        n, row = self.n, _Row()
        cols: dict[str, Any] = {"zl": row.take(law.n_states), "zt": row.take(n_term)}
        for dv in self._devs:
            dv.qfrc = row.take(dv.model.nv)
        self._sites = []  # (device, site id, axes, DOF columns, force columns)
        for d, _dev, _name, port, sl in self._port_items():
            if port.kind == "site":
                dv = self._devs[d]
                sid = mujoco.mj_name2id(dv.model, mujoco.mjtObj.mjOBJ_SITE, port.targets[0])
                self._sites.append((dv, sid, port.axes, sl, row.take(3)))
        cols["u"], cols["f"] = row.take(n), row.take(n)
        delayed = [g for g in range(len(law.lags)) if law.lags[g] > 0]
        cols["ring"] = [row.take(n) for _ in delayed]
        self._R = row.size
        for dv in self._devs:
            dv.qpos, dv.qvel = row.take(dv.model.nq), row.take(dv.model.nv)
        for dv, sid, _axes, _sl, fcol in self._sites:
            dv.sites.append((sid, row.take(3), row.take(3), fcol))
        cols["in"], cols["one"] = row.take(n), row.take(1)
        cols["dl"] = [row.take(n) for _ in delayed]
        cols["width"] = row.size
        self._delays = tuple(
            (int(law.lags[g]), dl, rg) for g, dl, rg in zip(delayed, cols["dl"], cols["ring"], strict=True)
        )
        self._cols = cols
        self._jac = {sid: np.zeros((3, dv.model.nv)) for dv, sid, *_ in self._sites}
        self._tmp = {dv.name: np.zeros(dv.model.nv) for dv in self._devs}
        self._vtmp = np.zeros(3)
        return cols

    def _make_selections(self, cols: dict[str, Any]) -> None:
        """``x = X w`` and ``V = V w`` on a row ``w`` (``X`` carries the operating point on ``one``),
        the DOF labels, and the same maps as column gathers for the checks."""
        n, width, one = self.n, cols["width"], cols["one"].start
        X, V = np.zeros((n, width)), np.zeros((n, width))
        labels: list[str] = []
        self._joint_dofs: list[tuple[_Dev, int, int]] = []  # (device, port DOF, model DOF)
        for d, _dev, name, port, sl in self._port_items():
            parts = [AXES[a] for a in port.axes] if port.kind == "site" else list(port.targets)
            labels += [name] if len(parts) == 1 else [f"{name}.{q}" for q in parts]
            if port.kind != "joint":
                continue
            dv = self._devs[d]
            for r, j in enumerate(port.targets):
                jid = mujoco.mj_name2id(dv.model, mujoco.mjtObj.mjOBJ_JOINT, j)
                qa, da = int(dv.model.jnt_qposadr[jid]), int(dv.model.jnt_dofadr[jid])
                X[sl.start + r, dv.qpos.start + qa] = 1.0
                X[sl.start + r, one] = -dv.qpos_op[qa]
                V[sl.start + r, dv.qvel.start + da] = 1.0
                self._joint_dofs.append((dv, sl.start + r, da))
        for dv, sid, axes, sl, _ in self._sites:
            pos, vel = next((p, v) for s, p, v, _ in dv.sites if s == sid)
            for r, a in enumerate(axes):
                X[sl.start + r, pos.start + a] = 1.0
                X[sl.start + r, one] = -dv.data.site_xpos[sid, a]
                V[sl.start + r, vel.start + a] = 1.0
        self.labels = tuple(labels)
        self._X, self._V = X, V
        self._xcol, self._vcol = np.argmax(X[:, :one] != 0, axis=1), np.argmax(V != 0, axis=1)
        self._xoff = X[:, one].copy()

    def _fused_map(self, law: DiscreteLaw, disc: list, d_exp: np.ndarray, cols: dict[str, Any]) -> np.ndarray:
        """The ``R x width`` matrix of one step (terminations, law, ``J^T`` of joint ports)."""
        n, width, X, V = self.n, cols["width"], self._X, self._V

        def sel(c: slice) -> np.ndarray:
            s = np.zeros((c.stop - c.start, width))
            s[np.arange(c.stop - c.start), np.arange(c.start, c.stop)] = 1.0
            return s

        # terminations: zeta_k = a zeta_{k-1} + b V_k (the row holds zeta_{k-1}); the known force
        nst = cols["zt"].stop - cols["zt"].start
        zeta = _block([dd.a for dd in disc]) @ sel(cols["zt"]) + _stack_b(disc) @ V
        ct, k0 = _stack_c(disc), _block([dd.k0 for dd in disc])
        f_held = sel(cols["in"]) - ((ct @ zeta if nst else 0.0) + k0 @ X + d_exp @ V)
        u_in = np.vstack([X, V, f_held - self._damp @ V])  # the law sees d V_k where MuJoCo has d V_k+1
        zl = sel(cols["zl"])
        u = sum((sel(c) for c in cols["dl"]), np.zeros((n, width)))
        rings = []
        for g in range(len(law.lags)):
            y = (law.c[g] @ zl if law.n_states else 0.0) + law.d[g] @ u_in
            if law.lags[g] == 0:
                u = u + y
            else:
                rings.append(y)
        push = u + f_held
        G = np.zeros((self._R, width))
        if law.n_states:
            G[cols["zl"]] = law.ad @ zl + law.bd @ u_in
        if nst:
            G[cols["zt"]] = zeta
        for dv, g, da in self._joint_dofs:
            G[dv.qfrc.start + da] += push[g]
        for _dv, _sid, axes, sl, fcol in self._sites:
            for r, a in enumerate(axes):
                G[fcol.start + a] = push[sl.start + r]
        G[cols["u"]], G[cols["f"]] = u, f_held
        for c, y in zip(cols["ring"], rings, strict=True):
            G[c] = y
        return np.ascontiguousarray(G)

    # ------------------------------------------------------------------ the per-step path
    def _gather(self, row: np.ndarray) -> None:
        """Copy every device's state (after ``mj_step1`` / ``mj_forward``) into ``row``."""
        for dv in self._devs:
            row[dv.qpos] = dv.data.qpos
            row[dv.qvel] = dv.data.qvel
            for sid, pos, vel, _ in dv.sites:
                jac = self._jac[sid]
                mujoco.mj_jacSite(dv.model, dv.data, jac, None, sid)
                row[pos] = dv.data.site_xpos[sid]
                np.dot(jac, dv.data.qvel, out=self._vtmp)
                row[vel] = self._vtmp

    def device_data(self, name: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The simulated model and data of device ``name`` (for an operator that reads contacts)."""
        for dv in self._devs:
            if dv.name == name:
                return dv.model, dv.data
        raise KeyError(name)

    def advance(self, start: int, stop: int, operator: Operator | None = None) -> int:
        """Run steps ``start .. stop - 1`` (the per-step path; allocates nothing).

        With an ``operator``, step ``k`` first calls ``operator.step(t_k, x_k, v_k, out)`` with the
        port positions and velocities at ``t_k`` (preallocated arrays) and uses ``out`` (prefilled
        with the scenario's input) as the exogenous force ``F*_k`` of every port.

        Returns the number of steps completed (``stop`` unless interrupted by Ctrl-C).
        """
        if operator is not None:
            return self._advance_operated(start, stop, operator)
        W, R, gdot = self._W, self._R, self._G.dot  # the bound method skips numpy's dispatch
        delays = self._delays
        plain = [
            (dv.model, dv.data, dv.data.qfrc_applied, dv.data.qpos, dv.data.qvel, dv.qfrc, dv.qpos, dv.qvel)
            for dv in self._devs
            if not dv.sites
        ]
        with_sites = [dv for dv in self._devs if dv.sites]
        step = mujoco.mj_step
        k = start
        try:
            if len(plain) == 1 and not with_sites and not delays:  # the common case, unrolled
                ((m, d, qfrc, qpos, qvel, cf, cq, cv),) = plain
                row = W[start]
                for k in range(start, stop):
                    nxt = W[k + 1]
                    gdot(row, out=nxt[:R])
                    qfrc[:] = nxt[cf]
                    step(m, d)
                    nxt[cq] = qpos
                    nxt[cv] = qvel
                    row = nxt
                return stop
            for k in range(start, stop):
                row = W[k]
                for lag, dcols, rcols in delays:
                    if k >= lag - 1:
                        row[dcols] = W[k - lag + 1, rcols]
                nxt = W[k + 1]
                gdot(row, out=nxt[:R])
                for m, d, qfrc, qpos, qvel, cf, cq, cv in plain:
                    qfrc[:] = nxt[cf]
                    step(m, d)
                    nxt[cq] = qpos
                    nxt[cv] = qvel
                for dv in with_sites:
                    self._site_step(dv, nxt)
            return stop
        except KeyboardInterrupt:
            return k

    def _advance_operated(self, start: int, stop: int, operator: Operator) -> int:
        """:meth:`advance` with an operator writing ``F*_k`` into the row before each step."""
        W, R, gdot, dt = self._W, self._R, self._G.dot, self.dt
        xcol, vcol, xoff = self._xcol, self._vcol, self._xoff
        ox, ov, of = self._op_x, self._op_v, self._op_f
        cin = self._cols["in"]
        add = np.add
        plain = [
            (dv.model, dv.data, dv.data.qfrc_applied, dv.data.qpos, dv.data.qvel, dv.qfrc, dv.qpos, dv.qvel)
            for dv in self._devs
            if not dv.sites
        ]
        with_sites = [dv for dv in self._devs if dv.sites]
        step = mujoco.mj_step
        k = start
        try:
            for k in range(start, stop):
                row = W[k]
                for lag, dcols, rcols in self._delays:
                    if k >= lag - 1:
                        row[dcols] = W[k - lag + 1, rcols]
                row.take(xcol, out=ox)
                add(ox, xoff, out=ox)
                row.take(vcol, out=ov)
                of[:] = row[cin]
                operator.step(k * dt, ox, ov, of)
                row[cin] = of
                nxt = W[k + 1]
                gdot(row, out=nxt[:R])
                for m, d, qfrc, qpos, qvel, cf, cq, cv in plain:
                    qfrc[:] = nxt[cf]
                    step(m, d)
                    nxt[cq] = qpos
                    nxt[cv] = qvel
                for dv in with_sites:
                    self._site_step(dv, nxt)
            return stop
        except KeyboardInterrupt:
            return k

    def _site_step(self, dv: _Dev, nxt: np.ndarray) -> None:
        m, d = dv.model, dv.data
        tmp = self._tmp[dv.name]
        d.qfrc_applied[:] = nxt[dv.qfrc]
        for sid, _pos, _vel, fcol in dv.sites:
            np.dot(self._jac[sid].T, nxt[fcol], out=tmp)
            d.qfrc_applied += tmp
        mujoco.mj_step2(m, d)
        mujoco.mj_step1(m, d)
        nxt[dv.qpos] = d.qpos
        nxt[dv.qvel] = d.qvel
        for sid, pos, vel, _ in dv.sites:
            jac = self._jac[sid]
            mujoco.mj_jacSite(m, d, jac, None, sid)
            nxt[pos] = d.site_xpos[sid]
            np.dot(jac, d.qvel, out=self._vtmp)
            nxt[vel] = self._vtmp

    # ------------------------------------------------------------------ checks and results
    def _warning_counts(self) -> list[list[int]]:
        out = []
        for dv in self._devs:
            w = dv.data.warning  # index it: iterating the bound list is ~20x slower
            out.append([int(w[i].number) for i in range(len(w))])
        return out

    def _warnings(self) -> list[str]:
        """MuJoCo warnings raised since the start, one line each."""
        out = []
        for dv, now, before in zip(self._devs, self._warning_counts(), self._warn0, strict=True):
            for i, (a, b) in enumerate(zip(now, before, strict=True)):
                if a > b:
                    out.append(f"{dv.name}: MuJoCo warning {mujoco.mjtWarning(i).name} ({a - b}x)")
        return out

    def run(
        self, progress: Callable[[int, int], None] | None = None, operator: Operator | None = None
    ) -> SimResult:
        """Simulate the whole scenario (or until divergence or Ctrl-C).

        Parameters
        ----------
        progress
            Called as ``progress(steps_done, n_steps)`` after every :data:`CHECK_EVERY` steps.
        operator
            Turns the port state into the exogenous forces every step (see :meth:`advance`);
            ``operator.reset()`` is called first. The recorded history holds the forces it wrote.
        """
        if operator is not None:
            operator.reset()
        N, n, P = self.n_steps, self.n, len(self.system.port_sizes)
        x = np.zeros((N + 1, n))
        v = np.zeros((N + 1, n))
        f = np.zeros((N, n))
        e = np.zeros((N + 1, P))
        W, xcol, vcol, xoff = self._W, self._xcol, self._vcol, self._xoff
        x[0], v[0] = W[0, xcol] + xoff, W[0, vcol]
        done, status, message, stop_time = 0, "completed", None, None
        start = time.perf_counter()
        try:
            while done < N:
                stop = min(done + CHECK_EVERY, N)
                reached = self.advance(done, stop, operator)
                rows = W[done + 1 : reached + 1]
                x[done + 1 : reached + 1] = rows[:, xcol] + xoff
                v[done + 1 : reached + 1] = rows[:, vcol]
                held = rows[:, self._cols["f"]]
                f[done:reached] = measured_force(held, v[done : reached + 1], self._mass, self.dt, self._damp)
                work = step_work(f[done:reached], x[done : reached + 1], self._ports)
                e[done + 1 : reached + 1] = accumulate(work, e[done])
                bad = self._first_bad(rows, x[done + 1 : reached + 1], e[done + 1 : reached + 1], done)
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
        except KeyboardInterrupt:
            status, stop_time = "interrupted", done * self.dt
            message = f"interrupted at t = {stop_time:.6g} s"
        wall = time.perf_counter() - start
        K = done
        return SimResult(
            scenario=self.system.scenario.name,
            dt=self.dt,
            port_names=self.system.port_names,
            port_sizes=self.system.port_sizes,
            labels=self.labels,
            time=np.arange(K + 1) * self.dt,
            position=x[: K + 1].copy(),
            velocity=v[: K + 1].copy(),
            force=f[:K].copy(),
            control=W[1 : K + 1, self._cols["u"]].copy(),
            energy=e[: K + 1].copy(),
            total_energy=e[: K + 1].sum(axis=1),
            qpos=tuple(W[: K + 1, dv.qpos].copy() for dv in self._devs),
            models=tuple(dv.model for dv in self._devs),
            device_names=tuple(dv.name for dv in self._devs),
            n_steps=N,
            status=status,
            message=message,
            stop_time=stop_time,
            wall_time=wall,
            notes=tuple(self.notes),
        )

    def _reset_row(self, base: int, reached: int) -> int:
        """Where a MuJoCo warning struck: the last state before MuJoCo reset a device (a jump to
        ``qpos0`` at rest, exactly), or ``reached`` when no device was reset (the states stay valid)."""
        rows = self._W[base : reached + 1]
        for dv in self._devs:
            rest = np.all(rows[:, dv.qvel] == 0.0, axis=1) & np.all(
                rows[:, dv.qpos] == dv.model.qpos0, axis=1
            )
            jump = rest[1:] & ~rest[:-1]
            if jump.any():
                return base + int(np.argmax(jump))
        return reached

    def _first_bad(self, rows: np.ndarray, x: np.ndarray, e: np.ndarray, base: int) -> tuple[int, str] | None:
        """The first offending state index in the chunk after ``base`` (and why), or ``None``."""
        found: list[tuple[int, str]] = []
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            j = int(np.argmin(finite))
            found.append((base + j, "non-finite state"))  # keep up to the last finite sample
        big_x = np.abs(x) > self._max_x
        if big_x.any():
            j, c = np.argwhere(big_x)[0]
            found.append((base + 1 + int(j), f"|x| of {self.labels[c]} beyond {self._max_x:g}"))
        big_e = (np.abs(e) > self._max_e).any(axis=1) | (np.abs(e.sum(axis=1)) > self._max_e)
        if big_e.any():
            found.append((base + 1 + int(np.argmax(big_e)), f"|energy| beyond {self._max_e:g} J"))
        warn = self._warnings()
        if warn:
            found.append((self._reset_row(base, base + rows.shape[0]), "; ".join(warn)))
        return min(found) if found else None


class Operator(Protocol):
    """A scripted operator: every step it turns the port state into the exogenous forces ``F*``."""

    def reset(self) -> None:
        """Return to the initial state (called at the start of :meth:`Simulation.run`)."""

    def step(self, t: float, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """Write ``F*`` of every port DOF at time ``t`` into ``out`` (prefilled with the scenario's
        input) from the port positions ``x`` and velocities ``v``; must not keep the arrays."""


def _block(mats: list[np.ndarray]) -> np.ndarray:
    """Block-diagonal matrix of square or rectangular blocks (empty blocks allowed)."""
    rows = sum(m.shape[0] for m in mats)
    cols = sum(m.shape[1] for m in mats)
    out = np.zeros((rows, cols))
    r = c = 0
    for m in mats:
        out[r : r + m.shape[0], c : c + m.shape[1]] = m
        r, c = r + m.shape[0], c + m.shape[1]
    return out


def _stack_b(disc: list) -> np.ndarray:
    return _block([dd.b.reshape(dd.a.shape[0], dd.dof) for dd in disc])


def _stack_c(disc: list) -> np.ndarray:
    return _block([dd.c.reshape(dd.dof, dd.a.shape[0]) for dd in disc])


def simulate(system: System, progress: Callable[[int, int], None] | None = None) -> SimResult:
    """Build and run the closed loop of ``system`` (see :class:`Simulation`)."""
    return Simulation(system).run(progress)
