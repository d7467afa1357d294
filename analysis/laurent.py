"""Poles, residues and Laurent expansions of rational matrices, with pole-zero cancellation.

Every entry ``n(s)/d(s)`` of a :class:`~analysis.network.RationalMatrix` is analysed from its
exact coefficients:

* the roots of ``n`` and ``d`` (:func:`analysis.polymatrix.roots`: balanced companion
  eigenvalues, isolated roots polished by Newton steps, split multiple roots at their mean) are
  grouped into clusters: two roots belong to one cluster when they are closer than
  :data:`RTOL_ROOT` times their magnitude (a multiple root computed in floating point splits by
  about ``eps ** (1/m)``), or when both are smaller than :data:`ZERO_RTOL` times the entry's
  frequency scale (the upper quartile, in log scale, of the magnitudes of its non-zero roots): a
  multiple root at ``s = 0`` split by rounding;
* the order of an entry at a cluster is ``m_d - m_n`` (roots of ``d`` minus roots of ``n`` in the
  cluster): a pole cancelled by the numerator is not a pole, a partly cancelled multiple pole has
  the reduced order;
* a cluster whose centre has ``|Re p| <= AXIS_RTOL |p|`` is an imaginary-axis pole and is snapped
  onto the axis (a cluster at the origin is snapped to ``s = 0``);
* the leading Laurent coefficient at a pole of order ``m_d - m_n`` is
  ``(n^(m_n)(p) / m_n!) / (d^(m_d)(p) / m_d!)`` (l'Hopital), which for a simple pole of an
  unreduced entry is the familiar ``n(p) / d'(p)``;
* the polynomial part (behaviour at ``s = infinity``) is the quotient of ``numpy.polydiv``.

:class:`ReducedMatrix` holds this analysis for one matrix and evaluates the reduced
zero-pole-gain form ``g prod(s - z) / prod(s - p)``, which stays accurate next to poles (where
evaluating coefficient polynomials loses digits) and is what the criteria sweep.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from math import factorial

import numpy as np

from analysis import polymatrix
from analysis.errors import TeleopError
from analysis.network import RationalMatrix

__all__ = [
    "RTOL_ROOT",
    "ZERO_RTOL",
    "AXIS_RTOL",
    "LaurentError",
    "ReducedMatrix",
    "reduce",
    "from_statespace",
    "imaginary_axis_poles",
    "pole_orders",
    "residue_matrix",
    "residue_at_infinity",
    "laurent_at_zero",
    "exact_values",
]

RTOL_ROOT = polymatrix.MULTIPLE_RTOL
"""Relative distance below which roots are one (multiple) root."""

ZERO_RTOL = 1e-7
"""Roots smaller than this times the entry's frequency scale are zero."""

AXIS_RTOL = 1e-9
"""A pole with ``|Re p| <= AXIS_RTOL * |p|`` lies on the imaginary axis."""

_FAR = 1e12  # rad/s: a leading coefficient whose new root lies beyond this is rounding noise


class LaurentError(TeleopError, ValueError):
    """The requested expansion does not exist (multiple pole, delay, batch of parameter sets)."""


def _trim(c: np.ndarray) -> np.ndarray:
    """Drop leading coefficients that are zero or rounding noise (highest power first).

    A non-zero leading coefficient ``c_0`` is noise when the root it creates is beyond
    ``1e12`` rad/s, i.e. when the root bound ``max_j |c_j / c_0|^(1/j)`` exceeds it: a relative
    threshold on the coefficient alone would ignore the powers of ``s`` it multiplies.
    """
    c = np.trim_zeros(np.asarray(c, dtype=float), "f")
    while c.size > 1:
        ratio = np.abs(c[1:] / c[0])
        with np.errstate(divide="ignore", over="ignore"):
            bound = np.max(ratio ** (1.0 / np.arange(1, c.size)))
        if bound <= _FAR:
            break
        c = np.trim_zeros(c[1:], "f")
    return c if c.size else np.zeros(1)


def _roots_cached(c: np.ndarray, cache: dict[bytes, np.ndarray]) -> np.ndarray:
    """:func:`analysis.polymatrix.roots`, computed once per distinct coefficient vector (entries
    share denominators)."""
    key = c.tobytes()
    if key not in cache:
        cache[key] = polymatrix.roots(c)
    return cache[key]


