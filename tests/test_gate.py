"""The gate: scenario verdicts against ERRATA.md, closed-loop impedances against the papers' analytic
matrices, the sampled-loop matrix (the plan's linear step) against a loop written here with MuJoCo's
own integrator, and the CLI's exit codes."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from paper_cases import dual_user_peb, table002, trilateral_mesh, two_handed_3dof

from teleop.cli import main
from teleop.gate import sampled_check, sampled_step_matrix
from teleop.scenario import load_scenario
from teleop.sim import compile_plan
from teleop.sim.linear import LinearStep
from teleop.system import build_system

W = np.array([0.5, 1.0, 2.0, 5.0])

# ERRATA.md, written out here (not read from the scenario files' own "expect" fields)
ERRATA_VERDICTS = {
    "triple-user-ve": "marginal",
    "triple-user-ve-b": "marginal",
    "dual-user-peb": "marginal",
    "dual-user-peb-b": "unstable",
    "two-handed-3dof": "unstable",
    "two-handed-3dof-b": "unstable",
    "two-handed-3dof-fixed": "stable",
}


@pytest.fixture(scope="module")
def systems() -> dict:
    return {name: build_system(load_scenario(name)) for name in ERRATA_VERDICTS}


@pytest.mark.parametrize("name", sorted(ERRATA_VERDICTS))
def test_scenario_verdict_matches_errata(bundled_gate, name: str) -> None:
    rep = bundled_gate(name)
    assert rep.verdict == ERRATA_VERDICTS[name]
    if rep.verdict == "unstable":
        assert rep.decision == "refuse"
        assert rep.analysis.exact.witness is not None
    if name == "dual-user-peb":
        assert rep.analysis.passive and rep.decision == "pass-marginal"
    if name == "dual-user-peb-b":
        assert not rep.analysis.passive
    if name == "two-handed-3dof-fixed":
        assert rep.analysis.exact.damping_margin > 0 and rep.decision == "pass"


@pytest.mark.parametrize(
    ("name", "reference"),
    [
        ("dual-user-peb", lambda: dual_user_peb()),
        ("dual-user-peb-b", lambda: dual_user_peb(kp=(5.0, 100.0, 5.0))),
        ("triple-user-ve", lambda: trilateral_mesh("A")),
        ("triple-user-ve-b", lambda: trilateral_mesh("B")),
        ("two-handed-3dof", lambda: two_handed_3dof()),
        ("two-handed-3dof-b", lambda: two_handed_3dof(table002(pmyz=300.0, pmzy=300.0))),
    ],
)
def test_closed_loop_of_pure_mass_scenarios_is_the_papers_matrix(systems: dict, name: str, reference) -> None:
    got = systems[name].teleoperator.freqresp(W)
    want = reference().freqresp(W)
    scale = np.abs(want).max(axis=(1, 2), keepdims=True)
    assert np.max(np.abs(got - want) / scale) < 1e-6


def _mujoco_run(system, v0: np.ndarray, steps: int) -> np.ndarray:
    """Step the devices with MuJoCo's own integrator, the law's real discrete step and the
    terminations' discrete matrices (feedthrough as joint damping: implicit, as MuJoCo integrates it),
    from the velocities ``v0`` at the operating point.
    Returns joint velocities over time, (steps, nv_total)."""
    dt = system.scenario.dt
    law = system.law.discretize(dt)
    models, datas, jacs = [], [], []
    terms = [system.scenario.ports[k].termination.discrete(dt) for k in system.port_names]
    for dev in system.devices:  # pure-mass devices: joint coordinates are the independent ones
        d = mujoco.MjData(dev.model)
        d.qpos[:] = dev.qpos
        mujoco.mj_forward(dev.model, d)
        models.append(dev.model)
        datas.append(d)
        jacs.append(dev.lin.jacobian)
    jac = np.zeros((sum(j.shape[0] for j in jacs), sum(m.nv for m in models)))
    r = c = 0
    for j, m in zip(jacs, models, strict=True):
        jac[r : r + j.shape[0], c : c + m.nv] = j
        r += j.shape[0]
        c += m.nv
    dt_fd = np.zeros(jac.shape[0])
    row = 0
    for t in terms:
        dt_fd[row : row + t.dof] = np.diag(t.d)
        row += t.dof
    saved = [m.dof_damping.copy() for m in models]
    c = 0
    for m in models:
        m.dof_damping[:] += jac[:, c : c + m.nv].T @ dt_fd
        c += m.nv
    try:
        q0 = np.concatenate([d.qpos.copy() for d in datas])
        c = 0
        for m, d in zip(models, datas, strict=True):
            d.qvel[:] = v0[c : c + m.nv]
            c += m.nv
        # the termination states start as the plan's do: having taken in the initial velocity
        v_init, zeta, row = jac @ v0, [], 0
        for t in terms:
            zeta.append(t.b @ v_init[row : row + t.dof] if t.a.size else np.zeros(0))
            row += t.dof
        u = np.zeros(jac.shape[0])
        out = np.zeros((steps, jac.shape[1]))
        for k in range(steps):
            q = np.concatenate([d.qpos for d in datas])
            qd = np.concatenate([d.qvel for d in datas])
            x, v = jac @ (q - q0), jac @ qd
            f_exp = np.zeros_like(x)
            f_all = np.zeros_like(x)
            row = 0
            for t, zt in zip(terms, zeta, strict=True):
                sl = slice(row, row + t.dof)
                spring = t.k0 @ x[sl] + (t.c @ zt if zt.size else 0.0)
                f_exp[sl] = -(spring + t.d @ v[sl])
                f_all[sl] = -spring
                row += t.dof
            law.step(x, v, f_exp, u)
            gen = jac.T @ (u + f_all)
            c = 0
            for m, d in zip(models, datas, strict=True):
                d.qfrc_applied[:] = gen[c : c + m.nv]
                mujoco.mj_step(m, d)
                c += m.nv
            qd_new = np.concatenate([d.qvel for d in datas])
            v_new = jac @ qd_new
            row = 0
            for i, t in enumerate(terms):
                if zeta[i].size:
                    zeta[i] = t.a @ zeta[i] + t.b @ v_new[row : row + t.dof]
                row += t.dof
            out[k] = qd_new
    finally:
        for m, s in zip(models, saved, strict=True):
            m.dof_damping[:] = s
    return out


@pytest.mark.parametrize("name", ["dual-user-peb-b", "triple-user-ve"])
def test_sampled_step_matrix_reproduces_mujoco_steps(systems: dict, name: str) -> None:
    system = systems[name]
    lin = LinearStep(compile_plan(system))
    a = lin.matrix()
    np.testing.assert_array_equal(a, sampled_step_matrix(system))
    ((dev, sl),) = zip(lin.plan.devices, lin.devices, strict=True)  # one device of slide joints
    r = dev.model.nv
    qvel = slice(sl.start + r, sl.start + 2 * r)
    rng = np.random.default_rng(3)
    v0 = rng.normal(size=r) * 0.1
    steps = 400
    sim = _mujoco_run(system, v0, steps)
    state = np.zeros(a.shape[0])
    state[qvel] = v0
    pred = np.zeros((steps, r))
    for k in range(steps):
        state = a @ state
        pred[k] = state[qvel]
    np.testing.assert_allclose(sim, pred, rtol=0, atol=1e-10 * np.abs(pred).max())


def test_without_control_the_sampled_masses_have_the_hand_derived_determinant(systems: dict) -> None:
    # One mass m on a port with extra implicit damping b and no control: the step of (x, v) is
    # v+ = m v / (m + h b), x+ = x + h v+, whose determinant is m / (m + h b) per port (a spring on
    # the port does not change it). Hands m s + b + k / s carry no filter state into the step.
    hands = [
        f'ports.{p}.termination={{type="msd", m={0.1 * (i + 1)}, b={2.0 + i}, k={50.0 * i}}}'
        for i, p in enumerate(("h1", "h2", "e"))
    ]
    system = build_system(load_scenario("dual-user-peb", hands))
    h, b = system.scenario.dt, 3.0
    lin = LinearStep(compile_plan(system))
    a0 = lin.matrix(gain_scale=0.0, port_damping=b)
    masses = np.array([0.7, 0.9, 0.5])
    r, start = 3, lin.devices[0].start  # device states (dq, qvel); the terminations' states couple in
    dets = [
        np.linalg.det(a0[np.ix_([start + i, start + r + i], [start + i, start + r + i])]) for i in range(r)
    ]
    mt = masses + np.array(
        [system.scenario.ports[k].termination.improper_part()[0, 0] for k in system.port_names]
    )
    d_t = np.array([system.scenario.ports[k].termination.discrete(h).d[0, 0] for k in system.port_names])
    np.testing.assert_allclose(dets, mt / (mt + h * (b + d_t)), rtol=1e-12)


def test_sampled_check_finds_the_velocity_gain_limit(systems: dict) -> None:
    hot = build_system(load_scenario("dual-user-peb", ["controller.Kv=[900, 900, 900]"]))
    chk = sampled_check(hot)
    assert not chk.stable and 0 < chk.gain_scale_limit < 1
    # at the reported scale the loop is bounded, 1 % above it it is not
    ok = np.max(np.abs(np.linalg.eigvals(sampled_step_matrix(hot, chk.gain_scale_limit))))
    bad = np.max(np.abs(np.linalg.eigvals(sampled_step_matrix(hot, chk.gain_scale_limit * 1.01))))
    assert ok <= 1 + 1e-9 < bad


def test_cli_check_exit_codes_and_schema(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", "dual-user-peb"]) == 0
    assert main(["check", "dual-user-peb-b"]) == 1
    capsys.readouterr()
    assert main(["check", "dual-user-peb-b", "--json"]) == 1
    rep = json.loads(capsys.readouterr().out)
    assert rep["gate"] == "refuse" and rep["scenario"] == "dual-user-peb-b"
    assert rep["absolute_stability"]["verdict"] == "unstable"
    assert rep["passivity"]["verdict"] == "not_passive"
    assert set(rep["criteria"]) == {
        "llewellyn",
        "raisbeck",
        "three_port",
        "nport_passivity",
        "block_two_port",
    }
    assert main(["check", "no-such-scenario"]) == 2
    assert main(["check", "dual-user-peb", "--set", "controller.alpha=2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("teleop: error:") for line in err)


def test_cli_list_names_every_bundled_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    names = {line.split()[0] for line in capsys.readouterr().out.strip().splitlines()}
    assert set(ERRATA_VERDICTS) <= names and "peg-in-hole" in names


def test_cli_linearize_a_scenario_gives_the_closed_loop_matrix(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["linearize", "dual-user-peb", "--omega", "0.5", "2", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    z = np.asarray(rep["real"]) + 1j * np.asarray(rep["imag"])
    np.testing.assert_allclose(z, dual_user_peb().freqresp([0.5, 2.0]), rtol=1e-12)
    assert rep["ports"] == ["h1", "h2", "e"]
    assert main(["linearize", "dual-user-peb", "--omega", "1", "--port", "h1"]) == 2
