"""Run-time guards: what the ``[guard]`` table of a scenario (or ``--guard NAME``) asks for.

A guard watches the energy the control law exchanges with the devices at every port, every step, and
removes what the law would generate (:mod:`teleop.sim.guard` runs it). This module only validates
the request; the algorithms, their energy accounting and the distribution rule are documented
there and in ``docs/guards.md``.

``[guard]`` keys
----------------
``type``
    ``"none"``, ``"tdpa"`` (time-domain passivity observer and controller), ``"tank"`` (energy
    tank, two-layer approach) or ``"wave"`` (wave variables on the law's delayed channels).
``rule`` (``tdpa``, network form)
    How a deficit is distributed over the ports: ``"output"`` (default: in proportion to the energy
    leaving the law through each port in the step) or ``"equal"`` (the same damping at every port).
``form`` (``tdpa``)
    ``"auto"`` (default: ``"channel"`` when the law has delayed terms, ``"network"`` otherwise),
    ``"network"`` (one observer of the whole law, every port's energy summed at once) or
    ``"channel"`` (the time-delay variant: each port may emit only the energy it kept and the energy
    the other ports sent it over the channels, which arrives after the channel's delay; the damper
    acts at the receiving port).
``tanks`` (``tank``)
    ``"shared"`` (default: one tank for the whole law) or ``"port"`` (one tank per port, filled by
    what the port takes in and by the energy the other ports send it over the channels, delayed as
    the channel's signals are).
``forward`` (per-port budgets: ``tdpa`` in the channel form, ``tank`` with ``tanks = "port"``)
    The time constant (s, default 0.02) with which the budget a port holds and does not use moves
    on into its channels, shared as its input is (``0``: never; see :mod:`teleop.sim.guard`).
``initial``, ``capacity`` (``tank``)
    The tank's initial level and its upper bound (J; defaults 0 and 1), per tank. Energy the law
    absorbs beyond the capacity is dissipated (recorded as such).
``impedance`` (``wave``)
    The wave impedance ``b`` (N s/m or N m s/rad per DOF, default 1): the law's delayed
    measurements are replaced by wave channels (Niemeyer and Slotine; :mod:`teleop.sim.wave`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from teleop.schema import SchemaError, check_keys, number, table

__all__ = ["GUARDS", "GuardSpec", "guard_from_table", "guard_override"]

GUARDS = ("none", "tdpa", "tank", "wave")
"""The guard types (``--guard NAME``)."""

_KEYS = {
    "none": (),
    "tdpa": ("rule", "form", "forward"),
    "tank": ("initial", "capacity", "tanks", "forward"),
    "wave": ("impedance",),
}
_CHOICES = {"rule": ("output", "equal"), "form": ("auto", "network", "channel"), "tanks": ("shared", "port")}


@dataclass(frozen=True)
class GuardSpec:
    """A validated ``[guard]`` table.

    Attributes
    ----------
    type
        One of :data:`GUARDS`.
    rule
        TDPA: ``"output"`` or ``"equal"``.
    form
        TDPA: ``"auto"``, ``"network"`` or ``"channel"``.
    tanks
        Tank: ``"shared"`` or ``"port"``.
    forward
        Per-port budgets: the time constant (s) with which a port's unused budget moves on into its
        channels (``0``: never).
    initial, capacity
        Tank: initial level and upper bound (J), of each tank.
    impedance
        Wave: the wave impedance ``b`` (N s/m or N m s/rad), ``> 0``.
    """

    type: str = "none"
    rule: str = "output"
    form: str = "auto"
    tanks: str = "shared"
    forward: float = 0.02
    initial: float = 0.0
    capacity: float = 1.0
    impedance: float = 1.0

    @property
    def active(self) -> bool:
        """Whether a guard runs at all."""
        return self.type != "none"

    def to_json(self) -> dict[str, Any]:
        """The keys that apply to its type."""
        return {"type": self.type, **{k: getattr(self, k) for k in _KEYS[self.type]}}


def guard_from_table(x: Any, key: str = "guard") -> GuardSpec:
    """Validate a ``[guard]`` table (``None``: no guard).

    Raises
    ------
    SchemaError
        Not a table, an unknown type or key, a bad rule, form or tanks, a negative or non-finite
        tank level, or an initial level above the capacity.
    """
    if x is None:
        return GuardSpec()
    x = table(x, key)
    if "type" not in x:
        raise SchemaError(f"{key}.type", f"missing (one of {', '.join(GUARDS)})")
    kind = x["type"]
    if kind not in GUARDS:
        raise SchemaError(f"{key}.type", f"must be one of {', '.join(GUARDS)} (got {kind!r})")
    check_keys(x, key, ("type",) + _KEYS[kind])
    out: dict[str, Any] = {"type": kind}
    for k, choices in _CHOICES.items():
        if k in x:
            if x[k] not in choices:
                raise SchemaError(f"{key}.{k}", f"must be one of {', '.join(choices)} (got {x[k]!r})")
            out[k] = x[k]
    for k in ("initial", "capacity", "forward", "impedance"):
        if k in x:
            out[k] = number(x[k], f"{key}.{k}", nonnegative=True)
    if out.get("impedance", 1.0) <= 0:
        raise SchemaError(f"{key}.impedance", "must be > 0")
    spec = GuardSpec(**out)
    if spec.initial > spec.capacity:
        raise SchemaError(f"{key}.initial", f"exceeds the capacity ({spec.capacity:g} J)")
    return spec


def guard_override(name: str) -> tuple[str, Mapping[str, Any]]:
    """The scenario override that ``--guard NAME`` stands for (the whole ``[guard]`` table replaced)."""
    return ("guard", {"type": name})
