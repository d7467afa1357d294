"""Resource limits: every job's memory and time estimated from its inputs before anything is allocated.

One estimator for every job the tool runs; a job over a limit is refused as bad input (one line,
exit status 2) naming the estimate, the limit, the key or option that caused it, and how to raise
the limit (``teleop --max-memory GIB`` and ``teleop --max-time S``, before the subcommand).

The jobs and their estimates (the constants are measured on this project's bundled scenarios and
are deliberately on the high side):

* **sampled loop** (the gate's step matrix, :func:`teleop.gate.sampled_step_matrix`): a dense
  square matrix over ``[device coordinates, law states, delay lines, termination states]``; the
  delay lines hold ``round(T / dt)`` samples of every port DOF for each delay ``T``, so a long delay
  blows the state dimension up. Memory :data:`SAMPLED_COPIES` dense copies, time
  :data:`EIG_SECONDS_PER_N3` ``N^3`` (its eigenvalues are one uninterruptible LAPACK call; the
  searches of an unstable loop are timed by the gate itself, :func:`teleop.gate.sampled_check`);
* **run** (:class:`teleop.sim.Simulation`): every step's history row and the recorded series are
  held in memory, ``8 (N + 1) width`` bytes for ``N = duration / dt`` steps, up to
  :data:`teleop.sim.stream.KEEP_BYTES`; a longer run streams (a window of history rows, every
  ``stride``-th sample kept, :mod:`teleop.sim.stream`) and its estimate is that bounded memory;
* **batch**: every sample's overrides, summary and lockstep arrays;
* **sweep**: the map's values ``Z(jw)`` of every cell at every frequency.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from teleop.errors import UserError

__all__ = [
    "Limits",
    "LIMITS",
    "set_limits",
    "DEFAULT_TIME",
    "check_job",
    "format_bytes",
    "sampled_dimension",
    "SAMPLED_COPIES",
    "EIG_SECONDS_PER_N3",
    "BATCH_BYTES_PER_SAMPLE",
    "SWEEP_BYTES_PER_VALUE",
    "SWEEP_BYTES_PER_CELL_FREQUENCY",
    "SWEEP_FREQUENCIES",
]

SAMPLED_COPIES = 6
"""Dense ``N x N`` float64 copies alive while the sampled loop is built and its eigenvalues found."""
EIG_SECONDS_PER_N3 = 1.2e-9
"""Seconds per ``N^3`` for the sampled loop's eigenvalues, with OpenBLAS on one thread (the
command line's default): measured 14.1 s of CPU (5.1e-10 N^3) and 33 s of wall time (1.2e-9 N^3) at
``N = 3018`` on 2 cores shared by other jobs (``teleop check dual-user-peb --set controller.delay=1``).
An unstable loop's searches (up to :data:`teleop.gate.SAMPLED_SEARCH_CALLS` more problems) are
estimated from the first problem's own time and left out when they would pass the limit."""
BATCH_BYTES_PER_SAMPLE = 4096
"""Bytes per batch sample besides its run (overrides text, the sample's summary, the report)."""
SWEEP_BYTES_PER_VALUE = 16 * 10
"""Bytes per complex entry of a sweep's ``(cells, F, n, n)`` values, temporaries included (measured:
1.16 GB resident for 2500 cells of 3 x 3 at 345 frequencies)."""
SWEEP_BYTES_PER_CELL_FREQUENCY = 128
"""Bytes per cell and frequency of a sweep (its real ``(cells, F)`` arrays, temporaries included;
the complex values are formed a block of cells at a time). Measured: 66 MB resident for 2500
cells at 345 frequencies, 250 MB for 10000 (about 75 bytes)."""
SWEEP_FREQUENCIES = 400
"""Frequencies per cell a sweep's shared grid has (about 330-350 on the bundled scenarios)."""


def _default_memory() -> float:
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        total = 16 * 2**30
    return float(min(8 * 2**30, total / 2))


@dataclass
class Limits:
    """The limits in force (set from the command line by :func:`set_limits`).

    Attributes
    ----------
    memory
        Bytes a job may allocate (default: half the machine's memory, at most 8 GiB).
    time
        Seconds an uninterruptible computation may take (default 120 s).
    """

    memory: float
    time: float


DEFAULT_TIME = 120.0
"""Default limit (s) on an uninterruptible computation."""

LIMITS = Limits(memory=_default_memory(), time=DEFAULT_TIME)
"""The process-wide limits."""


def set_limits(memory_gib: float | None = None, time_s: float | None = None) -> None:
    """Set the limits (``teleop --max-memory GIB --max-time S``); ``None`` restores the default."""
    for value, flag in ((memory_gib, "--max-memory"), (time_s, "--max-time")):
        if value is not None and not (0 < value < float("inf")):
            raise UserError(f"{flag} must be a finite number > 0")
    LIMITS.memory = _default_memory() if memory_gib is None else float(memory_gib) * 2**30
    LIMITS.time = DEFAULT_TIME if time_s is None else float(time_s)


def format_bytes(b: float) -> str:
    """``1.5 GiB``-style size."""
    for unit, size in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b:.0f} B"


def check_job(what: str, cause: str, *, memory: float = 0.0, seconds: float = 0.0, lower: str = "") -> None:
    """Refuse a job whose estimate exceeds a limit.

    Parameters
    ----------
    what
        The job and its size, e.g. ``"the sampled loop has 300009 states"``.
    cause
        The key or option that made it that big (the message starts with it).
    memory, seconds
        The estimate (bytes, seconds).
    lower
        How to make the job smaller, e.g. ``"shorten --duration"``.

    Raises
    ------
    teleop.errors.UserError
        ``<cause>: <what>: needs ~X, over the limit of Y (raise it with teleop --max-memory GIB)``.
    """
    also = f", or {lower}" if lower else ""
    if memory > LIMITS.memory:
        raise UserError(
            f"{cause}: {what}: needs ~{format_bytes(memory)}, over the memory limit of "
            f"{format_bytes(LIMITS.memory)} (raise it with teleop --max-memory GIB{also})"
        )
    if seconds > LIMITS.time:
        raise UserError(
            f"{cause}: {what}: needs ~{seconds:.3g} s, over the time limit of {LIMITS.time:g} s "
            f"(raise it with teleop --max-time S{also})"
        )


def sampled_dimension(delays: list[float], dt: float, n: int, base: int) -> int:
    """State dimension of the sampled loop: ``base`` plus ``round(T / dt) n`` per distinct delay ``T``."""
    lags = {int(round(t / dt)) for t in delays if t > 0}
    return base + sum(lag * n for lag in lags)
