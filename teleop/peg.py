"""Paper 002's two-handed planar peg-in-hole task (Sec. 3, Fig. 2): operators, metrics, gate, comparison.

A scenario with a ``[task]`` table (``assets/scenarios/peg-in-hole.toml``) is run by ``teleop run``
with the scripted operator of :mod:`teleop.operators` writing the hands' forces every step:

``[task]`` keys
    ``mode`` (``"two-handed"`` or ``"single"``, default ``"two-handed"``) and any field of
    :class:`teleop.operators.Procedure` (e.g. ``crosstalk``, ``insert_speed``).

Metrics of a run (:meth:`PegTask.metrics`)
    ``success`` (the tip reached the bottom, ``depth - tolerance`` below the mouth), ``time_to_bottom``
    (from ``t = 0``), ``insertion_time`` (from the first contact to the bottom), ``peak_contact_force``
    (N, ``|(F_y, F_z)|`` of the contacts' generalized force on the slave's y and z joints),
    ``contact_force_p99`` (its 99th percentile over the steps in contact: the peak is a one-step
    impulse at an impact or a wedging), ``peak_contact_moment`` (N m, on its phi joint, about the
    wrist), ``jams`` (events in every phase, defined in :mod:`teleop.operators`) and
    ``jams_by_phase`` (the events by the phase they started in), ``energy`` (J, per port, at the end).

Gate in contact (:func:`contact_gate`)
    The scenario's gate (:func:`teleop.gate.evaluate_gate`) sees the slave in free space, linearized at
    home. The contact version re-linearizes the slave at the contact configuration of the procedure
    (tilted by ``tilt``, the tip on the mouth) and closes its port by the contact as a spring-damper at
    the contact point: ``T(s) = (b + k/s) J^T J`` with ``J = d(p_y, p_z)/d(phi, y, z)`` there. ``k`` is
    *measured* on the scenario's own MuJoCo model (:func:`contact_stiffness`: the peg pressed into the
    edge at that pose with two forces, ``k = dF / d(penetration)``), ``b`` follows from the contact's
    reference dynamics (``b / k = 2 d_max tau zeta^2 / d``, MuJoCo's ``solref = (tau, zeta)`` and the
    impedance ``d`` of ``solimp`` at that penetration). The exact verdict is for every passive
    termination, so it holds in contact too; what the contact changes is the sampled loop at the
    scenario's ``dt``, which is checked with that spring.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from teleop.errors import UserError
from teleop.gate import GateReport, evaluate_gate
from teleop.operators import MODES, PHASES, HandImpedance, PegGeometry, PegOperator, Procedure
from teleop.scenario import Scenario, load_scenario, validate
from teleop.sim import SimResult, Simulation, StepPlan
from teleop.system import System, build_system

__all__ = [
    "StickSlip",
    "contact_stiffness",
    "PegTask",
    "task_procedure",
    "hand_impedance",
    "PEG_HALF_WIDTH",
    "EDGE_CENTRE",
    "EDGE_RADIUS",
    "contact_configuration",
    "contact_scenario",
    "contact_gate",
    "format_metrics",
    "run_peg",
    "run_task",
]

PEG_HALF_WIDTH = 0.01
"""Half width of the peg (m)."""

EDGE_CENTRE = (-0.0118, -0.0015)
"""World ``(y, z)`` of the axis of the hole's rounded left edge (m)."""

EDGE_RADIUS = 0.0015
"""Its radius (m)."""

_MASTER_PORTS = (("m1", 0), ("m2", 0), ("m2", 1))  # phi, y, z
_SLAVE_PORT = "slave"
_SLAVE_JOINTS = ("slave_phi", "slave_y", "slave_z")


