"""The impedance of a device or of a scenario's teleoperator at chosen frequencies, as data.

:func:`linearize_model` loads and linearizes an MJCF model at its ports; :func:`model_response` and
:func:`scenario_response` evaluate ``Z(j omega)`` with the facts a report needs (``teleop
linearize`` prints them; other front ends can reuse them).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from analysis.linearize import Linearization, QposSpec, linearize
from analysis.ports import ModelError
from analysis.results import jsonable
from teleop.catalog import list_scenarios
from teleop.errors import UserError
from teleop.pipeline import build

__all__ = ["linearize_model", "model_response", "is_scenario", "scenario_response"]


def linearize_model(
    path: str,
    ports: Sequence[str],
    *,
    lock: Sequence[str] = (),
    qpos: QposSpec = None,
    route: str = "structural",
) -> Linearization:
    """Load an MJCF file and linearize it at its ports (:func:`analysis.linearize.linearize`); model
    errors become :class:`teleop.errors.UserError`."""
    try:
        return linearize(path, ports, qpos=qpos, lock=lock, route=route)
    except ModelError as exc:
        raise UserError(str(exc)) from None


def model_response(lin: Linearization, omega: np.ndarray) -> dict[str, Any]:
    """A linearized model at its ports: ``Z(j omega)`` (real and imaginary parts, frequency x row x
    column), the port labels, ``M``, ``B``, ``K`` at the ports when the rigid form applies, and the
    linearization's facts (``teleop linearize --json``)."""
    z = lin.impedance(omega)
    return jsonable(
        {
            "ports": list(lin.port_names),
            "omega": omega,
            "real": z.real,
            "imag": z.imag,
            "labels": list(lin.labels),
            "route": lin.route,
            "form": lin.form,
            "M": lin.port_M,
            "B": lin.port_B,
            "K": lin.port_K,
            "locked": list(lin.locked),
            "lock_method": lin.lock_method,
            "removed": {k: list(v) for k, v in lin.removed.items()},
            "dofs": list(lin.dofs),
            "coordinates": list(lin.coordinates),
            "qpos": lin.qpos,
            "qpos_shift": lin.qpos_shift,
        }
    )


def is_scenario(arg: str) -> bool:
    """Whether ``arg`` names a scenario (a ``.toml`` path or a bundled name) rather than a model file."""
    return arg.endswith(".toml") or arg in {name for name, _ in list_scenarios()}


def scenario_response(name: str, overrides: Sequence[str], omega: np.ndarray) -> dict[str, Any]:
    """A scenario's closed-loop teleoperator at its ports: ``Z(j omega)`` (real and imaginary parts),
    the ports, their sizes and DOF labels, the build's notes (``teleop linearize SCENARIO --json``)."""
    system = build(name, overrides)
    z = system.teleoperator.freqresp(omega)
    labels = [
        f"{p}[{k}]" if m > 1 else p
        for p, m in zip(system.port_names, system.port_sizes, strict=True)
        for k in range(m)
    ]
    return jsonable(
        {
            "scenario": system.scenario.name,
            "ports": list(system.port_names),
            "sizes": list(system.port_sizes),
            "omega": omega,
            "real": z.real,
            "imag": z.imag,
            "labels": labels,
            "notes": system.notes,
        }
    )
