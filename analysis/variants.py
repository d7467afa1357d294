"""Device models: variants with locked joints removed, and coordinates of closed kinematic chains.

A model under ``assets/`` may declare variants in its ``<custom>`` block::

    <text name="variant:NAME" data="lock J1 J2 ...; ports P1 P2 ..."/>

The variant is the same definition with the joints ``J...`` removed (their child bodies welded at the
reference pose ``qpos0``) and only the ports ``P...`` kept (without a ``ports`` clause: every port the
removal leaves intact). :func:`derive_variant` builds it with ``mujoco.MjSpec``. A variant is shipped as
the file ``<model name>_<NAME>.xml`` next to the model, built from the same include fragments; the
asset tests check that it compiles to exactly what :func:`derive_variant` gives.

A model may close kinematic loops with equality constraints (the parallelograms of the Phantom and
Rehab models are closed by fixed-tendon equalities). :func:`assemble` solves the closure for given
independent coordinates; :func:`coordinate_basis` and :func:`reduced_mass_matrix` give the velocity
basis of the closed chain and its mass matrix in those coordinates.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from analysis import mjcf
from analysis.ports import ModelError

__all__ = [
    "Variant",
    "assemble",
    "coordinate_basis",
    "derive_variant",
    "lock_joints",
    "reduced_mass_matrix",
    "variants",
]

_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))


@dataclass(frozen=True)
class Variant:
    """A declared model variant.

    Attributes
    ----------
    name
        Variant name (the text after ``variant:``).
    lock
        Joints to remove.
    ports
        Ports to keep, or ``None`` for every port the removal leaves intact.
    """

    name: str
    lock: tuple[str, ...]
    ports: tuple[str, ...] | None


def variants(spec: mujoco.MjSpec) -> dict[str, Variant]:
    """The variants a model declares (``<text name="variant:NAME" data="lock ...; ports ..."/>``).

    Parameters
    ----------
    spec
        The model definition.

    Returns
    -------
    dict
        ``{name: Variant}`` in declaration order.

    Raises
    ------
    ModelError
        On a clause other than one ``lock`` (required, non-empty) and at most one ``ports``.
    """
    out = {}
    for text in spec.texts:
        if not text.name.startswith("variant:"):
            continue
        name = text.name[len("variant:") :]
        clauses: dict[str, tuple[str, ...]] = {}
        for words in filter(None, (c.split() for c in text.data.split(";"))):
            if words[0] not in ("lock", "ports") or words[0] in clauses:
                raise ModelError(f"variant {name!r}: expected 'lock J1 ...; ports P1 ...', got {text.data!r}")
            clauses[words[0]] = tuple(words[1:])
        if not clauses.get("lock"):
            raise ModelError(f"variant {name!r}: needs a non-empty 'lock' clause, got {text.data!r}")
        out[name] = Variant(name, clauses["lock"], clauses.get("ports"))
    return out


def lock_joints(
    spec: mujoco.MjSpec, joints: Sequence[str], keep_ports: Sequence[str] | None = None
) -> mujoco.MjSpec:
    """A copy of ``spec`` with ``joints`` removed, each child body welded at the reference pose ``qpos0``.

    The removal is :func:`analysis.mjcf.lock_joints` at ``qpos0`` (joints coupled to removed ones by
    joint equalities go too; what the removed joints carry or break is deleted or re-based, see there);
    every variant declaration is dropped as well.

    Parameters
    ----------
    spec
        The model definition (left unchanged).
    joints
        Names of the joints to remove.
    keep_ports
        Ports to keep (the others are dropped); ``None`` keeps every port the removal leaves intact.

    Returns
    -------
    mujoco.MjSpec
        The derived definition.

    Raises
    ------
    ModelError
        When :func:`analysis.mjcf.lock_joints` refuses (unknown joint, a port to keep that is unknown or
        names a removed joint, ...).
    """
    model = mjcf.compile_spec(spec.copy())
    out = mjcf.lock_joints(spec, model, model.qpos0, joints, keep_ports).spec
    for text in [t for t in out.texts if t.name.startswith("variant:")]:
        out.delete(text)
    return out


def derive_variant(spec: mujoco.MjSpec, name: str) -> mujoco.MjSpec:
    """The declared variant ``name`` of ``spec`` (see :func:`lock_joints`), renamed ``<model>_<name>``.

    Parameters
    ----------
    spec
        The model definition (left unchanged).
    name
        A variant the model declares.

    Returns
    -------
    mujoco.MjSpec

    Raises
    ------
    ModelError
        When the model declares no such variant, or the removal fails (see :func:`lock_joints`).
    """
    declared = variants(spec)
    if name not in declared:
        raise ModelError(f"model {spec.modelname!r} declares no variant {name!r} (has {sorted(declared)})")
    out = lock_joints(spec, declared[name].lock, declared[name].ports)
    out.modelname = f"{spec.modelname}_{name}"
    return out


def _equality_rows(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Residuals and dense Jacobian (rows x nv) of the active equality constraints (runs mj_forward)."""
    mujoco.mj_forward(model, data)
    rows = np.flatnonzero(data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    if mujoco.mj_isSparse(model):
        jac = np.zeros((data.nefc, model.nv))
        mujoco.mju_sparse2dense(jac, data.efc_J, data.efc_J_rownnz, data.efc_J_rowadr, data.efc_J_colind)
    else:
        jac = data.efc_J[: data.nefc * model.nv].reshape(data.nefc, model.nv)
    return data.efc_pos[rows].copy(), jac[rows].copy()


def _dofs(model: mujoco.MjModel, joints: Sequence[str]) -> np.ndarray:
    """Dof indices of hinge or slide joints, by name."""
    out = []
    for name in joints:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0 or model.jnt_type[jid] not in _ONE_DOF:
            raise ModelError(f"{name!r} is not a hinge or slide joint of the model")
        out.append(model.jnt_dofadr[jid])
    return np.array(out, dtype=int)


def assemble(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    coords: Mapping[str, float],
    tol: float = 1e-13,
    max_iter: int = 50,
) -> float:
    """Set the named joints, then move the others until the equality constraints hold.

    Gauss-Newton on the equality residuals over the dofs of the unnamed joints: minimum-norm steps
    (joints no constraint involves keep their values), halved until the residual shrinks; one step
    for linear closures. A nonlinear closure converges to the assembly branch nearest the starting
    ``qpos``. ``data`` is left after ``mj_forward``.

    Parameters
    ----------
    model, data
        The model, and data whose ``qpos`` is the starting guess.
    coords
        ``{joint name: value}`` for hinge or slide joints.
    tol
        Stop when the largest residual is below this.
    max_iter
        Iteration limit.

    Returns
    -------
    float
        The largest remaining equality residual (0 without equalities).
    """
    fixed = _dofs(model, list(coords))
    for name, value in coords.items():
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    free = np.setdiff1d(np.arange(model.nv), fixed)
    res, jac = _equality_rows(model, data)
    for _ in range(max_iter):
        if res.size == 0 or np.max(np.abs(res)) < tol:
            break
        step = np.zeros(model.nv)
        step[free] = -np.linalg.lstsq(jac[:, free], res, rcond=None)[0]
        start, norm = data.qpos.copy(), np.linalg.norm(res)
        for halving in range(30):  # backtrack until the residual shrinks
            data.qpos[:] = start
            mujoco.mj_integratePos(model, data.qpos, step, 0.5**halving)
            res, jac = _equality_rows(model, data)
            if np.linalg.norm(res) < norm:
                break
        else:
            break
    return float(np.max(np.abs(res), initial=0.0))


def coordinate_basis(
    model: mujoco.MjModel, data: mujoco.MjData, coords: Sequence[str], rtol: float = 1e-8
) -> np.ndarray:
    """Velocity basis of the closed chain in independent joint coordinates.

    The columns of ``N`` (``nv x k``) span the null space of the equality-constraint Jacobian at the
    configuration in ``data``, scaled so that the rows of the ``k`` named coordinates form the identity:
    ``qvel = N v`` for coordinate velocities ``v``, and a generalized force ``f`` acts on the coordinates
    as ``N^T f``. Runs ``mj_forward``.

    Parameters
    ----------
    model, data
        The model and an assembled configuration (see :func:`assemble`).
    coords
        Hinge or slide joints that parameterize the closed chain.
    rtol
        Singular values of the constraint Jacobian below ``rtol`` times the largest count as zero
        (redundant rows, such as the out-of-plane row of a ``connect`` in a planar loop, are then
        dropped even when the assembly leaves a tiny residual).

    Returns
    -------
    numpy.ndarray
        ``N``, shape ``(nv, k)``.

    Raises
    ------
    ModelError
        When the coordinates are not independent or leave freedoms of the chain out.
    """
    idx = _dofs(model, coords)
    _, jac = _equality_rows(model, data)
    null = np.eye(model.nv)
    if jac.shape[0]:
        _, sv, vt = np.linalg.svd(jac)
        rank = int(np.sum(sv > rtol * sv[0]))
        null = vt[rank:].T
    if null.shape[1] != len(idx) or np.linalg.matrix_rank(null[idx]) < len(idx):
        raise ModelError(f"{list(coords)} do not parameterize the {null.shape[1]} freedoms of the model")
    return null @ np.linalg.inv(null[idx])


def reduced_mass_matrix(model: mujoco.MjModel, data: mujoco.MjData, coords: Sequence[str]) -> np.ndarray:
    """Mass matrix of the closed chain in independent coordinates, ``N^T M N`` (armature included).

    Parameters
    ----------
    model, data
        The model and an assembled configuration (see :func:`assemble`).
    coords
        Independent hinge or slide joints (see :func:`coordinate_basis`).

    Returns
    -------
    numpy.ndarray
        Shape ``(k, k)``.
    """
    basis = coordinate_basis(model, data, coords)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    return basis.T @ full @ basis
