"""Locking joints by removing them from an MjSpec copy (analysis/mjcf.py) and linearizing what is left."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.linearize import linearize
from analysis.mjcf import compile_spec, load_spec, lock_joints
from analysis.ports import ModelError, model_ports

MODELS = Path(__file__).parent / "models"
ARM = str(MODELS / "planar_arm.xml")
LOCKING = str(MODELS / "locking.xml")


@settings(max_examples=20, deadline=None)
@given(q1=st.floats(-3.0, 3.0), q2=st.floats(-3.0, 3.0))
def test_welded_at_the_operating_value(q1: float, q2: float) -> None:
    """The locked arm at q2 puts the tip where the full arm at (q1, q2) does."""
    spec = load_spec(ARM)
    full = compile_spec(spec)
    locked = lock_joints(spec, full, np.array([q1, 0.0]), ["j1"])
    data = mujoco.MjData(locked.model)
    data.qpos[:] = [q2]
    mujoco.mj_kinematics(locked.model, data)
    ref = mujoco.MjData(full)
    ref.qpos[:] = [q1, q2]
    mujoco.mj_kinematics(full, ref)
    np.testing.assert_allclose(data.site_xpos, ref.site_xpos, atol=1e-12)
    np.testing.assert_allclose(data.xmat, ref.xmat, atol=1e-12)


def test_lock_in_a_frame_with_euler_angles_and_reference() -> None:
    xml = """<mujoco><compiler angle="degree"/><worldbody>
      <frame pos="0.1 0 0" euler="0 0 30"><body name="l1" pos="0 0 0.2" euler="10 0 0">
        <joint name="a" type="hinge" axis="0 0 1" pos="0.01 0 0" ref="5"/><geom size="0.02"/>
        <body name="l2" pos="0.3 0 0"><joint name="b" type="hinge" axis="0 1 0"/><geom size="0.02"/>
          <site name="s" pos="0.2 0 0"/></body></body></frame></worldbody></mujoco>"""
    spec = load_spec(xml)
    full = compile_spec(spec)
    locked = lock_joints(spec, full, np.array([0.7, 0.0]), ["a"])
    d = mujoco.MjData(locked.model)
    d.qpos[:] = [-0.4]
    mujoco.mj_kinematics(locked.model, d)
    ref = mujoco.MjData(full)
    ref.qpos[:] = [0.7, -0.4]
    mujoco.mj_kinematics(full, ref)
    np.testing.assert_allclose(d.site_xpos, ref.site_xpos, atol=1e-12)


def test_locked_arm_impedance_at_the_tip() -> None:
    """j1 locked at 0.5, port = tip x: Z = (M22 s + b2 + k2/s) / Jx^2 with Jx = -l2 sin(q1 + q2)."""
    lin = linearize(ARM, ["tipx"], qpos={"j1": 0.5, "j2": 0.2}, lock=["j1"])
    assert lin.locked == ("j1",) and lin.lock_method == "removed" and lin.dofs == ("j2",)
    assert set(model_ports(lin.model)) == {"tip", "tipx"}  # "joints" named the removed joint
    m22 = 0.006 + 0.8 * 0.12**2 + 0.004
    jx2 = (0.3 * np.sin(0.7)) ** 2
    np.testing.assert_allclose(lin.port_M, [[m22 / jx2]], rtol=1e-10)
    np.testing.assert_allclose(lin.port_B, [[0.1 / jx2]], rtol=1e-8)
    np.testing.assert_allclose(lin.port_K, [[1.5 / jx2]], rtol=1e-8)
    for route in ("structural", "transition"):
        same = linearize(ARM, ["tipx"], qpos={"j1": 0.5, "j2": 0.2}, lock=["j1"], route=route)
        np.testing.assert_allclose(same.port_M, lin.port_M, rtol=1e-10)


def test_tendons_keyframes_actuators_and_sensors_follow_the_lock() -> None:
    spec = load_spec(LOCKING)
    full = compile_spec(spec)
    q = full.qpos0.copy()
    q[[0, 2]] = [0.3, -0.1]  # j1 at 0.3 and j3 where the tendon equality j1 + 2 j3 = 0.1 puts it
    lk = lock_joints(spec, full, q, ["j1"])
    new = lk.model
    assert lk.locked == ("j1",)
    assert lk.removed_actuators == ("m1",) and lk.removed_sensors == ("p1",)
    assert new.nv == full.nv - 1 and new.nu == 1 and new.nsensor == 0
    np.testing.assert_array_equal(new.key_qpos[0], [0.0, -0.1, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(new.key_ctrl[0], [1.5])
    data, ref = mujoco.MjData(new), mujoco.MjData(full)
    data.qpos[:] = q[lk.qpos]
    ref.qpos[:] = q
    mujoco.mj_forward(new, data)
    mujoco.mj_forward(full, ref)
    # the spring tendon j1 + j2 keeps its force: -60 (0.3 - 0.05) on j2
    np.testing.assert_allclose(data.qfrc_passive, ref.qfrc_passive[lk.dofs], atol=1e-12)
    assert data.qfrc_passive[0] == pytest.approx(-60.0 * 0.25, rel=1e-12)
    # the re-based tendon equality now fixes j3 at -0.1
    eq_rows = data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert np.max(np.abs(data.efc_pos[: data.nefc][eq_rows]), initial=0.0) < 1e-12
    data.qpos[1] = 0.0
    mujoco.mj_forward(new, data)
    assert np.max(np.abs(data.efc_pos[: data.nefc])) == pytest.approx(0.2, rel=1e-12)


def test_lock_through_the_linearization() -> None:
    """Locking j1 at 0.3: j3 is held by the re-based equality; port j2 sees 2 s + 0.1 + 60/s."""
    lin = linearize(LOCKING, ["j2"], qpos={"j1": 0.3}, lock=["j1"])
    np.testing.assert_allclose(lin.qpos[:2], [0.0, -0.1], atol=1e-14)
    w = np.array([0.5, 2.0, 30.0])
    np.testing.assert_allclose(lin.impedance(w)[:, 0, 0], 2.0j * w + 0.1 + 60.0 / (1j * w), rtol=1e-9)
    assert lin.hold[0] == pytest.approx(15.0, rel=1e-12)  # holds the spring tendon's pull


def test_equalities_made_redundant_are_removed() -> None:
    lin = linearize(LOCKING, ["j2"], lock=["hb"])
    assert lin.removed["equalities"] == ("pin",)  # body b is welded to the world: the pin is void
    crank = linearize(str(MODELS / "slider_crank.xml"), ["crank"], qpos={"j1": 0.5}, lock=["xa"])
    assert crank.locked == ("xa", "xb")  # the joint equality x_b = 2 x_a locks x_b too
    assert crank.removed["equalities"] == ("gear",)
    assert crank.dofs == ("j1", "j2", "xs") and crank.form == "rigid"


def test_lock_order_within_a_body_and_bad_names() -> None:
    assert linearize(LOCKING, ["j2"], lock=["k1"]).locked == ("k1",)
    assert linearize(LOCKING, ["j2"], lock=["k1", "k2"]).locked == ("k1", "k2")
    with pytest.raises(ModelError, match="must come before"):
        linearize(LOCKING, ["j2"], lock=["k2"])
    with pytest.raises(ModelError, match="no joint of that name"):
        linearize(LOCKING, ["j2"], lock=["nope"])
    with pytest.raises(ModelError, match="uses the locked joint 'j1'"):
        linearize(LOCKING, ["j1"], lock=["j1"])
    with pytest.raises(ModelError, match="model source"):
        linearize(compile_spec(load_spec(LOCKING)), ["j2"], lock=["j1"])


def test_operating_model_is_the_linearized_model() -> None:
    # the simulator compiles its edited devices through operating_model (no linearization): the very
    # model linearize compiles, locks and puts at the operating point, field by field, on every bundled
    # device (locked joints included), with an armature edit as compile_plan makes
    import mujoco.batch

    from analysis.linearize import operating_model
    from teleop.catalog import list_scenarios
    from teleop.scenario import load_scenario

    seen = set()
    for name, _ in list_scenarios():
        for dev in load_scenario(name).devices:
            key = (dev.model_path, tuple(dev.ports), tuple(dev.lock), tuple(dev.qpos or ()))
            if key in seen:
                continue
            seen.add(key)
            spec = load_spec(dev.model_path)
            spec.joint(spec.joints[-1].name).armature += 0.25
            qpos = np.asarray(dev.qpos, dtype=float) if dev.qpos else None
            lin = linearize(spec, list(dev.ports), qpos=qpos, lock=list(dev.lock))
            model, at = operating_model(spec, qpos=qpos, lock=list(dev.lock))
            assert np.array_equal(at, lin.qpos)
            for f in mujoco.batch.MODEL_FIELDS:
                a, b = (
                    np.asarray(getattr(m.opt if f.startswith("opt.") else m, f.removeprefix("opt.")))
                    for m in (model, lin.model)
                )
                assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), (name, f)
    assert len(seen) >= 4
