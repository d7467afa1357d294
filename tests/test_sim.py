"""The closed loop of teleop.sim against hand-derived runs, a second implementation of the loop written
with the public step APIs, the gate's sampled step matrix, and its own guarantees (determinism, no
allocation, divergence handling)."""

from __future__ import annotations

import copy
import tracemalloc
from pathlib import Path

import allocation
import mujoco
import numpy as np
import pytest

from teleop.errors import UserError
from teleop.gate import sampled_step_matrix
from teleop.scenario import load_scenario
from teleop.sim import CHECK_EVERY, SimResult, Simulation
from teleop.system import System, build_system

M1 = 1.6  # kg, every master of masters000 (paper 000)
FREE_VE = ["controller.Km=[0,0,0]", "controller.K0=[0,0,0]", "controller.Kij=[0,0,0]"]  # no coupling


def system(name: str, *overrides: str) -> System:
    return build_system(load_scenario(name, list(overrides)))


def free_mass(termination: str, amplitude: float, steps: int) -> SimResult:
    """masters000 uncoupled: master 1 pushed by a constant force through ``termination``."""
    sys_ = system(
        "triple-user-ve",
        *FREE_VE,
        f"ports.h1.termination={termination}",
        f'ports.h1.input={{type="step", amplitude={amplitude}}}',
        'ports.h2.termination={type="force_source"}',
        'ports.h3.termination={type="force_source"}',
        f"duration={steps * 1e-3}",
    )
    return Simulation(sys_).run()


# ---------------------------------------------------------------------- by hand
def test_free_mass_energy_is_the_held_force_times_the_displacement() -> None:
    """Semi-implicit Euler from rest: v_k = k F dt / m, x_K = F dt^2 K (K + 1) / (2 m), E_K = F x_K."""
    F, K, dt = 2.0, 500, 1e-3
    r = free_mass('{type="force_source"}', F, K)
    k = np.arange(K + 1)
    np.testing.assert_allclose(r.velocity[:, 0], k * F * dt / M1, rtol=1e-12, atol=1e-15)
    x = F * dt**2 * k * (k + 1) / (2 * M1)
    np.testing.assert_allclose(r.position[:, 0], x, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r.energy[:, 0], F * x, rtol=1e-12, atol=1e-15)
    # more than the kinetic energy by exactly the integrator's dissipation K (F dt)^2 / (2 m)
    kinetic = 0.5 * M1 * r.velocity[-1, 0] ** 2
    assert r.total_energy[-1] - kinetic == pytest.approx(K * (F * dt) ** 2 / (2 * M1), rel=1e-9)
    np.testing.assert_array_equal(r.energy[:, 1:], 0.0)


def test_hand_mass_and_damper_are_in_the_model_and_in_the_port_force() -> None:
    """Termination m s + b on a free mass M: (M + m) dv = dt (F - b v_{k+1}); the port force is
    F - b v_{k+1} - m a_k, i.e. what pushes the device's own mass M."""
    F, m, b, K, dt = 1.5, 0.4, 3.0, 400, 1e-3
    r = free_mass(f'{{type="msd", m={m}, b={b}}}', F, K)
    mt = M1 + m
    v = np.zeros(K + 1)
    for k in range(K):  # the implicit recurrence, by hand
        v[k + 1] = (mt * v[k] + dt * F) / (mt + dt * b)
    np.testing.assert_allclose(r.velocity[:, 0], v, rtol=1e-11, atol=1e-15)
    np.testing.assert_allclose(r.position[:, 0], np.concatenate([[0.0], np.cumsum(dt * v[1:])]), rtol=1e-11)
    port = M1 * np.diff(v) / dt  # Newton on the device alone
    np.testing.assert_allclose(r.force[:, 0], port, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r.energy[-1, 0], np.sum(port * dt * v[1:]), rtol=1e-11)
    assert any("armature [0.4]" in note for note in r.notes)


