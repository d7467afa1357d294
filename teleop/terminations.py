"""Port terminations: passive impedances ``T(s)`` for the analysis and their exact discrete realization.

A termination closes one port of ``m`` DOFs: ``F_k = F*_k - T_k(s) V_k`` (docs/conventions.md), with
``F*_k`` the exogenous force (:mod:`teleop.inputs`) and ``T_k`` an ``m x m`` positive-real impedance.
Types, as written in a scenario (``ports.<name>.termination``):

``force_source``
    ``T = 0``: the port is driven by ``F*`` alone.
``tf``
    ``num``, ``den`` (coefficients, highest power of ``s`` first): ``T = num/den`` (on an ``m``-DOF
    port the same function on every DOF, ``diag``); or ``entries``, an ``m x m`` list of
    ``{num, den}`` tables.
``rlk``
    ``R``, ``L``, ``K`` (each optional, default 0): ``T = R + L s + K/s``.
``msd``
    ``m``, ``b``, ``k`` (each optional, default 0): a human arm or environment, ``T = m s + b + k/s``.
``spring_wall``
    ``k`` (required), ``b`` (default 0): the port tied to a rigid wall by a spring-damper, ``T = b + k/s``.

Each coefficient of ``rlk``, ``msd`` and ``spring_wall`` is a number (times the identity), a list of
``m`` numbers (diagonal) or an ``m x m`` matrix.

Passivity (positive realness) is the project's one n-port passivity test
(:func:`analysis.criteria.passivity.nport_passivity`) of ``T`` as a one-port: no right-half-plane
pole; every pole on the imaginary axis (``s = 0`` and ``s = infinity`` included, the latter the ``L``
of an ``L s`` term) simple with a Hermitian positive semidefinite residue matrix; and
``He T(jw) >= 0`` by eigenvalues over frequency, the limits at 0 and infinity exact.

Discrete realization (:meth:`Termination.discrete`)
---------------------------------------------------
The simulator adds the mass-like part ``L`` (:meth:`Termination.improper_part`) to the device and
the termination supplies the force of the proper rest, split as

``T(s) - L s = D + K0/s + T_r(s)``,

``D`` the feedthrough, ``K0`` the residue at ``s = 0`` (a spring) and ``T_r`` strictly proper with no
pole at 0, realized as ``z' = A z + B v``, ``f_r = C z``. Over one step the simulator holds the port
velocity constant (``v_k`` on ``[t_k, t_k + dt)``; the position moves linearly) and applies a constant
force. The realization is exact for that input: its state is the continuous state sampled (zero-order
hold on the velocity, ``z_{k+1} = e^{A dt} z_k + Gamma_1 B v_k``) and the force it applies is the
*average* of the continuous termination force over the step,

``f_k = -[C Gamma_1/dt z_k + (D + C Gamma_2 B/dt + K0 dt/2) v_k + K0 (x_k - x_0)]``,

with ``Gamma_1 = int_0^dt e^{A t} dt``, ``Gamma_2 = int_0^dt int_0^t e^{A u} du dt`` (one matrix
exponential, Van Loan's block form) and ``x_k`` the port position at the start of the step (the
spring uses the position itself, so it cannot drift from the simulator's). Since the velocity is
constant over the step, ``-f_k . v_k dt`` is exactly the energy the continuous termination absorbs
in that step: for a passive ``T`` started at rest, ``-sum_k f_k . v_k dt >= 0`` for every velocity
sequence and every ``dt`` (not only at 1 kHz), equal to the energy the continuous termination
dissipates plus what it stores. Its frequency response is ``T(jw)`` up to the hold and averaging
(amplitude ``~ 1 - (w dt)^2/12`` at low frequency, no phase lag); the spring part is exactly the
bilinear (Tustin) map ``K0 dt/2 (z + 1)/(z - 1)``.

With the feedthrough ``D`` applied explicitly (the force of step ``k`` computed from ``v_k`` before
the step), a large ``D`` against a small device mass can still make the *coupled* explicit loop
unstable (Colgate's ``D dt / M < 2``-type limits); :attr:`DiscreteTermination.d` exposes the total
feedthrough so that the simulator can treat it implicitly instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import scipy.linalg

from analysis.criteria.passivity import nport_passivity
from analysis.network import NPort, RationalMatrix
from analysis.polymatrix import cancel, trim
from teleop.schema import (
    SchemaError,
    check_keys,
    dof_matrix,
    implied_size,
    number_list,
    require,
    string,
    table,
)

__all__ = ["TERMINATION_TYPES", "Termination", "DiscreteTermination", "termination_from_spec", "implied_dof"]

TERMINATION_TYPES: dict[str, tuple[str, ...]] = {
    "force_source": ("type",),
    "tf": ("type", "num", "den", "entries"),
    "rlk": ("type", "R", "L", "K"),
    "msd": ("type", "m", "b", "k"),
    "spring_wall": ("type", "k", "b"),
}


def _controller_form(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C)`` of the controller (companion) form of a strictly proper ``num / den``.

    The realization of ``scipy.signal.tf2ss``: ``A`` has ``-den[1:] / den[0]`` as its first row and
    an identity below, ``B = e_1``, ``C`` the numerator padded to ``len(den) - 1`` (divided by
    ``den[0]``).
    """
    den = trim(den)
    num = np.asarray(num, dtype=float) / den[0]
    den = den / den[0]
    k = den.size - 1
    a = np.vstack([-den[None, 1:], np.eye(k - 1, k)])
    c = np.zeros((1, k))
    c[0, k - num.size :] = num
    return a, np.eye(k, 1), c


