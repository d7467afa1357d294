"""From a scenario to the objects that both the simulation and the analysis use.

One definition, two views: every device is compiled once (with its locked joints removed) and
linearized at its operating point; the control law is built once from the scenario's
``[controller]`` table. The simulation steps exactly ``Device.model`` under
``law.discretize(dt)``; the analysis closes the loop of the same linearized devices with the same
law (``System.teleoperator``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from analysis.linearize import Linearization, linearize
from analysis.network import NPort, block_diagonal
from analysis.ports import ModelError
from controllers.linear import LinearLaw
from controllers.port_impedance import close_loop
from controllers.registry import build_law
from teleop.errors import UserError
from teleop.limits import EIG_SECONDS_PER_N3, SAMPLED_COPIES, check_job, sampled_dimension
from teleop.scenario import DeviceSpec, Scenario

__all__ = ["Device", "System", "build_system"]


@dataclass(frozen=True, eq=False)
class Device:
    """One robot of the scenario.

    Attributes
    ----------
    spec
        Its scenario entry.
    lin
        Its linearization at the operating point (``lin.model`` is the model that is simulated:
        locked joints already removed).
    port_names
        The scenario's names of its ports, in order (``device.port`` when the name is ambiguous).
    """

    spec: DeviceSpec
    lin: Linearization
    port_names: tuple[str, ...]

    @property
    def model(self) -> mujoco.MjModel:
        return self.lin.model

    @property
    def qpos(self) -> np.ndarray:
        """The operating point (of ``model``)."""
        return self.lin.qpos


@dataclass(frozen=True, eq=False)
class System:
    """Devices, law and the analysis view of a scenario.

    Attributes
    ----------
    scenario
        The validated scenario.
    devices
        The robots, in port order.
    law
        The control law (continuous-time definition).
    device_impedance
        Block-diagonal open-loop impedance of the devices at the scenario's ports.
    teleoperator
        The closed-loop teleoperator n-port (impedance), ports in scenario order.
    port_names, port_sizes
        The scenario's ports.
    """

    scenario: Scenario
    devices: tuple[Device, ...]
    law: LinearLaw
    device_impedance: NPort
    teleoperator: NPort
    port_names: tuple[str, ...]
    port_sizes: tuple[int, ...]
    notes: list[str] = field(default_factory=list)


def build_system(scn: Scenario, linearized: dict[tuple, Linearization] | None = None) -> System:
    """Compile, lock and linearize every device, build the law, and close the loop.

    ``linearized`` (optional) holds linearizations already made, keyed by model file, ports,
    operating point and locked joints; a device found there is not linearized again and a new one
    is added (so many variants of one scenario linearize each distinct device once).

    Raises
    ------
    UserError
        A model that does not compile, a port or joint it does not have, bad gains.
    """
    names = list(scn.ports)
    by_device: dict[str, list[str]] = {}
    for key, p in scn.ports.items():
        by_device.setdefault(p.device, []).append(key)
    devices = []
    for spec in scn.devices:
        qpos = np.asarray(spec.qpos, dtype=float) if spec.qpos else None
        key = (str(Path(spec.model_path).resolve()), spec.ports, spec.qpos, spec.lock)
        lin = None if linearized is None else linearized.get(key)
        if lin is None:
            try:
                lin = linearize(spec.model_path, list(spec.ports), qpos=qpos, lock=list(spec.lock))
            except ModelError as exc:
                raise UserError(f"devices.{spec.name}: {exc}") from None
            if linearized is not None:
                linearized[key] = lin
        devices.append(Device(spec=spec, lin=lin, port_names=tuple(by_device.get(spec.name, ()))))
    sizes = tuple(scn.ports[k].dof for k in names)
    z_dev = block_diagonal([d.lin.network for d in devices], names=names)
    if tuple(z_dev.ports) != sizes:
        raise UserError(
            f"ports: the models' port sizes {list(z_dev.ports)} differ from the scenario's {list(sizes)}"
        )
    law = build_law(scn.controller, sizes)
    _check_sampled_size(scn, law, devices)
    tele = close_loop(z_dev, law)
    tele = NPort(
        form=tele.form,
        ports=tele.ports,
        evaluator=tele.evaluator,
        rational=tele.rational,
        names=tuple(names),
        hints=tele.hints,
        batch_shape=tele.batch_shape,
    )
    notes = [
        f"{d.spec.name}: locked {', '.join(d.lin.locked)} ({d.lin.lock_method})"
        for d in devices
        if d.lin.locked
    ]
    return System(scn, tuple(devices), law, z_dev, tele, tuple(names), sizes, notes)


def _check_sampled_size(scn: Scenario, law: LinearLaw, devices: list[Device]) -> None:
    """Refuse a law whose delay lines make the sampled loop too big to build (:mod:`teleop.limits`)."""
    n = law.n
    base = 2 * sum(int(d.model.nv) for d in devices) + 8 * n
    dim = sampled_dimension([t.delay for t in law.terms], scn.dt, n, base)
    check_job(
        f"the sampled loop at dt = {scn.dt:g} s would have {dim} states",
        "controller.delay",
        memory=SAMPLED_COPIES * 8.0 * dim * dim,
        seconds=EIG_SECONDS_PER_N3 * float(dim) ** 3,
        lower="shorten the delay or lengthen dt",
    )
