"""Loading MJCF models, compiling them, and locking joints by editing an ``MjSpec`` copy.

Locking a joint removes it from the model: the joint is deleted from a copy of the spec and its
body is welded to its parent at the joint's operating value (the body pose is right-multiplied by the
joint's displacement from its reference). Everything that referred to a removed joint is resolved:

* an active ``joint`` equality that couples a locked joint to another joint locks that joint as well
  (the constraint then fixes it); equalities referring to removed joints are deleted;
* a fixed tendon loses the removed joints' terms; its length then differs by the constant
  ``c = sum coef_j q_j`` (operating values), which is taken out of its ``springlength`` and ``range``,
  and the polynomial of a ``tendon`` equality is re-based on the shifted lengths. A tendon left
  without joints is deleted with its actuators and sensors; an equality on it becomes a constant
  (deleted, or kept on its other tendon when the polynomial is linear). Actuators whose force depends
  on the length of a re-based tendon are refused;
* ``connect`` / ``weld`` equalities between two bodies that are now rigidly joined (same weld group,
  so their constraint Jacobian vanishes) are deleted;
* actuators on a removed joint, sensors on a removed joint or actuator, port declarations naming a
  removed joint (and, on request, every port not listed to keep), and the matching keyframe entries
  (``qpos``, ``qvel``, ``ctrl``, ``act``) are removed.

Within one body, the locked joints must precede the free ones (MuJoCo composes a body's joints in order).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from analysis.ports import ModelError, parse_port

__all__ = ["Locked", "load_spec", "compile_spec", "lock_joints"]

_BODY_EQ = (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
_TENDON_SKIP = ("id", "signature", "path", "compiler", "default", "info")


def load_spec(source: str | os.PathLike[str] | mujoco.MjSpec) -> mujoco.MjSpec:
    """An editable spec from a file path, an XML string or an existing spec (copied).

    Raises
    ------
    ModelError
        If the file is missing or the XML does not parse; the message is one line.
    """
    if isinstance(source, mujoco.MjSpec):
        return source.copy()
    text = os.fspath(source)
    try:
        if text.lstrip().startswith("<"):
            return mujoco.MjSpec.from_string(text)
        if not os.path.isfile(text):
            raise ModelError(f"model file not found: {text}")
        return mujoco.MjSpec.from_file(text)
    except ValueError as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(f"cannot read model {_short(text)}: {_one_line(exc)}") from None


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile a spec; MuJoCo compile errors become a one-line :class:`ModelError`."""
    try:
        return spec.compile()
    except ValueError as exc:
        raise ModelError(f"model does not compile: {_one_line(exc)}") from None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def _short(text: str) -> str:
    return "(XML string)" if text.lstrip().startswith("<") else text


@dataclass(frozen=True)
class Locked:
    """A model with joints removed.

    Attributes
    ----------
    spec, model
        The edited spec and its compiled model.
    locked
        Every removed joint, requested ones first, then those locked through joint equalities.
    removed_equalities, removed_actuators, removed_sensors
        Names (or ``#index`` for unnamed elements) of what was deleted with them.
    qpos, ctrl, act
        Index arrays into the original ``qpos``, ``ctrl`` and ``act`` of the entries the new model keeps.
    dofs
        Index array into the original DOFs of those the new model keeps.
    """

    spec: mujoco.MjSpec
    model: mujoco.MjModel
    locked: tuple[str, ...]
    removed_equalities: tuple[str, ...]
    removed_actuators: tuple[str, ...]
    removed_sensors: tuple[str, ...]
    qpos: np.ndarray
    dofs: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray


def _label(el: object, kind: str, i: int) -> str:
    name = getattr(el, "name", "")
    return name if name else f"{kind}#{i}"


def _cascade(spec: mujoco.MjSpec, joints: Sequence[str]) -> list[str]:
    locked = list(dict.fromkeys(joints))
    grown = True
    while grown:
        grown = False
        for e in spec.equalities:
            if e.type != mujoco.mjtEq.mjEQ_JOINT or not e.active:
                continue
            pair = [n for n in (e.name1, e.name2) if n]
            if any(n in locked for n in pair):
                for n in pair:
                    if n not in locked:
                        locked.append(n)
                        grown = True
    return locked


def _relpose(data: mujoco.MjData, body: int, parent: int) -> tuple[np.ndarray, np.ndarray]:
    inv = np.zeros(4)
    mujoco.mju_negQuat(inv, data.xquat[parent])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, inv, data.xquat[body])
    pos = np.zeros(3)
    mujoco.mju_rotVecQuat(pos, data.xpos[body] - data.xpos[parent], inv)
    return pos, quat


