"""What a run computed (:class:`SimResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

if TYPE_CHECKING:
    from teleop.sim.guard import GuardLog
    from teleop.sim.wave import WaveLog

__all__ = ["SimResult"]


@dataclass(frozen=True, eq=False)
class SimResult:
    """What a run computed, up to where it stopped (``steps`` of ``n_steps``).

    Attributes
    ----------
    scenario
        Scenario name.
    dt
        Time step (s).
    port_names, port_sizes, labels
        The ports, their DOF counts and one label per DOF (``port`` or ``port.joint`` / ``port.x``).
    time
        ``(K + 1,)`` step boundaries ``k dt`` (s) (the kept ones when ``stride > 1``).
    position, velocity
        ``(K + 1, n)`` port positions (relative to the operating point) and velocities.
    force
        ``(K, n)`` port force ``F_k`` held over step ``k`` (applied *to* the robot).
    control
        ``(K, n)`` controller forces ``U_k``.
    energy
        ``(K + 1, P)`` energy into the teleoperator through each port (J), 0 at ``t = 0``.
    total_energy
        ``(K + 1,)`` the sum over ports.
    qpos
        Per device, ``(K + 1, nq)`` joint positions of the simulated model.
    models, device_names
        The simulated models (timestep, armature and damping set) and the devices' names.
    n_steps
        Steps requested.
    status
        ``"completed"``, ``"diverged"`` or ``"interrupted"``.
    message
        ``diverged at t = ... s: why`` or ``interrupted at t = ... s``; ``None`` when completed.
    stop_time
        Time of the offending sample (diverged) or of the last step (interrupted), else ``None``.
    wall_time
        Seconds spent in the loop and its checks.
    notes
        What was added to the models (armature, damping, tendons).
    stride
        Every ``stride``-th step boundary is kept in the series (and the last one): 1 unless the run
        streamed (:mod:`teleop.sim.stream`); ``time`` holds the kept boundaries' times, ``force``
        and ``control`` the steps that start at them.
    steps_done
        Steps simulated (``None``: ``force.shape[0]``, every step kept).
    stats
        The summary's extremes over every step (:class:`teleop.sim.stream.RunStats`), ``None``
        when they are to be read from the arrays.
    actuators
        Labels (``device.joint``) of the motor joints with saturation or gravity compensation
        (:mod:`teleop.sim.hardware`); empty without hardware effects.
    actuator_demand, actuator_torque
        ``(K, a)``: the torque the law (and gravity compensation) asked for and the one applied.
    actuator_limit
        ``(K, a)``: the limit in force at every step (the peak, or the continuous one while the thermal
        model says so; ``inf``: none).
    actuator_peak, actuator_continuous
        ``(a,)``: peak and continuous limits (``inf``: none).
    saturated_steps
        ``(a,)``: steps in which ``|demand|`` exceeded the limit in force.
    guard
        What the run-time guard did (:class:`teleop.sim.guard.GuardLog`), ``None`` without one.
    wave
        The wave channels' energies (:class:`teleop.sim.wave.WaveLog`), ``None`` without them.
    """

    scenario: str
    dt: float
    port_names: tuple[str, ...]
    port_sizes: tuple[int, ...]
    labels: tuple[str, ...]
    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    control: np.ndarray
    energy: np.ndarray
    total_energy: np.ndarray
    qpos: tuple[np.ndarray, ...]
    models: tuple[mujoco.MjModel, ...]
    device_names: tuple[str, ...]
    n_steps: int
    status: str
    message: str | None
    stop_time: float | None
    wall_time: float
    notes: tuple[str, ...] = field(default=())
    stride: int = 1
    steps_done: int | None = None
    stats: Any = None
    actuators: tuple[str, ...] = field(default=())
    actuator_demand: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    actuator_torque: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    actuator_limit: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    actuator_peak: np.ndarray = field(default_factory=lambda: np.zeros(0))
    actuator_continuous: np.ndarray = field(default_factory=lambda: np.zeros(0))
    saturated_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    guard: GuardLog | None = None
    wave: WaveLog | None = None

    @property
    def steps(self) -> int:
        """Steps simulated (``K``)."""
        return self.force.shape[0] if self.steps_done is None else self.steps_done

    @property
    def partial(self) -> bool:
        """Whether the run stopped before ``n_steps``."""
        return self.status != "completed"

    @property
    def diverged(self) -> bool:
        return self.status == "diverged"

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.steps * self.dt / self.wall_time if self.wall_time > 0 else float("inf")

    def port_slice(self, port: int) -> slice:
        """The DOF columns of port number ``port``."""
        off = int(sum(self.port_sizes[:port]))
        return slice(off, off + self.port_sizes[port])
