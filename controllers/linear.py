"""The general linear multilateral control law: one definition, a sampled and a transfer-matrix view.

Each robot ``r`` has ``ports[r]`` port DOFs with position ``x_r``, velocity ``v_r`` and measured port
force ``f_r`` (the force the outside applies *to* the robot). The law maps the stacked measurements
``[x; v; f]`` of all robots (``3 n`` signals) to the stacked actuator forces ``U`` (``n``) at the port
DOFs. It is a sum of :class:`Term` s; a term has a destination robot set, a source robot set, a delay
``T >= 0`` and an LTI block (``A, B, C, D``; static gains have no states) whose inputs are the source
robots' ``[x_src; v_src; f_src]`` as they were ``T`` seconds ago and whose outputs add to the
destination robots' ``U``. An optional first-order filter ``w_c / (s + w_c)`` acts on every measured
velocity before any term sees it.

Views derived from that one definition:

* :meth:`LinearLaw.transfer` - ``(C(s), G(s))`` with ``U = -C(s) V + G(s) F`` (``x = V / s``), exact
  ``exp(-s T)`` delays;
* :meth:`LinearLaw.discretize` - the :class:`controllers.discrete.DiscreteLaw` run in the 1 kHz loop;
* :meth:`LinearLaw.discrete_transfer` - the transfer of that discrete law.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from controllers.discrete import DiscreteLaw
from controllers.errors import GainError
from controllers.gains import as_cutoff, as_delay, as_delays
from controllers.law_realization import Realization

__all__ = ["Term", "LinearLaw", "split_channels"]


def _robots(value: object, what: str) -> tuple[int, ...]:
    try:
        r = tuple(int(k) for k in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        raise GainError(f"{what} must be a list of robot indices") from None
    if not r:
        raise GainError(f"{what} must name at least one robot")
    if len(set(r)) != len(r):
        raise GainError(f"{what} lists a robot twice")
    return r


def _finite(value: object, what: str, ndim: int) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise GainError(f"{what} must be a matrix of numbers") from None
    if a.ndim == 0 and ndim == 2:
        a = a.reshape(1, 1)
    if a.ndim != ndim:
        raise GainError(f"{what} must be a {ndim}-D array, got {a.ndim}-D")
    if not np.all(np.isfinite(a)):
        raise GainError(f"{what} has a non-finite entry")
    return a


@dataclass(frozen=True, eq=False)
class Term:
    """One LTI block of a law, from the source robots' signals to the destination robots' forces.

    Attributes
    ----------
    dst, src
        Destination and source robot indices (each without repeats; order fixes the row and column
        order of the block).
    a, b, c, d
        The block ``c (sI - a)^-1 b + d``: ``a`` is ``ns x ns``, ``b`` is ``ns x 3m``, ``c`` is
        ``p x ns``, ``d`` is ``p x 3m``, with ``p`` the destination DOFs and ``m`` the source DOFs;
        input columns are ``[x_src; v_src; f_src]``.
    delay
        Seconds after which the source signals reach the destination (``>= 0``).
    name
        Label used in error messages.
    """

    dst: tuple[int, ...]
    src: tuple[int, ...]
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    delay: float = 0.0
    name: str = "term"

    def __post_init__(self) -> None:
        w = f"term {self.name!r}"
        object.__setattr__(self, "dst", _robots(self.dst, f"{w}: dst"))
        object.__setattr__(self, "src", _robots(self.src, f"{w}: src"))
        object.__setattr__(self, "delay", as_delay(self.delay, f"{w}: delay"))
        d = _finite(self.d, f"{w}: D", 2)
        a = _finite(self.a, f"{w}: A", 2) if np.size(self.a) else np.zeros((0, 0))
        ns = a.shape[0]
        b = _finite(self.b, f"{w}: B", 2) if ns else np.zeros((0, d.shape[1]))
        c = _finite(self.c, f"{w}: C", 2) if ns else np.zeros((d.shape[0], 0))
        if a.shape != (ns, ns):
            raise GainError(f"{w}: A must be square, got shape {a.shape[0]}x{a.shape[1]}")
        if d.shape[1] % 3:
            raise GainError(f"{w}: D must have 3 columns per source DOF ([x; v; f]), got {d.shape[1]}")
        if b.shape != (ns, d.shape[1]):
            raise GainError(f"{w}: B must be {ns}x{d.shape[1]}, got {b.shape[0]}x{b.shape[1]}")
        if c.shape != (d.shape[0], ns):
            raise GainError(f"{w}: C must be {d.shape[0]}x{ns}, got {c.shape[0]}x{c.shape[1]}")
        for k, v in zip("abcd", (a, b, c, d), strict=True):
            object.__setattr__(self, k, v)

    @classmethod
    def static(
        cls,
        dst: Sequence[int],
        src: Sequence[int],
        kx: object = None,
        kv: object = None,
        kf: object = None,
        *,
        delay: float = 0.0,
        name: str = "term",
    ) -> Term:
        """A static term ``U_dst = Kx x_src + Kv v_src + Kf f_src`` (signals delayed by ``delay``).

        Parameters
        ----------
        dst, src
            Robot indices.
        kx, kv, kf
            ``p x m`` gain matrices (``None`` = zero); at least one must be given.
        delay
            Seconds.
        name
            Label for error messages.
        """
        given = {k: v for k, v in (("Kx", kx), ("Kv", kv), ("Kf", kf)) if v is not None}
        if not given:
            raise GainError(f"term {name!r}: give at least one of Kx, Kv, Kf")
        mats = {k: _finite(v, f"term {name!r}: {k}", 2) for k, v in given.items()}
        shapes = {m.shape for m in mats.values()}
        if len(shapes) != 1:
            listed = ", ".join(f"{k} {m.shape[0]}x{m.shape[1]}" for k, m in mats.items())
            raise GainError(f"term {name!r}: gains must share one shape, got {listed}")
        (shape,) = shapes
        z = np.zeros(shape)
        d = np.hstack([mats.get("Kx", z), mats.get("Kv", z), mats.get("Kf", z)])
        return cls(
            tuple(dst),
            tuple(src),
            np.zeros((0, 0)),
            np.zeros((0, d.shape[1])),
            np.zeros((d.shape[0], 0)),
            d,
            delay,
            name,
        )

    @classmethod
    def state_space(
        cls,
        dst: Sequence[int],
        src: Sequence[int],
        a: object,
        b: object,
        c: object,
        d: object,
        *,
        delay: float = 0.0,
        name: str = "term",
    ) -> Term:
        """A dynamic term ``c (sI - a)^-1 b + d`` from ``[x_src; v_src; f_src]`` to ``U_dst``."""
        return cls(tuple(dst), tuple(src), a, b, c, d, delay, name)  # type: ignore[arg-type]

    @property
    def n_states(self) -> int:
        return self.a.shape[0]

    def block(self, s: np.ndarray) -> np.ndarray:
        """The block's transfer matrix (without the delay) at ``s`` (``(F,)``) -> ``(F, p, 3m)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        out = np.broadcast_to(self.d.astype(complex), (s.size,) + self.d.shape)
        if self.n_states:
            pencil = s[:, None, None] * np.eye(self.n_states) - self.a
            x = np.linalg.solve(pencil, np.broadcast_to(self.b, (s.size,) + self.b.shape))
            out = self.c @ x + out
        return out


