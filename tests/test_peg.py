"""Paper 002's peg-in-hole task: the scripted operators, the metrics, the gate in contact.

References are derived independently of the code under test: MuJoCo's own kinematics and geometry
distances for the peg's pose and contact, the scenario's hand values (reference/devices.md), the
Tustin-mapped frequency of a spring on the slave's mass matrix, and a vectorized re-count of jams.
"""

from __future__ import annotations

import io
import math
import tracemalloc
from contextlib import redirect_stdout
from functools import cache

import allocation
import mujoco
import numpy as np
import pytest

from teleop.cli import main
from teleop.errors import UserError
from teleop.gate import sampled_step_matrix
from teleop.operators import PHASES, JamDetector, PegGeometry, PegOperator, Procedure
from teleop.peg import (
    PegTask,
    contact_configuration,
    contact_gate,
    contact_scenario,
    contact_stiffness,
    hand_impedance,
    run_task,
    task_procedure,
)
from teleop.scenario import ASSETS, load_scenario
from teleop.sim import SimResult, Simulation
from teleop.sim.checks import CHECK_EVERY
from teleop.system import build_system

PEG_XML = ASSETS / "peg_slave" / "peg_in_hole.xml"


@cache
def peg_run(mode: str) -> tuple[SimResult, PegTask, dict]:
    system = build_system(load_scenario("peg-in-hole", [f'task.mode="{mode}"']))
    sim = Simulation(system)
    task = PegTask.attach(system, sim)
    result = sim.run(operator=task.operator)
    return result, task, task.metrics(result)


def _mj_tip(model: mujoco.MjModel, qpos: np.ndarray) -> np.ndarray:
    """World (y, z) of the site peg_tip by MuJoCo's kinematics, for each row of ``qpos``."""
    data = mujoco.MjData(model)
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "peg_tip")
    out = np.empty((qpos.shape[0], 2))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out[i] = data.site_xpos[sid, 1:]
    return out


# ---------------------------------------------------------------------- the task succeeds
@pytest.mark.parametrize("mode", ["two-handed", "single"])
def test_nominal_operator_inserts_the_peg_in_both_modes(mode: str) -> None:
    """Within the scenario's 10 s, the tip reaches the hole's bottom (floor at z = -40 mm), checked by
    MuJoCo's kinematics on the recorded joint positions of the slave."""
    result, task, met = peg_run(mode)
    assert result.status == "completed" and result.n_steps * result.dt <= 10.0
    assert met["success"] and met["time_to_bottom"] < 10.0
    slave = result.device_names.index("peg")
    tip = _mj_tip(result.models[slave], result.qpos[slave][::10])
    assert tip[:, 1].min() <= -0.039  # within the 1 mm tolerance of the bottom
    assert tip[:, 1].min() >= -0.0401  # and not through the floor (penetration < 0.1 mm)
    k = int(round(met["time_to_bottom"] / result.dt))
    assert _mj_tip(result.models[slave], result.qpos[slave][k : k + 1])[0, 1] == pytest.approx(
        -0.039, abs=2e-4
    )
    # the phases ran in order: approach, contact (align), insertion, done
    seen = [PHASES[p] for p in np.unique(task.operator.phase_log[: result.steps])]
    assert {"pre", "approach", "align", "insert", "done"} <= set(seen)
    assert met["first_contact"] < met["time_to_bottom"]
    # energies per port: the masters receive the hands' work, the slave port (no termination) none
    assert set(met["energy"]) == {"m1", "m2", "slave"}
    assert met["energy"]["slave"] == 0.0
    assert np.isclose(met["energy"]["m2"], result.energy[-1, 1])


def _recount(force: np.ndarray, depth: np.ndarray, tilt: np.ndarray, sign: np.ndarray, p: Procedure, w: int):
    """Jam events by the definition, vectorized: ``force > jam_force`` at each of the last ``w`` steps
    (a run-length by cumulative sums), progress ``sign[k] (depth[k] - depth[k - w]) < jam_progress``
    (``sign`` -1 where the hand withdraws, in ``backoff``), turn ``|tilt[k - w]| - |tilt[k]| < jam_turn``;
    an event is the first step of each stretch where that holds."""
    above = force > p.jam_force
    last_false = np.maximum.accumulate(np.where(~above, np.arange(above.size), -1))
    run = np.arange(above.size) - last_false
    gain = np.full(above.size, np.inf)
    turn = np.full(above.size, np.inf)
    gain[w:] = sign[w:] * (depth[w:] - depth[:-w])
    turn[w:] = np.abs(tilt[:-w]) - np.abs(tilt[w:])
    jammed = (run >= w) & (gain < p.jam_progress) & (turn < p.jam_turn)
    prev = np.r_[False, jammed[:-1]]
    return np.flatnonzero(jammed & ~prev)


