"""One-line progress bars on a stream (stderr), shared by the long-running commands."""

from __future__ import annotations

import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """``label [#####.....] detail`` redrawn in place; nothing is written when disabled.

    Parameters
    ----------
    stream
        Where to draw (stderr).
    enabled
        Draw at all.
    width
        Characters of the bar.
    label
        Text before the bar.
    """

    def __init__(self, stream: TextIO, enabled: bool = True, width: int = 30, label: str = "") -> None:
        self.stream, self.enabled, self.width = stream, enabled, width
        self.prefix = f"{label} " if label else ""
        self.start = time.perf_counter()
        self.shown = False

    @property
    def wall(self) -> float:
        """Seconds since the bar was made."""
        return time.perf_counter() - self.start

    def draw(self, done: int, total: int, detail: str) -> None:
        """Redraw for ``done`` of ``total`` with ``detail`` after the bar."""
        if not self.enabled:
            return
        frac = done / total if total else 1.0
        fill = int(round(frac * self.width))
        self.stream.write(f"\r{self.prefix}[{'#' * fill}{'.' * (self.width - fill)}] {detail}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """End the bar's line (if it was shown)."""
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False