def _weld_bodies(spec: mujoco.MjSpec, model: mujoco.MjModel, qpos: np.ndarray, jids: list[int]) -> None:
    """Right-multiply each affected body's spec pose by its locked joints' displacement at ``qpos``."""
    data = mujoco.MjData(model)
    qmix = model.qpos0.copy()
    for j in jids:
        a, n = model.jnt_qposadr[j], _nq(model, j)
        qmix[a : a + n] = qpos[a : a + n]
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    rest = {}
    bodies = sorted({int(model.jnt_bodyid[j]) for j in jids})
    for b in bodies:
        rest[b] = _relpose(data, b, int(model.body_parentid[b]))
    data.qpos[:] = qmix
    mujoco.mj_kinematics(model, data)
    for b in bodies:
        jnts = list(range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]))
        flags = [j in jids for j in jnts]
        if flags != sorted(flags, reverse=True):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) or f"body#{b}"
            raise ModelError(
                f"cannot lock: in body {name!r} the locked joints must come before the free ones"
            )
        p0, q0 = rest[b]
        p1, q1 = _relpose(data, b, int(model.body_parentid[b]))
        inv0 = np.zeros(4)
        mujoco.mju_negQuat(inv0, q0)
        ql = np.zeros(4)
        mujoco.mju_mulQuat(ql, inv0, q1)
        pl = np.zeros(3)
        mujoco.mju_rotVecQuat(pl, p1 - p0, inv0)
        sb = spec.joint(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, jnts[0])).parent
        if sb.alt.type == mujoco.mjtOrientation.mjORIENTATION_QUAT:
            qs = np.asarray(sb.quat, dtype=float)
            qs = qs / np.linalg.norm(qs)
        else:
            qs = np.asarray(
                spec.resolve_orientation(spec.compiler.degree, spec.compiler.eulerseq, sb.alt), dtype=float
            )
        qn = np.zeros(4)
        mujoco.mju_mulQuat(qn, qs, ql)
        pn = np.zeros(3)
        mujoco.mju_rotVecQuat(pn, pl, qs)
        sb.pos = np.asarray(sb.pos, dtype=float) + pn
        sb.quat = qn
        sb.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT


def _nq(model: mujoco.MjModel, j: int) -> int:
    return {0: 7, 1: 4}.get(int(model.jnt_type[j]), 1)


def _nv(model: mujoco.MjModel, j: int) -> int:
    return {0: 6, 1: 3}.get(int(model.jnt_type[j]), 1)


