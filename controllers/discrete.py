"""The sampled control law run in the fixed-rate loop, and its exact discrete transfer matrix.

Built once from a :class:`controllers.law_realization.Realization`: the states are discretized exactly for
inputs held over one sample (zero-order hold: ``expm([[A, B], [0, 0]] dt)``), and each delay group
``T_g = N_g dt`` becomes a ring buffer of ``N_g`` output samples. At sample ``k``

``U[k] = sum_g ( C_g z[k - N_g] + D_g u[k - N_g] )``,  ``z[k + 1] = A_d z[k] + B_d u[k]``,

with ``u[k] = [x[k]; v[k]; f[k]]`` the measurements at the sample instant and everything at rest
before ``k = 0``. :meth:`DiscreteLaw.step` does that without allocating: every buffer, view and
index is made at build time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.linalg import expm

from controllers.errors import GainError
from controllers.law_realization import Realization

__all__ = ["DiscreteLaw", "DELAY_TOLERANCE"]

DELAY_TOLERANCE = 1e-9
"""Largest distance (in samples) of ``T / dt`` from an integer that is accepted as a whole delay."""


class DiscreteLaw:
    """A control law sampled at period ``dt``.

    Attributes
    ----------
    dt
        Sample period (s).
    ports
        DOFs per robot.
    ad, bd
        Discrete state matrices, ``(ns, ns)`` and ``(ns, 3n)``.
    c, d
        Output matrices per delay group, ``(G, n, ns)`` and ``(G, n, 3n)``.
    lags
        Delay of each group in samples, ``(G,)``.
    """

    def __init__(
        self,
        dt: float,
        ports: Sequence[int],
        ad: np.ndarray,
        bd: np.ndarray,
        c: np.ndarray,
        d: np.ndarray,
        lags: Sequence[int],
    ) -> None:
        self.dt = float(dt)
        self.ports = tuple(int(m) for m in ports)
        self.ad, self.bd, self.c, self.d = ad, bd, c, d
        self.lags = np.asarray(lags, dtype=int)
        n = self.n
        ns = ad.shape[0]
        self._ns = ns
        # w = [z; x; v; f]: one contiguous buffer, so each output and the state update is one product
        self._w = np.zeros(ns + 3 * n)
        self._z = self._w[:ns]
        self._ux = self._w[ns : ns + n]
        self._uv = self._w[ns + n : ns + 2 * n]
        self._uf = self._w[ns + 2 * n :]
        self._znext = np.zeros(ns)
        self._ab = np.ascontiguousarray(np.hstack([ad, bd]))
        cd = [np.ascontiguousarray(np.hstack([c[g], d[g]])) for g in range(len(self.lags))]
        self._cd0 = cd[0] if self.lags[0] == 0 else None
        self._rings: list[np.ndarray] = []
        self._delayed: list[tuple[np.ndarray, list[np.ndarray], list[int]]] = []
        for g, lag in enumerate(self.lags):
            if lag == 0:
                continue
            ring = np.zeros((int(lag), n))
            self._rings.append(ring)
            rows = [ring[i] for i in range(int(lag))]
            nxt = [(i + 1) % int(lag) for i in range(int(lag))]
            self._delayed.append((cd[g], rows, nxt))
        self._ptr = [0] * len(self._delayed)
        self._groups = tuple(range(len(self._delayed)))

    @classmethod
    def from_realization(cls, real: Realization, dt: float, ports: Sequence[int]) -> DiscreteLaw:
        """Zero-order-hold discretization of ``real`` with its delays as whole samples.

        Raises
        ------
        GainError
            ``dt`` not positive, or a delay that is not a whole number of samples.
        """
        try:
            dt = float(dt)
        except (TypeError, ValueError):
            raise GainError("dt must be a number of seconds") from None
        if not (np.isfinite(dt) and dt > 0):
            raise GainError(f"dt must be finite and > 0 s, got {dt}")
        ratio = real.delays / dt
        lags = np.rint(ratio).astype(int)
        bad = np.abs(ratio - lags) > DELAY_TOLERANCE
        if np.any(bad):
            t = float(real.delays[np.argmax(bad)])
            raise GainError(f"delay {t:g} s is not a whole number of samples of dt = {dt:g} s")
        # groups whose delays round to the same sample count merge
        uniq, inv = np.unique(lags, return_inverse=True)
        n3 = real.b.shape[1]
        n = n3 // 3
        ns = real.n_states
        c = np.zeros((uniq.size, n, ns))
        d = np.zeros((uniq.size, n, n3))
        np.add.at(c, inv, real.c)
        np.add.at(d, inv, real.d)
        if ns:
            em = np.zeros((ns + n3, ns + n3))
            em[:ns, :ns], em[:ns, ns:] = real.a, real.b
            ms = expm(dt * em)
            ad, bd = ms[:ns, :ns], ms[:ns, ns:]
        else:
            ad, bd = np.zeros((0, 0)), np.zeros((0, n3))
        return cls(dt, ports, np.asarray(ad), np.asarray(bd), c, d, uniq)

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Total number of port DOFs."""
        return int(sum(self.ports))

    @property
    def n_states(self) -> int:
        return self._ns

    # ------------------------------------------------------------------ the loop
    def reset(self) -> None:
        """Return to rest: zero states and delay lines."""
        self._w.fill(0.0)
        for ring in self._rings:
            ring.fill(0.0)
        for g in self._groups:
            self._ptr[g] = 0

    def step(self, x: np.ndarray, v: np.ndarray, f: np.ndarray, out: np.ndarray) -> None:
        """Advance one sample: read ``x, v, f`` (each ``(n,)``), write ``U`` into ``out``.

        ``out`` must be a C-contiguous float64 array of shape ``(n,)`` not shared with the inputs.
        Nothing is allocated.
        """
        np.copyto(self._ux, x)
        np.copyto(self._uv, v)
        np.copyto(self._uf, f)
        w = self._w
        if self._cd0 is None:
            out.fill(0.0)
        else:
            np.dot(self._cd0, w, out=out)
        ptr = self._ptr
        for g in self._groups:
            cd, rows, nxt = self._delayed[g]
            p = ptr[g]
            row = rows[p]
            np.add(out, row, out=out)
            np.dot(cd, w, out=row)
            ptr[g] = nxt[p]
        if self._ns:
            np.dot(self._ab, w, out=self._znext)
            np.copyto(self._z, self._znext)

    # ------------------------------------------------------------------ frequency view
    def channel_transfer(self, z: np.ndarray) -> np.ndarray:
        """Transfer from the sampled ``[x; v; f]`` to the sampled ``U`` at ``z`` (``(F,)``) -> ``(F, n, 3n)``.

        ``U(z) = sum_g z^-N_g (C_g (zI - A_d)^-1 B_d + D_g) u(z)``.
        """
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        shift = z[:, None] ** (-self.lags[None, :].astype(float))  # (F, G)
        out = np.einsum("fg,gij->fij", shift, self.d.astype(complex))
        if self._ns:
            pencil = z[:, None, None] * np.eye(self._ns) - self.ad
            xs = np.linalg.solve(pencil, np.broadcast_to(self.bd, (z.size,) + self.bd.shape))
            out = out + np.einsum("fg,gik,fkj->fij", shift, self.c, xs)
        return out

    def transfer(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(C_d(z), G_d(z))`` of the sampled law, each ``(F, n, n)``: ``U = -C_d V + G_d F``.

        Position and velocity are measured at the sample instants, so for a sampled sinusoid of
        frequency ``w`` the sampled position is ``V / s`` with ``s = log(z) / dt = j w`` (principal
        branch; valid for ``|w| < pi / dt``).
        """
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        h = self.channel_transfer(z)
        n = self.n
        s = np.log(z) / self.dt
        return -(h[..., :n] / s[:, None, None] + h[..., n : 2 * n]), h[..., 2 * n :]
