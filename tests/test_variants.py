"""analysis.variants: variant declarations, joint removal, closed-chain coordinates (synthetic models)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from analysis.ports import ModelError
from analysis.variants import (
    assemble,
    coordinate_basis,
    derive_variant,
    lock_joints,
    reduced_mass_matrix,
    variants,
)

PHANTOM = Path(__file__).resolve().parent.parent / "assets" / "phantom" / "model.xml"

CHAIN = """
<mujoco model="chain">
  <compiler angle="radian" inertiafromgeom="false"/>
  <worldbody>
    <site name="s0" pos="0.4 0 0"/>
    <body name="b1">
      <joint name="j1" axis="0 0 1"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
      <site name="s1" pos="0.2 0 0"/>
      <body name="b2" pos="0.2 0 0">
        <joint name="j2" axis="0 0 1"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
        <site name="s2" pos="0.1 0 0"/>
        <body name="b3" pos="0.2 0 0">
          <joint name="j3" type="slide" axis="1 0 0"/>
          <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
        </body>
      </body>
    </body>
    <body name="free">
      <joint name="j4" axis="0 1 0"/>
      <inertial pos="0 0 0" mass="1" diaginertia="1e-3 1e-3 1e-3"/>
    </body>
  </worldbody>
  <tendon>
    <fixed name="t12"><joint joint="j1" coef="1"/><joint joint="j2" coef="2"/></fixed>
    <fixed name="t3"><joint joint="j3" coef="1"/></fixed>
  </tendon>
  <equality>
    <joint name="e32" joint1="j3" joint2="j2" polycoef="0.05 0.5 0 0 0"/>
    <connect name="c12" body1="b1" body2="b2" anchor="0.2 0 0"/>
    <weld name="w2world" site1="s2" site2="s0"/>
  </equality>
  <actuator>
    <motor name="a1" joint="j1"/>
    <general name="a2" joint="j2" dyntype="filter" dynprm="0.1"/>
    <motor name="at" tendon="t3"/>
    <motor name="a4" joint="j4"/>
  </actuator>
  <sensor>
    <jointpos name="p2" joint="j2"/>
    <actuatorfrc name="f2" actuator="a2"/>
    <tendonpos name="l3" tendon="t3"/>
    <jointpos name="p1" joint="j1"/>
  </sensor>
  <keyframe>
    <key name="k" qpos="1 2 3 4" qvel="5 6 7 8" ctrl="9 10 11 12" act="13"/>
  </keyframe>
  <custom>
    <text name="port:p1" data="joint j1"/>
    <text name="port:p12" data="joint j1 j2"/>
    <text name="port:tip" data="site s2 x y"/>
    <text name="variant:small" data="lock j2 j3; ports p1"/>
  </custom>