def lock_joints(
    spec: mujoco.MjSpec,
    model: mujoco.MjModel,
    qpos: np.ndarray,
    joints: Sequence[str],
    keep_ports: Sequence[str] | None = None,
) -> Locked:
    """Remove ``joints`` from a copy of ``spec``, welding their bodies at the values in ``qpos``.

    Parameters
    ----------
    spec
        The model's spec (not modified).
    model
        ``spec`` compiled.
    qpos
        Operating configuration of ``model`` (``nq``); the locked joints are welded at these values.
    joints
        Names of the joints to lock.
    keep_ports
        Ports to keep (the others are dropped); ``None`` keeps every port the locking leaves intact.

    Returns
    -------
    Locked

    Raises
    ------
    ModelError
        Unknown joint; locked joints after free ones in a body; an unnamed fixed tendon on a locked
        joint; a length-dependent actuator on a re-based tendon; a tendon equality that would need a
        polynomial inverted; a port to keep that is unknown or names a locked joint.
    """
    spec = spec.copy()
    for j in joints:
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) < 0:
            raise ModelError(f"cannot lock {j!r}: no joint of that name in the model")
    locked = _cascade(spec, joints)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in locked]
    _weld_bodies(spec, model, np.asarray(qpos, dtype=float), jids)

    removed_eq: list[str] = []
    for i, e in enumerate(list(spec.equalities)):
        if e.type == mujoco.mjtEq.mjEQ_JOINT and (e.name1 in locked or e.name2 in locked):
            removed_eq.append(_label(e, "equality", i))
            spec.delete(e)
    shifts = _rebase_tendons(spec, model, np.asarray(qpos, dtype=float), jids)
    emptied = {t for t, (_, empty) in shifts.items() if empty}
    removed_eq += _rebase_tendon_equalities(spec, shifts)
    removed_act: list[str] = []
    keep_ctrl: list[int] = []
    keep_act: list[int] = []
    jtrn = (mujoco.mjtTrn.mjTRN_JOINT, mujoco.mjtTrn.mjTRN_JOINTINPARENT)
    for i, a in enumerate(list(spec.actuators)):
        cadr, cnum = int(model.actuator_ctrladr[i]), int(model.actuator_ctrlnum[i])
        aadr, anum = int(model.actuator_actadr[i]), int(model.actuator_actnum[i])
        if (a.trntype in jtrn and a.target in locked) or (
            a.trntype == mujoco.mjtTrn.mjTRN_TENDON and a.target in emptied
        ):
            removed_act.append(_label(a, "actuator", i))
            spec.delete(a)
            continue
        if a.trntype == mujoco.mjtTrn.mjTRN_TENDON and a.target in shifts and _length_dependent(model, i):
            raise ModelError(
                f"cannot lock: actuator {_label(a, 'actuator', i)!r} depends on the length of the re-based "
                f"tendon {a.target!r}"
            )
        keep_ctrl += range(cadr, cadr + cnum)
        if aadr >= 0:
            keep_act += range(aadr, aadr + anum)
    removed_sen: list[str] = []
    for i, s in enumerate(list(spec.sensors)):
        gone = (
            (s.objtype == mujoco.mjtObj.mjOBJ_JOINT and s.objname in locked)
            or (s.objtype == mujoco.mjtObj.mjOBJ_ACTUATOR and s.objname in removed_act)
            or (s.objtype == mujoco.mjtObj.mjOBJ_TENDON and s.objname in emptied)
        )
        if gone:
            removed_sen.append(_label(s, "sensor", i))
            spec.delete(s)
    for j in locked:
        spec.delete(spec.joint(j))
    _drop_ports(spec, locked, keep_ports)

    keep_q = np.ones(model.nq, dtype=bool)
    keep_v = np.ones(model.nv, dtype=bool)
    for j in jids:
        keep_q[model.jnt_qposadr[j] : model.jnt_qposadr[j] + _nq(model, j)] = False
        keep_v[model.jnt_dofadr[j] : model.jnt_dofadr[j] + _nv(model, j)] = False
    kq, kv = np.flatnonzero(keep_q), np.flatnonzero(keep_v)
    kc, ka = np.asarray(keep_ctrl, dtype=int), np.asarray(keep_act, dtype=int)
    for key in spec.keys:
        for field, idx, size in (("qpos", kq, model.nq), ("qvel", kv, model.nv), ("ctrl", kc, model.nu)):
            val = np.asarray(getattr(key, field), dtype=float)
            if val.size == size:
                setattr(key, field, val[idx])
        act = np.asarray(key.act, dtype=float)
        if act.size == model.na:
            key.act = act[ka]

    new = compile_spec(spec)
    welded = []
    for i in range(new.neq):
        if int(new.eq_type[i]) not in _BODY_EQ:
            continue
        b1, b2 = (_eq_body(new, i, k) for k in (1, 2))
        if new.body_weldid[b1] == new.body_weldid[b2]:
            welded.append(i)
    if welded:
        eqs = list(spec.equalities)
        for i in welded:
            removed_eq.append(_label(eqs[i], "equality", i))
            spec.delete(eqs[i])
        new = compile_spec(spec)
    return Locked(
        spec=spec,
        model=new,
        locked=tuple(locked),
        removed_equalities=tuple(removed_eq),
        removed_actuators=tuple(removed_act),
        removed_sensors=tuple(removed_sen),
        qpos=kq,
        dofs=kv,
        ctrl=kc,
        act=ka,
    )


def _drop_ports(spec: mujoco.MjSpec, locked: Sequence[str], keep: Sequence[str] | None) -> None:
    """Delete the ports that name a locked joint and, when ``keep`` is given, those not in it."""
    declared = {t.name[len("port:") :]: t for t in spec.texts if t.name.startswith("port:")}
    if keep is not None and not set(keep) <= set(declared):
        raise ModelError(f"unknown ports to keep: {sorted(set(keep) - set(declared))}")
    for name, text in declared.items():
        port = parse_port(name, text.data)
        broken = port.kind == "joint" and bool(set(port.targets) & set(locked))
        if broken and keep is not None and name in keep:
            raise ModelError(f"cannot lock: port {name!r} names a locked joint")
        if broken or (keep is not None and name not in keep):
            spec.delete(text)


def _eq_body(model: mujoco.MjModel, i: int, which: int) -> int:
    obj = int(model.eq_obj1id[i] if which == 1 else model.eq_obj2id[i])
    if model.eq_objtype[i] == mujoco.mjtObj.mjOBJ_SITE:
        return int(model.site_bodyid[obj])
    return max(obj, 0)


