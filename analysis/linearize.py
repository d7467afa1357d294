"""Linearization of a MuJoCo model at an operating point into the continuous-time impedance at its ports.

What is linearized
    The smooth dynamics ``M(q) qdd = f(q, qd, act) + J^T F`` with ``f = qfrc_passive + qfrc_actuator
    - qfrc_bias`` (joint damping, armature, joint springs about ``springref``, tendon springs and
    dampers, gravity, actuator gains and biases) and the actuator activation dynamics
    ``act' = alpha(q, qd, act)``, about ``(q0, qd = 0, act0)`` with the controls held at their
    operating values. Contacts, joint limits and dry friction (``frictionloss``) are non-smooth and
    left out. By default (``hold=True``) the operating point is made an equilibrium by a constant
    generalized force on the independent DOFs, ``Q[idx] = -T^T f0`` (what a static servo or gravity
    feed-forward supplies; the closed chain's constraints carry the rest, so a loaded loop keeps its
    geometric stiffness). With ``hold=False`` the free dynamics are linearized at a possibly
    non-equilibrium point: the Jacobian of the vector field, with the ``dM/dq qdd0`` term of the free
    acceleration, and the affine drift dropped.

Equality constraints (closed chains)
    The dynamics are written in independent joint coordinates ``z`` on the constraint manifold (the
    null space of the equality-constraint Jacobian ``G`` at ``q0``): ``z`` are DOFs chosen greedily
    (the DOFs of joint ports first, then actuated joints, then model order) such that the others,
    ``dep``, are fixed by a
    set of independent rows of ``G`` (redundant rows dropped by rank). ``q(z)`` moves the chosen DOFs
    by ``z`` and solves the constraints for ``dep`` by Newton; ``T(z) = dq/dz = E_idx - E_dep
    G_dep^-1 G_idx`` maps ``zd`` to ``qd``. The rigid constraint is used, not MuJoCo's soft one.

Two routes to ``M``, ``B``, ``K``
    ``"structural"``: ``M = T^T M(q0) T`` from ``mj_fullM``; ``K`` and ``B`` by central finite
    differences of the reduced inverse-dynamics residual
    ``rho(z, zd) = T(z)^T [M(q(z)) T(z) zdd0 - f(q(z), T(z) zd, act)]`` (``zdd0`` the free reduced
    acceleration), which also yields the geometric stiffness of a loaded closed chain.
    ``"transition"``: central finite differences of the full simulated step (``mjd_transitionFD``,
    with one unit motor added on every DOF as the force input and all constraints disabled), turned
    into continuous time by inverting MuJoCo's semi-implicit step exactly:
    ``v' = v + h (M + h D)^-1 (f + u)``, ``q' = q (+) h v'``, ``act' = act + h alpha`` (``D`` is the
    implicitly integrated damping: ``B`` within the sparsity of ``M`` for ``implicit`` /
    ``implicitfast`` (damping between different kinematic trees stays explicit), the joint damping for
    ``Euler``; ``filterexact`` and ``dcmotor`` activations are integrated exactly, ``actearly`` ones
    act on the force within the step, both inverted). With ``Bv = dv'/du``:
    ``M + hD = h Bv^-1``, ``B = (M + hD)(I - dv'/dv)/h``, ``K_step = -(M + hD) dv'/dq / h``. The step
    is differenced from rest (``qfrc_applied`` cancels the smooth force), so no acceleration enters
    it; the terms of the continuous reduced Jacobian that carry the acceleration or the closed
    chain's curvature are added from the inertia and constraint geometry (:func:`_acceleration_terms`).
    The two routes then agree to finite-difference precision (measured: 1e-10 relative or better on
    every shipped device).

Port impedance
    With ``Jz = J T`` (port Jacobian in independent coordinates): when the ports cover the
    independent DOFs (``Jz`` square and invertible) and no activation state couples to the motion,
    ``Z = Jz^-T (M s + B + K/s) Jz^-1`` (form ``"rigid"``: entries ``M_ij s + B_ij + K_ij / s``).
    Otherwise (form ``"statespace"``) the admittance ``V = Jz zd`` driven by ``F`` through
    ``[z, zd, act]`` is inverted exactly (:mod:`analysis.minreal`) into rational entries.
    Ports that see dependent motions (``Jz`` without full row rank) have no impedance: refused.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from analysis.minreal import invert_admittance, rational_matrix
from analysis.mjcf import compile_spec, load_spec, lock_joints
from analysis.network import NPort, RationalMatrix, StateSpaceMatrix
from analysis.ports import ModelError, Port, model_ports, ports_jacobian, resolve_ports

__all__ = ["ROUTES", "OperatingPoint", "Linearization", "operating_point", "operating_model", "linearize"]

ROUTES = ("structural", "transition")
_U = np.finfo(float).eps
_ONE_DOF = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
_EQ_OFF = (
    mujoco.mjtDisableBit.mjDSBL_CONTACT
    | mujoco.mjtDisableBit.mjDSBL_LIMIT
    | mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
)
_FREE_OFF = mujoco.mjtDisableBit.mjDSBL_CONSTRAINT | mujoco.mjtDisableBit.mjDSBL_SENSOR
QposSpec = str | Sequence[float] | Mapping[str, float] | np.ndarray | None


@dataclass(frozen=True)
class OperatingPoint:
    """Where a model is linearized: configuration, controls and activations (velocities are zero).

    Attributes
    ----------
    qpos, ctrl, act
        ``(nq,)``, ``(nu,)``, ``(na,)``.
    held
        ``(nv,)`` booleans: DOFs given explicitly by name, kept when the configuration is moved onto the
        equality-constraint manifold.
    qfrc
        ``(nv,)`` constant generalized force applied at the operating point (``qfrc_applied``): the
        holding force that makes it an equilibrium, or zeros.
    """

    qpos: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray
    held: np.ndarray
    qfrc: np.ndarray


@dataclass(frozen=True)
class Linearization:
    """The linearized device at its ports.

    Attributes
    ----------
    ports
        The ports, in matrix order (block sizes ``port.size``).
    network
        ``NPort`` in impedance form with exact rational entries.
    route
        ``"structural"`` or ``"transition"``.
    form
        ``"rigid"`` (``Z = M_p s + B_p + K_p / s``) or ``"statespace"``.
    M, B, K
        Inertia, damping and stiffness in the independent coordinates ``coordinates`` (all joint
        DOFs when the model has no equality constraint), ``(r, r)``.
    coordinates
        Names of the DOFs used as independent coordinates ``z`` (a subset of ``dofs``).
    basis
        ``T`` (``nv x r``): joint velocities ``qd = T zd``; the identity without equality constraints.
    jacobian
        Port Jacobian in independent coordinates ``J T`` (``n x r``).
    port_M, port_B, port_K
        ``Jz^-T X Jz^-1`` for the rigid form, else ``None``.
    admittance
        ``V = C (sI - A)^-1 B F`` on the state ``[z, zd, act]`` (activations only where they couple).
    model
        The model that was linearized (after locking).
    dofs
        Names of the model's DOFs (``joint`` or ``joint[k]`` for multi-DOF joints).
    qpos, ctrl, act
        The operating point of ``model``.
    locked
        Joints removed from the model (requested and those locked through joint equalities).
    lock_method
        ``"removed"`` (deleted from an ``MjSpec`` copy, welded at the operating value) or ``None``.
    removed
        Names of what went with the locked joints, under ``"equalities"``, ``"actuators"``, ``"sensors"``.
    qpos_shift
        Norm of the move that put the requested configuration on the equality-constraint manifold.
    hold
        The constant generalized force (``qfrc_applied``, ``nv``) that holds the operating point in
        equilibrium (zeros when ``hold=False``); apply it in a simulation of the same point.
    """

    ports: tuple[Port, ...]
    network: NPort
    route: str
    form: str
    M: np.ndarray
    B: np.ndarray
    K: np.ndarray
    coordinates: tuple[str, ...]
    basis: np.ndarray
    jacobian: np.ndarray
    port_M: np.ndarray | None
    port_B: np.ndarray | None
    port_K: np.ndarray | None
    admittance: StateSpaceMatrix
    model: mujoco.MjModel
    dofs: tuple[str, ...]
    qpos: np.ndarray
    ctrl: np.ndarray
    act: np.ndarray
    locked: tuple[str, ...]
    lock_method: str | None
    removed: dict[str, tuple[str, ...]]
    qpos_shift: float
    hold: np.ndarray

    def __repr__(self) -> str:
        locked = f", locked {list(self.locked)}" if self.locked else ""
        return (
            f"<Linearization ports {list(self.port_names)} (rows {list(self.labels)}), {self.form} form, "
            f"{self.route} route, {len(self.coordinates)} coordinates{locked}>"
        )

    @property
    def port_names(self) -> tuple[str, ...]:
        """Port names in order."""
        return tuple(p.name for p in self.ports)

    @property
    def labels(self) -> tuple[str, ...]:
        """One label per row/column of the impedance matrix."""
        return tuple(lab for p in self.ports for lab in p.labels)

    def impedance(self, omega: np.ndarray | float) -> np.ndarray:
        """``Z(j omega)``, shape ``(F, n, n)``."""
        return self.network.freqresp(omega)


# ---------------------------------------------------------------------------------------------- helpers
def _dof_names(model: mujoco.MjModel) -> tuple[str, ...]:
    out = []
    for d in range(model.nv):
        j = int(model.dof_jntid[d])
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint#{j}"
        k = d - int(model.jnt_dofadr[j])
        out.append(name if model.jnt_type[j] in _ONE_DOF else f"{name}[{k}]")
    return tuple(out)


def _variant(model: mujoco.MjModel, disable: int) -> mujoco.MjModel:
    m = copy.copy(model)
    m.opt.disableflags |= disable
    m.opt.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    return m


def _smooth(model: mujoco.MjModel) -> mujoco.MjModel:
    """The model for evaluating smooth continuous-time forces: no constraints, no sensors, and actuator
    forces from the current activation (``actearly`` is a property of the discrete step)."""
    m = _variant(model, _FREE_OFF)
    m.actuator_actearly[:] = 0
    return m


def _full_m(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    out = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, out)
    return out


def _clean(x: np.ndarray, floor: float) -> np.ndarray:
    y = np.array(x, dtype=float)
    y[np.abs(y) <= floor] = 0.0
    return y


def _central(fn: Callable[[int, float], np.ndarray], n: int, eps: float) -> np.ndarray:
    """Columns ``(fn(k, +eps) - fn(k, -eps)) / (2 eps)`` for ``k < n``, stacked as ``(m, n)``."""
    cols = [(fn(k, eps) - fn(k, -eps)) / (2.0 * eps) for k in range(n)]
    return np.stack(cols, axis=-1) if cols else np.zeros((0, 0))


# ----------------------------------------------------------------------------------- operating point
def operating_point(model: mujoco.MjModel, qpos: QposSpec = None) -> OperatingPoint:
    """Resolve an operating-point request.

    Parameters
    ----------
    model
        Compiled model.
    qpos
        ``None``: ``model.qpos0`` with zero controls and activations; a keyframe name: its ``qpos``,
        ``ctrl`` and ``act``; a mapping ``{joint: value}`` for hinge/slide joints (others at
        ``qpos0``; these DOFs are held when the configuration is made consistent with equality
        constraints); or a full ``qpos`` vector (``nq`` numbers).

    Raises
    ------
    ModelError
        Unknown keyframe or joint, wrong length, non-finite values.
    """
    ctrl, act = np.zeros(model.nu), np.zeros(model.na)
    held = np.zeros(model.nv, dtype=bool)
    if qpos is None:
        q = model.qpos0.copy()
    elif isinstance(qpos, str):
        kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, qpos)
        if kid < 0:
            names = [
                mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_KEY, i) or f"#{i}" for i in range(model.nkey)
            ]
            raise ModelError(f"no keyframe named {qpos!r} (keyframes: {', '.join(names) or 'none'})")
        q, ctrl, act = (
            np.array(x[kid], dtype=float) for x in (model.key_qpos, model.key_ctrl, model.key_act)
        )
    elif isinstance(qpos, Mapping):
        q = model.qpos0.copy()
        for name, val in qpos.items():
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise ModelError(f"operating point: no joint named {name!r}")
            if model.jnt_type[jid] not in _ONE_DOF:
                raise ModelError(f"operating point: joint {name!r} is not a hinge or slide joint")
            q[model.jnt_qposadr[jid]] = float(val)
            held[model.jnt_dofadr[jid]] = True
    else:
        q = np.asarray(qpos, dtype=float).ravel()
        if q.size != model.nq:
            raise ModelError(f"operating point: qpos needs {model.nq} numbers, got {q.size}")
    if not np.all(np.isfinite(q)):
        raise ModelError("operating point: qpos must be finite")
    return OperatingPoint(q, ctrl, act, held, np.zeros(model.nv))


# ------------------------------------------------------------------------------- constraint manifold
class _Equalities:
    """Residual and Jacobian of a model's active equality constraints (contacts, limits, friction off)."""

    def __init__(self, model: mujoco.MjModel):
        self.m = _variant(model, _EQ_OFF)
        self.d = mujoco.MjData(self.m)

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        d, nv = self.d, self.m.nv
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(self.m, d)
        rows = np.flatnonzero(d.efc_type[: d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
        jac = np.asarray(d.efc_J[: d.nefc * nv]).reshape(d.nefc, nv)
        return d.efc_pos[rows].copy(), jac[rows].copy()


class _Manifold:
    """Independent joint coordinates ``z`` on the equality-constraint manifold around ``q0``.

    ``z`` are the DOFs ``idx`` (chosen greedily in the order ``prefer``, then model order, so that the
    remaining DOFs ``dep`` are determined by a set of independent constraint rows); ``q(z)`` moves
    ``idx`` by ``z`` and solves the constraints for ``dep`` by Newton, and
    ``T = dq/dz = E_idx - E_dep G_dep^-1 G_idx``.
    """

    def __init__(self, model: mujoco.MjModel, q0: np.ndarray, prefer: Sequence[int] = ()):
        self.eq = _Equalities(model)
        self.q0 = q0.copy()
        nv = model.nv
        g, jac = self.eq(q0)
        order = list(dict.fromkeys([int(i) for i in prefer] + list(range(nv))))
        self.rows = np.zeros(0, dtype=int)
        if g.size and np.any(jac):
            self.rows = _independent(jac, range(jac.shape[0]))
            null = np.linalg.svd(jac[self.rows])[2][self.rows.size :].T
            self.idx = _independent(null, order)
        else:
            self.idx = np.arange(nv)
        self.dep = np.setdiff1d(np.arange(nv), self.idx)
        self.constrained = self.dep.size > 0

    def point(self, z: np.ndarray) -> np.ndarray:
        """``q(z)`` on the manifold."""
        step = np.zeros(self.eq.m.nv)
        step[self.idx] = z
        mu = np.zeros(self.dep.size)
        for _ in range(50):
            q = self.q0.copy()
            step[self.dep] = mu
            mujoco.mj_integratePos(self.eq.m, q, step, 1.0)
            if not self.constrained:
                return q
            g, jac = self.eq(q)
            res = g[self.rows]
            if np.max(np.abs(res)) <= 1e-14 * (1.0 + np.max(np.abs(q))):
                return q
            mu = mu - np.linalg.solve(jac[np.ix_(self.rows, self.dep)], res)
        raise ModelError("cannot stay on the equality-constraint manifold near the operating point")

    def tangent(self, q: np.ndarray) -> np.ndarray:
        """``T = dq/dz`` at a manifold point ``q``."""
        nv = self.eq.m.nv
        t = np.zeros((nv, self.idx.size))
        t[self.idx, np.arange(self.idx.size)] = 1.0
        if self.constrained:
            _, jac = self.eq(q)
            gr = jac[self.rows]
            t[self.dep] = -np.linalg.solve(gr[:, self.dep], gr[:, self.idx])
        return t


def _independent(m: np.ndarray, order: Sequence[int] | range) -> np.ndarray:
    """Rows of ``m`` taken greedily in ``order`` while they raise the rank (SVD, relative 1e-9)."""
    rank = np.linalg.matrix_rank(m, tol=1e-9 * max(np.linalg.norm(m, 2), 1e-300))
    chosen: list[int] = []
    for i in order:
        if len(chosen) == rank:
            break
        trial = m[chosen + [i]]
        sv = np.linalg.svd(trial, compute_uv=False)
        if sv[-1] > 1e-9 * max(np.linalg.norm(m, 2), 1e-300):
            chosen.append(i)
    return np.array(chosen, dtype=int)


def _actuated_dofs(model: mujoco.MjModel) -> list[int]:
    """DOFs of joints driven by an actuator with a joint transmission, in actuator order."""
    trn = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
    return [
        int(model.jnt_dofadr[model.actuator_trnid[i, 0]])
        for i in range(model.nactuator)
        if int(model.actuator_trntype[i]) in trn
    ]


def _satisfy_equalities(
    model: mujoco.MjModel, qpos: np.ndarray, held: np.ndarray
) -> tuple[np.ndarray, float]:
    """Put ``qpos`` on the equality-constraint manifold, moving only dependent DOFs.

    The independent DOFs are chosen as in :class:`_Manifold`, held DOFs first, then actuated ones; the
    others are solved for by Newton.
    """
    order = list(np.flatnonzero(held)) + _actuated_dofs(model)
    man = _Manifold(model, qpos, order)
    g, _ = man.eq(qpos)
    if not man.constrained or np.max(np.abs(g), initial=0.0) <= 1e-14 * (1.0 + np.max(np.abs(qpos))):
        return qpos.copy(), 0.0
    clash = [d for d in man.dep if held[d]]
    if clash:
        names = _dof_names(model)
        raise ModelError(
            "the operating point over-determines the equality constraints: "
            + ", ".join(names[d] for d in clash)
            + " cannot be held"
        )
    try:
        q = man.point(np.zeros(man.idx.size))
    except ModelError:
        worst = float(np.max(np.abs(man.eq(qpos)[0])))
        raise ModelError(
            f"cannot put the operating point on the equality constraints (violated by {worst:.3g})"
        ) from None
    shift = np.zeros(model.nv)
    mujoco.mj_differentiatePos(man.eq.m, shift, 1.0, qpos, q)
    return q, float(np.linalg.norm(shift))


# ------------------------------------------------------------------------------------------ mechanics
@dataclass(frozen=True)
class _Mechanics:
    """Reduced linear model: ``M zdd + B zd + K z = T^T qfrc + G act``, ``act' = Az z + Azd zd + Aa act``."""

    m: np.ndarray
    b: np.ndarray
    k: np.ndarray
    g: np.ndarray
    az: np.ndarray
    azd: np.ndarray
    aa: np.ndarray


def _set(d: mujoco.MjData, op: OperatingPoint, q: np.ndarray, v: np.ndarray, act: np.ndarray) -> None:
    d.qpos[:] = q
    d.qvel[:] = v
    d.act[:] = act
    d.ctrl[: op.ctrl.size] = op.ctrl
    d.qfrc_applied[:] = op.qfrc


def _force_scale(d: mujoco.MjData, extra: np.ndarray) -> float:
    terms = [d.qfrc_bias, d.qfrc_passive, d.qfrc_actuator, d.qfrc_applied, d.qfrc_smooth, extra]
    return max(float(np.max(np.abs(t))) if t.size else 0.0 for t in terms)


def _act_scale(d: mujoco.MjData, q: np.ndarray, ctrl: np.ndarray) -> float:
    terms = [d.act_dot, d.act, ctrl, q]
    return max([1.0] + [float(np.max(np.abs(t))) for t in terms if t.size])


def _holding_force(model: mujoco.MjModel, op: OperatingPoint, man: _Manifold) -> np.ndarray:
    """Constant force on the independent DOFs that makes the operating point a (constrained) equilibrium.

    ``Q[idx] = -T^T f0`` (``T[idx] = I``), so ``T^T (f0 + Q) = 0``; the constraints carry the rest.
    """
    mf = _smooth(model)
    d = mujoco.MjData(mf)
    _set(d, op, op.qpos, np.zeros(model.nv), op.act)
    mujoco.mj_forward(mf, d)
    q = np.zeros(model.nv)
    q[man.idx] = -(man.tangent(op.qpos).T @ d.qfrc_smooth)
    return q


def _structural(model: mujoco.MjModel, op: OperatingPoint, man: _Manifold, eps: float) -> _Mechanics:
    mf = _smooth(model)
    d = mujoco.MjData(mf)
    q0, act0, ctrl = op.qpos, op.act, op.ctrl
    zero_v = np.zeros(model.nv)
    _set(d, op, q0, zero_v, act0)
    mujoco.mj_forward(mf, d)
    t0 = man.tangent(q0)
    m0 = _full_m(mf, d)
    mr = t0.T @ m0 @ t0
    zdd0 = np.linalg.solve(mr, t0.T @ d.qfrc_smooth)
    fscale = _force_scale(d, m0 @ t0 @ zdd0)
    ascale = _act_scale(d, q0, ctrl)
    r, na = t0.shape[1], model.na

    def rho(q: np.ndarray, t: np.ndarray, zd: np.ndarray, act: np.ndarray) -> np.ndarray:
        _set(d, op, q, t @ zd, act)
        mujoco.mj_forward(mf, d)
        ma = np.zeros(model.nv)
        mujoco.mj_mulM(mf, d, ma, t @ zdd0)
        return np.concatenate([t.T @ (ma - d.qfrc_smooth), d.act_dot])

    def along_z(k: int, h: float) -> np.ndarray:
        q = man.point(h * np.eye(r)[k])
        return rho(q, man.tangent(q), np.zeros(r), act0)

    def along_zd(k: int, h: float) -> np.ndarray:
        return rho(q0, t0, h * np.eye(r)[k], act0)

    def along_act(k: int, h: float) -> np.ndarray:
        return rho(q0, t0, np.zeros(r), act0 + h * np.eye(na)[k])

    dz, dzd = _central(along_z, r, eps), _central(along_zd, r, eps)
    da = _central(along_act, na, eps) if na else np.zeros((r + na, 0))
    floor, afloor = 64 * _U * fscale / eps, 64 * _U * ascale / eps
    return _Mechanics(
        m=_clean(mr, 64 * _U * float(np.max(np.abs(mr)))),
        b=_clean(dzd[:r], floor),
        k=_clean(dz[:r], floor),
        g=_clean(-da[:r], floor),
        az=_clean(dz[r:], afloor),
        azd=_clean(dzd[r:], afloor),
        aa=_clean(da[r:], afloor),
    )


def _tree_pattern(model: mujoco.MjModel) -> np.ndarray:
    """``(nv, nv)`` mask of the inertia sparsity: a DOF and its ancestors (MuJoCo keeps the implicit
    damping derivative in this pattern, so damping that couples different trees stays explicit)."""
    mask = np.eye(model.nv, dtype=bool)
    for i in range(model.nv):
        j = int(model.dof_parentid[i])
        while j >= 0:
            mask[i, j] = mask[j, i] = True
            j = int(model.dof_parentid[j])
    return mask


def _motor_spec(spec: mujoco.MjSpec) -> mujoco.MjSpec:
    """A copy of ``spec`` with a unit motor on every DOF (the generalized-force input of the step)."""
    s = spec.copy()
    width = {mujoco.mjtJoint.mjJNT_FREE: 6, mujoco.mjtJoint.mjJNT_BALL: 3}
    for j, js in enumerate(list(s.joints)):
        if not js.name:
            js.name = f"_lin_joint{j}"
        for k in range(width.get(js.type, 1)):
            act = s.add_actuator()
            act.name = f"_lin_motor{j}_{k}"
            act.trntype = mujoco.mjtTrn.mjTRN_JOINT
            act.target = js.name
            gear = np.zeros(6)
            gear[k] = 1.0
            act.gear = gear
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return s


def _transition(
    spec: mujoco.MjSpec | None, model: mujoco.MjModel, op: OperatingPoint, man: _Manifold, eps: float
) -> _Mechanics:
    integ = mujoco.mjtIntegrator
    if spec is None:
        raise ModelError("the transition route needs the model source (a path, XML or MjSpec)")
    if int(model.opt.integrator) not in (
        int(integ.mjINT_EULER),
        int(integ.mjINT_IMPLICIT),
        int(integ.mjINT_IMPLICITFAST),
    ):
        raise ModelError("the transition route supports the Euler, implicit and implicitfast integrators")
    if model.nhistory:
        raise ModelError("the transition route does not support delayed actuators")
    mt = compile_spec(_motor_spec(spec))
    mt.opt.disableflags |= _FREE_OFF
    nv, na, h = model.nv, model.na, float(model.opt.timestep)
    d = mujoco.MjData(mt)
    _set(d, op, op.qpos, np.zeros(nv), op.act)
    mujoco.mj_forward(mt, d)
    fscale = _force_scale(d, d.qfrc_smooth)
    ascale = _act_scale(d, op.qpos, op.ctrl)
    d.qfrc_applied[:] = op.qfrc - d.qfrc_smooth  # the step starts at rest: no acceleration terms in it
    nx = 2 * nv + na
    a = np.zeros((nx, nx))
    bu = np.zeros((nx, mt.nu))
    mujoco.mjd_transitionFD(mt, d, eps, True, a, bu, None, None)
    added = np.arange(model.nactuator, mt.nactuator)
    mom_all = np.zeros((mt.nactuator, nv))
    mujoco.mju_sparse2dense(mom_all, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
    mom = mom_all[added]
    bv = bu[nv : 2 * nv, mt.actuator_ctrladr[added]]
    mh = h * np.linalg.inv(bv @ np.linalg.inv(mom.T))
    avq, avv, ava = a[nv : 2 * nv, :nv], a[nv : 2 * nv, nv : 2 * nv], a[nv : 2 * nv, 2 * nv :]
    aaq, aav, aaa = a[2 * nv :, :nv], a[2 * nv :, nv : 2 * nv], a[2 * nv :, 2 * nv :]
    early = np.zeros(na)
    for i in range(model.nactuator):
        if model.actuator_actadr[i] >= 0 and model.actuator_actearly[i]:
            early[model.actuator_actadr[i] : model.actuator_actadr[i] + model.actuator_actnum[i]] = 1.0
    # actearly: the force uses act' = act + (act' - act), so dv'/d(act) = h W G (I - E + E A_aa) and
    # the early activations' own dependence on q, qd appears in dv'/dq, dv'/dqd
    g = mh @ ava @ np.linalg.inv(np.eye(na) - np.diag(early) + np.diag(early) @ aaa) / h
    b_direct = mh @ (np.eye(nv) - avv) / h
    b = b_direct + g @ np.diag(early) @ aav
    if int(model.opt.integrator) == int(integ.mjINT_EULER):
        euler_damp = not model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
        dmat = np.diag(model.dof_damping) if euler_damp else np.zeros((nv, nv))
    else:
        dmat = np.where(_tree_pattern(model), b_direct, 0.0)
    m = mh - h * dmat
    k = g @ np.diag(early) @ aaq - mh @ avq / h
    alpha = np.hstack([aaq, aav, aaa - np.eye(na)]) / h
    exact = (int(mujoco.mjtDyn.mjDYN_FILTEREXACT), int(mujoco.mjtDyn.mjDYN_DCMOTOR))
    for i in range(model.nactuator):
        if int(model.actuator_dyntype[i]) in exact and model.actuator_actadr[i] >= 0:
            # integrated exactly: act' = x + (act - x) e^(-h/tau), so scale the row by
            # (1/tau) / (1 - e^(-h/tau)) and take the diagonal from the logarithm
            j = int(model.actuator_actadr[i])
            decay = aaa[j, j]
            alpha[j] *= np.log(decay) / (decay - 1.0)
            alpha[j, 2 * nv + j] = np.log(decay) / h
    floor = 64 * _U * (fscale / eps + float(np.max(np.abs(m))) / h)
    afloor = 64 * _U * ascale / eps
    t0 = man.tangent(op.qpos)
    kr = t0.T @ _clean(k, floor) @ t0 + _acceleration_terms(model, op, man, t0, eps)
    return _Mechanics(
        m=_clean(t0.T @ m @ t0, 64 * _U * float(np.max(np.abs(m)))),
        b=_clean(t0.T @ _clean(b, floor) @ t0, floor),
        k=_clean(kr, floor),
        g=_clean(t0.T @ g, floor),
        az=_clean(alpha[:, :nv], afloor) @ t0,
        azd=_clean(alpha[:, nv : 2 * nv], afloor) @ t0,
        aa=_clean(alpha[:, 2 * nv :], afloor),
    )


def _acceleration_terms(
    model: mujoco.MjModel, op: OperatingPoint, man: _Manifold, t0: np.ndarray, eps: float
) -> np.ndarray:
    """What the reduced stiffness adds to ``T^T K_step T`` when the step was differenced at rest.

    Column ``k``: ``T^T (dM/dz_k) a_c + (dT/dz_k)^T (M a_c - f0) + T^T M (dT/dz_k) zdd0`` with ``f0``
    the smooth force at the operating point (hold included), ``zdd0`` the reduced acceleration and
    ``a_c = T zdd0``: the inertia and constraint-curvature terms. Without equality constraints only
    ``dM/dq a_c`` remains, zero at a held operating point.
    """
    mf = _smooth(model)
    d = mujoco.MjData(mf)
    _set(d, op, op.qpos, np.zeros(model.nv), op.act)
    mujoco.mj_forward(mf, d)
    f0, m0 = d.qfrc_smooth.copy(), _full_m(mf, d)
    zdd0 = np.linalg.solve(t0.T @ m0 @ t0, t0.T @ f0)
    a_c = t0 @ zdd0
    lam = m0 @ a_c - f0
    r = t0.shape[1]

    def along_z(k: int, h: float) -> np.ndarray:
        q = man.point(h * np.eye(r)[k])
        t = man.tangent(q)
        _set(d, op, q, np.zeros(model.nv), op.act)
        mujoco.mj_forward(mf, d)
        return t0.T @ _full_m(mf, d) @ a_c + t.T @ lam + t0.T @ m0 @ t @ zdd0

    return _central(along_z, r, eps)


def _coupled_activations(mech: _Mechanics) -> np.ndarray:
    """Activations both driven by the motion and acting back on it (directly or through others)."""
    drive = np.any(mech.az != 0, axis=1) | np.any(mech.azd != 0, axis=1)
    act = np.any(mech.g != 0, axis=0)
    link = mech.aa != 0
    for _ in range(drive.size):
        drive = drive | np.any(link & drive[None, :], axis=1)
        act = act | np.any(link & act[:, None], axis=0)
    return np.flatnonzero(drive & act)


def _admittance(mech: _Mechanics, jz: np.ndarray) -> tuple[StateSpaceMatrix, bool]:
    """``V = Jz zd`` driven by ``F`` on the state ``[z, zd, act_coupled]``; and whether any act couples."""
    r = mech.m.shape[0]
    keep = _coupled_activations(mech)
    na = keep.size
    minv = np.linalg.inv(mech.m)
    n = 2 * r + na
    a = np.zeros((n, n))
    a[:r, r : 2 * r] = np.eye(r)
    a[r : 2 * r, :r] = -minv @ mech.k
    a[r : 2 * r, r : 2 * r] = -minv @ mech.b
    if na:
        a[r : 2 * r, 2 * r :] = minv @ mech.g[:, keep]
        a[2 * r :, :r] = mech.az[keep]
        a[2 * r :, r : 2 * r] = mech.azd[keep]
        a[2 * r :, 2 * r :] = mech.aa[np.ix_(keep, keep)]
    b = np.zeros((n, jz.shape[0]))
    b[r : 2 * r] = minv @ jz.T
    c = np.zeros((jz.shape[0], n))
    c[:, r : 2 * r] = jz
    return StateSpaceMatrix(a, b, c, np.zeros((jz.shape[0], jz.shape[0]))), na > 0


def _to_ports(x: np.ndarray, tinv: np.ndarray) -> np.ndarray:
    """``tinv^T x tinv`` with entries below its roundoff (``~ u ||tinv||^2 max|x|``) set to zero."""
    floor = 64 * _U * float(np.linalg.norm(tinv, 2)) ** 2 * float(np.max(np.abs(x)))
    return _clean(tinv.T @ x @ tinv, floor)


def _rigid_entries(pm: np.ndarray, pb: np.ndarray, pk: np.ndarray) -> RationalMatrix:
    n = pm.shape[0]
    num = np.zeros((n, n, 3))
    den = np.zeros((n, n, 3))
    with_k = pk != 0
    num[..., 0] = np.where(with_k, pm, 0.0)
    num[..., 1] = np.where(with_k, pb, pm)
    num[..., 2] = np.where(with_k, pk, pb)
    den[..., 1] = np.where(with_k, 1.0, 0.0)
    den[..., 2] = np.where(with_k, 0.0, 1.0)
    return RationalMatrix(num, den, np.zeros((n, n)))


def _check_not_locked(full: mujoco.MjModel, ports: Sequence[str | Port], locked: Sequence[str]) -> None:
    declared = model_ports(full)
    for p in ports:
        port = p if isinstance(p, Port) else declared.get(p, Port(p, "joint", (p,)))
        hit = [j for j in port.targets if port.kind == "joint" and j in locked]
        if hit:
            raise ModelError(f"port {port.name!r} uses the locked joint {hit[0]!r}")


def _locked(
    model: str | os.PathLike[str] | mujoco.MjSpec | mujoco.MjModel, qpos: QposSpec, lock: Sequence[str]
) -> tuple[
    mujoco.MjSpec | None,
    mujoco.MjModel,
    mujoco.MjModel,
    OperatingPoint,
    tuple[str, ...],
    dict[str, tuple[str, ...]],
    np.ndarray,
]:
    """The first half of :func:`linearize`: ``(spec, full, model, op, locked, removed, shift)``, the
    model compiled (``full``), its ``lock`` joints removed at the operating point (``model``, its
    spec and operating point ``op``), what went with them and the equalities' shift of ``qpos``."""
    if isinstance(model, mujoco.MjModel):
        if lock:
            raise ModelError("locking joints needs the model source (a path, XML or MjSpec)")
        spec, full = None, model
    else:
        spec = load_spec(model)
        full = compile_spec(spec)
    op = operating_point(full, qpos)
    held = op.held.copy()
    for j in lock:
        jid = mujoco.mj_name2id(full, mujoco.mjtObj.mjOBJ_JOINT, j)
        if jid < 0:
            raise ModelError(f"cannot lock {j!r}: no joint of that name in the model")
        held[full.jnt_dofadr[jid]] = True
    qfull, shift = _satisfy_equalities(full, op.qpos, held)
    removed: dict[str, tuple[str, ...]] = {"equalities": (), "actuators": (), "sensors": ()}
    if lock:
        lk = lock_joints(spec, full, qfull, lock)
        spec, mdl, locked = lk.spec, lk.model, lk.locked
        op = OperatingPoint(qfull[lk.qpos], op.ctrl[lk.ctrl], op.act[lk.act], held[lk.dofs], np.zeros(mdl.nv))
        removed = {
            "equalities": lk.removed_equalities,
            "actuators": lk.removed_actuators,
            "sensors": lk.removed_sensors,
        }
    else:
        mdl, locked = full, ()
        op = OperatingPoint(qfull, op.ctrl, op.act, held, op.qfrc)
    return spec, full, mdl, op, tuple(locked), removed, shift


def operating_model(
    model: str | os.PathLike[str] | mujoco.MjSpec, *, qpos: QposSpec = None, lock: Sequence[str] = ()
) -> tuple[mujoco.MjModel, np.ndarray]:
    """The compiled model that :func:`linearize` linearizes and its operating point, without the
    linearization: ``(model, qpos)``, the ``lock`` joints removed (welded at their operating values).

    The simulator compiles the devices with the terminations' armature and damping added through
    this (:func:`teleop.sim.plan.compile_plan`): the same model as ``linearize(...).model``, the same
    ``qpos``, at a fraction of the cost.

    Raises
    ------
    ModelError
        Bad model, joint or keyframe.
    """
    _, _, mdl, op, _, _, _ = _locked(model, qpos, lock)
    return mdl, op.qpos


def linearize(
    model: str | os.PathLike[str] | mujoco.MjSpec | mujoco.MjModel,
    ports: Sequence[str | Port],
    *,
    qpos: QposSpec = None,
    lock: Sequence[str] = (),
    route: str = "structural",
    hold: bool = True,
    eps: float = 1e-6,
) -> Linearization:
    """Linearize a model at an operating point into the impedance at the named ports.

    Parameters
    ----------
    model
        MJCF path, XML string, ``MjSpec`` (copied, not modified) or compiled ``MjModel`` (structural
        route without locking only: both other features edit the spec).
    ports
        Declared port names, bare joint names or :class:`Port` objects, in matrix order.
    qpos
        Operating point, see :func:`operating_point` (of the model before locking).
    lock
        Joints to remove, welded at their operating values.
    route
        ``"structural"`` or ``"transition"`` (see the module docstring).
    hold
        Hold the operating point in equilibrium with a constant generalized force on the independent
        DOFs (``Linearization.hold``; gravity and springs loaded as a static servo would hold them);
        ``False`` linearizes the free dynamics there (the Jacobian of the vector field, affine drift
        dropped).
    eps
        Finite-difference step (m or rad, m/s or rad/s, activation units).

    Returns
    -------
    Linearization

    Raises
    ------
    ModelError
        Bad model, port, joint, keyframe or route; ports that do not see independent motions.
    """
    if route not in ROUTES:
        raise ModelError(f"unknown route {route!r} (expected {' or '.join(ROUTES)})")
    if not (np.isfinite(eps) and eps > 0):
        raise ModelError("eps must be a positive number")
    spec, full, mdl, op, locked, removed, shift = _locked(model, qpos, lock)
    if mdl.nv == 0:
        raise ModelError("no degree of freedom left to linearize")
    _check_not_locked(full, ports, locked)
    pts = resolve_ports(mdl, ports)
    prefer = [
        int(mdl.jnt_dofadr[mujoco.mj_name2id(mdl, mujoco.mjtObj.mjOBJ_JOINT, j)])
        for p in pts
        if p.kind == "joint"
        for j in p.targets
    ]
    man = _Manifold(mdl, op.qpos, prefer + _actuated_dofs(mdl))
    if man.idx.size == 0:
        raise ModelError("the equality constraints leave no independent degree of freedom")
    if hold:
        op = replace(op, qfrc=_holding_force(mdl, op, man))
    mech = _structural(mdl, op, man, eps) if route == "structural" else _transition(spec, mdl, op, man, eps)

    data = mujoco.MjData(mdl)
    data.qpos[:] = op.qpos
    t0 = man.tangent(op.qpos)
    jz = ports_jacobian(mdl, data, pts) @ t0
    n, r = jz.shape
    sv = np.linalg.svd(jz, compute_uv=False)
    if n > r or sv[-1] <= 1e-9 * max(sv[0], 1e-300):
        raise ModelError(
            f"the ports ({n} DOFs) do not see independent motions of the device ({r} independent DOFs): "
            "their impedance does not exist"
        )
    adm, coupled = _admittance(mech, jz)
    sizes = [p.size for p in pts]
    names = [p.name for p in pts]
    if n == r and not coupled:
        tinv = np.linalg.inv(jz)
        pm, pb, pk = (_to_ports(x, tinv) for x in (mech.m, mech.b, mech.k))
        net = NPort.from_rational(_rigid_entries(pm, pb, pk), "impedance", sizes, names=names)
        form = "rigid"
    else:
        pm = pb = pk = None
        mass, direct, a_z, b_z, c_z = invert_admittance(adm.a, adm.b, adm.c)
        net = NPort.from_rational(
            rational_matrix(mass, direct, a_z, b_z, c_z), "impedance", sizes, names=names
        )
        form = "statespace"
    return Linearization(
        ports=pts,
        network=net,
        route=route,
        form=form,
        M=mech.m,
        B=mech.b,
        K=mech.k,
        coordinates=tuple(_dof_names(mdl)[i] for i in man.idx),
        basis=t0,
        jacobian=jz,
        port_M=pm,
        port_B=pb,
        port_K=pk,
        admittance=adm,
        model=mdl,
        dofs=_dof_names(mdl),
        qpos=op.qpos,
        ctrl=op.ctrl,
        act=op.act,
        locked=tuple(locked),
        lock_method="removed" if locked else None,
        removed=removed,
        qpos_shift=shift,
        hold=op.qfrc,
    )
