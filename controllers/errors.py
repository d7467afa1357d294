"""Errors raised while defining a control law."""

from __future__ import annotations

from analysis.errors import UserError

__all__ = ["GainError"]


class GainError(UserError):
    """A gain, delay, filter or authority parameter that cannot define a control law.

    The message is one line and names the offending gain (the CLI reports it with exit status 2).
    """