def _rlk_entry(l: float, r: float, k: float) -> tuple[np.ndarray, np.ndarray]:  # noqa: E741
    """``cancel([l, r, k], [1, 0])`` (:func:`analysis.polymatrix.cancel`, its :func:`trim` included) in
    closed form, on Python floats: the only common root can be ``s = 0``, one exactly when ``k = 0``."""
    c = [float(l), float(r), float(k)]
    big = max(abs(x) for x in c)
    if big == 0:
        return np.zeros(1), np.ones(1)
    num = c[next(i for i, x in enumerate(c) if abs(x) > 1e-100 * big) :]
    if num[-1] == 0:
        return np.array(num[:-1]), np.ones(1)
    return np.array(num), np.array([1.0, 0.0])


@dataclass(frozen=True, eq=False)
class _Split:
    """``T(s) = L s + D + K0/s + T_r(s)`` entrywise, ``T_r`` strictly proper without a pole at 0."""

    L: np.ndarray
    D: np.ndarray
    K0: np.ndarray
    rest: list[list[tuple[np.ndarray, np.ndarray]]]


@dataclass(frozen=True, eq=False)
class Termination:
    """A passive ``m x m`` impedance ``T(s)`` closing one port (``F = F* - T(s) V``).

    Attributes
    ----------
    kind
        The scenario type it was built from (``"tf"``, ``"rlk"``, ...).
    rational
        The entries as polynomial coefficients in ``s`` (common factors cancelled).
    """

    kind: str
    rational: RationalMatrix

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_entries(
        cls, kind: str, entries: Sequence[Sequence[tuple[Sequence[float], Sequence[float]]]]
    ) -> Termination:
        """From an ``m x m`` nested list of ``(num, den)`` coefficient pairs (highest power first)."""
        rows = [[cancel(np.asarray(n, float), np.asarray(d, float)) for n, d in row] for row in entries]
        if not rows or any(len(r) != len(rows) for r in rows):
            raise ValueError("termination entries must form a non-empty square matrix")
        return cls(kind, RationalMatrix.from_pairs(rows))

    @classmethod
    def from_rlk(cls, kind: str, r: np.ndarray, l: np.ndarray, k: np.ndarray) -> Termination:  # noqa: E741
        """``T = R + L s + K/s`` from three ``m x m`` matrices.

        The same termination as :meth:`from_entries` of the entries ``(L s^2 + R s + K) / s`` (tested
        bit for bit), built without polynomial arithmetic: the sampled witness search
        (:func:`teleop.sim.sampled.find_witness`) builds thousands of them.
        """
        m = r.shape[0]
        rows = [[_rlk_entry(l[i, j], r[i, j], k[i, j]) for j in range(m)] for i in range(m)]
        t = cls(kind, RationalMatrix.from_pairs(rows))
        split = _Split(np.zeros((m, m)), np.zeros((m, m)), np.zeros((m, m)), [])
        for i, row in enumerate(rows):
            for j, (num, den) in enumerate(row):
                # num / den is L s + D (den = [1]) or (L s^2 + D s + K0) / s (den = [1, 0]), the leading
                # coefficients possibly trimmed: read them from the end
                for part, c in zip((split.K0, split.D, split.L)[2 - den.size :], num[::-1], strict=False):
                    part[i, j] = c
            split.rest.append([(np.zeros(1), den if den.size == 1 else den[:-1]) for _, den in row])
        t.__dict__["_split"] = split  # the cached property, computed in closed form
        return t

    @classmethod
    def force_source(cls, dof: int) -> Termination:
        """``T = 0`` on ``dof`` DOFs."""
        return cls.from_entries("force_source", [[([0.0], [1.0])] * dof for _ in range(dof)])

    # ------------------------------------------------------------------ views
    @property
    def dof(self) -> int:
        """Number of DOFs of the port (the matrix size ``m``)."""
        return self.rational.n

    @cached_property
    def _entries(self) -> list[list[tuple[np.ndarray, np.ndarray]]]:
        m = self.dof
        return [
            [(trim(self.rational.num[i, j]), trim(self.rational.den[i, j])) for j in range(m)]
            for i in range(m)
        ]

    @property
    def is_zero(self) -> bool:
        """True for a force source (every entry identically zero)."""
        return not np.any(self.rational.num != 0)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """``T(s)`` at complex frequencies ``s`` (shape ``(F,)``) -> ``(F, m, m)``."""
        return self.rational(np.atleast_1d(np.asarray(s, dtype=complex)))

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """``T(j omega)`` -> ``(F, m, m)``."""
        return self(1j * np.atleast_1d(np.asarray(omega, dtype=float)))

    def nport(self, name: str | None = None) -> NPort:
        """The termination as a one-port network of block size ``m`` in impedance form."""
        return NPort.from_rational(
            self.rational, "impedance", ports=(self.dof,), names=(name,) if name is not None else None
        )

    @cached_property
    def _split(self) -> _Split:
        m = self.dof
        L, D, K0 = np.zeros((m, m)), np.zeros((m, m)), np.zeros((m, m))
        rest: list[list[tuple[np.ndarray, np.ndarray]]] = []
        for i, row in enumerate(self._entries):
            out_row = []
            for j, (num, den) in enumerate(row):
                if num.size - den.size > 1:
                    raise ValueError(
                        f"entry [{i}][{j}] has a pole of order {num.size - den.size} at infinity"
                    )
                q, r = np.polydiv(num, den) if num.size >= den.size else (np.zeros(1), num)
                q = np.atleast_1d(q)
                if q.size == 2:
                    L[i, j], D[i, j] = q
                else:
                    D[i, j] = q[-1]
                r = trim(r)
                if den[-1] == 0 and np.any(r != 0):
                    if den.size > 1 and den[-2] == 0:
                        raise ValueError(f"entry [{i}][{j}] has a multiple pole at s = 0")
                    d1 = den[:-1]
                    K0[i, j] = r[-1] / d1[-1]
                    r = trim(np.polysub(r, K0[i, j] * d1)[:-1])
                    den = d1
                out_row.append((r, den))
            rest.append(out_row)
        return _Split(L, D, K0, rest)

    def improper_part(self) -> np.ndarray:
        """The ``m x m`` matrix ``L`` of the ``L s`` term (mass-like; the simulator adds it to the device)."""
        return self._split.L.copy()

    # ------------------------------------------------------------------ passivity
    def passivity_violation(self) -> str | None:
        """Why ``T`` is not positive real, or ``None`` when it is.

        The n-port passivity test of :meth:`nport` (:func:`analysis.criteria.passivity.nport_passivity`,
        see the module docstring), its reason in one line; ``L s + R + K / s`` with ``L``, ``K``
        symmetric and ``L``, ``K``, ``R + R^T`` positive semidefinite is passive in closed form.
        """
        if self.is_zero or self._rlk_passive():
            return None
        res = nport_passivity(self.nport())
        if res.verdict == "passive":
            return None
        if res.failed == "C":
            return f"He T(jw) has eigenvalue {res.margin:.6g} < 0 at w = {res.omega:.6g} rad/s"
        return res.detail.rstrip(".")

    def _rlk_passive(self) -> bool:
        """Whether ``T = L s + D + K0 / s`` exactly (no other pole) with ``L`` and ``K0`` symmetric
        positive semidefinite and ``D + D^T`` positive semidefinite: then ``He T(s) = L Re s +
        He D + K0 Re(1/s)`` is positive semidefinite on ``Re s > 0``, so ``T`` is positive real (the
        sufficient closed form that spares the general test on every ``msd`` and ``rlk`` variant of
        a batch). ``False`` says nothing: the general test decides."""
        try:
            sp = self._split
        except ValueError:  # a pole of higher order at infinity: the general test reports it
            return False
        if any(np.any(r != 0) for row in sp.rest for r, _ in row):
            return False

        def psd(a: np.ndarray) -> bool:
            return bool(np.array_equal(a, a.T) and np.linalg.eigvalsh(a)[0] >= 0.0)

        return psd(sp.L) and psd(sp.K0) and psd(sp.D + sp.D.T)

    # ------------------------------------------------------------------ simulation
    def discrete(self, dt: float) -> DiscreteTermination:
        """The exact step-averaged realization of ``T(s) - L s`` at time step ``dt`` (module docstring)."""
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError("dt must be a positive number")
        sp = self._split
        m = self.dof
        blocks: list[tuple[int, int, np.ndarray, np.ndarray, np.ndarray]] = []
        for i in range(m):
            for j in range(m):
                r, den = sp.rest[i][j]
                if not np.any(r != 0):
                    continue
                a, b, c = _controller_form(r, den)
                blocks.append((i, j, a, b, c))
        n = sum(blk[2].shape[0] for blk in blocks)
        A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n))
        o = 0
        for i, j, a, b, c in blocks:
            q = a.shape[0]
            A[o : o + q, o : o + q] = a
            B[o : o + q, j] = b[:, 0]
            C[i, o : o + q] = c[0]
            o += q
        if n:
            big = np.zeros((3 * n, 3 * n))
            big[:n, :n] = A
            big[:n, n : 2 * n] = np.eye(n)
            big[n : 2 * n, 2 * n :] = np.eye(n)
            e = scipy.linalg.expm(big * dt)
            phi, g1, g2 = e[:n, :n], e[:n, n : 2 * n], e[:n, 2 * n :]
            ad, bd, cd = phi, g1 @ B, C @ g1 / dt
            d = sp.D + C @ g2 @ B / dt + sp.K0 * dt / 2
        else:
            ad, bd, cd = np.zeros((0, 0)), np.zeros((0, m)), np.zeros((m, 0))
            d = sp.D + sp.K0 * dt / 2
        return DiscreteTermination(dt=float(dt), a=ad, b=bd, c=cd, d=d, k0=sp.K0.copy())

    def sampled_impedance(
        self, dt: float, *, implicit: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The termination as the simulator realizes it, as a discrete impedance in the sampled pairing.

        With ``v[k] = dx[k] / dt`` the port's displacement over step ``k`` divided by ``dt`` (the
        velocity at the end of the step under MuJoCo's semi-implicit Euler) and ``f_r[k]`` the
        reaction the termination opposes over that step (the port force is ``F*[k] - f_r[k]``), the
        plan (:mod:`teleop.sim.plan`) applies

        ``f_r[k] = c zeta[k] + k0 p[k] + d_i v[k] + d_e v[k - 1] + L (v[k] - v[k - 1]) / dt``,

        ``zeta[k + 1] = a zeta[k] + b v[k]``, ``p[k + 1] = p[k] + dt v[k]`` (the port displacement),
        with :meth:`discrete`'s ``a, b, c, d, k0``, ``L`` the mass-like part (armature, integrated
        with the new velocity), ``d_i`` the part of ``d`` MuJoCo integrates implicitly (the symmetric
        part on a joint port, as joint or tendon damping) and ``d_e = d - d_i`` the part applied
        explicitly with the velocity known before the step. So
        ``T_d(z) = c (zI - a)^-1 b + d_i + d_e / z + k0 dt / (z - 1) + L (z - 1) / (dt z)``.

        Parameters
        ----------
        dt
            Time step (s).
        implicit
            ``True`` for a joint port (MuJoCo damping), ``False`` for a site port (all of ``d``
            explicit; a site port cannot carry ``L``).

        Returns
        -------
        a, b, c, d
            ``x[k + 1] = a x[k] + b v[k]``, ``f_r[k] = c x[k] + d v[k]``; states ``[zeta, p, v[k - 1]]``.
        """
        dd = self.discrete(dt)
        m = self.dof
        L = self.improper_part()
        d_i = (dd.d + dd.d.T) / 2 if implicit else np.zeros((m, m))
        d_e = dd.d - d_i
        nz = dd.a.shape[0]
        n = nz + 2 * m
        a = np.zeros((n, n))
        b = np.zeros((n, m))
        c = np.zeros((m, n))
        a[:nz, :nz], b[:nz] = dd.a, dd.b
        a[nz : nz + m, nz : nz + m] = np.eye(m)
        b[nz : nz + m] = dt * np.eye(m)
        b[nz + m :] = np.eye(m)
        c[:, :nz], c[:, nz : nz + m], c[:, nz + m :] = dd.c, dd.k0, d_e - L / dt
        return a, b, c, d_i + L / dt


class DiscreteTermination:
    """Exact step-averaged discrete realization of ``T(s) - L s`` (see the module docstring).

    ``f_k = -(c z_k + d v_k + k0 (x_k - x_0))``, ``z_{k+1} = a z_k + b v_k``; ``f_k`` is the force the
    termination applies *to* the port during step ``k`` (its reaction ``T V`` with the sign flipped).

    Attributes
    ----------
    dt
        Time step (s).
    a, b, c, d
        The state-space matrices (``d`` is the total feedthrough, spring half-step included).
    k0
        Residue of ``T`` at ``s = 0`` (the spring acting on the port displacement ``x - x_0``).
    """

    def __init__(
        self, *, dt: float, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, k0: np.ndarray
    ):
        self.dt = dt
        self.a, self.b, self.c, self.d, self.k0 = a, b, c, d, k0
        m, n = d.shape[0], a.shape[0]
        self.dof = m
        self._has_spring = bool(np.any(k0 != 0))
        self._z = np.zeros(n)
        self._zn = np.zeros(n)
        self._zb = np.zeros(n)
        self._tmp = np.zeros(m)
        self._dx = np.zeros(m)
        self._x0 = np.zeros(m)
        self._started = False

    def reset(self, x0: np.ndarray | None = None) -> None:
        """Back to rest; the spring's rest position is ``x0``, or the position of the next :meth:`step`."""
        self._z[:] = 0.0
        if x0 is None:
            self._started = False
        else:
            self._x0[:] = x0
            self._started = True

    def step(self, x: np.ndarray, v: np.ndarray, out: np.ndarray) -> None:
        """Advance one step; write into ``out`` (shape ``(m,)``) the force applied to the port.

        Parameters
        ----------
        x
            Port position at the start of the step (used by the spring part only).
        v
            Port velocity, held over the step.
        out
            Receives ``f_k`` (N or N m); no allocation.
        """
        if not self._started:
            self._x0[:] = x
            self._started = True
        np.matmul(self.d, v, out=out)
        if self._z.size:
            np.matmul(self.c, self._z, out=self._tmp)
            out += self._tmp
            np.matmul(self.a, self._z, out=self._zn)
            np.matmul(self.b, v, out=self._zb)
            np.add(self._zn, self._zb, out=self._z)
        if self._has_spring:
            np.subtract(x, self._x0, out=self._dx)
            np.matmul(self.k0, self._dx, out=self._tmp)
            out += self._tmp
        np.negative(out, out=out)

    def freqresp(self, omega: np.ndarray) -> np.ndarray:
        """The discrete impedance ``T_d(e^{j w dt})`` (reaction over held velocity), ``(F, m, m)``.

        This is the ratio of ``-f_k`` to ``v_k`` in sinusoidal steady state, to compare with ``T(jw)``.
        """
        z = np.exp(1j * np.atleast_1d(np.asarray(omega, dtype=float)) * self.dt)
        out = np.broadcast_to(self.d.astype(complex), (z.size,) + self.d.shape).copy()
        n = self._z.size
        if n:
            pencil = z[:, None, None] * np.eye(n) - self.a
            out += self.c @ np.linalg.solve(pencil, np.broadcast_to(self.b, (z.size,) + self.b.shape))
        if self._has_spring:
            out += self.k0 * (self.dt / (z - 1.0))[:, None, None]
        return out


