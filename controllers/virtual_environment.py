"""Users coupled through a simulated mass-spring-damper object (paper 000, eqs. (24)-(25)).

Master ``i`` (1 DOF) is tied by a spring ``K_mi`` and a damper ``b_mi`` to a node of mass ``M_0i`` of the
virtual object; each node is tied to ground (``K_0i``, ``b_0i``) and to the other nodes (``K_ij``,
``b_ij``). The mesh is software: its node positions and velocities are the controller's internal
states, integrated from the measured master motion. The forces on the masters are

``U_i = K_mi (x_0i - x_hi) + b_mi (v_0i - v_hi)``,

and the nodes obey ``M_0i a_0i = K_mi (x_hi - x_0i) + b_mi (v_hi - v_0i)
+ sum_j [K_ij (x_0j - x_0i) + b_ij (v_0j - v_0i)] - K_0i x_0i - b_0i v_0i``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.errors import GainError
from controllers.gains import as_delay, as_matrix
from controllers.linear import LinearLaw, Term

__all__ = ["virtual_environment", "mesh", "TABLE1"]


def mesh(n: int, links: dict[tuple[int, int], float], name: str = "K_ij") -> np.ndarray:
    """Symmetric ``n x n`` link matrix (zero diagonal) from ``{(i, j): value}`` (0-based nodes)."""
    m = np.zeros((n, n))
    for (i, j), val in links.items():
        if not (0 <= i < n and 0 <= j < n) or i == j:
            raise GainError(f"{name}: link ({i}, {j}) must join two different nodes among 0..{n - 1}")
        m[i, j] = m[j, i] = float(val)
    return m


TABLE1: dict[str, dict[str, object]] = {
    "A": {"M0": (0.4, 0.4, 0.4), "Km": (260.0, 260.0, 260.0), "K0": (15.0, 15.0, 15.0),
          "Kc": mesh(3, {(0, 1): 6.0, (1, 2): 6.0, (0, 2): 6.0})},
    "B": {"M0": (0.4, 0.4, 0.4), "Km": (2.0, 1.0, 3.0), "K0": (6.0, 6.0, 6.0),
          "Kc": mesh(3, {(0, 1): 3.0, (1, 2): 3.0, (0, 2): 3.0})},
}  # fmt: skip
"""Paper 000, Table 1: virtual-object parameters of systems (A) and (B) (dampers zero)."""


def _vector(value: object, name: str, n: int, positive: bool = False) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{name} must be a number or a list of {n} numbers") from None
    a = np.broadcast_to(a, (n,)).copy() if a.ndim == 0 else a
    if a.shape != (n,):
        raise GainError(f"{name} must have {n} entries, got shape {'x'.join(map(str, a.shape))}")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{name} has a non-finite entry")
    if positive and np.any(a <= 0):
        raise GainError(f"{name} must be > 0")
    if np.any(a < 0):
        raise GainError(f"{name} must be >= 0")
    return a


def _links(value: object, name: str, n: int) -> np.ndarray:
    m = as_matrix(0.0 if value is None else value, name, n)
    if np.any(np.diag(m) != 0) or not np.array_equal(m, m.T) or np.any(m < 0):
        raise GainError(f"{name} must be symmetric, >= 0, with a zero diagonal")
    return m


def virtual_environment(
    Km: Sequence[float],
    M0: Sequence[float] | float,
    K0: Sequence[float] | float,
    Kc: object,
    *,
    bm: Sequence[float] | float = 0.0,
    b0: Sequence[float] | float = 0.0,
    bc: object = None,
    delay: float = 0.0,
    names: Sequence[str] | None = None,
) -> LinearLaw:
    """Masters coupled through a virtual mass-spring-damper mesh, eqs. (24)-(25) of paper 000.

    Parameters
    ----------
    Km, bm
        Coupling spring and damper of each master to its node (``N`` masters, ``N >= 1``).
    M0
        Node masses (> 0).
    K0, b0
        Node-to-ground spring and damper.
    Kc, bc
        ``N x N`` symmetric node-to-node springs and dampers (zero diagonal; see :func:`mesh`).
    delay
        Round-trip delay (s) between the masters and the simulated object.
    names
        Robot names (default ``master1 ... masterN``).

    Returns
    -------
    LinearLaw
        One dynamic term with ``2 N`` states ``[x_0; v_0]`` acting on all masters.
    """
    km = _vector(Km, "Km", np.size(Km))
    n = km.size
    if n == 0:
        raise GainError("Km must list at least one master")
    m0 = _vector(M0, "M0", n, positive=True)
    k0, b0v, bmv = _vector(K0, "K0", n), _vector(b0, "b0", n), _vector(bm, "bm", n)
    kc, bcm = _links(Kc, "Kc", n), _links(bc, "bc", n)
    lap_k = np.diag(kc.sum(axis=1)) - kc
    lap_b = np.diag(bcm.sum(axis=1)) - bcm
    minv = np.diag(1.0 / m0)
    eye, zero = np.eye(n), np.zeros((n, n))
    a = np.block([[zero, eye], [-minv @ (np.diag(km + k0) + lap_k), -minv @ (np.diag(bmv + b0v) + lap_b)]])
    b = np.block([[zero, zero, zero], [minv @ np.diag(km), minv @ np.diag(bmv), zero]])
    c = np.hstack([np.diag(km), np.diag(bmv)])
    d = np.hstack([-np.diag(km), -np.diag(bmv), zero])
    robots = tuple(range(n))
    term = Term.state_space(robots, robots, a, b, c, d, delay=as_delay(delay, "delay"), name="virtual object")
    labels = tuple(names) if names is not None else tuple(f"master{i + 1}" for i in range(n))
    return LinearLaw((1,) * n, (term,), None, labels)