class StickSlip:
    """The slave's contact friction by slip: MuJoCo's friction reference while every contact sticks,
    another while one slides (the model's ``contact:stick`` numeric, ``assets/peg_slave/README.md``).

    MuJoCo's friction follows a reference ``a_t = -b v_t`` (``b = 2 / (d_max tau_f)``, ``solreffriction
    = (tau_f, zeta)``). A soft reference (the pairs' own, ``tau_f = 1.2 s``) keeps a sliding press in
    contact, but lets a stuck contact creep: its slip decays only at ``b``, so a wedge under a
    sustained push slides on at ~60 um/s. A stiff one (``0.02 s``) holds a wedge, but a sliding contact
    then turns ``b v_t`` into normal force and hops (the convex model's coupling). So the pairs take
    the stiff reference ``(tau_s, zeta_s)`` while the slip speed ``|v_t|`` of every contact (MuJoCo's
    ``efc_vel`` of its tangential rows, of the previous step) is below ``v_s``, and their own otherwise
    (and without contact). ``contact:stick`` holds ``tau_s zeta_s v_s``.

    Parameters
    ----------
    model, data
        The slave's simulated model (its pairs' ``solreffriction`` are switched in place) and data.

    Raises
    ------
    UserError
        The model has no ``contact:stick`` numeric, or its pairs are not elliptic with ``condim = 3``.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "contact:stick")
        if i < 0 or int(model.numeric_size[i]) != 3:
            raise UserError("task: the slave model needs a numeric contact:stick = tau zeta speed")
        if model.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC or np.any(model.pair_dim != 3):
            raise UserError("task: contact:stick needs elliptic cones and condim 3 pairs")
        adr = int(model.numeric_adr[i])
        vals = np.array(model.numeric_data[adr : adr + 3], dtype=float)
        self._model, self._data = model, data
        self._slide = np.array(model.pair_solreffriction, dtype=float)
        self._stick = np.tile(vals[:2], (model.npair, 1))
        self.speed = float(vals[2])
        self._elliptic = int(mujoco.mjtConstraint.mjCNSTR_CONTACT_ELLIPTIC)
        self._state = np.zeros(1, dtype=bool)  # True: the stiff reference is in force

    def reset(self) -> None:
        """The pairs' own reference (no contact)."""
        self._model.pair_solreffriction[:] = self._slide
        self._state[0] = False

    @property
    def sticking(self) -> bool:
        """Whether the stiff reference is in force."""
        return bool(self._state[0])

    def update(self) -> None:
        """Choose the reference for the next step (allocates nothing)."""
        d = self._data
        stuck = d.ncon > 0
        if not stuck and not self._state[0]:  # no contact, the pairs' own reference in force: nothing to do
            return
        typ, vel, n, r = d.efc_type, d.efc_vel, d.nefc, 0
        while stuck and r < n:
            if typ[r] == self._elliptic:  # normal, then the two tangential rows
                stuck = math.hypot(vel[r + 1], vel[r + 2]) < self.speed
                r += 3
            else:
                r += 1
        if stuck != self._state[0]:
            self._model.pair_solreffriction[:] = self._stick if stuck else self._slide
            self._state[0] = stuck


def task_procedure(scn: Scenario) -> tuple[str, Procedure]:
    """The mode and the procedure of the scenario's ``[task]`` table."""
    task = dict(scn.task)
    mode = task.pop("mode", "two-handed")
    if mode not in MODES:
        raise UserError(f"task.mode: must be one of {', '.join(MODES)} (got {mode!r})")
    names = {f.name for f in fields(Procedure)}
    for key, val in task.items():
        if key not in names:
            raise UserError(f"task.{key}: unknown key (expected mode or one of {', '.join(sorted(names))})")
        if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val):
            raise UserError(f"task.{key}: must be a number")
    return mode, Procedure(**{k: float(v) for k, v in task.items()})


def _port_offsets(system: System) -> dict[str, int]:
    off = np.concatenate([[0], np.cumsum(system.port_sizes)]).astype(int)
    return {name: int(off[i]) for i, name in enumerate(system.port_names)}


def hand_impedance(system: System) -> HandImpedance:
    """The hands' ``k`` and ``b`` on the master DOFs (phi, y, z), from the scenario's ``msd`` terminations.

    For ``T(s) = m s + b + k/s``: ``T(j) = b + j (m - k)`` and ``T(2j) = b + j (2 m - k/2)``, so
    ``k = (Im T(2j) - 2 Im T(j)) / 1.5`` and ``b = Re T(j)``.
    """
    k, b = np.zeros(3), np.zeros(3)
    for i, (port, r) in enumerate(_MASTER_PORTS):
        term = system.scenario.ports[port].termination
        t1, t2 = term.freqresp(np.array([1.0, 2.0]))[:, r]
        if term.kind != "msd" or np.any(np.delete(t1, r)) or np.any(np.delete(t2, r)):
            raise UserError(f"ports.{port}.termination: the peg task needs a diagonal msd hand")
        k[i] = (t2[r].imag - 2.0 * t1[r].imag) / 1.5
        b[i] = t1[r].real
    return HandImpedance(k=k, b=b)


