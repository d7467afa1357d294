"""Batched simulation: one scenario against many sampled operators, environments and gains, in lockstep.

The variants (distributions, draws) and the sweeps over them are :mod:`teleop.study`; loading,
gating and simulating a chunk of variants is :func:`teleop.pipeline.run_variants`.

The batched loop
----------------
Each variant's closed loop is built by :class:`teleop.sim.Simulation` itself (its fused step matrix
``G``, its edited models and its initial row), so nothing of the loop is re-derived here. The ``N``
step matrices are stacked ``(N, R, width)`` and the rows ``(N, width)``; one step for all samples is
one batched ``matmul``, a copy into the ``qfrc_applied`` of every simulation and one
``mujoco.batch.Batch.step`` per device (``set_models`` with each sample's own edited model: the
terminations' mass and damping are armature and joint damping, so they differ per sample, while the
``MjData`` layout is shared). The energies, divergence checks and tracking errors are computed every
:data:`teleop.sim.CHECK_EVERY` steps per sample with the same functions and the same chunking as
:meth:`teleop.sim.Simulation.run`, so each sample's numbers are bit-identical to the run alone
(tested). A diverged sample is frozen (its ``G`` zeroed, its simulation no longer stepped).

Scenarios with delayed channels or site ports use per-step paths of the single simulation that are
not batched here; they are refused (:class:`teleop.errors.UserError`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import mujoco.batch
import numpy as np

from controllers.tracking import desired_position_map
from teleop.energy import accumulate, measured_force, step_work
from teleop.errors import UserError
from teleop.sim import CHECK_EVERY, Simulation
from teleop.system import System

__all__ = ["BatchSimulation"]


# ---------------------------------------------------------------------- the batched loop
@dataclass
class _Stats:
    """Running per-sample summary over the chunks."""

    steps: int = 0
    status: str = "completed"
    message: str | None = None
    energy_min: float = 0.0
    t_energy_min: float = 0.0
    energy_final: float = 0.0
    energy_peak: float = 0.0
    port_min: np.ndarray | None = None
    error_max: float | None = None


class BatchSimulation:
    """``N`` variants of one scenario stepped together (see the module docstring).

    Parameters
    ----------
    systems
        One :class:`teleop.system.System` per sample, all of the same scenario layout (devices, ports,
        law structure); terminations, gains and inputs may differ.
    nthread
        MuJoCo batch threads (0: all CPUs; per-tick stepping is fastest on one here, see the benchmark).

    Raises
    ------
    UserError
        Delayed channels or site ports, or variants whose loops do not share one layout.
    """

    def __init__(self, systems: Sequence[System], nthread: int = 1) -> None:
        if not systems:
            raise UserError("batch: no samples")
        first = Simulation(systems[0])
        if first._delays or any(dv.sites for dv in first._devs):
            raise UserError("batch: delayed channels and site ports are not batched; use teleop run")
        self.N, self.dt, self.n_steps = len(systems), first.dt, first.n_steps
        self.labels, self.P = first.labels, len(systems[0].port_sizes)
        self._R, self._cols = first._R, first._cols
        self._xcol, self._vcol, self._ports = first._xcol, first._vcol, first._ports
        G, rows, inputs, devs = [], [], [], []
        self._xoff, self._mass, self._damp, self._max_x, self._max_e, self.notes = [], [], [], [], [], []
        for system in systems:  # one Simulation at a time: each holds a whole run's history
            sim = first if system is systems[0] else Simulation(system)
            if sim._G.shape != first._G.shape or sim._cols["width"] != first._cols["width"]:
                raise UserError(
                    "batch: the variants' closed loops differ in layout (law states, terminations)"
                )
            if sim.n_steps != self.n_steps:
                raise UserError("batch: every variant must have the same duration")
            G.append(sim._G)
            rows.append(sim._W[0].copy())
            inp = sim._W[: self.n_steps, self._cols["in"]]
            inputs.append(inputs[0] if inputs and np.array_equal(inp, inputs[0]) else inp.copy())
            self._xoff.append(sim._xoff)
            self._mass.append(sim._mass)
            self._damp.append(sim._damp)
            self._max_x.append(sim._max_x)
            self._max_e.append(sim._max_e)
            self.notes.append(tuple(sim.notes))
            devs.append(sim._devs)
        self._G = np.ascontiguousarray(np.stack(G))
        self._row0 = np.stack(rows)
        same = all(a is inputs[0] for a in inputs)
        self._inputs = inputs[0][:, None, :] if same else np.stack(inputs, axis=1)  # (K, N or 1, n)
        self._maps = [desired_position_map(sys.law, sys.port_sizes) for sys in systems]
        self._devs = [self._device_batch([d[k] for d in devs], nthread) for k in range(len(first._devs))]

    def _device_batch(self, devs: list[Any], nthread: int) -> tuple[Any, ...]:
        """One ``mujoco.batch.Batch`` for one device of every sample, at each sample's initial state.

        The samples' models differ only in parameters (armature, damping): those fields are
        expanded per simulation and ``set_const`` derives the rest; every sample's batch model is
        then compared with its own compiled model field by field, and caller models
        (``set_models``, slower per step) are used when any differs.
        """
        base = devs[0].model
        b = mujoco.batch.Batch(base, self.N, nthread)
        fields = [f for f in mujoco.batch.MODEL_FIELDS if _differs(f, base, [dv.model for dv in devs])]
        for f in fields:
            b.expand(f)[:] = np.stack([_field(dv.model, f) for dv in devs])
        if fields:
            b.set_const()
            if not all(_same_model(b.get_model(i), dv.model) for i, dv in enumerate(devs)):
                b = mujoco.batch.Batch(base, self.N, nthread)
                b.set_models([dv.model for dv in devs])
        for f in ("qpos", "qvel", "ctrl", "act", "qacc_warmstart", "qfrc_applied"):
            view = b.bind(f)
            if view.shape[-1]:
                view[:] = np.stack([getattr(dv.data, f) for dv in devs])
        b.forward()
        dv = devs[0]
        return (b, b.bind("qfrc_applied"), b.bind("qpos"), b.bind("qvel"), dv, base.qpos0.copy())

    # ------------------------------------------------------------------ per-step path
    def _advance(self, W: np.ndarray, steps: int, active: np.ndarray | None) -> None:
        """Steps ``0 .. steps - 1`` of the chunk buffer ``W`` (``(C + 1, N, width)``, row 0 given)."""
        R, G = self._R, self._G
        tmp = np.empty((self.N, R, 1))
        devs = [(b, qf, qp, qv, dv.qfrc, dv.qpos, dv.qvel) for b, qf, qp, qv, dv, _ in self._devs]
        ids = None if active is None else np.flatnonzero(active)
        matmul = np.matmul
        for j in range(steps):
            nxt = W[j + 1]
            matmul(G, W[j][:, :, None], out=tmp)
            nxt[:, :R] = tmp[:, :, 0]
            for b, qf, qp, qv, cf, cq, cv in devs:
                qf[:] = nxt[:, cf]
                b.step(ids)
                nxt[:, cq] = qp
                nxt[:, cv] = qv

    def run(self, progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
        """Simulate every sample; one summary dict per sample (``teleop run``'s numbers, see
        :func:`teleop.summary.summarize`: ``status``, ``message``, ``steps``, ``energy`` min / final /
        peak, per-port minimum energies, the largest tracking error)."""
        N, K, C = self.N, self.n_steps, CHECK_EVERY
        cols, width = self._cols, self._cols["width"]
        W = np.zeros((C + 1, N, width))
        W[0] = self._row0
        x_last = [self._row0[i, self._xcol] + self._xoff[i] for i in range(N)]
        v_last = [self._row0[i, self._vcol] for i in range(N)]
        e_last = [np.zeros(self.P) for _ in range(N)]
        stats = [_Stats(port_min=np.zeros(self.P)) for _ in range(N)]
        for i, st in enumerate(stats):
            st.error_max = self._error(i, x_last[i][None], 0, st)
        active = np.ones(N, dtype=bool)
        done = 0
        while done < K and active.any():
            stop = min(done + C, K)
            steps = stop - done
            W[:steps, :, cols["in"]] = self._inputs[done:stop]
            W[:, :, cols["one"]] = 1.0
            self._advance(W, steps, None if active.all() else active)
            for i in np.flatnonzero(active):
                self._chunk(i, W[: steps + 1, i], done, x_last, v_last, e_last, stats[i])
                if stats[i].status != "completed":
                    active[i] = False
                    self._G[i] = 0.0
            W[0] = W[steps]
            done = stop
            if progress is not None:
                progress(done, K)
        return [self._summary(i, st) for i, st in enumerate(stats)]

    def _error(self, i: int, x: np.ndarray, base: int, st: _Stats) -> float | None:
        """Largest tracking error over the rows ``x`` (kept in ``st``); ``None`` without coupled ports."""
        best = st.error_max
        for d in self._maps[i].values():
            err = np.linalg.norm(x @ d.T, axis=1)
            m = float(err.max())
            best = m if best is None or m > best else best
        return best

    def _chunk(
        self,
        i: int,
        rows: np.ndarray,
        base: int,
        x_last: list[np.ndarray],
        v_last: list[np.ndarray],
        e_last: list[np.ndarray],
        st: _Stats,
    ) -> None:
        """Energies, checks and summary updates of sample ``i`` over one chunk, as ``Simulation.run``
        (``rows``: the chunk's rows after the row it starts from, which comes first)."""
        prev, rows = rows[0], rows[1:]
        cols, n_rows = self._cols, rows.shape[0]
        x = np.empty((n_rows + 1, x_last[i].size))
        v = np.empty_like(x)
        x[0], v[0] = x_last[i], v_last[i]
        x[1:] = rows[:, self._xcol] + self._xoff[i]
        v[1:] = rows[:, self._vcol]
        f = measured_force(rows[:, cols["f"]], v, self._mass[i], self.dt, self._damp[i])
        e = accumulate(step_work(f, x, self._ports), e_last[i])
        keep = n_rows
        bad = self._first_bad(i, prev, rows, x[1:], e, base)
        if bad is not None:
            stop, why = bad
            keep = stop - base
            st.status, st.message = "diverged", f"diverged at t = {stop * self.dt:.6g} s: {why}"
        x, e = x[: keep + 1], e[:keep]
        st.steps = base + keep
        if keep:
            tot = e.sum(axis=1)
            k = int(np.argmin(tot))
            if tot[k] < st.energy_min:
                st.energy_min, st.t_energy_min = float(tot[k]), (base + 1 + k) * self.dt
            st.energy_final = float(tot[-1])
            st.energy_peak = max(st.energy_peak, float(tot.max()))
            st.port_min = np.minimum(st.port_min, e.min(axis=0))
            st.error_max = self._error(i, x[1:], base, st)
            x_last[i], v_last[i], e_last[i] = x[-1].copy(), v[keep].copy(), e[-1].copy()

    def _first_bad(
        self, i: int, prev: np.ndarray, rows: np.ndarray, x: np.ndarray, e: np.ndarray, base: int
    ) -> tuple[int, str] | None:
        """As ``Simulation._first_bad`` for sample ``i``: the first offending state index and why.

        The batch does not expose MuJoCo's warning counters; a warning that resets a simulation
        (a bad acceleration: ``qpos0`` at rest) is found by that jump, at the last state before it.
        """
        found: list[tuple[int, str]] = []
        finite = np.isfinite(rows).all(axis=1)
        if not finite.all():
            found.append((base + int(np.argmin(finite)), "non-finite state"))
        big_x = np.abs(x) > self._max_x[i]
        if big_x.any():
            j, c = np.argwhere(big_x)[0]
            found.append((base + 1 + int(j), f"|x| of {self.labels[c]} beyond {self._max_x[i]:g}"))
        big_e = (np.abs(e) > self._max_e[i]).any(axis=1) | (np.abs(e.sum(axis=1)) > self._max_e[i])
        if big_e.any():
            found.append((base + 1 + int(np.argmax(big_e)), f"|energy| beyond {self._max_e[i]:g} J"))
        both = np.vstack([prev[None], rows])
        for _b, _qf, _qp, _qv, dv, qpos0 in self._devs:
            rest = np.all(both[:, dv.qvel] == 0.0, axis=1) & np.all(both[:, dv.qpos] == qpos0, axis=1)
            jump = np.flatnonzero(rest[1:] & ~rest[:-1])
            if jump.size:
                found.append(
                    (base + int(jump[0]), f"{dv.name}: MuJoCo reset the simulation (bad acceleration)")
                )
        return min(found) if found else None

    def _summary(self, i: int, st: _Stats) -> dict[str, Any]:
        return {
            "status": st.status,
            "message": st.message,
            "steps": st.steps,
            "n_steps": self.n_steps,
            "energy_min": st.energy_min,
            "t_energy_min": st.t_energy_min,
            "energy_final": st.energy_final,
            "energy_peak": st.energy_peak,
            "port_energy_min": [float(v) for v in st.port_min],
            "max_position_error": st.error_max,
        }


def _field(model: mujoco.MjModel, name: str) -> np.ndarray:
    obj = model.opt if name.startswith("opt.") else model
    return np.asarray(getattr(obj, name.removeprefix("opt.")))


def _differs(name: str, base: mujoco.MjModel, models: Sequence[mujoco.MjModel]) -> bool:
    ref = _field(base, name)
    return any(not np.array_equal(_field(m, name), ref) for m in models)


def _same_model(a: mujoco.MjModel, b: mujoco.MjModel) -> bool:
    """Every batch model field of ``a`` equal to ``b``'s (NaN equal to NaN)."""
    return all(
        np.array_equal(_field(a, f), _field(b, f), equal_nan=np.issubdtype(_field(a, f).dtype, np.floating))
        for f in mujoco.batch.MODEL_FIELDS
    )
