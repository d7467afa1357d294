"""Hardware effects (teleop.hardware, teleop.sim.hardware): every expected number derived by hand.

Devices: two Phantom yaw joints and the Rehab base joint (the dual-user experiment's), and three
3-DOF Phantoms. Figures: the Phantom's peak yaw torque 129 mN m x 13.3 = 1.716 N m, continuous
28.6 mN m x 13.3 = 0.380 N m, winding thermal constant 12.4 s, 4096 counts per motor turn (1024
lines, quadrature), dry friction 0.01 N m (assets/phantom/README.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from test_phantom import L1, L2, L3, L5, L6, MA, MBE, MC, MDF, G, tip_position

from teleop.errors import UserError
from teleop.scenario import list_scenarios, load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.sim.linear import LinearStep
from teleop.summary import summarize
from teleop.system import build_system

PEAK, CONT, THERMAL, COULOMB = 1.716, 0.380, 12.4, 0.01
RES_Q1 = 2 * math.pi / (4096 * 13.3)
ALL_ON = [f"hardware.{k}=true" for k in ("saturation", "gravity_compensation", "quantization", "friction")]

YAW_DEVICES = """
[[devices]]
name = "m1"
model = "phantom/model.xml"
ports = ["yaw"]
lock = ["q2", "q3", "p_elbow", "p_coupler"]

[[devices]]
name = "m2"
model = "phantom/model.xml"
ports = ["yaw"]
lock = ["q2", "q3", "p_elbow", "p_coupler"]

[[devices]]
name = "s"
model = "rehab/model.xml"
ports = ["base"]
lock = ["q2"]
"""


def _scenario(tmp: Path, name: str, body: str, duration: float) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(f'name = "{name}"\ndescription = "test"\nduration = {duration}\ndt = 0.001\n{body}')
    return p


def _force_feedthrough(tmp: Path, name: str, m1_input: str, duration: float, extra: str = "") -> Path:
    """Four-channel law with every position gain zero and C_6m1 = 2: ``U_m1 = 2 F_h1`` exactly (a force
    source on m1 measures ``F* `` itself), so the demand on m1's motor is ``2 F*``."""
    body = (
        YAW_DEVICES
        + """
[controller]
law = "four_channel"
alpha = 0.5
Kp_m = [0.0, 0.0]
Kv_m = [0.0, 0.0]
Kp_s = 0.0
Kv_s = 0.0
Kp_1 = 0.0
Kv_1 = 0.0
Kp_4m = [0.0, 0.0]
Kv_4m = [0.0, 0.0]
C_6m = [2.0, 0.0]

[ports.m1.yaw]
termination = { type = "force_source" }
"""
        + f"input = {m1_input}\n"
        + """
[ports.m2.yaw]
termination = { type = "msd", m = 0.0231125, b = 0.231125, k = 9.245 }

[ports.base]
termination = { type = "spring_wall", k = 45.0, b = 0.18 }

[bounds]
max_abs_position = 100.0
"""
        + extra
    )
    return _scenario(tmp, name, body, duration)


def _run(path: Path, overrides=()):
    system = build_system(load_scenario(path, list(overrides)))
    sim = Simulation(system)
    return system, sim, sim.run()