</mujoco>
"""


def chain() -> mujoco.MjSpec:
    return mujoco.MjSpec.from_string(CHAIN)


def names(model: mujoco.MjModel, obj: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, obj, i) for i in range(count)]


def test_variants_parse_and_reject() -> None:
    assert variants(chain())["small"].lock == ("j2", "j3")
    assert variants(chain())["small"].ports == ("p1",)
    for bad in ("ports p1", "lock j2; lock j3", "lock j2; keep p1", "lock"):
        spec = chain()
        spec.text("variant:small").data = bad
        with pytest.raises(ModelError):
            variants(spec)


def test_lock_removes_what_the_joints_carry() -> None:
    spec = chain()
    model = lock_joints(spec, ["j2", "j3"]).compile()
    assert names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == ["j1", "j4"]
    assert names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu) == ["a1", "a4"]
    assert names(model, mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor) == ["p1"]
    assert names(model, mujoco.mjtObj.mjOBJ_TENDON, model.ntendon) == ["t12"]
    np.testing.assert_array_equal(model.wrap_prm[: model.nwrap], [1.0])  # j2's term dropped from t12
    # the connect b1-b2 is now inside one rigid body; the weld of b2 to the world still binds j1
    assert names(model, mujoco.mjtObj.mjOBJ_EQUALITY, model.neq) == ["w2world"]
    # keyframe entries of j2, j3 (qpos, qvel), of a2 and at (ctrl) and of a2's filter state (act) dropped
    np.testing.assert_array_equal(model.key_qpos[0], [1, 4])
    np.testing.assert_array_equal(model.key_qvel[0], [5, 8])
    np.testing.assert_array_equal(model.key_ctrl[0], [9, 12])
    assert model.na == 0
    texts = names(model, mujoco.mjtObj.mjOBJ_TEXT, model.ntext)
    assert texts == ["port:p1", "port:tip"]  # p12 names j2; variant texts are dropped
    assert len(spec.joints) == 4  # the input is left alone


def test_lock_follows_joint_equalities() -> None:
    """e32 couples j3 to j2: removing either one removes both (welded at qpos0), and e32 goes with them."""
    spec = chain()
    for name in ("c12", "w2world"):
        spec.delete(spec.equality(name))
    for lock in (["j2"], ["j3"]):
        model = lock_joints(spec, lock).compile()
        assert names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt) == ["j1", "j4"]
        assert model.neq == 0
        np.testing.assert_allclose(model.body("b3").pos, [0.2, 0.0, 0.0], atol=1e-15)
        data = mujoco.MjData(model)
        assert assemble(model, data, {"j1": 0.3, "j4": -0.2}) == 0.0
        assert data.qpos.tolist() == [0.3, -0.2]


def test_lock_refusals() -> None:
    unnamed = chain()
    unnamed.tendon("t12").name = ""
    with pytest.raises(ModelError, match="unnamed fixed tendon"):
        lock_joints(unnamed, ["j2"])  # its springlength could not be re-based by name
    with pytest.raises(ModelError, match="no joint of that name"):
        lock_joints(chain(), ["nope"])
    with pytest.raises(ModelError, match="names a locked joint"):
        lock_joints(chain(), ["j2", "j3"], keep_ports=["p12"])
    with pytest.raises(ModelError, match="unknown ports"):
        lock_joints(chain(), ["j2", "j3"], keep_ports=["nope"])
    with pytest.raises(ModelError, match="no variant"):
        derive_variant(chain(), "nope")


def test_derive_variant_keeps_only_the_listed_ports() -> None:
    model = derive_variant(chain(), "small").compile()
    assert names(model, mujoco.mjtObj.mjOBJ_TEXT, model.ntext) == ["port:p1"]
    assert bytes(model.names).split(b"\0")[0] == b"chain_small"


def phantom_closed_by_connect() -> mujoco.MjModel:
    """The Phantom with its tendon closures replaced by one connect at the coupler pin."""
    spec = mujoco.MjSpec.from_file(str(PHANTOM))
    for eq in list(spec.equalities):
        spec.delete(eq)
    pin = spec.add_equality(type=mujoco.mjtEq.mjEQ_CONNECT, objtype=mujoco.mjtObj.mjOBJ_SITE)
    pin.name1, pin.name2 = "coupler_end", "coupler_pin"
    return spec.compile()


def test_assemble_and_reduce_a_nonlinear_closure() -> None:
    """A connect closure (nonlinear, one redundant row) gives the same chain as the linear closures."""
    connect = phantom_closed_by_connect()
    linear = mujoco.MjModel.from_xml_path(str(PHANTOM))
    coords = ("q1", "q2", "q3")
    for q in ([0.0, 0.0, 0.0], [0.3, 0.9, -0.2], [-0.5, -0.2, 0.8]):
        target = dict(zip(coords, q, strict=True))
        d_connect, d_linear = mujoco.MjData(connect), mujoco.MjData(linear)
        d_connect.joint("p_elbow").qpos = q[2] - q[1] + 0.2  # a guess on the parallelogram branch
        d_connect.joint("p_coupler").qpos = q[1] - q[2] - 0.2
        assert assemble(connect, d_connect, target) < 1e-12
        assemble(linear, d_linear, target)
        assert d_connect.joint("p_elbow").qpos[0] == pytest.approx(q[2] - q[1], abs=1e-10)
        np.testing.assert_allclose(
            coordinate_basis(connect, d_connect, coords),
            coordinate_basis(linear, d_linear, coords),
            atol=1e-9,
        )
        np.testing.assert_allclose(
            reduced_mass_matrix(connect, d_connect, coords),
            reduced_mass_matrix(linear, d_linear, coords),
            rtol=1e-9,
            atol=1e-15,
        )


def test_coordinate_basis_needs_a_complete_independent_set() -> None:
    model = mujoco.MjModel.from_xml_path(str(PHANTOM))
    data = mujoco.MjData(model)
    assemble(model, data, {"q1": 0.0, "q2": 0.0, "q3": 0.0})
    with pytest.raises(ModelError, match="do not parameterize"):
        coordinate_basis(model, data, ["q1", "q2"])  # q3 left out
    with pytest.raises(ModelError, match="do not parameterize"):
        coordinate_basis(model, data, ["q1", "p_elbow", "p_coupler"])  # p_coupler = -p_elbow
    with pytest.raises(ModelError, match="not a hinge or slide"):
        coordinate_basis(model, data, ["q1", "q2", "tip"])
    basis = coordinate_basis(model, data, ["q1", "q2", "p_elbow"])  # another valid choice: q3 = q2 + p_elbow
    np.testing.assert_allclose(basis[model.joint("q3").dofadr[0]], [0.0, 1.0, 1.0], atol=1e-12)