# ---------------------------------------------------------------------- a second implementation
def reference_run(sys_: System, steps: int) -> dict[str, np.ndarray]:
    """The loop written independently: ``DiscreteLaw.step`` and ``DiscreteTermination.step`` (a copy
    stepped at zero velocity gives the force known before the step; the original, stepped after the
    MuJoCo step with the new velocity, gives the whole force and advances its state), and the
    termination's mass and feedthrough set as joint ``armature`` / ``damping`` on a spec read from the
    model file (unlocked devices, joint ports, diagonal terminations)."""
    scn, dt = sys_.scenario, sys_.scenario.dt
    law = sys_.law.discretize(dt)
    off = np.concatenate([[0], np.cumsum(sys_.port_sizes)])
    terms = [scn.ports[p].termination for p in sys_.port_names]
    disc = [t.discrete(dt) for t in terms]
    n = int(off[-1])
    mass, feed = np.zeros((n, n)), np.zeros((n, n))
    devs = []
    for dev in sys_.devices:
        assert not dev.spec.lock  # the spec from the file is the simulated model
        spec = mujoco.MjSpec.from_file(str(dev.spec.model_path))
        spec.option.timestep = dt
        dofs = []
        for pname, port in zip(dev.port_names, dev.lin.ports, strict=True):
            i = sys_.port_names.index(pname)
            sl = slice(off[i], off[i + 1])
            mass[sl, sl], feed[sl, sl] = terms[i].improper_part(), disc[i].d
            for r, j in enumerate(port.targets):
                spec.joint(j).armature += mass[off[i] + r, off[i] + r]
                spec.joint(j).damping += np.array([feed[off[i] + r, off[i] + r], 0.0, 0.0])
        model = spec.compile()
        for pname, port in zip(dev.port_names, dev.lin.ports, strict=True):
            i = sys_.port_names.index(pname)
            for r, j in enumerate(port.targets):
                jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                dofs.append((int(off[i]) + r, int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid])))
        data = mujoco.MjData(model)
        data.qpos[:] = dev.qpos
        mujoco.mj_forward(model, data)
        devs.append((model, data, dofs, np.array(dev.qpos)))
    fstar = scn.input_series()
    x, v = np.zeros((steps + 1, n)), np.zeros((steps + 1, n))
    f, u_all = np.zeros((steps, n)), np.zeros((steps, n))

    def read(k: int) -> None:
        for _, data, dofs, q0 in devs:
            for g, qa, da in dofs:
                x[k, g], v[k, g] = data.qpos[qa] - q0[qa], data.qvel[da]

    read(0)
    u = np.zeros(n)
    for k in range(steps):
        known = np.zeros(n)
        for i, d in enumerate(disc):
            out = np.zeros(d.dof)
            copy.deepcopy(d).step(x[k, off[i] : off[i + 1]], np.zeros(d.dof), out)
            known[off[i] : off[i + 1]] = out
        law.step(x[k], v[k], fstar[k] + known - feed @ v[k], u)
        u_all[k] = u
        for model, data, dofs, _ in devs:
            data.qfrc_applied[:] = 0.0
            for g, _qa, da in dofs:
                data.qfrc_applied[da] = u[g] + fstar[k, g] + known[g]
            mujoco.mj_step(model, data)
        read(k + 1)
        whole = np.zeros(n)
        for i, d in enumerate(disc):
            out = np.zeros(d.dof)
            d.step(x[k, off[i] : off[i + 1]], v[k + 1, off[i] : off[i + 1]], out)
            whole[off[i] : off[i + 1]] = out
        f[k] = fstar[k] + whole - mass @ (v[k + 1] - v[k]) / dt
    work = f * np.diff(x, axis=0)
    energy = np.stack([work[:, off[i] : off[i + 1]].sum(axis=1) for i in range(len(terms))], axis=1)
    energy = np.vstack([np.zeros(len(terms)), np.cumsum(energy, axis=0)])
    return {"position": x, "velocity": v, "force": f, "control": u_all, "energy": energy}