# ---------------------------------------------------------------------- scenario tables
MAX_DEGREE = 32
"""Highest polynomial degree of a termination's ``num``/``den`` (a physical hand or environment model
has a handful of poles; a degree in the thousands is a mistake whose roots would take minutes)."""


def _coeffs(d: dict[str, Any], key: str, name: str) -> np.ndarray:
    c = number_list(require(d, key, name), f"{key}.{name}")
    if c.size - 1 > MAX_DEGREE:
        raise SchemaError(f"{key}.{name}", f"degree {c.size - 1} is over the limit of {MAX_DEGREE}")
    if not np.any(c != 0) and name == "den":
        raise SchemaError(f"{key}.{name}", "must not be all zero")
    return c


def implied_dof(spec: Any) -> int | None:
    """The port size a termination table implies by its shapes (``None`` when it is scalar or malformed)."""
    if not isinstance(spec, dict):
        return None
    for k in ("entries", "R", "L", "K", "m", "b", "k"):
        n = implied_size(spec.get(k))
        if n is not None:
            return n
    return None


_VIOLATIONS: dict[tuple[int, str], str | None] = {}
_VIOLATIONS_KEPT = 1024


def _plain(x: Any) -> bool:
    """``x`` is made of TOML's plain values only (its ``repr`` is then exact and complete)."""
    if isinstance(x, dict):
        return all(isinstance(k, str) and _plain(v) for k, v in x.items())
    if isinstance(x, list | tuple):
        return all(_plain(v) for v in x)
    return isinstance(x, str | int | float | bool)


