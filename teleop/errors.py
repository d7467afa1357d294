"""Errors that the command line reports as one line with exit status 2 (defined in :mod:`analysis.errors`)."""

from __future__ import annotations

from analysis.errors import TeleopError, UserError

__all__ = ["TeleopError", "UserError"]