FOUR_CHANNEL = """
name = "four-channel"
description = "force channels on the masses of paper 001"
duration = 1.0
[[devices]]
name = "masses"
model = "masses001/masses001.xml"
ports = ["h1", "h2", "e"]
[controller]
law = "four_channel"
alpha = 0.3
Kp_m = [8.0, 6.0]
Kv_m = [9.0, 7.0]
Kp_s = 5.0
Kv_s = 8.0
Kp_1 = 4.0
Kv_1 = 6.0
Kp_4m = [2.0, 1.0]
Kv_4m = [3.0, 2.0]
C_2m = [0.2, 0.1]
C_3 = 0.3
C_5 = 0.1
C_6m = [0.15, 0.05]
delay = 0.003
[ports.h1]
termination = { type = "msd", m = 0.3, b = 4.0, k = 50.0 }
input = { type = "sine", amplitude = 1.0, omega = 7.0 }
[ports.h2]
termination = { type = "tf", num = [2.0, 3.0], den = [1.0, 1.5] }
input = { type = "sine", amplitude = 0.5, omega = 2.0, phase = 1.0 }
[ports.e]
termination = { type = "spring_wall", k = 200.0, b = 1.0 }
"""


def four_channel_system(tmp_path: Path) -> System:
    path = tmp_path / "four-channel.toml"
    path.write_text(FOUR_CHANNEL)
    return build_system(load_scenario(str(path)))


@pytest.mark.parametrize("case", ["peb-delay", "four-channel"])
def test_fused_loop_equals_the_step_apis(case: str, tmp_path: Path) -> None:
    """Every array of a run (mass, damper, spring, filter and feedthrough terminations; delay lines;
    force channels) agrees with the independent loop to rounding."""
    if case == "four-channel":
        sys_ = four_channel_system(tmp_path)
    else:
        sys_ = system(
            "dual-user-peb",
            "controller.delay=0.004",
            'ports.h1.termination={type="msd", m=0.5, b=5.0, k=200.0}',
            'ports.e.termination={type="tf", num=[1.0, 2.0], den=[1.0, 1.0]}',
            "duration=1.5",
        )
    steps = sys_.scenario.n_steps
    got = Simulation(sys_).run()
    ref = reference_run(sys_, steps)
    assert got.status == "completed"
    for key, want in ref.items():
        have = getattr(got, key)
        scale = np.abs(want).max()
        assert scale > 1e-6, key  # the run really moves
        np.testing.assert_allclose(have, want, rtol=0, atol=1e-10 * scale, err_msg=key)


# ---------------------------------------------------------------------- against the gate
@pytest.mark.parametrize(
    "extra",
    [
        (),
        ("controller.delay=0.002", 'ports.h1.termination={type="msd", m=0.2, b=3.0, k=100.0}'),
    ],
)
def test_sampled_instability_grows_at_the_gates_spectral_radius(extra: tuple[str, ...]) -> None:
    """Velocity gains beyond the sampling limit: the simulated state grows per step by exactly the
    largest eigenvalue magnitude of the gate's step matrix (a second model of the same loop)."""
    sys_ = system(
        "dual-user-peb",
        "controller.Kv=[1200,1200,1200]",
        "duration=0.2",
        "bounds.max_abs_energy=1e300",
        "bounds.max_abs_position=1e300",
        *extra,
    )
    rho = float(np.max(np.abs(np.linalg.eigvals(sampled_step_matrix(sys_)))))
    assert rho > 1.5
    r = Simulation(sys_).run()
    assert r.diverged and "mjWARN_BADQACC" in r.message
    state = np.linalg.norm(np.hstack([r.position, r.velocity]), axis=1)
    k = r.steps
    assert state[k] > 1e5  # kept up to the step before MuJoCo's reset
    growth = (state[k] / state[k - 8]) ** (1 / 8)
    assert growth == pytest.approx(rho, rel=1e-7)


