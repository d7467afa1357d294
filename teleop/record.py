"""Rerun recordings of a run (``teleop run --record out.rrd``), rerun-sdk 0.41.

Everything is logged in columns (``send_columns``), one call per entity, after the run:

* time series on the ``time`` timeline, every step: ``/energy`` (J; one series per port, then
  ``total``), ``/position``, ``/velocity``, ``/force`` (the port force ``F``, applied *to* the robot,
  held over each step) and ``/control`` (the controller force ``U``), one series per port DOF named
  by its label. One entity per quantity keeps the recording cheap: a column of ``n`` scalars per
  step costs little more than one scalar, while every entity row carries its own time and row id;
* the 3D scene under ``/world/<device>``: every MuJoCo geom as its primitive (box, sphere and
  ellipsoid, capsule, cylinder, plane as a thin box) or as a triangle mesh (meshes, height fields),
  static in its body's frame (SDF geoms and fully transparent ones are skipped); each body's pose
  (``Transform3D`` columns) at :data:`FRAME_RATE` Hz of simulated time, from forward kinematics of
  the recorded joint positions. Devices are placed side by side along ``x`` (``/world/<device>``
  carries the offset);
* with a run-time guard (:mod:`teleop.sim.guard`): ``/guard/energy`` (the law's observed energy per
  port, then ``total``), ``/guard/dissipated`` (per port, then ``total``), ``/guard/damping`` (the
  added damping per port, TDPA; the refused fraction of the force, tank), ``/guard/refused`` (the
  force the guard added or withheld, per DOF) and, for a tank, ``/guard/level`` (J; with per-port
  budgets — the per-channel TDPA, per-port tanks — one column per port, then ``total``);
  with wave channels, ``/guard/wave/energy`` and ``/guard/wave/stored`` (per robot pair, the
  energy the couplings put into the channel and the energy in transit, J);
* with hardware effects (:mod:`teleop.sim.hardware`): ``/actuators/demand`` and
  ``/actuators/torque`` (per motor joint, N m or N) and ``/actuators/time_saturated`` (the running
  time spent saturated, s; its last value is the summary's);
* ``/status``: the run's status (``completed``, ``diverged`` or ``interrupted``, with its message),
  static, and the stop as a ``TextLog`` at the stop time when the run did not complete;
* a default blueprint: the 3D view beside the energy and position plots.

The recording id is ``teleop-<scenario>-<digest>``, the digest a hash of the scenario after
overrides (:func:`teleop.scenario.scenario_digest`), so two designs never merge in the viewer. The
file is written through :mod:`teleop.outputs` (atomically onto a regular file or a new path,
streamed to a device or FIFO).
"""

from __future__ import annotations

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from teleop.outputs import Output
from teleop.sim import SimResult

__all__ = ["FRAME_RATE", "blueprint", "write_recording"]

FRAME_RATE = 60.0
"""Body poses per second of simulated time (every ``round(1 / (FRAME_RATE dt))`` steps)."""

_G = mujoco.mjtGeom


