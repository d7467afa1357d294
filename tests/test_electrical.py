"""The motors' electrical time constant (``[hardware] electrical``): the lag's exact step by hand and
by integrating the winding's equation, and the gate's linear step with the lag against the simulation.

References: ``tau x' = m - x`` with ``m`` held over a step has ``x(t) = m + (x_k - m) exp(-t / tau)``;
its value after ``dt`` and its mean over the step are written out by hand below, and checked against
scipy's ODE integration of the recorded demand of a closed-loop run (a second method).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from test_sim_linear import deviation

from teleop.hardware import HardwareSpec, SchemaError, device_hardware
from teleop.scenario import ASSETS, load_scenario
from teleop.sim import Simulation, compile_plan
from teleop.sim.hardware import HardwareStage, electrical_lag
from teleop.sim.linear import LinearStep
from teleop.system import build_system

LAG = ["hardware.electrical=true"]
PEG_LINEAR = ["hardware.saturation=false", "hardware.quantization=false", "hardware.friction=false"]


def test_lag_coefficients_by_hand() -> None:
    """Phantom motor, t_e = 0.1 ms at dt = 1 ms: a = exp(-10) = 4.54e-5, beta = 0.1 (1 - exp(-10));
    no lag for t_e = 0."""
    a, beta = electrical_lag(1e-4, 1e-3)
    assert a == pytest.approx(4.5399929762484854e-05, rel=1e-14)
    assert beta == pytest.approx(0.1 * (1.0 - 4.5399929762484854e-05), rel=1e-14)
    assert electrical_lag(0.0, 1e-3) == (0.0, 0.0)


def test_step_response_of_the_lag_is_the_exact_discretization() -> None:
    """Through the hardware stage of a run (the Rehab base motor, t_e = 0.3 ms): a demand step of M at
    step 5 applies, in step 5 + j, the mean of ``M (1 - exp(-t / t_e))`` over ``[j dt, (j + 1) dt]``,
    ``M (1 - (t_e / dt) exp(-j dt / t_e) (1 - exp(-dt / t_e)))``; before it, nothing."""
    plan = compile_plan(build_system(load_scenario("dual-user-experiment", [*LAG, "duration=0.05"])))
    stage = HardwareStage([plan], record=20)
    s = [x.label for x in stage.actuators].index("s.q1")
    act = stage.actuators[s]
    col = plan.columns.control.start + act.port_dof
    state, rows = np.zeros((1, plan.columns.width)), np.zeros((1, plan.columns.width))
    stage.reset(state)
    M, tau, dt = 2.5, 3e-4, plan.dt
    applied = []
    for k in range(20):
        rows[:] = 0.0
        rows[0, col] = rows[0, act.column] = M if k >= 5 else 0.0  # the law's u, in its qfrc too
        stage.actuate(state, rows, k)
        applied.append(rows[0, act.column])
    j = np.arange(15)
    hand = M * (1.0 - (tau / dt) * np.exp(-j * dt / tau) * (1.0 - math.exp(-dt / tau)))
    np.testing.assert_array_equal(applied[:5], 0.0)
    np.testing.assert_allclose(applied[5:], hand, rtol=1e-13)
    np.testing.assert_array_equal(stage.torque[:, s], applied)


def test_applied_torque_is_the_winding_integrated() -> None:
    """A closed-loop run with the lag: the applied torque of every step is the step's mean of the
    winding's torque, integrated by scipy (RK45, rtol 1e-11) from the recorded demand held over each
    step, the motor starting in steady state at the first demand."""
    run = Simulation(build_system(load_scenario("dual-user-experiment", [*LAG, "duration=0.2"]))).run()
    taus = {"m1.q1": 1e-4, "m2.q1": 1e-4, "s.q1": 3e-4}  # the models' electrical fields
    dt = run.dt
    for i, label in enumerate(run.actuators):
        tau, m = taus[label], run.actuator_demand[:, i]
        x, means = m[0], []
        for mk in m:
            sol = solve_ivp(
                lambda t, y, mk=mk, tau=tau: [(mk - y[0]) / tau, y[0]],
                (0.0, dt),
                [x, 0.0],
                rtol=1e-11,
                atol=1e-14,
            )
            x, means = sol.y[0, -1], [*means, sol.y[1, -1] / dt]
        scale = np.abs(m).max()
        assert np.abs(run.actuator_torque[:, i] - means).max() <= 1e-8 * scale, label
        assert np.abs(run.actuator_torque[:, i] - m).max() > 1e-4 * scale  # the lag is visible


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("dual-user-experiment", LAG),
        ("peg-in-hole", [*LAG, *PEG_LINEAR, "hardware.gravity=false"]),
        ("peg-in-hole", [*LAG, *PEG_LINEAR]),  # compensated: K_c through the lag
    ],
)
def test_the_linear_step_with_the_lag_reproduces_the_simulation(name: str, overrides: list[str]) -> None:
    """The gate's step with the motor states follows the simulation to 1e-9 over 100 steps (from step
    1: the compensation of step 0 is of the unperturbed pose, tests/test_sim_linear.py); the same
    loop's step without the lag does not (the lag is what the analysis sees)."""
    plan = compile_plan(build_system(load_scenario(name, overrides)))
    lin = LinearStep(plan)
    assert (
        len(lin.motors) >= 1
        and lin.dim > LinearStep(compile_plan(build_system(load_scenario(name, overrides[1:])))).dim
    )
    A = lin.matrix()
    sim = deviation(plan, lin, 102, 1e-5, seed=1, motors=True)[1:]
    pred = [sim[0]]
    for _ in range(len(sim) - 1):
        pred.append(A @ pred[-1])
    pred = np.array(pred)
    assert np.abs(pred[-1]).max() > 1e-3 * np.abs(pred[0]).max()
    assert np.abs(sim - pred).max() <= 1e-9 * np.abs(pred).max(), name
    # without the motor states: the lag-free step from the same start misses the run
    free = LinearStep(compile_plan(build_system(load_scenario(name, overrides[1:]))))
    n = free.dim
    keep = np.r_[np.arange(n)]
    B = free.matrix()
    p2 = [sim[0][keep]]
    for _ in range(len(sim) - 1):
        p2.append(B @ p2[-1])
    assert np.abs(sim[:, keep] - np.array(p2)).max() > 1e-6 * np.abs(pred).max()


