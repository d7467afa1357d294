"""The papers' abstract devices: masses001, masters000, masters002 and the peg-in-hole slave of paper 002.

Every expected number comes from the papers (mass matrices), from the brief's geometry (peg and hole
sizes), or from a hand derivation written out next to the assertion (free response of a mass under the
1 kHz implicitfast step, configuration-dependent mass matrix, wedging depth of a tilted peg).
"""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from teleop.peg import StickSlip

ASSETS = Path(__file__).resolve().parents[1] / "assets"
DT = 0.001

MASSES001 = "masses001/masses001.xml"
MASTERS000 = "masters000/masters000.xml"
MASTERS002 = "masters002/masters002.xml"
PEG_HOLE = "peg_slave/peg_in_hole.xml"
PEG_FREE = "peg_slave/peg_free.xml"
MASTERS002_ARC = "masters002/masters002_arc.xml"
ALL_MODELS = [MASSES001, MASTERS000, MASTERS002, MASTERS002_ARC, PEG_HOLE, PEG_FREE]

# Paper 002, eq. (14) and Sec. 6 (ERRATA: the printed M_syx = 1.3 is M_sxz), order (x, y, z).
M_MASTER_002 = np.array([[1.7, 0.0, 0.0], [0.0, 1.9, 0.3], [0.0, 0.3, 1.3]])
M_SLAVE_002 = np.array([[23.0, 5.0, 1.3], [5.0, 5.6, 0.5], [1.3, 0.5, 15.0]])
# The buildable peg slave (peg_in_hole.xml) reads the paper's x as the tip's arc length s = L phi: in joint
# coordinates (phi, y, z) its matrix is S M S with S = diag(L, 1, 1), L = 0.08 m (assets/peg_slave/README.md).
ARC_L = 0.08
S_ARC = np.diag([ARC_L, 1.0, 1.0])

# Peg-in-hole geometry of the brief (m).
PEG_HALF_WIDTH, PEG_LENGTH = 0.010, 0.080
HOLE_HALF_WIDTH, HOLE_DEPTH = 0.0103, 0.040


def load(rel: str) -> mujoco.MjModel:
    """Compile an asset by its path relative to ``assets/``."""
    return mujoco.MjModel.from_xml_path(str(ASSETS / rel))


def ports(model: mujoco.MjModel) -> dict[str, list[str]]:
    """The ``port:NAME`` custom texts of a model, as ``{NAME: data words}``."""
    out = {}
    for i in range(model.ntext):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i)
        adr, size = model.text_adr[i], model.text_size[i]
        data = bytes(model.text_data[adr : adr + size]).rstrip(b"\0").decode()
        if name.startswith("port:"):
            out[name.removeprefix("port:")] = data.split()
    return out


def port_dofs(model: mujoco.MjModel, port: str) -> list[int]:
    """Dof indices of a joint-space port, in the declared order."""
    kind, *joints = ports(model)[port]
    assert kind == "joint"
    return [int(model.joint(j).dofadr[0]) for j in joints]


def mass_matrix(model: mujoco.MjModel, qpos: np.ndarray | None = None) -> np.ndarray:
    """Dense joint-space mass matrix at ``qpos`` (home when omitted)."""
    data = mujoco.MjData(model)
    if qpos is not None:
        data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


def port_mass(model: mujoco.MjModel, port: str, qpos: np.ndarray | None = None) -> np.ndarray:
    """Mass matrix restricted to a port's coordinates, in the port's order."""
    idx = port_dofs(model, port)
    return mass_matrix(model, qpos)[np.ix_(idx, idx)]


# ----------------------------------------------------------------------------------------- conventions


