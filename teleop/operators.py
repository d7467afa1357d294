"""Scripted operators: a human hand as a passive arm impedance whose set point follows a procedure.

A hand on a master DOF is the scenario's termination ``T(s) = m s + b + k/s`` (an ``msd`` on the
master port) plus the exogenous force ``F* = k x_ref + b v_ref``: the hand force on the master is then
``F = k (x_ref - x) + b (v_ref - v) - m a``, a spring-damper pulling the handle towards the set point
``x_ref(t)`` (the hand's mass stays passive). A DOF on which the hand applies *no* force (the
"zero lateral force and moment" of an insertion) follows the handle: ``F* = k x + b v`` cancels the
spring and the damper, only the hand's mass remains.

:class:`PegOperator` scripts paper 002's three-step planar peg-in-hole procedure (Sec. 3, Fig. 2) on
the 1-DOF + 2-DOF masters (DOFs phi, y, z), reading the slave's contacts from its MuJoCo data:

0. ``pre``: tilt the peg to ``tilt`` (phi) and put its tip over the hole (y), at the start height,
   and wait until the slave is there and at rest (``settle_*``; the bundled scenario starts there);
1. ``approach``: lower z at ``approach_speed`` until the peg touches the fixture (a MuJoCo contact);
2. ``align``: press in z (set point ``press_z`` below the contact height) and in y (``press_y``
   towards the contacted edge, -y: the tilted peg leans over the left edge) while phi is turned
   back to 0 at ``rotate_rate``; done when the hand has turned its set point back to 0, the tip is
   ``inside`` below the mouth and ``|phi|`` is within ``align_tol`` of what the slot's clearance allows
   at that depth (``2 c / depth``: the compliant wrist, pressed sideways, leans in the slot);
3. ``insert``: lower z at ``insert_speed`` (the set point at most ``max_lead`` ahead of the slave)
   with zero force in y and zero moment in phi; ``backoff`` after a jam; ``done`` at the bottom.

Modes. ``two-handed`` (case (i)): master 1's hand does phi, master 2's hand y and z, independently.
``single`` (case (ii)): one hand does all three and its z commands leak into phi (cross-talk). The
cross-talk model (an assumption: paper 002 only states that "the human may cause phi motions when
he/she tries to apply z motions"; no figure is given there or in ``reference/devices.md``): while the
hand commands z motion, its phi set point drifts by ``crosstalk`` rad per metre of commanded z,
``phi_ref = phi_hold + crosstalk (z_ref - z_ref0)``, and a single hand cannot keep phi compliant while
it pushes, so phi stays held at that set point during the insertion. The operator notices a tilt
only when the peg jams; the back-off then re-aligns phi (``phi_hold = 0``) and restarts the drift.
The nominal ``crosstalk = 0.4 rad/m`` is 0.23 degree per 10 mm, about 1 degree over the 40 mm
insertion: the size of the slot's wedging angle (``~ 0.6 mm / depth``) half-way in.

Jam (an event, :class:`JamDetector`, in every phase). A wedge is *sustained* contact without
progress: the contact force on the slave exceeded ``jam_force`` at every step of the last
``jam_window`` seconds, and over that window the tip went less than ``jam_progress`` in the hand's
direction (deeper; out of the hole in ``backoff``) and the peg turned less than ``jam_turn`` towards
the hole's axis. A peg resting on the hole's bottom is not wedged (its force does not count). One
event per such stretch (it ends when the force drops or progress resumes), counted in the phase it
starts in (:attr:`PegOperator.jams_by_phase`). A one-step impulse, however large, cannot make one. In
``insert`` the operator reacts by backing off; in the other phases the event is counted and the hand
goes on.

Set points move at most ``max_rate`` (``max_rate_phi``) per second; after a jam the hand pushes
more gently (the z lead ``max_lead`` is halved, down to ``min_lead``).

The per-step cost is a few scalar operations, the contact force read from ``MjData.qfrc_constraint``
(the generalized force of every contact on the slave joints ``phi, y, z``: only contacts constrain
the slave) and writes into preallocated logs; nothing is allocated per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

import mujoco
import numpy as np

__all__ = [
    "PHASES",
    "MODES",
    "JAM_PHASES",
    "JamDetector",
    "Procedure",
    "HandImpedance",
    "PegGeometry",
    "PegOperator",
]

PHASES: tuple[str, ...] = ("pre", "approach", "align", "insert", "backoff", "done")
"""Phase names, indexed by the codes in :attr:`PegOperator.phase_log`."""

MODES: tuple[str, ...] = ("two-handed", "single")

JAM_PHASES: tuple[str, ...] = PHASES
"""The phases in which :class:`JamDetector` runs: every one (a wedge counts wherever it happens)."""

_PRE, _APPROACH, _ALIGN, _INSERT, _BACKOFF, _DONE = range(6)
_T, _ZC, _Z0, _PH, _PA, _LEAD = range(6)  # slots of the scalar state: phase start, contact z, drift


def _div(a: float, b: float) -> float:
    """``a / b`` as numpy's scalars divide: ``inf`` or NaN (with numpy's warning) where ``b`` is zero."""
    return a / b if b else float(np.float64(a) / b)


def _floats(a: Any) -> Any:
    """A memoryview of a contiguous float64 vector (its items read and written as Python floats), else
    the array itself."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1 and a.flags.c_contiguous:
        return memoryview(a)
    return a


