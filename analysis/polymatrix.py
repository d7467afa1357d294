"""Polynomial matrices: products, determinants and adjugates, common-factor cancellation, the roots
of scalar polynomials, and the controller-form realization of ``c(s) P(s)^-1 b``.

A polynomial matrix is an array of ascending coefficients ``(K, n, m)``: ``P(s) = sum_k P[k] s^k``
(the layout of :mod:`numpy.polynomial.polynomial`), and so are the scalar entries of determinants and
adjugates. :func:`trim` and :func:`cancel` take one ratio's coefficients highest power first (the
layout of :class:`analysis.network.RationalMatrix` and :func:`numpy.roots`).
Determinants and adjugates are exact polynomial arithmetic (Laplace expansion along the first row,
sub-determinants shared), so structural zeros of the entries stay exact.

:func:`roots` is the one root finder of the analysis (entry poles and zeros, Laurent expansions,
cancellation): ``numpy.roots`` alone takes the eigenvalues of the companion matrix of the
coefficients as given, whose backward error is relative to the largest coefficient ratio, so the
roots of a high-degree polynomial with a wide coefficient range are far off (``s^100 - 2^100``:
radii from 1.56 to 5.14 instead of 2). :func:`roots` balances the variable first.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.polynomial import polynomial as npp

__all__ = ["MULTIPLE_RTOL", "matmul", "scale", "det_adj", "trim", "cancel", "roots", "controller_form"]

MULTIPLE_RTOL = 1e-6
"""Relative distance below which computed roots are one multiple root (a double root computed in
floating point splits by about ``sqrt(eps)`` relative, ``1.5e-8``)."""


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of polynomial matrices ``a (Ka, n, k)`` and ``b (Kb, k, m)`` -> ``(Ka + Kb - 1, n, m)``."""
    out = np.zeros((a.shape[0] + b.shape[0] - 1,) + (a.shape[1], b.shape[2]))
    for i in range(a.shape[0]):
        out[i : i + b.shape[0]] += np.einsum("ij,kjl->kil", a[i], b)
    return out


