"""Port declarations, resolution and Jacobians (analysis/ports.py)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from analysis.ports import ModelError, Port, model_ports, parse_port, port_jacobian, resolve_ports

MODELS = Path(__file__).parent / "models"


@pytest.fixture(scope="module")
def arm() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(MODELS / "planar_arm.xml"))


def test_parse_port_forms() -> None:
    assert parse_port("hand", "joint q1 q2") == Port("hand", "joint", ("q1", "q2"))
    assert parse_port("tip", "site s z x") == Port("tip", "site", ("s",), (2, 0))
    assert parse_port("tip", "site s").axes == (0, 1, 2)
    assert parse_port("tip", "site s y x").labels == ("tip.y", "tip.x")
    assert parse_port("k", "joint a").labels == ("k",)
    assert parse_port("tip", "site s x  y").describe() == "site s x y"


@pytest.mark.parametrize(
    "data",
    ["", "body b", "joint", "joint a a", "site", "site s w", "site s x x"],
)
def test_parse_port_rejects(data: str) -> None:
    with pytest.raises(ModelError):
        parse_port("p", data)


def test_model_ports_and_resolution(arm: mujoco.MjModel) -> None:
    declared = model_ports(arm)
    assert {n: p.describe() for n, p in declared.items()} == {
        "tip": "site tip x y",
        "tipx": "site tip x",
        "joints": "joint j1 j2",
    }
    ports = resolve_ports(arm, ["tip", "j2"])
    assert ports[1] == Port("j2", "joint", ("j2",))
    with pytest.raises(ModelError, match="unknown port or joint"):
        resolve_ports(arm, ["nope"])
    with pytest.raises(ModelError, match="share a joint"):
        resolve_ports(arm, ["joints", "j1"])
    with pytest.raises(ModelError, match="listed twice"):
        resolve_ports(arm, ["tip", "tip"])
    with pytest.raises(ModelError, match="no site"):
        resolve_ports(arm, [Port("bad", "site", ("nosite",), (0,))])


def test_joint_port_jacobian_selects_dofs(arm: mujoco.MjModel) -> None:
    data = mujoco.MjData(arm)
    jac = port_jacobian(arm, data, Port("p", "joint", ("j2", "j1")))
    assert np.array_equal(jac, [[0.0, 1.0], [1.0, 0.0]])


def test_site_port_jacobian_is_the_velocity_map(arm: mujoco.MjModel) -> None:
    """Against the hand formula and against finite differences of the site position."""
    data = mujoco.MjData(arm)
    q = np.array([0.3, 0.9])
    data.qpos[:] = q
    jac = port_jacobian(arm, data, model_ports(arm)["tip"])
    l1, l2 = 0.4, 0.3
    s1, c1, s12, c12 = np.sin(q[0]), np.cos(q[0]), np.sin(q.sum()), np.cos(q.sum())
    hand = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    np.testing.assert_allclose(jac, hand, rtol=1e-12, atol=1e-15)
    fd = np.zeros((2, 2))
    for k in range(2):
        for sign in (1.0, -1.0):
            data.qpos[:] = q
            data.qpos[k] += sign * 1e-6
            mujoco.mj_kinematics(arm, data)
            fd[:, k] += sign * data.site_xpos[0, :2] / 2e-6
    np.testing.assert_allclose(jac, fd, rtol=1e-8)


def test_port_force_generalized_force_is_jacobian_transpose(arm: mujoco.MjModel) -> None:
    """MuJoCo's own mj_applyFT maps a force at the site to J^T F (power F . V = qfrc . qdot)."""
    data = mujoco.MjData(arm)
    data.qpos[:] = [0.3, 0.9]
    mujoco.mj_forward(arm, data)
    jac = port_jacobian(arm, data, model_ports(arm)["tip"])
    force = np.array([2.0, -1.5, 0.0])
    qfrc = np.zeros(arm.nv)
    body = arm.site_bodyid[0]
    mujoco.mj_applyFT(arm, data, force, np.zeros(3), data.site_xpos[0], body, qfrc)
    np.testing.assert_allclose(qfrc, jac.T @ force[:2], rtol=1e-12)
