"""One continuous state-space realization of a whole control law, grouped by delay.

A law with inputs ``u = [x; v; f]`` (``3 n``) and output ``U`` (``n``) is realized as

``dz/dt = A z + B u``,  ``U(t) = sum_g ( C_g z(t - T_g) + D_g u(t - T_g) )``,

one output group ``g`` per distinct delay ``T_g``. The states ``z`` stack the velocity-filter states
(when the law has a filter) and every term's internal states. Delaying a group's output by ``T_g``
equals delaying its inputs by ``T_g`` (the blocks are linear and time-invariant, at rest before
``t = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Realization"]


@dataclass(frozen=True)
class Realization:
    """Continuous realization of a law.

    Attributes
    ----------
    a, b
        State matrices, shapes ``(ns, ns)`` and ``(ns, 3 n)``.
    c, d
        Output matrices per delay group, shapes ``(G, n, ns)`` and ``(G, n, 3 n)``.
    delays
        Delay of each group (s), shape ``(G,)``, strictly increasing.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    delays: np.ndarray

    @property
    def n_states(self) -> int:
        return self.a.shape[0]

    def transfer(self, s: np.ndarray) -> np.ndarray:
        """Transfer matrix from ``[x; v; f]`` to ``U`` at complex ``s`` (shape ``(F,)``) -> ``(F, n, 3n)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        phase = np.exp(-s[:, None] * self.delays[None, :])  # (F, G)
        out = np.einsum("fg,gij->fij", phase, self.d.astype(complex))
        if self.n_states:
            pencil = s[:, None, None] * np.eye(self.n_states) - self.a
            x = np.linalg.solve(pencil, np.broadcast_to(self.b, (s.size,) + self.b.shape))
            out = out + np.einsum("fg,gik,fkj->fij", phase, self.c, x)
        return out
