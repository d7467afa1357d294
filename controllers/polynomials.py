"""Polynomial and rational-function arithmetic on coefficient arrays, batched over leading axes.

Coefficients run highest power first along the last axis (the :class:`analysis.network.RationalMatrix`
convention); leading axes are parameter sets and broadcast. Denominators are kept monic. Common factors
of ``s`` (exact trailing zeros in both numerator and denominator) are cancelled, so an ``s = 0`` pole is
never reported with a spurious multiplicity; other common factors are only merged when two denominators
are equal. State-space blocks are turned into rational functions from a minimal realization of each
entry, so that no entry carries modes it cannot see.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "pad",
    "mul",
    "add",
    "shift",
    "cancel_s",
    "monic",
    "rational_add",
    "minimal_siso",
    "siso_rational",
    "charpoly",
    "siso_numerator",
]

_EPS = np.finfo(float).eps


def pad(p: np.ndarray, k: int) -> np.ndarray:
    """Left-pad the last axis of ``p`` with zeros to length ``k``."""
    extra = k - p.shape[-1]
    if extra <= 0:
        return p
    return np.concatenate([np.zeros(p.shape[:-1] + (extra,)), p], axis=-1)


def _trim(p: np.ndarray) -> np.ndarray:
    """Drop leading coefficient columns that are zero in every batch element (keep at least one)."""
    nz = np.any(p.reshape(-1, p.shape[-1]) != 0, axis=0)
    first = int(np.argmax(nz)) if nz.any() else p.shape[-1] - 1
    return p[..., first:]


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of polynomials (batched convolution over the last axis)."""
    ka, kb = a.shape[-1], b.shape[-1]
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1]) + (ka + kb - 1,)
    out = np.zeros(shape)
    for i in range(ka):
        out[..., i : i + kb] += a[..., i : i + 1] * b
    return out


