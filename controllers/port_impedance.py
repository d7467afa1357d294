"""The closed-loop teleoperator impedance seen at the robots' ports.

Device dynamics at the ports ``Z_dev V = F + U`` (``U`` the actuator forces) with the law
``U = -C(s) V + G(s) F`` give ``(Z_dev + C) V = (I + G) F``, i.e.

``Z_cl = (I + G)^-1 (Z_dev + C)``.

Without force channels and when no entry mixes different delays the result is a rational matrix
built by exact polynomial arithmetic; otherwise it is evaluated pointwise.
"""

from __future__ import annotations

import numpy as np

from analysis.network import NetworkError, NPort, RationalMatrix
from controllers import polynomials as poly
from controllers.linear import LinearLaw, Term

__all__ = ["close_loop"]


def close_loop(z_dev: NPort, law: LinearLaw) -> NPort:
    """Closed-loop impedance ``F = Z_cl V`` at the port DOFs of ``law``'s robots.

    Parameters
    ----------
    z_dev
        Impedance of the devices at their port DOFs (``M s + B + K / s`` blocks, block diagonal over
        robots), ``n x n`` with ``n = law.n``; may carry batch axes.
    law
        The control law.

    Returns
    -------
    NPort
        Impedance form, ports = ``law.ports``. Rational (exact poles, zeros and delays) when the law
        has no force channel and every entry has a single delay; otherwise a callable network whose
        ``hints`` are the characteristic frequencies of ``z_dev`` and ``law``.

    Raises
    ------
    NetworkError
        ``z_dev`` is not an impedance of the right size.
    """
    if z_dev.form != "impedance":
        raise NetworkError(f"device network must be an impedance, got {z_dev.form}")
    if z_dev.n != law.n:
        raise NetworkError(f"device network has {z_dev.n} DOFs but the law has {law.n}")
    eye = np.eye(law.n)
    force = law.has_force_channel

    def evaluate(s: np.ndarray) -> np.ndarray:
        c, g = law.transfer(s)
        zc = z_dev(s) + c
        return np.linalg.solve(eye + g, zc) if force else zc

    if z_dev.rational is not None and not force:
        rm = _rational(z_dev.rational, law)
        if rm is not None:
            # Values come from the law's one realization (so entries that share a mode share it exactly,
            # and He Z stays exact next to lightly damped poles); the rational entries give the poles,
            # zeros and Laurent coefficients.
            net = NPort.from_rational(rm, ports=law.ports, names=law.names)
            return NPort(
                form=net.form,
                ports=net.ports,
                evaluator=lambda s: evaluate(np.atleast_1d(s)),
                rational=rm,
                names=net.names,
                batch_shape=net.batch_shape,
            )
    hints = np.unique(np.concatenate([z_dev.characteristic_frequencies(), law.characteristic_frequencies()]))

    return NPort.from_callable(
        evaluate, law.n, ports=law.ports, names=law.names, batch_shape=z_dev.batch_shape, hints=hints
    )


def _entry_system(
    law: LinearLaw, t: Term, i: int, j: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """SISO realization of term ``t``'s contribution to ``C[i, j]`` (local row ``i``, source DOF ``j``).

    Input ``V_j``, output ``-U_i``; states: the position integrator ``x_j``, the velocity filter state
    (when the law has one) and the term's states.
    """
    m = t.d.shape[1] // 3
    ns = t.n_states
    wc = law.velocity_cutoff
    nf = 0 if wc is None else 1
    k = 1 + nf + ns
    a = np.zeros((k, k))
    b = np.zeros(k)
    c = np.zeros(k)
    b[0] = 1.0
    zs = slice(1 + nf, k)
    a[zs, zs] = t.a
    a[zs, 0] = t.b[:, j]
    c[0] = -t.d[i, j]
    c[zs] = -t.c[i]
    if nf:
        a[1, 1], b[1] = -wc, wc
        a[zs, 1] = t.b[:, m + j]
        c[1] = -t.d[i, m + j]
        d = 0.0
    else:
        b[zs] = t.b[:, m + j]
        d = -float(t.d[i, m + j])
    return a, b, c, d


def _law_entries(law: LinearLaw) -> dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray, float]]]:
    """Rational contributions ``(num, den, delay)`` of every term to each entry of ``C(s)``.

    Static terms are written down directly, ``-(K_x + K_v s) / s`` (times ``w_c / (s + w_c)`` on the
    velocity part when the law filters velocities); dynamic terms go through a minimal realization of
    each entry.
    """
    out: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray, float]]] = {}
    wc = law.velocity_cutoff
    for t in law.terms:
        m = t.d.shape[1] // 3
        rows = law.dofs(t.dst)
        cols = law.dofs(t.src)
        if t.n_states:
            # one denominator per term: det(sI - a_entry) = s (s + w_c)^nf det(sI - a_term) for every entry
            den_t, err_t = poly.charpoly(_entry_system(law, t, 0, 0)[0])
        for i, r in enumerate(rows):
            for j, q in enumerate(cols):
                if t.n_states:
                    den = den_t
                    num = poly.siso_numerator(*_entry_system(law, t, i, j), den_t, err_t)
                else:
                    kx, kv = t.d[i, j], t.d[i, m + j]
                    if wc is None:
                        num, den = np.array([-kv, -kx]), np.array([1.0, 0.0])
                    else:
                        num = -(kx * np.array([1.0, wc]) + kv * wc * np.array([1.0, 0.0]))
                        den = np.array([1.0, wc, 0.0])
                if not np.any(num):
                    continue
                out.setdefault((int(r), int(q)), []).append(poly.monic(*poly.cancel_s(num, den)) + (t.delay,))
    return out


def _rational(zr: RationalMatrix, law: LinearLaw) -> RationalMatrix | None:
    """``Z_dev + C`` as a rational matrix, or ``None`` when an entry mixes different delays."""
    n = law.n
    contrib = _law_entries(law)
    entries: list[list[tuple[np.ndarray, np.ndarray]]] = []
    delay = np.zeros(zr.batch_shape + (n, n))
    for i in range(n):
        row = []
        for j in range(n):
            nz, dz = zr.num[..., i, j, :], zr.den[..., i, j, :]
            parts = [(nz, dz, zr.delay[..., i, j])] if np.any(nz) else []
            parts += [(a, b, np.asarray(t)) for a, b, t in contrib.get((i, j), [])]
            if not parts:
                row.append((np.zeros(1), np.ones(1)))
                continue
            delays = np.stack([np.broadcast_to(p[2], zr.batch_shape) for p in parts])
            if np.any(delays != delays[:1]):
                return None
            num, den = parts[0][0], parts[0][1]
            for a, b, _ in parts[1:]:
                num, den = poly.rational_add(num, den, a, b)
            num, den = poly.monic(*poly.cancel_s(num, den))
            row.append((num, den))
            delay[..., i, j] = delays[0]
        entries.append(row)
    k = max(max(e[0].shape[-1], e[1].shape[-1]) for r in entries for e in r)
    shape = zr.batch_shape + (n, n, k)
    num_all = np.zeros(shape)
    den_all = np.zeros(shape)
    for i, r in enumerate(entries):
        for j, (a, b) in enumerate(r):
            num_all[..., i, j, :] = poly.pad(a, k)
            den_all[..., i, j, :] = poly.pad(b, k)
    return RationalMatrix(num_all, den_all, delay)