# origin z, held phi, phi at the start of align, z lead


@dataclass(frozen=True)
class Procedure:
    """Parameters of the scripted insertion (SI units; see the module docstring)."""

    tilt: float = 0.05  # rad, approach angle
    tip_y: float = 0.0  # m, tip over the hole during the approach (hole centre 0)
    pre_time: float = 0.5  # s, ramp to the approach pose
    approach_speed: float = 0.012  # m/s
    press_z: float = 0.03  # m, z set point below the contact height during align
    press_y: float = 0.01  # m, y set point towards the contacted edge during align
    rotate_rate: float = 0.02  # rad/s
    align_tol: float = 0.01  # rad
    inside: float = 0.002  # m, tip below the mouth that ends align
    insert_speed: float = 0.015  # m/s
    max_lead: float = 0.04  # m, z set point at most this far ahead of the slave
    min_lead: float = 0.005  # m, the lead is halved after every jam down to this
    crosstalk: float = 0.4  # rad per m of commanded z (mode single only)
    jam_window: float = 0.25  # s
    jam_progress: float = 0.0005  # m
    jam_force: float = 1.0  # N
    jam_turn: float = 0.001  # rad, least turn towards the axis over the window that is progress
    backoff: float = 0.002  # m, z set point above the slave after a jam
    backoff_time: float = 0.4  # s
    depth: float = 0.04  # m, hole depth (the bottom is success)
    tolerance: float = 0.001  # m, how close to the bottom counts as reached
    settle_y: float = 0.0005  # m, tip y within this of tip_y before the approach
    settle_rate: float = 0.01  # rad/s, phi at rest (before the approach and to end align)
    settle_speed: float = 0.002  # m/s, y at rest before the approach
    settle_timeout: float = 3.0  # s, approach anyway after pre_time + this
    max_rate: float = 0.05  # m/s, fastest set-point motion of the hand in y, z
    max_rate_phi: float = 0.5  # rad/s, in phi

    def perturbed(self, rng: np.random.Generator, scale: float = 0.2) -> Procedure:
        """A copy with the operator's choices (angles, speeds, pushes, cross-talk) scaled by
        independent factors ``1 + scale u``, ``u`` uniform in ``[-1, 1]`` (geometry kept)."""
        keep = {
            "tip_y",
            "align_tol",
            "inside",
            "jam_window",
            "jam_progress",
            "jam_force",
            "jam_turn",
            "depth",
            "tolerance",
            "max_rate",
            "settle_y",
            "settle_rate",
            "settle_speed",
            "settle_timeout",
            "max_rate_phi",
        }
        changes = {
            f.name: getattr(self, f.name) * (1.0 + scale * rng.uniform(-1.0, 1.0))
            for f in fields(self)
            if f.name not in keep
        }
        return replace(self, **changes)


