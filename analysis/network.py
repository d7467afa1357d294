"""The n-port network object: one immittance form, a port structure, batched evaluation.

An :class:`NPort` is built from any of

* a matrix of rational entries given as polynomial coefficients in ``s`` (highest power
  first), each optionally multiplied by a pure delay ``exp(-s T)`` (:meth:`NPort.from_rational`);
* python-control objects: a matrix of SISO ``TransferFunction`` s, a MIMO ``TransferFunction``
  or a ``StateSpace`` (:meth:`NPort.from_control`);
* a callable ``s -> ndarray`` (:meth:`NPort.from_callable`);
* sampled data ``M(j w_i)`` (:meth:`NPort.from_samples`).

Evaluation is batched: ``net(s)`` takes an array of complex frequencies of shape ``(F,)`` and
returns ``batch_shape + (F, n, n)``, where ``batch_shape`` is the shape of the parameter sets a
rational network carries (coefficients may have leading batch axes; see
:class:`RationalMatrix`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
import scipy.linalg
from numpy.polynomial import polynomial as npp

from analysis import immittance as imm
from analysis import polymatrix
from analysis.errors import UserError
from analysis.frequency import pole_condition, pole_frequencies

Form = Literal["impedance", "admittance", "hybrid", "scattering"]
FORMS: tuple[str, ...] = ("impedance", "admittance", "hybrid", "scattering")

__all__ = ["Form", "FORMS", "NetworkError", "RationalMatrix", "StateSpaceMatrix", "NPort", "block_diagonal"]


class NetworkError(UserError):
    """Malformed network description (shape, block sizes, coefficients, form)."""


def _is_real(v: object) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def _as_coeffs(c: object, what: str) -> np.ndarray:
    ok = _is_real(c) or isinstance(c, np.ndarray) or (isinstance(c, (list, tuple)) and all(map(_is_real, c)))
    if not ok:
        raise NetworkError(f"{what}: coefficients must be a non-empty list of numbers")
    try:
        a = np.atleast_1d(np.asarray(c, dtype=float))
    except (TypeError, ValueError, OverflowError):
        raise NetworkError(f"{what}: coefficients must be a non-empty list of numbers") from None
    if a.ndim != 1 or a.size == 0:
        raise NetworkError(f"{what}: coefficients must be a non-empty list of numbers")
    if not np.all(np.isfinite(a)):
        raise NetworkError(f"{what}: non-finite coefficient")
    return polymatrix.strip_leading_zeros(a) if np.any(a != 0) else np.zeros(1)


RECIPROCAL_RTOL = 64 * np.finfo(float).eps
"""Entries ``ij`` and ``ji`` that agree this closely (relative, on their cross products) are one
function: :meth:`RationalMatrix.reciprocal_to_rounding`."""


@dataclass(frozen=True)
class RationalMatrix:
    """A matrix of rational functions of ``s``, each times ``exp(-s T_ij)``.

    Attributes
    ----------
    num, den
        Coefficients, highest power first, shape ``batch + (n, n, K)`` (left-padded with zeros
        to a common length ``K``).
    delay
        Delays ``T_ij >= 0`` in seconds, shape ``batch + (n, n)``.
    """

    num: np.ndarray
    den: np.ndarray
    delay: np.ndarray

    @property
    def n(self) -> int:
        return self.num.shape[-2]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return self.num.shape[:-3]

    @property
    def has_delay(self) -> bool:
        return bool(np.any(self.delay != 0))

    @staticmethod
    def from_entries(entries: Sequence[Sequence[object]]) -> RationalMatrix:
        """Build from a nested list of entries.

        Each entry is a dict ``{"num": [...], "den": [...], "delay": T}`` (``den`` defaults to
        ``[1]`` and ``delay`` to 0), a ``(num, den)`` or ``(num, den, delay)`` tuple, or a number.
        """
        n = len(entries)
        if n == 0 or any(len(row) != n for row in entries):
            raise NetworkError("entries must form a non-empty square matrix")
        pairs: list[tuple[np.ndarray, np.ndarray]] = []
        dels = np.zeros((n, n))
        for i, row in enumerate(entries):
            for j, e in enumerate(row):
                where = f"entry [{i}][{j}]"
                if isinstance(e, dict):
                    unknown = set(e) - {"num", "den", "delay"}
                    if unknown:
                        raise NetworkError(f"{where}: unknown key {sorted(unknown)[0]!r}")
                    if "num" not in e:
                        raise NetworkError(f"{where}: missing 'num'")
                    num, den, d = e["num"], e.get("den", [1.0]), e.get("delay", 0.0)
                elif isinstance(e, (tuple, list)) and len(e) in (2, 3) and not np.isscalar(e[0]):
                    num, den = e[0], e[1]
                    d = e[2] if len(e) == 3 else 0.0
                elif np.isscalar(e):
                    num, den, d = [e], [1.0], 0.0
                else:
                    raise NetworkError(f"{where}: expected {{num, den, delay}}")
                nn = _as_coeffs(num, f"{where} num")
                dd = _as_coeffs(den, f"{where} den")
                if not np.any(dd != 0):
                    raise NetworkError(f"{where}: zero denominator")
                try:
                    d = float(d)
                except (TypeError, ValueError):
                    raise NetworkError(f"{where}: delay must be a number") from None
                if not np.isfinite(d) or d < 0:
                    raise NetworkError(f"{where}: delay must be finite and >= 0")
                pairs.append((nn, dd))
                dels[i, j] = d
        return RationalMatrix.from_pairs([pairs[i * n : (i + 1) * n] for i in range(n)], dels)

    @staticmethod
    def from_pairs(
        rows: Sequence[Sequence[tuple[np.ndarray, np.ndarray]]], delay: np.ndarray | None = None
    ) -> RationalMatrix:
        """From a nested list of ``(num, den)`` coefficient arrays (highest power first, already
        checked), left-padded to a common length; ``delay`` defaults to zero."""
        k = max(max(nn.size, dd.size) for row in rows for nn, dd in row)
        shape = (len(rows), len(rows[0]))
        num, den = np.zeros(shape + (k,)), np.zeros(shape + (k,))
        for i, row in enumerate(rows):
            for j, (nn, dd) in enumerate(row):
                num[i, j, k - nn.size :] = nn
                den[i, j, k - dd.size :] = dd
        return RationalMatrix(num, den, np.zeros(shape) if delay is None else delay)

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """Evaluate at complex ``s`` (shape ``(F,)``); returns ``batch + (F, n, n)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        sv = s[:, None, None]
        shape = self.num.shape[:-3] + (s.size,) + self.num.shape[-3:-1]
        # Horner's scheme, highest power first: one multiply-add per coefficient, in place
        num = np.array(np.broadcast_to(self.num[..., None, :, :, 0], shape), dtype=complex)
        den = np.array(np.broadcast_to(self.den[..., None, :, :, 0], shape), dtype=complex)
        for k in range(1, self.num.shape[-1]):
            num *= sv
            num += self.num[..., None, :, :, k]
            den *= sv
            den += self.den[..., None, :, :, k]
        out = np.divide(num, den, out=num)
        if self.has_delay:
            out = out * np.exp(-s[:, None, None] * self.delay[..., None, :, :])
        return out

    def entry_poles(self) -> list[np.ndarray]:
        """Poles of every entry (roots of its denominator, :func:`analysis.polymatrix.roots`), flattened
        over the batch."""
        dens = self.den.reshape(-1, self.den.shape[-1])
        return [polymatrix.roots(d) for d in dens]

    def poles(self) -> np.ndarray:
        """Union of the entry poles (with duplicates merged to 1e-9 relative)."""
        allp = np.concatenate([p for p in self.entry_poles()] + [np.zeros(0, complex)])
        return _unique_complex(allp)

    def zeros(self) -> np.ndarray:
        """Union of the entry zeros (roots of every numerator, :func:`analysis.polymatrix.roots`)."""
        nums = self.num.reshape(-1, self.num.shape[-1])
        z = [polymatrix.roots(c) for c in nums if np.any(c != 0)]
        return _unique_complex(np.concatenate(z + [np.zeros(0, complex)]))

    def reciprocal_to_rounding(self, rtol: float = RECIPROCAL_RTOL) -> tuple[RationalMatrix, float]:
        """The matrix made exactly symmetric where it is symmetric up to the rounding of its coefficients.

        Entries ``ij`` and ``ji`` are the same function when ``num_ij den_ji = num_ji den_ij``; their
        relative difference is measured on those cross products (each against its largest
        coefficient) and the delays must be equal. When every pair agrees within ``rtol`` the pair is
        replaced by its mean (both written with the denominator of ``ij``, scaled to the same leading
        coefficient): a difference of a few ulps, which a lossless double pole on the imaginary axis
        amplifies into a Hermitian part of ``1e-4`` of the entries beside the pole, is the input's
        rounding, not a nonreciprocal element. Batched matrices are returned unchanged.

        Returns
        -------
        (RationalMatrix, float)
            The snapped matrix (``self`` when not every pair agrees) and the largest relative
            difference (``0`` for a symmetric or a ``1 x 1`` matrix; ``inf`` for different delays).
        """
        n = self.n
        if self.batch_shape or n == 1:
            return self, 0.0
        worst = 0.0
        for i in range(n):
            for j in range(i + 1, n):
                if self.delay[i, j] != self.delay[j, i]:
                    return self, float("inf")
                a = np.convolve(self.num[i, j], self.den[j, i])
                b = np.convolve(self.num[j, i], self.den[i, j])
                size = max(float(np.abs(a).max()), float(np.abs(b).max()))
                if size > 0:
                    worst = max(worst, float(np.abs(a - b).max()) / size)
        if worst == 0.0 or worst > rtol:
            return self, worst
        num, den = self.num.copy(), self.den.copy()
        for i in range(n):
            for j in range(i + 1, n):
                dij, dji = den[i, j], den[j, i]
                lead_ij = dij[np.flatnonzero(dij)[0]]
                lead_ji = dji[np.flatnonzero(dji)[0]]
                same = np.abs(dij / lead_ij - dji / lead_ji).max() <= rtol
                if same:  # one denominator: the mean of both numerators over it
                    mean = (num[i, j] / lead_ij + num[j, i] / lead_ji) / 2 * lead_ij
                    num[i, j] = num[j, i] = mean
                    den[j, i] = dij
                else:  # the same function over other denominators: ij's
                    num[j, i], den[j, i] = num[i, j], dij
        return RationalMatrix(num, den, self.delay), worst

    def relative_degree(self) -> np.ndarray:
        """``deg num - deg den`` per entry (``-inf`` for zero entries), shape ``batch + (n, n)``."""
        k = self.num.shape[-1]
        dn = np.where(np.any(self.num != 0, -1), k - 1 - np.argmax(self.num != 0, -1), -np.inf)
        dd = k - 1 - np.argmax(self.den != 0, -1)
        return dn - dd


