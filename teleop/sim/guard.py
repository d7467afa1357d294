"""Run-time guards in the loop: the TDPA passivity observer and controller (network form, and the
per-channel form of delayed laws) and the energy tank (two-layer approach; shared or per port), one
definition stepped by the single run and the batch alike (the wave channels: :mod:`teleop.sim.wave`).

What is observed
----------------
The guard observes the *control law* as an n-port: the only element of the loop that can generate
energy (the devices, the terminations and MuJoCo's semi-implicit step are passive). Over step ``k``
the law holds ``U_k`` on the port DOFs and the ports move by ``dx_k = x_{k+1} - x_k``, so the energy
that flows *into* the law through port ``p`` in the step is, in the project's sampled convention
(the same pairing as :mod:`teleop.energy`),

``w_p[k] = -U_k,p . dx_k,p``,   ``E_p[k] = sum_{j <= k} w_p[j]``,   ``E = sum_p E_p``.

For a joint port the device satisfies ``(M + L)(v_{k+1} - v_k) + d dt v_{k+1} = dt (U_k + f_k)``, so
the physical port energy of :mod:`teleop.energy` is ``E_phys = T + sum M dv^2 / 2 + E`` (``T`` the
devices' kinetic energy, ``>= 0``): keeping ``E >= 0`` keeps the teleoperator's observed energy
``>= 0`` too, with the integrator's own dissipation as margin.

Exact, not one step late
------------------------
``dx_k`` is known only after the step, but the law's force acts during it. The guard therefore runs
after the devices have been stepped with the nominal ``U_k``: it reads the exact nominal works, and
when a correction is needed it puts ``U_k + dU`` into the row and the loop steps the devices again
from the same state (:meth:`teleop.sim.loop.Simulation.advance`; the batch re-steps every sample).
``dU = -lambda d`` along a direction ``d`` chosen by the guard; the port velocities respond through
the devices' one-step mobility ``Y = d v_{k+1} / d U_k`` (MuJoCo's own step derivative at the
operating point, :func:`teleop.sim.linear.device_transition`), so the law's work after the correction
is the quadratic ``W(lambda) = a + b lambda + c lambda^2`` with ``a = -U . dx``,
``b = dt U . (Y d) + d . dx`` and ``c = -dt d . (Y d)``, solved in closed form. For devices whose
step is affine in the applied force with a constant mass matrix (every bundled scenario's masses) the
prediction is exact and the re-stepped run meets the target to rounding. Otherwise (a configuration-
dependent mass matrix) the step's exact works are read again and up to :data:`_REFINE` further
corrections follow; a deficit still beyond :data:`_RESIDUAL` after them is met by the last resort,
withholding the law's whole force for that step (no work at all; counted as ``zeroed``).

TDPA (Hannaford and Ryu 2002; Ryu, Kwon and Hannaford 2004)
------------------------------------------------------------
Causality, per port (:data:`CAUSALITY`, :func:`port_causality`). The form of the passivity
controller follows the port's causality: impedance (motion in, force out) takes a series damper on
the force, admittance (force in, motion out) a parallel one on a commanded velocity. Every
termination the simulator accepts (``force_source``, ``tf``, ``rlk``, ``msd``, ``spring_wall``) is
an impedance ``T(s)`` in ``F = F* - T V``: there is no position or velocity source; the devices
integrate the sum of the forces, and every law outputs forces (no law here commands a velocity).
So every port is impedance-causal, and the controller is the series variable damper
``dU_p = -alpha_p v_p`` on the force. A port of another causality is refused (a one-line error)
rather than guarded with the wrong form. With ``E^- = E[k - 1] + sum_p a_p``
(the observed energy if the law's nominal force is kept over the step's motion), the controller
is active when ``E^- < 0`` and then dissipates exactly ``-E^-``, so that ``E[k] = 0``; the
dissipated energy is the sum of the deficits.

Network form (the distribution rule). The deficit is the energy the law would emit beyond what it
has received; it leaves through the ports where the law delivers energy in that step
(``a_p < 0``). Rule ``"output"`` (default) places the damping there, ``alpha_p`` in proportion to the
port's output energy ``max(0, -a_p)``: the generated energy is removed where it would flow out, and a
port through which an operator puts energy in (``a_p > 0``) is not loaded, which keeps the
transparency of the input side (this is the output-side placement of the two-port TDPA, extended to
n ports as in the multilateral schemes of Panzirsch et al.). When no port outputs energy in the step
(a deficit carried from before), or with rule ``"equal"``, the same ``alpha`` acts at every port.

The time-delay variant: per channel (Artigas, Ryu and Preusche 2010; Panzirsch et al.)
-------------------------------------------------------------------------------------
The network observer sums every port's energy in the same step, which a rig whose ports are joined
by delayed channels cannot do: a port learns what happened at another only when that port's signals
arrive. On a delayed law (``form = "auto"`` picks it, or ``form = "channel"``) the TDPA therefore
keeps a *budget* ``H_p`` per port, the energy port ``p`` may still emit, booked only from what is
known there:

* the port's own works: its output ``max(0, -w_p)`` is drawn from ``H_p``; of its input
  ``max(0, w_p)`` it keeps the share ``s_pp`` and *sends* the share ``s_pr`` into the channel to
  every port ``r`` whose force reads ``p``'s signals (:func:`channels`);
* what it *receives*: the energy sent to it, which arrives after the channel's delay, the same
  ``lag`` samples as the signals (the energy of step ``j`` travels with the measurement of
  ``t_{j+1}``, so it is usable from step ``j + 1 + lag``; an undelayed channel delivers at once);
* the budget it does not use moves on: a fraction ``dt / forward`` of ``max(0, H_p)`` per step is
  sent like its input (``forward``, default 20 ms; ``0``: never), so that energy does not stay
  stranded at a port that received it but has no use for it.

The passivity controller acts at the *receiver*: a port whose step would leave ``H_p < 0`` gets the
series damper ``-alpha_p v_p`` at that port alone, ``alpha_p`` from the same closed-form quadratic
(per port, with that port's block of the mobility), so that ``H_p = 0``. Since every joule sent
leaves a budget and arrives in another (or is still in transit), the law's observed energy is
``E = sum_p H_p + (sent - received) >= 0`` at every step (tested by hand, with the shares, the
80-step channels and the forwarding written out as loops).

Distribution rule, and why. The input of port ``p`` is shared in proportion to the Frobenius norm
of the law's static position and velocity gains with which each receiver's force reads ``p``'s
signals (the local terms for ``p`` itself), equally where there is none (terms with internal
states only). Energy put in through port ``p`` is stored in the couplings that read ``p``'s motion,
in proportion to their stiffness, and those couplings give it back at their own ports: the shares
send the energy where the law will emit it. For the PEB with ``alpha = 1/2`` a master keeps half of
its input (its local spring reads it with ``Kp``) and sends a quarter to each of the other two robots
(they read it with ``alpha Kp``). A sender cannot know the receivers' future outputs, so any fixed
rule is a guess; the forwarding corrects a poor guess over ``forward``. The price of a rule that
uses only what has arrived is conservatism: on the delayed PEB the per-channel form acts in more
steps than the (unimplementable) network form.

Per-port tanks (``tanks = "port"``) book the same budgets, shares, channels and forwarding, each
tank capped at ``capacity`` (the overflow dissipated at its port), and grant a port only the
fraction of its force that keeps its own tank non-negative (the receiving port's force is scaled,
as in the shared tank). On a one-DOF port the damper and the scaled force are the same correction
(the force along the port's only axis that leaves its budget at zero), so the two agree to rounding
until a tank overflows.

Energy tank (Franken, Stramigioli et al. 2011)
-----------------------------------------------
The transparency layer is the law (``U_k`` nominal). The passivity layer holds one tank ``H``
(shared by the ports: the law is one network with one energy budget; without delay this is the
least conservative choice; ``tanks = "port"`` gives each port its own, see above). Energy the
law absorbs fills it (up to ``capacity``; the excess is dissipated), energy it emits is drawn
from it, and a step that would take ``H`` below zero is granted only the fraction ``1 - lambda``
of the requested force, ``lambda`` the smallest value that leaves ``H = 0`` (``d = U``:
``W(1) = 0``, so the root lies in ``(0, 1]``). The refused force ``lambda U`` is recorded.

Saturation
----------
With a hardware stage that clips the motors (:mod:`teleop.sim.hardware`), the guard reads the
*applied* force (the clipped one: ``U = qfrc - f`` on a port joint), and its correction is clipped
to the limit in force again before the devices are stepped, so the applied force never leaves the
motor's range. A clipped correction dissipates less than asked; the refinements and, at last, the
withheld force (``zeroed``, zero is within every limit) meet the rest. The correction logged
(``refused``) and the energy booked as dissipated are those of the force actually applied.

Speed and allocation
--------------------
Every array is preallocated for ``S`` samples (the single run is ``S = 1``); a step allocates nothing
(tested with :mod:`tracemalloc`). Site ports (their motion is not the integral of a velocity) are
refused. The batch steps the guard on ``(S, n)`` arrays (the array path); a single run with fewer
than 8 port DOFs and no motor limits takes the scalar path (``Guard.fast``): the same operations in
the same order on Python floats read and written through memoryviews, a numpy call on a ``(1, n)``
array costing ~0.5-1 us against ~30-50 ns for a float operation. It gives the array path's results
bit for bit (tested on every guard type, rule and form, signed zeros included), about 2-3x faster
per guarded step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from teleop.errors import UserError
from teleop.guards import GuardSpec
from teleop.sim.hardware import HardwareStage
from teleop.sim.linear import device_transition
from teleop.sim.plan import StepPlan

__all__ = [
    "CAUSALITY",
    "Channels",
    "GuardLog",
    "Guard",
    "channels",
    "make_guard",
    "mobility",
    "port_causality",
]

CAUSALITY: dict[str, str] = {
    "force_source": "impedance",
    "tf": "impedance",
    "rlk": "impedance",
    "msd": "impedance",
    "spring_wall": "impedance",
}
"""The causality of a port by its termination type (:data:`teleop.terminations.TERMINATION_TYPES`),
as the guard's damper sees it: every termination the simulator accepts is an impedance ``T(s)``
(``F = F* - T V``), the device integrates the sum of the forces, and the law reads the motion and
outputs a force, so every port is impedance-causal and takes the series damper on the force. A
port of any other causality (a position or velocity source, which would take the admittance form:
a parallel damper correcting a commanded velocity) is refused by :func:`port_causality`."""

_REFINE = 2
"""Extra corrections per step at most (each one more device step) when the first left a residual."""
_RESIDUAL = 1e-13
"""J: a residual deficit left after a correction that a refinement removes (rounding lies below)."""
_NEG_RESIDUAL = -_RESIDUAL


@dataclass(frozen=True)
class GuardLog:
    """What a guard did over ``K`` steps of one run.

    Attributes
    ----------
    type
        The guard (``"tdpa"`` or ``"tank"``).
    energy
        ``(K + 1, P)``: energy observed flowing into the law through each port (J), 0 at ``t = 0``.
    dissipated
        ``(K + 1, P)``: energy the guard dissipated at each port, cumulative (J): the TDPA's damper;
        for the tank, the overflow of a full tank, credited to the ports that brought it in.
    damping
        ``(K, P)``: the added damping ``alpha_p`` of each step (N s/m or N m s/rad; TDPA), or the
        refused fraction ``lambda`` of the force (tank).
    level
        ``(K + 1,)``: the tank's level (J); ``None`` for TDPA.
    refused
        ``(K, n)``: the force the guard added (TDPA) or withheld (tank: ``-lambda U``), per DOF.
    active
        ``(K,)``: whether the guard acted in the step.
    zeroed
        Steps in which the last resort withheld the law's whole force (see the module docstring).
    form
        ``"network"`` or ``"channel"`` (TDPA), ``"shared"`` or ``"port"`` (tank).
    levels
        ``(K + 1, P)``: per port, the energy the port may still emit (the per-channel TDPA's
        budget, or the port's tank), J; ``None`` for the network TDPA and the shared tank (then
        ``level`` is their sum, for TDPA too).
    channel_names, sent, received
        Per channel (``"q -> r"``), the energy sent by ``q`` into it and received from it by ``r``
        over the run (J; the difference is in transit); empty without per-port budgets.
    """

    type: str
    energy: np.ndarray
    dissipated: np.ndarray
    damping: np.ndarray
    level: np.ndarray | None
    refused: np.ndarray
    active: np.ndarray
    zeroed: int = 0
    form: str = "network"
    levels: np.ndarray | None = None
    channel_names: tuple[str, ...] = ()
    sent: np.ndarray = field(default_factory=lambda: np.zeros(0))
    received: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def total_energy(self) -> np.ndarray:
        """``(K + 1,)``: the law's observed energy summed over the ports."""
        return self.energy.sum(axis=1)


