"""The project's exception types: one root, bad input a subclass.

Every package (``analysis``, ``controllers``, ``teleop``) raises these, so a caller catches
:class:`TeleopError` for anything the project reports, and :class:`UserError` for bad input (the
command line prints it in one line with exit status 2).
"""

from __future__ import annotations

__all__ = ["TeleopError", "UserError"]


class TeleopError(Exception):
    """Root of every error the project raises on purpose."""


class UserError(TeleopError, ValueError):
    """Bad input from the user (file, option, value): reported in one line, exit status 2."""