def blueprint() -> rrb.Blueprint:
    """The default layout: the scene on the left, energy over position plots on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="/world", name="scene"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/energy", name="energy (J)"),
                rrb.TimeSeriesView(origin="/position", name="port position"),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def _times(t: np.ndarray) -> rr.TimeColumn:
    """The ``time`` timeline at the step boundaries ``t`` (s), as exact nanosecond durations."""
    return rr.TimeColumn("time", duration=np.round(t * 1e9).astype("timedelta64[ns]"))


def _series(rec: rr.RecordingStream, path: str, t: np.ndarray, values: np.ndarray, names: list[str]) -> None:
    rec.log(path, rr.SeriesLines(names=names), static=True)
    rec.send_columns(path, indexes=[_times(t)], columns=rr.Scalars.columns(scalars=values))


def _rgba(model: mujoco.MjModel, g: int) -> np.ndarray:
    mat = int(model.geom_matid[g])
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return np.clip(np.round(np.asarray(rgba) * 255), 0, 255).astype(np.uint8)


def _mesh(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a mesh or height-field geom, in the geom's frame."""
    if int(model.geom_type[g]) == _G.mjGEOM_MESH:
        i = int(model.geom_dataid[g])
        va, vn = int(model.mesh_vertadr[i]), int(model.mesh_vertnum[i])
        fa, fn = int(model.mesh_faceadr[i]), int(model.mesh_facenum[i])
        return model.mesh_vert[va : va + vn], model.mesh_face[fa : fa + fn]
    i = int(model.geom_dataid[g])  # height field: a grid of nrow x ncol elevations
    nr, nc = int(model.hfield_nrow[i]), int(model.hfield_ncol[i])
    sx, sy, sz, _ = model.hfield_size[i]
    a = int(model.hfield_adr[i])
    elev = model.hfield_data[a : a + nr * nc].reshape(nr, nc)
    yy, xx = np.meshgrid(np.linspace(-sy, sy, nr), np.linspace(-sx, sx, nc), indexing="ij")
    verts = np.stack([xx.ravel(), yy.ravel(), sz * elev.ravel()], axis=1)
    idx = np.arange(nr * nc).reshape(nr, nc)
    a0, a1, b0, b1 = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a0, a1, b1], 1), np.stack([a0, b1, b0], 1)])
    return verts, faces


def _geom(model: mujoco.MjModel, g: int, extent: float) -> rr.AsComponents | None:
    """The archetype drawing geom ``g`` in its own frame (``None`` for types rerun cannot show)."""
    size = model.geom_size[g]
    color = _rgba(model, g)
    kind = int(model.geom_type[g])  # numpy ints are not found in tuples of MuJoCo enums
    if kind == _G.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if kind == _G.mjGEOM_SPHERE:
        return rr.Ellipsoids3D(half_sizes=[[size[0]] * 3], colors=[color], fill_mode="solid")
    if kind == _G.mjGEOM_ELLIPSOID:
        return rr.Ellipsoids3D(half_sizes=[size], colors=[color], fill_mode="solid")
    if kind == _G.mjGEOM_CAPSULE:  # rerun's capsule runs from z = 0 to z = length
        return rr.Capsules3D(
            lengths=[2 * size[1]], radii=[size[0]], translations=[[0.0, 0.0, -size[1]]], colors=[color]
        )
    if kind == _G.mjGEOM_CYLINDER:
        return rr.Cylinders3D(lengths=[2 * size[1]], radii=[size[0]], colors=[color], fill_mode="solid")
    if kind == _G.mjGEOM_PLANE:
        hx = size[0] if size[0] > 0 else 2 * extent
        hy = size[1] if size[1] > 0 else 2 * extent
        return rr.Boxes3D(half_sizes=[[hx, hy, 1e-4]], colors=[color], fill_mode="solid")
    if kind in (_G.mjGEOM_MESH, _G.mjGEOM_HFIELD):
        verts, faces = _mesh(model, g)
        return rr.Mesh3D(vertex_positions=verts, triangle_indices=faces, albedo_factor=color)
    return None


def _part(name: str | None, fallback: str) -> str:
    return rr.escape_entity_path_part(name or fallback)


def _xyzw(q_wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([q_wxyz[..., 1:], q_wxyz[..., :1]], axis=-1)


def _scene(rec: rr.RecordingStream, result: SimResult) -> None:
    stride = max(1, int(round(1.0 / (FRAME_RATE * result.dt * result.stride))))  # kept samples apart
    frames = np.arange(0, result.time.size, stride)
    t = result.time[frames]
    offset = 0.0
    for name, model, qpos in zip(result.device_names, result.models, result.qpos, strict=True):
        extent = float(model.stat.extent) or 1.0
        root = f"/world/{_part(name, 'device')}"
        rec.log(root, rr.Transform3D(translation=[offset, 0.0, 0.0]), static=True)
        offset += 2.5 * extent
        data = mujoco.MjData(model)
        pos = np.zeros((frames.size, model.nbody, 3))
        quat = np.zeros((frames.size, model.nbody, 4))
        for i, k in enumerate(frames):
            data.qpos[:] = qpos[k]
            mujoco.mj_kinematics(model, data)
            pos[i], quat[i] = data.xpos, data.xquat
        for b in range(1, model.nbody):
            path = f"{root}/{_part(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b), f'body{b}')}"
            rec.send_columns(
                path,
                indexes=[_times(t)],
                columns=rr.Transform3D.columns(translation=pos[:, b], quaternion=_xyzw(quat[:, b])),
            )
        for g in range(model.ngeom):
            if model.geom_rgba[g][3] == 0 and model.geom_matid[g] < 0:
                continue
            arch = _geom(model, g, extent)
            if arch is None:
                continue
            b = int(model.geom_bodyid[g])
            body = _part(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b), f"body{b}")
            parent = root if b == 0 else f"{root}/{body}"
            path = f"{parent}/{_part(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g), f'geom{g}')}"
            pose = rr.Transform3D(translation=model.geom_pos[g], quaternion=_xyzw(model.geom_quat[g]))
            rec.log(path, pose, static=True)
            rec.log(path, arch, static=True)