def port_causality(plan: StepPlan) -> tuple[str, ...]:
    """The causality of every port of ``plan`` for the guard's damper (see :data:`CAUSALITY`).

    Raises
    ------
    UserError
        A port whose termination type has no impedance causality: the guard has no damper for it.
    """
    out = []
    for name in plan.port_names:
        kind = plan.system.scenario.ports[name].termination.kind
        c = CAUSALITY.get(kind)
        if c != "impedance":
            raise UserError(
                f"guard: port {name!r} (termination {kind!r}) is not impedance-causal; the guard's "
                "damper acts on the law's force only (no admittance form: no port here commands a velocity)"
            )
        out.append(c)
    return tuple(out)


@dataclass(frozen=True)
class Channels:
    """The law's inter-port channels and how a port's input energy is shared among its receivers.

    Attributes
    ----------
    src, dst, lag
        ``(C,)``: per channel (a port whose signals another port's force reads), the sending port,
        the receiving port and the delay in samples of those signals (the largest when several
        terms of the law read the same pair).
    share
        ``(P, P)``: ``share[q, r]``, the fraction of port ``q``'s input energy that port ``r`` may
        emit (``share[q, q]``: the part ``q`` keeps); every row sums to 1.
    names
        ``"q -> r"`` per channel (the scenario's port names).
    """

    src: np.ndarray
    dst: np.ndarray
    lag: np.ndarray
    share: np.ndarray
    names: tuple[str, ...]


def channels(plan: StepPlan) -> Channels:
    """The channels of ``plan``'s law and the shares of the distribution rule.

    Rule: port ``q``'s input energy is shared among the ports whose force reads ``q``'s signals
    (``q`` itself through its local terms, and every receiver of a channel from ``q``), in
    proportion to the size of that dependence, the Frobenius norm of the law's static position and
    velocity gains from ``q`` to the receiver (summed over the terms); equally among them where no
    such gain exists (terms with internal states only). See the module docstring for why.

    Raises
    ------
    UserError
        A law whose robots are not the scenario's ports one to one.
    """
    law, sizes, dt = plan.system.law, tuple(plan.port_sizes), plan.dt
    P = len(sizes)
    if tuple(law.ports) != sizes:
        raise UserError("guard: the per-channel form needs one law robot per port, of the port's size")
    gain, lag, reads = np.zeros((P, P)), np.full((P, P), -1), np.zeros((P, P), dtype=bool)
    for t in law.terms:
        doff = np.concatenate([[0], np.cumsum([sizes[r] for r in t.dst])]).astype(int)
        soff = np.concatenate([[0], np.cumsum([sizes[q] for q in t.src])]).astype(int)
        m = int(soff[-1])
        for i, r in enumerate(t.dst):
            for j, q in enumerate(t.src):
                rows = slice(int(doff[i]), int(doff[i + 1]))
                xv = np.r_[soff[j] : soff[j + 1], m + soff[j] : m + soff[j + 1]]
                gain[q, r] += float(np.linalg.norm(t.d[rows][:, xv]))
                reads[q, r] = True
                lag[q, r] = max(lag[q, r], int(round(t.delay / dt)))
    reads[np.arange(P), np.arange(P)] = True  # a port keeps a share of its own input in any case
    share = np.zeros((P, P))
    for q in range(P):
        g = np.where(reads[q], gain[q], 0.0)
        share[q] = g / g.sum() if g.sum() > 0 else reads[q] / reads[q].sum()
    pairs = [(q, r) for q in range(P) for r in range(P) if q != r and reads[q, r]]
    names = plan.port_names
    return Channels(
        src=np.array([q for q, _ in pairs], dtype=np.intp),
        dst=np.array([r for _, r in pairs], dtype=np.intp),
        lag=np.array([max(lag[q, r], 0) for q, r in pairs], dtype=np.intp),
        share=share,
        names=tuple(f"{names[q]} -> {names[r]}" for q, r in pairs),
    )


