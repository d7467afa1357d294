"""Small validators for the scenario schema: every failure is a one-line error naming its dotted key.

The scenario loader (:mod:`teleop.scenario`), the termination builder (:mod:`teleop.terminations`)
and the input builder (:mod:`teleop.inputs`) share these checks so that every message has the same
shape, ``<dotted.key>: <what is wrong>``, e.g. ``ports.h1.termination.den: must be a non-empty list
of numbers``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from teleop.errors import UserError

__all__ = [
    "SchemaError",
    "check_keys",
    "require",
    "number",
    "integer",
    "string",
    "number_list",
    "string_list",
    "table",
    "per_dof",
    "dof_matrix",
    "implied_size",
]


class SchemaError(UserError):
    """A scenario value that does not fit the schema; ``key`` is its dotted key."""

    def __init__(self, key: str, message: str) -> None:
        super().__init__(f"{key}: {message}")
        self.key = key
        self.message = message


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def check_keys(d: Mapping[str, Any], key: str, allowed: Sequence[str], required: Sequence[str] = ()) -> None:
    """Reject unknown keys and missing required ones in the table ``d`` found at ``key``."""
    prefix = f"{key}." if key else ""
    for k in d:
        if k not in allowed:
            raise SchemaError(f"{prefix}{k}", f"unknown key (expected one of {', '.join(allowed)})")
    for k in required:
        if k not in d:
            raise SchemaError(f"{prefix}{k}", "missing")


def require(d: Mapping[str, Any], key: str, name: str) -> Any:
    """``d[name]``, or a 'missing' error naming ``key.name``."""
    if name not in d:
        raise SchemaError(f"{key}.{name}" if key else name, "missing")
    return d[name]


def table(x: Any, key: str) -> dict[str, Any]:
    """A TOML table (dict)."""
    if not isinstance(x, dict):
        raise SchemaError(key, "must be a table")
    return x


def number(
    x: Any, key: str, *, positive: bool = False, nonnegative: bool = False, finite: bool = True
) -> float:
    """A finite real number (TOML integer or float, not a boolean)."""
    if not _is_number(x):
        raise SchemaError(key, "must be a number")
    v = float(x)
    if finite and not math.isfinite(v):
        raise SchemaError(key, "must be finite")
    if positive and not v > 0:
        raise SchemaError(key, "must be > 0")
    if nonnegative and not v >= 0:
        raise SchemaError(key, "must be >= 0")
    return v


def integer(x: Any, key: str, *, nonnegative: bool = False) -> int:
    """A TOML integer (not a boolean)."""
    if not isinstance(x, int) or isinstance(x, bool):
        raise SchemaError(key, "must be an integer")
    if nonnegative and x < 0:
        raise SchemaError(key, "must be >= 0")
    return int(x)


def string(x: Any, key: str, *, nonempty: bool = True) -> str:
    """A string (non-empty unless told)."""
    if not isinstance(x, str) or (nonempty and not x.strip()):
        raise SchemaError(key, "must be a non-empty string" if nonempty else "must be a string")
    return x


def number_list(x: Any, key: str, *, nonempty: bool = True) -> np.ndarray:
    """A list of finite numbers, as a float array."""
    ok = isinstance(x, list) and all(_is_number(v) for v in x) and (len(x) > 0 or not nonempty)
    if not ok:
        raise SchemaError(
            key, "must be a non-empty list of numbers" if nonempty else "must be a list of numbers"
        )
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        raise SchemaError(key, "must contain finite numbers only")
    return a


def string_list(x: Any, key: str, *, unique: bool = True) -> tuple[str, ...]:
    """A list of non-empty strings (unique unless told)."""
    if not isinstance(x, list) or not all(isinstance(v, str) and v.strip() for v in x):
        raise SchemaError(key, "must be a list of non-empty strings")
    if unique and len(set(x)) != len(x):
        dup = next(v for v in x if x.count(v) > 1)
        raise SchemaError(key, f"duplicate entry {dup!r}")
    return tuple(x)


def per_dof(x: Any, key: str, dof: int, *, nonnegative: bool = False, positive: bool = False) -> np.ndarray:
    """A number (broadcast to every DOF) or a list of ``dof`` numbers -> array ``(dof,)``."""
    what = "a number" if dof == 1 else f"a number or a list of {dof} numbers (one per DOF)"
    if _is_number(x):
        v = np.full(dof, number(x, key))
    elif isinstance(x, list) and len(x) == dof and all(_is_number(e) for e in x):
        v = np.asarray(x, dtype=float)
    else:
        raise SchemaError(key, f"must be {what}")
    if not np.all(np.isfinite(v)):
        raise SchemaError(key, "must be finite")
    if positive and not np.all(v > 0):
        raise SchemaError(key, "must be > 0")
    if nonnegative and not np.all(v >= 0):
        raise SchemaError(key, "must be >= 0")
    return v


def dof_matrix(x: Any, key: str, dof: int) -> np.ndarray:
    """A number (times the identity), a list of ``dof`` numbers (diagonal) or a ``dof x dof`` matrix."""
    if isinstance(x, list) and len(x) == dof and all(isinstance(r, list) for r in x):
        if not all(len(r) == dof and all(_is_number(e) for e in r) for r in x):
            raise SchemaError(key, f"must be a {dof} x {dof} matrix of numbers")
        m = np.asarray(x, dtype=float)
        if not np.all(np.isfinite(m)):
            raise SchemaError(key, "must be finite")
        return m
    if isinstance(x, list) and x and all(isinstance(r, list) for r in x):
        raise SchemaError(key, f"must be a {dof} x {dof} matrix of numbers")
    try:
        return np.diag(per_dof(x, key, dof))
    except SchemaError:
        raise SchemaError(
            key, f"must be a number, a list of {dof} numbers (diagonal) or a {dof} x {dof} matrix"
        ) from None


def implied_size(x: Any) -> int | None:
    """The DOF count a per-DOF list or a square matrix implies (``None`` for a scalar or malformed value)."""
    if isinstance(x, list) and x:
        return len(x)
    return None
