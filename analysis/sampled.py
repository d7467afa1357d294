"""Discrete-time n-ports: the sampled teleoperator as simulated, analysed by the continuous criteria.

Port variables (``docs/conventions.md``, "Sampled data"): over step ``k`` the outside holds the force
``F[k]`` and the port moves by ``dx[k]``; the discrete port velocity is ``v[k] = dx[k] / T`` so that
``T sum_k F[k] . v[k]`` is exactly the energy the passivity observers sum. A :class:`DiscreteNPort`
holds a state-space realization ``x[k + 1] = A x[k] + B u[k]``, ``y[k] = C x[k] + D u[k]`` of one
immittance (``u = F``, ``y = v`` for the admittance form that a force-driven simulation gives).

Discrete passivity and absolute stability are the continuous definitions with ``jw`` replaced by
the unit circle ``e^{j theta}``, ``theta in [0, pi]``. They are decided by the *one* continuous test
of each criterion (:func:`analysis.criteria.passivity.nport_passivity`,
:func:`analysis.exact.absolute_stability`) applied to the bilinear (Cayley) image

``M'(s') = M_d(z)`` with ``z = (1 + s') / (1 - s')``, ``s' = (z - 1) / (z + 1)``,

which maps the unit circle onto the imaginary axis (``e^{j theta} -> j tan(theta / 2)``), the
outside of the disc onto the open right half-plane, ``z = 1`` to ``s' = 0`` and ``z = -1`` to
``s' = infinity``. It is a change of the frequency variable only: values, positive realness of every
immittance, the Hermitian parts ``He M``, the structured singular value of the scattering matrix
and the damping margin (``Z - eps I``: a constant maps to itself) are all preserved, and a
discrete-passive termination ``T_d(z)`` is exactly a positive-real ``T'(s')``. Frequencies are
reported back as ``theta = 2 atan(w')`` rad/sample and ``theta / T`` rad/s.

For ``A`` with eigenvalues ``lambda != -1`` the image is the state-space system
``A' = (A + I)^-1 (A - I)``, ``B' = sqrt 2 (A + I)^-1 B``, ``C' = sqrt 2 C (A + I)^-1``,
``D' = D - C (A + I)^-1 B`` (eigenvalues ``(lambda - 1) / (lambda + 1)``), computed in real Schur
coordinates where the eigenvalues within ``UNIT_SNAP = 1e-8`` of ``z = 1`` (rigid-body modes and
integrators, which the linearization by differences leaves ``1e-13`` off) are put at 1 exactly,
as the continuous analysis keeps its poles at ``s = 0`` exact. The realization is first made
minimal (:func:`analysis.minreal.minimal_realization`): modes that the ports neither drive nor
see (locked or unported joints) are not part of the n-port.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from analysis.errors import UserError
from analysis.exact import ExactResult, absolute_stability, analysis_grid, port_scale
from analysis.minreal import minimal_realization
from analysis.network import NPort, StateSpaceMatrix
from analysis.results import jsonable
from analysis.verdicts import Analysis, analyze
from analysis.witness import Witness

__all__ = [
    "DiscreteNPort",
    "SampledAnalysis",
    "bilinear",
    "theta_of",
    "omega_of",
    "sampled_analysis",
    "sampled_exact",
    "z_of",
]

UNIT_SNAP = 1e-8
"""Eigenvalues of ``A`` within this distance of ``z = 1`` are exactly at 1 (see :func:`bilinear`)."""

RESIDUE_SYMMETRY = 1e-6
"""A residue at ``z = 1`` this close to symmetric (relative) is symmetric up to rounding."""

_NYQUIST_TOL = 1e-9
"""Smallest distance of an eigenvalue of ``A`` from ``z = -1`` that the state-space image accepts."""


def theta_of(omega_prime: np.ndarray | float) -> np.ndarray:
    """``theta = 2 atan(w')`` (rad/sample) of a Cayley-domain frequency ``w'`` (``inf -> pi``)."""
    return 2.0 * np.arctan(np.asarray(omega_prime, dtype=float))


def omega_of(theta: np.ndarray | float) -> np.ndarray:
    """``w' = tan(theta / 2)``: the Cayley-domain frequency of ``e^{j theta}``."""
    return np.tan(0.5 * np.asarray(theta, dtype=float))


def z_of(s_prime: complex) -> complex:
    """``z = (1 + s') / (1 - s')`` (``s' = 1`` is ``z = infinity``)."""
    s_prime = complex(s_prime)
    return complex("inf") if s_prime == 1 else (1 + s_prime) / (1 - s_prime)


def _sorted_schur(a: np.ndarray, at: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Real Schur form with the eigenvalues within ``UNIT_SNAP`` of ``at`` leading (their count).

    Reordering may move an eigenvalue that sits right at the threshold across it (LAPACK then
    refuses); the threshold is then widened tenfold, at most twice, and at last nothing is moved.
    """
    for tol in (UNIT_SNAP, 10 * UNIT_SNAP, 100 * UNIT_SNAP):
        try:
            return scipy.linalg.schur(
                a, output="real", sort=lambda re, im, tol=tol: abs(complex(re, im) - at) <= tol
            )
        except np.linalg.LinAlgError:
            continue
    return a, np.eye(a.shape[0]), 0


def _snap_origin(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues within ``UNIT_SNAP`` of ``z = 0`` (one-step delays, dead-beat states) exactly at 0
    (real Schur form, the block made strictly upper triangular): rounding leaves them
    ``1e-14 j`` off, which the frequency grid would chase down to ``w' = 1e-24``."""
    t, q, k = _sorted_schur(a, 0.0)
    if k == 0:
        return a, b, c
    t = t.copy()
    t[:k, :k] = np.triu(t[:k, :k], 1)
    return t, q.T @ b, c @ q


def _snap_unit(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The realization with its eigenvalues within ``UNIT_SNAP`` of ``z = 1`` exactly at 1.

    The rigid-body and integrator modes come out of a linearization by differences ``1e-13``-ish
    off 1 (or split into ``1 +- 1e-10 j``), and their residue ``R`` a rounding away from symmetric;
    either makes ``He Z`` diverge as ``theta -> 0``. In real Schur coordinates, decoupled by a
    Sylvester solve, the unit block becomes ``I`` (when it is within ``UNIT_SNAP`` of it; else only
    its diagonal is set to 1, a Jordan block stays one) and a residue ``R = C_1 B_1`` with
    ``|R - R^T| <= RESIDUE_SYMMETRY |R|`` is replaced by its symmetric part.
    """
    a, b, c = _snap_origin(a, b, c)
    t, q, k = _sorted_schur(a, 1.0)
    if k == 0:
        return a, b, c
    b, c = q.T @ b, c @ q
    t11, t12, t22 = t[:k, :k].copy(), t[:k, k:], t[k:, k:]
    if t22.size:
        x = scipy.linalg.solve_sylvester(t11, -t22, -t12)
        b = np.vstack([b[:k] - x @ b[k:], b[k:]])
        c = np.hstack([c[:, :k], c[:, :k] @ x + c[:, k:]])
    simple = np.max(np.abs(t11 - np.eye(k))) <= 10 * UNIT_SNAP
    if simple:
        t11 = np.eye(k)
        r = c[:, :k] @ b[:k]
        rn = np.linalg.norm(r)
        if rn and np.linalg.norm(r - r.T) <= RESIDUE_SYMMETRY * rn:
            lam, u = np.linalg.eigh((r + r.T) / 2)
            keep = np.argsort(-np.abs(lam))[:k]
            c = np.hstack([u[:, keep], c[:, k:]])
            b = np.vstack([lam[keep, None] * u[:, keep].T, b[k:]])
    else:
        idx = np.arange(k)
        t11[idx, idx] = 1.0
    out = np.zeros_like(t)
    out[:k, :k], out[k:, k:] = t11, t22
    return out, b, c


def bilinear(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> StateSpaceMatrix:
    """The Cayley image ``M'(s') = M_d((1 + s') / (1 - s'))`` of ``C (zI - A)^-1 B + D`` (module docstring).

    Raises
    ------
    analysis.errors.UserError
        ``A`` has an eigenvalue at ``z = -1`` (a pole at the Nyquist frequency: ``s' = infinity``).
    """
    a, b, c, d = (np.asarray(x, dtype=float) for x in (a, b, c, d))
    nx = a.shape[0]
    if nx == 0:
        return StateSpaceMatrix(a, b, c, d.copy())
    a, b, c = _snap_unit(a, b, c)
    ev = np.linalg.eigvals(a)
    if np.min(np.abs(ev + 1.0)) <= _NYQUIST_TOL * max(1.0, float(np.max(np.abs(ev)))):
        raise UserError("the sampled n-port has a pole at z = -1 (the Nyquist frequency): not analysed")
    inv = np.linalg.inv(a + np.eye(nx))
    r2 = np.sqrt(2.0)
    return StateSpaceMatrix(inv @ (a - np.eye(nx)), r2 * inv @ b, r2 * c @ inv, d - c @ inv @ b)


@dataclass(frozen=True, eq=False)
class DiscreteNPort:
    """A discrete-time n-port ``M_d(z) = C (zI - A)^-1 B + D`` at sample period ``dt``.

    Attributes
    ----------
    a, b, c, d
        The realization (``u = F``, ``y = v = dx / dt`` for the admittance form).
    dt
        Sample period (s).
    form
        Its immittance form (``"admittance"``, ``"impedance"``, ``"hybrid"``, ``"scattering"``).
    ports
        Block sizes.
    names
        Port names, if any.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    dt: float
    form: str = "admittance"
    ports: tuple[int, ...] = ()
    names: tuple[str, ...] | None = None

    @classmethod
    def from_statespace(
        cls,
        a: np.ndarray,
        b: np.ndarray,
        c: np.ndarray,
        d: np.ndarray,
        dt: float,
        *,
        form: str = "admittance",
        ports: Sequence[int] | None = None,
        names: Sequence[str] | None = None,
        minimal: bool = True,
    ) -> DiscreteNPort:
        """From a (possibly non-minimal) realization; ``minimal`` removes the modes the ports do not see."""
        a, b, c, d = (np.asarray(x, dtype=float) for x in (a, b, c, d))
        if minimal and a.shape[0]:
            a, b, c = minimal_realization(a, b, c)
        n = d.shape[0]
        return cls(
            a,
            b,
            c,
            d,
            float(dt),
            form,
            tuple(int(m) for m in ports) if ports is not None else (1,) * n,
            tuple(names) if names is not None else None,
        )

    @property
    def n(self) -> int:
        """Matrix size (port DOFs)."""
        return int(self.d.shape[0])

    def __call__(self, z: np.ndarray | complex) -> np.ndarray:
        """``M_d(z)`` at ``z`` (``(F,)``) -> ``(F, n, n)``."""
        return StateSpaceMatrix(self.a, self.b, self.c, self.d)(z)

    def on_circle(self, theta: np.ndarray | float) -> np.ndarray:
        """``M_d(e^{j theta})`` -> ``(F, n, n)`` (``theta`` in rad/sample)."""
        return self(np.exp(1j * np.atleast_1d(np.asarray(theta, dtype=float))))

    def poles(self) -> np.ndarray:
        """The eigenvalues of ``A`` (the realization is minimal when built by :meth:`from_statespace`)."""
        return np.linalg.eigvals(self.a) if self.a.size else np.zeros(0, complex)

    def impedance(self) -> DiscreteNPort:
        """The impedance ``Z_d = Y_d^-1`` of an admittance whose feedthrough ``D`` is invertible (a sampled
        mass has ``D = dt / M``): ``A - B D^-1 C``, ``B D^-1``, ``-D^-1 C``, ``D^-1``, exact and proper.

        Raises
        ------
        analysis.errors.UserError
            Not an admittance, or ``D`` singular (a port without inertia of its own).
        """
        if self.form == "impedance":
            return self
        if self.form != "admittance":
            raise UserError(f"only an admittance converts to an impedance here, not a {self.form}")
        if self.n and np.linalg.cond(self.d) > 1e12:
            raise UserError("the sampled admittance has a singular feedthrough: no impedance form")
        dinv = np.linalg.inv(self.d) if self.n else self.d
        return DiscreteNPort(
            self.a - self.b @ dinv @ self.c,
            self.b @ dinv,
            -dinv @ self.c,
            dinv,
            self.dt,
            "impedance",
            self.ports,
            self.names,
        )

    def cayley(self) -> NPort:
        """The continuous-time image ``M'(s')`` (module docstring) as a state-space :class:`NPort`."""
        ss = bilinear(self.a, self.b, self.c, self.d)
        return NPort(
            form=self.form,
            ports=self.ports,
            evaluator=ss,
            statespace=ss,
            names=self.names,
        )


@dataclass(frozen=True, eq=False)
class SampledAnalysis:
    """The discrete verdicts of a :class:`DiscreteNPort` (what :func:`sampled_analysis` returns).

    Attributes
    ----------
    network
        The discrete n-port.
    analysis
        Every verdict of its Cayley image (:class:`analysis.verdicts.Analysis`): values are the
        discrete ones, frequencies are ``w' = tan(theta / 2)``.
    """

    network: DiscreteNPort
    analysis: Analysis

    @property
    def exact(self) -> ExactResult:
        """The exact absolute-stability result (of the Cayley image)."""
        return self.analysis.exact

    @property
    def verdict(self) -> str:
        """``stable``, ``marginal``, ``unstable`` or ``inconclusive`` (DESIGN verdict rules)."""
        return self.exact.verdict

    @property
    def passive(self) -> bool:
        """Discrete passivity: ``He M_d(e^{j theta}) >= 0`` and the pole conditions on the circle."""
        return self.analysis.passive

    @property
    def damping_margin(self) -> float:
        """Largest ``eps`` (N s/m) with ``Z_d - eps I`` absolutely stable in the sampled sense."""
        return float(self.exact.damping_margin)

    @property
    def mu_peak(self) -> float:
        """``max_theta mu(S_d(e^{j theta}))`` (unit reference)."""
        return float(self.exact.mu_peak)

    @property
    def theta_peak(self) -> float:
        """Where the mu peak is attained, rad/sample in ``[0, pi]``."""
        return float(theta_of(self.exact.omega_peak))

    @property
    def theta_margin(self) -> float:
        """Where the damping margin is attained, rad/sample in ``[0, pi]``."""
        return float(theta_of(self.exact.omega_margin))

    @property
    def witness(self) -> Witness | None:
        """For ``unstable``: discrete-passive terminations ``T'(s')`` (Cayley domain, i.e.
        ``T_d(z) = T'((z - 1) / (z + 1))``) with a verified closed-loop pole ``s'``."""
        return self.exact.witness

    @property
    def witness_z(self) -> complex | None:
        """The witness's closed-loop pole as ``z`` (``|z| > 1``), if any."""
        w = self.witness
        return None if w is None else z_of(complex(w.pole))

    def passivity_json(self) -> dict[str, Any]:
        """``{"verdict", "min_eig", "theta", "failed", "detail"}`` of discrete passivity."""
        p = self.analysis.to_json()["passivity"]
        om = p.pop("omega")
        p["theta"] = None if om is None else float(theta_of(om))
        return p

    def to_json(self) -> dict[str, Any]:
        """Verdict, passivity, damping margin, mu peak, ``theta_peak`` / ``theta_margin`` (rad/sample)
        and their frequencies in rad/s, the exact witness (Cayley domain) with its ``z`` pole."""
        dt = self.network.dt
        wz = self.witness_z
        return jsonable(
            {
                "basis": "sampled",
                "dt": dt,
                "verdict": self.verdict,
                "passivity": self.passivity_json(),
                "damping_margin": self.damping_margin,
                "theta_margin": self.theta_margin,
                "omega_margin": self.theta_margin / dt,
                "mu_peak": self.mu_peak,
                "theta_peak": self.theta_peak,
                "omega_peak": self.theta_peak / dt,
                "detail": f"Cayley image s' = (z - 1)/(z + 1): {self.exact.detail}",
                "exact_witness": None
                if self.witness is None
                else {
                    **self.witness.to_json(),
                    "z": [wz.real, wz.imag] if wz is not None else None,
                    "abs_z": None if wz is None else abs(wz),
                    "domain": "cayley s' = (z - 1)/(z + 1)",
                },
            }
        )


def sampled_analysis(net: DiscreteNPort) -> SampledAnalysis:
    """Discrete passivity and absolute stability of ``net`` (module docstring): the continuous
    criteria, each defined once, on the Cayley image.

    Parameters
    ----------
    net
        The discrete n-port.

    Returns
    -------
    SampledAnalysis
        ``.verdict``, ``.passive``, ``.damping_margin`` (N s/m), ``.theta_peak`` (rad/sample),
        ``.witness``.

    Examples
    --------
    A unit mass under the semi-implicit Euler step (``v[k] = v[k - 1] + T F[k] / M``) has the
    admittance ``T z / (M (z - 1))``: lossless, hence discrete-passive and marginal.

    >>> import numpy as np
    >>> net = DiscreteNPort.from_statespace([[1.0]], [[1e-3]], [[1.0]], [[1e-3]], 1e-3)
    >>> r = sampled_analysis(net)
    >>> r.passive, r.verdict
    (True, 'marginal')
    """
    return SampledAnalysis(net, analyze(net.cayley(), frequency_unit=2.0 / net.dt))


def sampled_exact(net: DiscreteNPort, *, margin_only: bool = False) -> ExactResult:
    """The exact absolute-stability result of ``net``'s Cayley image alone, on the grid and with the
    checks :func:`sampled_analysis` uses (so the same verdict, margin and frequencies), without the
    passivity test and the published criteria.

    Parameters
    ----------
    net
        The discrete n-port.
    margin_only
        As :func:`analysis.exact.absolute_stability`: only the verdict class and the margin (no
        witness search, so a negative margin is ``inconclusive`` rather than ``unstable``; no mu peak).

    Returns
    -------
    ExactResult
        Frequencies are ``w' = tan(theta / 2)`` (:func:`theta_of` gives rad/sample).
    """
    image = net.cayley()
    port_scale(image, None)  # refused exactly where analyze refuses it
    return absolute_stability(
        image, grid=analysis_grid(image, None), margin_only=margin_only, frequency_unit=2.0 / net.dt
    )