def _length_dependent(model: mujoco.MjModel, i: int) -> bool:
    """Whether actuator ``i``'s gain or bias depends on its length (or it is a muscle)."""
    affine = mujoco.mjtGain.mjGAIN_AFFINE, mujoco.mjtBias.mjBIAS_AFFINE
    muscle = model.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_MUSCLE
    gain = model.actuator_gaintype[i] == affine[0] and model.actuator_gainprm[i, 1] != 0
    bias = model.actuator_biastype[i] == affine[1] and model.actuator_biasprm[i, 1] != 0
    return bool(muscle or gain or bias)


def _rebase_tendons(
    spec: mujoco.MjSpec, model: mujoco.MjModel, qpos: np.ndarray, jids: list[int]
) -> dict[str, tuple[float, bool]]:
    """Drop locked joints from fixed tendons; ``{tendon: (shift of L - L0, emptied)}`` for those touched.

    A touched tendon is rebuilt (a new tendon element with the same attributes and the remaining joint
    terms) with ``springlength`` (and ``range`` when limited) reduced by the removed terms' operating
    value.
    """
    out: dict[str, tuple[float, bool]] = {}
    for t in range(model.ntendon):
        adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
        terms = [(int(model.wrap_objid[w]), float(model.wrap_prm[w])) for w in range(adr, adr + num)]
        if not any(model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT for w in range(adr, adr + num)):
            continue
        if not any(j in jids for j, _ in terms):
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_TENDON, t) or ""
        if not name:
            raise ModelError(f"cannot lock: unnamed fixed tendon #{t} uses a locked joint")
        at_op = sum(c * qpos[model.jnt_qposadr[j]] for j, c in terms if j in jids)
        at_ref = sum(c * model.qpos0[model.jnt_qposadr[j]] for j, c in terms if j in jids)
        kept = [
            (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j), c) for j, c in terms if j not in jids
        ]
        old = spec.tendon(name)
        attrs = {
            a: getattr(old, a)
            for a in dir(old)
            if not a.startswith("_") and a not in _TENDON_SKIP and not callable(getattr(old, a))
        }
        spec.delete(old)
        out[name] = (at_op - at_ref, not kept)
        if not kept:
            continue
        new = spec.add_tendon()
        for attr, value in attrs.items():
            setattr(new, attr, value)
        new.springlength = np.asarray(model.tendon_lengthspring[t], dtype=float) - at_op
        if model.tendon_limited[t]:
            new.range = np.asarray(model.tendon_range[t], dtype=float) - at_op
        for joint, coef in kept:
            new.wrap_joint(joint, coef)
    return out


def _rebase_tendon_equalities(spec: mujoco.MjSpec, shifts: dict[str, tuple[float, bool]]) -> list[str]:
    """Re-base ``tendon`` equalities on shifted tendons: ``x1 + d1 = p(x2 + d2)`` with ``x = L - L0``."""
    removed = []
    for i, e in enumerate(list(spec.equalities)):
        if e.type != mujoco.mjtEq.mjEQ_TENDON or not ({e.name1, e.name2} & set(shifts)):
            continue
        d1, gone1 = shifts.get(e.name1, (0.0, False))
        d2, gone2 = shifts.get(e.name2, (0.0, False)) if e.name2 else (0.0, True)
        data = np.array(e.data, dtype=float)
        poly = np.polynomial.Polynomial(data[:5])
        if gone1 and (gone2 or not e.name2):
            removed.append(_label(e, "equality", i))
            spec.delete(e)
            continue
        if gone1:  # d1 = p(x2 + d2): only a linear p can be solved for x2
            if np.any(data[2:5]) or data[1] == 0:
                raise ModelError(
                    f"cannot lock: equality {_label(e, 'equality', i)!r} would need inverting a polynomial"
                )
            data[:5] = [(d1 - data[0]) / data[1] - d2, 0.0, 0.0, 0.0, 0.0]
            e.name1, e.name2 = e.name2, ""
        elif gone2 and e.name2:
            data[:5] = [poly(d2) - d1, 0.0, 0.0, 0.0, 0.0]
            e.name2 = ""
        else:
            shifted = poly(np.polynomial.Polynomial([d2, 1.0])) - d1
            coef = np.zeros(5)
            coef[: shifted.coef.size] = shifted.coef[:5]
            data[:5] = coef
        e.data = data
    return removed
