"""Hardware effects of the devices: the scenario's ``[hardware]`` table and each device's hardware data.

A real device is more than its inertia. The effects a scenario can switch, each ``true | false``::

    [hardware]
    saturation = true            # motor peak limits (the actuators' ctrlrange) and the thermal limit
    gravity = true               # gravity acts on the device (false: the model without gravity)
    gravity_compensation = true  # the law adds the device's gravity torques at the measured pose
    gravity_model_error = 0.0    # relative error of that model: compensation = (1 + e) g(q)
    quantization = true          # encoders: the law reads quantized joint angles and their
                                 # backward-difference velocity
    friction = true              # Coulomb (dry) joint friction, MuJoCo ``frictionloss``
    force_noise = 0.0            # force sensors (where the law uses force): noise std (N or N m)
    force_bias = 0.0             # and a constant bias (N or N m)
    electrical = false           # the motors' electrical time constant: a first-order lag of the
                                 # applied torque (off by default, below)

Defaults: *as the real device*. A device model is a real device when it carries hardware data:
``<custom><text name="hardware:JOINT" data="counts C ratio R continuous T thermal S"/></custom>``
per motor joint (encoder counts per motor revolution ``C``, gear or capstan ratio ``R``, continuous
joint torque ``T`` in N m, thermal time constant ``S`` in s); a linear axis (or any joint whose
resolution is published directly) writes ``resolution D`` (m or rad) in place of ``counts`` and
``ratio``. The peak limit is the joint's motor ``ctrlrange`` times its gear; the dry friction its
``frictionloss``. A joint whose motor winding's electrical time constant ``L / R`` is known adds
``electrical E`` (s) to its text. For a real device every switch but ``electrical`` defaults
to ``true``; for the papers' idealized mass devices (no hardware data) to ``false``, except
``gravity``, which then defaults to the model's own setting. Switching an effect on for a device that
lacks its data is an error naming the key. Joint viscous damping is part of the model (and of the
linear analysis) either way; ``friction`` switches the dry part only.

``electrical`` defaults to ``false`` for every device: the lag ``L / R`` (about 0.1 ms for the
Phantom's motors, a tenth of the 1 ms step) is that of a winding driven by a voltage; the current
amplifiers of haptic devices close a current loop around it that is faster still, so the torque
follows the command within the step. Switched on, the lag acts in the simulation and in the linear
analysis alike (:func:`teleop.sim.hardware.electrical_lag`), on the real devices (the idealized ones
have no motors to lag); it needs ``electrical`` data on every motor joint of such a device, and joint
ports (a site port's Cartesian force is not put through it).

What each effect does in the loop, and how the analysis sees it, is in :mod:`teleop.sim.hardware`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from teleop.errors import UserError
from teleop.schema import SchemaError, check_keys, number, table

__all__ = [
    "SWITCHES",
    "HARDWARE_KEYS",
    "HardwareSpec",
    "JointHardware",
    "DeviceHardware",
    "hardware_from_spec",
    "joint_hardware",
    "device_hardware",
]

SWITCHES = ("saturation", "gravity", "gravity_compensation", "quantization", "friction", "electrical")
"""The ``true | false`` keys of ``[hardware]``."""
HARDWARE_KEYS = SWITCHES + ("gravity_model_error", "force_noise", "force_bias")
_JOINT_FIELDS = ("counts", "ratio", "continuous", "thermal")
_LINEAR_FIELDS = ("resolution", "continuous", "thermal")


@dataclass(frozen=True)
class HardwareSpec:
    """The scenario's ``[hardware]`` table; ``None`` = the device's default (see the module docstring)."""

    saturation: bool | None = None
    gravity: bool | None = None
    gravity_compensation: bool | None = None
    quantization: bool | None = None
    friction: bool | None = None
    electrical: bool | None = None
    gravity_model_error: float = 0.0
    force_noise: float = 0.0
    force_bias: float = 0.0


def hardware_from_spec(x: Any) -> HardwareSpec:
    """Validate a ``[hardware]`` table (``None``: absent, every effect at its default)."""
    if x is None:
        return HardwareSpec()
    t = table(x, "hardware")
    check_keys(t, "hardware", HARDWARE_KEYS)
    out: dict[str, Any] = {}
    for k in SWITCHES:
        if k in t:
            if not isinstance(t[k], bool):
                raise SchemaError(f"hardware.{k}", "must be true or false")
            out[k] = t[k]
    if "gravity_model_error" in t:
        e = number(t["gravity_model_error"], "hardware.gravity_model_error")
        if not -1.0 <= e <= 1.0:
            raise SchemaError("hardware.gravity_model_error", "must lie in [-1, 1] (a relative error)")
        out["gravity_model_error"] = e
    for k in ("force_noise", "force_bias"):
        if k in t:
            out[k] = number(t[k], f"hardware.{k}", nonnegative=k == "force_noise")
    return HardwareSpec(**out)


@dataclass(frozen=True)
class JointHardware:
    """One motor joint's published or estimated figures (the model's ``hardware:JOINT`` text).

    Attributes
    ----------
    joint
        Joint name.
    counts
        Encoder counts per motor revolution (after quadrature decoding).
    ratio
        Gear or capstan ratio from the motor to the joint.
    step
        The encoder's resolution when the model gives it directly (``resolution R``: a linear encoder
        on a slide joint, m; or any joint, rad), else ``None``.
    continuous
        Continuous (thermal) joint torque (N m or N).
    thermal
        Thermal time constant of the winding (s).
    step
        The encoder's resolution when the model gives it directly, else ``None``.
    electrical
        The winding's electrical time constant ``L / R`` (s) when the model gives it, else ``None``.
    """

    joint: str
    counts: float
    ratio: float
    continuous: float
    thermal: float
    step: float | None = None
    electrical: float | None = None

    @property
    def resolution(self) -> float:
        """Joint motion of one encoder count: ``2 pi / (counts ratio)`` (rad), or the ``resolution``
        the model gives directly (a linear encoder on a slide joint, m)."""
        return self.step if self.step is not None else 2.0 * math.pi / (self.counts * self.ratio)


def joint_hardware(model: mujoco.MjModel) -> dict[str, JointHardware]:
    """The hardware data of a compiled model, by joint (empty for an idealized device).

    Raises
    ------
    UserError
        A malformed ``hardware:`` text (the model file is at fault).
    """
    out: dict[str, JointHardware] = {}
    for i in range(model.ntext):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) or ""
        if not name.startswith("hardware:"):
            continue
        joint = name.removeprefix("hardware:")
        adr, size = int(model.text_adr[i]), int(model.text_size[i])
        words = bytes(model.text_data[adr : adr + size]).rstrip(b"\0").decode().split()
        if len(words) % 2 or len(words) == 0:
            raise UserError(f"model text {name!r}: expected pairs 'counts C ratio R continuous T thermal S'")
        vals = dict(zip(words[::2], words[1::2], strict=True))
        if set(vals) - {"electrical"} not in (set(_JOINT_FIELDS), set(_LINEAR_FIELDS)):
            raise UserError(
                f"model text {name!r}: needs exactly the fields {', '.join(_JOINT_FIELDS)} "
                f"or {', '.join(_LINEAR_FIELDS)} (and optionally electrical)"
            )
        try:
            nums = {k: float(v) for k, v in vals.items()}
        except ValueError:
            raise UserError(f"model text {name!r}: every field needs a number") from None
        if not all(math.isfinite(v) and v > 0 for v in nums.values()):
            raise UserError(f"model text {name!r}: every field must be a positive number")
        step = nums.pop("resolution", None)
        electrical = nums.pop("electrical", None)
        counts, ratio = nums.pop("counts", 1.0), nums.pop("ratio", 1.0)
        out[joint] = JointHardware(joint, counts, ratio, step=step, electrical=electrical, **nums)
    return out


@dataclass(frozen=True)
class DeviceHardware:
    """The effects that act on one device, resolved from the scenario's table and the device's data.

    Attributes
    ----------
    device
        The scenario's device name.
    real
        Whether the model carries hardware data (a real device).
    joints
        Its motor joints' figures (those still in the simulated model).
    saturation, gravity, compensation, quantization, friction, electrical
        The effects that act.
    model_error
        Relative error of the gravity model (``compensation = (1 + e) g(q)``).
    force_noise, force_bias
        Force-sensor noise (standard deviation) and bias, N or N m.
    """

    device: str
    real: bool
    joints: dict[str, JointHardware]
    saturation: bool
    gravity: bool
    compensation: bool
    quantization: bool
    friction: bool
    model_error: float
    force_noise: float
    force_bias: float
    electrical: bool = False

    @property
    def residual_gravity_scale(self) -> float:
        """Factor on gravity of the compensated dynamics: ``g - (1 + e) g = -e g`` (1 uncompensated,
        0 without gravity)."""
        if not self.gravity:
            return 0.0
        return -self.model_error if self.compensation else 1.0

    @property
    def any_effect(self) -> bool:
        """Whether anything acts in the loop (saturation, compensation, quantization, force sensing,
        the electrical lag)."""
        return bool(
            self.electrical
            or self.saturation
            or (self.gravity and self.compensation)
            or self.quantization
            or self.force_noise
            or self.force_bias
        )


def device_hardware(
    name: str, model: mujoco.MjModel, spec: HardwareSpec, locked: Sequence[str] = ()
) -> DeviceHardware:
    """Resolve ``spec`` for device ``name`` on its model (``locked``: joints the scenario removes).

    Raises
    ------
    UserError
        An effect switched on for a device without the data it needs (``hardware.KEY: ...``).
    """
    data = joint_hardware(model)
    present = {model.joint(j).name for j in range(model.njnt)} - set(locked)
    joints = {j: h for j, h in data.items() if j in present}
    real = bool(data)
    model_gravity = bool(np.any(model.opt.gravity)) and not (
        model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    )

    def pick(key: str, default: bool) -> bool:
        v = getattr(spec, key)
        return default if v is None else bool(v)

    saturation = pick("saturation", real)
    quantization = pick("quantization", real)
    friction = pick("friction", real)
    gravity = pick("gravity", model_gravity)
    compensation = pick("gravity_compensation", real)
    if saturation and not real and not _limited_motors(model):
        raise SchemaError(
            "hardware.saturation", f"device {name!r} has no limited motors (an idealized model)"
        )
    if quantization and not joints:
        raise SchemaError(
            "hardware.quantization",
            f"device {name!r} has no encoder data (hardware:JOINT texts in its model)",
        )
    if friction and not real:
        raise SchemaError("hardware.friction", f"device {name!r} has no friction data (an idealized model)")
    electrical = pick("electrical", False) and real  # the idealized devices have no motors to lag
    if electrical:
        motors = {model.joint(j).name for j in range(model.njnt) if _motor_joint(model, j)} & present
        lacking = sorted(j for j in motors if j not in joints or joints[j].electrical is None)
        if not joints or lacking:
            raise SchemaError(
                "hardware.electrical",
                f"device {name!r} has no electrical time constant (an 'electrical' field in the "
                f"hardware:JOINT texts) for {', '.join(lacking) or 'its motors'}",
            )
    if gravity and not model_gravity:
        raise SchemaError("hardware.gravity", f"device {name!r}: its model has no gravity to switch on")
    return DeviceHardware(
        device=name,
        real=real,
        joints=joints,
        saturation=saturation,
        gravity=gravity,
        compensation=compensation and gravity,
        quantization=quantization,
        friction=friction,
        model_error=spec.gravity_model_error,
        force_noise=spec.force_noise,
        force_bias=spec.force_bias,
        electrical=electrical,
    )


def _motor_joint(model: mujoco.MjModel, jid: int) -> bool:
    """Whether a motor drives joint ``jid``."""
    trn = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    return any(
        int(model.actuator_trntype[i]) in trn and int(model.actuator_trnid[i, 0]) == jid
        for i in range(model.nu)
    )


def _limited_motors(model: mujoco.MjModel) -> bool:
    return any(bool(model.actuator_ctrllimited[i]) for i in range(model.nu))
