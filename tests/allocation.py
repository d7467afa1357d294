"""What the measured code allocates, for the allocation-free tests of the per-step paths.

``tracemalloc.get_traced_memory()`` counts every Python allocation of the process, so another thread
allocating meanwhile (pytest-xdist's I/O thread receiving the next tests, a thread a previous test left
running) could make an allocation-free loop look as if it grew. :func:`traced` counts only the live
traces with a frame in the project's packages or its tests (the measured call's own allocations, numpy's
included, have the test's frames above them), leaving out this module's and tracemalloc's own.
"""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")

FRAMES = 64
"""Frames kept per allocation: enough to reach the test's frame from inside numpy or MuJoCo's wrappers."""

_ROOT = Path(__file__).resolve().parents[1]
_FILTERS = [
    *(
        tracemalloc.Filter(True, str(_ROOT / part / "*"), all_frames=True)
        for part in ("teleop", "controllers", "analysis", "tests")
    ),
    tracemalloc.Filter(False, __file__, all_frames=True),
    tracemalloc.Filter(False, tracemalloc.__file__, all_frames=True),
]


def start() -> None:
    """Start tracing with :data:`FRAMES` frames per allocation."""
    tracemalloc.start(FRAMES)


def traced() -> int:
    """Bytes currently traced that the project's code (or a test) allocated."""
    snap = tracemalloc.take_snapshot().filter_traces(_FILTERS)
    return sum(t.size for t in snap.traces)


def growth(warm: Callable[[], object], measure: Callable[[], T]) -> tuple[int, T]:
    """Bytes the project's code keeps across ``measure()`` (and its result), traced from before
    ``warm()``, which runs first so that numpy's and tracemalloc's lazily created objects exist."""
    start()
    try:
        warm()
        before = traced()
        out = measure()
        after = traced()
    finally:
        tracemalloc.stop()
    return after - before, out
