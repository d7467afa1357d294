"""Minimal state-space realizations and their exact conversion to rational matrices.

Used to turn the linearized admittance of a device, ``V = C (sI - A)^-1 B F``, into the rational
impedance ``Z = Y^-1`` at its ports:

* :func:`invert_admittance` inverts a strictly proper admittance whose high-frequency gain ``C B``
  (the inverse apparent mass) is invertible: ``Z(s) = M s + D + C_z (sI - A_z)^-1 B_z``;
* :func:`minimal_realization` removes the uncontrollable and unobservable parts (orthogonal
  staircase on a diagonally balanced realization);
* :func:`rational_matrix` writes each entry as one ratio of polynomials from its own minimal SISO
  realization: the denominator is the characteristic polynomial (the zero eigenvalues are split off
  exactly by deflation, so integrators stay exact poles at ``s = 0``), the numerator follows from the
  Markov parameters ``c A^k b`` (leading ones below the rank tolerance are zero: exact relative degree).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from analysis.network import RationalMatrix

__all__ = ["invert_admittance", "minimal_realization", "char_poly", "siso_tf", "rational_matrix"]

_TOL = 1e-10


def invert_admittance(
    a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Impedance of a strictly proper admittance ``Y = C (sI - A)^-1 B`` with ``C B`` invertible.

    With ``G(s) = s Y(s) = C B + C A (sI - A)^-1 B`` (proper, invertible direct term), ``Z = s G^-1``.

    Returns
    -------
    mass, direct, a_z, b_z, c_z
        ``Z(s) = mass s + direct + c_z (sI - a_z)^-1 b_z``; ``mass = (C B)^-1``.

    Raises
    ------
    numpy.linalg.LinAlgError
        If ``C B`` is singular (the ports do not see independent motions).
    """
    cb = c @ b
    dinv = np.linalg.inv(cb)
    cg = c @ a
    a_i = a - b @ dinv @ cg
    b_i = b @ dinv
    c_i = -dinv @ cg
    return dinv, c_i @ b_i, a_i, b_i, c_i @ a_i


def _balance(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if a.shape[0] == 0:
        return a, b, c
    _, (scale, _) = sla.matrix_balance(a, permute=False, separate=True)
    return a * scale[None, :] / scale[:, None], b / scale[:, None], c * scale[None, :]


def _reachable(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of the reachable subspace of ``(a, b)`` (block Krylov with re-orthogonalization)."""
    n = a.shape[0]
    basis = np.zeros((n, 0))
    nb = np.linalg.norm(b, 2) if b.size else 0.0
    if n == 0 or nb == 0.0:
        return basis
    na = max(np.linalg.norm(a, 2), 1e-300)
    block, ref = b / nb, 1.0
    while basis.shape[1] < n:
        for _ in range(2):
            block = block - basis @ (basis.T @ block)
        u, s, _ = np.linalg.svd(block, full_matrices=False)
        k = int(np.sum(s > tol * ref))
        if k == 0:
            break
        q = u[:, :k]
        basis = np.hstack([basis, q])
        block, ref = a @ q, na
    return basis


def minimal_realization(
    a: np.ndarray, b: np.ndarray, c: np.ndarray, tol: float = _TOL
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A minimal realization of ``C (sI - A)^-1 B``.

    Parameters
    ----------
    a, b, c
        ``(n, n)``, ``(n, m)``, ``(p, n)``.
    tol
        Relative rank tolerance of the staircase.

    Returns
    -------
    a, b, c
        Controllable and observable realization (possibly of order 0).
    """
    a, b, c = _balance(np.asarray(a, float), np.asarray(b, float), np.asarray(c, float))
    v = _reachable(a, b, tol)
    a, b, c = v.T @ a @ v, v.T @ b, c @ v
    w = _reachable(a.T, c.T, tol)
    return w.T @ a @ w, w.T @ b, c @ w


def char_poly(a: np.ndarray, tol: float = _TOL) -> np.ndarray:
    """Characteristic polynomial of ``a`` (highest power first) with the zero eigenvalues exact.

    The null space is deflated repeatedly (orthogonal similarity, SVD rank decisions relative to
    ``||a||``), so a chain of integrators gives an exact ``s^k`` factor; the remaining eigenvalues come
    from ``numpy.linalg.eigvals``.
    """
    a = np.asarray(a, float)
    scale = max(np.linalg.norm(a, 2), 1e-300) if a.size else 1.0
    zeros = 0
    while a.shape[0]:
        _, s, vt = np.linalg.svd(a)
        null = int(np.sum(s <= tol * scale))
        if null == 0:
            break
        zeros += null
        w = vt[: a.shape[0] - null].T  # orthonormal complement of the null space
        a = w.T @ a @ w
    rest = np.real_if_close(np.poly(np.linalg.eigvals(a))) if a.shape[0] else np.ones(1)
    return np.concatenate([np.real(rest), np.zeros(zeros)])


def siso_tf(a: np.ndarray, b: np.ndarray, c: np.ndarray, tol: float = _TOL) -> tuple[np.ndarray, np.ndarray]:
    """``c (sI - a)^-1 b`` for a SISO realization, as ``(num, den)`` from its minimal realization.

    ``den`` (monic, of the minimal order ``n``) is :func:`char_poly`; the numerator follows from the
    Markov parameters ``h_k = c x_k``, ``x_k = a^(k-1) b``: ``num_j = sum_i den_i h_(j-i)``. Leading
    Markov parameters that cancel to ``|h_k| <= tol ||c|| ||x_k||`` are zero: exact relative degree.
    """
    a, b, c = minimal_realization(a, b.reshape(-1, 1), c.reshape(1, -1), tol)
    n = a.shape[0]
    if n == 0:
        return np.zeros(1), np.ones(1)
    den = char_poly(a, tol)
    nc = np.linalg.norm(c)
    markov = np.zeros(n)
    x = b[:, 0]
    leading = True
    for k in range(n):
        markov[k] = float(c[0] @ x)
        if leading and abs(markov[k]) <= tol * nc * np.linalg.norm(x):
            markov[k] = 0.0
        else:
            leading = False
        x = a @ x
    num = np.array([np.dot(den[: j + 1][::-1], markov[: j + 1]) for j in range(n)])
    return num, den


def rational_matrix(
    mass: np.ndarray,
    direct: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    c: np.ndarray,
    tol: float = _TOL,
) -> RationalMatrix:
    """The rational matrix ``mass s + direct + c (sI - a)^-1 b``, one ratio per entry.

    An entry whose dynamic part is negligible (``||c_i|| ||b_j|| <= tol ||c|| ||b||``) is the
    polynomial ``mass_ij s + direct_ij``.
    """
    p, m = direct.shape
    total = np.linalg.norm(c) * np.linalg.norm(b)
    rows = []
    for i in range(p):
        row = []
        for j in range(m):
            poly = np.array([mass[i, j], direct[i, j]])
            if a.shape[0] and np.linalg.norm(c[i]) * np.linalg.norm(b[:, j]) > tol * total:
                num, den = siso_tf(a, b[:, j], c[i], tol)
            else:
                num, den = np.zeros(1), np.ones(1)
            row.append((np.polyadd(np.polymul(poly, den), num), den))
        rows.append(row)
    return RationalMatrix.from_pairs(rows)