# ---------------------------------------------------------------------- saturation
def test_saturation_time_equals_the_hand_count(tmp_path: Path) -> None:
    """Demand 2 sin(10 t) on a 1.716 N m motor: saturated while |sin(10 t)| > 0.858, i.e. for t in
    (a, pi/10 - a) and (pi/10 + a, 2 pi/10 - a), a = asin(0.858) / 10; over 0.6 s (under one period)
    the steps k with k dt strictly inside those intervals. The thermal state stays below 1 (0.6 s of
    at most (1.716 / 0.38)^2 / 12.4 s per second), so the peak limit holds throughout."""
    path = _force_feedthrough(tmp_path, "sat", '{ type = "sine", amplitude = 1.0, omega = 10.0 }', 0.6)
    system, sim, res = _run(path)
    a = math.asin(PEAK / 2.0) / 10.0
    dt = 1e-3
    count = 0
    for lo, hi in ((a, math.pi / 10 - a), (math.pi / 10 + a, 2 * math.pi / 10 - a)):
        count += math.ceil(hi / dt) - 1 - math.floor(lo / dt)
    summary = summarize(res, system.law)
    m1 = summary["actuators"]["m1.q1"]
    assert m1["limit"] == pytest.approx(PEAK, rel=1e-12)
    assert m1["time_saturated"] == pytest.approx(count * dt, abs=1e-12)
    assert m1["peak_demand"] == pytest.approx(
        2.0 * max(abs(math.sin(10 * k * dt)) for k in range(600)), rel=1e-9
    )
    assert m1["peak_torque"] == pytest.approx(PEAK, rel=1e-12)
    assert summary["actuators"]["m2.q1"]["time_saturated"] == 0.0
    assert float(sim._hw.theta.max()) < 1.0  # noqa: SLF001 - the precondition of the hand count
    # the applied generalized force (history) minus the port's own force is the clipped demand
    W = sim.history[1 : res.steps + 1]
    col = sim.plan.devices[0].qfrc.start
    applied = W[:, col] - W[:, sim.plan.columns.force.start]
    np.testing.assert_allclose(
        applied, np.clip(2.0 * np.sin(10 * np.arange(600) * dt), -PEAK, PEAK), atol=1e-12
    )


def test_thermal_limit_derates_at_the_hand_computed_step(tmp_path: Path) -> None:
    """A constant demand of 2 N m: the peak 1.716 N m is applied while theta_k = beta (1 - (1 -
    dt/tau)^k) < 1 (beta = (1.716/0.38)^2), i.e. for the first k* = ceil(ln(1 - 1/beta) / ln(1 -
    dt/tau)) steps; from then on the continuous 0.38 N m."""
    path = _force_feedthrough(tmp_path, "thermal", '{ type = "step", amplitude = 1.0 }', 1.0)
    _, _, res = _run(path)
    beta, r = (PEAK / CONT) ** 2, 1e-3 / THERMAL
    kstar = math.ceil(math.log(1 - 1 / beta) / math.log(1 - r))
    torque = res.actuator_torque[:, 0]
    np.testing.assert_allclose(torque[:kstar], PEAK, rtol=1e-12)
    np.testing.assert_allclose(torque[kstar : kstar + 200], CONT, rtol=1e-12)
    np.testing.assert_allclose(res.actuator_limit[:kstar, 0], PEAK, rtol=1e-12)
    np.testing.assert_allclose(res.actuator_limit[kstar : kstar + 200, 0], CONT, rtol=1e-12)


def test_no_bundled_run_exceeds_a_motor_limit() -> None:
    """Every bundled scenario with a real device, hardware on, 2 s: the applied torques (read from the
    generalized forces of the history) stay within the motors' ctrlrange."""
    checked = 0
    for name, _ in list_scenarios():
        try:
            system = build_system(load_scenario(name, ["duration=2.0", "hardware.saturation=true"]))
        except UserError:
            continue  # an idealized device: no motor limits to respect
        sim = Simulation(system)
        res = sim.run()
        assert res.actuators, name
        W = sim.history[1 : res.steps + 1]
        for j, act in enumerate(sim._hw.actuators):  # noqa: SLF001
            f = W[:, sim.plan.columns.force.start + act.port_dof] if act.port_dof >= 0 else 0.0
            applied = W[:, act.column] - f
            assert np.abs(applied).max() <= act.peak * (1 + 1e-12), (name, act.label)
            assert np.abs(res.actuator_torque[:, j]).max() <= act.peak * (1 + 1e-12)
        checked += 1
    assert checked >= 1


# ---------------------------------------------------------------------- gravity
PHANTOMS = """
[[devices]]
name = "m1"
model = "phantom/model.xml"
ports = ["joints"]

[[devices]]
name = "m2"
model = "phantom/model.xml"
ports = ["joints"]

[[devices]]
name = "s"
model = "phantom/model.xml"
ports = ["joints"]

[controller]
law = "peb"
alpha = 0.5
Kp = [1.0, 1.0, 1.0]
Kv = [0.05, 0.05, 0.05]

[ports.m1.joints]
termination = { type = "force_source" }
[ports.m2.joints]
termination = { type = "force_source" }
[ports.s.joints]
termination = { type = "force_source" }

[bounds]
max_abs_position = 100.0
"""