@dataclass(eq=False)
class PegTask:
    """The scripted operator attached to a simulation, and the metrics of its run."""

    system: System
    operator: PegOperator
    mode: str
    procedure: Procedure

    @classmethod
    def attach(cls, system: System, sim: Simulation, procedure: Procedure | None = None) -> PegTask:
        """Build the operator of ``system``'s ``[task]`` for ``sim`` (ports ``m1``, ``m2``, ``slave``);
        ``procedure`` replaces the ``[task]`` table's when given (the mode stays the table's)."""
        for name in ("m1", "m2", _SLAVE_PORT):
            if name not in system.port_names:
                raise UserError(f"task: the peg task needs the ports m1, m2 and slave (missing {name})")
        mode, proc = task_procedure(system.scenario)
        proc = procedure or proc
        off = _port_offsets(system)
        master = (off["m1"], off["m2"], off["m2"] + 1)
        slave = (off[_SLAVE_PORT], off[_SLAVE_PORT] + 1, off[_SLAVE_PORT] + 2)
        dev = next(d for d in system.devices if _SLAVE_PORT in d.port_names)
        model, data = sim.device_data(dev.spec.name)
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in _SLAVE_JOINTS]
        dofs = (int(model.jnt_dofadr[ids[0]]), int(model.jnt_dofadr[ids[1]]), int(model.jnt_dofadr[ids[2]]))
        q = np.asarray(dev.qpos, dtype=float)
        home = (
            float(q[model.jnt_qposadr[ids[0]]]),
            float(q[model.jnt_qposadr[ids[1]]]),
            float(q[model.jnt_qposadr[ids[2]]]),
        )
        friction = (
            StickSlip(model, data)
            if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "contact:stick") >= 0
            else None
        )
        op = PegOperator(
            mode,
            proc,
            hand_impedance(system),
            master,
            slave,
            data,
            dofs,
            sim.dt,
            sim.n_steps,
            home,
            friction=friction,
        )
        return cls(system, op, mode, proc)

    def metrics(self, result: SimResult) -> dict[str, Any]:
        """The task's metrics of ``result`` (see the module docstring)."""
        op, p = self.operator, self.procedure
        K = result.steps
        s = _port_offsets(self.system)[_SLAVE_PORT]
        h = op.home
        phi, y, z = (h[i] + result.position[: K + 1, s + i] for i in range(3))
        _, tip_z = op.geometry.tip(phi, y, z)
        bottom = tip_z <= -(p.depth - p.tolerance)
        success = bool(bottom.any())
        t = result.time[: K + 1]
        t_bottom = float(t[int(np.argmax(bottom))]) if success else None
        phases = op.phase_log[:K]
        touched = np.flatnonzero(phases >= 2)
        t_contact = float(t[touched[0]]) if touched.size else None
        c = op.contact_log[:K]
        fmag = np.hypot(c[:, 1], c[:, 2])
        return {
            "mode": self.mode,
            "success": success,
            "time_to_bottom": t_bottom,
            "first_contact": t_contact,
            "insertion_time": t_bottom - t_contact if success and t_contact is not None else None,
            "final_depth": float(-tip_z[-1]),
            "peak_contact_force": float(fmag.max(initial=0.0)),
            "contact_force_p99": float(np.percentile(fmag[fmag > 0], 99)) if np.any(fmag > 0) else 0.0,
            "peak_contact_moment": float(np.abs(c[:, 0]).max(initial=0.0)),
            "jams": int(op.jam_log[:K].sum()),
            "jams_by_phase": {name: int(op.jams_by_phase[i]) for i, name in enumerate(PHASES)},
            "energy": {n: float(result.energy[-1, i]) for i, n in enumerate(result.port_names)},
        }


def format_metrics(m: dict[str, Any]) -> str:
    """The metrics as lines for the run summary."""

    def g(x: Any, unit: str) -> str:
        return "-" if x is None else f"{x:.4g} {unit}"

    energy = ", ".join(f"{k} {v:.4g} J" for k, v in m["energy"].items())
    return "\n".join(
        [
            f"task      peg-in-hole ({m['mode']}): {'success' if m['success'] else 'FAILED'}, "
            f"bottom at {g(m['time_to_bottom'], 's')}, "
            f"insertion {g(m['insertion_time'], 's')} after contact, "
            f"depth {m['final_depth'] * 1e3:.2f} mm",
            f"contact   peak force {m['peak_contact_force']:.4g} N "
            f"(99th percentile in contact {m['contact_force_p99']:.4g} N), "
            f"peak moment {m['peak_contact_moment']:.4g} N m, "
            f"jams {m['jams']}"
            + (
                " (" + ", ".join(f"{n} {c}" for n, c in m["jams_by_phase"].items() if c) + ")"
                if m["jams"]
                else ""
            ),
            f"energy    {energy}",
        ]
    )


