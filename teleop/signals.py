"""SIGTERM handled like Ctrl-C: the work unwinds (files flushed and marked partial, temporary files
removed), and the command exits 143 instead of 130.

:func:`install` makes SIGTERM raise :class:`Terminated`, a ``KeyboardInterrupt``, so every place that
stops cleanly on Ctrl-C (the simulation loop, the batch's chunks, ``finally`` blocks removing
temporary files) does the same on SIGTERM. :func:`interrupted_status` is the exit status to report.
"""

from __future__ import annotations

import signal
from types import FrameType

__all__ = [
    "Terminated",
    "install",
    "interrupted_status",
    "stop_requested",
    "EXIT_INTERRUPTED",
    "EXIT_TERMINATED",
]

EXIT_INTERRUPTED = 130
"""Exit status after Ctrl-C (128 + SIGINT)."""
EXIT_TERMINATED = 143
"""Exit status after SIGTERM (128 + SIGTERM)."""

_received: list[int] = []


class Terminated(KeyboardInterrupt):
    """Raised in the main thread when SIGTERM arrives."""


def _on_term(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    raise Terminated


def _on_int(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)
    raise KeyboardInterrupt


def install() -> None:
    """Make SIGTERM raise :class:`Terminated` and record SIGINT (main thread only; else a no-op)."""
    _received.clear()
    try:
        signal.signal(signal.SIGTERM, _on_term)
        signal.signal(signal.SIGINT, _on_int)
    except ValueError:  # not the main thread (e.g. called from a test runner's worker)
        pass


def stop_requested() -> bool:
    """Whether Ctrl-C or SIGTERM arrived since :func:`install`, even if a loop caught it and stopped
    early (a long job made of several runs checks this between them: a truncated run must not pass
    for a complete one)."""
    return bool(_received)


def interrupted_status() -> int:
    """143 when SIGTERM was received, else 130 (Ctrl-C)."""
    return EXIT_TERMINATED if signal.SIGTERM in _received else EXIT_INTERRUPTED
