"""Conversions between immittance forms, as small pure functions on stacked matrices.

Every function takes arrays of shape ``(..., n, n)`` and returns the same shape, so the
conversions broadcast over frequencies and parameter sets at once.

Conventions (``docs/conventions.md``): impedance ``F = Z V``; admittance ``V = Y F``; a hybrid matrix
with effort-driven DOF set ``E`` maps the inputs ``u`` (``F_k`` for ``k`` in ``E``, ``V_k``
otherwise) to the outputs ``y`` (``V_k`` for ``k`` in ``E``, ``F_k`` otherwise), ``y = H u``;
scattering with reference ``R`` is ``S = (Z - R)(Z + R)^-1``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = [
    "dof_indices",
    "pivot",
    "z2y",
    "y2z",
    "z2h",
    "h2z",
    "h2h",
    "z2s",
    "s2z",
    "hermitian_part",
]


def dof_indices(ports: Sequence[int], port_list: Sequence[int]) -> np.ndarray:
    """DOF indices (into the ``n x n`` matrix) of the given ports.

    Parameters
    ----------
    ports
        Block sizes ``[m_1, ..., m_p]``.
    port_list
        Port indices (0-based).

    Returns
    -------
    numpy.ndarray
        Sorted integer array of DOF indices.
    """
    offsets = np.concatenate([[0], np.cumsum(ports)])
    idx = [np.arange(offsets[k], offsets[k + 1]) for k in sorted(set(port_list))]
    return np.concatenate(idx).astype(int) if idx else np.zeros(0, dtype=int)


def pivot(m: np.ndarray, idx: Sequence[int] | np.ndarray) -> np.ndarray:
    """Principal pivot transform of ``m`` on the index set ``idx``.

    Swapping the roles of input and output for the DOFs in ``idx``: if ``y = M u`` then the
    result ``P`` satisfies ``y' = P u'`` where ``u'`` and ``y'`` are ``u`` and ``y`` with the
    entries in ``idx`` exchanged. ``pivot(Z, all)`` is ``Z^-1``; ``pivot(Z, E)`` is the hybrid
    matrix with effort-driven DOFs ``E``; pivoting twice on the same set is the identity.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the pivot block ``m[idx, idx]`` is singular.
    """
    m = np.asarray(m)
    n = m.shape[-1]
    p = np.zeros(n, dtype=bool)
    p[np.asarray(idx, dtype=int)] = True
    q = ~p
    if not p.any():
        return m.copy()
    a = m[..., p, :][..., :, p]
    b = m[..., p, :][..., :, q]
    c = m[..., q, :][..., :, p]
    d = m[..., q, :][..., :, q]
    ainv = np.linalg.inv(a)
    out = np.empty(m.shape, dtype=np.result_type(m.dtype, np.complex128))
    pp = np.ix_(np.flatnonzero(p), np.flatnonzero(p))
    pq = np.ix_(np.flatnonzero(p), np.flatnonzero(q))
    qp = np.ix_(np.flatnonzero(q), np.flatnonzero(p))
    qq = np.ix_(np.flatnonzero(q), np.flatnonzero(q))
    out[(...,) + pp] = ainv
    out[(...,) + pq] = -ainv @ b
    out[(...,) + qp] = c @ ainv
    out[(...,) + qq] = d - c @ ainv @ b
    return out


def z2y(z: np.ndarray) -> np.ndarray:
    """Admittance from impedance, ``Y = Z^-1``."""
    return np.linalg.inv(z)


def y2z(y: np.ndarray) -> np.ndarray:
    """Impedance from admittance, ``Z = Y^-1``."""
    return np.linalg.inv(y)


def z2h(z: np.ndarray, effort_dofs: Sequence[int] | np.ndarray) -> np.ndarray:
    """Hybrid matrix whose effort-driven DOFs are ``effort_dofs``, from the impedance."""
    return pivot(z, effort_dofs)


def h2z(h: np.ndarray, effort_dofs: Sequence[int] | np.ndarray) -> np.ndarray:
    """Impedance from the hybrid matrix with effort-driven DOFs ``effort_dofs``."""
    return pivot(h, effort_dofs)


def h2h(
    h: np.ndarray, from_dofs: Sequence[int] | np.ndarray, to_dofs: Sequence[int] | np.ndarray
) -> np.ndarray:
    """Re-partition a hybrid matrix from one effort-driven DOF set to another."""
    sym = np.setxor1d(np.asarray(from_dofs, dtype=int), np.asarray(to_dofs, dtype=int))
    return pivot(h, sym)


def _ref(r: float | np.ndarray, n: int) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    return r * np.eye(n) if r.ndim == 0 else np.diag(r)


def z2s(z: np.ndarray, r: float | np.ndarray = 1.0) -> np.ndarray:
    """Scattering matrix ``S = (Z - R)(Z + R)^-1`` with reference ``R`` (scalar or per DOF)."""
    n = z.shape[-1]
    rr = _ref(r, n)
    # (Z - R)(Z + R)^-1 = ((Z + R)^-T (Z - R)^T)^T ; solve on the right via transposes.
    return np.swapaxes(np.linalg.solve(np.swapaxes(z + rr, -1, -2), np.swapaxes(z - rr, -1, -2)), -1, -2)


def s2z(s: np.ndarray, r: float | np.ndarray = 1.0) -> np.ndarray:
    """Impedance from scattering, ``Z = (I - S)^-1 (I + S) R``."""
    n = s.shape[-1]
    eye = np.eye(n)
    return np.linalg.solve(eye - s, eye + s) @ _ref(r, n)


def hermitian_part(m: np.ndarray) -> np.ndarray:
    """``He M = (M + M^H) / 2`` over the last two axes."""
    return 0.5 * (m + np.conj(np.swapaxes(m, -1, -2)))
