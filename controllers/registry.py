"""Build a control law from a scenario's ``[controller]`` table.

The table holds ``law`` plus the law's own keys. Each law names exactly the keys it accepts; any
other key is a one-line :class:`~controllers.errors.GainError` naming ``controller.KEY``.

==========================  =================================================================
``law``                     keys
==========================  =================================================================
``peb``                     ``alpha``, ``Kp``, ``Kv``, ``Bd`` (local damping; per robot
                            ``[m1, m2, s]``), ``delay``, ``velocity_cutoff``
``four_channel``            ``alpha``, ``Kp_m``, ``Kv_m``, ``Kp_s``, ``Kv_s``, ``Kp_1``, ``Kv_1``,
                            ``Kp_4m``, ``Kv_4m``, ``C_2m``, ``C_3``, ``C_5``, ``C_6m``, ``delay``,
                            ``velocity_cutoff``
``position_position``       ``Kp_m``, ``Kv_m``, ``Kp_s``, ``Kv_s``, ``Kp_1``, ``Kv_1``, ``Kp_4``,
                            ``Kv_4`` (3 x 3 matrices), ``delay``, ``velocity_cutoff``
``virtual_environment``     ``M0``, ``Km``, ``bm``, ``K0``, ``b0``, ``Kij`` and ``bij``
                            (``[K12, K13, K23]``), ``delay``
==========================  =================================================================
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from controllers.errors import GainError
from controllers.four_channel import four_channel, peb
from controllers.linear import LinearLaw
from controllers.position_position import position_position
from controllers.virtual_environment import mesh, virtual_environment

__all__ = ["LAWS", "build_law"]

_COMMON = ("delay", "velocity_cutoff")


def _peb(t: Mapping[str, Any], sizes: Sequence[int]) -> LinearLaw:
    return peb(t["Kp"], t["Kv"], t["alpha"], dof=sizes[0], **_opt(t, ("Bd",) + _COMMON))


def _four_channel(t: Mapping[str, Any], sizes: Sequence[int]) -> LinearLaw:
    keys = ("Kp_m", "Kv_m", "Kp_s", "Kv_s", "Kp_1", "Kv_1", "Kp_4m", "Kv_4m")
    extra = ("C_2m", "C_3", "C_5", "C_6m")
    return four_channel(t["alpha"], **{k: t[k] for k in keys}, **_opt(t, extra + _COMMON), dof=sizes[0])


def _position_position(t: Mapping[str, Any], sizes: Sequence[int]) -> LinearLaw:
    keys = ("Kp_m", "Kv_m", "Kp_s", "Kv_s", "Kp_1", "Kv_1", "Kp_4", "Kv_4")
    return position_position(*(t[k] for k in keys), **_opt(t, _COMMON))


def _pairs(value: object, name: str) -> dict[tuple[int, int], float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise GainError(f"controller.{name} must be [K12, K13, K23]")
    return {(0, 1): value[0], (0, 2): value[1], (1, 2): value[2]}


def _virtual_environment(t: Mapping[str, Any], sizes: Sequence[int]) -> LinearLaw:
    kc = mesh(3, _pairs(t["Kij"], "Kij"), "controller.Kij")
    bc = mesh(3, _pairs(t["bij"], "bij"), "controller.bij") if "bij" in t else None
    return virtual_environment(t["Km"], t["M0"], t["K0"], kc, bc=bc, **_opt(t, ("bm", "b0", "delay")))


def _opt(t: Mapping[str, Any], keys: Sequence[str]) -> dict[str, Any]:
    return {k: t[k] for k in keys if k in t}


# law -> (builder, required keys, optional keys, number of robots or None)
LAWS: dict[
    str, tuple[Callable[[Mapping[str, Any], Sequence[int]], LinearLaw], tuple[str, ...], tuple[str, ...], int]
] = {
    "peb": (_peb, ("alpha", "Kp", "Kv"), ("Bd",) + _COMMON, 3),
    "four_channel": (
        _four_channel,
        ("alpha", "Kp_m", "Kv_m", "Kp_s", "Kv_s", "Kp_1", "Kv_1", "Kp_4m", "Kv_4m"),
        ("C_2m", "C_3", "C_5", "C_6m") + _COMMON,
        3,
    ),
    "position_position": (
        _position_position,
        ("Kp_m", "Kv_m", "Kp_s", "Kv_s", "Kp_1", "Kv_1", "Kp_4", "Kv_4"),
        _COMMON,
        3,
    ),
    "virtual_environment": (_virtual_environment, ("M0", "Km", "K0", "Kij"), ("bm", "b0", "bij", "delay"), 3),
}


def build_law(table: Mapping[str, Any], port_sizes: Sequence[int]) -> LinearLaw:
    """The control law described by a scenario's ``[controller]`` table.

    Parameters
    ----------
    table
        ``{"law": NAME, ...keys of that law}``.
    port_sizes
        DOFs of each scenario port, in order (checked against the law's layout).

    Raises
    ------
    GainError
        Unknown law, unknown or missing key, bad value, or a port layout the law does not fit.
    """
    if "law" not in table:
        raise GainError("controller.law: missing (one of " + ", ".join(LAWS) + ")")
    law = table["law"]
    if law not in LAWS:
        raise GainError(f"controller.law: unknown law {law!r} (one of {', '.join(LAWS)})")
    builder, required, optional, robots = LAWS[law]
    keys = set(table) - {"law"}
    unknown = sorted(keys - set(required) - set(optional))
    if unknown:
        raise GainError(f"controller.{unknown[0]}: unknown key for law {law!r}")
    missing = [k for k in required if k not in table]
    if missing:
        raise GainError(f"controller.{missing[0]}: missing (required by law {law!r})")
    if len(port_sizes) != robots:
        raise GainError(f"controller.law: {law!r} needs {robots} ports, the scenario has {len(port_sizes)}")
    try:
        result = builder(table, port_sizes)
    except GainError as exc:
        msg = str(exc)
        raise GainError(msg if msg.startswith("controller.") else f"controller.{msg}") from None
    if tuple(result.ports) != tuple(port_sizes):
        raise GainError(
            f"controller.law: {law!r} acts on port sizes {list(result.ports)}, "
            f"the scenario's are {list(port_sizes)}"
        )
    return result
