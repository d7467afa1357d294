"""Tracking error between coupled ports. A port ``i`` is coupled when the law's static position gain
from the other ports to its force is nonzero. With ``H`` the law's position channel at ``s = 0``
(``U = H x + ...``; for the papers' PD laws ``H`` holds the position gains), the position the law
drives port ``i`` to, given where the others are, is

``x_d,i = -H_ii^-1 sum_{j != i} H_ij x_j``

(the masters' weighted mean for a PEB slave: ``alpha x_h1 + (1 - alpha) x_h2``; the slave for
position-position masters). The error is ``|x_i - x_d,i|`` (Euclidean over the port's DOFs); the
summary reports its maximum over the run and when it occurred. Ports without a coupling or with a
singular ``H_ii`` have none, and so do laws whose internal states are free at ``s = 0`` (a
virtual object not tied to ground): ``H`` does not exist.
"""

from __future__ import annotations

import numpy as np

from controllers.linear import LinearLaw

__all__ = ["desired_position_map"]


def desired_position_map(law: LinearLaw, sizes: tuple[int, ...]) -> dict[int, np.ndarray]:
    """For each coupled port ``i``, the ``(m_i, n)`` matrix ``D_i`` with ``x_i - x_d,i = D_i x``.

    See the module docstring; the law's position channel is evaluated at ``s = 0``.
    """
    n = int(sum(sizes))
    try:
        with np.errstate(all="ignore"):
            h = law.channel_transfer(np.zeros(1))[0, :, :n]
    except np.linalg.LinAlgError:  # internal states free at s = 0: no static position coupling
        return {}
    if not np.all(np.isfinite(h)):
        return {}
    h = h.real
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    out: dict[int, np.ndarray] = {}
    for i in range(len(sizes)):
        rows = slice(off[i], off[i + 1])
        own = h[rows, rows]
        others = h[rows].copy()
        others[:, rows] = 0.0
        if not np.any(others) or np.linalg.matrix_rank(own) < own.shape[0]:
            continue
        d = np.linalg.solve(own, others)
        d[:, rows] += np.eye(sizes[i])
        out[i] = d
    return out