def test_jam_detector_ignores_impulses_and_counts_sustained_wedges() -> None:
    """Both ways on synthetic series (no progress anywhere): one-step impulses of 19 N every 15 steps
    never make a jam; 2 N held for 0.3 s makes one, at step ``w - 1`` of the stretch (the first step
    with ``w`` steps above the force); two such stretches split by one step under the force make two;
    the same force with the tip going 1 mm deeper per window makes none. The vectorized re-count
    agrees with the detector on each."""
    p = Procedure()
    w = int(round(p.jam_window / 0.001))
    n = 1200
    flat = np.zeros(n)
    impulses = np.where(np.arange(n) % 15 == 0, 19.0, 0.0)
    held = np.r_[np.zeros(100), np.full(300, 2.0), np.zeros(n - 400)]
    split = np.r_[np.zeros(100), np.full(300, 2.0), [0.0], np.full(300, 2.0), np.zeros(n - 701)]
    sliding = np.arange(n) * (0.001 / w)
    cases = [(impulses, flat, 0), (held, flat, 1), (split, flat, 2), (held, sliding, 0)]
    on = np.ones(n)
    for force, depth, expected in cases:
        det = JamDetector(w, p.jam_force, p.jam_progress, p.jam_turn)
        events = []
        for k in range(n):
            gain = depth[k] - depth[k - w] if k >= w else np.inf
            if det.update(float(force[k]), float(gain), 0.0 if k >= w else np.inf):
                events.append(k)
        assert len(events) == expected
        np.testing.assert_array_equal(events, _recount(force, depth, flat, on, p, w))
    det = JamDetector(w, p.jam_force, p.jam_progress, p.jam_turn)
    assert [k for k in range(n) if det.update(float(held[k]), 0.0, 0.0)] == [100 + w - 1]


@pytest.mark.parametrize("mode", ["two-handed", "single"])
def test_jams_recounted_from_the_logs(mode: str) -> None:
    """The run's jam log against the vectorized re-count of the definition on its own logs (force,
    tip depth, tilt, phases) in every phase (a peg on the bottom is not wedged); every jam in
    ``insert`` is followed by a back-off, and the per-phase counts add up to the events by phase."""
    result, task, met = peg_run(mode)
    op, p = task.operator, task.procedure
    K, w = result.steps, int(round(p.jam_window / result.dt))
    phase = op.phase_log[:K]
    # the detector decides before the step's phase is logged: at k it runs in phase k - 1
    before = np.r_[0, phase[:-1]]
    sign = np.where(before == PHASES.index("backoff"), -1.0, 1.0)
    force = np.hypot(op.contact_log[:K, 1], op.contact_log[:K, 2])
    force[op.tip_log[:K, 1] <= -(p.depth - p.tolerance)] = 0.0
    events = _recount(force, -op.tip_log[:K, 1], op.phi_log[:K], sign, p, w)
    np.testing.assert_array_equal(np.flatnonzero(op.jam_log[:K]), events)
    assert met["jams"] == events.size == sum(met["jams_by_phase"].values())
    assert met["jams_by_phase"] == {ph: int(np.sum(before[events] == i)) for i, ph in enumerate(PHASES)}
    for k in events:
        if before[k] == PHASES.index("insert"):
            assert phase[k] == PHASES.index("backoff")


class _Contacts:
    """What the operator reads of the slave's MuJoCo data (``qfrc_constraint`` on the slave's DOFs
    ``(phi, y, z)`` = indices 0, 1, 2, and ``ncon``), written by the test."""

    def __init__(self) -> None:
        self.qfrc_constraint = np.zeros(3)
        self.ncon = 1


