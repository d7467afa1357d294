"""Wave variables (Niemeyer and Slotine) on a law's delayed channels: ``[guard] type = "wave"``.

The laws of this project delay *measurements*: robot ``r``'s force reads robot ``q``'s position and
velocity of ``T`` seconds ago through a term ``Kx x_q(t - T) + Kv v_q(t - T)``. A delayed power
variable of that kind is what makes a delayed coupling generate energy (beyond ``T*`` the PEB
diverges). The wave guard replaces every delayed measurement by a wave channel, a block of its own
in the loop (:meth:`WaveBlock.step`, before the law's fused map), and leaves the law's matrices as
they are.

The channel of a robot pair
---------------------------
For each pair ``{r, q}`` joined by delayed terms, two *channel ends*: end ``A_rq`` at ``r`` stands
where ``r``'s law read ``q``'s delayed signals, and end ``A_qr`` at ``q`` likewise. The law reads
the end's state instead, ``Kx x_A + Kv v_A`` (the same gains), which makes the term the spring-damper
``Kx (x_A - x_r) + Kv (v_A - v_r)`` between the robot and its end plus a local part: the force on the
end is ``F_A = -(Kx (x_A - x_r) + Kv (v_A - v_r))``. The two ends are joined by a lossless wave
line with impedance ``b`` (N s/m or N m s/rad, per DOF): at each end, with ``F_A`` the force the
coupling puts on the end and ``v_A`` its velocity,

``s = (b v_A + F_A) / sqrt(2 b)``  (sent),   ``a = (b v_A - F_A) / sqrt(2 b)``  (arrived),

and the wave sent by one end arrives at the other after the delay of that direction's signals.
Both ends are in admittance causality (force in, velocity out): given the arrived ``a``, the end's
velocity solves ``(b I + Kv) v_A = sqrt(2 b) a - Kx (x_A - x_r) + Kv v_r`` (no algebraic loop across
the channel; the end is massless), and its position is integrated, ``x_A[k+1] = x_A[k] + dt v_A[k]``
(a wave channel transmits velocity, so the ends may drift apart in position: the classic limit).
In steady state the two ends move together and ``F_A`` of one end is minus the other's: the channel
is a rigid rod that takes ``2 T`` to answer.

Energy
------
The power into the channel at an end is ``F_A . v_A = (|s|^2 - |a|^2) / 2`` exactly (the two
transforms), so with ``sent = dt sum |s|^2 / 2`` and ``received = dt sum |a|^2 / 2`` over both ends,
``sent - received - stored = 0`` (``stored``: ``dt / 2`` times the squared waves in transit) for any
delay: the channel is lossless, whatever ``T``. The *channel energy* ``dt sum F_A . v_A`` (what the
couplings put into the line, computed from the forces and velocities, not from the waves) equals
``sent - received`` (tested to rounding). The sampled spring-dampers between the robots and their
ends are not made passive by the waves (Colgate's ``K dt / 2 < B`` limit of a sampled coupling is
the law's own): the wave guard removes the delay's energy, not the sampling's.

Requirements (one-line errors otherwise): a law with delayed terms, each static (no internal
states) with no force feedthrough, joining two ports of the same size, with symmetric positive
semidefinite position and velocity gains (a passive spring-damper between the robot and its end);
no velocity filter in the law; ``b > 0``.

Vectorized over ``S`` samples of one layout; nothing is allocated per step. (The batch refuses
delayed laws, so only the single run steps it today.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from teleop.errors import UserError
from teleop.guards import GuardSpec
from teleop.sim.plan import StepPlan

__all__ = ["WaveBlock", "WaveLog", "make_wave"]

_PSD_TOL = 1e-9
"""Relative tolerance of the symmetric positive semidefinite check of a delayed term's gains."""


@dataclass(frozen=True)
class WaveLog:
    """What the wave channels did over ``K`` steps of one run.

    Attributes
    ----------
    impedance
        The wave impedance ``b``.
    channels
        ``"r <-> q"`` per robot pair (the scenario's port names).
    energy
        ``(K + 1, C)``: the channel energy per pair, ``dt sum F_A . v_A`` over its two ends (J).
    stored
        ``(K + 1, C)``: the energy in transit per pair (J).
    sent, received
        ``(C,)``: ``dt sum |s|^2 / 2`` and ``dt sum |a|^2 / 2`` over the run, per pair (J).
    """

    impedance: float
    channels: tuple[str, ...]
    energy: np.ndarray
    stored: np.ndarray
    sent: np.ndarray
    received: np.ndarray

    @property
    def balance(self) -> np.ndarray:
        """``(C,)``: ``sent - received - stored`` at the end of the run (zero to rounding)."""
        return self.sent - self.received - self.stored[-1]