def scale(p: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The polynomial matrix ``a (K, n, m)`` times the scalar polynomial ``p`` (ascending)."""
    out = np.zeros((a.shape[0] + p.size - 1,) + a.shape[1:])
    for i, c in enumerate(p):
        out[i : i + a.shape[0]] += c * a
    return out


def _det(
    e: Sequence[Sequence[np.ndarray]], rows: tuple[int, ...], cols: tuple[int, ...], memo: dict
) -> np.ndarray:
    """Determinant of the entries ``e[rows][cols]`` (ascending scalar polynomials)."""
    key = (rows, cols)
    if key in memo:
        return memo[key]
    if len(rows) == 1:
        out = e[rows[0]][cols[0]]
    elif len(rows) == 2:
        (r0, r1), (c0, c1) = rows, cols
        out = npp.polysub(npp.polymul(e[r0][c0], e[r1][c1]), npp.polymul(e[r0][c1], e[r1][c0]))
    else:
        out = np.zeros(1)
        for j, c in enumerate(cols):
            minor = _det(e, rows[1:], cols[:j] + cols[j + 1 :], memo)
            out = npp.polyadd(out, (-1) ** j * npp.polymul(e[rows[0]][c], minor))
    memo[key] = out
    return out


def _entries(a: np.ndarray) -> list[list[np.ndarray]]:
    return [[a[:, i, j] for j in range(a.shape[2])] for i in range(a.shape[1])]


def det_adj(a: np.ndarray) -> tuple[np.ndarray, list[list[np.ndarray]]]:
    """Determinant and adjugate of a square polynomial matrix ``(K, n, n)``.

    Returns
    -------
    (det, adj)
        ``det`` ascending coefficients; ``adj[i][j]`` those of the ``(i, j)`` entry of the adjugate,
        ``(-1)^(i+j)`` times the minor without row ``j`` and column ``i`` (``P adj(P) = det(P) I``).
    """
    n = a.shape[1]
    e = _entries(a)
    memo: dict = {}
    full = tuple(range(n))
    if n == 1:
        return e[0][0], [[np.ones(1)]]

    def minor(r: int, c: int) -> np.ndarray:
        return _det(e, full[:r] + full[r + 1 :], full[:c] + full[c + 1 :], memo)

    det = np.zeros(1)
    for j in range(n):
        det = npp.polyadd(det, (-1) ** j * npp.polymul(e[0][j], minor(0, j)))
    adj = [[(-1) ** (i + j) * minor(j, i) for j in range(n)] for i in range(n)]
    return det, adj


def cancel(num: np.ndarray, den: np.ndarray, rtol: float = 1e-8) -> tuple[np.ndarray, np.ndarray]:
    """``num / den`` (coefficients highest power first) without their common factors.

    Powers of ``s`` are cancelled exactly. Then, while some root ``p`` of ``den`` is a root of
    ``num`` too (``|num(p)| <= rtol * |num|(|p|)``, the roots of ``den`` merged into clusters first,
    so that a multiple root is found at its centre), both are divided by ``s - p`` (by
    ``s^2 - 2 Re(p) s + |p|^2`` for a complex pair). A zero numerator gives ``0 / 1``.
    """
    num, den = trim(num), trim(den)
    if not np.any(num != 0):
        return np.zeros(1), np.ones(1)
    while num.size > 1 and den.size > 1 and num[-1] == 0 and den[-1] == 0:
        num, den = num[:-1], den[:-1]
    while num.size > 1 and den.size > 1:
        p = _common_root(num, den, rtol)
        if p is None:
            break
        factor = np.array([1.0, -p.real]) if p.imag == 0 else np.array([1.0, -2.0 * p.real, abs(p) ** 2])
        if factor.size > min(num.size, den.size):
            break
        num, den = trim(np.polydiv(num, factor)[0]), trim(np.polydiv(den, factor)[0])
    return num, den


def _common_root(num: np.ndarray, den: np.ndarray, rtol: float) -> complex | None:
    """A root of ``den`` (a cluster's centre) at which ``num`` vanishes to ``rtol``, or ``None``."""
    roots_ = list(roots(den))
    while roots_:
        r = roots_[0]
        near = [z for z in roots_ if abs(z - r) <= 1e-4 * max(1.0, abs(r))]
        roots_ = [z for z in roots_ if abs(z - r) > 1e-4 * max(1.0, abs(r))]
        c = complex(np.mean(near))
        if abs(c.imag) <= 1e-9 * max(1.0, abs(c)):
            c = complex(c.real, 0.0)
        elif c.imag < 0:
            continue
        if abs(np.polyval(num, c)) <= rtol * np.polyval(np.abs(num), abs(c)):
            return c
    return None


def roots(c: np.ndarray, steps: int = 2) -> np.ndarray:
    """Roots of the real polynomial ``c`` (coefficients highest power first), with multiplicities.

    1. Leading zeros are dropped; trailing zeros are roots at ``s = 0``, returned exactly.
    2. The variable is balanced: ``s = sigma t`` with ``sigma = |c_n / c_0|^(1/n)`` (the geometric
       mean of the root magnitudes), so that the scaled monic polynomial has a constant coefficient
       of magnitude one (the power-of-two part of ``sigma`` scales exactly, the rest rounds each
       coefficient by a few ulps: a relative perturbation, which well-conditioned roots tolerate).
       Its roots are the eigenvalues of its companion matrix (``numpy.roots``), whose backward error
       is relative to the coefficients' range, which the scaling has made as small as one factor
       can; a power of two alone would leave up to ``sqrt(2)^n`` between the end coefficients.
    3. Isolated roots are polished by ``steps`` Newton steps on the scaled polynomial (the rounding
       of Horner's rule on ``c`` itself, without overflow), a step kept only where it lowers the
       residual: the eigenvalues' absolute error grows with the degree and is of order ``eps``
       times the largest root, which the steps remove (the small roots of widely spread ones
       regain their relative accuracy).
    4. Computed roots within :data:`MULTIPLE_RTOL` (relative) of another, a multiple root split by
       rounding (by about ``eps^(1/m)`` for multiplicity ``m``), are replaced by the mean of their
       cluster, repeated: the mean is accurate where the pieces are not, and a double root on the
       imaginary axis stays on the axis instead of splitting into a pair on either side of it.

    Parameters
    ----------
    c
        Real coefficients, highest power first.
    steps
        Newton steps for the isolated roots.

    Returns
    -------
    numpy.ndarray
        Complex roots, as many as the degree of ``c`` (none for a constant or zero polynomial).
    """
    c = np.asarray(c, dtype=float)
    nz = np.flatnonzero(c)
    if nz.size == 0 or c.size - nz[0] < 2:
        return np.zeros(0, complex)
    at_zero = np.zeros(c.size - 1 - nz[-1], complex)
    c = c[nz[0] : nz[-1] + 1]
    n = c.size - 1
    if n == 0:
        return at_zero
    if not np.all(np.isfinite(c)):
        return np.roots(c)  # numpy's own error for non-finite coefficients
    m, e = np.frexp(c)
    k = np.arange(n + 1)
    log2_sigma = (np.log2(abs(m[-1] / m[0])) + float(e[-1] - e[0])) / n
    q = int(np.round(log2_sigma))
    rho = 2.0 ** (log2_sigma - q)  # sigma = rho 2**q, rho in [0.7, 1.42]
    t = np.ldexp(m / m[0] * rho ** (-k.astype(float)), e - e[0] - q * k)  # monic, |t_n| = 1, s = sigma t
    r = np.roots(t).astype(complex)
    mags = np.abs(r)
    close = np.abs(r[:, None] - r[None, :]) <= MULTIPLE_RTOL * np.maximum(mags[:, None], mags[None, :])
    alone = close.sum(axis=1) == 1
    if steps and np.any(alone):
        dt = np.polyder(t)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for _ in range(steps):
                f = np.polyval(t, r)
                new = r - f / np.polyval(dt, r)
                better = alone & np.isfinite(new) & (np.abs(np.polyval(t, new)) < np.abs(f))
                r = np.where(better, new, r)
    if not np.all(alone):
        label = np.arange(n)
        while True:  # single-linkage clusters: the smallest index each root is connected to
            nxt = np.where(close, label[None, :], n).min(axis=1)
            if np.array_equal(nxt, label):
                break
            label = nxt
        sums = np.zeros(n, complex)
        np.add.at(sums, label, r)
        r = (sums / np.bincount(label, minlength=n).clip(1))[label]
    r = r * rho
    return np.concatenate([np.ldexp(r.real, q) + 1j * np.ldexp(r.imag, q), at_zero])


def strip_leading_zeros(c: np.ndarray) -> np.ndarray:
    """``numpy.trim_zeros(c, "f")`` for a 1-D array (the same view), without its per-call overhead."""
    nz = np.flatnonzero(c)
    return c[nz[0] :] if nz.size else c[:0]


def trim(c: np.ndarray) -> np.ndarray:
    """Drop leading zeros of coefficients highest power first (and leading coefficients below 1e-100 of
    the largest: no physical meaning); a zero polynomial is ``[0]``."""
    c = np.asarray(c, dtype=float)
    big = np.abs(c).max(initial=0.0)
    if big == 0:
        return np.zeros(1)
    return c[np.argmax(np.abs(c) > 1e-100 * big) :]


def controller_form(
    pt: np.ndarray, c: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State-space ``(A, B, C)`` of ``y = c(s) pt(s)^-1 b u`` for a column-reduced ``pt``.

    ``pt``: ascending ``(K, n, n)``; ``c``: ascending ``(K, n)`` with ``deg c_j`` below the column
    degree ``d_j``; ``b``: ``(n,)``; states ``xi_j, ..., xi_j^(d_j - 1)`` per column.
    """
    n = pt.shape[1]
    nz = np.abs(pt) > 0
    degs = [int(np.max(np.nonzero(nz[:, :, j].any(axis=1))[0])) for j in range(n)]
    offs = np.concatenate([[0], np.cumsum(degs)]).astype(int)
    size = int(offs[-1])
    lower = np.zeros((n, size))
    for j in range(n):
        for k in range(degs[j]):
            lower[:, offs[j] + k] = pt[k, :, j]
    lead = np.stack([pt[degs[j], :, j] for j in range(n)], axis=1)
    top = np.linalg.solve(lead, np.column_stack([-lower, b]))
    a_mat = np.zeros((size, size))
    b_vec = np.zeros((size, 1))
    c_vec = np.zeros((1, size))
    for j in range(n):
        for k in range(degs[j] - 1):
            a_mat[offs[j] + k, offs[j] + k + 1] = 1.0
        a_mat[offs[j + 1] - 1] = top[j, :size]
        b_vec[offs[j + 1] - 1, 0] = top[j, size]
        kk = min(c.shape[0], degs[j])
        c_vec[0, offs[j] : offs[j] + kk] = c[:kk, j]
    return a_mat, b_vec, c_vec