def _operator_in(phase: str, force: np.ndarray, depth: np.ndarray) -> tuple[PegOperator, list[int]]:
    """A two-handed operator put in ``phase`` with the peg 20 mm deep (tip z = -20 mm + ``depth``
    change), fed a contact force ``force[k]`` (N, on z) per step; returns the operator and the steps
    of its jam events."""
    p = Procedure(backoff_time=100.0)  # stay in backoff for the whole series
    n = force.size
    data = _Contacts()
    hand = hand_impedance(build_system(load_scenario("peg-in-hole")))
    op = PegOperator("two-handed", p, hand, (0, 1, 2), (3, 4, 5), data, (0, 1, 2), 0.001, n)
    op.reset()
    op.phase = PHASES.index(phase)
    g = op.geometry
    x, v, out = np.zeros(6), np.zeros(6), np.zeros(6)
    events = []
    for k in range(n):
        # z joint such that the tip is at -20 mm - depth[k] (phi = y = 0)
        x[5] = -0.02 - depth[k] - (g.wrist_height - g.length)
        data.qfrc_constraint[2] = force[k]
        op.step(k * 0.001, x, v, out)
        if op.jam_log[k]:
            events.append(k)
    return op, events


def test_wedges_count_in_every_phase_and_impulses_never() -> None:
    """Through the operator itself: a wedge (2 N held for 0.4 s, the peg not moving) counts in
    ``backoff`` and in ``insert`` (one event each, booked to that phase, at the first step with a full
    window above the force: step 100 + w - 1); one-step impulses of 19 N every 15 steps do not; the
    same held force while the peg withdraws 1 mm per window in ``backoff`` is progress (no jam), and
    on the bottom (tip at -40 mm) it is a peg at rest, not a wedge."""
    w = int(round(Procedure().jam_window / 0.001))
    n = 600
    held = np.r_[np.zeros(100), np.full(400, 2.0), np.zeros(100)]
    impulses = np.where(np.arange(n) % 15 == 0, 19.0, 0.0)
    still = np.zeros(n)
    for phase in ("backoff", "insert"):
        op, events = _operator_in(phase, held, still)
        assert events == [100 + w - 1]  # in insert the hand backs off, the same wedge is no new event
        assert op.jams == 1 and op.jams_by_phase[PHASES.index(phase)] == 1
        assert op.jams_by_phase.sum() == 1 and op.phase == PHASES.index("backoff")
    assert _operator_in("backoff", impulses, still)[1] == []
    withdrawing = -np.arange(n) * (0.001 / w)  # out of the hole, 1 mm per window
    assert _operator_in("backoff", held, withdrawing)[1] == []
    assert _operator_in("insert", held, withdrawing)[1] == [100 + w - 1]  # backwards is no progress there
    assert _operator_in("backoff", held, np.full(n, 0.02))[1] == []  # resting on the bottom


# ---------------------------------------------------------------------- geometry and hands
def test_tip_kinematics_match_mujoco() -> None:
    model = mujoco.MjModel.from_xml_path(str(PEG_XML))
    rng = np.random.default_rng(3)
    q = rng.uniform([-0.05, -0.02, -0.3], [0.05, 0.02, 0.3], size=(20, 3))  # (z, y, phi) model order
    ref = _mj_tip(model, q)
    ty, tz = PegGeometry().tip(q[:, 2], q[:, 1], q[:, 0])
    np.testing.assert_allclose(np.c_[ty, tz], ref, atol=1e-12)


def test_contact_configuration_touches_the_edge() -> None:
    """At the returned pose the peg box and the left edge capsule are at distance 0 (MuJoCo's
    ``mj_geomDistance``), the normal is the face's, and the pose is tilted as asked."""
    model = mujoco.MjModel.from_xml_path(str(PEG_XML))
    data = mujoco.MjData(model)
    for tilt in (0.03, 0.05, 0.08):
        q, point, normal = contact_configuration(Procedure(tilt=tilt))
        data.qpos[:] = [q[2], q[1], q[0]]
        mujoco.mj_forward(model, data)
        peg = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "peg")
        edge = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "edge_left")
        fromto = np.zeros(6)
        dist = mujoco.mj_geomDistance(model, data, peg, edge, 0.01, fromto)
        assert abs(dist) < 1e-6
        np.testing.assert_allclose(fromto[1:3], point, atol=1e-5)  # the point on the peg
        np.testing.assert_allclose(normal, [-math.cos(tilt), -math.sin(tilt)], atol=1e-15)
        assert q[0] == tilt