@pytest.mark.parametrize("rel", ALL_MODELS)
def test_common_conventions(rel: str) -> None:
    model = load(rel)
    assert model.opt.timestep == DT
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # the papers' devices are pure masses; the buildable peg slave feels gravity (its loop compensates it)
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, -9.81] if rel == PEG_HOLE else 0.0)
    # every joint is actuated by a motor of the same name, gear 1, on that joint
    assert model.nu == model.njnt
    for j in range(model.njnt):
        name = model.joint(j).name
        act = model.actuator(name)
        assert act.trntype[0] == mujoco.mjtTrn.mjTRN_JOINT and act.trnid[0] == j
        assert act.gear[0] == 1.0
        assert act.dyntype[0] == mujoco.mjtDyn.mjDYN_NONE and act.biastype[0] == mujoco.mjtBias.mjBIAS_NONE
    # ports name existing joints
    for words in ports(model).values():
        assert words[0] == "joint" and len(words) > 1
        for j in words[1:]:
            model.joint(j)


@pytest.mark.parametrize(
    ("rel", "names"),
    [
        (MASSES001, {"h1", "h2", "e"}),
        (MASTERS000, {"h1", "h2", "h3"}),
        (MASTERS002, {"m1", "m2", "master"}),
        (PEG_HOLE, {"slave", "phi", "yz"}),
        (PEG_FREE, {"slave", "phi", "yz"}),
    ],
)
def test_port_names(rel: str, names: set[str]) -> None:
    assert set(ports(load(rel))) == names


# ------------------------------------------------------------------------------------------ pure masses


@pytest.mark.parametrize(
    ("rel", "port_masses"),
    [
        (MASSES001, {"h1": 0.7, "h2": 0.9, "e": 0.5}),  # paper 001, Sec. 6
        (MASTERS000, {"h1": 1.6, "h2": 1.6, "h3": 1.6}),  # paper 000, Sec. 5
    ],
)
def test_pure_mass_matrix(rel: str, port_masses: dict[str, float]) -> None:
    model = load(rel)
    names = list(port_masses)
    idx = [port_dofs(model, n)[0] for n in names]
    assert sorted(idx) == list(range(model.nv))
    full = mass_matrix(model)[np.ix_(idx, idx)]
    np.testing.assert_allclose(full, np.diag([port_masses[n] for n in names]), rtol=0, atol=1e-12)
    # configuration independent
    rng = np.random.default_rng(0)
    full = mass_matrix(model, rng.uniform(-1, 1, model.nq))[np.ix_(idx, idx)]
    np.testing.assert_allclose(full, np.diag([port_masses[n] for n in names]), rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("rel", "port_masses"),
    [(MASSES001, {"h1": 0.7, "h2": 0.9, "e": 0.5}), (MASTERS000, {"h1": 1.6, "h2": 1.6, "h3": 1.6})],
)
def test_pure_mass_free_response(rel: str, port_masses: dict[str, float]) -> None:
    """Constant force F on a free mass under semi-implicit Euler (v += h F/m; q += h v), N steps:
    v_N = N h F/m and q_N = h^2 F/m N (N + 1) / 2 — exact, so no damping, armature or gravity hides."""
    model = load(rel)
    data = mujoco.MjData(model)
    force = {"h1": 1.0, "h2": -2.0, "e": 0.5, "h3": 3.0}
    for name in port_masses:
        (joint,) = ports(model)[name][1:]
        data.actuator(joint).ctrl[0] = force[name]
    n = 1000
    for _ in range(n):
        mujoco.mj_step(model, data)
    for name, mass in port_masses.items():
        (joint,) = ports(model)[name][1:]
        acc = force[name] / mass
        assert data.joint(joint).qvel[0] == pytest.approx(n * DT * acc, rel=1e-12)
        assert data.joint(joint).qpos[0] == pytest.approx(DT**2 * acc * n * (n + 1) / 2, rel=1e-12)


# -------------------------------------------------------------------------------------- paper 002 masters


