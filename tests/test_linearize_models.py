"""Linearized port impedances of small models against hand-derived formulas (both routes)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from analysis.linearize import ROUTES, linearize
from analysis.ports import ModelError

MODELS = Path(__file__).parent / "models"
W = np.logspace(-2, 4, 41)
S = 1j * W


def _model(name: str) -> str:
    return str(MODELS / name)


def _close(z: np.ndarray, want: np.ndarray, rtol: float = 1e-9) -> None:
    """Per-frequency relative agreement (Frobenius norm over the matrix, if any)."""
    z, want = (np.asarray(x).reshape(W.size, -1) for x in (z, want))
    err = np.linalg.norm(z - want, axis=1) / np.linalg.norm(want, axis=1)
    assert np.max(err) <= rtol, np.max(err)


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("qpos", [None, "loaded"])
def test_pure_masses_slide_and_hinge(route: str, qpos: str | None) -> None:
    lin = linearize(_model("masses.xml"), ["both"], qpos=qpos, route=route)
    want = np.zeros((W.size, 2, 2), complex)
    want[:, 0, 0] = (1.2 + 0.3) * S + 2.5 + 40.0 / S
    want[:, 1, 1] = (0.02 + 0.005) * S + 0.3 + 4.0 / S
    _close(lin.impedance(W), want)
    assert lin.form == "rigid"
    np.testing.assert_allclose(np.diag(lin.port_M), [1.5, 0.025], rtol=1e-10)
    np.testing.assert_allclose(np.diag(lin.port_B), [2.5, 0.3], rtol=1e-9)
    np.testing.assert_allclose(np.diag(lin.port_K), [40.0, 4.0], rtol=1e-9)
    for x in (lin.port_M, lin.port_B, lin.port_K):
        assert x[0, 1] == 0.0 and x[1, 0] == 0.0
    # held against gravity and the springs: Q = -(passive + gravity) at the operating point
    q = np.array([0.0, 0.0]) if qpos is None else np.array([0.05, 0.4])
    spring = np.array([40.0 * (0.2 - q[0]), 4.0 * (0.1 - q[1])])
    np.testing.assert_allclose(lin.hold, -(spring + [-1.2 * 9.81, 0.0]), rtol=1e-12)


def test_single_ports_have_exact_structure() -> None:
    lin = linearize(_model("masses.xml"), ["hand"])
    rm = lin.network.rational
    assert np.array_equal(np.trim_zeros(rm.den[0, 0], "f"), [1.0, 0.0])  # one pole, exactly at s = 0
    np.testing.assert_allclose(np.trim_zeros(rm.num[0, 0], "f"), [1.5, 2.5, 40.0], rtol=1e-9)
    assert lin.network.names == ("hand",) and lin.network.ports == (1,)


@pytest.mark.parametrize("route", ROUTES)
def test_coupled_mass_matrix_and_tendon_spring(route: str) -> None:
    lin = linearize(_model("coupled_slides.xml"), ["m2"], route=route)
    cos = 0.28
    m = np.array([[0.6 + 1.3, 1.3 * cos], [1.3 * cos, 1.3]])
    c = np.array([1.0, -2.0])
    b = np.diag([0.4, 0.7]) + 0.5 * np.outer(c, c)
    k = 30.0 * np.outer(c, c)
    np.testing.assert_allclose(lin.port_M, m, rtol=1e-12)
    np.testing.assert_allclose(lin.port_B, b, rtol=1e-9)
    np.testing.assert_allclose(lin.port_K, k, rtol=1e-9)
    _close(lin.impedance(W), m * S[:, None, None] + b + k / S[:, None, None])


def _arm_matrices(q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Hand-derived M(q), B, K and the tip Jacobian of tests/models/planar_arm.xml."""
    m1, c1, i1, m2, c2, i2, l1, l2 = 1.5, 0.2, 0.02, 0.8, 0.12, 0.006, 0.4, 0.3
    cq2 = np.cos(q[1])
    m11 = i1 + m1 * c1**2 + i2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * cq2) + 0.01
    m12 = i2 + m2 * (c2**2 + l1 * c2 * cq2)
    m22 = i2 + m2 * c2**2 + 0.004
    s1, co1, s12, co12 = np.sin(q[0]), np.cos(q[0]), np.sin(q.sum()), np.cos(q.sum())
    jac = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * co1 + l2 * co12, l2 * co12]])
    return np.array([[m11, m12], [m12, m22]]), np.diag([0.2, 0.1]), np.diag([3.0, 1.5]), jac


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("qpos", ["bent", {"j1": 0.3, "j2": 0.9}])
def test_cartesian_site_port_on_a_planar_arm(route: str, qpos: object) -> None:
    lin = linearize(_model("planar_arm.xml"), ["tip"], qpos=qpos, route=route)
    m, b, k, jac = _arm_matrices(np.array([0.3, 0.9]))
    ti = np.linalg.inv(jac)
    np.testing.assert_allclose(lin.port_M, ti.T @ m @ ti, rtol=1e-10)
    np.testing.assert_allclose(lin.port_B, ti.T @ b @ ti, rtol=1e-8)
    np.testing.assert_allclose(lin.port_K, ti.T @ k @ ti, rtol=1e-8)
    joint = m * S[:, None, None] + b + k / S[:, None, None]
    _close(lin.impedance(W), ti.T @ joint @ ti)
    assert lin.labels == ("tip.x", "tip.y")