def _unique_complex(p: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    out: list[complex] = []
    for z in p:
        if not any(abs(z - w) <= rtol * max(1.0, abs(w)) for w in out):
            out.append(complex(z))
    return np.array(out, dtype=complex)


_SCHUR_MIN = 40
"""State count above which :class:`StateSpaceMatrix` evaluates through a Schur form."""


@dataclass(frozen=True)
class StateSpaceMatrix:
    """``C (sI - A)^-1 B + D`` with the poles known (eigenvalues of ``A``)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        nx = self.a.shape[0]
        if nx == 0:
            return np.broadcast_to(self.d.astype(complex), (s.size,) + self.d.shape).copy()
        if nx <= _SCHUR_MIN:
            pencil = s[:, None, None] * np.eye(nx) - self.a
            x = np.linalg.solve(pencil, np.broadcast_to(self.b, (s.size,) + self.b.shape))
            return self.c @ x + self.d
        # large models (a sampled delay line: one state per sample): A = Q T Q^H once, then one
        # triangular back-substitution per frequency, O(F nx^2 m) instead of O(F nx^3)
        t, qb, cq = self._schur
        x = np.empty((s.size, nx, qb.shape[1]), complex)
        for i in range(nx - 1, -1, -1):
            piv = s - t[i, i]
            if np.any(piv == 0):
                raise np.linalg.LinAlgError("Singular matrix")
            x[:, i, :] = (qb[i] + t[i, i + 1 :] @ x[:, i + 1 :, :]) / piv[:, None]
        return cq @ x + self.d

    @cached_property
    def _schur(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(T, Q^H B, C Q)`` of the complex Schur form ``A = Q T Q^H``."""
        t, q = scipy.linalg.schur(self.a, output="complex")
        return t, q.conj().T @ self.b, self.c @ q

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.a) if self.a.size else np.zeros(0, complex)


