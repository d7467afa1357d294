"""Exogenous port forces ``F*_k(t)`` (N or N m), vectorized over time: ``signal(t (N,)) -> (N, m)``.

Types, as written in a scenario (``ports.<name>.input``); every per-DOF value is a number (the same
on every DOF of the port) or a list of ``m`` numbers:

``none``
    ``F* = 0`` (the default when a port has no ``input``).
``sine``
    ``amplitude``, ``omega`` (rad/s), ``phase`` (rad, default 0), ``bias`` (default 0), all per DOF:
    ``F* = amplitude sin(omega t + phase) + bias``.
``multisine``
    ``amplitudes`` (a list of components, each a number or a per-DOF list), ``omegas`` (rad/s, one per
    component), ``phases`` (rad, one per component, default 0): ``F* = sum_i a_i sin(w_i t + p_i)``.
``step``
    ``amplitude`` (per DOF), ``t0`` (s, default 0): ``F* = amplitude`` for ``t >= t0``, else 0.
``ramp``
    ``slope`` (per DOF, N/s), ``t0`` (s, default 0): ``F* = slope max(t - t0, 0)``.
``chirp``
    ``amplitude`` (per DOF), ``omega0``, ``omega1`` (rad/s), ``t1`` (s), ``sweep`` (``"linear"``, the
    default, or ``"log"``): ``F* = amplitude sin(phi(t))`` with instantaneous frequency ``phi'(t)``
    going from ``omega0`` at ``t = 0`` to ``omega1`` at ``t1`` linearly
    (``phi = omega0 t + (omega1 - omega0) t^2 / (2 t1)``) or geometrically
    (``phi'(t) = omega0 (omega1/omega0)^(t/t1)``, both frequencies > 0), and staying at ``omega1``
    after ``t1`` (the phase continues, no jump).

The simulator precomputes the whole series at load time (:meth:`Input.signal` on the step times), so
the per-step cost is a row lookup.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from teleop.schema import (
    SchemaError,
    check_keys,
    implied_size,
    number,
    number_list,
    per_dof,
    require,
    string,
    table,
)

__all__ = [
    "INPUT_TYPES",
    "Input",
    "NoInput",
    "Sine",
    "Multisine",
    "Step",
    "Ramp",
    "Chirp",
    "input_from_spec",
    "implied_dof",
]

INPUT_TYPES: dict[str, tuple[str, ...]] = {
    "none": ("type",),
    "sine": ("type", "amplitude", "omega", "phase", "bias"),
    "multisine": ("type", "amplitudes", "omegas", "phases"),
    "step": ("type", "amplitude", "t0"),
    "ramp": ("type", "slope", "t0"),
    "chirp": ("type", "amplitude", "omega0", "omega1", "t1", "sweep"),
}


@dataclass(frozen=True, eq=False)
class Input(ABC):
    """An exogenous force on one port of ``dof`` DOFs."""

    dof: int

    @abstractmethod
    def signal(self, t: np.ndarray) -> np.ndarray:
        """``F*(t)`` at the times ``t`` (s, shape ``(N,)``) -> ``(N, dof)``."""

    def _t(self, t: np.ndarray) -> np.ndarray:
        return np.atleast_1d(np.asarray(t, dtype=float))[:, None]


@dataclass(frozen=True, eq=False)
class NoInput(Input):
    """``F* = 0``."""

    def signal(self, t: np.ndarray) -> np.ndarray:
        return np.zeros((self._t(t).shape[0], self.dof))


@dataclass(frozen=True, eq=False)
class Sine(Input):
    """``amplitude sin(omega t + phase) + bias`` (each ``(dof,)``)."""

    amplitude: np.ndarray
    omega: np.ndarray
    phase: np.ndarray
    bias: np.ndarray

    def signal(self, t: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(self.omega * self._t(t) + self.phase) + self.bias


@dataclass(frozen=True, eq=False)
class Multisine(Input):
    """``sum_i amplitudes[i] sin(omegas[i] t + phases[i])``; ``amplitudes`` is ``(K, dof)``."""

    amplitudes: np.ndarray
    omegas: np.ndarray
    phases: np.ndarray

    def signal(self, t: np.ndarray) -> np.ndarray:
        return np.sin(self._t(t) * self.omegas + self.phases) @ self.amplitudes


@dataclass(frozen=True, eq=False)
class Step(Input):
    """``amplitude`` from ``t0`` on."""

    amplitude: np.ndarray
    t0: float

    def signal(self, t: np.ndarray) -> np.ndarray:
        return (self._t(t) >= self.t0) * self.amplitude


@dataclass(frozen=True, eq=False)
class Ramp(Input):
    """``slope max(t - t0, 0)``."""

    slope: np.ndarray
    t0: float

    def signal(self, t: np.ndarray) -> np.ndarray:
        return np.maximum(self._t(t) - self.t0, 0.0) * self.slope


@dataclass(frozen=True, eq=False)
class Chirp(Input):
    """``amplitude sin(phi(t))``, frequency swept from ``omega0`` to ``omega1`` over ``[0, t1]``."""

    amplitude: np.ndarray
    omega0: float
    omega1: float
    t1: float
    sweep: str

    def phase(self, t: np.ndarray) -> np.ndarray:
        """The phase ``phi(t)`` (rad), shape ``(N,)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        w0, w1, t1 = self.omega0, self.omega1, self.t1
        tc = np.minimum(t, t1)
        if self.sweep == "log" and w1 != w0:
            r = np.log(w1 / w0)
            phi = w0 * t1 / r * np.expm1(r * tc / t1)
        else:
            phi = w0 * tc + (w1 - w0) * tc**2 / (2 * t1)
        return phi + w1 * np.maximum(t - t1, 0.0)

    def signal(self, t: np.ndarray) -> np.ndarray:
        return np.sin(self.phase(t))[:, None] * self.amplitude