@pytest.mark.parametrize("route", ROUTES)
def test_activation_states_pid_and_filtered_servo(route: str) -> None:
    """The PID integral couples to the motion (state-space route); the filtered servo's does not."""
    lin = linearize(_model("actuated.xml"), ["hand"], route=route)
    assert lin.form == "statespace"
    _close(lin.impedance(W)[:, 0, 0], 2.0 * S + 5.5 + 120.0 / S + 50.0 / S**2)
    rm = lin.network.rational
    assert np.array_equal(np.trim_zeros(rm.den[0, 0], "f"), [1.0, 0.0, 0.0])  # double pole exactly at 0
    np.testing.assert_allclose(np.trim_zeros(rm.num[0, 0], "f"), [2.0, 5.5, 120.0, 50.0], rtol=1e-8)
    assert lin.admittance.a.shape == (3, 3)  # [x, xd, pid integral]; the servo filter is not reachable


@pytest.mark.parametrize("route", ROUTES)
def test_dc_motor_current_is_an_electrical_impedance(route: str) -> None:
    """The back-EMF drives the current, the current acts back: a series R-L seen through K^2."""
    lin = linearize(_model("dcmotor.xml"), ["shaft"], route=route)
    assert lin.form == "statespace"
    _close(lin.impedance(W)[:, 0, 0], 0.02 * S + 0.21 + 3.0 / S + 0.1**2 / (0.01 * S + 2.0))
    np.testing.assert_allclose(np.sort(lin.network.poles().real), [-200.0, 0.0], atol=1e-9)


@pytest.mark.parametrize("route", ROUTES)
def test_port_on_one_of_two_coupled_masses(route: str) -> None:
    lin = linearize(_model("two_mass.xml"), ["hand"], route=route)
    assert lin.form == "statespace"
    coupling = 3.0 + 200.0 / S
    _close(lin.impedance(W)[:, 0, 0], 0.7 * S + 0.2 + coupling * 1.1 * S / (1.1 * S + coupling))
    poles = np.sort_complex(lin.network.poles())
    np.testing.assert_allclose(poles, np.sort_complex(np.roots([1.1, 3.0, 200.0])), rtol=1e-9)


def test_state_space_and_rigid_forms_agree() -> None:
    """Ports covering every DOF: the rational inverse of the admittance is M s + B + K/s."""
    lin = linearize(_model("planar_arm.xml"), ["tip"], qpos="bent")
    from analysis.minreal import invert_admittance, rational_matrix
    from analysis.network import NPort

    adm = lin.admittance
    net = NPort.from_rational(rational_matrix(*invert_admittance(adm.a, adm.b, adm.c)), "impedance", [2])
    _close(net.freqresp(W), lin.impedance(W), rtol=1e-9)
    _close(np.linalg.inv(adm(S)), lin.impedance(W), rtol=1e-9)


