"""Power ports of a MuJoCo model: where the outside world exchanges power with a device.

A port is declared inside the model's ``<custom>`` block (convention shared by every shipped model)::

    <text name="port:hand" data="joint q1 q2"/>     joint coordinates, in that order
    <text name="port:tip"  data="site tip x y z"/>  world axes of a site's translation (all three
                                                    when none is listed)

A bare joint name (given on the command line, say) is also a port: ``joint NAME``.

For a port with ``m`` DOFs the port Jacobian ``J`` (``m x nv``) gives the port velocity ``V = J qdot``
and the generalized force of a port force ``F`` is ``J^T F``, so the power ``F . V = (J^T F) . qdot``
flows into the device (``docs/conventions.md``: ``F`` is the force the outside applies to the teleoperator).
Joint ports are restricted to hinge and slide joints (one DOF each); a site port takes the rows of
the site's translational Jacobian (``mj_jacSite``) for the listed world axes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from analysis.errors import UserError

__all__ = [
    "AXES",
    "ModelError",
    "Port",
    "parse_port",
    "model_ports",
    "resolve_ports",
    "port_jacobian",
    "ports_jacobian",
]

AXES = ("x", "y", "z")
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


class ModelError(UserError):
    """Bad model description or request: unknown port, joint or keyframe, malformed declaration, ..."""


@dataclass(frozen=True)
class Port:
    """One power port.

    Attributes
    ----------
    name
        Port name (``"hand"``; the ``port:`` prefix of the declaration is not part of it).
    kind
        ``"joint"`` (joint coordinates) or ``"site"`` (Cartesian, at a site).
    targets
        Joint names (``kind == "joint"``) or the one site name (``kind == "site"``).
    axes
        Site ports: world axes (0 = x, 1 = y, 2 = z) in port order; empty for joint ports.
    """

    name: str
    kind: str
    targets: tuple[str, ...]
    axes: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        """Number of DOFs of the port."""
        return len(self.axes) if self.kind == "site" else len(self.targets)

    @property
    def labels(self) -> tuple[str, ...]:
        """One label per DOF: the port name for a 1-DOF port, else ``name.joint`` / ``name.axis``."""
        parts = [AXES[a] for a in self.axes] if self.kind == "site" else list(self.targets)
        return (self.name,) if len(parts) == 1 else tuple(f"{self.name}.{p}" for p in parts)

    def describe(self) -> str:
        """The declaration text (``joint q1 q2`` / ``site tip x y``)."""
        if self.kind == "site":
            return f"site {self.targets[0]} " + " ".join(AXES[a] for a in self.axes)
        return "joint " + " ".join(self.targets)


def parse_port(name: str, data: str) -> Port:
    """Parse one declaration ``joint J1 [J2 ...]`` or ``site S [AXIS ...]`` (no axis: ``x y z``).

    Parameters
    ----------
    name
        Port name.
    data
        Declaration text.

    Returns
    -------
    Port

    Raises
    ------
    ModelError
        On an unknown kind, a missing target, a repeated joint or axis, or an axis other than x, y, z.
    """
    words = data.split()
    if not name:
        raise ModelError("port name is empty")
    if not words or words[0] not in ("joint", "site"):
        raise ModelError(f"port {name!r}: declaration must start with 'joint' or 'site', got {data!r}")
    kind, rest = words[0], words[1:]
    if kind == "joint":
        if not rest:
            raise ModelError(f"port {name!r}: 'joint' needs at least one joint name")
        if len(set(rest)) != len(rest):
            raise ModelError(f"port {name!r}: a joint is listed twice")
        return Port(name, "joint", tuple(rest))
    if not rest:
        raise ModelError(f"port {name!r}: 'site' needs a site name")
    if len(rest) == 1:
        rest = rest + list(AXES)
    bad = [a for a in rest[1:] if a not in AXES]
    if bad:
        raise ModelError(f"port {name!r}: unknown axis {bad[0]!r} (expected x, y or z)")
    axes = tuple(AXES.index(a) for a in rest[1:])
    if len(set(axes)) != len(axes):
        raise ModelError(f"port {name!r}: an axis is listed twice")
    return Port(name, "site", (rest[0],), axes)


def model_ports(model: mujoco.MjModel) -> dict[str, Port]:
    """Ports declared in the model (``<custom><text name="port:NAME" data="..."/>``), by name."""
    out: dict[str, Port] = {}
    for i in range(model.ntext):
        tname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TEXT, i) or ""
        if not tname.startswith("port:"):
            continue
        adr, size = int(model.text_adr[i]), int(model.text_size[i])
        data = bytes(model.text_data[adr : adr + size]).split(b"\0", 1)[0].decode()
        out[tname[5:]] = parse_port(tname[5:], data)
    return out


def _check(model: mujoco.MjModel, port: Port) -> None:
    if port.kind == "site":
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, port.targets[0]) < 0:
            raise ModelError(f"port {port.name!r}: no site named {port.targets[0]!r} in the model")
        return
    for j in port.targets:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid < 0:
            raise ModelError(f"port {port.name!r}: no joint named {j!r} in the model")
        if model.jnt_type[jid] not in _ONE_DOF:
            raise ModelError(f"port {port.name!r}: joint {j!r} is not a hinge or slide joint")


def resolve_ports(model: mujoco.MjModel, ports: Iterable[str | Port]) -> tuple[Port, ...]:
    """Turn port names (declared ports or bare joint names) and :class:`Port` objects into checked ports.

    Parameters
    ----------
    model
        The compiled model.
    ports
        Declared port names, bare joint names, or :class:`Port` objects.

    Returns
    -------
    tuple of Port

    Raises
    ------
    ModelError
        On an unknown name, a target missing from the model, or two ports sharing a DOF.
    """
    declared = model_ports(model)
    out: list[Port] = []
    for p in ports:
        if isinstance(p, Port):
            port = p
        elif p in declared:
            port = declared[p]
        elif mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, p) >= 0:
            port = Port(p, "joint", (p,))
        else:
            known = ", ".join(sorted(declared)) or "none"
            raise ModelError(f"unknown port or joint {p!r} (declared ports: {known})")
        _check(model, port)
        out.append(port)
    if not out:
        raise ModelError("at least one port is needed")
    names = [p.name for p in out]
    if len(set(names)) != len(names):
        raise ModelError("a port is listed twice")
    joints = [j for p in out if p.kind == "joint" for j in p.targets]
    if len(set(joints)) != len(joints):
        raise ModelError("two ports share a joint")
    return tuple(out)


def port_jacobian(model: mujoco.MjModel, data: mujoco.MjData, port: Port) -> np.ndarray:
    """Port Jacobian ``J`` (``m x nv``): ``V = J qdot``, generalized force of ``F`` is ``J^T F``.

    The kinematics of ``data.qpos`` are recomputed here (``mj_kinematics`` and ``mj_comPos``), so only
    the state of ``data`` matters.

    Parameters
    ----------
    model, data
        Compiled model and data holding the configuration.
    port
        A port checked against this model (see :func:`resolve_ports`).

    Returns
    -------
    numpy.ndarray
        ``(port.size, model.nv)``.
    """
    _check(model, port)
    if port.kind == "joint":
        jac = np.zeros((port.size, model.nv))
        for row, j in enumerate(port.targets):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            jac[row, model.jnt_dofadr[jid]] = 1.0
        return jac
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    jacp = np.zeros((3, model.nv))
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, port.targets[0])
    mujoco.mj_jacSite(model, data, jacp, None, sid)
    return jacp[list(port.axes)]


def ports_jacobian(model: mujoco.MjModel, data: mujoco.MjData, ports: Sequence[Port]) -> np.ndarray:
    """The port Jacobians stacked in port order: ``(sum of port sizes, nv)``."""
    return np.vstack([port_jacobian(model, data, p) for p in ports])