@dataclass(frozen=True)
class NPort:
    """A linear n-port in one immittance form.

    Attributes
    ----------
    form
        ``"impedance"``, ``"admittance"``, ``"hybrid"`` or ``"scattering"``.
    ports
        Block sizes ``(m_1, ..., m_p)``; their sum is the matrix size ``n``.
    effort_ports
        Hybrid form only: the ports whose effort (force) is the input.
    reference
        Scattering form only: the reference impedance (scalar, N s/m).
    evaluator
        ``s -> batch + (F, n, n)``.
    rational, statespace
        Exact descriptions when known (poles, zeros, behaviour at 0 and infinity).
    omega
        Sampled data only: the frequencies (rad/s) at which the data is known.
    names
        Optional port names.
    batch_shape
        Leading axes of parameter sets carried by the evaluator.
    hints
        Pole/zero frequencies (rad/s) inherited from a source description, for grid design.
    """

    form: str
    ports: tuple[int, ...]
    evaluator: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    effort_ports: tuple[int, ...] = ()
    reference: float = 1.0
    rational: RationalMatrix | None = field(default=None, repr=False)
    statespace: StateSpaceMatrix | None = field(default=None, repr=False)
    omega: np.ndarray | None = field(default=None, repr=False)
    names: tuple[str, ...] | None = None
    batch_shape: tuple[int, ...] = ()
    hints: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.form not in FORMS:
            raise NetworkError(f"unknown form {self.form!r} (expected one of {', '.join(FORMS)})")
        if any((not isinstance(m, (int, np.integer))) or m < 1 for m in self.ports):
            raise NetworkError("port block sizes must be positive integers")
        bad = [k for k in self.effort_ports if not 0 <= k < len(self.ports)]
        if bad:
            raise NetworkError(f"effort port {bad[0]} out of range 0..{len(self.ports) - 1}")
        if self.form != "hybrid" and self.effort_ports:
            raise NetworkError("effort_ports is only meaningful for the hybrid form")
        if self.form == "scattering" and not (np.isfinite(self.reference) and self.reference > 0):
            raise NetworkError("scattering reference must be a positive number")
        if self.names is not None and len(self.names) != len(self.ports):
            raise NetworkError("one name per port expected")

    def __repr__(self) -> str:
        if self.rational is not None:
            kind = "rational" + (", delays" if self.has_delay else "")
        elif self.statespace is not None:
            kind = f"state space, {self.statespace.a.shape[0]} states"
        elif self.omega is not None:
            kind = f"sampled at {self.omega.size} frequencies"
        else:
            kind = "callable"
        names = f", names {list(self.names)}" if self.names is not None else ""
        extra = ""
        if self.form == "hybrid":
            extra = f", effort ports {list(self.effort_ports)}"
        elif self.form == "scattering":
            extra = f", reference {self.reference:g} N s/m"
        batch = f", batch {self.batch_shape}" if self.batch_shape else ""
        return f"<NPort {self.form} {self.n}x{self.n}, ports {list(self.ports)}{names}{extra}; {kind}{batch}>"

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _ports(ports: Sequence[int] | None, n: int) -> tuple[int, ...]:
        if ports is None:
            return (1,) * n
        try:
            p = tuple(int(m) for m in ports)
        except (TypeError, ValueError):
            raise NetworkError("ports must be a list of positive integers") from None
        if any(m < 1 for m in p) or any(float(m) != float(q) for m, q in zip(p, ports, strict=True)):
            raise NetworkError("ports must be a list of positive integers")
        if sum(p) != n:
            raise NetworkError(f"block sizes {list(p)} sum to {sum(p)}, but the matrix is {n}x{n}")
        return p

    @classmethod
    def from_rational(
        cls,
        entries: Sequence[Sequence[object]] | RationalMatrix,
        form: str = "impedance",
        ports: Sequence[int] | None = None,
        effort_ports: Sequence[int] = (),
        *,
        reference: float = 1.0,
        names: Sequence[str] | None = None,
        allow_improper: bool = True,
    ) -> NPort:
        """Network from rational entries (polynomial coefficients, highest power first).

        Parameters
        ----------
        entries
            Nested ``n x n`` list (see :meth:`RationalMatrix.from_entries`) or a ready
            :class:`RationalMatrix` (which may carry batch axes of parameter sets).
        form, ports, effort_ports, reference, names
            See :class:`NPort`.
        allow_improper
            Impedances of masses are improper (``M s``); scattering matrices must be proper,
            and are checked whatever this flag says.

        An impedance, admittance or scattering matrix whose entries ``ij`` and ``ji`` agree up to the
        rounding of their coefficients (:data:`RECIPROCAL_RTOL`) is taken as reciprocal, exactly
        (:meth:`RationalMatrix.reciprocal_to_rounding`): coefficients printed to 17 digits from a
        reciprocal model differ by a few ulps, which a lossless double pole turns into a spurious loss.
        """
        rm = entries if isinstance(entries, RationalMatrix) else RationalMatrix.from_entries(entries)
        if form in ("impedance", "admittance", "scattering") and not effort_ports:
            rm, _ = rm.reciprocal_to_rounding()
        improper = np.argwhere(rm.relative_degree() > 0)
        if improper.size and (form == "scattering" or not allow_improper):
            i, j = improper[0][-2:]
            raise NetworkError(f"entry [{i}][{j}] is improper (numerator degree above denominator)")
        return cls(
            form=form,
            ports=cls._ports(ports, rm.n),
            evaluator=rm,
            effort_ports=tuple(effort_ports),
            reference=reference,
            rational=rm,
            names=tuple(names) if names is not None else None,
            batch_shape=rm.batch_shape,
        )

    @classmethod
    def from_control(
        cls,
        sys: object,
        form: str = "impedance",
        ports: Sequence[int] | None = None,
        effort_ports: Sequence[int] = (),
        **kw: object,
    ) -> NPort:
        """Network from python-control objects.

        Parameters
        ----------
        sys
            A square continuous-time MIMO ``control.TransferFunction``, a ``control.StateSpace``, or
            a nested ``n x n`` list of SISO ``TransferFunction`` s. Its output/input pair is the
            network's immittance in ``form``: for an impedance, inputs are port velocities (m/s or
            rad/s) and outputs port forces (N or N m). Delays are not part of python-control LTI
            objects; use :meth:`from_rational` for them.
        form, ports, effort_ports
            See :class:`NPort`; ``ports`` defaults to one scalar port per input.
        **kw
            Further :class:`NPort` fields (``names``, ``reference``).

        Returns
        -------
        NPort
            Exact: rational entries for a transfer function, the state-space matrices for a
            ``StateSpace`` (poles known in both cases).

        Raises
        ------
        NetworkError
            Not square, discrete-time, or not a python-control object.

        Examples
        --------
        >>> import control
        >>> net = NPort.from_control(control.tf([[[1, 0]]], [[[1, 2]]]))  # Z(s) = s / (s + 2)
        >>> net.ports
        (1,)
        """
        import control

        if isinstance(sys, control.StateSpace):
            if sys.ninputs != sys.noutputs:
                raise NetworkError("state-space network must be square (inputs == outputs)")
            if not sys.isctime():
                raise NetworkError("discrete-time systems are not n-port immittances here")
            ss = StateSpaceMatrix(*(np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C, sys.D)))
            return cls(
                form=form,
                ports=cls._ports(ports, sys.ninputs),
                evaluator=ss,
                effort_ports=tuple(effort_ports),
                statespace=ss,
                **kw,  # type: ignore[arg-type]
            )
        if isinstance(sys, control.TransferFunction):
            if sys.ninputs != sys.noutputs:
                raise NetworkError("transfer matrix must be square")
            if not sys.isctime():
                raise NetworkError("discrete-time systems are not n-port immittances here")
            rows = [
                [(sys.num_array[i, j], sys.den_array[i, j]) for j in range(sys.ninputs)]
                for i in range(sys.noutputs)
            ]
        elif isinstance(sys, Sequence):
            rows = []
            for row in sys:
                r = []
                for e in row:
                    if not isinstance(e, control.TransferFunction) or e.ninputs != 1 or e.noutputs != 1:
                        raise NetworkError("matrix entries must be SISO TransferFunctions")
                    r.append((e.num_array[0, 0], e.den_array[0, 0]))
                rows.append(r)
        else:
            raise NetworkError(f"cannot build a network from {type(sys).__name__}")
        return cls.from_rational(rows, form, ports, effort_ports, **kw)  # type: ignore[arg-type]

    @classmethod
    def from_callable(
        cls,
        fn: Callable[[np.ndarray], np.ndarray],
        n: int,
        form: str = "impedance",
        ports: Sequence[int] | None = None,
        effort_ports: Sequence[int] = (),
        **kw: object,
    ) -> NPort:
        """Network from a callable ``s -> (F, n, n)`` (vectorized over ``s``).

        No pole information is available: the frequency grid of the criteria is then generic.
        """

        def ev(s: np.ndarray) -> np.ndarray:
            s = np.atleast_1d(np.asarray(s, dtype=complex))
            out = np.asarray(fn(s), dtype=complex)
            if out.shape[-2:] != (n, n) or out.shape[-3] != s.size:
                raise NetworkError(f"callable returned shape {out.shape}, expected (..., {s.size}, {n}, {n})")
            return out

        return cls(
            form=form, ports=cls._ports(ports, n), evaluator=ev, effort_ports=tuple(effort_ports), **kw
        )  # type: ignore[arg-type]

    @classmethod
    def from_samples(
        cls,
        omega: np.ndarray,
        data: np.ndarray,
        form: str = "impedance",
        ports: Sequence[int] | None = None,
        effort_ports: Sequence[int] = (),
        **kw: object,
    ) -> NPort:
        """Network from measured data ``M(j omega_i)``, shape ``(F, n, n)``.

        Evaluation is only defined at the sampled frequencies (``s = j omega_i``).
        """
        w = np.asarray(omega, dtype=float)
        m = np.asarray(data, dtype=complex)
        if w.ndim != 1 or m.ndim != 3 or m.shape[0] != w.size or m.shape[1] != m.shape[2]:
            raise NetworkError("sampled data must be omega (F,) and data (F, n, n)")
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(m))):
            raise NetworkError("sampled data contains non-finite values")
        if np.any(np.diff(w) <= 0) or w[0] < 0:
            raise NetworkError("sampled omega must be non-negative and strictly increasing")
        order = {float(x): i for i, x in enumerate(w)}

        def ev(s: np.ndarray) -> np.ndarray:
            s = np.atleast_1d(np.asarray(s, dtype=complex))
            idx = []
            for x in s:
                k = order.get(float(x.imag)) if x.real == 0 else None
                if k is None:
                    raise NetworkError(f"sampled network is not known at s = {x}")
                idx.append(k)
            return m[idx]

        n = m.shape[1]
        return cls(
            form=form,
            ports=cls._ports(ports, n),
            evaluator=ev,
            effort_ports=tuple(effort_ports),
            omega=w,
            **kw,
        )  # type: ignore[arg-type]

    def to_control(self, *, pade: int | None = None) -> object:
        """The network as a python-control MIMO system (exact).

        Parameters
        ----------
        pade
            Networks with pure delays ``exp(-s T)`` have no rational form: by default they raise
            :class:`NetworkError`. With ``pade=N`` every delayed entry is multiplied by the
            ``N``-th order Pade approximant of its delay (``control.pade``), which is an
            approximation, not the network.

        Returns
        -------
        control.TransferFunction or control.StateSpace
            ``n x n``, continuous time, in this network's own immittance form (``self.form``;
            an impedance maps velocities, m/s or rad/s, to forces, N or N m). A rational network
            gives a ``TransferFunction`` with exactly its coefficients (improper entries such as
            a mass ``M s`` included); a state-space network gives the ``StateSpace`` of its
            matrices. Port names, when set, become the signal names (``name`` or
            ``name[k]`` for a multi-DOF port).

        Raises
        ------
        NetworkError
            Delays without ``pade``; batch axes of parameter sets; a network known only through a
            callable or sampled data (no finite description).
        """
        import control

        labels = self._labels()
        if self.statespace is not None and self.rational is None:
            ss = self.statespace
            return control.ss(ss.a, ss.b, ss.c, ss.d, inputs=labels, outputs=labels)
        rm = self.rational
        if rm is None:
            raise NetworkError(
                "this network has no finite description (callable or sampled data): "
                "it cannot become a python-control system"
            )
        if rm.batch_shape:
            raise NetworkError(f"the network carries parameter sets (batch axes {rm.batch_shape}); pick one")
        if rm.has_delay and pade is None:
            raise NetworkError(
                "the network has pure delays, which python-control systems cannot hold exactly; "
                "pass pade=N to approximate them"
            )
        if pade is not None and (not isinstance(pade, (int, np.integer)) or pade < 1):
            raise NetworkError("pade must be a positive integer (the approximant's order)")
        num: list[list[np.ndarray]] = []
        den: list[list[np.ndarray]] = []
        for i in range(rm.n):
            num.append([])
            den.append([])
            for j in range(rm.n):
                a = polymatrix.strip_leading_zeros(rm.num[i, j])
                b = polymatrix.strip_leading_zeros(rm.den[i, j])
                a = a if a.size else np.zeros(1)
                if rm.delay[i, j] > 0 and pade is not None:
                    pn, pd = control.pade(float(rm.delay[i, j]), int(pade))
                    a, b = np.polymul(a, pn), np.polymul(b, pd)
                num[i].append(a)
                den[i].append(b)
        return control.tf(num, den, inputs=labels, outputs=labels)

    def _labels(self) -> list[str] | None:
        if self.names is None:
            return None
        return [
            name if m == 1 else f"{name}[{k}]"
            for name, m in zip(self.names, self.ports, strict=True)
            for k in range(m)
        ]

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Total number of DOFs (matrix size)."""
        return int(sum(self.ports))

    @property
    def n_ports(self) -> int:
        return len(self.ports)

    @property
    def is_sampled(self) -> bool:
        return self.omega is not None

    @property
    def has_delay(self) -> bool:
        return self.rational is not None and self.rational.has_delay

    def effort_dofs(self) -> np.ndarray:
        """DOF indices of the effort-driven ports (hybrid form)."""
        return imm.dof_indices(self.ports, self.effort_ports)

    def __call__(self, s: np.ndarray | complex) -> np.ndarray:
        """Evaluate at complex frequencies ``s`` (shape ``(F,)``) -> ``batch + (F, n, n)``."""
        return self.evaluator(np.atleast_1d(np.asarray(s, dtype=complex)))

    def freqresp(self, omega: np.ndarray | float) -> np.ndarray:
        """Evaluate at ``s = j omega`` (rad/s)."""
        return self(1j * np.atleast_1d(np.asarray(omega, dtype=float)))

    def poles(self) -> np.ndarray | None:
        """Poles of the entries of this form when known, else ``None``."""
        if self.rational is not None:
            return self.rational.poles()
        if self.statespace is not None:
            return self.statespace.poles()
        return None

    def pole_condition(self, omega: np.ndarray | float) -> np.ndarray:
        """Condition number of the values at ``s = j omega`` next to the known poles of this form.

        ``kappa(omega) = max(1, max_p |p| / |j omega - p|)`` over the entries' poles (1 where none
        are known): evaluating a rational function at relative distance ``delta`` from a simple pole
        amplifies the rounding of its realization by ``1 / delta``, so values next to a lightly
        damped or lossless pole carry a relative rounding of about ``eps * kappa`` rather than
        ``eps``. Shape of ``omega``.
        """
        return pole_condition(self._known_poles, np.atleast_1d(np.asarray(omega, dtype=float)))

    @cached_property
    def _known_poles(self) -> np.ndarray:
        """:meth:`poles`, computed once; non-zero ones only (empty when unknown)."""
        p = self.poles()
        return np.zeros(0, complex) if p is None else p[p != 0]

    def characteristic_frequencies(self) -> np.ndarray:
        """Magnitudes (rad/s) of known poles and zeros, for frequency-grid design."""
        return self._characteristic_frequencies.copy()

    @cached_property
    def _characteristic_frequencies(self) -> np.ndarray:
        """:meth:`characteristic_frequencies`, computed once (the network is immutable; every scenario
        variant of a batch shares its teleoperator)."""
        pts: list[np.ndarray] = []
        if self.rational is not None:
            pts += [self.rational.poles(), self.rational.zeros()]
            if self.rational.has_delay:
                pts.append(np.pi / self.rational.delay[self.rational.delay > 0].ravel())
        elif self.statespace is not None:
            pts.append(self.statespace.poles())
        if not pts:
            return np.zeros(0) if self.hints is None else self.hints
        p = np.concatenate(pts)
        w = pole_frequencies(p) if p.size else np.zeros(0)
        return np.unique(w[np.isfinite(w) & (w > 0)])

    # ------------------------------------------------------------------ conversions
    def to(self, form: str, effort_ports: Sequence[int] = (), reference: float = 1.0) -> NPort:
        """The same network in another immittance form (evaluated by conversion).

        A rational network stays rational (its poles known) when it has no delays and no batch axes:
        the entries are converted exactly (see :func:`_convert_rational`), checked against the
        converted values, and then evaluated themselves (no rounding of the conversion where, e.g.,
        ``I - S`` is nearly singular). Otherwise the view evaluates the source and converts.

        Parameters
        ----------
        form
            Target form.
        effort_ports
            For a hybrid target: ports whose effort is the input.
        reference
            For a scattering target: the reference impedance.
        """
        if form not in FORMS:
            raise NetworkError(f"unknown form {form!r}")
        same = (
            form == self.form
            and tuple(effort_ports) == self.effort_ports
            and (form != "scattering" or reference == self.reference)
        )
        if same:
            return self
        src = self

        def to_z(m: np.ndarray) -> np.ndarray:
            if src.form == "impedance":
                return m
            if src.form == "admittance":
                return imm.y2z(m)
            if src.form == "hybrid":
                return imm.h2z(m, src.effort_dofs())
            return imm.s2z(m, src.reference)

        tgt_effort = imm.dof_indices(self.ports, effort_ports)

        def from_z(z: np.ndarray) -> np.ndarray:
            if form == "impedance":
                return z
            if form == "admittance":
                return imm.z2y(z)
            if form == "hybrid":
                return imm.z2h(z, tgt_effort)
            return imm.z2s(z, reference)

        def ev(s: np.ndarray) -> np.ndarray:
            return from_z(to_z(src(s)))

        rational = _convert_rational(self, form, tgt_effort, reference)
        if rational is not None:  # the exact conversion must agree with the evaluated one
            probe = (0.37 + 1.0j) * np.logspace(-2.0, 3.0, 6)
            want, got = ev(probe), rational(probe)
            scale = np.maximum(np.linalg.norm(want, axis=(-2, -1)), 1e-300)
            if not np.all(np.linalg.norm(got - want, axis=(-2, -1)) <= 1e-7 * scale):
                rational = None
        return NPort(
            form=form,
            ports=self.ports,
            evaluator=ev if rational is None else rational,
            effort_ports=tuple(effort_ports) if form == "hybrid" else (),
            reference=reference,
            rational=rational,
            omega=self.omega,
            names=self.names,
            batch_shape=self.batch_shape,
            hints=self.characteristic_frequencies(),
        )


def block_diagonal(nets: Sequence[NPort], names: Sequence[str] | None = None) -> NPort:
    """The block-diagonal impedance of independent networks (same form, no batch axes).

    Rational networks give a rational result (off-diagonal entries exactly zero); otherwise the
    result is evaluated by stacking, with the characteristic frequencies kept as hints.
    """
    if not nets:
        raise NetworkError("block_diagonal needs at least one network")
    form = nets[0].form
    if any(n.form != form or n.batch_shape for n in nets) or form not in ("impedance", "admittance"):
        raise NetworkError("block_diagonal needs impedance (or admittance) networks without batch axes")
    ports = tuple(m for n in nets for m in n.ports)
    size = sum(n.n for n in nets)
    offsets = np.concatenate([[0], np.cumsum([n.n for n in nets])]).astype(int)
    nm = tuple(names) if names is not None else None
    if all(n.rational is not None for n in nets):
        k = max(n.rational.num.shape[-1] for n in nets)  # type: ignore[union-attr]
        num = np.zeros((size, size, k))
        den = np.zeros((size, size, k))
        den[..., -1] = 1.0
        delay = np.zeros((size, size))
        for n, o in zip(nets, offsets[:-1], strict=True):
            r = n.rational
            assert r is not None
            kk = r.num.shape[-1]
            sl = slice(o, o + n.n)
            num[sl, sl, :] = 0.0
            den[sl, sl, :] = 0.0
            num[sl, sl, k - kk :] = r.num
            den[sl, sl, k - kk :] = r.den
            delay[sl, sl] = r.delay
        return NPort.from_rational(RationalMatrix(num, den, delay), form, ports, names=nm)

    def ev(s: np.ndarray) -> np.ndarray:
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        out = np.zeros((s.size, size, size), complex)
        for n, o in zip(nets, offsets[:-1], strict=True):
            out[:, o : o + n.n, o : o + n.n] = n(s)
        return out

    hints = np.unique(np.concatenate([n.characteristic_frequencies() for n in nets]))
    return NPort(form=form, ports=ports, evaluator=ev, names=nm, hints=hints)


# ---------------------------------------------------------------------- rational conversions
_Fraction = tuple[np.ndarray, np.ndarray]  # one entry: ascending numerator and denominator


def _snap_origin(c: np.ndarray) -> np.ndarray:
    """Ascending coefficients with a root below 1e-9 rad/s moved onto ``s = 0`` (``|c_0| <= 1e-9 |c_1|``):
    the rounding of an exact integrator, which would otherwise stop its exact cancellation."""
    if c.size > 1 and c[0] != 0 and abs(c[0]) <= 1e-9 * abs(c[1]):
        c = c.copy()
        c[0] = 0.0
    return c


def _reduced(num: np.ndarray, den: np.ndarray) -> _Fraction:
    """``num / den`` (ascending) without common factors (:func:`analysis.polymatrix.cancel`), scaled
    to a largest denominator coefficient of 1."""
    n, d = polymatrix.cancel(_snap_origin(num)[::-1], _snap_origin(den)[::-1])
    big = np.abs(d).max()  # scaled to a largest denominator coefficient of 1 (no under- or overflow)
    return n[::-1] / big, d[::-1] / big


def _as_matrix(polys: list[list[np.ndarray]]) -> np.ndarray:
    k = max(p.size for row in polys for p in row)
    out = np.zeros((k, len(polys), len(polys[0])))
    for i, row in enumerate(polys):
        for j, p in enumerate(row):
            out[: p.size, i, j] = p
    return out


def _common(entries: list[list[_Fraction]]) -> tuple[np.ndarray, np.ndarray]:
    """``M = P / d``: ``d`` the least common multiple of the entry denominators (common roots found by
    :func:`analysis.polymatrix.cancel`), ``P`` the polynomial matrix ``M d``."""
    d = np.ones(1)
    for row in entries:
        for num, den in row:
            if np.any(num != 0):
                _, rest = _reduced(d, den)  # den / gcd(d, den)
                d = npp.polymul(d, rest)
    polys = [[npp.polymul(num, npp.polydiv(d, den)[0]) for num, den in row] for row in entries]
    return _as_matrix(polys), d


def _adjugate(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    det, adj = polymatrix.det_adj(a)
    return det, _as_matrix(adj)


def _pivot(entries: list[list[_Fraction]], dofs: np.ndarray) -> list[list[_Fraction]] | None:
    """The principal pivot transform of :func:`analysis.immittance.pivot` on ``dofs``, in exact
    polynomial arithmetic: with ``M = P / d`` and ``A = P[dofs, dofs]``, the pivot block is
    ``d adj(A) / det A``, the off-diagonal blocks ``-adj(A) P_pq / det A`` and ``P_qp adj(A) / det A``,
    the rest ``(det(A) P_qq - P_qp adj(A) P_pq) / (d det A)``; ``None`` when ``det A`` vanishes."""
    if not dofs.size:
        return entries
    pm, d = _common(entries)
    n = pm.shape[1]
    q = np.setdiff1d(np.arange(n), dofs)
    det, adj = _adjugate(pm[:, dofs][:, :, dofs])
    if not np.any(det != 0):
        return None
    out: list[list[_Fraction]] = [[(np.zeros(1), np.ones(1))] * n for _ in range(n)]
    pp = polymatrix.scale(d, adj)
    for a, i in enumerate(dofs):
        for b, j in enumerate(dofs):
            out[i][j] = _reduced(pp[:, a, b], det)
    if q.size:
        p_qp, p_pq = pm[:, q][:, :, dofs], pm[:, dofs][:, :, q]
        qp = polymatrix.matmul(p_qp, adj)
        pq = -polymatrix.matmul(adj, p_pq)
        qq = _difference(polymatrix.scale(det, pm[:, q][:, :, q]), polymatrix.matmul(qp, p_pq))
        den_qq = npp.polymul(d, det)
        for a, i in enumerate(q):
            for b, j in enumerate(dofs):
                out[i][j] = _reduced(qp[:, a, b], det)
                out[j][i] = _reduced(pq[:, b, a], det)
            for b, j in enumerate(q):
                out[i][j] = _reduced(qq[:, a, b], den_qq)
    return out


def _difference(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((max(a.shape[0], b.shape[0]),) + a.shape[1:])
    out[: a.shape[0]] += a
    out[: b.shape[0]] -= b
    return out


def _cayley(
    entries: list[list[_Fraction]], reference: float, to_scattering: bool
) -> list[list[_Fraction]] | None:
    """``S = (Z - R)(Z + R)^-1 = (P - R d) adj(P + R d) / det(P + R d)`` of ``Z = P / d``
    (``to_scattering``), or ``Z = R (I + S)(I - S)^-1 = R (d + P) adj(d - P) / det(d - P)`` of
    ``S = P / d``; ``None`` when the determinant vanishes."""
    pm, d = _common(entries)
    n = pm.shape[1]
    k = max(pm.shape[0], d.size)
    eye = np.zeros((k, n, n))
    eye[: d.size] = d[:, None, None] * np.eye(n)
    p = np.zeros((k, n, n))
    p[: pm.shape[0]] = pm
    left, right = (
        (p - reference * eye, p + reference * eye) if to_scattering else (reference * (eye + p), eye - p)
    )
    det, adj = _adjugate(right)
    if not np.any(det != 0):
        return None
    num = polymatrix.matmul(left, adj)
    return [[_reduced(num[:, i, j], det) for j in range(n)] for i in range(n)]


def _convert_rational(
    src: NPort, form: str, tgt_effort: np.ndarray, reference: float
) -> RationalMatrix | None:
    """The rational matrix of ``src`` in ``form``, or ``None`` when ``src`` has none (or delays, or a
    batch of parameter sets) or the conversion does not exist.

    Through the impedance, in exact polynomial arithmetic over a common denominator (adjugates,
    :mod:`analysis.polymatrix`): hybrid and admittance views are principal pivot transforms on their
    effort DOFs (on all of them, :func:`_pivot`), scattering a Cayley transform (:func:`_cayley`);
    every entry's common factors are cancelled after each step.
    """
    rm = src.rational
    if rm is None or rm.has_delay or rm.batch_shape:
        return None
    n = rm.n
    every = np.arange(n)
    m: list[list[_Fraction]] | None = [
        [_reduced(polymatrix.trim(rm.num[i, j])[::-1], polymatrix.trim(rm.den[i, j])[::-1]) for j in every]
        for i in every
    ]
    if src.form == "admittance":
        m = _pivot(m, every)
    elif src.form == "hybrid":
        m = _pivot(m, src.effort_dofs())
    elif src.form == "scattering":
        m = _cayley(m, src.reference, to_scattering=False)
    if m is not None and form == "admittance":
        m = _pivot(m, every)
    elif m is not None and form == "hybrid":
        m = _pivot(m, tgt_effort)
    elif m is not None and form == "scattering":
        m = _cayley(m, reference, to_scattering=True)
    if m is None:
        return None
    return RationalMatrix.from_entries([[(num[::-1], den[::-1]) for num, den in row] for row in m])