@pytest.fixture(scope="module")
def phantoms(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _scenario(tmp_path_factory.mktemp("phantoms"), "phantoms", PHANTOMS, 10.0)


def _tip_drift(res, device: int) -> float:
    q = res.qpos[device]
    model = res.models[device]
    cols = [model.joint(j).qposadr[0] for j in ("q1", "q2", "q3")]
    tips = np.array([tip_position(row[cols]) for row in q])
    return float(np.linalg.norm(tips - tips[0], axis=1).max())


@pytest.mark.parametrize("effects", ["compensation only", "all on"])
def test_gravity_compensation_holds_the_phantom_pose(phantoms: Path, effects: str) -> None:
    """Three 3-DOF Phantoms at home, no operator force, 10 s: the tips (forward kinematics of the
    brief) move less than 1 mm, with the compensation alone (dry friction off, which would otherwise
    hold them) and with every effect on."""
    ov = ["hardware.friction=false", "hardware.quantization=false"] if effects == "compensation only" else []
    _, _, res = _run(phantoms, ov)
    assert res.status == "completed"
    for d in range(3):
        assert _tip_drift(res, d) < 1e-3


def test_without_compensation_the_phantom_falls(phantoms: Path) -> None:
    """The shoulder needs g (l1 m_a + l5 m_be + l1 m_c / 2) = 0.0163 N m at home: uncompensated the arm
    leaves its pose (more than 1 cm within 1 s)."""
    _, _, res = _run(phantoms, ["duration=1.0", "hardware.gravity_compensation=false"])
    assert _tip_drift(res, 0) > 1e-2


def test_residual_gravity_stiffness_appears_in_z(phantoms: Path) -> None:
    """Gravity stiffness of the elbow at home, d/dq3 of g (l2 m_a / 2 + l3 m_c - l6 m_df) sin q3 at 0:
    c3 = -0.0738 N m/rad (his N3). Compensated with model error e, the residual is -e c3; exact
    compensation leaves none; uncompensated it is c3."""
    c3 = G * (L2 * MA / 2 + L3 * MC - L6 * MDF)
    assert c3 == pytest.approx(-0.0738, abs=5e-5)
    for ov, expect in (
        (["hardware.gravity_compensation=false"], c3),
        ([], 0.0),
        (["hardware.gravity_model_error=0.2"], -0.2 * c3),
    ):
        system = build_system(load_scenario(phantoms, ov))
        k = system.devices[0].lin.port_K
        assert k[2, 2] == pytest.approx(expect, abs=1e-7)


def test_sampled_step_uses_the_compensated_dynamics(phantoms: Path) -> None:
    """From rest at home with a small velocity on the slave's elbow: the gate's linear step (with the
    compensation) predicts the run over 0.5 s; the uncompensated step (the elbow's -0.0738 N m/rad
    gravity stiffness left in) does not."""
    ov = [
        "duration=0.5",
        "hardware.friction=false",
        "hardware.quantization=false",
        "hardware.saturation=false",
    ]
    sim = Simulation(build_system(load_scenario(phantoms, ov)))
    model, data = sim.device_data("s")
    dv = sim.plan.devices[2]
    dof = model.joint("q3").dofadr[0]
    data.qvel[:] = 0.0
    data.qvel[dof] = 1e-3
    data.qvel[model.joint("p_elbow").dofadr[0]] = 1e-3  # on the closure: p_elbow = q3 - q2
    data.qvel[model.joint("p_coupler").dofadr[0]] = -1e-3
    sim.history[0, dv.qvel_cols] = data.qvel
    sim.run()
    lin = LinearStep(sim.plan)
    A = lin.matrix()
    s = lin.state(sim.history, 0)
    pred = s.copy()
    for _ in range(500):
        pred = A @ pred
    got = lin.state(sim.history, 500)
    sl = lin.devices[2]
    err = np.abs(got[sl] - pred[sl]).max()
    assert err < 1e-3 * np.abs(got[sl]).max()
    # the same step without the compensation (model gravity) predicts it clearly worse
    plain = Simulation(build_system(load_scenario(phantoms, ov + ["hardware.gravity_compensation=false"])))
    lin0 = LinearStep(plain.plan)
    pred0 = s.copy()
    A0 = lin0.matrix()
    for _ in range(500):
        pred0 = A0 @ pred0
    assert np.abs(got[sl] - pred0[sl]).max() > 20 * err


# ---------------------------------------------------------------------- sensing
def test_quantized_positions_are_whole_counts(tmp_path: Path) -> None:
    """The law's positions are integer multiples of 2 pi / (4096 x 13.3) = 1.1534e-4 rad, and its
    velocities their backward differences over 1 ms."""
    assert RES_Q1 == pytest.approx(1.1534e-4, rel=1e-4)
    scn = load_scenario("dual-user-experiment", ["duration=1.0"] + ALL_ON)
    sim = Simulation(build_system(scn))
    sim.run()
    cols = sim.plan.columns
    x = sim.history[:1000, cols.sensed_x] - sim.plan.xoff  # absolute joint angles read
    counts = x[:, 0] / RES_Q1
    np.testing.assert_allclose(counts, np.rint(counts), atol=1e-6)
    assert np.ptp(np.rint(counts)) >= 5  # it moved over several counts
    v = sim.history[1:1000, cols.sensed_v]
    np.testing.assert_allclose(v, np.diff(x, axis=0) / 1e-3, atol=1e-9)


def test_coulomb_friction_stick_slip_threshold(tmp_path: Path) -> None:
    """Yaw joint, force source: below F_c = 0.01 N m it sticks; above it slides as M q'' + B q' =
    tau - F_c: v_k = (tau - F_c) / B (1 - (M / (M + h B))^k) (implicit damping), M the yaw inertia."""
    body = (
        YAW_DEVICES
        + """
[controller]
law = "peb"
alpha = 0.5
Kp = [0.0, 0.0, 0.0]
Kv = [0.0, 0.0, 0.0]
Bd = [0.0, 0.0, 0.0]

[ports.m1.yaw]
termination = { type = "force_source" }
input = { type = "step", amplitude = TAU }
[ports.m2.yaw]
termination = { type = "force_source" }
[ports.base]
termination = { type = "force_source" }

[hardware]
quantization = false
"""
    )
    mass, damping = 3.76448e-3, 5e-4  # assets/phantom/README.md, yaw port
    for tau in (0.9 * COULOMB, 1.5 * COULOMB):
        path = _scenario(tmp_path, f"fr{int(tau * 1e4)}", body.replace("TAU", repr(tau)), 0.3)
        _, _, res = _run(path)
        v = res.velocity[-1, 0]
        if tau < COULOMB:
            assert abs(v) < 1e-3 * (tau / damping)  # stuck (MuJoCo's soft friction creeps a little)
        else:
            expect = (tau - COULOMB) / damping * (1 - (mass / (mass + 1e-3 * damping)) ** 300)
            assert v == pytest.approx(expect, rel=1e-3)


def test_batch_does_the_same(tmp_path: Path) -> None:
    """Two samples of the dual-user experiment with hardware, batched: the single run's numbers."""
    scn = load_scenario("dual-user-experiment", ["duration=1.0"] + ALL_ON)
    system = build_system(scn)
    single = summarize(Simulation(system).run(), system.law)
    out = BatchSimulation([system, system]).run()
    for s in out:
        assert s["energy_final"] == pytest.approx(single["energy"]["final"], rel=1e-9, abs=1e-12)
        for lab, a in single["actuators"].items():
            assert s["actuators"][lab]["time_saturated"] == a["time_saturated"]
            assert s["actuators"][lab]["peak_demand"] == pytest.approx(a["peak_demand"], rel=1e-12)


def test_effects_need_the_devices_data() -> None:
    with pytest.raises(UserError, match="hardware.quantization"):
        build_system(load_scenario("dual-user-peb", ["hardware.quantization=true"]))
    with pytest.raises(UserError, match="hardware.saturation"):
        load_scenario("dual-user-peb", ["hardware.saturation=1"])


def test_gate_says_what_lies_outside_the_linear_guarantee() -> None:
    from teleop.gate import evaluate_gate

    ideal = evaluate_gate(build_system(load_scenario("dual-user-experiment", ["duration=1.0"])))
    assert not any("linear guarantee" in w for w in ideal.warnings)
    hw = evaluate_gate(build_system(load_scenario("dual-user-experiment", ["duration=1.0"] + ALL_ON)))
    notes = [w for w in hw.warnings if "lie outside the linear guarantee" in w]
    assert len(notes) == 3
    for w in notes:
        assert "motor saturation" in w and "Coulomb friction" in w and "encoder quantization" in w
    assert hw.decision == ideal.decision  # compensation of yaw joints about the vertical changes nothing


# ---------------------------------------------------------------------- workspace and end stops
def test_joint_ranges_give_the_published_workspace() -> None:
    """The tip's bounding box over the model's joint ranges (forward kinematics of the brief, the
    parallelogram within its 1.3 rad) is the Premium 1.5's published 19.5 x 38 x 27 cm (depth x width
    x height) within 2 mm, with the home pose inside the ranges."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(Path(__file__).parents[1] / "assets" / "phantom" / "model.xml"))
    rng = [m.joint(j).range for j in ("q1", "q2", "q3")]
    grids = np.meshgrid(*[np.linspace(lo, hi, 61) for lo, hi in rng], indexing="ij")
    q = np.stack([g.ravel() for g in grids])
    q = q[:, np.abs(q[2] - q[1]) < 1.3]
    tips = np.array([tip_position(c) for c in q.T])
    np.testing.assert_allclose(np.ptp(tips, axis=0), [0.195, 0.38, 0.27], atol=2e-3)
    assert all(lo < 0 < hi for lo, hi in rng)


def test_end_stops_are_stiff() -> None:
    """The yaw joint pushed into its stop at +0.79 rad by 1 N m (friction off). At rest MuJoCo's soft
    limit holds a_ref = -k r against the push a0 = tau / M with k = d / (dmax tc zeta)^2 and the
    regularization (1 - d) / d: r = (1 - d) / d^2 a0 (dmax tc zeta)^2, d between solimp's 0.95 (at
    contact) and 0.99 (at the 1 mm width): 1.07e-5 .. 5.77e-5 rad. Arriving at 2.3 rad/s (1 N m over
    10 mrad) it overshoots by less than 3 mrad (a spring of the static stiffness would stop it at
    sqrt(2 tau 0.01 / k_static) = 1.1 mrad; the impedance's soft onset lets it go somewhat further)."""
    import mujoco

    m = mujoco.MjModel.from_xml_path(
        str(Path(__file__).parents[1] / "assets" / "phantom" / "phantom_1dof.xml")
    )
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    tc, zeta = m.jnt_solref[0]
    d0, dmax = m.jnt_solimp[0, :2]
    d = mujoco.MjData(m)
    d.qpos[0], d.ctrl[0] = 0.78, 1.0
    q = []
    for _ in range(500):
        mujoco.mj_step(m, d)
        q.append(d.qpos[0])
    a0 = 1.0 / 3.76448e-3
    bound = [(1 - x) / x**2 * a0 * (dmax * tc * zeta) ** 2 for x in (dmax, d0)]
    r = q[-1] - 0.79
    assert bound[0] <= r <= bound[1] * (1 + 1e-6)
    assert max(q) - 0.79 < 3e-3


def test_hardware_stages_allocate_nothing(phantoms: Path) -> None:
    """The per-step path with every effect on (three 3-DOF Phantoms: compensation through mj_rne,
    encoders, saturation, the thermal model) allocates nothing, as the plain loop."""

    import allocation

    sim = Simulation(build_system(load_scenario(phantoms, ["duration=1.0"])))
    assert sim._hw is not None and sim._hw.quantized and sim._hw.compensates  # noqa: SLF001
    sim.advance(0, 100)
    # the warm-up: numpy's and tracemalloc's own first-use caches
    grown, done = allocation.growth(lambda: sim.advance(100, 600), lambda: sim.advance(600, 1000))
    assert done == 1000
    assert grown == 0


def test_recording_carries_the_actuators(tmp_path: Path) -> None:
    """The rerun recording's actuator series read back equal to the run's, and its running saturated
    time ends at the summary's (the hand-counted case of the saturation test)."""
    from test_record import columns

    from teleop.outputs import check_output
    from teleop.record import write_recording
    from teleop.scenario import scenario_digest

    path = _force_feedthrough(tmp_path, "rec", '{ type = "sine", amplitude = 1.0, omega = 10.0 }', 0.6)
    system, _, res = _run(path)
    out = tmp_path / "run.rrd"
    write_recording(check_output(out, "--record"), res, scenario_digest(system.scenario))
    np.testing.assert_array_equal(columns(out, "/actuators/demand")["Scalars:scalars"], res.actuator_demand)
    np.testing.assert_array_equal(columns(out, "/actuators/torque")["Scalars:scalars"], res.actuator_torque)
    sat = columns(out, "/actuators/time_saturated")["Scalars:scalars"][-1]
    summary = summarize(res, system.law)["actuators"]
    np.testing.assert_allclose(sat, [summary[a]["time_saturated"] for a in res.actuators], atol=1e-12)


def test_dither_condition_of_the_experiment_by_hand() -> None:
    """Abbott & Okamura for the dual-user PEB law (Kp = 6, Kv = 8, alpha = 1/2) read through encoders:
    H(-1) = Kp + 2 Kv / T = 16006 on the diagonal, half of it to each other robot, so master 1 needs
    f_c >= (16006 D_1 + 8003 D_2 + 8003 D_3) / 2 (D the resolutions: 2 pi / (4096 x 13.3) for the
    Phantoms, 2 pi / (4096 x 5) for the Rehab) = 2.61 N m against its 0.01 N m; the gate says so."""
    from teleop.gate import evaluate_gate
    from teleop.sim.hardware import dither_friction, port_hardware

    system = build_system(load_scenario("dual-user-experiment", ["duration=1.0"] + ALL_ON))
    d_s = 2 * math.pi / (4096 * 5)
    res, fc = port_hardware(system)
    np.testing.assert_allclose(res, [RES_Q1, RES_Q1, d_s], rtol=1e-12)
    np.testing.assert_allclose(fc, [0.01, 0.01, 0.15])
    h = 6.0 + 2 * 8.0 / 1e-3
    need, _ = dither_friction(system)
    expect = [
        (h * RES_Q1 + h / 2 * RES_Q1 + h / 2 * d_s) / 2,
        (h * RES_Q1 + h / 2 * RES_Q1 + h / 2 * d_s) / 2,
        (h * d_s + h / 2 * RES_Q1 + h / 2 * RES_Q1) / 2,
    ]
    np.testing.assert_allclose(need, expect, rtol=1e-6)
    assert expect[0] == pytest.approx(2.61, abs=0.01)
    gate = evaluate_gate(system)
    assert any(w.startswith("encoder dither") and "2.61 N m at m1.yaw" in w for w in gate.warnings)


def test_force_sensor_bias_and_noise(tmp_path: Path) -> None:
    """With C_6m1 = 2 the demand on m1 is twice the force the law reads: F* + bias + noise, the noise
    white with the given deviation, drawn from the scenario's seed (numpy's default generator)."""
    path = _force_feedthrough(
        tmp_path,
        "fnoise",
        '{ type = "sine", amplitude = 0.2, omega = 10.0 }',
        2.0,
        "\n[hardware]\nforce_bias = 0.1\nforce_noise = 0.05\nquantization = false\n",
    )
    _, _, res = _run(path)
    k = np.arange(2000)
    err = res.actuator_demand[:, 0] / 2.0 - 0.2 * np.sin(10 * k * 1e-3)
    z = np.random.default_rng(0).standard_normal((2000, 3))[:, 0]
    np.testing.assert_allclose(err, 0.1 + 0.05 * z, atol=1e-12)
    assert err.mean() == pytest.approx(0.1, abs=3 * 0.05 / math.sqrt(2000))
    assert err.std() == pytest.approx(0.05, rel=0.1)


def test_linear_encoder_resolution_and_bad_texts() -> None:
    """A slide joint's encoder given by its resolution; malformed hardware texts are one-line errors."""
    import mujoco

    from teleop.hardware import joint_hardware

    def model(data: str) -> mujoco.MjModel:
        return mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><body><joint name='x' type='slide'/><geom size='0.1'/></body></worldbody>"
            f"<custom><text name='hardware:x' data='{data}'/></custom></mujoco>"
        )

    h = joint_hardware(model("resolution 1e-5 continuous 10 thermal 20"))["x"]
    assert h.resolution == 1e-5 and h.continuous == 10.0 and h.thermal == 20.0
    assert (
        joint_hardware(model("counts 4096 ratio 13.3 continuous 0.38 thermal 12.4"))["x"].resolution == RES_Q1
    )
    for bad in (
        "counts 4096 ratio 13.3",
        "counts 4096 ratio x continuous 1 thermal 1",
        "resolution -1 continuous 1 thermal 1",
    ):
        with pytest.raises(UserError, match="hardware:x"):
            joint_hardware(model(bad))


