"""Passivity of a continuous device driven through a zero-order hold by a sampled controller.

The ``hardware`` basis (DESIGN.md): a real rig has a continuous device and a continuous hand around a
sampled controller, so passivity must hold for the *continuous* port, intersample behaviour included.

The model
---------
At the ``n`` port DOFs the device obeys ``M a + D v + K_d x = F + u`` (``F`` the outside's force, ``u``
the actuator force), linearized at rest. The controller samples the port positions ``x[k] = x(kT)``
(velocity by backward difference, optionally filtered, delays in whole samples: all inside ``H``) and
holds ``u(t) = u[k] = -(H x)[k]`` over ``[kT, (k + 1) T)``: ``H(z)`` maps sampled positions to held
forces (as an impedance: positive ``H`` resists). Energy into the port is

``E = Delta(1/2 v^T M v + 1/2 x^T K_d x) + int v^T D v dt + sum_k (H x)[k]^T Delta x[k]``,

``Delta x[k] = x[k + 1] - x[k]``. Over one sample, for a given ``Delta x[k]``, ``int v^T D_s v dt`` is
smallest, ``Delta x^T D_s Delta x / T`` (``D_s`` the symmetric part; Jensen), when the velocity is
constant over the sample, which a hand can always approach (forces concentrated at the sample
instants). So the device is passive for every hand iff the discrete form
``sum_k Delta x[k]^T (D_s / T) Delta x[k] + (H x)[k]^T Delta x[k]`` is bounded below from rest, i.e.

* ``H`` is stable: the law's own poles inside the unit circle, or on it (``z != 1``) and simple with
  the normalized residue ``N_p = T Res_p H / ((p - 1) p)`` Hermitian positive semidefinite (the
  residue of ``Z(z) = D + T H(z) / (z - 1)``, the port's impedance in the pairing of ``Delta x / T``,
  divided by ``p``: the Cayley image ``s' = (z - 1) / (z + 1)`` maps it to ``N_p / (2 cos^2(theta_p / 2))``,
  the continuous residue, which must be Hermitian PSD; :func:`circle_poles`),
* ``H(1) + K_d`` is symmetric positive semidefinite (the residue of the pole at ``z = 1`` of
  ``T H(z) / (z - 1)`` with the device's own stiffness: a static coupling that stores energy; a
  non-symmetric one is circulatory and is pumped by slow cycles, a negative one by a slow drift),
* ``D_s - Phi(theta) >= 0`` (positive semidefinite) for every ``theta = omega T`` in ``(0, pi]``, with

  ``Phi(theta) = T / (2 (1 - cos theta)) He[(1 - e^{-j theta}) H(e^{j theta})]
  = T / (2 sin(theta / 2)) He[j e^{-j theta / 2} H(e^{j theta})]``,

necessary and sufficient (the boundary itself included) when ``D`` is the damping of the *whole* device
in port coordinates (the ports cover its independent DOFs). With ``n = 1`` it is Colgate & Schenkel's
``b >= T / (2 (1 - cos wT)) Re[(1 - e^{-jwT}) H(e^{jwT})]``. Where the ports do not cover the device
(free internal DOFs) the smallest dissipation compatible with the port motion replaces ``D``
(:func:`effective_damping`): then the condition is only sufficient.

``theta -> 0`` is treated analytically: ``Phi = He(j H_0) / theta + He(H_0) / 2 - He(H_1) + O(theta)``
with ``H_0 = H(1)``, ``H_1 = dH/dz (1)``; the ``1 / theta`` term vanishes iff ``H_0`` is symmetric, and
the finite limit is taken as the mean of ``Phi(+h)`` and ``Phi(-h)`` (the odd term cancels).

Lossless poles of the law on the circle (a virtual environment's undamped masses and springs): near
such a pole ``p = e^{j theta_p}``, on the circle ``z = p e^{j delta}``, ``He Z = -He(N_p) / 2 +
A / delta + O(1)`` with ``N_p = He N_p + j A``. A non-Hermitian residue (``A != 0``) draws without
bound just beside the resonance (margin ``-inf``); a Hermitian one with a negative eigenvalue ``lam``
leaves ``He Z`` finite, yet a port moving at the resonance, ``Delta x[k] = Re(w p^k)`` (``w`` its
eigenvector), drives the law's mode linearly in time and takes in ``lam N^2 / (4 T)`` (per unit
amplitude squared; ``lam N^2 / (2 T)`` at ``p = -1``) after ``N`` samples, which no damping pays
for (the ``resonance`` witness).

The electrical lag
------------------
A motor whose winding lags (``t_e u' = u_c - u``, ``t_e = L / R``) turns the held command ``u_c[k]``
into ``u(kT + s) = u_c[k] + w[k] e^{-s / t_e}`` with ``w[k] = u(kT) - u_c[k]`` (:class:`MotorLag`).
For a given ``Delta x[k]`` the hand's best velocity within the sample minimizes
``int v^T D_s v - v^T u ds``: ``v(s) = Delta x / T + D_s^-1 (psi(s) o w) / 2`` with ``psi`` the
transient's shape less its mean, and the sample's energy becomes

``Delta x^T D_s Delta x / T - u_mean[k]^T Delta x[k] - w[k]^T Q w[k] / 4``,
``Q = D_s^-1 o G``, ``G_ij = int_0^T psi_i psi_j ds``,

``u_mean = m(z) u_c`` the torque's mean over the sample (what the simulator applies at its step). Both
are linear in ``Delta x`` (``w = H Delta x / (z - a)``), so the condition keeps its form with ``H``
replaced by ``m H`` and ``Phi`` increased by the harvest ``T / 4 W^H Q W`` (positive semidefinite; it
vanishes as ``t_e -> 0``). It needs ``D_s`` positive definite (an undamped direction takes the
transient for free: ``inconclusive``), and a law with lossless modes is outside it (``inconclusive``).

Position quantization and Coulomb friction (Abbott & Okamura)
--------------------------------------------------------------
With an encoder of resolution ``Delta_i`` and Coulomb friction ``f_c,i`` per DOF, a hand that dithers
the device across an encoder edge by a tiny amplitude toggles the quantization error between ``0`` and
``Delta`` every sample at no viscous cost; the controller then delivers ``H(-1) Delta d / 2`` per sample
against the friction's ``f_c d``. Passivity therefore needs (:func:`dither_condition`)

``f_c,i >= (H_ii(-1) Delta_i + sum_{j != i} |H_ij(-1)| Delta_j) / 2``

(necessary; for a 1-DOF spring ``H = K`` it is Abbott & Okamura's ``K <= 2 f_c / Delta``, which with
``K <= 2 b / T`` is their necessary and sufficient pair).

Everything here takes ``H`` as a vectorized callable, so the law itself (``controllers``) stays the one
definition; :mod:`teleop.sim.hardware_basis` builds it from the scenario's law and checks witnesses by a
fine-step simulation of the continuous device.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from analysis.errors import UserError
from analysis.frequency import refine_minima
from analysis.results import jsonable

__all__ = [
    "TransferFn",
    "MotorLag",
    "electrical_lag",
    "HardwareWitness",
    "HardwareResult",
    "sampling_term",
    "static_limit",
    "effective_damping",
    "hardware_passivity",
    "dither_condition",
    "wall_transfer",
    "zwidth_kmax",
    "colgate_schenkel_damping",
    "colgate_schenkel_kmax",
    "abbott_okamura_kmax",
    "brown_colgate_damping",
    "zoh_filter_damping",
    "peb_damping",
    "sampled_device_term",
    "CirclePole",
    "circle_poles",
]

TransferFn = Callable[[np.ndarray], np.ndarray]
"""``H(z)``: complex ``(F,)`` -> ``(F, n, n)`` (sampled positions -> held forces, as an impedance)."""

_TOL = 1e-9
"""Relative tolerance of the semidefiniteness tests (of the largest entry of ``D`` and ``Phi``)."""
_H_LIMIT = 6e-6
"""Step (rad) of the symmetric average that gives ``Phi(0+)`` (rounding ``eps / h`` vs ``h^2``)."""
_CIRCLE = 1e-9
"""A law pole with ``| |p| - 1 | <= _CIRCLE`` is on the unit circle (a lossless internal mode)."""
_SAME_POLE = 1e-7
"""Law poles closer than this are one pole of ``H`` (repeated eigenvalues of a symmetric mesh)."""
_BEAT = 0.25
"""rad/sample: a witness this far from every lossless resonance of the law beats with its free mode in
at most 25 samples (preferred: a fine-step run of a few hundred samples confirms it)."""
_CONTOUR = 64
"""Points of the circle around a pole on which its residue is taken (trapezoid: exact to ``4^-64``)."""


def _he(a: np.ndarray) -> np.ndarray:
    return (a + np.conj(np.swapaxes(a, -1, -2))) / 2


# ---------------------------------------------------------------------- the motors' electrical lag
def electrical_lag(tau: float, dt: float) -> tuple[float, float]:
    """The exact step of the first-order lag ``tau x' = m - x`` with ``m`` held over a step ``dt``:
    ``(a, beta)`` with ``x_{k+1} = a x_k + (1 - a) m_k``, ``a = exp(-dt / tau)``, and the mean of ``x``
    over the step ``m_k + beta (x_k - m_k)``, ``beta = (tau / dt) (1 - a)``; ``(0, 0)`` for ``tau = 0``
    (no lag)."""
    if tau <= 0.0:
        return 0.0, 0.0
    a = float(np.exp(-dt / tau))
    return a, float(tau / dt * -np.expm1(-dt / tau))


@dataclass(frozen=True)
class MotorLag:
    """The motors' electrical lag at the port DOFs: the torque follows the held command ``u_c[k]`` as
    ``t_e u' = u_c - u`` (``t_e = L / R`` per DOF, ``0``: no lag), so within sample ``k``

    ``u(kT + s) = u_c[k] + w[k] e^{-s / t_e}``, ``w[k] = u(kT) - u_c[k]``.

    Against the zero-order hold this changes two things (module docstring, "The electrical lag"): the
    torque's mean over the sample is ``m(z) u_c`` with ``m = (1 - beta) + beta (1 - a) / (z - a)``
    (:func:`electrical_lag`), and a hand can take the intersample transient ``w[k] psi(s)``
    (``psi = e^{-s / t_e}`` less its mean) at a viscous cost: at best ``w^T Q w / 4`` per sample,
    ``Q = D_s^-1 o G`` (Hadamard product) with ``G_ij = int_0^T psi_i psi_j ds``.

    Attributes
    ----------
    tau
        ``(n,)`` electrical time constants (s).
    dt
        Sample period ``T`` (s).
    """

    tau: np.ndarray
    dt: float

    @classmethod
    def of(cls, tau: np.ndarray | float | None, dt: float, n: int) -> MotorLag | None:
        """The lag of ``n`` DOFs (a scalar broadcasts), or ``None`` where no DOF has one."""
        if tau is None:
            return None
        t = np.broadcast_to(np.asarray(tau, dtype=float), (n,)).copy()
        if np.any(~np.isfinite(t)) or np.any(t < 0):
            raise UserError("the electrical time constants must be finite and >= 0 s")
        return cls(t, float(dt)) if np.any(t > 0) else None

    @property
    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """``(a, beta)`` per DOF (:func:`electrical_lag`)."""
        ab = np.array([electrical_lag(float(t), self.dt) for t in self.tau]).reshape(-1, 2)
        return ab[:, 0], ab[:, 1]

    @property
    def poles(self) -> np.ndarray:
        """The lag's own poles ``a`` (inside the unit circle), of the DOFs that have one."""
        return self.coefficients[0][self.tau > 0].astype(complex)

    def mean(self, h: TransferFn) -> TransferFn:
        """``m(z) H(z)``: sampled positions to the torque's mean over each sample."""
        a, beta = self.coefficients

        def hm(z: np.ndarray) -> np.ndarray:
            z = np.atleast_1d(np.asarray(z, dtype=complex))
            m = (1.0 - beta) + beta * (1.0 - a) / (z[:, None] - a)
            return m[:, :, None] * np.asarray(h(z), dtype=complex)

        return hm

    def gram(self) -> np.ndarray:
        """``G_ij = int_0^T psi_i(s) psi_j(s) ds`` (``(n, n)``; rows of DOFs without lag are zero)."""
        T, t = self.dt, self.tau
        on = t > 0
        ti = np.where(on, t, 1.0)
        mean = np.where(on, ti * -np.expm1(-T / ti), 0.0)  # int_0^T e^{-s / t_e} ds
        tij = ti[:, None] * ti[None, :] / (ti[:, None] + ti[None, :])
        both = np.outer(on, on)
        g = np.where(both, tij * -np.expm1(-T / tij), 0.0) - np.outer(mean, mean) / T
        return (g + g.T) / 2

    def profile(self, substeps: int) -> np.ndarray:
        """``(substeps, n)``: the mean of ``e^{-s / t_e}`` over each of ``substeps`` equal parts of a
        sample (``0`` where a DOF has no lag; less ``beta`` it is ``psi``'s mean over the part)."""
        T, t = self.dt, self.tau
        on = t > 0
        ti = np.where(on, t, 1.0)
        h = T / substeps
        s = h * np.arange(substeps)[:, None]
        return np.where(on, np.exp(-s / ti) * ti * -np.expm1(-h / ti) / h, 0.0)

    def harvest(self, h: TransferFn, ds: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """``(F, n, n)``: ``T / 4 W^H Q W`` at ``e^{j theta}``, ``W(z) = H(z) / (z - a)`` (per output
        DOF): the damping a hand's best intersample motion takes from the torque's transient."""
        theta = np.atleast_1d(np.asarray(theta, dtype=float))
        z = np.exp(1j * theta)
        a, _ = self.coefficients
        w = np.asarray(h(z), dtype=complex) / (z[:, None] - a)[:, :, None]
        q = np.linalg.inv(ds) * self.gram()
        out = np.conj(np.swapaxes(w, -1, -2)) @ q @ w
        return self.dt / 4.0 * _he(out)


# ---------------------------------------------------------------------- the sampling term
def sampling_term(h: TransferFn, dt: float, theta: np.ndarray) -> np.ndarray:
    """``Phi(theta) = T / (2 sin(theta/2)) He[j e^{-j theta/2} H(e^{j theta})]`` (``(F, n, n)`` Hermitian).

    The damping the sampled controller costs at ``theta = omega T`` (``0 < |theta| <= pi``); with
    ``H = K + B (1 - z^-1) / T`` it is ``K T / 2 - B cos theta``.
    """
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    z = np.exp(1j * theta)
    hz = np.asarray(h(z), dtype=complex)
    rot = (1j * np.exp(-0.5j * theta))[:, None, None]
    return dt / (2.0 * np.sin(theta / 2.0))[:, None, None] * _he(rot * hz)


def static_limit(h: TransferFn, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H_0, skew, Phi_0)``: ``H(1)``, its skew part ``(H_0 - H_0^T) / 2`` (the ``1/theta`` term of
    ``Phi`` is ``T j skew / theta``) and the finite part ``Phi(0+)`` (real symmetric)."""
    h0 = np.asarray(h(np.array([1.0 + 0j])), dtype=complex)[0].real
    skew = (h0 - h0.T) / 2
    pair = sampling_term(h, dt, np.array([_H_LIMIT, -_H_LIMIT]))
    phi0 = ((pair[0] + pair[1]) / 2).real
    return h0, skew, (phi0 + phi0.T) / 2


def effective_damping(B: np.ndarray, J: np.ndarray) -> np.ndarray:
    """The least dissipation ``v^T D_eff v = min {zd^T B_s zd : J zd = v}`` at ports of velocity ``v = J zd``.

    ``B`` (``r x r``) is the device damping in independent coordinates, ``J`` (``n x r``, full row rank)
    the port Jacobian. With ``J`` square it is ``J^-T B_s J^-1``; otherwise the minimum over the
    internal motions (null space of ``J``), a lower bound on what the device really dissipates.
    """
    bs = (np.asarray(B, dtype=float) + np.asarray(B, dtype=float).T) / 2
    J = np.asarray(J, dtype=float)
    p = np.linalg.pinv(J)
    u, s, vt = np.linalg.svd(J)
    rank = int(np.sum(s > 1e-12 * max(s.max(initial=0.0), 1e-300)))
    if rank < J.shape[0]:
        raise UserError("the ports see dependent motions (port Jacobian without full row rank)")
    null = vt[rank:].T
    d = p.T @ bs @ p
    if null.shape[1]:
        bnn = null.T @ bs @ null
        bnp = null.T @ bs @ p
        d = d - bnp.T @ np.linalg.pinv(bnn, rcond=1e-12) @ bnp
    return (d + d.T) / 2


# ---------------------------------------------------------------------- results
@dataclass(frozen=True)
class HardwareWitness:
    """An input that draws energy out of the continuous port: the witness of ``not_passive``.

    Attributes
    ----------
    kind
        ``"sinusoid"``: the port moves by ``Delta x[k] = amplitude Re(direction e^{j theta k})`` in
        sample ``k``, at constant velocity within the sample (what the hand's forces at the sample
        instants make it do); ``"ramp"``: it moves by ``amplitude direction / samples`` per sample for
        ``samples`` samples (a slow drift along a negative static stiffness); ``"dither"``: the DOF
        where ``direction`` is 1 dithers across an encoder edge by ``amplitude (-1)^k`` while the
        others toggle their counts in the signs of ``direction`` at vanishing amplitude (``power`` is
        then per unit ``amplitude``, not its square); ``"resonance"``: the port moves by
        ``Delta x[k] = amplitude Re(direction e^{j theta k})`` at a lossless pole of the law, from rest,
        for ``samples`` samples, and ``power`` is the coefficient of the energy's growth,
        ``E(N) = power N^2 amplitude^2`` (J; negative: drawn out).
    omega, theta
        Frequency (rad/s) and ``omega T``.
    direction
        Unit complex vector (``(n,)``) of the displacement per sample.
    power
        Predicted mean power into the port (W) for ``amplitude = 1`` (negative: energy flows out),
        steady state (the stored energy's change over whole periods is zero).
    samples
        Samples to run (whole periods; the ramp's length).
    verified
        ``None`` until checked by a second route; then whether a fine-step simulation of the continuous
        device agreed (:mod:`teleop.sim.hardware_basis`).
    measured
        The simulated mean power (W, ``amplitude = 1``) when verified.
    """

    kind: str
    omega: float
    theta: float
    direction: np.ndarray
    power: float
    samples: int
    verified: bool | None = None
    measured: float | None = None

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "kind": self.kind,
                "omega": self.omega,
                "theta": self.theta,
                "direction": {"real": self.direction.real, "imag": self.direction.imag},
                "power": self.power,
                "samples": self.samples,
                "verified": self.verified,
                "measured": self.measured,
            }
        )


@dataclass(frozen=True)
class HardwareResult:
    """The hardware-basis passivity verdict of a port set.

    Attributes
    ----------
    basis
        ``"hardware"``.
    verdict
        ``"passive"``, ``"not_passive"`` (with a witness) or ``"inconclusive"`` (a sufficient condition
        fails, or the law is outside the model: see ``detail``).
    sufficient_only
        Whether the condition used is only sufficient (ports that do not cover the device).
    margin
        ``min over theta of lambda_min(D_s - Phi(theta))`` (N s/m or N m s/rad): the damping to spare
        (negative: missing); ``-inf`` for a non-symmetric static coupling.
    omega_peak
        Where the margin is smallest (rad/s; ``0`` for the static limit).
    witness
        :class:`HardwareWitness` or ``None``.
    detail
        One sentence on what decided the verdict.
    dt
        Sample period (s).
    required
        For one DOF: the device damping the controller needs, ``max_theta Phi(theta)``; else ``None``.
    dither
        Per DOF the Coulomb friction the dither mode needs (``None`` without quantization).
    """

    basis: str
    verdict: str
    sufficient_only: bool
    margin: float
    omega_peak: float
    witness: HardwareWitness | None
    detail: str
    dt: float = 0.0
    required: float | None = None
    dither: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def passive(self) -> bool:
        return self.verdict == "passive"

    def summary(self) -> str:
        """One line: ``hardware: passive``, ``hardware: passive (sufficient condition)``, ``hardware: not
        passive``, ``hardware: inconclusive``."""
        word = self.verdict.replace("_", " ")
        if self.verdict == "passive" and self.sufficient_only:
            word += " (sufficient condition)"
        return f"hardware: {word}"

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "basis": self.basis,
                "verdict": self.verdict,
                "summary": self.summary(),
                "sufficient_only": self.sufficient_only,
                "margin": self.margin,
                "omega_peak": self.omega_peak,
                "witness": None if self.witness is None else self.witness.to_json(),
                "detail": self.detail,
                "dt": self.dt,
                "required": self.required,
                "dither": self.dither,
                **self.extra,
            }
        )


# ---------------------------------------------------------------------- the condition
def _theta_grid(points: int, periods: int) -> np.ndarray:
    """``(0, pi]``: log-spaced near 0, linear across (dense enough for ``periods`` delay periods), ``pi``."""
    lin = np.linspace(0.0, np.pi, max(points, 24 * periods) + 1)[1:]
    low = np.pi * np.logspace(-6, -1, points // 4)
    return np.unique(np.concatenate([low, lin]))


def _margins(D: np.ndarray, phi: np.ndarray) -> np.ndarray:
    return np.linalg.eigvalsh(D[None] - phi)[:, 0]


@dataclass(frozen=True)
class CirclePole:
    """A pole of the law on the unit circle and its residue condition (:func:`circle_poles`).

    Attributes
    ----------
    z
        The pole (``|z| = 1``, ``Im z >= 0``, ``z != 1``).
    residue
        ``N = T Res_z H / ((z - 1) z)`` (``(n, n)`` complex): must be Hermitian PSD.
    simple
        Whether the pole of ``H`` is simple (its ``(z - p)^-2`` coefficient vanishes).
    skew
        Largest entry of the anti-Hermitian part of ``N``.
    hermitian
        Whether ``skew`` is within the tolerance.
    min_eig
        Smallest eigenvalue of ``He N``.
    ok
        Simple, Hermitian and PSD (relative tolerance ``1e-9`` of the condition's scale).
    """

    z: complex
    residue: np.ndarray
    simple: bool
    skew: float
    hermitian: bool
    min_eig: float
    ok: bool

    @property
    def theta(self) -> float:
        return float(np.angle(self.z))

    def to_json(self) -> dict[str, Any]:
        return jsonable(
            {
                "theta": self.theta,
                "residue": {"real": self.residue.real, "imag": self.residue.imag},
                "simple": self.simple,
                "skew": self.skew,
                "hermitian": self.hermitian,
                "min_eig": self.min_eig,
                "ok": self.ok,
            }
        )


def circle_poles(h: TransferFn, dt: float, poles: np.ndarray, scale: float = 0.0) -> list[CirclePole]:
    """The law's poles on the unit circle (``Im z >= 0``, ``z = 1`` excluded) with their residue test.

    Each distinct pole ``p`` (poles closer than ``1e-7`` are one) gets the residue ``c_-1`` and the
    double-pole coefficient ``c_-2`` of ``H`` from a circle of radius ``rho = min(1e-3, d / 4)``
    (``d`` the distance to the nearest other pole) around it, by the trapezoidal rule on
    :data:`_CONTOUR` points (exact up to ``(rho / d)^64`` for a function analytic but for ``p``);
    ``N = T c_-1 / ((p - 1) p)``. A pole whose residue vanishes (a mode the ports neither drive nor
    see) is left out. ``scale``: the condition's own scale (damping, ``Phi``) for the tolerances.
    """
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    on = poles[(np.abs(np.abs(poles) - 1.0) <= _CIRCLE) & (poles.imag >= -_CIRCLE)]
    on = on[np.abs(on - 1.0) > _SAME_POLE]
    distinct: list[complex] = []
    for p in sorted(on.tolist(), key=lambda q: float(np.angle(q))):
        if not distinct or abs(p - distinct[-1]) > _SAME_POLE:
            distinct.append(p)
    ang = 2 * np.pi * np.arange(_CONTOUR) / _CONTOUR
    out = []
    for p in distinct:
        p = p / abs(p)
        d = np.abs(poles - p)
        d = d[d > _SAME_POLE]
        rho = min(1e-3, 0.25 * float(d.min())) if d.size else 1e-3
        e = rho * np.exp(1j * ang)
        hz = np.asarray(h(p + e), dtype=complex)
        c1 = np.mean(hz * e[:, None, None], axis=0)
        c2 = np.mean(hz * (e * e)[:, None, None], axis=0)
        size = float(np.abs(hz).max()) * rho
        if float(np.abs(c1).max()) <= 1e-10 * size:
            continue  # no pole of H here
        simple = float(np.abs(c2).max()) <= 1e-6 * rho * float(np.abs(c1).max())
        N = dt * c1 / ((p - 1.0) * p)
        skew = float(np.abs((N - N.conj().T) / 2).max())
        lam = float(np.linalg.eigvalsh(_he(N))[0])
        tol = 1e-9 * max(float(np.abs(N).max()), scale, 1e-300)
        ok = simple and skew <= tol and lam >= -tol
        out.append(CirclePole(complex(p), N, bool(simple), skew, bool(skew <= tol), lam, bool(ok)))
    return out


def hardware_passivity(
    h: TransferFn,
    dt: float,
    D: np.ndarray,
    *,
    poles: np.ndarray | None = None,
    sufficient_only: bool = False,
    max_delay: int = 0,
    points: int = 400,
    quantization: np.ndarray | float | None = None,
    coulomb: np.ndarray | float | None = None,
    stiffness: np.ndarray | None = None,
    lag: np.ndarray | float | None = None,
) -> HardwareResult:
    """Passivity of the continuous port of a device with damping ``D`` under the sampled law ``H(z)``.

    Parameters
    ----------
    h
        ``H(z)``: sampled positions to held forces (``u = -H x``), vectorized.
    dt
        Sample period ``T`` (s).
    D
        ``(n, n)`` device damping at the ports (its symmetric part counts).
    poles
        The law's own discrete poles (``None``: taken as stable).
    sufficient_only
        ``D`` is a lower bound of the device's dissipation (ports that do not cover the device): the
        condition is then sufficient only, and its failure is ``inconclusive``.
    max_delay
        Largest delay in the law (samples): the grid resolves ``e^{-j N theta}``.
    points
        Base grid points over ``(0, pi]``; every local minimum is refined.
    quantization, coulomb
        Encoder resolution ``Delta`` and Coulomb friction ``f_c`` per DOF (scalars broadcast): adds the
        dither condition (:func:`dither_condition`).
    stiffness
        ``(n, n)`` the device's own stiffness ``K_d`` at the ports (gravity, springs; continuous, so it
        stores exactly): the static condition becomes ``H(1) + K_d`` symmetric positive semidefinite.
    lag
        The motors' electrical time constants ``t_e`` per DOF (s; scalars broadcast, ``0``: none): the
        condition of :class:`MotorLag` (module docstring, "The electrical lag").

    Returns
    -------
    HardwareResult
    """
    dt = float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise UserError(f"dt must be finite and > 0 s, got {dt}")
    D = np.atleast_2d(np.asarray(D, dtype=float))
    ds = (D + D.T) / 2
    n = ds.shape[0]

    def outside(why: str) -> HardwareResult:
        return HardwareResult("hardware", "inconclusive", sufficient_only, float("nan"), 0.0, None, why, dt)

    motor = MotorLag.of(lag, dt, n)
    h_cmd = h
    if motor is not None:
        if float(np.linalg.eigvalsh(ds)[0]) <= _TOL * max(float(np.abs(ds).max(initial=0.0)), 1e-300):
            return outside(
                "the motors' electrical lag acts where a port direction has no damping: a hand takes the "
                "torque's intersample transient at no cost (outside this model)"
            )
        h = motor.mean(h)  # what the device feels on average over a sample
        poles = motor.poles if poles is None else np.concatenate([np.atleast_1d(poles), motor.poles])

    def phi_of(theta: np.ndarray) -> np.ndarray:
        out = sampling_term(h, dt, theta)
        return out if motor is None else out + motor.harvest(h_cmd, ds, theta)

    h0, skew, phi0 = static_limit(h, dt)
    harvest0 = np.zeros((n, n)) if motor is None else motor.harvest(h_cmd, ds, np.zeros(1))[0].real
    phi0_mean, phi0 = phi0, phi0 + harvest0

    if not np.all(np.isfinite(h0)):
        return outside("the law has a pole at z = 1 (integral action on position): outside this model")
    circle: list[CirclePole] = []
    if poles is not None and np.size(poles):
        poles = np.atleast_1d(np.asarray(poles, dtype=complex))
        rho = float(np.max(np.abs(poles)))
        if rho > 1.0 + _CIRCLE:
            return outside(f"the law's own dynamics are unstable (|z| = {rho:.12g} > 1)")
        if np.any(np.abs(poles - 1.0) <= _SAME_POLE):
            return outside(
                "the law has a pole at z = 1 (a free mass or integral action in the law): outside this model"
            )
        circle = circle_poles(h, dt, poles, float(np.abs(ds).max(initial=0.0)))
        if any(not c.simple for c in circle):
            return outside("the law has a repeated pole on the unit circle (a growing internal mode)")
        if circle and motor is not None:
            return outside(
                "the law has a lossless mode (a pole on the unit circle) and the motors an electrical lag: "
                "outside this model"
            )
    grid = _theta_grid(points, max_delay)
    if circle:  # resolve each resonance: He Z has an A / delta term beside a non-Hermitian residue
        near = np.concatenate([c.theta + s * np.logspace(-7, -1, 25) for c in circle for s in (-1.0, 1.0)])
        grid = np.unique(np.concatenate([grid, near[(near > 0) & (near <= np.pi)]]))
    phi = phi_of(grid)
    scale = max(float(np.abs(ds).max(initial=0.0)), float(np.abs(phi).max(initial=0.0)), 1e-300)
    tol = _TOL * scale
    vals = _margins(ds, phi)

    def f(w: np.ndarray) -> np.ndarray:
        return _margins(ds, phi_of(np.minimum(w * dt, np.pi)))

    w_ref, v_ref = refine_minima(f, grid / dt, vals)
    allw = np.concatenate([grid / dt, w_ref])
    allv = np.concatenate([vals, v_ref])
    m0 = float(np.linalg.eigvalsh(ds - phi0)[0])
    k = int(np.argmin(allv))
    margin, w_peak = float(allv[k]), float(allw[k])
    if m0 < margin:
        margin, w_peak = m0, 0.0
    required = float(ds[0, 0] - margin) if n == 1 and np.isfinite(margin) else None
    if required is not None and motor is not None:  # b >= Phi_m + c / b (the harvest is c / b): its root
        th = np.minimum(allw * dt, np.pi)
        pm = np.append(sampling_term(h, dt, th)[:, 0, 0].real, phi0_mean[0, 0])
        c = np.append(motor.harvest(h_cmd, ds, th)[:, 0, 0].real, harvest0[0, 0]) * ds[0, 0]
        required = float(np.max((pm + np.sqrt(pm**2 + 4.0 * c)) / 2.0))
    kd = np.zeros((n, n)) if stiffness is None else np.asarray(stiffness, dtype=float)
    skew = skew + (kd - kd.T) / 2
    skew_size = float(np.abs(skew).max(initial=0.0))
    h0s = (h0 + h0.T) / 2 + (kd + kd.T) / 2
    static_low = float(np.linalg.eigvalsh(h0s)[0])
    hscale = max(float(np.abs(h0).max(initial=0.0)), float(np.abs(kd).max(initial=0.0)), 1e-300)
    dither = None
    extra: dict[str, Any] = {}
    if quantization is not None or coulomb is not None:
        if quantization is None or coulomb is None:
            raise UserError("quantization and Coulomb friction go together")
        need = dither_condition(h, quantization, n)
        dither = need
        fc = np.broadcast_to(np.asarray(coulomb, dtype=float), (n,))
        extra["coulomb"] = fc
        extra["quantization"] = np.broadcast_to(np.asarray(quantization, dtype=float), (n,))
    if circle:
        extra["circle_poles"] = [c.to_json() for c in circle]
    common = dict(dt=dt, required=required, dither=dither, extra=extra)
    if skew_size > 1e-9 * hscale:
        wit = _sinusoid_witness(phi_of, dt, ds, _observable_theta(grid, vals))
        return HardwareResult(
            "hardware",
            "inconclusive" if sufficient_only else "not_passive",
            sufficient_only,
            float("-inf"),
            0.0,
            None if sufficient_only else wit,
            f"the static coupling H(1) + K_d is not symmetric (skew part {skew_size:.3g}): a slow cycle "
            "draws energy without bound (Phi grows as 1/omega)",
            **common,
        )
    if static_low < -1e-9 * hscale:
        lam, vec = np.linalg.eigh(h0s)
        wit = _ramp_witness(dt, ds, vec[:, 0], float(lam[0]), phi0, h0s)
        return HardwareResult(
            "hardware",
            "inconclusive" if sufficient_only else "not_passive",
            sufficient_only,
            margin,
            0.0,
            None if sufficient_only else wit,
            f"the static stiffness H(1) + K_d has a negative eigenvalue {lam[0]:.6g}: a slow drift "
            "draws energy without bound",
            **common,
        )
    bad = [c for c in circle if not c.ok]
    if bad:
        return _circle_verdict(phi_of, dt, ds, bad, grid, vals, circle, sufficient_only, common)
    if dither is not None:
        fc = extra["coulomb"]
        short = fc - dither
        if np.any(short < -_TOL * max(float(np.abs(dither).max()), 1e-300)):
            i = int(np.argmin(short))
            return HardwareResult(
                "hardware",
                "not_passive",
                sufficient_only,
                margin,
                np.pi / dt,
                _dither_witness(h, dt, i, extra["quantization"], fc[i] - dither[i]),
                f"quantization: DOF {i} needs Coulomb friction {dither[i]:.6g} against encoder dither "
                f"(has {fc[i]:.6g})",
                **common,
            )
    if margin >= -tol:
        how = "sufficient condition: the ports do not cover the device" if sufficient_only else "exact"
        return HardwareResult(
            "hardware",
            "passive",
            sufficient_only,
            margin,
            w_peak,
            None,
            f"D - Phi(omega) >= 0 on [0, pi/T] (smallest eigenvalue {margin:.6g} at {w_peak:.6g} rad/s; "
            f"{how})",
            **common,
        )
    if sufficient_only:
        return HardwareResult(
            "hardware",
            "inconclusive",
            True,
            margin,
            w_peak,
            None,
            f"the sufficient condition fails (smallest eigenvalue {margin:.6g} at {w_peak:.6g} rad/s); the "
            "ports do not cover the device, so this does not prove energy can be drawn",
            **common,
        )
    theta = min(w_peak * dt, np.pi)
    if theta < _MIN_THETA:  # the worst is a very slow cycle: the most drawing one of at most 400 samples
        theta = _observable_theta(grid, vals)
    wit = _sinusoid_witness(phi_of, dt, ds, theta)
    return HardwareResult(
        "hardware",
        "not_passive",
        False,
        margin,
        w_peak,
        wit,
        f"D - Phi(omega) has eigenvalue {margin:.6g} < 0 at {w_peak:.6g} rad/s: a hand moving the port "
        "at that frequency draws energy",
        **common,
    )


def _periodic_theta(phi: Callable[[np.ndarray], np.ndarray], ds: np.ndarray, theta: float) -> float:
    """``theta`` moved to ``2 pi p / q`` (``q <= 400`` samples a period) where ``D_s - Phi`` is most
    negative among the fractions nearest ``theta``: a witness of whole periods returns its stored energy
    exactly, so a simulation of it can be compared with the prediction without a tail."""
    if np.isclose(theta, np.pi):
        return float(np.pi)
    if theta < _MIN_THETA:  # a slow cycle of more than 400 samples: kept as it is
        return float(theta)
    q = np.arange(2, 401)
    p = np.clip(np.rint(theta * q / (2 * np.pi)), 1, q // 2)
    cand = 2 * np.pi * p / q  # in order of the period (samples)
    near = np.abs(cand - theta) <= max(0.05 * theta, 2 * np.pi / 400)
    cand = cand[near]
    if not cand.size:
        return float(theta)
    vals = _margins(ds, phi(cand))
    if vals.min() >= 0:
        return float(theta)
    good = np.flatnonzero(vals <= 0.9 * vals.min())  # within 10 % of the most drawing: the shortest
    return float(cand[good[0]])


def _sinusoid_witness(
    phi_of: Callable[[np.ndarray], np.ndarray], dt: float, ds: np.ndarray, theta: float
) -> HardwareWitness:
    """The most drawing sinusoid at (a whole-period fraction near) ``theta``; ``phi_of(theta)`` the
    damping the controller costs (``Phi``, with the lag's harvest where it acts)."""
    theta = _periodic_theta(phi_of, ds, theta)
    phi = phi_of(np.array([theta]))[0]
    lam, vec = np.linalg.eigh(ds - phi)
    w = vec[:, 0]
    if np.isclose(theta, np.pi):
        w = w.real if np.abs(w.real).max() >= np.abs(w.imag).max() else w.imag
        w = (w / np.linalg.norm(w)).astype(complex)
        power = float(lam[0]) / dt**2  # (-1)^k: the mean of cos^2 is 1
    else:
        power = float(lam[0]) / (2 * dt**2)
    per = 2 * np.pi / theta  # samples per period
    if per > 400:  # not a fraction of small denominator: two periods, rounded
        q = int(np.ceil(2 * per))
    else:  # theta = 2 pi p / q: the smallest whole number of samples holding whole periods
        q = Fraction(theta / (2 * np.pi)).limit_denominator(400).denominator
    samples = int(q * max(1, int(np.ceil(40 / q))))
    return HardwareWitness("sinusoid", theta / dt, theta, w, power, samples)


_MIN_THETA = 2 * np.pi / 400
"""Witnesses are cycles of at most 400 samples (observable in a short simulation)."""


def _observable_theta(grid: np.ndarray, vals: np.ndarray) -> float:
    """The grid frequency of most draw among cycles of at most 400 samples; when none of those draws,
    half the fastest drawing frequency (a longer witness)."""
    ok = (grid >= _MIN_THETA) & (vals < 0)
    if np.any(ok):
        return float(grid[ok][np.argmin(vals[ok])])
    bad = grid[vals < 0]
    return float(bad.max() / 2) if bad.size else float(grid[0])


def _ramp_witness(
    dt: float, ds: np.ndarray, w: np.ndarray, lam: float, phi0: np.ndarray, h0s: np.ndarray
) -> HardwareWitness:
    """A drift by ``w`` over ``N`` samples at constant velocity along a negative static stiffness ``lam``.

    Energy in: ``w^T D_s w / (N T) + w^T He(H_1) w / N + lam (N - 1) / (2 N)`` per unit drift squared
    (``T He H_1 = T He(H_0) / 2 - Phi_0``); ``N`` four times the break-even length."""
    dyn = float(w @ (ds / dt + h0s / 2 - phi0 / dt) @ w)
    samples = int(max(10, np.ceil(4 * (2 * max(dyn, 0.0) / abs(lam) + 1))))
    energy = dyn / samples + lam * (samples - 1) / (2 * samples)
    return HardwareWitness("ramp", 0.0, 0.0, w.astype(complex), energy / (samples * dt), samples)


def _dither_witness(h: TransferFn, dt: float, i: int, q: np.ndarray, short: float) -> HardwareWitness:
    """DOF ``i`` dithers across an encoder edge (``Delta x_i = d (-1)^k``, ``d`` tiny) while every other
    DOF with an encoder toggles its count in the phase ``sign H_ij(-1)`` at vanishing amplitude: the
    port takes in ``short / T`` per metre (radian) of ``d`` (``short = f_c,i - need_i < 0``)."""
    hm = np.asarray(h(np.array([-1.0 + 0j])), dtype=complex)[0].real
    s = np.where(q > 0, np.sign(hm[i]), 0.0)
    s[i] = 1.0
    return HardwareWitness("dither", np.pi / dt, np.pi, s.astype(complex), short / dt, 40)


def _circle_verdict(
    phi_of: Callable[[np.ndarray], np.ndarray],
    dt: float,
    ds: np.ndarray,
    bad: list[CirclePole],
    grid: np.ndarray,
    vals: np.ndarray,
    circle: list[CirclePole],
    sufficient_only: bool,
    common: dict[str, Any],
) -> HardwareResult:
    """``not_passive`` (``inconclusive`` when only sufficient) for a residue on the circle that is not
    Hermitian PSD. A non-Hermitian one: the witness is the most drawing sinusoid of the grid at least
    :data:`_BEAT` from every resonance when one draws there (the Nyquist rate, where a sampled spring
    costs ``K T / 2``, typically), else one just beside the worst resonance (it beats with the law's
    free mode over ``2 pi / delta`` samples: a short fine-step run does not confirm it); a Hermitian
    one with a negative eigenvalue: the ``resonance`` witness."""
    skewed = [x for x in bad if not x.hermitian]
    c = max(skewed, key=lambda x: x.skew) if skewed else min(bad, key=lambda x: x.min_eig)
    theta_c = c.theta
    if not c.hermitian:
        away = np.ones(grid.size, dtype=bool)  # far from every resonance: its beat with the law's
        for cp in circle:  # lossless mode (excited as the motion starts) averages out in a few samples
            away &= np.abs(grid - cp.theta) >= _BEAT
        if np.any(away & (vals < 0)):  # the most drawing power (at pi the mean of cos^2 is 1, not 1/2)
            power = vals * np.where(np.isclose(grid, np.pi), 1.0, 0.5)
            theta = float(grid[away][np.argmin(power[away])])
        else:  # the grid's points beside the resonance (down to 1e-7 rad off it): the most drawing
            beside = np.abs(grid - theta_c) <= 0.1 * max(theta_c, _MIN_THETA)
            theta = float(grid[beside][np.argmin(vals[beside])])
        wit = _sinusoid_witness(phi_of, dt, ds, theta)
        why = (
            f"the law's lossless pole at {theta_c / dt:.6g} rad/s has a residue that is not Hermitian "
            f"(N = T Res H / ((p - 1) p), anti-Hermitian part {c.skew:.3g}): beside the resonance a hand "
            "draws energy without bound (He Z ~ A / delta)"
        )
    else:
        wit = _resonance_witness(dt, c)
        why = (
            f"the law's lossless pole at {theta_c / dt:.6g} rad/s has a negative residue (eigenvalue "
            f"{c.min_eig:.6g} of N = T Res H / ((p - 1) p)): a hand moving the port at the resonance "
            "draws energy growing as the square of the time"
        )
    return HardwareResult(
        "hardware",
        "inconclusive" if sufficient_only else "not_passive",
        sufficient_only,
        float("-inf"),
        theta_c / dt,
        None if sufficient_only else wit,
        why,
        **common,
    )


def _resonance_witness(dt: float, c: CirclePole, samples: int = 2000) -> HardwareWitness:
    """``Delta x[k] = Re(w p^k)`` at the pole ``p`` along the eigenvector ``w`` of ``He N``'s negative
    eigenvalue ``lam``: the energy taken in after ``N`` samples is ``power N^2`` per unit amplitude
    squared, ``power = lam / (4 T)`` (``lam / (2 T)`` at ``p = -1``, a real motion)."""
    lam, vec = np.linalg.eigh(_he(c.residue))
    w = vec[:, 0]
    at_nyquist = abs(c.z + 1.0) <= _SAME_POLE
    if at_nyquist:
        w = w.real if np.abs(w.real).max() >= np.abs(w.imag).max() else w.imag
        w = (w / np.linalg.norm(w)).astype(complex)
    power = float(lam[0]) / ((2.0 if at_nyquist else 4.0) * dt)
    return HardwareWitness("resonance", c.theta / dt, c.theta, w, power, samples)


def dither_condition(h: TransferFn, quantization: np.ndarray | float, n: int) -> np.ndarray:
    """Per DOF the Coulomb friction the encoder-dither mode needs.

    ``(H_ii(-1) D_i + sum_{j != i} |H_ij(-1)| D_j) / 2``,
    ``D`` the resolution per DOF (scalar broadcast). Necessary for passivity (see the module docstring).
    """
    q = np.broadcast_to(np.asarray(quantization, dtype=float), (n,))
    if np.any(~np.isfinite(q)) or np.any(q < 0):
        raise UserError("quantization must be finite and >= 0")
    hm = np.asarray(h(np.array([-1.0 + 0j])), dtype=complex)[0].real
    off = np.abs(hm) * q[None, :]
    np.fill_diagonal(off, 0.0)
    return (np.diag(hm) * q + off.sum(axis=1)) / 2


# ---------------------------------------------------------------------- Z-width
def wall_transfer(dt: float, delay: int = 0, cutoff: float | None = None) -> tuple[TransferFn, TransferFn]:
    """``(H_K, H_B)`` of a reference 1-DOF wall ``H = K H_K + B H_B`` built here by hand: spring and
    backward-difference damper, an optional velocity filter (the ZOH-exact first-order filter of the
    project's law, whose output lags one sample: ``(1 - a) z^-1 / (1 - a z^-1)``, ``a = e^{-w_c T}``)
    and ``delay`` whole samples. Independent of :mod:`controllers` (the tests compare the two)."""
    a = None if cutoff is None else float(np.exp(-cutoff * dt))

    def hk(z: np.ndarray) -> np.ndarray:
        return (z ** (-float(delay)))[:, None, None] * np.ones((1, 1, 1))

    def hb(z: np.ndarray) -> np.ndarray:
        d = (1 - 1 / z) / dt
        if a is not None:
            d = d * (1 - a) / z / (1 - a / z)
        return (d * z ** (-float(delay)))[:, None, None]

    return hk, hb


def sampled_device_term(
    A: np.ndarray, B: np.ndarray, P: np.ndarray, dt: float, theta: np.ndarray
) -> np.ndarray:
    """``He Z_dev(e^{j theta})`` of a device as MuJoCo steps it, in the simulator's port pairing.

    ``s[k+1] = A s[k] + B F[k]`` (``B`` already maps port forces), port displacement over the step
    ``Delta x[k] = P (s[k+1] - s[k])``; the discrete port velocity ``v_d = Delta x / T`` and
    ``Z_dev = (P (z - 1) (zI - A)^-1 B / T)^-1``. ``(F, n, n)``.
    """
    theta = np.atleast_1d(np.asarray(theta, dtype=float))
    z = np.exp(1j * theta)
    nx = A.shape[0]
    pencil = z[:, None, None] * np.eye(nx) - A
    x = np.linalg.solve(pencil, np.broadcast_to(B, (z.size,) + B.shape))
    y = (z - 1)[:, None, None] * (P @ x) / dt
    return _he(np.linalg.inv(y))


def zwidth_kmax(
    device: Callable[[np.ndarray], np.ndarray],
    hk: TransferFn,
    hb: TransferFn,
    dt: float,
    b_values: np.ndarray,
    *,
    dither: tuple[float, float] | None = None,
    max_delay: int = 0,
    points: int = 400,
    k_min: float = 0.0,
    lag: float = 0.0,
) -> np.ndarray:
    """``K_max(B)``: the stiffest isotropic wall ``H = (K H_K + B H_B) I`` that keeps the port passive.

    Parameters
    ----------
    device
        ``theta (F,) -> (F,)``: the device's dissipation at each frequency, ``lambda_min`` of ``D_s``
        (hardware: constant) or of ``He Z_dev(e^{j theta})`` (as simulated, :func:`sampled_device_term`).
    hk, hb
        Scalar transfers (``(F, 1, 1)``) of a unit spring and a unit damper, delays and filter included.
    dt
        Sample period (s).
    b_values
        The virtual dampings ``B``.
    dither
        ``(coulomb, quantization)``: adds the encoder-dither condition ``H(-1) Delta / 2 <= f_c``.
    max_delay, points
        As :func:`hardware_passivity`.
    k_min
        A lower bound on ``K`` from elsewhere (a negative device stiffness: ``K >= -lambda_min(K_d)``).
    lag
        The motors' electrical time constant ``t_e`` (s; ``0``: none), with ``d`` the hardware basis's
        constant ``lambda_min(D_s)``: the condition of :class:`MotorLag`, quadratic in ``K``
        (:func:`_lagged_kmax`).

    Returns
    -------
    numpy.ndarray
        ``K_max`` per ``B`` (``NaN`` where no ``K >= 0`` is passive). The condition at every frequency
        is ``d(theta) >= K phi_K(theta) + B phi_B(theta)``, linear in ``K``: the passive ``K`` form an
        interval, ``K_max`` is its top.
    """
    if lag > 0:
        return _lagged_kmax(device, hk, hb, dt, b_values, lag, dither, max_delay, points, k_min)
    grid = _theta_grid(points, max_delay)
    pk = sampling_term(hk, dt, grid)[:, 0, 0].real
    pb = sampling_term(hb, dt, grid)[:, 0, 0].real
    dv = np.asarray(device(grid), dtype=float)
    _, _, k0 = static_limit(hk, dt)
    _, _, b0 = static_limit(hb, dt)
    dd = np.asarray(device(np.array([_H_LIMIT, 2 * _H_LIMIT])), dtype=float)
    d0 = float((4 * dd[0] - dd[1]) / 3)  # d = d_0 + c theta^2 near 0 (even in theta)
    rows_d, rows_k, rows_b = [dv, [d0]], [pk, [k0[0, 0]]], [pb, [b0[0, 0]]]
    if dither is not None:
        fc, q = dither
        rows_d.append([fc])
        rows_k.append([np.asarray(hk(np.array([-1.0 + 0j])))[0, 0, 0].real * q / 2])
        rows_b.append([np.asarray(hb(np.array([-1.0 + 0j])))[0, 0, 0].real * q / 2])
    d_all, k_all, b_all = (
        np.concatenate([np.asarray(r, dtype=float) for r in x]) for x in (rows_d, rows_k, rows_b)
    )
    out = np.full(len(b_values), np.nan)
    scale = max(float(np.abs(d_all).max()), 1e-300)
    for i, bv in enumerate(np.asarray(b_values, dtype=float)):
        rhs = d_all - bv * b_all
        pos, neg = k_all > 0, k_all < 0
        zero = ~(pos | neg)
        if np.any(rhs[zero] < -_TOL * scale):
            continue
        hi = float(np.min(rhs[pos] / k_all[pos])) if np.any(pos) else np.inf
        if np.any(pos):  # refine the tightest frequency of the grid part

            def ratio(w: np.ndarray, bv: float = bv) -> np.ndarray:
                th = np.minimum(w * dt, np.pi)
                kk = sampling_term(hk, dt, th)[:, 0, 0].real
                bb = sampling_term(hb, dt, th)[:, 0, 0].real
                r = (np.asarray(device(th), dtype=float) - bv * bb) / np.where(kk > 0, kk, np.nan)
                return np.where(np.isfinite(r), r, np.inf)

            vals = np.where(pk > 0, (dv - bv * pb) / np.where(pk > 0, pk, 1.0), np.inf)
            _, v_ref = refine_minima(ratio, grid / dt, vals)
            if v_ref.size:
                hi = min(hi, float(v_ref.min()))
        lo = float(np.max(rhs[neg] / k_all[neg])) if np.any(neg) else -np.inf
        lo = max(lo, 0.0, k_min)
        if np.isfinite(hi) and hi >= lo - _TOL * max(abs(hi), 1.0):
            out[i] = max(hi, 0.0)
        elif not np.isfinite(hi):
            out[i] = np.inf
    return out


def _lagged_kmax(
    device: Callable[[np.ndarray], np.ndarray],
    hk: TransferFn,
    hb: TransferFn,
    dt: float,
    b_values: np.ndarray,
    lag: float,
    dither: tuple[float, float] | None,
    max_delay: int,
    points: int,
    k_min: float,
) -> np.ndarray:
    """:func:`zwidth_kmax` through the motors' electrical lag ``t_e = lag``: at every frequency
    ``d >= phi_m(K, B) + c |K w_K + B w_B|^2`` (``phi_m`` the sampling term of the lagged mean
    ``m H``, ``w = H / (z - a)``, ``c = T G / (4 d)``; :class:`MotorLag`), a convex quadratic in
    ``K`` whose passive set is an interval; ``K_max`` is the smallest upper root over frequency (the
    grid's minima refined), ``theta -> 0`` included. On an isotropic wall the condition is a function
    of ``D_s`` alone, so its smallest eigenvalue ``d`` binds."""
    motor = MotorLag(np.array([float(lag)]), float(dt))
    a = float(motor.coefficients[0][0])
    g = float(motor.gram()[0, 0])
    mk, mb = motor.mean(hk), motor.mean(hb)
    d = float(np.asarray(device(np.array([np.pi])), dtype=float)[0])
    if not d > 0:
        return np.full(len(b_values), np.nan)
    c = dt * g / (4.0 * d)

    def terms(theta: np.ndarray) -> tuple[np.ndarray, ...]:
        z = np.exp(1j * theta)
        pk = sampling_term(mk, dt, theta)[:, 0, 0].real
        pb = sampling_term(mb, dt, theta)[:, 0, 0].real
        wk = np.asarray(hk(z), dtype=complex)[:, 0, 0] / (z - a)
        wb = np.asarray(hb(z), dtype=complex)[:, 0, 0] / (z - a)
        return pk, pb, wk, wb

    grid = _theta_grid(points, max_delay)
    pk, pb, wk, wb = terms(grid)
    pk0 = static_limit(mk, dt)[2][0, 0]
    pb0 = static_limit(mb, dt)[2][0, 0]
    wk0 = np.asarray(hk(np.array([1.0 + 0j])), dtype=complex)[0, 0, 0] / (1.0 - a)
    wb0 = np.asarray(hb(np.array([1.0 + 0j])), dtype=complex)[0, 0, 0] / (1.0 - a)

    def roots(bv: float, pk, pb, wk, wb) -> tuple[np.ndarray, np.ndarray]:
        """``(K_low, K_high)`` per frequency of ``qa K^2 + qb K + qc <= 0`` (``NaN``: none)."""
        qa = c * np.abs(wk) ** 2
        qb = pk + 2.0 * c * bv * (np.conj(wk) * wb).real
        qc = bv * pb + c * bv**2 * np.abs(wb) ** 2 - d
        disc = qb**2 - 4.0 * qa * qc
        root = np.sqrt(np.maximum(disc, 0.0))
        q = -0.5 * (qb + np.where(qb >= 0, root, -root))  # the stable pair q / qa, qc / q
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(qa > 0, q / np.where(qa > 0, qa, 1.0), np.where(qb > 0, np.inf, -np.inf))
            r2 = np.where(q != 0, qc / np.where(q != 0, q, 1.0), -qc / np.where(qb != 0, qb, np.inf))
        lin = qa <= 0  # no harvest at this frequency: qb K + qc <= 0
        with np.errstate(divide="ignore", invalid="ignore"):
            one = -qc / qb
        low = np.where(lin, np.where(qb < 0, one, -np.inf), np.minimum(r1, r2))
        high = np.where(lin, np.where(qb > 0, one, np.inf), np.maximum(r1, r2))
        bad = (~lin & (disc < 0)) | (lin & (qb == 0) & (qc > 0))
        return np.where(bad, np.nan, low), np.where(bad, np.nan, high)

    out = np.full(len(b_values), np.nan)
    for i, bv in enumerate(np.asarray(b_values, dtype=float)):
        low, high = roots(bv, pk, pb, wk, wb)
        low0, high0 = roots(bv, np.array([pk0]), np.array([pb0]), np.array([wk0]), np.array([wb0]))
        if np.any(np.isnan(high)) or np.isnan(high0[0]):
            continue

        def upper(w: np.ndarray, bv: float = bv) -> np.ndarray:
            th = np.minimum(w * dt, np.pi)
            hi_ = roots(bv, *terms(th))[1]
            return np.where(np.isnan(hi_), -np.inf, hi_)

        hi = min(float(high.min()), float(high0[0]))
        _, v_ref = refine_minima(upper, grid / dt, high)
        if v_ref.size:
            hi = min(hi, float(v_ref.min()))
        lo = max(float(low.max()), float(low0[0]), 0.0, k_min)
        if dither is not None:  # linear: K m H_K(-1) q / 2 + B m H_B(-1) q / 2 <= f_c
            fc, qd = dither
            kd = float(np.asarray(mk(np.array([-1.0 + 0j])))[0, 0, 0].real) * qd / 2
            bd = float(np.asarray(mb(np.array([-1.0 + 0j])))[0, 0, 0].real) * qd / 2
            if kd > 0:
                hi = min(hi, (fc - bv * bd) / kd)
            elif kd < 0:
                lo = max(lo, (fc - bv * bd) / kd)
            elif bv * bd > fc:
                continue
        if np.isfinite(hi) and hi >= lo - _TOL * max(abs(hi), 1.0):
            out[i] = max(hi, 0.0)
        elif not np.isfinite(hi):
            out[i] = np.inf
    return out


# ---------------------------------------------------------------------- the published closed forms
def colgate_schenkel_damping(K: float, B: float, dt: float) -> float:
    """Colgate & Schenkel (1997): the device damping a sampled wall ``K + B (1 - z^-1) / T`` needs,
    ``b > K T / 2 + |B|``."""
    return K * dt / 2 + abs(B)


def colgate_schenkel_kmax(b: float, B: np.ndarray, dt: float) -> np.ndarray:
    """``K_max = 2 (b - |B|) / T`` (``NaN`` where ``|B| > b``)."""
    B = np.asarray(B, dtype=float)
    k = 2 * (b - np.abs(B)) / dt
    return np.where(k >= 0, k, np.nan)


def abbott_okamura_kmax(b: float, dt: float, coulomb: float, quantization: float) -> float:
    """Abbott & Okamura (2005): a sampled spring wall with encoder resolution ``Delta`` on a device with
    viscous ``b`` and Coulomb ``f_c`` is passive iff ``K <= 2 b / T`` and ``K <= 2 f_c / Delta``."""
    kq = np.inf if quantization == 0 else 2 * coulomb / quantization
    return float(min(2 * b / dt, kq))


def brown_colgate_damping(K: float, B: float, dt: float, tau: float) -> float:
    """Brown & Colgate: the wall ``K + B s / (tau s + 1)`` mapped by the backward difference
    ``s -> (1 - z^-1) / T`` needs ``b >= K T / 2 + B T / (T + 2 tau)`` for ``B >= 0`` and
    ``b >= K T / 2 + |B|`` for ``B < 0`` (derived here: with ``a = tau / (T + tau)`` the damper's term is
    ``-B (1 - a)(cos theta - a) / (1 - 2 a cos theta + a^2)``, monotone in ``cos theta``, extreme at
    ``theta = pi`` and ``theta -> 0``)."""
    return K * dt / 2 + (B * dt / (dt + 2 * tau) if B >= 0 else -B)


def zoh_filter_damping(K: float, B: float, dt: float, cutoff: float) -> float:
    """The same bound for the project's filter (ZOH-exact, one sample behind:
    ``(1 - a) z^-1 / (1 - a z^-1)``, ``a = e^{-w_c T}``), derived here.

    The damper's term is ``B g(c)``, ``g(c) = -(1 - a)(2 c^2 - 1 - a c) / (1 + a^2 - 2 a c)``,
    ``c = cos theta``. ``g' = 0`` at ``c* = (1 + a^2 - sqrt(1 - a^2)) / (2 a)`` (inside ``[-1, 1]``: the
    maximum), ``g(1) = -1``, ``g(-1) = -(1 - a) / (1 + a)``; so ``b >= K T / 2 + B g(c*)`` for ``B >= 0``
    and ``b >= K T / 2 + |B|`` for ``B < 0``.
    """
    a = float(np.exp(-cutoff * dt))
    if B < 0:
        return K * dt / 2 - B
    if a == 0.0:
        c = 0.0
    else:
        c = (1 + a * a - np.sqrt(1 - a * a)) / (2 * a)
    g = -(1 - a) * (2 * c * c - 1 - a * c) / (1 + a * a - 2 * a * c)
    return K * dt / 2 + B * g


def peb_damping(K: float, B: float, dt: float) -> float:
    """The position-error-based bilateral teleoperator ``u_m = -C (x_m - x_s)``, ``u_s = -C (x_s - x_m)``,
    ``C = K + B (1 - z^-1) / T`` (Jazayeri & Tavakoli's setting, no delay), derived here from the n-port
    condition: ``diag(b_m, b_s) >= phi [[1, -1], [-1, 1]]`` with ``phi = K T / 2 - B cos theta``, i.e.
    ``K T / 2 + |B| <= b_m b_s / (b_m + b_s)``: the returned value is the right side's bound on
    ``b_m b_s / (b_m + b_s)`` (the two devices' dampers in series)."""
    return K * dt / 2 + abs(B)