def add(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum of polynomials of possibly different lengths."""
    k = max(a.shape[-1], b.shape[-1])
    return pad(a, k) + pad(b, k)


def shift(p: np.ndarray, j: int) -> np.ndarray:
    """``p(s) * s**j``."""
    if j == 0:
        return p
    return np.concatenate([p, np.zeros(p.shape[:-1] + (j,))], axis=-1)


def _s_order(p: np.ndarray) -> int:
    """Number of exact trailing zeros common to every batch element (the power of ``s`` that divides)."""
    nz = np.any(p.reshape(-1, p.shape[-1]) != 0, axis=0)
    if not nz.any():
        return p.shape[-1]
    return int(p.shape[-1] - 1 - np.flatnonzero(nz)[-1])


def cancel_s(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cancel the common power of ``s`` of numerator and denominator."""
    k = min(_s_order(num), _s_order(den))
    k = min(k, den.shape[-1] - 1)
    if k <= 0:
        return num, den
    num = num[..., : num.shape[-1] - k] if num.shape[-1] > k else np.zeros(num.shape[:-1] + (1,))
    return num, den[..., : den.shape[-1] - k]


def monic(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale numerator and denominator so that the denominator's leading coefficient is 1."""
    den = _trim(den)
    first = np.argmax(den != 0, axis=-1)[..., None]
    lead = np.take_along_axis(den, first, axis=-1)
    return num / lead, den / lead


def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = _trim(a), _trim(b)
    if a.shape[-1] != b.shape[-1]:
        return False
    return bool(np.allclose(a, b, rtol=1e-12, atol=0.0))


def rational_add(
    n1: np.ndarray, d1: np.ndarray, n2: np.ndarray, d2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``n1/d1 + n2/d2`` with a small common denominator.

    Writing ``d = s**k r``, equal ``r`` are shared and the powers of ``s`` merged; otherwise the
    product is used. Identically zero terms are dropped.

    Returns
    -------
    (num, den)
        Monic denominator, common factors of ``s`` cancelled.
    """
    if not np.any(n1):
        return monic(*cancel_s(n2, d2))
    if not np.any(n2):
        return monic(*cancel_s(n1, d1))
    k1, k2 = _s_order(d1), _s_order(d2)
    r1 = d1[..., : d1.shape[-1] - k1]
    r2 = d2[..., : d2.shape[-1] - k2]
    k = max(k1, k2)
    if _equal(r1, r2):
        num = add(shift(n1, k - k1), shift(n2, k - k2))
        den = shift(r1, k)
    else:
        num = add(shift(mul(n1, r2), k - k1), shift(mul(n2, r1), k - k2))
        den = shift(mul(r1, r2), k)
    return monic(*cancel_s(num, den))


def _charpoly(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Characteristic polynomial of ``m`` and a bound on the rounding error of each coefficient.

    The coefficients come from the eigenvalues; each eigenvalue is trusted to ``100 eps ||m||``, which
    moves coefficient ``k`` by at most ``e_k(|lambda| + tau) - e_k(|lambda|)`` (``e_k`` the elementary
    symmetric functions), plus the rounding of the products themselves.
    """
    lam = np.linalg.eigvals(m)
    coeff = np.real(np.poly(lam))
    mag = np.abs(lam)
    tau = 100.0 * _EPS * max(float(np.linalg.norm(m)), 1e-300)
    size = np.poly(-mag)
    err = np.poly(-(mag * (1.0 + 100.0 * _EPS) + tau)) - size
    return coeff, np.abs(err) + 100.0 * _EPS * np.abs(size)


def _krylov(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the Krylov space ``span{b, a b, a^2 b, ...}`` (Arnoldi, reorthogonalized).

    A new direction is accepted while its residual exceeds ``tol * ||a||``.
    """
    n = a.shape[0]
    scale = max(float(np.linalg.norm(a)), 1e-300)
    nb = float(np.linalg.norm(b))
    if nb == 0.0:
        return np.zeros((n, 0))
    q = [b / nb]
    while len(q) < n:
        w = a @ q[-1]
        for _ in range(2):
            for u in q:
                w = w - (u @ w) * u
        h = float(np.linalg.norm(w))
        if h <= tol * scale:
            break
        q.append(w / h)
    return np.stack(q, axis=1)


def minimal_siso(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, tol: float = 1e-11
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable and observable part of the single-input single-output system ``(a, b, c)``.

    Two orthogonal projections: onto the Krylov space of ``(a, b)``, then onto that of
    ``(a^T, c^T)``. Directions with a residual below ``tol`` relative to ``||a||`` count as absent
    (exactly repeated modes, decoupled states).
    """
    q = _krylov(a, b, tol)
    a1, b1, c1 = q.T @ a @ q, q.T @ b, c @ q
    if a1.shape[0] == 0:
        return a1, b1, c1
    p = _krylov(a1.T, c1, tol)
    return p.T @ a1 @ p, p.T @ b1, c1 @ p


def siso_rational(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
    """``c (sI - a)^-1 b + d`` as ``(num, den)`` of a minimal realization (monic ``den``).

    Uses ``c (sI - a)^-1 b = det(sI - a + b c) / det(sI - a) - 1`` (matrix determinant lemma).
    Coefficients within the rounding error of the characteristic polynomials they come from are set
    to exactly zero, so that structural zeros stay exact (for example the odd coefficients of a
    lossless mass-spring mesh, whose poles then lie exactly on the imaginary axis, or the constant
    coefficient of an integrator).
    """
    am, bm, cm = minimal_siso(a, b, c)
    if am.shape[0] == 0:
        return np.array([float(d)]), np.ones(1)
    den, den_err = _charpoly(am)
    den = np.where(np.abs(den) <= den_err, 0.0, den)
    den[0] = 1.0
    cp, cp_err = _charpoly(am - np.outer(bm, cm))
    num = cp + (d - 1.0) * den
    err = cp_err + abs(d - 1.0) * den_err
    return np.where(np.abs(num) <= err, 0.0, num), den


def charpoly(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Monic characteristic polynomial of ``m`` (highest power first) with structural zeros exact.

    Returns the coefficients and their rounding-error bounds (see :func:`siso_numerator`).
    """
    if m.shape[0] == 0:
        return np.ones(1), np.zeros(1)
    den, err = _charpoly(m)
    den = np.where(np.abs(den) <= err, 0.0, den)
    den[0] = 1.0
    return den, err


def siso_numerator(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, den: np.ndarray, den_err: np.ndarray
) -> np.ndarray:
    """Numerator of ``c (sI - a)^-1 b + d`` over the given ``den = det(sI - a)`` (not reduced).

    Entries that share one state matrix then share one denominator exactly, so their poles coincide
    and their residues keep the symmetry of the system (the criteria test He Z next to lightly damped
    poles, where separately rounded poles would not cancel).
    """
    cp, cp_err = _charpoly(a - np.outer(b, c))
    num = cp + (d - 1.0) * den
    err = cp_err + abs(d - 1.0) * den_err
    return np.where(np.abs(num) <= err, 0.0, num)