def split_channels(h: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split a ``(..., n, 3n)`` channel transfer into its position, velocity and force parts."""
    n = h.shape[-2]
    return h[..., :n], h[..., n : 2 * n], h[..., 2 * n :]


@dataclass(frozen=True)
class LinearLaw:
    """A linear multilateral control law (see the module docstring).

    Attributes
    ----------
    ports
        DOFs of each robot's port, in robot order.
    terms
        The terms whose outputs add up to ``U``.
    velocity_cutoff
        Cutoff (rad/s) of the first-order filter on every measured velocity, or ``None``.
    names
        Optional robot names (one per robot).
    """

    ports: tuple[int, ...]
    terms: tuple[Term, ...]
    velocity_cutoff: float | None = None
    names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        try:
            ports = tuple(int(m) for m in self.ports)
        except (TypeError, ValueError):
            raise GainError("ports must be a list of positive DOF counts") from None
        if not ports or any(m < 1 for m in ports):
            raise GainError("ports must be a list of positive DOF counts")
        object.__setattr__(self, "ports", ports)
        object.__setattr__(self, "terms", tuple(self.terms))
        object.__setattr__(self, "velocity_cutoff", as_cutoff(self.velocity_cutoff))
        if self.names is not None:
            names = tuple(str(x) for x in self.names)
            if len(names) != len(ports):
                raise GainError(f"names: expected {len(ports)} robot names, got {len(names)}")
            object.__setattr__(self, "names", names)
        for t in self.terms:
            if not isinstance(t, Term):
                raise GainError("terms must be Term objects")
            for r in t.dst + t.src:
                if not 0 <= r < len(ports):
                    raise GainError(f"term {t.name!r}: robot {r} out of range 0..{len(ports) - 1}")
            p = sum(ports[r] for r in t.dst)
            m = sum(ports[r] for r in t.src)
            if t.d.shape != (p, 3 * m):
                raise GainError(
                    f"term {t.name!r}: D must be {p}x{3 * m} for robots {list(t.dst)} <- {list(t.src)}, "
                    f"got {t.d.shape[0]}x{t.d.shape[1]}"
                )

    @classmethod
    def from_gains(
        cls,
        ports: Sequence[int],
        kx: object = None,
        kv: object = None,
        kf: object = None,
        *,
        delay: object = 0.0,
        velocity_cutoff: float | None = None,
        names: Sequence[str] | None = None,
    ) -> LinearLaw:
        """A static law ``U = Kx x + Kv v + Kf f`` from full ``n x n`` gain matrices.

        The matrices are split into one term per (destination, source) robot pair with a nonzero
        block; a robot's own block is local (no delay), every other block reaches it after its
        channel's delay.

        Parameters
        ----------
        ports
            DOFs per robot.
        kx, kv, kf
            ``n x n`` gain matrices (``None`` = zero).
        delay
            Communication delay (s) of every inter-robot block, or an ``R x R`` matrix of per-channel
            delays (``[r][q]``: from robot ``q`` to robot ``r``; see :func:`controllers.gains.as_delays`).
        velocity_cutoff, names
            See :class:`LinearLaw`.
        """
        ports = tuple(int(m) for m in ports)
        n = sum(ports)
        delays = as_delays(delay, "delay", len(ports))
        mats = [
            np.zeros((n, n)) if k is None else _finite(k, name, 2)
            for k, name in ((kx, "Kx"), (kv, "Kv"), (kf, "Kf"))
        ]
        for m, name in zip(mats, ("Kx", "Kv", "Kf"), strict=True):
            if m.shape != (n, n):
                raise GainError(f"{name} must be {n}x{n}, got {m.shape[0]}x{m.shape[1]}")
        if names is not None and len(names) != len(ports):
            raise GainError(f"names: expected {len(ports)} robot names, got {len(names)}")
        off = np.concatenate([[0], np.cumsum(ports)])
        terms = []
        for r in range(len(ports)):
            for q in range(len(ports)):
                blocks = [m[off[r] : off[r + 1], off[q] : off[q + 1]] for m in mats]
                if not any(np.any(b) for b in blocks):
                    continue
                label = f"{names[r]} <- {names[q]}" if names is not None else f"{r} <- {q}"
                terms.append(Term.static((r,), (q,), *blocks, delay=float(delays[r, q]), name=label))
        return cls(ports, tuple(terms), velocity_cutoff, None if names is None else tuple(names))

    # ------------------------------------------------------------------ structure
    @property
    def n(self) -> int:
        """Total number of port DOFs."""
        return int(sum(self.ports))

    @property
    def n_robots(self) -> int:
        return len(self.ports)

    def dofs(self, robots: Sequence[int]) -> np.ndarray:
        """DOF indices of the given robots, in the given order."""
        off = np.concatenate([[0], np.cumsum(self.ports)])
        return np.concatenate([np.arange(off[r], off[r + 1]) for r in robots]).astype(int)

    def _columns(self, t: Term) -> np.ndarray:
        """Columns of the full input ``[x; v; f]`` that feed term ``t``."""
        j = self.dofs(t.src)
        return np.concatenate([j, self.n + j, 2 * self.n + j])

    @property
    def has_force_channel(self) -> bool:
        """Whether any measured force reaches ``U`` (``G(s)`` not identically zero)."""
        for t in self.terms:
            m = t.d.shape[1] // 3
            if np.any(t.d[:, 2 * m :]) or np.any(t.b[:, 2 * m :]):
                return True
        return False

    def characteristic_frequencies(self) -> np.ndarray:
        """Magnitudes (rad/s) of the internal poles, the filter cutoff and ``pi / T`` of every delay."""
        pts: list[np.ndarray] = []
        for t in self.terms:
            if t.n_states:
                p = np.linalg.eigvals(t.a)
                pts += [np.abs(p), np.abs(p.imag)]
            if t.delay > 0:
                pts.append(np.array([np.pi / t.delay]))
        if self.velocity_cutoff is not None:
            pts.append(np.array([self.velocity_cutoff]))
        w = np.concatenate(pts) if pts else np.zeros(0)
        return np.unique(w[np.isfinite(w) & (w > 0)])

    # ------------------------------------------------------------------ continuous view
    @cached_property
    def _channel_parts(
        self,
    ) -> tuple[tuple[tuple[float, np.ndarray], ...], tuple[tuple[Term, np.ndarray, np.ndarray], ...]]:
        """The terms as :meth:`channel_transfer` evaluates them: the static ones summed into one
        ``(n, 3n)`` matrix per delay, the dynamic ones with their row and column indices."""
        n = self.n
        static: dict[float, np.ndarray] = {}
        dynamic = []
        for t in self.terms:
            rows, cols = self.dofs(t.dst)[:, None], self._columns(t)[None, :]
            if t.n_states:
                dynamic.append((t, rows, cols))
            else:
                static.setdefault(t.delay, np.zeros((n, 3 * n)))[rows, cols] += t.d
        return tuple(static.items()), tuple(dynamic)

    def channel_transfer(self, s: np.ndarray) -> np.ndarray:
        """Transfer matrix from ``[x; v; f]`` to ``U`` at complex ``s`` (``(F,)``) -> ``(F, n, 3n)``.

        Delays enter exactly as ``exp(-s T)``; the velocity filter multiplies the velocity columns.
        """
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        n = self.n
        static, dynamic = self._channel_parts
        h = np.zeros((s.size, n, 3 * n), dtype=complex)
        for delay, d in static:  # the static terms, summed per delay: D_T exp(-s T)
            h += d if not delay else np.exp(-s * delay)[:, None, None] * d
        for t, rows, cols in dynamic:
            blk = t.block(s)
            if t.delay:
                blk = blk * np.exp(-s * t.delay)[:, None, None]
            h[:, rows, cols] += blk
        if self.velocity_cutoff is not None:
            wc = self.velocity_cutoff
            h[:, :, n : 2 * n] *= (wc / (s + wc))[:, None, None]
        return h

    def transfer(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(C(s), G(s))``, each ``(F, n, n)``, with ``U = -C(s) V + G(s) F`` and ``x = V / s``.

        Parameters
        ----------
        s
            Complex frequencies, shape ``(F,)`` (``s = 0`` gives infinite position terms).
        """
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        hx, hv, hf = split_channels(self.channel_transfer(s))
        return -(hx / s[:, None, None] + hv), hf

    # ------------------------------------------------------------------ realization and sampling
    def realization(self) -> Realization:
        """The whole law as one continuous state-space system with one output group per delay."""
        n = self.n
        wc = self.velocity_cutoff
        nf = n if wc is not None else 0
        ns = nf + sum(t.n_states for t in self.terms)
        delays = np.unique([t.delay for t in self.terms]) if self.terms else np.zeros(1)
        a = np.zeros((ns, ns))
        b = np.zeros((ns, 3 * n))
        c = np.zeros((delays.size, n, ns))
        d = np.zeros((delays.size, n, 3 * n))
        if nf:
            a[:nf, :nf] = -wc * np.eye(n)
            b[:nf, n : 2 * n] = wc * np.eye(n)
        k = nf
        for t in self.terms:
            g = int(np.searchsorted(delays, t.delay))
            rows = self.dofs(t.dst)
            cols = self._columns(t)
            m = cols.size // 3
            # the term's input u_t = P_u u + P_z z (velocity columns from the filter states if any)
            pu = np.zeros((3 * m, 3 * n))
            pu[np.arange(3 * m), cols] = 1.0
            pz = np.zeros((3 * m, ns))
            if nf:
                pu[m : 2 * m] = 0.0
                pz[np.arange(m, 2 * m), cols[m : 2 * m] - n] = 1.0
            sl = slice(k, k + t.n_states)
            a[sl, sl] += t.a
            a[sl] += t.b @ pz
            b[sl] += t.b @ pu
            c[g][rows] += t.d @ pz
            c[g][rows, sl] += t.c
            d[g][rows] += t.d @ pu
            k += t.n_states
        return Realization(a, b, c, d, delays)

    def discretize(self, dt: float) -> DiscreteLaw:
        """The sampled law for a loop of period ``dt`` (see :class:`controllers.discrete.DiscreteLaw`).

        Internal states (filter and terms) are discretized exactly for inputs held over a sample
        (zero-order hold). Every delay must be a whole number of samples: ``T / dt`` within ``1e-9`` of
        an integer, else :class:`GainError` (no silent rounding).
        """
        return DiscreteLaw.from_realization(self.realization(), dt, self.ports)

    def discrete_transfer(self, z: np.ndarray, dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """``(C_d, G_d)`` of the law sampled at ``dt`` (default: the 1 ms loop), at ``z`` (``(F,)``).

        See :meth:`controllers.discrete.DiscreteLaw.transfer`.
        """
        return self.discretize(dt).transfer(z)
