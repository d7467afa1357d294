"""Rerun recordings read back with rerun.chunk.RrdReader: the series are the run's, the scene is posed by
the recorded joints, the blueprint is there, and files appear complete or not at all."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from teleop.outputs import check_output
from teleop.record import FRAME_RATE
from teleop.record import write_recording as _write
from teleop.scenario import load_scenario
from teleop.sim import SimResult, Simulation
from teleop.summary import summarize
from teleop.system import System, build_system


def run(name: str, *overrides: str) -> tuple[System, SimResult]:
    sys_ = build_system(load_scenario(name, list(overrides)))
    return sys_, Simulation(sys_).run()


def write_recording(path: Path, result: SimResult) -> None:
    """Write through the output layer, as ``teleop run --record`` does."""
    out = check_output(path, "--record")
    assert out is not None
    _write(out, result, "0123456789ab")


def columns(path: Path, entity: str) -> dict[str, object]:
    """The temporal rows of ``entity``: ``time`` (ns) and every data column (as arrays), and its
    static columns (as Python lists)."""
    out: dict[str, object] = {}
    for chunk in RrdReader(path).stream().filter(content=entity).to_chunks():
        if chunk.entity_path != entity:
            continue
        rb = chunk.to_record_batch()
        for name in rb.schema.names:
            if name == "rerun.controls.RowId":
                continue
            col = rb.column(name)
            if name == "time":
                out["time"] = col.cast(pa.int64()).to_numpy()
            elif chunk.is_static:
                out[name] = col.to_pylist()
            else:
                out[name] = np.asarray(col.to_pylist(), dtype=float).reshape(chunk.num_rows, -1)
    return out


def test_energy_series_reads_back_equal_to_the_summary(tmp_path: Path) -> None:
    sys_, r = run("dual-user-peb", "duration=3")
    out = tmp_path / "run.rrd"
    write_recording(out, r)
    summary = summarize(r, sys_.law)
    e = columns(out, "/energy")
    np.testing.assert_array_equal(e["time"], np.arange(r.steps + 1) * 1_000_000)  # ns
    series = e["Scalars:scalars"]
    assert series.shape == (r.steps + 1, 4)
    assert e["SeriesLines:names"] == [["h1", "h2", "e", "total"]]
    total = series[:, 3]
    assert total[-1] == summary["energy"]["final"]
    k = int(np.argmin(total))
    assert total[k] == summary["energy"]["min"] and e["time"][k] * 1e-9 == pytest.approx(
        summary["energy"]["t_min"]
    )
    for i, port in enumerate(r.port_names):
        assert series[-1, i] == summary["ports"][port]["energy_final"]
        assert series[:, i].min() == summary["ports"][port]["energy_min"]
    np.testing.assert_array_equal(series[:, :3], r.energy)
    for entity, attr in (
        ("/position", "position"),
        ("/velocity", "velocity"),
        ("/force", "force"),
        ("/control", "control"),
    ):
        np.testing.assert_array_equal(columns(out, entity)["Scalars:scalars"], getattr(r, attr))
    assert RrdReader(out).blueprints(), "no default blueprint"
    assert [p.name for p in tmp_path.iterdir()] == ["run.rrd"]  # no temporary left behind


def test_scene_bodies_follow_the_recorded_joints(tmp_path: Path) -> None:
    """masses001: each body slides along x from its home position, so its logged translation is the
    home position plus the port displacement; every geom is a box of half size 0.04 m."""
    _, r = run("dual-user-peb", "duration=2")
    out = tmp_path / "scene.rrd"
    write_recording(out, r)
    stride = int(round(1 / (FRAME_RATE * r.dt)))
    frames = np.arange(0, r.steps + 1, stride)
    for body, col, home in (("master1", 0, -0.3), ("master2", 1, 0.0), ("slave", 2, 0.3)):
        tr = columns(out, f"/world/masses/{body}")
        np.testing.assert_array_equal(tr["time"], frames * 1_000_000)
        xyz = tr["Transform3D:translation"]
        np.testing.assert_allclose(xyz[:, 0], r.position[frames, col], atol=1e-6)  # float32 in rerun
        np.testing.assert_allclose(xyz[:, 1], home, atol=1e-7)
        np.testing.assert_allclose(tr["Transform3D:quaternion"], [[0, 0, 0, 1]] * frames.size, atol=1e-7)
    model = r.models[0]
    for g in range(model.ngeom):
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))
        geom = columns(Path(out), f"/world/masses/{body}/geom{g}")
        np.testing.assert_allclose(geom["Boxes3D:half_sizes"], [[[0.04, 0.04, 0.04]]], rtol=1e-6)


def test_every_primitive_and_a_mesh_is_drawn(tmp_path: Path) -> None:
    """The peg slave (boxes and cylinders) plus a capsule, a sphere and a mesh geom: each shows up as
    its rerun archetype with MuJoCo's sizes."""
    _, r = run("two-handed-3dof-fixed", "duration=0.1")
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b")
    body.add_freejoint()
    body.add_geom(name="cap", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[0.02, 0.1, 0])
    body.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03, 0, 0])
    verts = [0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1]
    spec.add_mesh(name="tet", uservert=verts, userface=[0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3])
    body.add_geom(name="mesh", type=mujoco.mjtGeom.mjGEOM_MESH, meshname="tet")
    model = spec.compile()
    extra = SimResult(
        **{**r.__dict__, "models": r.models + (model,), "device_names": r.device_names + ("toy",),
           "qpos": r.qpos + (np.tile(model.qpos0, (r.steps + 1, 1)),)}
    )  # fmt: skip
    out = tmp_path / "prims.rrd"
    write_recording(out, extra)
    cap = columns(out, "/world/toy/b/cap")
    assert cap["Capsules3D:lengths"] == [[pytest.approx(0.2)]]
    assert cap["Capsules3D:radii"] == [[pytest.approx(0.02)]]
    assert columns(out, "/world/toy/b/ball")["Ellipsoids3D:half_sizes"] == [[[pytest.approx(0.03)] * 3]]
    mesh = columns(out, "/world/toy/b/mesh")
    assert len(mesh["Mesh3D:vertex_positions"][0]) == 4
    assert len(mesh["Mesh3D:triangle_indices"][0]) == 4
    assert "Cylinders3D:radii" in columns(out, "/world/peg/peg/geom" + str(int(r.models[1].ngeom) - 1))
    assert "Boxes3D:half_sizes" in columns(out, "/world/peg/peg/peg")