class JamDetector:
    """The sustained-contact wedge criterion (module docstring), one step at a time, allocation-free.

    Parameters
    ----------
    window
        ``jam_window`` in steps.
    force, progress, turn
        ``jam_force`` (N), ``jam_progress`` (m), ``jam_turn`` (rad).
    """

    def __init__(self, window: int, force: float, progress: float, turn: float) -> None:
        self.window, self.force, self.progress, self.turn = int(window), float(force), progress, turn
        self._s = np.zeros(2)  # consecutive steps above the force, the event flag (1.0: in a jam)
        self._sm = memoryview(self._s)  # its items as Python floats (numpy's scalars cost ~3x)

    def reset(self) -> None:
        """No history: the next ``window`` steps cannot jam."""
        self._s[:] = 0.0

    def update(self, force: float, depth_gain: float, turn: float) -> bool:
        """One step: ``force`` (N) now, ``depth_gain`` (m) and ``turn`` (rad, towards the axis) over the
        last ``window`` steps. Returns True at the first step of a jam event."""
        s = self._sm
        s[0] = s[0] + 1.0 if force > self.force else 0.0
        jammed = s[0] >= self.window and depth_gain < self.progress and turn < self.turn
        start = jammed and s[1] == 0.0
        s[1] = 1.0 if jammed else 0.0
        return start


@dataclass(frozen=True)
class HandImpedance:
    """Stiffness and damping of the hand on each master DOF (the scenario's ``msd`` terminations)."""

    k: np.ndarray
    b: np.ndarray