@pytest.mark.parametrize("route", ROUTES)
def test_closed_chain_slider_crank_and_gear(route: str) -> None:
    """A loaded nonlinear loop (connect equality) and a linear joint coupling x_b = 2 x_a."""
    th = 0.5
    lin = linearize(_model("slider_crank.xml"), ["crank", "a"], qpos={"j1": th}, route=route)
    r, rod = 0.1, 0.3
    phi = np.arcsin(-r * np.sin(th) / rod)
    dphi = -(r * np.cos(th)) / (rod * np.cos(phi))
    dxs = -r * np.sin(th) - rod * np.sin(phi) * dphi
    np.testing.assert_allclose(
        lin.qpos[:3], [th, phi - th, r * np.cos(th) + rod * np.cos(phi) - 0.4], atol=1e-12
    )
    # inertia and damping through the analytic velocity map of the loop, MuJoCo's own mass matrix
    model = mujoco.MjModel.from_xml_path(_model("slider_crank.xml"))
    data = mujoco.MjData(model)
    data.qpos[:] = lin.qpos
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    t = np.array([1.0, dphi - 1.0, dxs, 0.0, 0.0])
    m_loop = t @ full @ t
    b_loop = t @ np.diag(model.dof_damping) @ t
    # held at th: the stiffness is the curvature of the potential (0.5 + 0.4) g (r / 2) sin th
    k_loop = -(0.5 + 0.4) * 9.81 * (r / 2) * np.sin(th)
    np.testing.assert_allclose(np.diag(lin.port_M), [m_loop, 0.3 + 4 * 0.5], rtol=1e-9)
    np.testing.assert_allclose(np.diag(lin.port_B), [b_loop, 0.4 + 4 * 0.1], rtol=1e-7)
    np.testing.assert_allclose(lin.port_K, [[k_loop, 0.0], [0.0, 0.0]], rtol=1e-7, atol=1e-12)


def test_gear_seen_from_the_driven_side() -> None:
    """Port on x_b only (the loop is another, uncoupled DOF): Z = (m_a / 4 + m_b) s + b_a / 4 + b_b."""
    lin = linearize(_model("slider_crank.xml"), ["b"])
    assert lin.form == "statespace"
    _close(lin.impedance(W)[:, 0, 0], (0.3 / 4 + 0.5) * S + 0.4 / 4 + 0.1)
    assert lin.network.poles().size == 0


def test_free_dynamics_differ_from_held_only_off_equilibrium() -> None:
    """Without holding, K carries dM/dq times the free acceleration (none for constant inertia)."""
    held = linearize(_model("masses.xml"), ["both"], qpos="loaded")
    free = linearize(_model("masses.xml"), ["both"], qpos="loaded", hold=False)
    np.testing.assert_allclose(free.port_K, held.port_K, rtol=1e-9)
    assert np.all(free.hold == 0.0)


def test_bad_requests() -> None:
    with pytest.raises(ModelError, match="unknown route"):
        linearize(_model("masses.xml"), ["hand"], route="rk4")
    with pytest.raises(ModelError, match="independent motions"):
        linearize(_model("planar_arm.xml"), ["tip", "j1"])
    with pytest.raises(ModelError, match="keyframe"):
        linearize(_model("masses.xml"), ["hand"], qpos="nope")
    with pytest.raises(ModelError, match="2 numbers"):
        linearize(_model("masses.xml"), ["hand"], qpos=[0.1])
    with pytest.raises(ModelError, match="not a hinge or slide"):
        xml = "<mujoco><worldbody><body><freejoint name='f'/><geom size='.1'/></body></worldbody></mujoco>"
        linearize(xml, ["hand"], qpos={"f": 0.0})
    compiled = mujoco.MjModel.from_xml_path(_model("masses.xml"))
    with pytest.raises(ModelError, match="model source"):
        linearize(compiled, ["hand"], route="transition")
    assert linearize(compiled, ["both"]).port_M[0, 0] == pytest.approx(1.5, rel=1e-12)


@pytest.mark.parametrize("integrator", ["mjINT_EULER", "mjINT_IMPLICIT", "mjINT_IMPLICITFAST"])
@pytest.mark.parametrize(
    ("name", "ports", "qpos"),
    [
        ("two_mass.xml", ["hand"], None),
        ("planar_arm.xml", ["tip"], "bent"),
        ("actuated.xml", ["hand"], None),
        ("dcmotor.xml", ["shaft"], None),
        ("slider_crank.xml", ["crank", "a"], {"j1": 0.5}),
    ],
)
def test_transition_route_inverts_each_integrator(
    name: str, ports: list[str], qpos: object, integrator: str
) -> None:
    """Joint damping is implicit in Euler, all damping within a tree in implicit(fast): both inverted."""
    spec = mujoco.MjSpec.from_file(_model(name))
    spec.option.integrator = getattr(mujoco.mjtIntegrator, integrator)
    a = linearize(spec, ports, qpos=qpos)
    b = linearize(spec, ports, qpos=qpos, route="transition")
    _close(b.impedance(W), a.impedance(W), rtol=1e-8)


def test_transition_route_refuses_rk4() -> None:
    spec = mujoco.MjSpec.from_file(_model("masses.xml"))
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with pytest.raises(ModelError, match="integrators"):
        linearize(spec, ["both"], route="transition")
    assert linearize(spec, ["both"]).port_M[0, 0] == pytest.approx(1.5, rel=1e-12)