def test_a_diverged_run_is_recorded_up_to_where_it_stopped(tmp_path: Path) -> None:
    _, r = run("two-handed-3dof")
    assert r.diverged
    out = tmp_path / "partial.rrd"
    write_recording(out, r)
    e = columns(out, "/energy")
    assert e["Scalars:scalars"].shape == (r.steps + 1, 4)
    assert e["Scalars:scalars"][-1, 3] == r.total_energy[-1]


def test_a_failed_write_leaves_no_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _, r = run("dual-user-peb", "duration=0.5")
    out = tmp_path / "x.rrd"
    out.write_bytes(b"previous")

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("disk full")

    monkeypatch.setattr("teleop.record._scene", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        write_recording(out, r)
    assert out.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["x.rrd"]


def test_the_recording_id_carries_the_scenario_digest_and_the_status(tmp_path: Path) -> None:
    from teleop.scenario import scenario_digest

    a = load_scenario("dual-user-peb", ["duration=0.2"])
    b = load_scenario("dual-user-peb", ["duration=0.2", "controller.Kv=[2,2,2]"])
    assert scenario_digest(a) == scenario_digest(load_scenario("dual-user-peb", ["duration=0.2"]))
    assert scenario_digest(a) != scenario_digest(b)  # two designs: two recordings in the viewer
    _, r = run("two-handed-3dof")
    assert r.diverged
    out = check_output(tmp_path / "d.rrd", "--record")
    assert out is not None
    _write(out, r, scenario_digest(b))
    rec = RrdReader(tmp_path / "d.rrd").recordings()
    assert any(f"teleop-two-handed-3dof-{scenario_digest(b)}" in str(x) for x in rec), rec
    status = columns(tmp_path / "d.rrd", "/status")
    text = str(status)
    assert "diverged" in text and r.message in text


DELAYED_PEB = (
    "controller.Kp=[100.0,100.0,100.0]",
    "controller.Kv=[1.0,1.0,1.0]",
    "controller.Bd=[1.0,1.0,1.0]",
    "controller.delay=0.08",
    "duration=1.0",
)


def test_guard_series_read_back(tmp_path: Path) -> None:
    """Per-port tanks: /guard/level has one column per port and the total; wave channels:
    /guard/wave/energy and /guard/wave/stored per robot pair, equal to the run's log."""
    _, r = run("dual-user-peb", *DELAYED_PEB, 'guard={type="tank",tanks="port"}')
    out = tmp_path / "tank.rrd"
    write_recording(out, r)
    lv = columns(out, "/guard/level")
    assert lv["SeriesLines:names"] == [["h1", "h2", "e", "total"]]
    np.testing.assert_array_equal(lv["Scalars:scalars"][:, :3], r.guard.levels)
    np.testing.assert_allclose(lv["Scalars:scalars"][:, 3], r.guard.levels.sum(axis=1), rtol=0, atol=1e-15)
    _, r = run("dual-user-peb", *DELAYED_PEB, 'guard={type="wave"}')
    out = tmp_path / "wave.rrd"
    write_recording(out, r)
    for entity, attr in (("/guard/wave/energy", "energy"), ("/guard/wave/stored", "stored")):
        c = columns(out, entity)
        assert c["SeriesLines:names"] == [list(r.wave.channels)]
        np.testing.assert_array_equal(c["Scalars:scalars"], getattr(r.wave, attr))