def test_masters002_mass_matrix() -> None:
    model = load(MASTERS002)
    assert port_dofs(model, "master") == port_dofs(model, "m1") + port_dofs(model, "m2")
    np.testing.assert_allclose(port_mass(model, "master"), M_MASTER_002, rtol=0, atol=1e-9)
    assert model.joint(ports(model)["m1"][1]).type[0] == mujoco.mjtJoint.mjJNT_HINGE  # x is a rotation
    rng = np.random.default_rng(1)
    for _ in range(5):  # constant: only slides and a balanced hinge
        qpos = rng.uniform(-3, 3, model.nq)
        np.testing.assert_allclose(port_mass(model, "master", qpos), M_MASTER_002, rtol=0, atol=1e-9)


# ------------------------------------------------------------------------------------- paper 002 slave


@pytest.mark.parametrize(
    ("rel", "expected"), [(PEG_HOLE, S_ARC @ M_SLAVE_002 @ S_ARC), (PEG_FREE, M_SLAVE_002)]
)
def test_peg_slave_mass_matrix_home(rel: str, expected: np.ndarray) -> None:
    model = load(rel)
    np.testing.assert_allclose(port_mass(model, "slave"), expected, rtol=0, atol=1e-9)
    slave = port_dofs(model, "slave")
    assert port_dofs(model, "phi") == slave[:1] and port_dofs(model, "yz") == slave[1:]


def test_peg_slave_mass_matrix_away_from_home() -> None:
    """Derived in assets/peg_slave/README.md: with the peg mass m_p = 5 kg whose COM sits at
    r = (r_y, r_z) = (0.26, -10.74/sqrt(120)) m from the wrist hinge (axis +x), and slide axes
    a_y = (sqrt(120), 1)/11, a_z = (0, 1) in the (y, z) plane,
    M_phi,y = m_p a_y . R(phi) u and M_phi,z = m_p a_z . R(phi) u with u = (-r_z, r_y); the rest is
    constant."""
    model = load(PEG_FREE)
    m_p, r_y, r_z = 5.0, 0.26, -10.74 / np.sqrt(120.0)
    a_y, a_z = np.array([np.sqrt(120.0), 1.0]) / 11.0, np.array([0.0, 1.0])
    u = np.array([-r_z, r_y])
    jphi, jy, jz = (int(model.joint(n).qposadr[0]) for n in ("slave_phi", "slave_y", "slave_z"))
    for phi, y, z in [(0.4, 0.01, -0.02), (-1.2, -0.3, 0.5), (np.pi, 0.0, 0.0)]:
        qpos = np.zeros(model.nq)
        qpos[[jphi, jy, jz]] = phi, y, z
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        expected = M_SLAVE_002.copy()
        expected[0, 1] = expected[1, 0] = m_p * a_y @ rot @ u
        expected[0, 2] = expected[2, 0] = m_p * a_z @ rot @ u
        np.testing.assert_allclose(port_mass(model, "slave", qpos), expected, rtol=0, atol=1e-9)


def test_buildable_peg_slave_is_plausible() -> None:
    """The arc-length reading (README): the wrist body (5 kg) has its centre of mass within 0.1 m of the
    hinge (the coupling M_phi,y = 5 L needs at least M_phi,y / m_p = 0.08 m), a positive-definite
    inertia, and the phi motor (2 N m) accelerates the peg at >= 10 rad/s^2. At three poses the matrix is
    S M(phi) S of the paper's structure with u = (-r_z, r_y) the centre of mass scaled by L."""
    model = load(PEG_HOLE)
    peg = model.body("peg")
    assert peg.mass[0] == 5.0
    com = peg.ipos[1:]
    assert 0.08 <= np.hypot(*com) <= 0.1
    assert np.all(peg.inertia > 0)
    inertia = port_mass(model, "slave")[0, 0]
    assert inertia == pytest.approx(23.0 * ARC_L**2, abs=1e-12)
    assert 2.0 / inertia >= 10.0
    a_y, a_z = np.array([np.sqrt(120.0), 1.0]) / 11.0, np.array([0.0, 1.0])
    u = np.array([-com[1], com[0]])
    jphi, jy, jz = (int(model.joint(n).qposadr[0]) for n in ("slave_phi", "slave_y", "slave_z"))
    for phi in (0.3, -0.7, 2.0):
        qpos = np.zeros(model.nq)
        qpos[jphi] = phi
        rot = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        expected = S_ARC @ M_SLAVE_002 @ S_ARC
        expected[0, 1] = expected[1, 0] = 5.0 * a_y @ rot @ u
        expected[0, 2] = expected[2, 0] = 5.0 * a_z @ rot @ u
        np.testing.assert_allclose(port_mass(model, "slave", qpos), expected, rtol=0, atol=1e-9)