@dataclass(frozen=True)
class _Cluster:
    """Roots of numerator and denominator of one entry that coincide numerically."""

    center: complex
    m_num: int
    m_den: int

    @property
    def order(self) -> int:
        return self.m_den - self.m_num


def _close(a: complex, b: complex, zero_atol: float) -> bool:
    if abs(a) <= zero_atol and abs(b) <= zero_atol:
        return True
    return abs(a - b) <= RTOL_ROOT * max(abs(a), abs(b))


def _snap(c: complex, zero_atol: float) -> complex:
    """Snap a cluster centre to 0, to the imaginary axis or to the real axis."""
    if abs(c) <= zero_atol:
        return 0j
    re, im = c.real, c.imag
    if abs(re) <= AXIS_RTOL * abs(c):
        re = 0.0
    if abs(im) <= AXIS_RTOL * abs(c):
        im = 0.0
    return complex(re, im)


def _clusters(zn: np.ndarray, zd: np.ndarray, zero_atol: float) -> list[_Cluster]:
    """Single-linkage clusters of the numerator roots ``zn`` and denominator roots ``zd``."""
    roots = np.concatenate([zn, zd]).astype(complex)
    is_den = np.concatenate([np.zeros(zn.size, bool), np.ones(zd.size, bool)])
    k = roots.size
    parent = list(range(k))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i in range(k):
        for j in range(i + 1, k):
            if _close(roots[i], roots[j], zero_atol):
                parent[find(i)] = find(j)
    groups: dict[int, list[int]] = {}
    for i in range(k):
        groups.setdefault(find(i), []).append(i)
    out = []
    for members in groups.values():
        idx = np.array(members)
        den = idx[is_den[idx]]
        center = roots[den].mean() if den.size else roots[idx].mean()
        out.append(_Cluster(_snap(complex(center), zero_atol), int((~is_den[idx]).sum()), int(den.size)))
    return out


@dataclass(frozen=True)
class _Entry:
    """One entry ``n/d``: trimmed coefficients, root clusters and reduced zero-pole-gain form."""

    num: np.ndarray
    den: np.ndarray
    clusters: tuple[_Cluster, ...]
    zero_atol: float
    gain: float
    zeros: np.ndarray
    poles: np.ndarray

    @property
    def is_zero(self) -> bool:
        return not np.any(self.num != 0)

    @staticmethod
    def build(num: np.ndarray, den: np.ndarray, cache: dict[bytes, np.ndarray]) -> _Entry:
        n, d = _trim(num), _trim(den)
        if not np.any(n != 0):
            return _Entry(n, d, (), 0.0, 0.0, np.zeros(0, complex), np.zeros(0, complex))
        zn = _roots_cached(n, cache)
        zd = _roots_cached(d, cache)
        mags = np.abs(np.concatenate([zn, zd]))
        mags = mags[mags > 0]
        # upper quartile of the log-magnitudes: robust to a few noise roots near 0 and to one far root
        scale = float(np.exp(np.percentile(np.log(mags), 75))) if mags.size else 1.0
        zero_atol = ZERO_RTOL * scale
        cl = tuple(_clusters(zn, zd, zero_atol))
        zeros = [c.center for c in cl for _ in range(max(-c.order, 0))]
        poles = [c.center for c in cl for _ in range(max(c.order, 0))]
        return _Entry(
            n, d, cl, zero_atol, float(n[0] / d[0]), np.array(zeros, complex), np.array(poles, complex)
        )

    def cluster_at(self, p: complex) -> _Cluster | None:
        for c in self.clusters:
            if _close(c.center, p, self.zero_atol):
                return c
        return None

    def order_at(self, p: complex) -> float:
        """Pole order at ``p`` (negative: zero of that order; ``-inf``: identically zero)."""
        if self.is_zero:
            return -np.inf
        c = self.cluster_at(p)
        return 0.0 if c is None else float(c.order)

    def leading_at(self, p: complex) -> tuple[float, complex]:
        """``(order, c)`` with ``f(s) ~ c (s - p)^(-order)`` near ``p``."""
        if self.is_zero:
            return -np.inf, 0j
        c = self.cluster_at(p)
        m_n, m_d = (0, 0) if c is None else (c.m_num, c.m_den)
        x = p if c is None else c.center
        top = np.polyval(np.polyder(self.num, m_n), x) / factorial(m_n) if m_n else np.polyval(self.num, x)
        bot = np.polyval(np.polyder(self.den, m_d), x) / factorial(m_d) if m_d else np.polyval(self.den, x)
        return float(m_d - m_n), complex(top / bot)

    @property
    def relative_degree(self) -> float:
        return -np.inf if self.is_zero else float(self.num.size - self.den.size)