def test_contact_configuration_is_where_the_simulation_first_touches() -> None:
    """At the step the approach reports its first MuJoCo contact, the tip is where the edge-contact
    geometry puts it for the peg's actual tilt and lateral position then (the contact depth is
    ``~ 1/tan(tilt)`` times as sensitive to y, so the prediction uses the actual pose)."""
    result, task, met = peg_run("two-handed")
    op = task.operator
    k = int(np.argmax(op.phase_log[: result.steps] >= PHASES.index("align")))
    phi = op.home[0] + result.position[k, 3]
    q, _, _ = contact_configuration(Procedure(tilt=phi, tip_y=op.tip_log[k, 0]))
    _, z_pred = PegGeometry().tip(q[0], q[1], q[2])
    assert abs(op.tip_log[k, 1] - z_pred) < 2e-4


def test_hand_impedance_read_from_the_terminations() -> None:
    hand = hand_impedance(build_system(load_scenario("peg-in-hole")))
    # the nominal hand (200 N/m, 5 N s/m) on every DOF; on the phi knob held at L = 0.08 m: times L^2
    np.testing.assert_allclose(hand.k, [200.0 * 0.08**2, 200.0, 200.0], rtol=1e-12)
    np.testing.assert_allclose(hand.b, [5.0 * 0.08**2, 5.0, 5.0], rtol=1e-12)
    odd = build_system(load_scenario("peg-in-hole", ["ports.m2.termination.k=[150.0, 350.0]"]))
    np.testing.assert_allclose(hand_impedance(odd).k, [1.28, 150.0, 350.0], rtol=1e-12)


def test_procedure_perturbation_stays_in_its_band() -> None:
    nominal = Procedure()
    p = nominal.perturbed(np.random.default_rng(7), 0.2)
    assert p.depth == nominal.depth and p.tip_y == nominal.tip_y
    for name in ("tilt", "insert_speed", "crosstalk", "press_z", "rotate_rate"):
        ratio = getattr(p, name) / getattr(nominal, name)
        assert 0.8 <= ratio <= 1.2
    assert p != nominal


# ---------------------------------------------------------------------- the operator hook
def test_constant_operator_equals_the_same_step_input() -> None:
    """An operator writing a constant F* drives the loop exactly as the scenario's step input does."""

    class Push:
        def reset(self) -> None:
            pass

        def step(self, t: float, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
            out[:3] = (0.3, -0.2, 0.5)

    inp = ['ports.m1.input={type="step", amplitude=[0.3], t0=0.0}']
    inp += ['ports.m2.input={type="step", amplitude=[-0.2, 0.5], t0=0.0}']
    stepped = Simulation(build_system(load_scenario("two-handed-3dof-fixed", ["duration=1.0", *inp]))).run()
    free = build_system(load_scenario("two-handed-3dof-fixed", ["duration=1.0"]))
    operated = Simulation(free).run(operator=Push())
    np.testing.assert_array_equal(operated.position, stepped.position)
    np.testing.assert_array_equal(operated.energy, stepped.energy)


def test_operated_path_allocates_nothing() -> None:
    """Nothing is allocated per step: a call of 2000 steps allocates what a call of 500 does (a call's
    own set-up, the hardware stages' views, is a constant). The operator and the hardware stages compute
    on Python floats: CPython keeps up to 100 freed floats for reuse, so their free list is filled
    before tracing (its memory is a bounded cache that a new branch of the script, such as the first
    contact, may otherwise grow once, not a per-step allocation)."""
    system = build_system(load_scenario("peg-in-hole", ["duration=3"]))
    sim = Simulation(system)
    task = PegTask.attach(system, sim)
    task.operator.reset()
    sim.advance(0, 200, task.operator)
    grown = []
    for start, stop in ((200, 700), (700, 2700)):
        floats = [i + 0.5 for i in range(200)]  # freed into the free list, allocated untraced
        del floats
        allocation.start()
        try:
            before = allocation.traced()
            assert sim.advance(start, stop, task.operator) == stop
            grown.append(allocation.traced() - before)
        finally:
            tracemalloc.stop()
    assert grown[1] == grown[0] and grown[0] < 1024


# ---------------------------------------------------------------------- gate in contact
def test_contact_gate_adds_the_contact_spring_at_the_contact_pose() -> None:
    """The stiffest mode of the sampled loop in contact is the spring on the slave's inertia: its
    frequency, un-warped from the Tustin map, is ``sqrt`` of the largest eigenvalue of
    ``M^-1 k J^T J`` (M from MuJoCo at the contact pose, J the contact point's Jacobian)."""
    scn = load_scenario("peg-in-hole")
    k = 1e5
    report = contact_gate(scn, k, 0.0)
    assert report.decision == "pass" and report.verdict == "stable"
    assert report.sampled.stable
    q, point, _ = contact_configuration(task_procedure(scn)[1])
    model = mujoco.MjModel.from_xml_path(str(PEG_XML))
    data = mujoco.MjData(model)
    data.qpos[:] = [q[2], q[1], q[0]]
    mujoco.mj_forward(model, data)
    M = np.zeros((3, 3))
    mujoco.mj_fullM(model, data, M)
    M = M[::-1, ::-1]  # model order (z, y, phi) -> (phi, y, z)
    # the contact point's Jacobian by finite differences of MuJoCo's kinematics (a second method)
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "peg")
    local = data.xmat[body].reshape(3, 3).T @ (np.r_[0.0, point] - data.xpos[body])
    J = np.zeros((2, 3))
    for i, a in enumerate((2, 1, 0)):
        for sgn in (1, -1):
            d2 = mujoco.MjData(model)
            d2.qpos[:] = data.qpos
            d2.qpos[a] += sgn * 1e-7
            mujoco.mj_kinematics(model, d2)
            p = d2.xpos[body] + d2.xmat[body].reshape(3, 3) @ local
            J[:, i] += sgn * p[1:] / 2e-7
    ev = np.linalg.eigvals(sampled_step_matrix(build_system(contact_scenario(scn, k, 0.0))))
    theta = np.sort(np.abs(np.angle(ev)))[::-2][:2]  # the two contact modes (conjugate pairs)
    omega = 2.0 / scn.dt * np.tan(theta / 2.0)
    lam = np.sort(np.linalg.eigvals(np.linalg.solve(M, k * J.T @ J)).real)[::-1][:2]
    # at omega dt ~ 0.15 the mapping of the discrete scheme and the controller's 200 N/m, 50 N s/m
    # shift the frequencies by well under 1 %; a spring on the wrong point or pose moves them by more
    np.testing.assert_allclose(omega, np.sqrt(lam), rtol=1e-2)


