"""What a run keeps in memory: every sample of a short run, every ``stride``-th of a long one, and the
summary's numbers over every step.

A run of ``N`` steps that fits in :data:`KEEP_BYTES` (its history rows and port series) holds them
all, as :class:`teleop.sim.loop.Simulation` always did. A longer run **streams**: the history is a
window of the longest delay line's lag plus one check chunk of rows (:data:`teleop.sim.checks.CHECK_EVERY`),
slid after every chunk, with the inputs computed chunk by chunk; the port series keep every
``stride``-th step boundary and the last one (``stride`` chosen so that they fit in
:data:`KEEP_BYTES`), and the summary's extremes (energy minima and peaks, force and control peaks,
tracking errors, :class:`RunStats`) are reduced over every step as the chunks pass. Memory is then
bounded whatever the duration: ``teleop run dual-user-peb --duration 1e6`` holds about 250 MiB.

The per-step path is the same in both (:meth:`teleop.sim.loop.Simulation.advance` on the window,
indices relative to it); a streamed run with ``stride`` 1 is bit-identical to the run held whole
(tested).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from controllers.linear import LinearLaw
from controllers.tracking import desired_position_map
from teleop.sim.checks import CHECK_EVERY, Chunk
from teleop.sim.hardware import actuators
from teleop.sim.plan import StepPlan

__all__ = ["KEEP_BYTES", "Layout", "layout", "per_step_records", "Kept", "RunStats"]

KEEP_BYTES = 256 * 2**20
"""Largest memory a run's history and series may hold before it streams (bytes)."""


@dataclass(frozen=True)
class Layout:
    """How a run of a plan holds its history and its series.

    Attributes
    ----------
    stream
        The history is a sliding window (else it holds every step).
    window
        Rows of the history buffer (``n_steps + 1`` when not streaming).
    lead
        Rows carried over when the window slides (the longest delay line's lag).
    stride
        Every ``stride``-th step boundary is kept (and the last one).
    kept
        Rows of the kept series, at most.
    memory
        Estimated bytes of the history and the series.
    """

    stream: bool
    window: int
    lead: int
    stride: int
    kept: int
    memory: float


def series_width(plan: StepPlan) -> int:
    """Numbers kept per sample: time, position, velocity, force, control, energies, joint positions."""
    nq = sum(int(dv.model.nq) for dv in plan.devices)
    return 1 + 4 * plan.n + len(plan.port_sizes) + 1 + nq


def per_step_records(plan: StepPlan) -> int:
    """Numbers per step that a run-time ``[guard]`` (:mod:`teleop.sim.guard`) and the hardware
    effects (:mod:`teleop.sim.hardware`: force-sensor noise drawn for every step, the actuators'
    demand and torque) keep for the whole run; such a run is held whole, never streamed."""
    out = 0
    if plan.system.scenario.guard.active:
        out += 3 * len(plan.port_sizes) + plan.n + 2
    cols = plan.columns
    if cols.force_error is not None:
        out += plan.n
    if cols.sensed_x is not None:
        out += 1  # no per-step series, but a state carried from step to step: held whole too
    out += 2 * len(actuators(plan))
    return out


def layout(plan: StepPlan, stream: bool | None = None, keep_bytes: float = KEEP_BYTES) -> Layout:
    """The :class:`Layout` of a run of ``plan``.

    Parameters
    ----------
    plan
        The compiled loop (steps, row width, delay lags, devices).
    stream
        ``None``: stream when holding every step would take more than ``keep_bytes``; ``True`` or
        ``False`` to choose. Never with a run-time ``[guard]`` or hardware effects, whose
        per-step series are kept whole (:func:`per_step_records`, counted in the estimate).
    keep_bytes
        What the kept series may take when streaming (bytes).
    """
    n_steps, width, series = plan.n_steps, plan.columns.width, series_width(plan)
    records = per_step_records(plan)
    whole = 8.0 * (n_steps + 1) * (width + series + records)
    if stream is None:
        stream = whole > keep_bytes
    if not stream or records:
        return Layout(False, n_steps + 1, 0, 1, n_steps + 1, whole)
    lead = max((d.lag for d in plan.delays), default=0)
    window = lead + CHECK_EVERY + 1
    stride = max(1, int(np.ceil(8.0 * (n_steps + 1) * series / keep_bytes)))
    kept = n_steps // stride + 2
    memory = 8.0 * (window * width + kept * series + CHECK_EVERY * plan.n)
    return Layout(True, window, lead, stride, kept, memory)