# ---------------------------------------------------------------------- guarantees
def test_same_scenario_gives_bit_identical_arrays() -> None:
    sys_ = system("two-handed-3dof-fixed", "duration=1.0")
    a, b = Simulation(sys_).run(), Simulation(system("two-handed-3dof-fixed", "duration=1.0")).run()
    for key in ("position", "velocity", "force", "control", "energy", "total_energy"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    for qa, qb in zip(a.qpos, b.qpos, strict=True):
        assert np.array_equal(qa, qb)
    assert np.abs(a.position).max() > 1e-3


@pytest.mark.parametrize(
    "name,overrides",
    [
        ("dual-user-peb", ()),  # one device, no delay: the unrolled loop
        ("dual-user-peb", ("controller.delay=0.003",)),  # delay lines
        ("two-handed-3dof-fixed", ()),  # two devices
        ("arms", ()),  # site ports
    ],
)
def test_per_step_path_allocates_nothing(name: str, overrides: tuple[str, ...], tmp_path: Path) -> None:
    if name == "arms":
        path = tmp_path / "arms.toml"
        path.write_text(arms_toml(tmp_path))
        name = str(path)
    sim = Simulation(build_system(load_scenario(name, [*overrides, "duration=3"])))
    sim.advance(0, 200)
    keep: list = []
    allocation.start()
    try:
        before = allocation.traced()
        for _ in range(10):  # the measurement sees numpy data
            keep.append(np.zeros(3))
        assert allocation.traced() - before >= 10 * 3 * 8
        keep.clear()
        before = allocation.traced()
        assert sim.advance(200, 2200) == 2200
        after = allocation.traced()
    finally:
        tracemalloc.stop()
    assert after - before == 0


def test_models_carry_the_mass_and_implicit_damping_of_full_terminations() -> None:
    """A full 2 x 2 hand mass and damper on master 2 of paper 002: the simulated mass matrix is the
    device's plus L, and the tendons' damping (through MuJoCo's own tendon Jacobian) sums to d."""
    lm = [[0.5, 0.1], [0.1, 0.4]]
    bm = [[6.0, -1.0], [-1.0, 4.0]]
    sys_ = system("two-handed-3dof-fixed", f'ports.m2.termination={{type="msd", m={lm}, b={bm}}}')
    sim = Simulation(sys_)
    dev, sim_model = sys_.devices[0], sim.plan.devices[0].model
    assert sim_model.opt.timestep == sys_.scenario.dt
    data = mujoco.MjData(sim_model)
    data.qpos[:] = dev.qpos
    mujoco.mj_forward(sim_model, data)
    m_sim = np.zeros((sim_model.nv, sim_model.nv))
    mujoco.mj_fullM(sim_model, data, m_sim)
    ref = mujoco.MjData(dev.model)
    ref.qpos[:] = dev.qpos
    mujoco.mj_forward(dev.model, ref)
    m_dev = np.zeros_like(m_sim)
    mujoco.mj_fullM(dev.model, ref, m_dev)
    np.testing.assert_allclose(m_sim - m_dev, np.pad(lm, ((1, 0), (1, 0))), atol=1e-12)
    jt = np.zeros((sim_model.ntendon, sim_model.nv))  # MuJoCo's tendon Jacobian (sparse rows)
    for i in range(sim_model.ntendon):
        a, nnz = sim_model.ten_J_rowadr[i], sim_model.ten_J_rownnz[i]
        jt[i, sim_model.ten_J_colind[a : a + nnz]] = data.ten_J[a : a + nnz]
    damping = jt.T @ np.diag(sim_model.tendon_damping) @ jt
    d = sys_.scenario.ports["m2"].termination.discrete(sys_.scenario.dt).d
    np.testing.assert_allclose(damping, np.pad((d + d.T) / 2, ((1, 0), (1, 0))), atol=1e-12)
    np.testing.assert_array_equal(sim_model.dof_damping, dev.model.dof_damping)  # nothing per joint


def test_mass_on_a_site_port_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "arms.toml"
    path.write_text(arms_toml(tmp_path).replace('type = "force_source"', 'type = "msd", m = 0.2'))
    with pytest.raises(UserError, match="site port"):
        Simulation(build_system(load_scenario(str(path))))


# ---------------------------------------------------------------------- site ports
ARM = """<mujoco model="arm2">
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="l1">
      <joint name="q1" type="hinge" axis="0 0 1" damping="0.05"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
      <body name="l2" pos="0.3 0 0">
        <joint name="q2" type="hinge" axis="0 0 1" damping="0.05"/>
        <geom type="capsule" fromto="0 0 0 0 0.25 0" size="0.015" mass="0.5"/>
        <site name="tip" pos="0 0.25 0"/>
      </body>
    </body>
  </worldbody>
  <custom><text name="port:tip" data="site tip x y"/></custom>
</mujoco>
"""


def arms_toml(tmp_path: Path) -> str:
    """Three copies of one planar arm (three MjData of one model file), PEB on the tips' (x, y)."""
    (tmp_path / "arm2.xml").write_text(ARM)
    devices = "".join(
        f'[[devices]]\nname = "{d}"\nmodel = "{tmp_path / "arm2.xml"}"\nports = ["tip"]\n' for d in "abc"
    )
    return (
        'name = "arms"\ndescription = "three planar arms"\nduration = 20.0\n'
        + devices
        + '[controller]\nlaw = "peb"\nalpha = 0.5\nKp = [20.0, 20.0, 20.0]\nKv = [4.0, 4.0, 4.0]\n'
        + '[ports.a.tip]\ntermination = { type = "force_source" }\n'
        + 'input = { type = "sine", amplitude = [0.02, 0.0], omega = 3.0 }\n'
        + '[ports.b.tip]\ntermination = { type = "tf", num = [1.0], den = [1.0, 1.0] }\n'
        + '[ports.c.tip]\ntermination = { type = "tf", num = [1.0], den = [1.0, 1.0] }\n'
    )


def fit(t: np.ndarray, y: np.ndarray, w: float) -> np.ndarray:
    """Complex amplitude(s) ``A`` of ``y ~ Re(A e^{jwt})`` by least squares."""
    basis = np.stack([np.cos(w * t), -np.sin(w * t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return coef[0] + 1j * coef[1]


def test_site_ports_admittance_and_energy(tmp_path: Path) -> None:
    """Cartesian tip ports (J changes with the pose): the tip velocity per unit force matches the first
    column of Z_in(jw)^-1 of the analysis within 2 %, and the passive network's energy stays >= 0."""
    path = tmp_path / "arms.toml"
    path.write_text(arms_toml(tmp_path))
    w = 3.0
    sys_ = build_system(load_scenario(str(path)))
    r = Simulation(sys_).run()
    assert r.status == "completed"
    assert len({id(d.model) for d in Simulation(sys_).plan.devices}) == 3
    assert r.total_energy.min() >= -1e-6 * r.total_energy.max()
    z = sys_.teleoperator.freqresp(np.array([w]))[0]
    t_other = np.eye(4) / (1 + 1j * w)
    zin = z[:2, :2] - z[:2, 2:] @ np.linalg.solve(z[2:, 2:] + t_other, z[2:, :2])
    y = np.linalg.inv(zin)[:, 0]
    n0 = r.steps - int(round(9 * 2 * np.pi / w / r.dt))  # the last 9 periods
    t = r.time[n0:-1]
    vel = np.array([fit(t, r.velocity[n0:-1, j], w) for j in (0, 1)]) / fit(t, r.force[n0:, 0], w)
    assert np.abs(vel - y).max() <= 0.02 * np.abs(y).max()
    np.testing.assert_array_equal(r.force[:, 1], 0.0)  # the y axis of the source is free


# ---------------------------------------------------------------------- stopping
def test_divergence_keeps_everything_up_to_the_first_offending_sample() -> None:
    r = Simulation(system("two-handed-3dof")).run()
    assert r.diverged and r.partial
    assert r.message.startswith("diverged at t = ") and "beyond 10" in r.message
    k = r.steps
    assert r.stop_time == pytest.approx(k * r.dt)
    assert r.position.shape == r.velocity.shape == (k + 1, 6) and r.force.shape == (k, 6)
    assert np.abs(r.position[-1]).max() > 10 >= np.abs(r.position[:-1]).max()
    assert np.all(np.isfinite(r.energy))


def test_energy_bound_stops_at_its_first_crossing() -> None:
    r = Simulation(system("dual-user-peb", "bounds.max_abs_energy=0.05")).run()
    assert r.diverged and "energy" in r.message
    over = np.abs(r.energy).max(axis=1) > 0.05
    assert over[-1] and not over[:-1].any()


def test_ctrl_c_leaves_a_partial_result() -> None:
    sim = Simulation(system("dual-user-peb"))

    def interrupt(done: int, total: int) -> None:
        if done >= 2 * CHECK_EVERY:
            raise KeyboardInterrupt

    r = sim.run(progress=interrupt)
    assert r.status == "interrupted" and r.partial and not r.diverged
    assert r.steps == 2 * CHECK_EVERY and r.message == f"interrupted at t = {2 * CHECK_EVERY * 1e-3:.6g} s"
    assert r.energy.shape == (r.steps + 1, 3)