# ---------------------------------------------------------------------- scenario tables
def implied_dof(spec: Any) -> int | None:
    """The port size an input table implies by its shapes (``None`` when scalar or malformed)."""
    if not isinstance(spec, dict):
        return None
    for k in ("amplitude", "omega", "phase", "bias", "slope"):
        n = implied_size(spec.get(k))
        if n is not None:
            return n
    amps = spec.get("amplitudes")
    if isinstance(amps, list):
        for a in amps:
            n = implied_size(a)
            if n is not None:
                return n
    return None


def input_from_spec(spec: Any, dof: int, key: str) -> Input:
    """Build the input described by a scenario table (``None``: no input).

    Parameters
    ----------
    spec
        The TOML table (``{type = ..., ...}``) or ``None``.
    dof
        The port size.
    key
        Its dotted key (``ports.h1.input``), for messages.

    Raises
    ------
    teleop.schema.SchemaError
        A malformed table (unknown type or key, missing field, wrong shape, non-finite value).
    """
    if spec is None:
        return NoInput(dof)
    spec = table(spec, key)
    kind = string(require(spec, key, "type"), f"{key}.type")
    if kind not in INPUT_TYPES:
        raise SchemaError(
            f"{key}.type", f"unknown input type {kind!r} (expected one of {', '.join(INPUT_TYPES)})"
        )
    check_keys(spec, key, INPUT_TYPES[kind])

    def vec(name: str, default: float | None = None, **kw: bool) -> np.ndarray:
        x = require(spec, key, name) if default is None else spec.get(name, default)
        return per_dof(x, f"{key}.{name}", dof, **kw)

    def scalar(name: str, default: float | None = None, **kw: bool) -> float:
        x = require(spec, key, name) if default is None else spec.get(name, default)
        return number(x, f"{key}.{name}", **kw)

    if kind == "none":
        return NoInput(dof)
    if kind == "sine":
        return Sine(
            dof, vec("amplitude"), vec("omega", nonnegative=True), vec("phase", 0.0), vec("bias", 0.0)
        )
    if kind == "step":
        return Step(dof, vec("amplitude"), scalar("t0", 0.0, nonnegative=True))
    if kind == "ramp":
        return Ramp(dof, vec("slope"), scalar("t0", 0.0, nonnegative=True))
    if kind == "chirp":
        sweep = spec.get("sweep", "linear")
        if sweep not in ("linear", "log"):
            raise SchemaError(f"{key}.sweep", "must be 'linear' or 'log'")
        log = sweep == "log"
        return Chirp(
            dof,
            vec("amplitude"),
            scalar("omega0", positive=log, nonnegative=True),
            scalar("omega1", positive=log, nonnegative=True),
            scalar("t1", positive=True),
            sweep,
        )
    # multisine
    ak = f"{key}.amplitudes"
    amps = require(spec, key, "amplitudes")
    if not isinstance(amps, list) or not amps:
        raise SchemaError(ak, "must be a non-empty list (one number or per-DOF list per component)")
    a = np.stack([per_dof(x, f"{ak}.{i}", dof) for i, x in enumerate(amps)])
    omegas = number_list(require(spec, key, "omegas"), f"{key}.omegas")
    phases = number_list(spec.get("phases", [0.0] * len(amps)), f"{key}.phases")
    for name, arr in (("omegas", omegas), ("phases", phases)):
        if arr.size != len(amps):
            raise SchemaError(f"{key}.{name}", f"must have one entry per component ({len(amps)})")
    if np.any(omegas < 0):
        raise SchemaError(f"{key}.omegas", "must be >= 0")
    return Multisine(dof, a, omegas, phases)