def _status(rec: rr.RecordingStream, result: SimResult) -> None:
    text = result.status if result.message is None else f"{result.status}: {result.message}"
    rec.log("/status", rr.TextDocument(text), static=True)
    if result.status != "completed":
        t = result.stop_time if result.stop_time is not None else result.steps * result.dt
        rec.set_time("time", duration=np.timedelta64(int(round(t * 1e9)), "ns"))
        level = rr.TextLogLevel.ERROR if result.status == "diverged" else rr.TextLogLevel.WARN
        rec.log("/status/log", rr.TextLog(text, level=level))


def write_recording(out: Output, result: SimResult, digest: str) -> None:
    """Write ``result`` as a rerun recording (see the module docstring), completely or not at all.

    Parameters
    ----------
    out
        The checked destination (:func:`teleop.outputs.check_output`).
    result
        The run.
    digest
        The scenario's digest after overrides (:func:`teleop.scenario.scenario_digest`).
    """
    rec = rr.RecordingStream("teleop", recording_id=f"teleop-{result.scenario}-{digest}")
    with out.staged(".rrd") as tmp:
        try:
            rec.save(tmp, default_blueprint=blueprint())
            t = result.time
            ports = list(result.port_names)
            labels = list(result.labels)
            _status(rec, result)
            energy = np.column_stack([result.energy, result.total_energy])
            _series(rec, "/energy", t, energy, ports + ["total"])
            _series(rec, "/position", t, result.position, labels)
            _series(rec, "/velocity", t, result.velocity, labels)
            _series(rec, "/force", t[:-1], result.force, labels)
            _series(rec, "/control", t[:-1], result.control, labels)
            g = result.guard
            if g is not None:
                obs = np.column_stack([g.energy, g.total_energy])
                _series(rec, "/guard/energy", t, obs, ports + ["total"])
                dis = np.column_stack([g.dissipated, g.dissipated.sum(axis=1)])
                _series(rec, "/guard/dissipated", t, dis, ports + ["total"])
                _series(rec, "/guard/damping", t[:-1], g.damping, ports)
                _series(rec, "/guard/refused", t[:-1], g.refused, labels)
                if g.levels is not None:  # per-port budgets or tanks, and their sum
                    _series(rec, "/guard/level", t, np.column_stack([g.levels, g.level]), ports + ["total"])
                elif g.level is not None:
                    _series(rec, "/guard/level", t, g.level[:, None], ["level"])
            w = result.wave
            if w is not None and len(w.energy) == len(t):
                chans = list(w.channels)
                _series(rec, "/guard/wave/energy", t, w.energy, chans)
                _series(rec, "/guard/wave/stored", t, w.stored, chans)
            if result.actuators:  # hardware effects (teleop.sim.hardware)
                acts = list(result.actuators)
                _series(rec, "/actuators/demand", t[:-1], result.actuator_demand, acts)
                _series(rec, "/actuators/torque", t[:-1], result.actuator_torque, acts)
                sat = np.cumsum(np.abs(result.actuator_demand) > result.actuator_limit, axis=0) * result.dt
                _series(rec, "/actuators/time_saturated", t[:-1], sat, acts)
            _scene(rec, result)
            rec.flush()
        finally:
            rec.disconnect()  # closes the file (footer written)