def _violation(term: Termination, spec: dict[str, Any], dof: int) -> str | None:
    """``term.passivity_violation()``, remembered per table: every cell of a sweep validates the same
    terminations, and ``term`` is a function of its table and ``dof`` (tables holding anything but
    plain values are not remembered)."""
    if not _plain(spec):
        return term.passivity_violation()
    key = (dof, repr(spec))
    if key not in _VIOLATIONS:
        if len(_VIOLATIONS) >= _VIOLATIONS_KEPT:
            _VIOLATIONS.clear()
        _VIOLATIONS[key] = term.passivity_violation()
    return _VIOLATIONS[key]


def termination_from_spec(spec: Any, dof: int, key: str) -> Termination:
    """Build and check the termination described by a scenario table.

    Parameters
    ----------
    spec
        The TOML table (``{type = ..., ...}``).
    dof
        The port size ``m``.
    key
        Its dotted key (``ports.h1.termination``), for messages.

    Raises
    ------
    teleop.schema.SchemaError
        A malformed table, or a termination that is not passive (the message names the port).
    """
    spec = table(spec, key)
    kind = string(require(spec, key, "type"), f"{key}.type")
    if kind not in TERMINATION_TYPES:
        raise SchemaError(
            f"{key}.type",
            f"unknown termination type {kind!r} (expected one of {', '.join(TERMINATION_TYPES)})",
        )
    check_keys(spec, key, TERMINATION_TYPES[kind])
    if kind == "force_source":
        return Termination.force_source(dof)
    if kind == "tf":
        term = _tf(spec, dof, key)
    else:
        names = {"rlk": ("R", "L", "K"), "msd": ("b", "m", "k"), "spring_wall": ("b", None, "k")}[kind]
        if kind == "spring_wall":
            require(spec, key, "k")
        mats = [
            dof_matrix(spec.get(n, 0.0), f"{key}.{n}", dof) if n is not None else np.zeros((dof, dof))
            for n in names
        ]
        term = Termination.from_rlk(kind, *mats)
    why = _violation(term, spec, dof)
    if why is not None:
        raise SchemaError(key, f"termination is not passive: {why}")
    return term


def _tf(spec: dict[str, Any], dof: int, key: str) -> Termination:
    if "entries" in spec:
        for k in ("num", "den"):
            if k in spec:
                raise SchemaError(f"{key}.{k}", "give either num/den or entries, not both")
        rows = spec["entries"]
        ek = f"{key}.entries"
        if not (
            isinstance(rows, list)
            and len(rows) == dof
            and all(isinstance(r, list) and len(r) == dof for r in rows)
        ):
            raise SchemaError(ek, f"must be a {dof} x {dof} list of {{num, den}} tables")
        entries = []
        for i, row in enumerate(rows):
            out = []
            for j, e in enumerate(row):
                k = f"{ek}.{i}.{j}"
                e = table(e, k)
                check_keys(e, k, ("num", "den"), ("num", "den"))
                out.append((_coeffs(e, k, "num"), _coeffs(e, k, "den")))
            entries.append(out)
        return Termination.from_entries("tf", entries)
    num, den = _coeffs(spec, key, "num"), _coeffs(spec, key, "den")
    zero = (np.zeros(1), np.ones(1))
    return Termination.from_entries(
        "tf", [[(num, den) if i == j else zero for j in range(dof)] for i in range(dof)]
    )