def mobility(plan: StepPlan) -> np.ndarray:
    """``(n, n)``: the port velocities' response to the law's port forces over one step,
    ``Y = d V_{k+1} / d U_k`` (joint ports; MuJoCo's step derivative at the operating point)."""
    n = plan.n
    out = np.zeros((n, n))
    for dv in plan.devices:
        lo, hi = dv.qvel_cols.start, dv.qvel_cols.stop
        mine = [i for i in range(n) if lo <= int(plan.vcol[i]) < hi]
        if not mine:
            continue
        tr = device_transition(dv)
        nv = dv.model.nv
        dofs = [int(plan.vcol[i]) - lo for i in mine]
        for a, i in enumerate(mine):
            for b, j in enumerate(mine):
                out[i, j] = tr.B[nv + dofs[a], dofs[b]]
    return out


class Guard:
    """A guard over ``S`` samples of one scenario layout (see the module docstring).

    Parameters
    ----------
    plans
        One compiled plan per sample (the single run: one).
    spec
        The guard's parameters (:class:`teleop.guards.GuardSpec`).
    record
        Steps to keep per-step series for (the single run: ``n_steps``); ``0`` keeps running
        statistics only (the batch).
    hardware
        The loop's hardware stage (:class:`teleop.sim.hardware.HardwareStage`), or ``None``: with
        saturation the corrected force of a motor joint is clipped to the limit in force, so the
        applied force never exceeds it (see *Saturation* in the module docstring).

    Raises
    ------
    UserError
        Site ports.
    """

    def __init__(
        self,
        plans: Sequence[StepPlan],
        spec: GuardSpec,
        record: int = 0,
        hardware: HardwareStage | None = None,
    ) -> None:
        first = plans[0]
        if any(dv.sites for dv in first.devices):
            raise UserError("guard: site ports are not guarded (their motion is not dt V_{k+1})")
        if any(dv.model.na for p in plans for dv in p.devices):
            raise UserError("guard: devices with actuator activation states are not guarded")
        for p in plans:
            port_causality(p)
        self.spec, self.kind = spec, spec.type
        S, n, P = len(plans), first.n, len(first.port_sizes)
        self.S, self.n, self.P, self.dt = S, n, P, first.dt
        cols = first.columns
        self._ucol = np.arange(cols.control.start, cols.control.stop)
        self._fcol = np.arange(cols.force.start, cols.force.stop)
        qcol = np.zeros(n, dtype=np.intp)
        for dv in first.devices:
            for i in range(n):
                if dv.qvel_cols.start <= int(first.vcol[i]) < dv.qvel_cols.stop:
                    qcol[i] = dv.qfrc.start + int(first.vcol[i]) - dv.qvel_cols.start
        self._qcol, self._xcol = qcol, np.asarray(first.xcol, dtype=np.intp)
        self._portsT = np.ascontiguousarray(first.ports.T)  # (n, P)
        self._port_of = np.argmax(first.ports, axis=0)
        self._Y = np.stack([mobility(p) for p in plans])  # (S, n, n)
        z = np.zeros
        self._x0, self._x1, self._dx, self._U = z((S, n)), z((S, n)), z((S, n)), z((S, n))
        self._wd, self._d, self._Yd, self._dU = z((S, n)), z((S, n)), z((S, n, 1)), z((S, n))
        self._wp, self._wpc, self._wts = z((S, P)), z((S, P)), z((S, P))
        self._a, self._b, self._c, self._pre, self._lam = z(S), z(S), z(S), z(S), z(S)
        self._tmp, self._tot, self._bb = z(S), z(S), z(S)
        self._need, self._need2 = np.zeros(S, dtype=bool), np.zeros(S, dtype=bool)
        self._du, self._tn = z((S, n)), z((S, n))
        self.E, self.D = z((S, P)), z((S, P))
        self._U0 = z((S, n))  # the applied force of the nominal step (before any correction)
        # saturation: the port DOFs driven by a limited motor, and the limits in force (a view)
        sat = [] if hardware is None or not hardware.active else hardware.actuators
        sat = [(a.port_dof, i) for i, a in enumerate(sat) if a.port_dof >= 0 and a.column == qcol[a.port_dof]]
        sat = [(g, i) for g, i in sat if np.isfinite(hardware.peak[i])]
        self._sat_q = np.array([qcol[g] for g, _ in sat], dtype=np.intp)
        self._sat_f = np.array([self._fcol[g] for g, _ in sat], dtype=np.intp)
        self._sat_a = np.array([i for _, i in sat], dtype=np.intp)
        self._limits = hardware.limits if sat else None
        m = len(sat)
        self._sq, self._sf, self._sl, self._sn = z((S, m)), z((S, m)), z((S, m)), z((S, m))
        self._over = np.zeros((S, m), dtype=bool)
        self.H = np.full(S, spec.initial)
        self.alpha = z((S, P))
        # per-port budgets: the per-channel TDPA (delayed laws) and the per-port tanks
        if spec.type == "tdpa":
            form = spec.form if spec.form != "auto" else ("channel" if first.delays else "network")
        else:
            form = spec.tanks
        self.form, self.per_port = form, form in ("channel", "port")
        if self.per_port:
            ch = channels(first)
            for p in plans[1:]:
                other = channels(p)
                if not (np.array_equal(other.lag, ch.lag) and np.array_equal(other.share, ch.share)):
                    raise UserError("guard: every sample of a batch must have the same channels")
            self.channels = ch
            Cn = len(ch.src)
            self._keep = np.ascontiguousarray(np.diag(ch.share))  # (P,)
            self._Sm = z((P, Cn))  # input energy of each port -> sent into each channel
            self._Dm = z((Cn, P))  # arrivals of each channel -> its receiver
            for c, (q, r) in enumerate(zip(ch.src, ch.dst, strict=True)):
                self._Sm[q, c], self._Dm[c, r] = ch.share[q, r], 1.0
            M = int(ch.lag.max(initial=0)) + 1
            self._M, self._ptr = M, np.zeros(1, dtype=np.intp)
            self._ring = z((M * Cn, S))  # sent energy in transit, row (slot * C + channel)
            self._chan = np.arange(Cn, dtype=np.intp)
            self._fidx = np.zeros(Cn, dtype=np.intp)
            self._arr, self._sent = z((Cn, S)), z((S, Cn))
            self._arrP, self._inP, self._outP = z((S, P)), z((S, P)), z((S, P))
            self.sent_total, self.received_total = z((S, Cn)), z((S, Cn))
            # the budget a port does not use moves on: a fraction dt / forward per step
            self._forward = min(1.0, first.dt / spec.forward) if spec.forward > 0 else 0.0
            self.Hp = np.full((S, P), spec.initial if spec.type == "tank" else 0.0)
            self.levels_min = self.Hp.copy()
            same = first.ports.T @ first.ports  # (n, n): DOFs of one port
            self._Ybd = self._Y * same[None]  # a port's correction moves that port only (as predicted)
            self._preP, self._bP, self._cP, self._lamP = z((S, P)), z((S, P)), z((S, P)), z((S, P))
            self._tP, self._bbP = z((S, P)), z((S, P))
            self._needP, self._need2P = np.zeros((S, P), dtype=bool), np.zeros((S, P), dtype=bool)
            self._needD = np.zeros((S, n), dtype=bool)
            self._lamD = z((S, n))
        # running statistics (the batch's summary)
        self.energy_min, self.level_min = z(S), np.full(S, spec.initial)
        self.active_steps = np.zeros(S, dtype=np.int64)
        self.zeroed_steps = np.zeros(S, dtype=np.int64)
        self.damping_peak = z(S)
        self._steps = np.zeros(1, dtype=np.int64)
        if self.per_port:
            self.H[:] = self.Hp.sum(axis=1)
            self.level_min[:] = self.H
        self.record = int(record)
        K = self.record
        if K:
            self._energy, self._dissipated = z((K + 1, S, P)), z((K + 1, S, P))
            self._damping, self._refused = z((K, S, P)), z((K, S, n))
            self._active = np.zeros((K, S), dtype=bool)
            self._level = np.full((K + 1, S), spec.initial)
            if self.per_port:
                self._levels = np.repeat(self.Hp[None], K + 1, axis=0)
                self._level[0] = self.Hp.sum(axis=1)
        self.fast = S == 1 and n < 8 and self._limits is None
        """Whether :meth:`step` takes the scalar path (:meth:`_step1`; set ``False`` for the array
        path, the reference it equals bit for bit)."""
        if self.fast:
            self._bind1()

    def reset(self) -> None:
        """Back to the start: energies zero, the tank at its initial level."""
        for a in (self.E, self.D, self.alpha, self.energy_min, self.damping_peak):
            a[:] = 0.0
        self.H[:] = self.spec.initial
        self.level_min[:] = self.spec.initial
        self.active_steps[:] = 0
        self.zeroed_steps[:] = 0
        self._steps[0] = 0
        if self.per_port:
            self.Hp[:] = self.spec.initial if self.kind == "tank" else 0.0
            self.levels_min[:] = self.Hp
            self.H[:] = self.Hp.sum(axis=1)
            self.level_min[:] = self.H
            for a in (self._ring, self.sent_total, self.received_total):
                a[:] = 0.0
            self._ptr[0] = 0

    # ------------------------------------------------------------------ the scalar path (S = 1)
    def _bind1(self) -> None:
        """The single run's scalar path: the same operations as the array path in the same order,
        on Python floats (a numpy call on a ``(1, n)`` array costs ~0.5-1 us, a float operation ~30
        ns). Sums over the ``n < 8`` DOFs or the ports run left to right from ``+0`` (numpy's order
        below 8 terms); ``max``/``min`` keep numpy's choice on ties and NaN (``b`` unless ``a`` wins
        or is NaN); the port sums and the mobility product stay numpy's own calls (their BLAS order
        and signed zeros), into preallocated arrays. State lives in the arrays the array path
        uses (written through flat memoryviews), so :meth:`log`, :meth:`stats` and :meth:`reset`
        are shared."""
        n, P = self.n, self.P
        self._cols1 = tuple(
            zip(
                self._xcol.tolist(),
                self._qcol.tolist(),
                self._fcol.tolist(),
                self._ucol.tolist(),
                strict=True,
            )
        )
        self._pof1 = tuple(self._port_of.tolist())
        # one DOF per port: the port sum of DOF j(p) alone (see _portsum1)
        one = n == P and bool((self._portsT.sum(axis=0) == 1).all() and (self._portsT.sum(axis=1) == 1).all())
        self._perm1 = tuple(np.argmax(self._portsT, axis=0).tolist()) if one else None

        # scratch as memoryviews of preallocated arrays (not lists: a list keeps float objects
        # alive, shared or not from step to step, so the live memory would wander by a few floats)
        def scratch(m: int) -> memoryview:
            return memoryview(np.zeros(m))

        self._swd, self._sU, self._sdx, self._sd = scratch(n), scratch(n), scratch(n), scratch(n)
        self._sdU, self._sU0, self._sw = scratch(n), scratch(n), scratch(P)
        self._sneed = False
        self._inv_dt = 1.0 / self.dt
        flat = memoryview  # the (1, .) arrays as flat memoryviews (views: written through)
        self._mwd, self._mwp, self._mwpc = flat(self._wd[0]), flat(self._wp[0]), flat(self._wpc[0])
        self._md, self._mYd = flat(self._d[0]), flat(self._Yd[0, :, 0])
        self._d3 = self._d[:, :, None]
        self._mE, self._mD, self._malpha = flat(self.E[0]), flat(self.D[0]), flat(self.alpha[0])
        self._mdU = flat(self._dU[0])
        self._mH = flat(self.H)
        self._mstat = (
            flat(self.energy_min), flat(self.level_min), flat(self.damping_peak),
            flat(self.active_steps), flat(self.zeroed_steps), flat(self._steps),
        )  # fmt: skip
        if self.per_port:
            self._sneedP = [False] * P
            self._mHp, self._mlevmin = flat(self.Hp[0]), flat(self.levels_min[0])
            self._mpre, self._mtn = flat(self._preP[0]), flat(self._tn[0])
            self._mbP, self._mcP, self._mtP = flat(self._bP[0]), flat(self._cP[0]), flat(self._tP[0])
            self._minP, self._marrP = flat(self._inP[0]), flat(self._arrP[0])
            self._msent, self._mring = flat(self._sent[0]), flat(self._ring.reshape(-1))
            self._marr, self._arrT = flat(self._arr.reshape(-1)), self._arr.T
            self._mst, self._mrt, self._mptr = (
                flat(self.sent_total[0]),
                flat(self.received_total[0]),
                flat(self._ptr),
            )
            self._lag1 = tuple(self.channels.lag.tolist())
            self._keep1 = tuple(self._keep.tolist())
            # the shares' and arrivals' sums taken directly where provably numpy's (see _route1)
            self._src1 = tuple(self.channels.src.tolist())
            self._sh1 = tuple(float(self._Sm[q, c]) for c, q in enumerate(self._src1))
            into = [[c for c in range(len(self._src1)) if self._Dm[c, r]] for r in range(P)]
            self._into1 = tuple(tuple(x) for x in into) if max(map(len, into), default=0) <= 2 else None
        if self.record:
            self._mrec = (
                flat(self._energy.reshape(-1)), flat(self._dissipated.reshape(-1)),
                flat(self._damping.reshape(-1)), flat(self._refused.reshape(-1)),
                flat(self._active.reshape(-1)), flat(self._level.reshape(-1)),
            )  # fmt: skip
            if self.per_port:
                self._mrecP = flat(self._levels.reshape(-1))

    def _works1(self, pv: memoryview, nv: memoryview) -> None:
        """:meth:`_works` on floats: ``U``, ``dx`` into lists, ``wd`` and (numpy's dot) ``wp``."""
        U, dx, wd = self._sU, self._sdx, self._swd
        i = 0
        for xc, qc, fc, _ in self._cols1:
            d = nv[0, xc] - pv[0, xc]
            u = nv[0, qc] - nv[0, fc]
            dx[i] = d
            U[i] = u
            wd[i] = -(u * d)
            i += 1
        self._portsum1(self._mwp, self._wp)

    def _portsum1(self, mout: memoryview, out: np.ndarray) -> None:
        """``out = wd @ ports.T`` from the floats of ``_swd``, as numpy's dot gives it. With one DOF
        per port and every ``wd`` finite and nonzero, each port's sum is ``wd_j(p)`` plus exact
        zeros, the same number in any order of summation (with or without FMA): taken directly;
        otherwise (a zero, whose sign the order decides, or a non-finite work) numpy's own dot."""
        wd, perm = self._swd, self._perm1
        if perm is not None:
            for w in wd:
                if w == 0.0 or w - w != 0.0:
                    break
            else:
                p = 0
                for j in perm:
                    mout[p] = wd[j]
                    p += 1
                return
        mwd = self._mwd
        for i in range(self.n):
            mwd[i] = wd[i]
        np.dot(self._wd, self._portsT, out=out)

    def _pre1(self, pv: memoryview, nv: memoryview) -> float:
        """:meth:`_propose_check` on floats: the works, and the observed energy ``E^-`` (or tank
        level) after the step."""
        self._works1(pv, nv)
        a = 0.0
        for w in self._mwp:
            a += w
        if self.kind == "tdpa":
            pre = 0.0
            for e in self._mE:
                pre += e
            return pre + a
        return self._mH[0] + a

    def _propose1(self, pv: memoryview, nv: memoryview, first: bool) -> bool:
        """:meth:`_propose` on floats (``S = 1``, no saturation)."""
        pre = self._pre1(pv, nv)
        n, dt = self.n, self.dt
        U, dx, d, dU, w = self._sU, self._sdx, self._sd, self._sdU, self._sw
        malpha = self._malpha
        if first:
            need = pre < 0.0
            for i in range(n):
                dU[i] = 0.0
                self._sU0[i] = U[i]
            for p in range(self.P):
                malpha[p] = 0.0
            self._sneed = need
        else:
            need = pre < _NEG_RESIDUAL
        if not need:
            return False
        md, pof = self._md, self._pof1
        if self.kind == "tdpa":
            if self.spec.rule == "output":
                s = 0.0
                p = 0
                for wp in self._mwp:
                    x = -wp
                    x = x if (x > 0.0 or x != x) else 0.0  # np.maximum(x, 0.0)
                    w[p] = x
                    s += x
                    p += 1
                if s <= 0.0:  # nothing flows out: equal damping at every port
                    for p in range(self.P):
                        w[p] = 1.0
            else:
                for p in range(self.P):
                    w[p] = 1.0
            inv = self._inv_dt
            for i in range(n):
                di = w[pof[i]] * dx[i] * inv  # d = w_p v_{k+1}: the damper's direction
                d[i] = di
                md[i] = di
        else:
            for i in range(n):
                d[i] = md[i] = U[i]
        np.matmul(self._Y, self._d3, out=self._Yd)
        Yd = self._mYd
        b = 0.0
        t = 0.0
        c = 0.0
        for i in range(n):
            b += U[i] * Yd[i]
        b = b * dt
        for i in range(n):
            t += d[i] * dx[i]
        b = b + t
        for i in range(n):
            c += d[i] * Yd[i]
        c = c * -dt
        tmp = c * pre * -4.0 + b * b
        noroot = tmp < 0.0
        tmp = tmp if (tmp > 0.0 or tmp != tmp) else 0.0  # np.maximum(tmp, 0.0)
        tmp = math.sqrt(tmp) + b
        lam = pre * -2.0
        if tmp > 0.0:
            lam = lam / tmp
        if noroot and c < 0.0:  # then the vertex -b / 2c
            lam = b / (-2.0 * c)
        if tmp <= 0.0 or lam < 0.0:
            lam = 0.0
        if self.kind == "tank":
            lam = lam if (lam < 1.0 or lam != lam) else 1.0  # np.minimum(lam, 1.0)
        for i in range(n):
            du = -(d[i] * lam)
            dU[i] = dU[i] + du
            _, qc, _, uc = self._cols1[i]
            nv[0, uc] = nv[0, uc] + du
            nv[0, qc] = nv[0, qc] + du
        if self.kind == "tdpa":
            for p in range(self.P):
                malpha[p] = malpha[p] + w[p] * lam
        else:  # the refused fraction of the requested force
            a = 1.0 - (1.0 - malpha[0]) * (1.0 - lam)
            for p in range(self.P):
                malpha[p] = a
        return True

    def _zero1(self, pv: memoryview, nv: memoryview) -> bool:
        """:meth:`_zero` on floats."""
        if not self._pre1(pv, nv) < _NEG_RESIDUAL:
            return False
        self._withhold1(nv, None)
        return True

    def _withhold1(self, nv: memoryview, needP: list[bool] | None) -> None:
        """Withhold the force of every port DOF (of the ports with ``needP`` set, where given) from row
        ``nv``, on floats, and count it."""
        U, dU, pof = self._sU, self._sdU, self._pof1
        for i in range(self.n):
            du = -U[i] if needP is None else -U[i] * (1.0 if needP[pof[i]] else 0.0)
            dU[i] = dU[i] + du
            _, qc, _, uc = self._cols1[i]
            nv[0, uc] = nv[0, uc] + du
            nv[0, qc] = nv[0, qc] + du
        self._mstat[4][0] += 1

    def _pre_ports1(self, pv: memoryview, nv: memoryview) -> bool:
        """:meth:`_check_ports` on floats: per port ``H_p + w_p`` (into ``_preP``), and whether a
        budget is left below ``-``:data:`_RESIDUAL` (per port into ``_sneedP``)."""
        self._works1(pv, nv)
        mpre, mHp, mwp, needP = self._mpre, self._mHp, self._mwp, self._sneedP
        anyp = False
        for p in range(self.P):
            x = mHp[p] + mwp[p]
            mpre[p] = x
            q = x < _NEG_RESIDUAL
            needP[p] = q
            anyp = anyp or q
        return anyp

    def _propose_ports1(self, pv: memoryview, nv: memoryview, first: bool) -> bool:
        """:meth:`_propose_ports` on floats (``S = 1``, no saturation)."""
        anyp = self._pre_ports1(pv, nv)
        n, P, dt = self.n, self.P, self.dt
        U, dx, d, dU, needP = self._sU, self._sdx, self._sd, self._sdU, self._sneedP
        mpre, malpha = self._mpre, self._malpha
        if first:
            anyp = False
            for p in range(P):
                q = mpre[p] < 0.0
                needP[p] = q
                anyp = anyp or q
                malpha[p] = 0.0
            for i in range(n):
                dU[i] = 0.0
                self._sU0[i] = U[i]
            self._sneed = anyp
        if not anyp:
            return False
        md, pof = self._md, self._pof1
        if self.kind == "tdpa":
            inv = self._inv_dt
            for i in range(n):
                d[i] = dx[i] * inv  # the damper's direction: v_{k+1} at the port
        else:
            for i in range(n):
                d[i] = U[i]  # the tank scales the port's force
        for i in range(n):
            x = d[i] * (1.0 if needP[pof[i]] else 0.0)
            d[i] = md[i] = x
        np.matmul(self._Ybd, self._d3, out=self._Yd)
        Yd, mtn, portsT = self._mYd, self._mtn, self._portsT
        for i in range(n):
            mtn[i] = U[i] * Yd[i]
        np.dot(self._tn, portsT, out=self._bP)
        for i in range(n):
            mtn[i] = d[i] * dx[i]
        np.dot(self._tn, portsT, out=self._tP)
        for i in range(n):
            mtn[i] = d[i] * Yd[i]
        np.dot(self._tn, portsT, out=self._cP)
        mb, mc, mt, lamP = self._mbP, self._mcP, self._mtP, self._sw
        tank = self.kind == "tank"
        for p in range(P):
            b = mb[p] * dt + mt[p]
            c = mc[p] * -dt
            pre = mpre[p]
            tmp = c * pre * -4.0 + b * b  # the smallest root, as in _propose, per port
            noroot = tmp < 0.0
            tmp = tmp if (tmp > 0.0 or tmp != tmp) else 0.0
            tmp = math.sqrt(tmp) + b
            lam = pre * -2.0
            if tmp > 0.0:
                lam = lam / tmp
            if noroot and c < 0.0:
                lam = b / (-2.0 * c)
            if not needP[p] or tmp <= 0.0 or lam < 0.0:
                lam = 0.0
            if tank:
                lam = lam if (lam < 1.0 or lam != lam) else 1.0
                malpha[p] = 1.0 - (1.0 - malpha[p]) * (1.0 - lam)  # the refused fraction
            else:
                malpha[p] = malpha[p] + lam  # the damping added at each port
            lamP[p] = lam
        for i in range(n):
            du = -(d[i] * lamP[pof[i]])
            dU[i] = dU[i] + du
            _, qc, _, uc = self._cols1[i]
            nv[0, uc] = nv[0, uc] + du
            nv[0, qc] = nv[0, qc] + du
        return True

    def _zero_ports1(self, pv: memoryview, nv: memoryview) -> bool:
        """:meth:`_zero_ports` on floats."""
        if not self._pre_ports1(pv, nv):
            return False
        self._withhold1(nv, self._sneedP)
        return True

    def _route1(self) -> None:
        """:meth:`_route` on floats, element by element in the array path's order (each element's
        operations are independent of the others'), the ports' and the channels' loops fused."""
        P, mwp, mHp, minP = self.P, self._mwp, self._mHp, self._minP
        Cn = self._chan.size
        if not Cn:
            for p in range(P):
                w = mwp[p]
                i = w if (w > 0.0 or w != w) else 0.0
                mHp[p] = mHp[p] + (w if (w < 0.0 or w != w) else 0.0) + i
            return
        fw, keep = self._forward, self._keep1
        finite = True
        for p in range(P):
            w = mwp[p]
            i = w if (w > 0.0 or w != w) else 0.0
            h = mHp[p] + (w if (w < 0.0 or w != w) else 0.0)
            if fw:  # a fraction of the budget not used moves on, shared as the input is
                o = (h if (h > 0.0 or h != h) else 0.0) * fw
                h = h - o
                i = i + o
            minP[p] = i
            mHp[p] = h + i * keep[p]
            if i - i != 0.0:
                finite = False
        M, mptr, mring, msent, mst = self._M, self._mptr, self._mring, self._msent, self._mst
        marr, mrt, lag = self._marr, self._mrt, self._lag1
        ptr = mptr[0]
        base = ptr * Cn
        # sent = inP @ Sm: every inP is >= +0 or NaN, and each channel has one sender, so with every
        # inP finite a channel's sum is inP_q share_q,c plus exact +0 terms, the same in any order
        # (with or without FMA): taken directly; otherwise numpy's dot
        if finite:
            src, sh = self._src1, self._sh1
            for c in range(Cn):
                x = minP[src[c]] * sh[c]
                msent[c] = x
                mring[base + c] = x
                mst[c] = mst[c] + x
                x = mring[((ptr - lag[c]) % M) * Cn + c]  # sent lag steps ago (lag 0: now)
                marr[c] = x
                mrt[c] = mrt[c] + x
                if x - x != 0.0:
                    finite = False
        else:
            np.dot(self._inP, self._Sm, out=self._sent)
            for c in range(Cn):
                x = msent[c]
                mring[base + c] = x
                mst[c] = mst[c] + x
                x = mring[((ptr - lag[c]) % M) * Cn + c]
                marr[c] = x
                mrt[c] = mrt[c] + x
        # arrP = arr @ Dm: arrivals >= +0; with every one finite and at most two channels into a
        # port, its sum is a + b (commutative) plus exact +0 terms, in any order: taken directly
        into = self._into1
        if finite and into is not None:
            for p in range(P):
                s = 0.0
                for c in into[p]:
                    s = s + marr[c]
                mHp[p] = mHp[p] + s
        else:
            np.dot(self._arrT, self._Dm, out=self._arrP)
            marrP = self._marrP
            for p in range(P):
                mHp[p] = mHp[p] + marrP[p]
        mptr[0] = (ptr + 1) % M

    def _commit1(self, pv: memoryview, nv: memoryview, k: int, corrected: bool, fresh: bool) -> None:
        """:meth:`_commit` on floats; ``fresh``: the works last read (by the check that ended the
        step's corrections) are those of the rows as they are, the same numbers :meth:`_works`
        would compute again (the array path reads them twice)."""
        P, mE, mD, mwp, mwpc = self.P, self._mE, self._mD, self._mwp, self._mwpc
        mdU = self._mdU
        if corrected:
            if not fresh:
                self._works1(pv, nv)
            U, U0, dx, wd = self._sU, self._sU0, self._sdx, self._swd
            for i in range(self.n):
                du = U[i] - U0[i]
                mdU[i] = du
                wd[i] = -(du * dx[i])
            self._portsum1(mwpc, self._wpc)
        else:
            for i in range(self.n):
                mdU[i] = 0.0  # (the array path's _dU holds the zeros its first proposal wrote)
            for p in range(P):
                mwpc[p] = 0.0
        tot = 0.0
        for p in range(P):
            wp = mwp[p]
            mE[p] = mE[p] + wp
            tot += wp
        emin, lmin, dpeak, active, _, steps = self._mstat
        if self.per_port:
            self._route1()
            mHp, cap, H = self._mHp, self.spec.capacity, 0.0
            tank = self.kind == "tank"
            for p in range(P):
                h = mHp[p]
                if tank:  # overflow of a full tank: dissipated at its port
                    o = h - cap
                    o = o if (o > 0.0 or o != o) else 0.0
                    h = h - o
                    mHp[p] = h
                    mD[p] = mD[p] + o
                else:
                    mD[p] = mD[p] + mwpc[p]
                H += h
            self._mH[0] = H
            mlev = self._mlevmin
            for p in range(P):
                m, h = mlev[p], mHp[p]
                mlev[p] = m if (m < h or m != m) else h
            m = lmin[0]
            lmin[0] = m if (m < H or m != m) else H
        elif self.kind == "tank":
            H = self._mH[0] + tot
            t = H - self.spec.capacity
            t = t if (t > 0.0 or t != t) else 0.0  # overflow of a full tank: dissipated
            H = H - t
            self._mH[0] = H
            w, s = self._sw, 0.0
            for p in range(P):
                x = mwp[p]
                x = x if (x > 0.0 or x != x) else 0.0
                w[p] = x
                s += x
            s = s if (s > 1e-300 or s != s) else 1e-300
            for p in range(P):
                mD[p] = mD[p] + w[p] / s * t
            m = lmin[0]
            lmin[0] = m if (m < H or m != m) else H
        else:
            for p in range(P):
                mD[p] = mD[p] + mwpc[p]
        tot = 0.0
        for e in mE:
            tot += e
        m = emin[0]
        emin[0] = m if (m < tot or m != m) else tot
        need = self._sneed
        active[0] += need
        malpha = self._malpha
        m = malpha[0]
        for p in range(1, P):
            a = malpha[p]
            m = m if (m > a or m != m) else a
        a = dpeak[0]
        dpeak[0] = a if (a > m or a != a) else m
        steps[0] = k + 1
        if self.record and k < self.record:
            rE, rD, rdamp, rref, ract, rlev = self._mrec
            n = self.n
            rE[(k + 1) * P : (k + 2) * P] = mE
            rD[(k + 1) * P : (k + 2) * P] = mD
            rdamp[k * P : (k + 1) * P] = malpha
            rref[k * n : (k + 1) * n] = mdU
            ract[k] = need
            rlev[k + 1] = self._mH[0]
            if self.per_port:
                self._mrecP[(k + 1) * P : (k + 2) * P] = self._mHp

    def _step1(self, prev: np.ndarray, nxt: np.ndarray, k: int, restep: Callable[[int], None]) -> None:
        """:meth:`step` on the scalar path."""
        pv, nv = memoryview(prev), memoryview(nxt)
        propose, zero = (
            (self._propose_ports1, self._zero_ports1) if self.per_port else (self._propose1, self._zero1)
        )
        corrected = propose(pv, nv, True)
        fresh = True  # whether the last works read were those of the rows as they are now
        if corrected:
            restep(k)
            for _ in range(_REFINE):
                if not propose(pv, nv, False):
                    break
                restep(k)
            else:
                fresh = not zero(pv, nv)
                if not fresh:
                    restep(k)
        self._commit1(pv, nv, k, corrected, fresh)

    # ------------------------------------------------------------------ the per-step path
    def step(self, prev: np.ndarray, nxt: np.ndarray, k: int, restep: Callable[[int], None]) -> None:
        """Guard step ``k``: ``prev`` and ``nxt`` the ``(S, width)`` rows at ``t_k`` and ``t_{k+1}``
        (the devices already stepped with the law's ``U_k``). When a correction is needed it is added
        to the row's forces and ``restep(k)`` steps the devices again from ``prev``; then the step's
        exact works are booked. Allocates nothing."""
        if self.fast:
            return self._step1(prev, nxt, k, restep)
        propose, zero = (
            (self._propose_ports, self._zero_ports) if self.per_port else (self._propose, self._zero)
        )
        corrected = propose(prev, nxt, True)
        if corrected:
            restep(k)
            for _ in range(_REFINE):  # a mobility that is not constant: correct the residual
                if not propose(prev, nxt, False):
                    break
                restep(k)
            else:
                if zero(prev, nxt):
                    restep(k)
        self._commit(prev, nxt, k, corrected)

    def _zero(self, prev: np.ndarray, nxt: np.ndarray) -> bool:
        """Last resort where a deficit beyond :data:`_RESIDUAL` is left: no force at all from the law
        in this step (no work, exactly); whether any sample needed it."""
        if not self._propose_check(prev, nxt):
            return False
        need, du = self._need2, self._du
        np.negative(self._U, out=du)
        du[~need] = 0.0
        np.add(self._dU, du, out=self._dU)
        self.zeroed_steps += need
        nxt[:, self._ucol] += du
        nxt[:, self._qcol] += du
        self._saturate(nxt)
        return True

    def _saturate(self, nxt: np.ndarray) -> None:
        """Clip the applied force of every motor-driven port DOF of ``nxt`` to the motor's limit in
        force (the hardware stage clipped the law's demand; a correction added after it must not
        leave the limit either)."""
        if self._limits is None:
            return
        sq, sf, sl, sn, over = self._sq, self._sf, self._sl, self._sn, self._over
        nxt.take(self._sat_f, axis=1, out=sf)
        nxt.take(self._sat_q, axis=1, out=sq)
        np.subtract(sq, sf, out=sq)  # the applied law force (qfrc = U + f)
        self._limits.take(self._sat_a, axis=1, out=sl)
        np.abs(sq, out=sn)
        np.greater(sn, sl, out=over)
        if not over.any():  # (untouched otherwise: not even rounded by the subtraction)
            return
        np.negative(sl, out=sn)
        np.maximum(sq, sn, out=sq)
        np.minimum(sq, sl, out=sq)
        np.add(sq, sf, out=sq)
        nxt.take(self._sat_q, axis=1, out=sn)
        np.copyto(sn, sq, where=over)
        nxt[:, self._sat_q] = sn

    def _propose_check(self, prev: np.ndarray, nxt: np.ndarray) -> bool:
        """Whether a deficit beyond :data:`_RESIDUAL` is left (into ``_need2``)."""
        self._works(prev, nxt)
        pre = self._pre
        self._wp.sum(axis=1, out=self._a)
        if self.kind == "tdpa":
            self.E.sum(axis=1, out=pre)
            np.add(pre, self._a, out=pre)
        else:
            np.add(self.H, self._a, out=pre)
        np.less(pre, _NEG_RESIDUAL, out=self._need2)
        return bool(self._need2.any())

    def _works(self, prev: np.ndarray, nxt: np.ndarray) -> None:
        """``U``, ``dx``, the per-DOF works ``wd = -U dx`` and per port ``wp`` of the row pair."""
        prev.take(self._xcol, axis=1, out=self._x0)
        nxt.take(self._xcol, axis=1, out=self._x1)
        np.subtract(self._x1, self._x0, out=self._dx)
        nxt.take(self._qcol, axis=1, out=self._U)  # the applied law force: qfrc = U + f on a port joint
        nxt.take(self._fcol, axis=1, out=self._wd)  # (what a hardware stage let through, not the demand)
        np.subtract(self._U, self._wd, out=self._U)
        np.multiply(self._U, self._dx, out=self._wd)
        np.negative(self._wd, out=self._wd)
        np.dot(self._wd, self._portsT, out=self._wp)

    def _propose(self, prev: np.ndarray, nxt: np.ndarray, first: bool) -> bool:
        """Add a correction to the forces of ``nxt`` where the step would leave a deficit (the first
        call: any; a refinement: beyond :data:`_RESIDUAL`); whether one was added."""
        self._propose_check(prev, nxt)
        pre, need = self._pre, self._need2
        if first:
            np.less(pre, 0.0, out=need)
        if first:
            self._dU.fill(0.0)
            self.alpha.fill(0.0)
            np.copyto(self._need, need)
            np.copyto(self._U0, self._U)
        if not need.any():
            return False
        d, dt = self._d, self.dt
        if self.kind == "tdpa":
            w = self._wts
            if self.spec.rule == "output":
                np.negative(self._wp, out=w)
                np.maximum(w, 0.0, out=w)
                w.sum(axis=1, out=self._tmp)
                w[self._tmp <= 0.0] = 1.0  # nothing flows out: equal damping at every port
            else:
                w[:] = 1.0
            w.take(self._port_of, axis=1, out=d)
            np.multiply(d, self._dx, out=d)
            np.multiply(d, 1.0 / dt, out=d)  # d = w_p v_{k+1}: the damper's direction
        else:
            d[:] = self._U
        np.matmul(self._Y, d[:, :, None], out=self._Yd)
        Yd = self._Yd[:, :, 0]
        b, c, tmp = self._b, self._c, self._tmp
        tn = self._tn
        np.multiply(self._U, Yd, out=tn)
        tn.sum(axis=1, out=b)
        np.multiply(b, dt, out=b)
        np.multiply(d, self._dx, out=tn)
        tn.sum(axis=1, out=tmp)
        np.add(b, tmp, out=b)
        np.multiply(d, Yd, out=tn)
        tn.sum(axis=1, out=c)
        np.multiply(c, -dt, out=c)
        # smallest root of pre + b lam + c lam^2 = 0 (pre < 0, c <= 0): -2 pre / (b + sqrt(b^2 - 4 c pre))
        lam = self._lam
        np.multiply(c, pre, out=tmp)
        np.multiply(tmp, -4.0, out=tmp)
        np.multiply(b, b, out=self._bb)
        np.add(tmp, self._bb, out=tmp)
        noroot = tmp < 0.0  # the deficit exceeds what this direction can dissipate in one step
        np.maximum(tmp, 0.0, out=tmp)
        np.sqrt(tmp, out=tmp)
        np.add(tmp, b, out=tmp)
        np.multiply(pre, -2.0, out=lam)
        np.divide(lam, tmp, out=lam, where=tmp > 0.0)
        if noroot.any():  # then the vertex -b / 2c: the most it can (the rest is carried)
            np.divide(b, -2.0 * c, out=lam, where=noroot & (c < 0.0))
        lam[~need | (tmp <= 0.0) | (lam < 0.0)] = 0.0
        if self.kind == "tank":
            np.minimum(lam, 1.0, out=lam)
        du = self._du
        np.multiply(d, lam[:, None], out=du)
        np.negative(du, out=du)
        np.add(self._dU, du, out=self._dU)
        if self.kind == "tdpa":
            np.multiply(self._wts, lam[:, None], out=self._wts)
            np.add(self.alpha, self._wts, out=self.alpha)
        else:  # the refused fraction of the requested force
            np.subtract(1.0, self.alpha[:, :1], out=self._tmp[:, None])
            np.multiply(self._tmp[:, None], 1.0 - lam[:, None], out=self._tmp[:, None])
            np.subtract(1.0, self._tmp[:, None], out=self.alpha)
        ucol, qcol = self._ucol, self._qcol
        nxt[:, ucol] += du
        nxt[:, qcol] += du
        self._saturate(nxt)
        return True

    # ------------------------------------------------------------------ per-port budgets
    def _check_ports(self, prev: np.ndarray, nxt: np.ndarray) -> bool:
        """Per port, whether its budget would be left below ``-``:data:`_RESIDUAL` (into ``_need2P``)."""
        self._works(prev, nxt)
        np.add(self.Hp, self._wp, out=self._preP)
        np.less(self._preP, _NEG_RESIDUAL, out=self._need2P)
        return bool(self._need2P.any())

    def _propose_ports(self, prev: np.ndarray, nxt: np.ndarray, first: bool) -> bool:
        """:meth:`_propose` with a budget per port: each port that would emit more than its budget
        holds is corrected at that port alone (the receiver), by its own quadratic."""
        self._check_ports(prev, nxt)
        pre, need = self._preP, self._need2P
        if first:
            np.less(pre, 0.0, out=need)
            self._dU.fill(0.0)
            self.alpha.fill(0.0)
            np.copyto(self._needP, need)
            need.any(axis=1, out=self._need)
            np.copyto(self._U0, self._U)
        if not need.any():
            return False
        d, dt, needD = self._d, self.dt, self._needD
        if self.kind == "tdpa":
            np.multiply(self._dx, 1.0 / dt, out=d)  # the damper's direction: v_{k+1} at the port
        else:
            np.copyto(d, self._U)  # the tank scales the port's force
        need.take(self._port_of, axis=1, out=needD)
        np.multiply(d, needD, out=d)
        np.matmul(self._Ybd, d[:, :, None], out=self._Yd)
        Yd, tn = self._Yd[:, :, 0], self._tn
        b, c, tmp, lam = self._bP, self._cP, self._tP, self._lamP
        np.multiply(self._U, Yd, out=tn)
        np.dot(tn, self._portsT, out=b)
        np.multiply(b, dt, out=b)
        np.multiply(d, self._dx, out=tn)
        np.dot(tn, self._portsT, out=tmp)
        np.add(b, tmp, out=b)
        np.multiply(d, Yd, out=tn)
        np.dot(tn, self._portsT, out=c)
        np.multiply(c, -dt, out=c)
        np.multiply(c, pre, out=tmp)  # the smallest root, as in _propose, per port
        np.multiply(tmp, -4.0, out=tmp)
        np.multiply(b, b, out=self._bbP)
        np.add(tmp, self._bbP, out=tmp)
        noroot = tmp < 0.0
        np.maximum(tmp, 0.0, out=tmp)
        np.sqrt(tmp, out=tmp)
        np.add(tmp, b, out=tmp)
        np.multiply(pre, -2.0, out=lam)
        np.divide(lam, tmp, out=lam, where=tmp > 0.0)
        if noroot.any():
            np.divide(b, -2.0 * c, out=lam, where=noroot & (c < 0.0))
        lam[~need | (tmp <= 0.0) | (lam < 0.0)] = 0.0
        if self.kind == "tank":
            np.minimum(lam, 1.0, out=lam)
            np.subtract(1.0, self.alpha, out=tmp)  # the refused fraction of the requested force
            np.subtract(1.0, lam, out=self._bbP)
            np.multiply(tmp, self._bbP, out=tmp)
            np.subtract(1.0, tmp, out=self.alpha)
        else:
            np.add(self.alpha, lam, out=self.alpha)  # the damping added at each port
        du = self._du
        lam.take(self._port_of, axis=1, out=self._lamD)
        np.multiply(d, self._lamD, out=du)
        np.negative(du, out=du)
        np.add(self._dU, du, out=self._dU)
        nxt[:, self._ucol] += du
        nxt[:, self._qcol] += du
        self._saturate(nxt)
        return True

    def _zero_ports(self, prev: np.ndarray, nxt: np.ndarray) -> bool:
        """:meth:`_zero` per port: the ports still beyond their budget get no force from the law."""
        if not self._check_ports(prev, nxt):
            return False
        needD, du = self._needD, self._du
        self._need2P.take(self._port_of, axis=1, out=needD)
        np.negative(self._U, out=du)
        np.multiply(du, needD, out=du)
        np.add(self._dU, du, out=self._dU)
        self.zeroed_steps += self._need2P.any(axis=1)
        nxt[:, self._ucol] += du
        nxt[:, self._qcol] += du
        return True

    def _route(self) -> None:
        """Book the step's works into the per-port budgets: a port draws what it emits from its own
        budget, keeps its share of what it takes in, and sends the other shares into its channels,
        where they arrive after the channel's delay (a ring of sent energies)."""
        wp, inP, outP, Hp = self._wp, self._inP, self._outP, self.Hp
        np.maximum(wp, 0.0, out=inP)
        np.minimum(wp, 0.0, out=outP)
        np.add(Hp, outP, out=Hp)
        Cn = self._chan.size
        if not Cn:
            np.add(Hp, inP, out=Hp)
            return
        if self._forward:  # a fraction of the budget not used moves on, shared as the input is
            np.maximum(Hp, 0.0, out=outP)
            np.multiply(outP, self._forward, out=outP)
            np.subtract(Hp, outP, out=Hp)
            np.add(inP, outP, out=inP)
        np.multiply(inP, self._keep, out=outP)
        np.add(Hp, outP, out=Hp)
        np.dot(inP, self._Sm, out=self._sent)
        M, ptr = self._M, int(self._ptr[0])
        self._ring[ptr * Cn : (ptr + 1) * Cn] = self._sent.T
        np.add(self.sent_total, self._sent, out=self.sent_total)
        np.subtract(ptr, self.channels.lag, out=self._fidx)  # sent lag steps ago (lag 0: now)
        np.mod(self._fidx, M, out=self._fidx)
        np.multiply(self._fidx, Cn, out=self._fidx)
        np.add(self._fidx, self._chan, out=self._fidx)
        self._ring.take(self._fidx, axis=0, out=self._arr)
        np.dot(self._arr.T, self._Dm, out=self._arrP)
        np.add(Hp, self._arrP, out=Hp)
        np.add(self.received_total, self._arr.T, out=self.received_total)
        self._ptr[0] = (ptr + 1) % M

    def _commit(self, prev: np.ndarray, nxt: np.ndarray, k: int, corrected: bool) -> None:
        if corrected:  # else the works of the nominal step, read by _propose, are the step's
            self._works(prev, nxt)  # the exact works of the forces applied over the actual motion
            np.subtract(self._U, self._U0, out=self._dU)  # the correction as applied (after saturation)
            np.multiply(self._dU, self._dx, out=self._wd)
            np.negative(self._wd, out=self._wd)
            np.dot(self._wd, self._portsT, out=self._wpc)  # what the guard's own force absorbed
        else:
            self._wpc.fill(0.0)
        np.add(self.E, self._wp, out=self.E)
        tot = self._tot
        self._wp.sum(axis=1, out=tot)
        if self.per_port:
            self._route()
            if self.kind == "tank":  # overflow of a full tank: dissipated at its port
                np.subtract(self.Hp, self.spec.capacity, out=self._outP)
                np.maximum(self._outP, 0.0, out=self._outP)
                np.subtract(self.Hp, self._outP, out=self.Hp)
                np.add(self.D, self._outP, out=self.D)
            else:
                np.add(self.D, self._wpc, out=self.D)
            self.Hp.sum(axis=1, out=self.H)
            np.minimum(self.levels_min, self.Hp, out=self.levels_min)
            np.minimum(self.level_min, self.H, out=self.level_min)
        elif self.kind == "tank":
            np.add(self.H, tot, out=self.H)
            np.subtract(self.H, self.spec.capacity, out=tot)
            np.maximum(tot, 0.0, out=tot)  # overflow of a full tank: dissipated
            np.subtract(self.H, tot, out=self.H)
            w = self._wts  # credited to the ports that brought energy in, in proportion
            np.maximum(self._wp, 0.0, out=w)
            w.sum(axis=1, out=self._tmp)
            np.maximum(self._tmp, 1e-300, out=self._tmp)
            np.divide(w, self._tmp[:, None], out=w)
            np.multiply(w, tot[:, None], out=w)
            np.add(self.D, w, out=self.D)
            np.minimum(self.level_min, self.H, out=self.level_min)
        else:
            np.add(self.D, self._wpc, out=self.D)
        self.E.sum(axis=1, out=tot)
        np.minimum(self.energy_min, tot, out=self.energy_min)
        self.active_steps += self._need
        self.alpha.max(axis=1, out=tot)
        np.maximum(self.damping_peak, tot, out=self.damping_peak)
        self._steps[0] = k + 1
        if self.record and k < self.record:
            self._energy[k + 1] = self.E
            self._dissipated[k + 1] = self.D
            self._damping[k] = self.alpha
            self._refused[k] = self._dU
            self._active[k] = self._need
            self._level[k + 1] = self.H
            if self.per_port:
                self._levels[k + 1] = self.Hp

    # ------------------------------------------------------------------ results
    def log(self, K: int, sample: int = 0) -> GuardLog:
        """The per-step series of the first ``K`` steps of ``sample`` (needs ``record >= K``)."""
        if K > self.record:
            raise ValueError("guard: the series of that many steps were not kept")
        return GuardLog(
            type=self.kind,
            energy=self._energy[: K + 1, sample].copy(),
            dissipated=self._dissipated[: K + 1, sample].copy(),
            damping=self._damping[:K, sample].copy(),
            level=self._level[: K + 1, sample].copy() if self.kind == "tank" or self.per_port else None,
            refused=self._refused[:K, sample].copy(),
            active=self._active[:K, sample].copy(),
            zeroed=int(self.zeroed_steps[sample]),
            form=self.form,
            levels=self._levels[: K + 1, sample].copy() if self.per_port else None,
            channel_names=self.channels.names if self.per_port else (),
            sent=self.sent_total[sample].copy() if self.per_port else np.zeros(0),
            received=self.received_total[sample].copy() if self.per_port else np.zeros(0),
        )

    def stats(self, sample: int) -> dict[str, Any]:
        """Running statistics of ``sample`` (the batch's guard summary)."""
        steps = max(int(self._steps[0]), 1)
        out: dict[str, Any] = {
            "type": self.kind,
            "form": self.form,
            "observed_energy_min": float(self.energy_min[sample]),
            "observed_energy_final": float(self.E[sample].sum()),
            "dissipated": float(self.D[sample].sum()),
            "active_fraction": float(self.active_steps[sample]) / steps,
            "damping_peak": float(self.damping_peak[sample]),
            "zeroed_steps": int(self.zeroed_steps[sample]),
        }
        if self.kind == "tank" or self.per_port:
            out["level_min"] = float(self.level_min[sample])
            out["level_final"] = float(self.H[sample])
        if self.per_port:
            names = self.channels.names
            out["channels"] = {
                name: {
                    "sent": float(self.sent_total[sample, c]),
                    "received": float(self.received_total[sample, c]),
                }
                for c, name in enumerate(names)
            }
        return out


def make_guard(
    plans: Sequence[StepPlan], record: int = 0, hardware: HardwareStage | None = None
) -> Guard | None:
    """The guard the plans' scenario asks for (``[guard]``), or ``None`` (``hardware``: the loop's
    hardware stage, see :class:`Guard`).

    Raises
    ------
    UserError
        The samples ask for different guards, or the scenario has site ports.
    """
    spec = plans[0].system.scenario.guard
    if any(p.system.scenario.guard != spec for p in plans):
        raise UserError("guard: every sample of a batch must use the same guard")
    return Guard(plans, spec, record, hardware) if spec.type in ("tdpa", "tank") else None
