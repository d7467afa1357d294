"""The closed loop's fast per-step path against a plain reference loop, bit for bit.

:meth:`teleop.sim.Simulation.advance` copies through memoryviews, runs a tight loop when nothing but
the law and the devices act, and steps the hardware stages of a single run on Python floats
(:meth:`teleop.sim.hardware.HardwareStage.bind`). The reference here is the loop as the module
docstrings write it, in plain numpy: the vectorized stages (:meth:`HardwareStage.sense` and
:meth:`HardwareStage.actuate` on ``(1, width)`` row views), ``G @ row`` by ``np.dot``, numpy slice
copies into and out of MuJoCo. Every bundled scenario, and hardware variants that switch on the
stages the bundled ones leave off (electrical lag, force-sensor noise and bias), must give the same
history, the same MuJoCo state and the same actuator records, to the last bit.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop.catalog import list_scenarios
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import build_system

STEPS = 400
RECORDS = ("demand", "torque", "limit", "saturated", "peak_demand", "peak_torque", "theta", "current")


def reference(sim: Simulation, steps: int, operator=None) -> None:
    """Steps ``0 .. steps - 1`` of ``sim``'s history by the plain loop (joint ports, no delay lines),
    with the ``operator``'s forces as :meth:`Simulation.advance` documents them."""
    plan, W, hw = sim.plan, sim.history, sim.hardware
    assert not plan.delays and all(not dv.sites for dv in plan.devices)
    R, cin = plan.columns.R, plan.columns.input
    devices = [(dv, *sim.device_data(dv.name)) for dv in plan.devices]
    for k in range(steps):
        if operator is not None:
            out = W[k, cin].copy()
            operator.step(k * sim.dt, W[k, plan.xcol] + plan.xoff, W[k, plan.vcol], out)
            W[k, cin] = out
        if hw is not None:
            hw.sense(W[k : k + 1], k)
        W[k + 1, :R] = np.dot(plan.G, W[k])
        if hw is not None:
            hw.actuate(W[k : k + 1], W[k + 1 : k + 2], k)
        for dv, m, d in devices:
            d.qfrc_applied[:] = W[k + 1, dv.qfrc]
            mujoco.mj_step(m, d)
            W[k + 1, dv.qpos_cols] = d.qpos
            W[k + 1, dv.qvel_cols] = d.qvel


def assert_same(name: str, overrides: list[str]) -> None:
    system = build_system(load_scenario(name, [*overrides, "duration=1"]))
    fast, ref = Simulation(system), Simulation(system)
    assert fast.advance(0, STEPS) == STEPS
    reference(ref, STEPS)
    np.testing.assert_array_equal(fast.history, ref.history)
    for dv in fast.plan.devices:
        (_, a), (_, b) = fast.device_data(dv.name), ref.device_data(dv.name)
        for field in ("qpos", "qvel", "qacc", "qfrc_applied", "act"):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=f"{dv.name}.{field}")
    assert (fast.hardware is None) == (ref.hardware is None)
    if fast.hardware is not None:
        for field in RECORDS:
            a, b = getattr(fast.hardware, field), getattr(ref.hardware, field)
            np.testing.assert_array_equal(a, b, err_msg=field)
        hw = fast.hardware
        assert hw.active or hw.quantized or hw.noisy


@pytest.mark.parametrize("name", [n for n, _ in list_scenarios()])
def test_bundled_scenarios_step_as_the_reference_loop(name: str) -> None:
    assert_same(name, [])


@pytest.mark.parametrize(
    "overrides",
    [
        ["hardware.electrical=true"],  # the motors' lag on top of every effect of the peg's slave
        ["hardware.electrical=true", "hardware.saturation=false", "hardware.gravity=false"],
    ],
)
def test_hardware_variants_step_as_the_reference_loop(overrides: list[str]) -> None:
    assert_same("peg-in-hole", overrides)


FOUR_CHANNEL = """
[controller]
law = "four_channel"
alpha = 0.5
Kp_m = [30.0, 30.0]
Kv_m = [0.3, 0.3]
Kp_s = 40.0
Kv_s = 0.4
Kp_1 = 20.0
Kv_1 = 0.2
Kp_4m = [0.0, 0.0]
Kv_4m = [0.0, 0.0]
C_6m = [2.0, 0.0]

[ports.m1.yaw]
termination = { type = "force_source" }
input = { type = "sine", amplitude = 0.2, omega = 10.0 }

[ports.m2.yaw]
termination = { type = "msd", m = 0.0231125, b = 0.231125, k = 9.245 }

[ports.base]
termination = { type = "spring_wall", k = 45.0, b = 0.18 }

[bounds]
max_abs_position = 100.0

[hardware]
force_bias = 0.1
force_noise = 0.05
"""


def test_force_sensor_noise_steps_as_the_reference_loop(tmp_path: Path) -> None:
    """A law that reads force (noise and bias added by the sensing stage) on the experiment's devices,
    with every other effect on too."""
    from test_hardware_effects import ALL_ON, YAW_DEVICES

    path = tmp_path / "fnoise.toml"
    path.write_text(
        'name = "fnoise"\ndescription = "test"\nduration = 1.0\ndt = 0.001\n' + YAW_DEVICES + FOUR_CHANNEL
    )
    sim = Simulation(build_system(load_scenario(path, ALL_ON)))
    assert sim.hardware is not None and sim.hardware.noisy and sim.hardware.quantized and sim.hardware.active
    assert_same(str(path), ALL_ON)


def test_operated_peg_in_hole_steps_as_the_reference_loop() -> None:
    """The scripted insertion (its operator and the slave's stick-slip switch every step) into the first
    contact (at about 2.5 s), through the encoders, compensation and saturation of the slave."""
    from teleop.peg import PegTask

    system = build_system(load_scenario("peg-in-hole", ["duration=3"]))
    fast, ref = Simulation(system, stream=False), Simulation(system, stream=False)
    tasks = [PegTask.attach(system, s) for s in (fast, ref)]
    for t in tasks:
        t.operator.reset()
    steps = 2800
    assert fast.advance(0, steps, tasks[0].operator) == steps
    reference(ref, steps, tasks[1].operator)
    np.testing.assert_array_equal(fast.history, ref.history)
    assert tasks[0].operator.contact_log[:steps].any()  # it did touch
    np.testing.assert_array_equal(tasks[0].operator.contact_log, tasks[1].operator.contact_log)
    for field in RECORDS:
        np.testing.assert_array_equal(
            getattr(fast.hardware, field), getattr(ref.hardware, field), err_msg=field
        )