def contact_configuration(
    proc: Procedure, geometry: PegGeometry | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where step 1 ends: the peg tilted by ``tilt`` (tip at ``tip_y``) lowered until its -y face
    touches the rounded left edge of the hole (a circle of radius :data:`EDGE_RADIUS` about
    :data:`EDGE_CENTRE`, ``assets/peg_slave/peg_in_hole.xml``).

    With the lower -y corner ``P`` and the face's outward normal ``n = (-cos phi, -sin phi)``, the
    face touches the edge when ``(c - P) . n = r``, which fixes ``P_z``.

    Returns
    -------
    q, point, normal
        Slave joint coordinates ``(phi, y, z)``, the contact point (world ``y, z``) and the normal
        on the peg (pointing out of the peg).
    """
    g = geometry or PegGeometry()
    phi = proc.tilt
    cy, cz = EDGE_CENTRE
    c, s = math.cos(phi), math.sin(phi)
    py = proc.tip_y - PEG_HALF_WIDTH * c
    if s <= 0.0:
        raise UserError("task.tilt: the approach needs a positive tilt")
    pz = cz + (EDGE_RADIUS + (cy - py) * c) / s  # (c - P) . n = r
    tip_z = pz + PEG_HALF_WIDTH * s
    y = g.joint_y(proc.tip_y, phi)
    z = tip_z - (g.wrist_height + y * g.sin_a - g.length * c)
    normal = np.array([-c, -s])
    point = np.array([cy, cz]) - EDGE_RADIUS * normal
    return np.array([phi, y, z]), point, normal


def _point_jacobian(q: np.ndarray, point: np.ndarray, g: PegGeometry) -> np.ndarray:
    """``d(p_y, p_z) / d(phi, y, z)`` of a point ``p`` fixed on the peg (world ``y, z`` at ``q``)."""
    wy = q[1] * g.cos_a
    wz = g.wrist_height + q[2] + q[1] * g.sin_a
    return np.array([[-(point[1] - wz), g.cos_a, 0.0], [point[0] - wy, g.sin_a, 1.0]])


@functools.cache
def _measured_contact(model_path: str, tilt: float, tip_y: float) -> tuple[float, float]:
    model = mujoco.MjModel.from_xml_path(model_path)
    model.opt.gravity[:] = 0.0  # the contact alone (the loop compensates the slave's gravity)
    g = PegGeometry()
    q, point, normal = contact_configuration(Procedure(tilt=tilt, tip_y=tip_y), g)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "peg")
    adr = [
        int(model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]) for j in _SLAVE_JOINTS
    ]
    jac = np.zeros((3, model.nv))
    f6 = np.zeros(6)
    pushes = (1.0, 3.0)  # N along -normal, into the edge
    normal_force, depth, imp = [], [], 0.0
    tau = zeta = dmax = 0.0
    for push in pushes:
        data = mujoco.MjData(model)
        data.qpos[adr] = q
        mujoco.mj_forward(model, data)
        for _ in range(1500):  # 1.5 s against 20 N m s/rad, N s/m of damping: at rest
            mujoco.mj_jac(model, data, jac, None, np.array([0.0, point[0], point[1]]), body)
            data.qfrc_applied[:] = jac.T @ np.array([0.0, -push * normal[0], -push * normal[1]])
            data.qfrc_applied -= 20.0 * data.qvel
            mujoco.mj_step(model, data)
        fn, dmin = 0.0, 0.0
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, f6)
            fn += f6[0]
            dmin = min(dmin, float(data.contact[i].dist))
        if data.ncon == 0 or dmin >= 0.0:
            raise UserError("task: the peg does not touch the edge at the contact configuration")
        con = data.contact[0]
        tau, zeta, dmax = float(con.solref[0]), float(con.solref[1]), float(con.solimp[1])
        normal_force.append(fn)
        depth.append(-dmin)
        imp = float(data.efc_KBIP[0, 2]) if data.nefc else 0.0
    k = (normal_force[1] - normal_force[0]) / (depth[1] - depth[0])
    return k, k * 2.0 * dmax * tau * zeta**2 / (imp or dmax)


def contact_stiffness(scn: Scenario) -> tuple[float, float]:
    """Stiffness (N/m) and damping (N s/m) of the MuJoCo contact at the edge, at the contact configuration.

    The scenario's slave model is pressed into the hole's left edge along the contact normal
    (:func:`contact_configuration`) with 1 N and 3 N at the contact point (1.5 s against 20 N s/m of
    joint damping: at rest); ``k`` is the difference of the summed normal contact forces over the
    difference of the penetrations (static: MuJoCo's soft contact at rest is a spring). ``b`` is
    ``k`` times the ratio of MuJoCo's reference damping to stiffness, ``2 d_max tau zeta^2 / d``
    (``solref = (tau, zeta)``, ``d`` the impedance at that penetration, from ``efc_KBIP``).
    Cached per model and pose.
    """
    _, proc = task_procedure(scn)
    dev = next(d for d in scn.devices if _SLAVE_PORT in d.ports)
    return _measured_contact(str(dev.model_path), proc.tilt, proc.tip_y)


def contact_scenario(scn: Scenario, stiffness: float | None = None, damping: float | None = None) -> Scenario:
    """``scn`` with the slave at the contact configuration and its port closed by the environment
    estimate ``(damping + stiffness/s) J^T J``, ``J`` the contact point's Jacobian (module docstring);
    ``None``: the measured values of :func:`contact_stiffness`."""
    _, proc = task_procedure(scn)
    if stiffness is None or damping is None:
        k, b = contact_stiffness(scn)
        stiffness = k if stiffness is None else stiffness
        damping = b if damping is None else damping
    g = PegGeometry()
    q, point, _ = contact_configuration(proc, g)
    J = _point_jacobian(q, point, g)
    JtJ = (J.T @ J).tolist()
    dev = next(i for i, d in enumerate(scn.devices) if _SLAVE_PORT in d.ports)
    raw = copy.deepcopy(scn.raw)
    raw["devices"][dev]["qpos"] = [float(q[2]), float(q[1]), float(q[0])]  # model order z, y, phi
    raw["ports"][_SLAVE_PORT]["termination"] = {
        "type": "spring_wall",
        "k": [[stiffness * v for v in row] for row in JtJ],
        "b": [[damping * v for v in row] for row in JtJ],
    }
    return validate(raw, path=scn.path)


def contact_gate(scn: Scenario, stiffness: float | None = None, damping: float | None = None) -> GateReport:
    """The gate (:func:`teleop.gate.evaluate_gate`) of :func:`contact_scenario`."""
    return evaluate_gate(build_system(contact_scenario(scn, stiffness, damping)))


def run_peg(
    scenario: str = "peg-in-hole",
    overrides: Sequence[str] = (),
    procedure: Procedure | None = None,
    until_done: bool = False,
) -> tuple[SimResult, dict[str, Any]]:
    """Build, simulate and measure one peg-in-hole run (no gate; see :func:`contact_gate`).

    ``procedure`` replaces the one of the scenario's ``[task]`` table when given; ``until_done`` ends
    the run once the peg has rested at the bottom for 0.5 s
    (:meth:`teleop.operators.PegOperator.finished`).
    """
    result, task = run_task(
        build_system(load_scenario(scenario, overrides)), procedure=procedure, until_done=until_done
    )
    return result, task.metrics(result)


def run_task(
    source: System | StepPlan,
    progress: Callable[[int, int], None] | None = None,
    procedure: Procedure | None = None,
    until_done: bool = False,
) -> tuple[SimResult, PegTask]:
    """Simulate a system (or its compiled step plan) with the scripted operator of its ``[task]``
    attached (no gate).

    ``progress`` is passed to :meth:`teleop.sim.Simulation.run`; ``procedure`` replaces the ``[task]``
    table's (see :meth:`PegTask.attach`); ``until_done`` ends the run once the task is done
    (:meth:`teleop.operators.PegOperator.finished`). Returns the run and the task (for its metrics).
    """
    sim = Simulation(source, stream=False)  # the operator and the task's metrics read every step
    task = PegTask.attach(sim.system, sim, procedure)
    until = task.operator.finished if until_done else None
    return sim.run(progress=progress, operator=task.operator, until=until), task