def test_site_port_force_is_clipped_in_motor_space(tmp_path: Path) -> None:
    """Three Phantoms on their tip (site) ports, C_6m1 = 2, a 5 N push along x on master 1's tip: the
    law asks for 10 N at the tip, which at home the motors see as J^T U: the elbow q3 (lever
    dx/dq3 = l2 cos q3 = 0.17 m) 1.7 N m, above its 1.445 N m; the shoulder only its gravity
    compensation (dx/dq2 = -l1 sin q2 = 0), the yaw nothing. Applied: clipped; the site keeps the
    operator's own 5 N."""
    body = """
[[devices]]
name = "m1"
model = "phantom/model.xml"
ports = ["tip"]
[[devices]]
name = "m2"
model = "phantom/model.xml"
ports = ["tip"]
[[devices]]
name = "s"
model = "phantom/model.xml"
ports = ["tip"]

[controller]
law = "four_channel"
alpha = 0.5
Kp_m = [0.0, 0.0]
Kv_m = [0.0, 0.0]
Kp_s = 0.0
Kv_s = 0.0
Kp_1 = 0.0
Kv_1 = 0.0
Kp_4m = [0.0, 0.0]
Kv_4m = [0.0, 0.0]
C_6m = [2.0, 0.0]

[ports.m1.tip]
termination = { type = "force_source" }
input = { type = "step", amplitude = [5.0, 0.0, 0.0] }
[ports.m2.tip]
termination = { type = "force_source" }
[ports.s.tip]
termination = { type = "force_source" }

[hardware]
quantization = false

[bounds]
max_abs_position = 100.0
"""
    system, sim, res = _run(_scenario(tmp_path, "tips", body, 0.3))
    labels = list(res.actuators)
    q2, q3 = labels.index("m1.q2"), labels.index("m1.q3")
    shoulder = G * (L1 * MA + L5 * MBE + L1 * MC / 2)  # g2 at home, Cavusoglu's N2: -0.0163 N m
    assert res.actuator_demand[0, q3] == pytest.approx(2 * 5.0 * L2, rel=1e-9)
    assert abs(res.actuator_demand[0, q2]) == pytest.approx(abs(shoulder), rel=1e-3)
    assert res.actuator_torque[0, q3] == pytest.approx(1.445, rel=1e-12)
    for j, a in enumerate(sim._hw.actuators):  # noqa: SLF001
        assert np.abs(res.actuator_torque[:, j]).max() <= a.peak * (1 + 1e-12)
    dv = sim.plan.devices[0]
    site = dv.sites[0]
    np.testing.assert_allclose(
        sim.history[1 : res.steps + 1, site.force], [[5.0, 0.0, 0.0]] * res.steps, atol=1e-12
    )