def _press_edge(push: float) -> tuple[float, float]:
    """Summed normal contact force and deepest penetration with the peg pushed into the left edge along
    the contact normal by ``push`` (N) at the contact configuration, after 1.5 s against 20 N s/m."""
    model = mujoco.MjModel.from_xml_path(str(PEG_XML))
    model.opt.gravity[:] = 0.0  # the contact alone, as measured
    data = mujoco.MjData(model)
    q, point, normal = contact_configuration(Procedure())
    data.qpos[:] = [q[2], q[1], q[0]]
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "peg")
    jac = np.zeros((3, model.nv))
    f6 = np.zeros(6)
    for _ in range(1500):
        mujoco.mj_jac(model, data, jac, None, np.r_[0.0, point], body)
        data.qfrc_applied[:] = jac.T @ np.r_[0.0, -push * normal] - 20.0 * data.qvel
        mujoco.mj_step(model, data)
    force = 0.0
    for i in range(data.ncon):
        mujoco.mj_contactForce(model, data, i, f6)
        force += f6[0]
    return force, -min(float(c.dist) for c in data.contact[: data.ncon])


def test_contact_stiffness_is_the_static_slope_of_the_contact() -> None:
    """The measured stiffness predicts the penetration at a push it was not measured at (2 N, between
    its 1 N and 3 N), and the normal force equals the push (static balance); the damping is ``k`` times
    MuJoCo's reference ratio ``2 d_max tau zeta^2 / d`` with ``solref = (0.01, 1)``, ``d_max = 0.99``
    and ``d`` between ``solimp``'s 0.95 and 0.99."""
    k, b = contact_stiffness(load_scenario("peg-in-hole"))
    f1, d1 = _press_edge(1.0)
    f2, d2 = _press_edge(2.0)
    assert f1 == pytest.approx(1.0, rel=0.01) and f2 == pytest.approx(2.0, rel=0.01)
    assert d2 - d1 == pytest.approx((f2 - f1) / k, rel=0.02)
    assert 1e6 < k < 1e7  # MuJoCo's contact, far stiffer than the 1e5 N/m of the explicit estimate
    assert 2 * 0.99 * 0.01 / 0.99 <= b / k <= 2 * 0.99 * 0.01 / 0.95