class Kept:
    """The kept samples of a run: every ``stride``-th step boundary (and the last), preallocated.

    Boundary ``k`` holds ``position``, ``velocity``, ``energy`` and each device's ``qpos`` after
    ``k`` steps; step ``k`` (kept with boundary ``k``) holds the ``force`` held over it and the
    ``control`` computed at it.
    """

    def __init__(self, plan: StepPlan, rows: int, stride: int) -> None:
        n, P = plan.n, len(plan.port_sizes)
        self.plan, self.stride = plan, stride
        self.index = np.zeros(rows, dtype=np.int64)
        self.position, self.velocity = np.zeros((rows, n)), np.zeros((rows, n))
        self.force, self.control = np.zeros((rows, n)), np.zeros((rows, n))
        self.energy = np.zeros((rows, P))
        self.qpos = [np.zeros((rows, int(dv.model.nq))) for dv in plan.devices]
        self.count = 0  # boundaries kept
        self.steps = 0  # steps kept

    def start(self, row: np.ndarray, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> None:
        """Boundary 0: the first history ``row`` and the port state ``x, v, e`` it gives."""
        self._boundary(0, row, x, v, e)

    def _boundary(self, k: int, row: np.ndarray, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> None:
        c = self.count
        self.index[c] = k
        self.position[c], self.velocity[c], self.energy[c] = x, v, e
        for q, dv in zip(self.qpos, self.plan.devices, strict=True):
            q[c] = row[dv.qpos_cols]
        self.count = c + 1

    def add(self, base: int, chunk: Chunk, rows: np.ndarray, upto: int) -> None:
        """The first ``upto`` steps of a chunk that starts at boundary ``base`` (``rows``: its history
        rows after the one at ``base``; ``chunk``: :func:`teleop.sim.checks.measure` of them)."""
        s, c, st = self.stride, self.count, self.steps
        if s == 1:  # every step and boundary: slices, the same as the gathers below
            self.force[st : st + upto] = chunk.force[:upto]
            self.control[st : st + upto] = rows[:upto, self.plan.columns.control]
            self.steps = st + upto
            self.index[c : c + upto] = np.arange(base + 1, base + upto + 1)
            self.position[c : c + upto] = chunk.position[1 : upto + 1]
            self.velocity[c : c + upto] = chunk.velocity[1 : upto + 1]
            self.energy[c : c + upto] = chunk.energy[:upto]
            for q, dv in zip(self.qpos, self.plan.devices, strict=True):
                q[c : c + upto] = rows[:upto, dv.qpos_cols]
            self.count = c + upto
            return
        j = np.arange(-(-base // s) * s, base + upto, s) - base  # steps: force over, control at
        self.force[st : st + j.size] = chunk.force[j]
        self.control[st : st + j.size] = rows[j, self.plan.columns.control]
        self.steps = st + j.size
        j = np.arange(-(-(base + 1) // s) * s, base + upto + 1, s) - base  # boundaries after steps
        m = j.size
        self.index[c : c + m] = base + j
        self.position[c : c + m] = chunk.position[j]
        self.velocity[c : c + m] = chunk.velocity[j]
        self.energy[c : c + m] = chunk.energy[j - 1]
        for q, dv in zip(self.qpos, self.plan.devices, strict=True):
            q[c : c + m] = rows[j - 1][:, dv.qpos_cols]
        self.count = c + m

    def finish(self, steps: int, row: np.ndarray, x: np.ndarray, v: np.ndarray, e: np.ndarray) -> None:
        """Keep the last boundary ``steps`` (history ``row``, state ``x, v, e``) if it is not yet."""
        if self.index[self.count - 1] != steps:
            self._boundary(steps, row, x, v, e)


class RunStats:
    """The summary's extremes of a run, reduced chunk by chunk over every step.

    The same numbers as over the whole arrays: minima and maxima keep their first occurrence (an
    earlier chunk wins ties); the tracking errors are those of
    :func:`controllers.tracking.desired_position_map`.
    """

    def __init__(self, law: LinearLaw, port_sizes: tuple[int, ...], x0: np.ndarray, e0: np.ndarray) -> None:
        P = len(port_sizes)
        self.sizes = tuple(port_sizes)
        self.offsets = np.concatenate([[0], np.cumsum(port_sizes)]).astype(int)
        self._ports = np.arange(P)
        self.maps = desired_position_map(law, self.sizes)
        self.energy_min, self.k_energy_min = np.array(e0, dtype=float), np.zeros(P, dtype=np.int64)
        self.energy_final = np.array(e0, dtype=float)
        self.peak_force, self.peak_control = np.zeros(P), np.zeros(P)
        tot = float(np.sum(e0))
        self.total_min, self.k_total_min, self.total_peak, self.total_final = tot, 0, tot, tot
        self.error_max: dict[int, float] = {}
        self.k_error_max: dict[int, int] = {}
        for i, d in self.maps.items():
            self.error_max[i] = float(np.linalg.norm(np.asarray(x0)[None] @ d.T, axis=1)[0])
            self.k_error_max[i] = 0

    @classmethod
    def of(
        cls,
        law: LinearLaw,
        port_sizes: tuple[int, ...],
        position: np.ndarray,
        force: np.ndarray,
        control: np.ndarray,
        energy: np.ndarray,
    ) -> RunStats:
        """The extremes of whole arrays (``position`` and ``energy`` from boundary 0, every step)."""
        st = cls(law, port_sizes, position[0], energy[0])
        st.update(0, position[1:], force, control, energy[1:])
        return st

    def update(
        self,
        base: int,
        x: np.ndarray,
        f: np.ndarray,
        u: np.ndarray,
        e: np.ndarray,
        total: np.ndarray | None = None,
    ) -> None:
        """Boundaries ``base + 1 ..`` (``x``, ``e``: one row each) and steps ``base ..`` (``f``, ``u``);
        ``total``: ``e.sum(axis=1)`` where the caller has it."""
        if e.shape[0]:
            k = np.argmin(e, axis=0)
            low = e[k, self._ports]
            better = low < self.energy_min
            self.energy_min = np.where(better, low, self.energy_min)
            self.k_energy_min = np.where(better, base + 1 + k, self.k_energy_min)
            self.energy_final = e[-1].copy()
            tot = e.sum(axis=1) if total is None else total
            kt = int(np.argmin(tot))
            if tot[kt] < self.total_min:
                self.total_min, self.k_total_min = float(tot[kt]), base + 1 + kt
            self.total_peak = max(self.total_peak, float(tot.max()))
            self.total_final = float(tot[-1])
        if f.shape[0]:  # per port the largest |f| and |u| (numpy's max along a short axis is slow)
            for peak, a in ((self.peak_force, np.abs(f)), (self.peak_control, np.abs(u))):
                for i in range(len(self.sizes)):
                    peak[i] = max(peak[i], float(a[:, self.offsets[i] : self.offsets[i + 1]].max()))
        if x.shape[0]:
            for i, d in self.maps.items():
                y = x @ d.T
                err = np.sqrt(np.add.reduce(y * y, axis=1))  # np.linalg.norm(y, axis=1), without its checks
                k = int(np.argmax(err))
                if err[k] > self.error_max[i]:
                    self.error_max[i], self.k_error_max[i] = float(err[k]), base + 1 + k
