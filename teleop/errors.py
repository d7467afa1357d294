"""Errors that the command line reports as one line with exit status 2."""

from __future__ import annotations

__all__ = ["UserError"]


class UserError(ValueError):
    """Bad input from the user (file, option, value): reported in one line, exit status 2."""
