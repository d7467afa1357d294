"""Run-time guards in the loop: the TDPA passivity observer and controller (network form) and the energy
tank (two-layer approach), one definition stepped by the single run and the batch alike.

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

Energy tank (Franken, Stramigioli et al. 2011)
-----------------------------------------------
The transparency layer is the law (``U_k`` nominal). The passivity layer holds one tank ``H``
(shared by the ports: the law is one network with one energy budget; without delay this is the
least conservative choice). Energy the law absorbs fills it (up to ``capacity``; the excess is
dissipated), energy it emits is drawn from it, and a step that would take ``H`` below zero is
granted only the fraction ``1 - lambda`` of the requested force, ``lambda`` the smallest value that
leaves ``H = 0`` (``d = U``: ``W(1) = 0``, so the root lies in ``(0, 1]``). The refused force
``lambda U`` is recorded.

Saturation
----------
With a hardware stage that clips the motors (:mod:`teleop.sim.hardware`), the guard reads the
*applied* force (the clipped one: ``U = qfrc - f`` on a port joint), and its correction is clipped
to the limit in force again before the devices are stepped, so the applied force never leaves the
motor's range. A clipped correction dissipates less than asked; the refinements and, at last, the
withheld force (``zeroed``, zero is within every limit) meet the rest. The correction logged
(``refused``) and the energy booked as dissipated are those of the force actually applied.

Allocation
----------
Every array is preallocated for ``S`` samples (the single run is ``S = 1``); a step allocates nothing
(tested with :mod:`tracemalloc`). Site ports (their motion is not the integral of a velocity) are
refused.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from teleop.errors import UserError
from teleop.guards import GuardSpec
from teleop.sim.hardware import HardwareStage
from teleop.sim.linear import device_transition
from teleop.sim.plan import StepPlan

__all__ = ["CAUSALITY", "GuardLog", "Guard", "make_guard", "mobility", "port_causality"]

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
    """

    type: str
    energy: np.ndarray
    dissipated: np.ndarray
    damping: np.ndarray
    level: np.ndarray | None
    refused: np.ndarray
    active: np.ndarray
    zeroed: int = 0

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
        # running statistics (the batch's summary)
        self.energy_min, self.level_min = z(S), np.full(S, spec.initial)
        self.active_steps = np.zeros(S, dtype=np.int64)
        self.zeroed_steps = np.zeros(S, dtype=np.int64)
        self.damping_peak = z(S)
        self._steps = np.zeros(1, dtype=np.int64)
        self.record = int(record)
        K = self.record
        if K:
            self._energy, self._dissipated = z((K + 1, S, P)), z((K + 1, S, P))
            self._damping, self._refused = z((K, S, P)), z((K, S, n))
            self._active = np.zeros((K, S), dtype=bool)
            self._level = np.full((K + 1, S), spec.initial)

    def reset(self) -> None:
        """Back to the start: energies zero, the tank at its initial level."""
        for a in (self.E, self.D, self.alpha, self.energy_min, self.damping_peak):
            a[:] = 0.0
        self.H[:] = self.spec.initial
        self.level_min[:] = self.spec.initial
        self.active_steps[:] = 0
        self.zeroed_steps[:] = 0
        self._steps[0] = 0

    # ------------------------------------------------------------------ the per-step path
    def step(self, prev: np.ndarray, nxt: np.ndarray, k: int, restep: Callable[[int], None]) -> None:
        """Guard step ``k``: ``prev`` and ``nxt`` the ``(S, width)`` rows at ``t_k`` and ``t_{k+1}``
        (the devices already stepped with the law's ``U_k``). When a correction is needed it is added
        to the row's forces and ``restep(k)`` steps the devices again from ``prev``; then the step's
        exact works are booked. Allocates nothing."""
        corrected = self._propose(prev, nxt, True)
        if corrected:
            restep(k)
            for _ in range(_REFINE):  # a mobility that is not constant: correct the residual
                if not self._propose(prev, nxt, False):
                    break
                restep(k)
            else:
                if self._zero(prev, nxt):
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
        if self.kind == "tank":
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
            level=self._level[: K + 1, sample].copy() if self.kind == "tank" else None,
            refused=self._refused[:K, sample].copy(),
            active=self._active[:K, sample].copy(),
            zeroed=int(self.zeroed_steps[sample]),
        )

    def stats(self, sample: int) -> dict[str, float | int | str]:
        """Running statistics of ``sample`` (the batch's guard summary)."""
        steps = max(int(self._steps[0]), 1)
        out: dict[str, float | int | str] = {
            "type": self.kind,
            "observed_energy_min": float(self.energy_min[sample]),
            "observed_energy_final": float(self.E[sample].sum()),
            "dissipated": float(self.D[sample].sum()),
            "active_fraction": float(self.active_steps[sample]) / steps,
            "damping_peak": float(self.damping_peak[sample]),
            "zeroed_steps": int(self.zeroed_steps[sample]),
        }
        if self.kind == "tank":
            out["level_min"] = float(self.level_min[sample])
            out["level_final"] = float(self.H[sample])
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
    return Guard(plans, spec, record, hardware) if spec.active else None
