"""SIGTERM handled like Ctrl-C: the work unwinds (files flushed and marked partial, temporary files
removed), and the command exits 143 instead of 130.

:func:`install` makes SIGTERM raise :class:`Terminated`, a ``KeyboardInterrupt``, so every place that
stops cleanly on Ctrl-C (the simulation loop, the batch's chunks, ``finally`` blocks removing
temporary files) does the same on SIGTERM. :func:`interrupted_status` is the exit status to report.
"""

from __future__ import annotations

import signal
from types import FrameType

__all__ = ["Terminated", "install", "interrupted_status", "EXIT_INTERRUPTED", "EXIT_TERMINATED"]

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


def install() -> None:
    """Make SIGTERM raise :class:`Terminated` (main thread only; a no-op elsewhere)."""
    _received.clear()
    try:
        signal.signal(signal.SIGTERM, _on_term)
    except ValueError:  # not the main thread (e.g. called from a test runner's worker)
        pass


def interrupted_status() -> int:
    """143 when SIGTERM was received, else 130 (Ctrl-C)."""
    return EXIT_TERMINATED if signal.SIGTERM in _received else EXIT_INTERRUPTED