# ---------------------------------------------------------------------- task table, CLI, comparison
def test_task_table_is_validated() -> None:
    with pytest.raises(UserError, match="task.mode"):
        task_procedure(load_scenario("peg-in-hole", ['task.mode="three-handed"']))
    with pytest.raises(UserError, match="task.speed"):
        task_procedure(load_scenario("peg-in-hole", ["task.speed=1.0"]))
    mode, proc = task_procedure(load_scenario("peg-in-hole", ['task.mode="single"', "task.crosstalk=0.1"]))
    assert mode == "single" and proc.crosstalk == 0.1


def test_cli_runs_one_mode_and_prints_the_metrics() -> None:
    buf = io.StringIO()
    with redirect_stdout(buf):
        rc = main(["run", "peg-in-hole", "--set", "task.mode=single", "--no-progress"])
    out = buf.getvalue()
    assert rc == 0
    assert "peg-in-hole (single): success" in out
    assert "gate      in contact: pass" in out
    assert "jams" in out and "peak force" in out


def test_batch_refuses_a_scripted_task(capsys: pytest.CaptureFixture[str]) -> None:
    """``teleop batch`` steps variants in lockstep without the scripted operator, which would leave
    the peg task's hands idle: it refuses with one line (exit 2) and names the study instead."""
    assert main(["batch", "peg-in-hole", "--samples", "2", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "scripted [task]" in err and "teleop reproduce" in err and "Traceback" not in err


@pytest.mark.parametrize("mode", ["two-handed", "single"])
def test_run_until_done_ends_after_the_rest_and_keeps_the_metrics(mode: str) -> None:
    """Ended once the peg has rested 0.5 s at the bottom (at the next check, every CHECK_EVERY steps),
    the run is the full run's beginning, bit for bit: the same time to the bottom, jams and peak moment."""
    full, _, met = peg_run(mode)
    short, task = run_task(
        build_system(load_scenario("peg-in-hole", [f'task.mode="{mode}"'])), until_done=True
    )
    m = task.metrics(short)
    assert short.status == "completed" and "task is done" in short.message
    assert short.steps < full.steps
    np.testing.assert_array_equal(short.position, full.position[: short.steps + 1])
    assert m["time_to_bottom"] == met["time_to_bottom"] and m["jams"] == met["jams"]
    assert m["peak_contact_moment"] == met["peak_contact_moment"]
    rest = short.stop_time - met["time_to_bottom"]
    assert 0.5 <= rest <= 0.5 + CHECK_EVERY * short.dt + 1e-9


def test_gravity_is_compensated_on_the_buildable_slave() -> None:
    """The slave feels gravity (14.5 kg on z, 1.2 N m on the wrist at the approach tilt) and its law
    compensates it: with no operator and exact sensing the peg holds its pose exactly over 2 s, the z
    motor carrying (m_z + m_y + m_p) g = 14.5 x 9.81 = 142.2 N (README); with the encoders it stays
    within one count of each joint (2 pi / (4096 x 50) rad, 2 pi / (4096 x 2 pi / 0.005) m); without
    the compensation it falls (the 1.28 N m/rad and 125 N/m loops give way by more than a millimetre)."""

    def slave_drift(*overrides: str) -> tuple[np.ndarray, SimResult]:
        run = Simulation(build_system(load_scenario("peg-in-hole", ["duration=2", *overrides]))).run()
        assert run.status == "completed"
        s = run.port_names.index("slave")
        off = int(np.sum(run.port_sizes[:s]))
        return np.abs(run.position[:, off : off + 3] - run.position[0, off : off + 3]).max(axis=0), run

    exact, run = slave_drift("hardware.quantization=false")
    np.testing.assert_array_equal(exact, 0.0)
    z = list(run.actuators).index("peg.slave_z")
    np.testing.assert_allclose(np.abs(run.actuator_demand[:, z]), 14.5 * 9.81, rtol=1e-6)
    counts, _ = slave_drift()
    assert np.all(counts <= [2 * np.pi / (4096 * 50), 0.005 / 4096, 0.005 / 4096])
    fell, _ = slave_drift("hardware.gravity_compensation=false")
    assert fell.max() > 1e-3