def test_the_switch_defaults_off_and_acts_on_the_real_devices() -> None:
    """Off by default for every device; on, it acts on the real devices' motor joints (the peg slave's
    three, not the idealized masters'); a real device lacking the field on a motor joint is refused
    naming the key."""
    plan = compile_plan(build_system(load_scenario("dual-user-experiment")))
    assert not any(dv.hardware.electrical for dv in plan.devices if dv.hardware is not None)
    plan = compile_plan(build_system(load_scenario("peg-in-hole", LAG)))
    lagged = {dv.name: dv.hardware.electrical for dv in plan.devices if dv.hardware is not None}
    assert lagged == {"masters": False, "peg": True}
    stage = HardwareStage([plan])
    assert sorted((x.label, x.electrical) for x in stage.actuators) == [
        ("peg.slave_phi", 3e-4),
        ("peg.slave_y", 3e-4),
        ("peg.slave_z", 3e-4),
    ]
    model = mujoco.MjModel.from_xml_path(str(ASSETS / "phantom" / "model.xml"))
    spec = mujoco.MjSpec.from_file(str(ASSETS / "phantom" / "model.xml"))
    for t in spec.texts:
        if t.name == "hardware:q2":
            t.data = t.data.replace(" electrical 0.0001", "")
    with pytest.raises(SchemaError, match="hardware.electrical.*q2"):
        device_hardware("m", spec.compile(), HardwareSpec(electrical=True))
    assert device_hardware("m", model, HardwareSpec(electrical=True)).electrical


def test_the_dither_condition_sees_the_lag() -> None:
    """Abbott & Okamura's need (tests/test_hardware_effects.py: 2.61 N m at each master) through the lag
    of each output DOF's motor at the Nyquist frequency, ``L(-1) = (1 - beta) - beta (1 - a) / (1 + a)``:
    0.8000 for the Phantoms (beta = 0.1 (1 - e^-10)), 0.3 (1 - e^(-10/3)) = beta for the Rehab."""
    from teleop.sim.hardware import dither_friction

    on = ["hardware.quantization=true", "hardware.friction=true"]
    plain = dither_friction(build_system(load_scenario("dual-user-experiment", on)))[0]
    lagged = dither_friction(build_system(load_scenario("dual-user-experiment", [*on, *LAG])))[0]

    def at_nyquist(tau: float) -> float:
        a = math.exp(-1e-3 / tau)
        beta = tau / 1e-3 * (1.0 - a)
        return (1.0 - beta) - beta * (1.0 - a) / (1.0 + a)

    factor = [at_nyquist(1e-4), at_nyquist(1e-4), at_nyquist(3e-4)]
    np.testing.assert_allclose(lagged, plain * factor, rtol=1e-9)
    assert factor[0] == pytest.approx(0.8, abs=1e-4)


def test_the_batch_lags_as_the_single_run() -> None:
    """Two samples of the dual-user experiment with every effect and the lag, batched: the single run's
    energy and actuator peaks (the batch's stage is the same code, vectorized over samples)."""
    from teleop.sim.batch import BatchSimulation
    from teleop.summary import summarize

    on = ["hardware.saturation=true", "hardware.quantization=true", "hardware.friction=true"]
    system = build_system(load_scenario("dual-user-experiment", ["duration=1.0", *on, *LAG]))
    single = summarize(Simulation(system).run(), system.law)
    free = build_system(load_scenario("dual-user-experiment", ["duration=1.0", *on]))
    without = summarize(Simulation(free).run(), free.law)
    assert single["energy"]["final"] != without["energy"]["final"]  # the lag acts
    for s in BatchSimulation([system, system]).run():
        assert s["energy_final"] == pytest.approx(single["energy"]["final"], rel=1e-9, abs=1e-12)
        for lab, a in single["actuators"].items():
            assert s["actuators"][lab]["peak_torque"] == pytest.approx(a["peak_torque"], rel=1e-12)
