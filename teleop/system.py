"""From a scenario to the objects that both the simulation and the analysis use.

One definition, two views: every device is compiled once (with its locked joints removed) and
linearized at its operating point; the control law is built once from the scenario's
``[controller]`` table. The simulation steps exactly ``Device.model`` under
``law.discretize(dt)``; the analysis closes the loop of the same linearized devices with the same
law (``System.teleoperator``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from analysis.linearize import Linearization, linearize
from analysis.mjcf import compile_spec, load_spec
from analysis.network import NPort, block_diagonal
from analysis.ports import ModelError
from controllers.linear import LinearLaw
from controllers.port_impedance import close_loop
from controllers.registry import build_law
from teleop.errors import UserError
from teleop.hardware import DeviceHardware, device_hardware
from teleop.limits import EIG_SECONDS_PER_N3, SAMPLED_COPIES, check_job, sampled_dimension
from teleop.scenario import DeviceSpec, Scenario

__all__ = ["Device", "System", "build_system", "free_modes"]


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
    hardware
        The hardware effects acting on it (:mod:`teleop.hardware`). With gravity compensation the
        linearization is of the compensated dynamics (gravity scaled by
        :attr:`~teleop.hardware.DeviceHardware.residual_gravity_scale`); ``gravity`` is the gravity
        the simulation applies (the model's, or zero when ``hardware.gravity`` is off).
    gravity
        ``(3,)`` m/s^2.
    """

    spec: DeviceSpec
    lin: Linearization
    port_names: tuple[str, ...]
    hardware: DeviceHardware | None = None
    gravity: np.ndarray | None = None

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


def build_system(scn: Scenario, linearized: dict[tuple, Any] | None = None) -> System:
    """Compile, lock and linearize every device, build the law, and close the loop.

    ``linearized`` (optional) holds linearizations already made, keyed by model file, ports,
    operating point and locked joints; a device found there is not linearized again and a new one
    is added (so many variants of one scenario linearize each distinct device once). It holds the
    closed loops made as well, keyed by those devices, the port names and the controller table: the
    variants of a batch that differ only in their terminations share one law and one teleoperator.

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
        try:
            source = load_spec(spec.model_path)
            full = compile_spec(source)
        except ModelError as exc:
            raise UserError(f"devices.{spec.name}: {exc}") from None
        hw = device_hardware(spec.name, full, scn.hardware, locked=spec.lock)
        gravity = np.array(full.opt.gravity, dtype=float) * (1.0 if hw.gravity else 0.0)
        scale = hw.residual_gravity_scale
        key = (str(Path(spec.model_path).resolve()), spec.ports, spec.qpos, spec.lock, scale)
        lin = None if linearized is None else linearized.get(key)
        if lin is None:
            if scale != 1.0:  # the compensated dynamics: g - (1 + e) g = -e g
                source.option.gravity = np.array(full.opt.gravity, dtype=float) * scale
            try:
                lin = linearize(source, list(spec.ports), qpos=qpos, lock=list(spec.lock))
            except ModelError as exc:
                raise UserError(f"devices.{spec.name}: {exc}") from None
            if linearized is not None:
                linearized[key] = lin
        devices.append(
            Device(
                spec=spec,
                lin=lin,
                port_names=tuple(by_device.get(spec.name, ())),
                hardware=hw,
                gravity=gravity,
            )
        )
    sizes = tuple(scn.ports[k].dof for k in names)
    loop_key = (
        "closed loop",
        tuple(id(d.lin) for d in devices),
        tuple(names),
        sizes,
        _table_key(scn.controller),
    )
    if linearized is not None and loop_key in linearized:
        _, law, z_dev, tele = linearized[loop_key]  # the Linearizations held there keep the ids valid
        _check_sampled_size(scn, law, devices)
        return System(scn, tuple(devices), law, z_dev, tele, tuple(names), sizes, _lock_notes(devices))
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
    if linearized is not None:
        linearized[loop_key] = (tuple(d.lin for d in devices), law, z_dev, tele)
    return System(scn, tuple(devices), law, z_dev, tele, tuple(names), sizes, _lock_notes(devices))


def _lock_notes(devices: Sequence[Device]) -> list[str]:
    return [
        f"{d.spec.name}: locked {', '.join(d.lin.locked)} ({d.lin.lock_method})"
        for d in devices
        if d.lin.locked
    ]


def _table_key(value: Any) -> Any:
    """A hashable, exact key of a scenario table (nested dicts, lists and numbers)."""
    if isinstance(value, dict):
        return tuple(sorted((str(k), _table_key(v)) for k, v in value.items()))
    if isinstance(value, (list, tuple)):
        return ("list", tuple(_table_key(v) for v in value))
    if isinstance(value, np.ndarray):
        return ("array", value.shape, tuple(value.ravel().tolist()))
    return (type(value).__name__, value)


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


def free_modes(system: System) -> np.ndarray:
    """Orthonormal port-DOF directions along which the terminated teleoperator moves as a free mass.

    With the scenario's terminations ``T`` added to the teleoperator impedance, a direction ``v``
    is free (a rigid-body mode of the loop as simulated) when ``(Z + T)(s) v`` vanishes like ``s``
    as ``s -> 0``: no spring and no damper holds it, so a net impulse makes the positions drift
    along ``v`` at a bounded velocity (what ``marginal`` allows). Found from the singular values of
    ``(Z + T)(j w)`` at two low frequencies a decade apart: the free ones are tiny and shrink
    tenfold with ``w`` (a spring's grow, a damper's stay); their directions are the singular
    vectors at the lower one. Returns ``(n, r)``, ``r = 0`` when nothing is free.
    """
    tele = system.teleoperator
    chars = tele.characteristic_frequencies()
    w1 = 1e-3 * min(1.0, float(np.min(chars, initial=1.0)))
    omega = np.array([w1, 0.1 * w1])
    terms = [system.scenario.ports[p].termination.freqresp(omega) for p in system.port_names]
    n = tele.n
    tv = np.zeros((2, n, n), dtype=complex)
    off = 0
    for t in terms:
        m = t.shape[-1]
        tv[:, off : off + m, off : off + m] = t
        off += m
    z = tele.freqresp(omega) + tv
    if not np.all(np.isfinite(z)):
        return np.zeros((n, 0))
    sv1 = np.linalg.svd(z[0], compute_uv=False)
    _, sv2, vh = np.linalg.svd(z[1])
    big = float(sv1[0]) if sv1.size else 0.0
    r = int(np.sum((sv1 <= 1e-6 * big) & (sv2 <= 0.2 * sv1)))  # singular values shrinking like w
    if r == 0:
        return np.zeros((n, 0))
    vecs = vh[n - r :].conj()
    vecs = vecs * np.exp(-1j * np.angle(vecs[np.arange(r), np.argmax(np.abs(vecs), axis=1)]))[:, None]
    q, _ = np.linalg.qr(np.real(vecs).T)
    return q