@dataclass(frozen=True)
class PegGeometry:
    """The peg slave's kinematics at the tip (``assets/peg_slave/README.md``).

    ``tip_y = q_y cos(a) + L sin(phi)``, ``tip_z = z0 + q_z + q_y sin(a) - L cos(phi)`` with the y
    carriage tilted by ``a`` (``tan a = 1/sqrt(120)``), the wrist-to-tip length ``L`` and the wrist
    height ``z0`` at home (joint coordinates relative to home); ``clearance`` is the slot's per side.
    """

    length: float = 0.08
    wrist_height: float = 0.09
    clearance: float = 0.0003
    cos_a: float = math.sqrt(120.0) / 11.0
    sin_a: float = 1.0 / 11.0

    def tip(self, phi: np.ndarray, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World ``(y, z)`` of the peg tip for slave joint coordinates ``phi, y, z``."""
        ty = y * self.cos_a + self.length * np.sin(phi)
        tz = self.wrist_height + z + y * self.sin_a - self.length * np.cos(phi)
        return ty, tz

    def joint_y(self, tip_y: float, phi: float) -> float:
        """The y joint coordinate that puts the tip at world ``tip_y`` at angle ``phi``."""
        return (tip_y - self.length * math.sin(phi)) / self.cos_a


class PegOperator:
    """The scripted peg-in-hole operator (see the module docstring).

    Parameters
    ----------
    mode
        ``"two-handed"`` or ``"single"``.
    procedure
        The insertion's parameters.
    hand
        Hand stiffness and damping on the master DOFs ``(phi, y, z)``.
    master, slave
        Indices of ``(phi, y, z)`` in the simulator's port vector for the masters and the slave.
    slave_data, slave_dofs
        The slave's MuJoCo data (contacts are read from it) and the model DOF addresses of its
        joints ``(phi, y, z)``.
    dt, n_steps
        Time step and the run's length (the logs are preallocated).
    home
        The slave's joint coordinates ``(phi, y, z)`` at the operating point (port positions are
        relative to it; the masters' are relative to theirs and map 1:1 onto the slave's).
    geometry
        The slave's tip kinematics (default :class:`PegGeometry`).
    friction
        The slave's contact friction schedule (:class:`teleop.peg.StickSlip`: an object with
        ``reset()`` and ``update()``), stepped here first every step (the operator is the task's
        per-step hook; the schedule is the contact model's, not the hand's), or ``None``.
    """

    def __init__(
        self,
        mode: str,
        procedure: Procedure,
        hand: HandImpedance,
        master: tuple[int, int, int],
        slave: tuple[int, int, int],
        slave_data: mujoco.MjData,
        slave_dofs: tuple[int, int, int],
        dt: float,
        n_steps: int,
        home: tuple[float, float, float] = (0.0, 0.0, 0.0),
        geometry: PegGeometry | None = None,
        friction: Any = None,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)} (got {mode!r})")
        self.mode, self.p, self.dt, self.n_steps = mode, procedure, float(dt), int(n_steps)
        self.geometry = geometry or PegGeometry()
        self._friction = friction
        self._k = np.asarray(hand.k, dtype=float).copy()
        self._b = np.asarray(hand.b, dtype=float).copy()
        self._m, self._s = master, slave
        self._data, self._dofs = slave_data, np.asarray(slave_dofs, dtype=np.intp)
        self._window = max(1, int(round(procedure.jam_window / dt)))
        self.phase_log = np.zeros(self.n_steps, dtype=np.int8)
        self.contact_log = np.zeros((self.n_steps, 3))  # generalized contact force on (phi, y, z)
        self.tip_log = np.zeros((self.n_steps, 2))
        self.phi_log = np.zeros(self.n_steps)
        self.jam_log = np.zeros(self.n_steps, dtype=bool)
        self.jams_by_phase = np.zeros(len(PHASES), dtype=np.int64)  # events by the phase they start in
        self.detector = JamDetector(
            self._window, procedure.jam_force, procedure.jam_progress, procedure.jam_turn
        )
        self.home = self._home = np.asarray(home, dtype=float).copy()
        self._f = np.zeros(6)
        self._step = np.zeros(1, dtype=np.int64)  # the step counter (an int attribute would allocate)
        self._ref = np.zeros(3)
        self._tgt = np.zeros(3)
        self._rate = np.array([procedure.max_rate_phi, procedure.max_rate, procedure.max_rate]) * dt
        self._prev = np.zeros(3)
        self._dof_list = tuple(int(i) for i in self._dofs)
        self._mv = {
            "f": memoryview(self._f),
            "step": memoryview(self._step),
            "tgt": memoryview(self._tgt),
            "ref": memoryview(self._ref),
            "prev": memoryview(self._prev),
            "home": memoryview(self._home),
            "k": memoryview(self._k),
            "b": memoryview(self._b),
            "rate": memoryview(self._rate),
            "tip": memoryview(self.tip_log.reshape(-1)),
            "phi": memoryview(self.phi_log),
            "contact": memoryview(self.contact_log.reshape(-1)),
            "phase_log": memoryview(self.phase_log),
            "qfrc_constraint": memoryview(slave_data.qfrc_constraint),
        }
        self._vkey: tuple[Any, Any, Any] = (None, None, None)
        self._vval: tuple[Any, Any, Any] = (None, None, None)
        self.reset()

    def reset(self) -> None:
        """Back to the start of the procedure; logs cleared."""
        self.phase = _PRE
        self._ref[:] = self._home
        self._tgt[:] = self._home
        self._prev[:] = self._home
        f = self._f  # scalar state in an array: updating it allocates nothing
        f[_T] = f[_PH] = f[_PA] = 0.0
        f[_ZC] = f[_Z0] = self._home[2]  # contact height; z set point where the cross-talk drift started
        self.jams = 0
        f[_LEAD] = self.p.max_lead
        self.phase_log[:] = 0
        self.contact_log[:] = 0.0
        self.tip_log[:] = 0.0
        self.phi_log[:] = 0.0
        self.jam_log[:] = False
        self.jams_by_phase[:] = 0
        self.detector.reset()
        self._step[0] = 0
        if self._friction is not None:
            self._friction.reset()

    def finished(self, hold: float = 0.5) -> bool:
        """True once the peg has rested at the bottom (phase ``done``) for ``hold`` seconds (the landing
        and its forces are over): a run may end there (:meth:`teleop.sim.Simulation.run`'s ``until``)."""
        k = int(self._step[0])
        return self.phase == _DONE and k * self.dt - self._f[_T] >= hold

    def _enter(self, phase: int, t: float) -> None:
        self.phase = phase
        self._f[_T] = t

    def _views(self, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> tuple[Any, Any, Any]:
        """Memoryviews of the step's arrays (cached: the loop passes the same ones every step), or the
        arrays themselves where they are not contiguous float vectors."""
        key = self._vkey
        if key[0] is not x or key[1] is not v or key[2] is not out:
            self._vkey = (x, v, out)
            self._vval = tuple(_floats(a) for a in (x, v, out))
        return self._vval

    def step(self, t: float, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """Write the hands' ``F*`` on the master DOFs into ``out`` (the slave's entries untouched)."""
        if self._friction is not None:
            self._friction.update()
        # the arrays through memoryviews: Python floats, the same IEEE arithmetic as numpy's scalars at a
        # fraction of their cost (a division by a parameter that may be zero keeps numpy's inf, _div)
        x, v, out = self._views(x, v, out)
        mv = self._mv
        sf, tip_log, phi_log, clog = mv["f"], mv["tip"], mv["phi"], mv["contact"]
        p, g, ref = self.p, self.geometry, mv["tgt"]
        sp, sy, sz = self._s
        h = mv["home"]
        phi, qy, qz = h[0] + x[sp], h[1] + x[sy], h[2] + x[sz]
        tip_y = qy * g.cos_a + g.length * math.sin(phi)
        tip_z = g.wrist_height + qz + qy * g.sin_a - g.length * math.cos(phi)
        k = mv["step"][0]
        n = self.n_steps
        if k < n:
            tip_log[2 * k] = tip_y
            tip_log[2 * k + 1] = tip_z
            phi_log[k] = phi
            qc = mv["qfrc_constraint"]
            for i, dof in enumerate(self._dof_list):
                clog[3 * k + i] = qc[dof]
        c = 3 * k if k < n else 3 * (n - 1)
        force = math.hypot(clog[c + 1], clog[c + 2])
        touching = self._data.ncon > 0
        follow_y = follow_phi = False
        tau = t - sf[_T]
        w = self._window
        if k >= w and k < n:  # progress over the window in the hand's direction
            gain = tip_log[2 * (k - w) + 1] - tip_z
            if self.phase == _BACKOFF:
                gain = -gain
            turn = abs(phi_log[k - w]) - abs(phi)
        else:
            gain = turn = math.inf
        resting = tip_z <= -(p.depth - p.tolerance)  # on the bottom: not a wedge
        jam = self.detector.update(0.0 if resting else force, gain, turn)
        if jam and k < n:
            self.jams += 1
            self.jam_log[k] = True
            self.jams_by_phase[self.phase] += 1
        if self.phase == _PRE:
            s = min(_div(tau, p.pre_time), 1.0)
            w = 0.5 - 0.5 * math.cos(math.pi * s)
            ref[0] = h[0] + w * (p.tilt - h[0])
            ref[1] = h[1] + w * (g.joint_y(p.tip_y, p.tilt) - h[1])
            ref[2] = h[2]
            settled = (
                abs(phi - p.tilt) < p.align_tol
                and abs(tip_y - p.tip_y) < p.settle_y
                and abs(v[sp]) < p.settle_rate
                and abs(v[sy]) < p.settle_speed
            )
            if s >= 1.0 and (settled or tau > p.pre_time + p.settle_timeout):
                self._enter(_APPROACH, t)
        elif self.phase == _APPROACH:
            ref[2] = h[2] - p.approach_speed * tau
            if touching:
                sf[_ZC] = qz
                sf[_Z0] = ref[2]
                sf[_PA] = ref[0]
                self._enter(_ALIGN, t)
        elif self.phase == _ALIGN:
            ref[0] = max(sf[_PA] - p.rotate_rate * tau, 0.0)
            ref[2] = max(sf[_Z0] - p.approach_speed * tau, sf[_ZC] - p.press_z)
            ref[1] = g.joint_y(p.tip_y, ref[0]) - p.press_y
            if self.mode == "single":
                ref[0] += p.crosstalk * (ref[2] - sf[_Z0])
            turned = ref[0] - (p.crosstalk * (ref[2] - sf[_Z0]) if self.mode == "single" else 0.0)
            if turned <= 0.0 and abs(phi) < p.align_tol + self._slot_tilt(tip_z) and tip_z < -p.inside:
                self._begin_insert(t, qz)
        elif self.phase == _INSERT:
            ref[2] = max(ref[2] - p.insert_speed * self.dt, qz - sf[_LEAD])
            follow_y = True
            if self.mode == "single":
                ref[0] = sf[_PH] + p.crosstalk * (ref[2] - sf[_Z0])
            else:
                follow_phi = True
            if tip_z <= -(p.depth - p.tolerance):
                self._enter(_DONE, t)
            elif jam:
                sf[_LEAD] = max(0.5 * sf[_LEAD], p.min_lead)  # push more gently from now on
                ref[2] = qz + p.backoff
                self._enter(_BACKOFF, t)
        elif self.phase == _BACKOFF:
            follow_y = True
            if self.mode == "single":
                ref[0] = sf[_PH] = 0.0  # the operator re-aligns after the jam
            else:
                follow_phi = True
            if tau >= p.backoff_time:
                self._begin_insert(t, qz)
        else:  # done: hold the peg at the bottom without pushing
            follow_y = follow_phi = True
            ref[2] = qz
        if k < n:
            mv["phase_log"][k] = self.phase
        mv["step"][0] = k + 1
        mp, my, mz = self._m
        inv_dt = 1.0 / self.dt
        cur, prev, kk, bb, rate = mv["ref"], mv["prev"], mv["k"], mv["b"], mv["rate"]
        for i, (j, follow) in enumerate(((mp, follow_phi), (my, follow_y), (mz, False))):
            if follow:
                out[j] = kk[i] * x[j] + bb[i] * v[j]
                cur[i] = ref[i] = h[i] + x[j]
            else:  # the hand moves its set point towards the target at a bounded rate
                cur[i] += min(max(ref[i] - cur[i], -rate[i]), rate[i])
                out[j] = kk[i] * (cur[i] - h[i]) + bb[i] * (cur[i] - prev[i]) * inv_dt
            prev[i] = cur[i]

    def _slot_tilt(self, tip_z: float) -> float:
        """The largest tilt the slot's clearance leaves a peg whose tip is ``-tip_z`` below the mouth
        (``2 c / depth``, ``c`` the clearance per side; the mouth's own tilt is the approach's)."""
        return _div(2.0 * self.geometry.clearance, max(-tip_z, self.p.inside))

    def _begin_insert(self, t: float, qz: float) -> None:
        self._f[_Z0] = self._tgt[2] = max(self._ref[2], qz - self._f[_LEAD])
        if self.mode == "single":
            self._f[_PH] = self._tgt[0]
        self._enter(_INSERT, t)