def test_masters002_arc_is_the_paper_masters_in_arc_length() -> None:
    """masters002_arc.xml: master 1 a knob of 1.7 L^2 kg m^2 (handle at L), master 2 unchanged."""
    model = load(MASTERS002_ARC)
    S = np.diag([ARC_L, 1.0, 1.0])
    np.testing.assert_allclose(port_mass(model, "master"), S @ M_MASTER_002 @ S, rtol=0, atol=1e-12)


def _geom_box_extent(model: mujoco.MjModel, name: str) -> tuple[np.ndarray, np.ndarray]:
    geom = model.geom(name)
    return geom.pos - geom.size, geom.pos + geom.size


def test_peg_fixture_geometry_and_contact_options() -> None:
    model = load(PEG_HOLE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    peg = model.geom("peg")
    np.testing.assert_allclose(2 * peg.size[1:], [2 * PEG_HALF_WIDTH, PEG_LENGTH], atol=1e-12)
    tip, mouth = data.site("peg_tip").xpos, data.site("hole_mouth").xpos
    np.testing.assert_allclose(tip[:2], mouth[:2], atol=1e-12)  # aligned above the hole at home
    # slot: inner faces, depth, rounded edges (capsules tangent to the inner face and to the top face)
    lo_l, hi_l = _geom_box_extent(model, "wall_left_low")
    lo_r, hi_r = _geom_box_extent(model, "wall_right_low")
    lo_f, hi_f = _geom_box_extent(model, "floor")
    assert lo_r[1] - hi_l[1] == pytest.approx(2 * HOLE_HALF_WIDTH, abs=1e-12)
    assert mouth[2] - hi_f[2] == pytest.approx(HOLE_DEPTH, abs=1e-12)
    for side, sign in (("left", -1.0), ("right", 1.0)):
        edge = model.geom(f"edge_{side}")
        radius = edge.size[0]
        assert 0.001 <= radius <= 0.002
        assert edge.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
        assert sign * edge.pos[1] - radius == pytest.approx(HOLE_HALF_WIDTH, abs=1e-12)
        lo_t, hi_t = _geom_box_extent(model, f"wall_{side}_top")
        assert hi_t[2] == pytest.approx(mouth[2], abs=1e-12)
        assert edge.pos[2] + radius == pytest.approx(mouth[2], abs=1e-12)
        assert min(abs(lo_t[1]), abs(hi_t[1])) == pytest.approx(HOLE_HALF_WIDTH + radius, abs=1e-12)
    # contacts: peg vs fixture only, by explicit pairs
    np.testing.assert_array_equal(model.geom_contype, 0)
    np.testing.assert_array_equal(model.geom_conaffinity, 0)
    fixture = {i for i in range(model.ngeom) if model.geom_bodyid[i] == 0}
    assert len(fixture) == model.npair == 7
    pairs = {frozenset((int(a), int(b))) for a, b in zip(model.pair_geom1, model.pair_geom2, strict=True)}
    assert pairs == {frozenset((peg.id, g)) for g in fixture}
    np.testing.assert_allclose(model.pair_friction[:, :2], 0.3)
    assert np.all(model.pair_dim == 3)
    np.testing.assert_allclose(model.pair_solref, np.tile([0.01, 1.0], (7, 1)))  # 10 dt, critical damping
    np.testing.assert_allclose(model.pair_solreffriction, np.tile([1.2, 1.0], (7, 1)))  # README
    np.testing.assert_allclose(model.pair_solimp[:, :3], np.tile([0.95, 0.99, 0.0005], (7, 1)))
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == 1000.0  # friction stiff against the soft friction reference (README)
    ranges = {model.actuator(n).name: tuple(model.actuator(n).ctrlrange) for n in range(model.nu)}
    # z carries the carriages' and the wrist's weight, 14.5 kg x 9.81 = 142 N (README)
    assert ranges == {"slave_phi": (-2.0, 2.0), "slave_y": (-50.0, 50.0), "slave_z": (-300.0, 300.0)}
    assert np.all(model.actuator_ctrllimited == 1)


def _push_peg(
    wrist_y: float, phi: float, kp_phi: float = 200.0, kd_phi: float = 4.0, seconds: float = 4.0
) -> dict[str, float]:
    """Hold y softly (200 N/m) and phi stiffly (200 N m/rad on 0.147 kg m^2), drive z down at 20 mm/s
    with at most 20 N; the contact friction scheduled by slip as in the task (teleop.peg.StickSlip).

    Returns the final tip position, phi, the largest penetration, the number of MuJoCo warnings and
    the tip's and phi's motion over the last 2 s."""
    model = load(PEG_HOLE)
    model.opt.gravity[:] = 0.0  # compensated, as in the loop (hardware.gravity_compensation)
    data = mujoco.MjData(model)
    friction = StickSlip(model, data)
    friction.reset()
    last = int((seconds - 2.0) / DT)
    tip_z, phis = [], []
    jphi, jy, jz = (int(model.joint(n).qposadr[0]) for n in ("slave_phi", "slave_y", "slave_z"))
    cos_tilt = np.sqrt(120.0) / 11.0  # the y slide moves the wrist along (cos, sin) of 5.2 deg
    data.qpos[jy], data.qpos[jphi] = wrist_y / cos_tilt, phi
    y_ref = data.qpos[jy]
    peg = model.geom("peg").id
    penetration, foreign = 0.0, 0
    for _ in range(int(seconds / DT)):
        z_ref = -0.02 * data.time
        data.ctrl[0] = kp_phi * (phi - data.qpos[jphi]) - kd_phi * data.qvel[jphi]
        data.ctrl[1] = 200.0 * (y_ref - data.qpos[jy]) - 40.0 * data.qvel[jy]
        data.ctrl[2] = np.clip(2000.0 * (z_ref - data.qpos[jz]) - 200.0 * data.qvel[jz], -20.0, 20.0)
        friction.update()
        mujoco.mj_step(model, data)
        if _ >= last:
            tip_z.append(float(data.site("peg_tip").xpos[2]))
            phis.append(float(data.qpos[jphi]))
        if data.ncon:
            con = data.contact[: data.ncon]
            penetration = max(penetration, -float(con.dist.min()))
            foreign += int(np.sum((con.geom1 != peg) & (con.geom2 != peg)))
    tip = data.site("peg_tip").xpos
    return {
        "tip_y": float(tip[1]),
        "tip_z": float(tip[2]),
        "phi": float(data.qpos[jphi]),
        "speed": float(np.abs(data.qvel).max()),
        "penetration": penetration,
        "foreign": foreign,
        "warnings": sum(int(w.number) for w in data.warning),
        "creep": float(np.ptp(tip_z)),
        "turn": float(np.ptp(phis)),
    }


@pytest.mark.parametrize("offset", [0.0, 0.001, -0.001])
def test_peg_inserts_to_the_bottom(offset: float) -> None:
    out = _push_peg(offset, 0.0)
    assert out["warnings"] == 0 and out["foreign"] == 0
    assert out["penetration"] <= 1e-4
    assert out["tip_z"] == pytest.approx(-HOLE_DEPTH, abs=1e-4)  # resting on the floor
    assert abs(out["tip_y"]) <= HOLE_HALF_WIDTH - PEG_HALF_WIDTH + 1e-4  # inside the clearance
    assert abs(out["phi"]) < np.radians(0.05)


def test_peg_misaligned_wedges_in_the_mouth() -> None:
    """3 deg tilt, tip centred over the hole, pushed with 20 N. The tilted peg fits until its lower corner
    touches one wall (tip_y = w - a cos t) and its opposite face touches the other wall's rounded edge
    (circle centre (-(w + R), -R), radius R): n . (c - p) = R with face normal n = (-cos t, -sin t) and p
    its lower corner gives tip_z = [R (1 - cos t - sin t) - 2 cos t (w - a cos t) + a sin^2 t] / sin t,
    far above the 40 mm bottom. While it slides in (the soft friction reference of a sliding contact)
    the wedge's moments turn the peg against the 200 N m/rad servo, so the angle it ends at is the one
    the formula takes; there it is stuck (within the 1 / tan t amplification of the contact penetration:
    1.5 mm)."""
    tilt = np.radians(3.0)
    out = _push_peg(-PEG_LENGTH * np.sin(tilt), tilt)
    assert out["warnings"] == 0 and out["foreign"] == 0
    assert out["penetration"] <= 1e-4
    assert out["speed"] < 1e-3  # stuck although z keeps pushing with 20 N
    assert np.radians(1.0) < out["phi"] < tilt  # turned by the wedge, still tilted
    t, a, w, r = out["phi"], PEG_HALF_WIDTH, HOLE_HALF_WIDTH, 0.0015
    s, c = np.sin(t), np.cos(t)
    assert out["tip_y"] == pytest.approx(w - a * c, abs=5e-5)
    wedge_z = (r * (1 - c - s) - 2 * c * (w - a * c) + a * s * s) / s
    assert out["tip_z"] == pytest.approx(wedge_z, abs=1.5e-3)
    assert out["tip_z"] > -0.75 * HOLE_DEPTH


def test_a_wedged_peg_does_not_creep() -> None:
    """The wedge above, pushed for 6 s: over the last 2 s the tip moves less than MuJoCo's soft friction
    lets a stuck contact slip. With the stiff reference of a stuck contact (solreffriction tau = 0.02 s:
    b = 2 / (d_max tau) = 101 1/s) the friction row keeps ``a_t = (R a_0 + A a_ref) / (A + R)``, so
    the slip settles at ``v = (R / A) a_0 / b`` with ``R / A = (1 - d) / (d impratio) = 0.01 / (0.99 x
    1000)`` and ``a_0`` at most the 20 N push on the 15 kg z axis, 1.33 m/s^2: 1.3e-7 m/s, 0.27 um in
    2 s (bound: twice that). With the soft reference kept (no schedule), the same wedge crept 121 um
    in those 2 s."""
    tilt = np.radians(3.0)
    out = _push_peg(-PEG_LENGTH * np.sin(tilt), tilt, seconds=6.0)
    b = 2.0 / (0.99 * 0.02)
    v = (1.0 - 0.99) / (0.99 * 1000.0) * (20.0 / 15.0) / b
    assert out["creep"] < 2.0 * v * 2.0
    assert out["turn"] < 2.0 * v * 2.0 / PEG_LENGTH  # nor turns (the same slip at the wrist's lever)
    assert out["tip_z"] > -0.75 * HOLE_DEPTH


def test_peg_misaligned_off_centre_caught_on_the_edge() -> None:
    """3 deg tilt with the wrist over the hole: the peg's bottom face, tilted by t, comes down on the
    rounded edge (centre (w + R, -R)) of the far wall: (sin t, -cos t) . (c - tip) = R gives
    tip_z = -R + (R - sin t (w + R - tip_y)) / cos t, i.e. the peg stops at the mouth."""
    tilt = np.radians(3.0)
    out = _push_peg(0.0, tilt)
    assert out["warnings"] == 0 and out["foreign"] == 0
    assert out["penetration"] <= 1e-4
    assert out["speed"] < 1e-3
    t, w, r = out["phi"], HOLE_HALF_WIDTH, 0.0015
    edge_z = -r + (r - np.sin(t) * (w + r - out["tip_y"])) / np.cos(t)
    assert out["tip_z"] == pytest.approx(edge_z, abs=0.05e-3)
    assert out["tip_z"] > -1e-3


def _slide_press(press: float, speed: float, seconds: float = 1.5) -> dict[str, float]:
    """The tip flat on the right wall's top face (z = 0), pressed down by ``press`` (N, on the z joint)
    while the y joint slides it at ``speed`` (m/s of tip y) under a 150 N/m, 40 N s/m servo, phi held
    by the scenario's 1.28 N m/rad, 0.32 N m s/rad. Sliding starts at 0.3 s; the statistics are over
    0.4 s .. the end: the share of steps whose summed normal contact force (``mj_contactForce``) is
    positive, its largest value, and the largest contact penetration."""
    model = load(PEG_HOLE)
    model.opt.gravity[:] = 0.0  # compensated, as in the loop (hardware.gravity_compensation)
    data = mujoco.MjData(model)
    jphi, jy, jz = (int(model.joint(n).qposadr[0]) for n in ("slave_phi", "slave_y", "slave_z"))
    cos_a = np.sqrt(120.0) / 11.0
    y0 = 0.024 / cos_a  # tip at world y = 24 mm: the bottom face spans 14..34 mm on the 11.8..50.3 mm top
    data.qpos[jy] = y0
    data.qpos[jz] = -0.01 - y0 / 11.0 + 1e-5  # 10 um above the face
    f6 = np.zeros(6)
    steps = int(seconds / DT)
    normal = np.zeros(steps)
    depth = 0.0
    friction = StickSlip(model, data)
    friction.reset()
    for k in range(steps):
        t = k * DT
        y_ref = y0 + speed * max(t - 0.3, 0.0) / cos_a
        v_ref = speed / cos_a if t > 0.3 else 0.0
        data.qfrc_applied[jz] = -press
        data.qfrc_applied[jy] = 150.0 * (y_ref - data.qpos[jy]) + 40.0 * (v_ref - data.qvel[jy])
        data.qfrc_applied[jphi] = -1.28 * data.qpos[jphi] - 0.32 * data.qvel[jphi]
        friction.update()
        mujoco.mj_step(model, data)
        for i in range(data.ncon):
            mujoco.mj_contactForce(model, data, i, f6)
            normal[k] += f6[0]
            depth = max(depth, -float(data.contact[i].dist))
    window = normal[int(0.4 / DT) :]
    return {
        "in_contact": float(np.mean(window > 0.0)),
        "peak": float(window.max()),
        "mean": float(window.mean()),
        "penetration": depth,
        "warnings": sum(int(w.number) for w in data.warning),
    }


@pytest.mark.parametrize(
    "press, speed, share",
    [(2.0, 0.014, 0.95), (2.0, 0.005, 0.99), (5.0, 0.005, 0.99), (5.0, 0.014, 0.99), (5.0, 0.02, 0.99)],
)
def test_sliding_press_keeps_contact(press: float, speed: float, share: float) -> None:
    """A press sliding 14 mm along the top face stays in contact (2 N at 14 mm/s: > 95 % of the steps; it
    was 9 % with the earlier solref 0.004 and the default friction reference, with one-step impulses up
    to 48 N; > 99 % at 5 N up to 20 mm/s and at 2 N at 5 mm/s). Without impulses the normal force stays
    near the press: its mean is the press (force balance on the z joint, whose only other load is the
    contact) and its peak below 1.5 times the press. Lighter and faster presses hop more (README: 1 N at
    14 mm/s 91 %, 0.5 N at 30 mm/s 59 %: MuJoCo's convex friction model turns sliding into normal
    separation in proportion to the sliding speed)."""
    out = _slide_press(press, speed, 0.4 + 0.014 / speed)
    assert out["warnings"] == 0
    assert out["in_contact"] > share
    assert out["mean"] == pytest.approx(press, rel=0.05)
    assert out["peak"] < 1.5 * press
    assert out["penetration"] < 1e-4