def _pad(rows: list[np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Stack ragged root lists into ``(n, n, K)`` with a validity mask."""
    k = max([r.size for r in rows] + [1])
    vals = np.zeros((n * n, k), complex)
    mask = np.zeros((n * n, k), bool)
    for i, r in enumerate(rows):
        vals[i, : r.size] = r
        mask[i, : r.size] = True
    return vals.reshape(n, n, k), mask.reshape(n, n, k)


class ReducedMatrix:
    """Pole-zero analysis of a rational matrix (one parameter set, delays allowed).

    Parameters
    ----------
    rm
        The matrix. Delays ``exp(-s T_ij)`` are kept as factors; they have no poles, but
        :meth:`polynomial_part` and :meth:`laurent_at_zero` refuse them.

    Raises
    ------
    LaurentError
        If ``rm`` carries a batch of parameter sets.
    """

    def __init__(self, rm: RationalMatrix) -> None:
        if rm.batch_shape:
            raise LaurentError("pole analysis takes one parameter set; index the batch first")
        self.rational = rm
        self.n = rm.n
        self.delay = np.asarray(rm.delay, dtype=float)
        cache: dict[bytes, np.ndarray] = {}
        self.entries = [
            [_Entry.build(rm.num[i, j], rm.den[i, j], cache) for j in range(self.n)] for i in range(self.n)
        ]
        flat = [e for row in self.entries for e in row]
        self._gain = np.array([e.gain for e in flat]).reshape(self.n, self.n)
        self._z, self._zm = _pad([e.zeros for e in flat], self.n)
        self._p, self._pm = _pad([e.poles for e in flat], self.n)

    # ------------------------------------------------------------------ evaluation
    def __call__(self, s: np.ndarray) -> np.ndarray:
        """Evaluate the reduced zero-pole-gain form at complex ``s`` (shape ``(F,)``) -> ``(F, n, n)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))[:, None, None, None]
        with np.errstate(over="ignore", invalid="ignore", under="ignore"):
            num = np.where(self._zm, s - self._z, 1.0).prod(axis=-1)
            den = np.where(self._pm, s - self._p, 1.0).prod(axis=-1)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            out = self._gain * num / den
        # High-degree entries (a sampled delay line: one pole per sample) overflow or underflow the
        # direct products far from the roots; evaluate those frequencies in the log domain.
        ok = np.isfinite(num) & np.isfinite(den) & (num != 0) & (den != 0) & np.isfinite(out)
        bad = ~ok.reshape(num.shape[0], -1)
        redo = np.flatnonzero(bad.any(axis=-1))
        if redo.size:
            out[redo] = self._log_domain(s[redo])
        if np.any(self.delay != 0):
            out = out * np.exp(-s[..., 0] * self.delay)
        return out

    def _log_domain(self, s: np.ndarray) -> np.ndarray:
        """The zero-pole-gain form at ``s`` (shape ``(F, 1, 1, 1)``) as ``gain exp(sum log)``: no
        overflow of the products however many roots an entry has."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            num = np.where(self._zm, np.log(s - self._z), 0.0).sum(axis=-1)
            den = np.where(self._pm, np.log(s - self._p), 0.0).sum(axis=-1)
            diff = num - den + np.log(np.abs(self._gain))
            mag = np.exp(diff.real)
            # a zero or pole exactly at s: 0 or inf (as the direct form), not a NaN phase
            phase = np.where(np.isfinite(diff.imag), np.exp(1j * np.nan_to_num(diff.imag)), 1.0)
            return np.where(self._gain != 0, np.sign(self._gain) * mag * phase, 0.0)

    # ------------------------------------------------------------------ poles
    def poles(self) -> tuple[np.ndarray, np.ndarray]:
        """Distinct reduced poles of the entries and the largest order of each.

        Returns
        -------
        (poles, orders)
            Complex poles (clusters of entries merged) and integer orders.
        """
        found: list[list[complex | int]] = []
        for row in self.entries:
            for e in row:
                for c in e.clusters:
                    if c.order <= 0:
                        continue
                    for f in found:
                        if _close(complex(f[0]), c.center, e.zero_atol):
                            f[1] = max(int(f[1]), c.order)
                            break
                    else:
                        found.append([c.center, c.order])
        if not found:
            return np.zeros(0, complex), np.zeros(0, int)
        return np.array([f[0] for f in found], complex), np.array([f[1] for f in found], int)

    def zeros(self) -> np.ndarray:
        """Reduced zeros of all entries (with repetitions)."""
        return np.concatenate([e.zeros for row in self.entries for e in row] + [np.zeros(0, complex)])

    def imaginary_axis_poles(self) -> np.ndarray:
        """Reduced poles on the imaginary axis (snapped onto it), sorted by imaginary part."""
        p, _ = self.poles()
        p = p[p.real == 0.0]
        return p[np.argsort(p.imag)]

    def rhp_poles(self) -> np.ndarray:
        """Reduced poles in the open right half-plane."""
        p, _ = self.poles()
        return p[p.real > 0.0]

    def orders(self, p: complex) -> np.ndarray:
        """Pole order of every entry at ``p``: ``(n, n)``, negative for zeros, ``-inf`` for zero entries."""
        return np.array([[e.order_at(p) for e in row] for row in self.entries])

    def leading(self, p: complex) -> tuple[np.ndarray, np.ndarray]:
        """Orders and leading Laurent coefficients of every entry at ``p`` (``(n, n)`` each).

        Entry ``(i, j)`` behaves as ``c_ij (s - p)^(-o_ij)`` near ``p``; the delay factor
        ``exp(-p T_ij)`` is included in ``c_ij``.
        """
        pairs = [[e.leading_at(p) for e in row] for row in self.entries]
        o = np.array([[x[0] for x in row] for row in pairs])
        c = np.array([[x[1] for x in row] for row in pairs], complex)
        return o, c * np.exp(-p * self.delay)

    def residue_matrix(self, p: complex) -> np.ndarray:
        """Residue matrix ``lim (s - p) M(s)`` at a pole that is at most simple in every entry.

        Raises
        ------
        LaurentError
            If some entry has a pole of order two or more at ``p``.
        """
        o, c = self.leading(p)
        bad = np.argwhere(o >= 2)
        if bad.size:
            i, j = bad[0]
            raise LaurentError(f"entry [{i}][{j}] has a pole of order {int(o[i, j])} at s = {p:.6g}")
        return np.where(o == 1, c, 0j)

    # ------------------------------------------------------------------ s = infinity and s = 0
    def _no_delay(self, what: str) -> None:
        if np.any(self.delay != 0):
            raise LaurentError(f"{what} is not defined for entries with a delay")

    def relative_degree(self) -> np.ndarray:
        """``deg n - deg d`` of every reduced entry (``-inf`` for zero entries): the order at infinity."""
        return np.array([[e.relative_degree for e in row] for row in self.entries])

    def leading_at_infinity(self) -> tuple[np.ndarray, np.ndarray]:
        """Orders (relative degrees) and leading coefficients at ``s = infinity``."""
        c = np.array([[e.num[0] / e.den[0] if not e.is_zero else 0.0 for e in row] for row in self.entries])
        return self.relative_degree(), c

    def polynomial_part(self) -> np.ndarray:
        """Polynomial part, ascending: ``P[k]`` (``(n, n)``) multiplies ``s^k``; shape ``(K, n, n)``."""
        self._no_delay("the polynomial part")
        quo = [[np.polydiv(e.num, e.den)[0][::-1] for e in row] for row in self.entries]
        k = max(q.size for row in quo for q in row)
        out = np.zeros((k, self.n, self.n))
        for i, row in enumerate(quo):
            for j, q in enumerate(row):
                if not self.entries[i][j].is_zero:
                    out[: q.size, i, j] = q
        return out

    def laurent_at_zero(self, order: int = 0) -> tuple[int, np.ndarray]:
        """Laurent coefficients at ``s = 0`` up to ``s^order``.

        Returns
        -------
        (lowest, coeffs)
            ``coeffs[k]`` (``(n, n)``) multiplies ``s^(lowest + k)``, ``k = 0 .. order - lowest``;
            ``lowest = min(0, -largest pole order at 0)``.
        """
        self._no_delay("a Laurent series at s = 0")
        info = []
        for row in self.entries:
            for e in row:
                c = e.cluster_at(0j)
                m_n, m_d = (0, 0) if c is None else (c.m_num, c.m_den)
                info.append((e, m_n, m_d))
        lowest = min([0] + [m_n - m_d for e, m_n, m_d in info if not e.is_zero])
        count = order - lowest + 1
        if count <= 0:
            return lowest, np.zeros((0, self.n, self.n))
        out = np.zeros((count, self.n, self.n))
        for idx, (e, m_n, m_d) in enumerate(info):
            if e.is_zero:
                continue
            shift = m_n - m_d - lowest
            need = count - shift
            if need <= 0:
                continue
            a = _series(e.num[::-1][m_n:], e.den[::-1][m_d:], need)
            i, j = divmod(idx, self.n)
            out[shift:, i, j] = a
        return lowest, out


def _series(num_asc: np.ndarray, den_asc: np.ndarray, k: int) -> np.ndarray:
    """First ``k`` power-series coefficients of ``num/den`` (ascending coefficients, ``den[0] != 0``)."""
    nn = np.zeros(k)
    nn[: min(k, num_asc.size)] = num_asc[:k]
    dd = np.zeros(k)
    dd[: min(k, den_asc.size)] = den_asc[:k]
    a = np.zeros(k)
    for m in range(k):
        # den * a = num, coefficient of s^m: sum_i dd[i] a[m - i] = nn[m]
        a[m] = (nn[m] - dd[1 : m + 1] @ a[:m][::-1]) / dd[0]
    return a


def reduce(rm: RationalMatrix) -> ReducedMatrix:
    """The pole-zero analysis of ``rm`` (see :class:`ReducedMatrix`)."""
    return ReducedMatrix(rm)


def _reduced(rm: RationalMatrix | ReducedMatrix) -> ReducedMatrix:
    return rm if isinstance(rm, ReducedMatrix) else ReducedMatrix(rm)


def from_statespace(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> RationalMatrix:
    """``C (sI - A)^-1 B + D`` as rational entries (common denominator ``det(sI - A)``).

    Entry ``(i, j)``: ``det(sI - A + b_j c_i) + (d_ij - 1) det(sI - A)`` over ``det(sI - A)`` (the
    formula of ``scipy.signal.ss2tf``, written here so that the analysis does not import
    ``scipy.signal``).
    """
    a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (a, b, c, d))
    n = d.shape[0]
    if a.size == 0:
        return RationalMatrix.from_entries([[float(d[i, j]) for j in range(n)] for i in range(n)])
    den = np.poly(a)
    rows = [
        [(np.poly(a - np.outer(b[:, j], c[i])) + (d[i, j] - 1.0) * den, den) for j in range(n)]
        for i in range(n)
    ]
    return RationalMatrix.from_entries(rows)


def imaginary_axis_poles(rm: RationalMatrix | ReducedMatrix, tol: float = AXIS_RTOL) -> np.ndarray:
    """Poles of the (reduced) entries with ``|Re p| <= tol |p|``, merged, on the axis, sorted by ``Im p``.

    Parameters
    ----------
    rm
        The matrix (no batch).
    tol
        Relative tolerance on the real part.
    """
    red = _reduced(rm)
    p, _ = red.poles()
    mags = np.abs(p)
    on = (np.abs(p.real) <= tol * mags) | (mags == 0)
    q = 1j * p[on].imag
    return q[np.argsort(q.imag)]


def pole_orders(rm: RationalMatrix | ReducedMatrix, pole: complex) -> np.ndarray:
    """Pole order at ``pole`` of every entry (``(n, n)``; 0 where regular, ``-inf`` for zero entries)."""
    return _reduced(rm).orders(complex(pole))


def residue_matrix(rm: RationalMatrix | ReducedMatrix, pole: complex) -> np.ndarray:
    """The ``n x n`` residue matrix at ``pole``.

    Raises
    ------
    LaurentError
        If the pole is not simple in some entry.
    """
    return _reduced(rm).residue_matrix(complex(pole))


def residue_at_infinity(rm: RationalMatrix | ReducedMatrix) -> tuple[np.ndarray, bool]:
    """The coefficient ``K`` of ``s`` in the polynomial part and whether higher powers of ``s`` exist.

    Returns
    -------
    (K, higher)
        ``K`` is ``(n, n)`` real; ``higher`` is True when some entry grows like ``s^2`` or faster.
    """
    red = _reduced(rm)
    poly = red.polynomial_part()
    k = poly[1] if poly.shape[0] > 1 else np.zeros((red.n, red.n))
    return k, bool(poly.shape[0] > 2 and np.any(poly[2:] != 0))


def laurent_at_zero(rm: RationalMatrix | ReducedMatrix, order: int = 0) -> tuple[int, np.ndarray]:
    """Laurent coefficients at ``s = 0`` up to ``s^order`` (see :meth:`ReducedMatrix.laurent_at_zero`)."""
    return _reduced(rm).laurent_at_zero(order)


def _scaled_ints(values: Sequence[float]) -> tuple[list[int], int]:
    """Integers ``C_i`` and one ``b`` with ``values[i] == C_i / 2**b`` exactly (floats are dyadic)."""
    ratios = [float(v).as_integer_ratio() for v in values]
    b = max(q.bit_length() - 1 for _, q in ratios)
    return [p << (b - (q.bit_length() - 1)) for p, q in ratios], b


def _horner_exact(coef: np.ndarray, zr: int, zi: int, a: int) -> tuple[int, int, int]:
    """``P(z) * 2**e`` as a Gaussian integer ``(re, im, e)``, exactly, for ``z = (zr + j zi) / 2**a``.

    ``P(z) = sum_i c_i z^(d-i)`` (highest power first); with ``c_i = C_i / 2**b`` the scaled
    polynomial ``sum_i C_i 2**(a i) Z^(d-i)`` of ``Z = zr + j zi`` is evaluated by Horner's rule in
    integers, so ``e = b + a d``.
    """
    ints, b = _scaled_ints(coef)
    re, im = 0, 0
    for i, c in enumerate(ints):
        re, im = re * zr - im * zi + (c << (a * i)), re * zi + im * zr
    return re, im, b + a * (len(ints) - 1)


def _ratio(num: int, den: int, shift: int) -> float:
    """``num / den * 2**shift``, correctly rounded (Python's integer true division is)."""
    return (num << shift) / den if shift >= 0 else num / (den << -shift)


def exact_values(rm: RationalMatrix, s: np.ndarray) -> np.ndarray:
    """``rm(s)`` with the polynomials evaluated in exact rational arithmetic, then rounded once.

    Where the coefficients span many decades, floating-point Horner loses digits to cancellation
    (a lossless mesh with masses from 1e-3 to 1e3 kg and stiffnesses to 1e6 N/m: 1e-7 relative
    error next to its top resonance); this evaluates the rational matrix the coefficients define
    exactly at the given (floating-point) points. For a handful of points only (residues by
    contour integration); delays are applied in floating point.
    """
    if rm.batch_shape:
        raise LaurentError("exact evaluation takes one parameter set")
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    out = np.empty((s.size, rm.n, rm.n), dtype=complex)
    for k, sk in enumerate(s):
        (zr, zi), a = _scaled_ints([sk.real, sk.imag])
        for i in range(rm.n):
            for j in range(rm.n):
                nr, ni, en = _horner_exact(rm.num[i, j], zr, zi, a)
                dr, di, ed = _horner_exact(rm.den[i, j], zr, zi, a)
                mag = dr * dr + di * di
                if mag == 0:
                    out[k, i, j] = complex(np.inf, np.inf) if (nr or ni) else complex(np.nan, np.nan)
                    continue
                shift = ed - en  # n / d = (N / D) * 2**(ed - en)
                out[k, i, j] = complex(
                    _ratio(nr * dr + ni * di, mag, shift), _ratio(ni * dr - nr * di, mag, shift)
                )
    if rm.has_delay:
        out = out * np.exp(-s[:, None, None] * rm.delay)
    return out
