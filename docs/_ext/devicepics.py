"""Pictures of the device models, drawn at build time from their compiled MJCF (no OpenGL needed).

Each model is compiled by MuJoCo and put at its home pose (``qpos0``, forward kinematics); every
geom is drawn in 3D with matplotlib: capsules and cylinders as thick segments along their axis,
boxes as their edges, spheres and ellipsoids as dots, meshes by their bounding boxes; the kinematic
tree as thin grey lines between body origins, and the sites that ports use as labelled markers.
The PNG files go to ``docs/_generated/`` (not tracked).
"""

from __future__ import annotations

from itertools import product
from pathlib import Path

from sphinx.application import Sphinx

ROOT = Path(__file__).resolve().parents[2]
OUT = Path(__file__).resolve().parents[1] / "_generated"

# the picture of each device folder: its full model
MODELS = {
    "phantom": "assets/phantom/model.xml",
    "rehab": "assets/rehab/model.xml",
    "masses001": "assets/masses001/masses001.xml",
    "masters000": "assets/masters000/masters000.xml",
    "masters002": "assets/masters002/masters002.xml",
    "peg_slave": "assets/peg_slave/peg_in_hole.xml",
}


def _box_edges(center, rot, half):  # type: ignore[no-untyped-def]
    import numpy as np

    corners = np.array(list(product(*[(-h, h) for h in half])))
    pts = center + corners @ rot.T
    edges = []
    for i in range(8):
        for j in range(i + 1, 8):
            if np.sum(corners[i] != corners[j]) == 1:
                edges.append((pts[i], pts[j]))
    return edges


def draw(model_path: Path, out: Path, title: str) -> None:
    """Draw one model at ``qpos0`` into ``out`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco
    import numpy as np

    m = mujoco.MjModel.from_xml_path(str(model_path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    G = mujoco.mjtGeom
    kinds = (G.mjGEOM_CAPSULE, G.mjGEOM_CYLINDER, G.mjGEOM_BOX, G.mjGEOM_PLANE)
    capsule, cylinder, box, plane = (int(x) for x in kinds)
    pts = [np.zeros(3)]
    for g in range(m.ngeom):
        if m.geom_rgba[g, 3] == 0 or int(m.geom_type[g]) == plane:
            continue
        c, rot, size = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        color = tuple(np.clip(m.geom_rgba[g, :3] * 0.85, 0, 1))
        kind = int(m.geom_type[g])
        if kind in (capsule, cylinder):
            a, b = c - rot[:, 2] * size[1], c + rot[:, 2] * size[1]
            ax.plot(*np.stack([a, b]).T, color=color, lw=max(1.5, 200 * size[0]), solid_capstyle="round")
            pts += [a, b]
        elif kind == box or kind in (int(G.mjGEOM_MESH), int(G.mjGEOM_HFIELD), int(G.mjGEOM_SDF)):
            if kind == box:
                half, center = size, c
            else:  # the mesh's bounding box, in its own frame
                half, center = m.geom_aabb[g, 3:], c + rot @ m.geom_aabb[g, :3]
            for p, q in _box_edges(center, rot, half):
                ax.plot(*np.stack([p, q]).T, color=color, lw=1.0)
            pts += [center - half.max(), center + half.max()]
        else:  # sphere, ellipsoid
            ax.scatter(*c, color=color, s=max(10.0, 4e4 * size[0] ** 2))
            pts.append(c)
    for b in range(1, m.nbody):
        p = m.body_parentid[b]
        ax.plot(*np.stack([d.xpos[p], d.xpos[b]]).T, color="0.6", lw=0.6, ls=":")
    for s in range(m.nsite):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s)
        if name:
            ax.scatter(*d.site_xpos[s], color="C3", s=12, marker="x")
            ax.text(*d.site_xpos[s], f" {name}", fontsize=7, color="C3")
    allp = np.array(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    mid, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 0.02) * 1.1
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=22, azim=-55)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)


def _generate(app: Sphinx) -> None:
    for name, rel in MODELS.items():
        draw(ROOT / rel, OUT / f"{name}.png", f"{rel} at qpos0 (drawn from the compiled model)")


def setup(app: Sphinx) -> dict[str, object]:
    app.connect("builder-inited", _generate)
    return {"parallel_read_safe": True}
