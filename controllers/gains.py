"""Validation of gains, delays, filter cutoffs and authority parameters.

Every check raises :class:`controllers.errors.GainError` with a one-line message naming the gain.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.errors import GainError

__all__ = ["as_matrix", "as_delay", "as_alpha", "as_cutoff", "per_robot"]


def _has_bool(value: object) -> bool:
    """Whether ``value`` is, or a nested sequence contains, a boolean (``true`` is not the number 1)."""
    if isinstance(value, (bool, np.bool_)):
        return True
    if isinstance(value, (list, tuple)):
        return any(_has_bool(v) for v in value)
    return isinstance(value, np.ndarray) and value.dtype == bool


def as_matrix(value: object, name: str, rows: int, cols: int | None = None) -> np.ndarray:
    """A finite ``rows x cols`` float gain matrix.

    Parameters
    ----------
    value
        A number (``value * I`` for a square gain, or any ``1 x 1`` gain) or a nested sequence.
    name
        The gain's name, used in the error message.
    rows, cols
        Expected shape (``cols`` defaults to ``rows``).

    Raises
    ------
    GainError
        Non-numeric, non-finite or wrongly shaped gain.
    """
    cols = rows if cols is None else cols
    try:
        if _has_bool(value):
            raise TypeError
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number or a {rows}x{cols} matrix of numbers") from None
    if a.ndim == 0:
        if rows != cols:
            raise GainError(f"{name} must be a {rows}x{cols} matrix, got a scalar")
        a = a * np.eye(rows)
    elif a.shape != (rows, cols):
        raise GainError(f"{name} must be {rows}x{cols}, got shape {'x'.join(map(str, a.shape))}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{name} has a non-finite entry")
    return a


def as_delay(value: object, name: str) -> float:
    """A finite delay ``>= 0`` in seconds."""
    try:
        if _has_bool(value):
            raise TypeError
        t = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number of seconds") from None
    if not np.isfinite(t) or t < 0:
        raise GainError(f"{name} must be finite and >= 0 s, got {t}")
    return t


def as_delays(value: object, name: str, robots: int) -> np.ndarray:
    """Communication delays between robots: a scalar (every channel) or an ``R x R`` matrix whose entry
    ``[r][q]`` is the delay (s) of the signals of robot ``q`` reaching robot ``r`` (zero diagonal)."""
    if np.ndim(value) == 0:
        return np.full((robots, robots), as_delay(value, name)) * (1.0 - np.eye(robots))
    try:
        if _has_bool(value):
            raise TypeError
        t = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number of seconds or a {robots}x{robots} matrix") from None
    if t.shape != (robots, robots):
        raise GainError(f"{name} must be a number or a {robots}x{robots} matrix, got shape {list(t.shape)}")
    if not np.all(np.isfinite(t)) or np.any(t < 0):
        raise GainError(f"{name} must be finite and >= 0 s")
    if np.any(np.diag(t) != 0):
        raise GainError(f"{name}: a robot's own signals are local (zero diagonal)")
    return t


def as_alpha(value: object, name: str = "alpha") -> float:
    """An authority weight in ``[0, 1]``."""
    try:
        if _has_bool(value):
            raise TypeError
        a = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number in [0, 1]") from None
    if not (np.isfinite(a) and 0.0 <= a <= 1.0):
        raise GainError(f"{name} must be in [0, 1], got {a}")
    return a


def as_cutoff(value: object, name: str = "velocity_cutoff") -> float | None:
    """A filter cutoff (rad/s): ``None`` (no filter) or a finite positive number."""
    if value is None:
        return None
    try:
        if _has_bool(value):
            raise TypeError
        w = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number of rad/s or None") from None
    if not (np.isfinite(w) and w > 0):
        raise GainError(f"{name} must be finite and > 0 rad/s, got {w}")
    return w


def per_robot(values: object, name: str, labels: Sequence[str], dof: int) -> list[np.ndarray]:
    """One ``dof x dof`` gain per robot from a sequence of numbers or matrices.

    Parameters
    ----------
    values
        A sequence with one gain per robot (``len(labels)`` entries).
    name
        The gain family's name; entry ``k`` is reported as ``name`` + ``labels[k]``.
    labels
        Suffix of each robot's gain name (e.g. ``("m1", "m2", "s")`` gives ``Kp_m1`` ...).
    dof
        DOFs per robot.
    """
    expected = f"{name} must list {len(labels)} gains ({', '.join(name + lb for lb in labels)})"
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise GainError(expected)
    if len(values) != len(labels):
        raise GainError(expected)
    return [as_matrix(v, name + lb, dof) for v, lb in zip(values, labels, strict=True)]