class WaveBlock:
    """The wave channels of ``S`` samples of one layout (see the module docstring).

    Parameters
    ----------
    plans
        One compiled plan per sample (the single run: one).
    spec
        The guard's parameters (``type = "wave"``, ``impedance``).
    record
        Steps to keep per-step series for (``0``: totals only).

    Raises
    ------
    UserError
        No delayed term, or a delayed term the block cannot carry (see the module docstring).
    """

    def __init__(self, plans: Sequence[StepPlan], spec: GuardSpec, record: int = 0) -> None:
        first = plans[0]
        law, dt, sizes = first.system.law, first.dt, tuple(first.port_sizes)
        if not first.delays:
            raise UserError("guard: wave variables need a law with delayed channels (controller.delay > 0)")
        if tuple(law.ports) != sizes:
            raise UserError("guard: wave variables need one law robot per port, of the port's size")
        if law.velocity_cutoff is not None:
            raise UserError(
                "guard: wave variables read the ends' velocities unfiltered (no controller.velocity_cutoff)"
            )
        b = float(spec.impedance)
        self.b, self.dt, S = b, dt, len(plans)
        self.S = S
        r2b = np.sqrt(2.0 * b)
        self._r2b = r2b
        off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        lags = {d.lag: i for i, d in enumerate(first.delays)}
        # the ends: one per delayed term (dst r reads src q); each with its partner at q
        ends: list[dict] = []
        for t in law.terms:
            if t.delay <= 0:
                continue
            if len(t.dst) != 1 or len(t.src) != 1:
                raise UserError(f"guard: wave: the delayed term {t.name!r} joins more than two robots")
            if t.a.size:
                raise UserError(f"guard: wave: the delayed term {t.name!r} has internal states (a filter)")
            (r,), (q,) = t.dst, t.src
            m = sizes[q]
            if sizes[r] != m:
                raise UserError(f"guard: wave: the delayed term {t.name!r} joins ports of different sizes")
            kx, kv, kf = t.d[:, :m], t.d[:, m : 2 * m], t.d[:, 2 * m :]
            if np.any(kf):
                raise UserError(f"guard: wave: the delayed term {t.name!r} feeds a force through the delay")
            for name, k in (("position", kx), ("velocity", kv)):
                scale = max(1.0, float(np.abs(k).max()))
                if (
                    not np.allclose(k, k.T, atol=_PSD_TOL * scale)
                    or np.linalg.eigvalsh(k).min() < -_PSD_TOL * scale
                ):
                    raise UserError(
                        f"guard: wave: the {name} gain of the delayed term {t.name!r} is not symmetric "
                        "positive semidefinite (no passive spring-damper to the channel's end)"
                    )
            lag = int(round(t.delay / dt))
            if any(e["r"] == r and e["q"] == q for e in ends):
                raise UserError(f"guard: wave: two delayed terms read robot {q} at robot {r}")
            ends.append({"r": r, "q": q, "kx": kx, "kv": kv, "lag": lag, "group": lags[lag]})
        # a one-way coupling gets a partner end without a coupling (it reflects the waves)
        for e in list(ends):
            if not any(o["r"] == e["q"] and o["q"] == e["r"] for o in ends):
                z = np.zeros_like(e["kx"])
                ends.append({"r": e["q"], "q": e["r"], "kx": z, "kv": z, "lag": e["lag"], "group": None})
        names = first.port_names
        pairs = sorted({tuple(sorted((e["r"], e["q"]))) for e in ends})
        self.channels = tuple(f"{names[i]} <-> {names[j]}" for i, j in pairs)
        for e in ends:
            e["pair"] = pairs.index(tuple(sorted((e["r"], e["q"]))))
            e["partner"] = next(i for i, o in enumerate(ends) if o["r"] == e["q"] and o["q"] == e["r"])
        self._ends = ends
        E, C, n = len(ends), len(pairs), first.n
        m = max(sizes[e["r"]] for e in ends)
        self.E, self.C, self.m = E, C, m
        # per end (padded to m DOFs; a padded DOF has no gain and reads a zero column): the law's port
        # DOFs of its robot r and of the robot q it stands for, and its gains (E, m, m)
        gr, gq = np.full((E, m), n, dtype=np.intp), np.full((E, m), n, dtype=np.intp)
        kx, kv, minv = np.zeros((E, m, m)), np.zeros((E, m, m)), np.zeros((E, m, m))
        for i, e in enumerate(ends):
            d = sizes[e["r"]]
            gr[i, :d] = np.arange(off[e["r"]], off[e["r"] + 1])
            gq[i, :d] = np.arange(off[e["q"]], off[e["q"] + 1])
            kx[i, :d, :d], kv[i, :d, :d] = e["kx"], e["kv"]
            minv[i] = np.linalg.inv(b * np.eye(m) + kv[i])
        self._gr, self._gq, self._kx, self._kv, self._minv = gr, gq, kx, kv, minv
        # the law's delayed lines: per group, the map from the ends' contributions (E m) to its n DOFs
        groups = len(first.delays)
        self._scatter = np.zeros((groups, n, E * m))
        for i, e in enumerate(ends):
            if e["group"] is not None:
                for a in range(sizes[e["r"]]):
                    self._scatter[e["group"], gr[i, a], i * m + a] = 1.0
        self._pair = np.zeros((C, E))
        self._pair[[e["pair"] for e in ends], np.arange(E)] = 1.0
        cols = first.columns
        self._lines = [d.line for d in first.delays]
        self._xsel, self._vsel = cols.sensed_x, cols.sensed_v
        self._xcol = np.asarray(first.xcol, dtype=np.intp)
        self._vcol = np.asarray(first.vcol, dtype=np.intp)
        self._xoff = np.asarray(first.xoff, dtype=float)
        # the waves in transit: one ring of L slots holding every end's sent wave of each step; end e
        # reads its partner's wave of lag(e) steps ago (L = the largest lag, so no slot is reused early)
        L = max(e["lag"] for e in ends)
        self._L = L
        self._lag = np.array([e["lag"] for e in ends], dtype=np.intp)
        self._partner = np.array([e["partner"] for e in ends], dtype=np.intp)
        self._lagp = self._lag[self._partner]  # how long what end e sends stays in transit
        z = np.zeros
        self._ring = z((L * E, m, S))
        self._ridx = np.zeros(E, dtype=np.intp)
        self._age = np.zeros(L, dtype=np.intp)
        self._live = np.zeros((L, E))  # slots in transit, per end (for the stored energy)
        self._live_age = (np.arange(L)[:, None] < self._lagp[None, :]).astype(float)
        self._slots = np.arange(L, dtype=np.intp)
        self._xT, self._vT = z((n + 1, S)), z((n + 1, S))  # the law's x and v, a zero row for pads
        self._x, self._v = z((S, n)), z((S, n))
        self._xr, self._vr = z((E, m, S)), z((E, m, S))
        self._xa, self._va, self._f = z((E, m, S)), z((E, m, S)), z((E, m, S))
        self._t1, self._t2, self._arr = z((E, m, S)), z((E, m, S)), z((E, m, S))
        self._line = z((n, S))
        self._pe, self._pc, self._ps = z((E, S)), z((C, S)), z((L, E, S))
        self.energy, self.sent, self.received = z((C, S)), z((C, S)), z((C, S))
        self._stored = z((C, S))
        self._k = np.zeros(1, dtype=np.intp)
        self.record = int(record)
        if self.record:
            self._energy_k, self._stored_k = z((self.record + 1, C, S)), z((self.record + 1, C, S))

    def reset(self, rows: np.ndarray) -> None:
        """Back to the start from the ``(S, width)`` rows of step 0: empty lines, each end at the
        position the law read (the delayed robot's position at the start), at rest."""
        self._read(rows)
        self._xT.take(self._gq, axis=0, out=self._xa)
        for a in (self._va, self._ring, self.energy, self.sent, self.received, self._stored):
            a[...] = 0.0
        self._k[0] = 0
        if self.record:
            self._energy_k[0] = 0.0
            self._stored_k[0] = 0.0

    def _read(self, rows: np.ndarray) -> None:
        """The port positions and velocities the law reads in ``rows`` (sensed ones with encoders),
        transposed into ``_xT``, ``_vT`` (``(n + 1, S)``, the last row zero)."""
        x, v = self._x, self._v
        if self._xsel is not None:
            np.copyto(x, rows[:, self._xsel])
            np.copyto(v, rows[:, self._vsel])
        else:
            rows.take(self._xcol, axis=1, out=x)
            np.add(x, self._xoff, out=x)
            rows.take(self._vcol, axis=1, out=v)
        self._xT[:-1] = x.T
        self._vT[:-1] = v.T

    def _book(self, waves: np.ndarray, total: np.ndarray) -> None:
        """``total += dt |waves|^2 / 2`` per channel (the waves ``(E, m, S)`` of every channel end; in
        place, in the scratch ``_t2``)."""
        t2 = self._t2
        np.multiply(waves, waves, out=t2)
        t2.sum(axis=1, out=self._pe)
        np.dot(self._pair, self._pe, out=self._pc)
        np.multiply(self._pc, 0.5 * self.dt, out=self._pc)
        np.add(total, self._pc, out=total)

    def step(self, rows: np.ndarray, k: int) -> None:
        """Step ``k``: from the ``(S, width)`` rows of ``t_k`` (after sensing), every end's velocity
        from its arrived wave, the law's delayed lines from the ends' states, the waves sent into the
        lines and the ends' positions advanced. Allocates nothing."""
        self._read(rows)
        dt, r2b, b, E, L = self.dt, self._r2b, self.b, self.E, self._L
        xa, va, f, t1, t2, arr = self._xa, self._va, self._f, self._t1, self._t2, self._arr
        mm = np.matmul
        # the waves arrived: what the partner sent lag(e) steps ago (ring slot (k - lag) mod L)
        ridx = self._ridx
        np.subtract(k, self._lag, out=ridx)
        np.mod(ridx, L, out=ridx)
        np.multiply(ridx, E, out=ridx)
        np.add(ridx, self._partner, out=ridx)
        self._ring.take(ridx, axis=0, out=arr)
        # f0 = -Kx (x_A - x_r) + Kv v_r, then (b I + Kv) v_A = sqrt(2b) a + f0, F_A = f0 - Kv v_A
        self._xT.take(self._gr, axis=0, out=self._xr)
        self._vT.take(self._gr, axis=0, out=self._vr)
        np.subtract(xa, self._xr, out=t1)
        mm(self._kx, t1, out=f)
        np.negative(f, out=f)
        mm(self._kv, self._vr, out=t2)
        np.add(f, t2, out=f)
        np.multiply(arr, r2b, out=t2)
        np.add(t2, f, out=t2)
        mm(self._minv, t2, out=va)
        mm(self._kv, va, out=t2)
        np.subtract(f, t2, out=f)
        # the power into the lines, F_A . v_A dt, per pair
        np.multiply(f, va, out=t2)
        t2.sum(axis=1, out=self._pe)
        np.dot(self._pair, self._pe, out=self._pc)
        np.multiply(self._pc, dt, out=self._pc)
        np.add(self.energy, self._pc, out=self.energy)
        # what the law reads: Kx x_A + Kv v_A, into the delayed line of each term's group
        mm(self._kx, xa, out=t1)
        mm(self._kv, va, out=t2)
        np.add(t1, t2, out=t1)
        flat = t1.reshape(E * self.m, self.S)
        for g, line in enumerate(self._lines):
            np.dot(self._scatter[g], flat, out=self._line)
            rows[:, line] = self._line.T
        # the waves: a arrived and s = (b v_A + F_A) / sqrt(2b) sent (energies dt |.|^2 / 2)
        self._book(arr, self.received)
        np.multiply(va, b, out=t1)
        np.add(t1, f, out=t1)
        np.divide(t1, r2b, out=t1)
        slot = k % L
        self._ring[slot * E : (slot + 1) * E] = t1
        self._book(t1, self.sent)
        # the ends move: x_A[k + 1] = x_A[k] + dt v_A[k]
        np.multiply(va, dt, out=t2)
        np.add(xa, t2, out=xa)
        self._k[0] = k + 1
        if self.record and k < self.record:
            self._energy_k[k + 1] = self.energy
            self._stored_k[k + 1] = self.stored()

    def stored(self) -> np.ndarray:
        """``(C, S)``: the energy in transit per pair, ``dt / 2`` times the squared waves still in the
        lines (each end's last ``lag(partner)`` waves), read from the ring itself (J)."""
        L, E = self._L, self.E
        k = int(self._k[0])  # the slot written j steps before the last write has age j
        np.subtract(k - 1, self._slots, out=self._age)
        np.mod(self._age, L, out=self._age)  # the age of each slot
        self._live_age.take(self._age, axis=0, out=self._live)  # in transit: age < lag(partner)
        r = self._ring.reshape(L, E, self.m, self.S)
        np.einsum("lems,lems,le->es", r, r, self._live, out=self._pe)
        np.dot(self._pair, self._pe, out=self._stored)
        np.multiply(self._stored, 0.5 * self.dt, out=self._stored)
        return self._stored

    def log(self, K: int, sample: int = 0) -> WaveLog:
        """The per-step series of the first ``K`` steps of ``sample`` (needs ``record >= K``)."""
        if K > self.record:
            raise ValueError("wave: the series of that many steps were not kept")
        return WaveLog(
            impedance=self.b,
            channels=self.channels,
            energy=self._energy_k[: K + 1, :, sample].copy(),
            stored=self._stored_k[: K + 1, :, sample].copy(),
            sent=self.sent[:, sample].copy(),
            received=self.received[:, sample].copy(),
        )


def make_wave(plans: Sequence[StepPlan], record: int = 0) -> WaveBlock | None:
    """The wave block the plans' scenario asks for (``[guard] type = "wave"``), or ``None``."""
    spec = plans[0].system.scenario.guard
    return WaveBlock(plans, spec, record) if spec.type == "wave" else None
