"""Pole and residue conditions shared by the criteria.

A criterion that knows the network exactly (rational entries, or a state-space model turned
into rational entries) checks

* no poles in the open right half-plane (after pole-zero cancellation);
* every imaginary-axis pole -- ``s = 0`` and ``s = infinity`` included -- simple in every entry;
* a condition on the residue matrix there: Hermitian positive semidefinite for passivity, or
  Hermitian positive semidefinite *after symmetrization* for the absolute-stability criteria
  (:func:`symmetrized_residue`).

Residue tests use :data:`RTOL_RESIDUE` relative to ``||K||_F`` (residues of entries whose
multiple poles cancel are accurate to about 1e-8 only), both for the Hermitian residual
``||K - K^H||_F`` and for the smallest eigenvalue of ``He K``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from analysis.criteria.frequency_sweep import NOISE_EVALUATED, NOISE_EXACT, default_grid
from analysis.immittance import hermitian_part
from analysis.laurent import ReducedMatrix, exact_values, from_statespace
from analysis.network import NetworkError, NPort, RationalMatrix

__all__ = [
    "RTOL_RESIDUE",
    "Exact",
    "AxisPole",
    "exact_model",
    "prepare",
    "evaluator",
    "Setup",
    "setup",
    "limit_matrices",
    "check_psd",
    "symmetrized_residue",
    "block_norms",
    "block_similarity",
    "coupling_components",
    "spanning_tree",
]

RTOL_RESIDUE = 1e-7
"""Relative tolerance of the residue tests (Hermitian residual and smallest eigenvalue)."""


@dataclass(frozen=True)
class AxisPole:
    """An imaginary-axis pole (or ``s = infinity``) with the behaviour of every entry there.

    Attributes
    ----------
    s
        The pole (``complex('inf')`` stands for infinity).
    omega
        ``|Im s|`` (``inf`` for infinity).
    label
        ``"s=0"``, ``"s=j5"``, ``"s=inf"``.
    orders
        Pole order of every entry (negative: a zero; ``-inf``: identically zero entry).
    residue
        Residue matrix (leading coefficient of the entries with a simple pole, 0 elsewhere); at
        infinity the coefficient of ``s`` of the polynomial part.
    allowance
        What rounding the coefficients alone can change in ``residue`` (Frobenius norm): the
        residue tests do not resolve anything smaller (:func:`_rounding_allowance`).
    """

    s: complex
    omega: float
    label: str
    orders: np.ndarray
    residue: np.ndarray
    allowance: float = 0.0


@dataclass(frozen=True)
class Exact:
    """Exact pole information of a network: the reduced matrix and its poles."""

    reduced: ReducedMatrix
    rhp: np.ndarray
    axis: tuple[AxisPole, ...]
    has_delay: bool

    def freqs(self) -> np.ndarray:
        """Magnitudes of the reduced poles and zeros (rad/s), for grid design."""
        p, _ = self.reduced.poles()
        z = self.reduced.zeros()
        w = np.abs(np.concatenate([p, z, 1j * p.imag, 1j * z.imag]))
        return w[np.isfinite(w) & (w > 0)]


def _label(s: complex) -> str:
    return "s=0" if s == 0 else f"s=j{s.imag:.6g}"


def exact_model(net: NPort) -> Exact | None:
    """Pole information of ``net``, or None when it has none (callable, sampled, converted)."""
    if net.batch_shape:
        raise NetworkError("the criteria take one parameter set; index the batch first")
    if net.rational is not None:
        rm = net.rational
    elif net.statespace is not None:
        ss = net.statespace
        rm = from_statespace(ss.a, ss.b, ss.c, ss.d)
    else:
        return None
    red = ReducedMatrix(rm)
    axis = []
    poles, _ = red.poles()
    for s in red.imaginary_axis_poles():
        if s.imag < 0:
            continue
        o, _ = red.leading(s)
        res, rounding = _contour_residue(net, s, poles)
        allow = _rounding_allowance(rm, s, o) + rounding
        axis.append(AxisPole(s, abs(s.imag), _label(s), o, np.where(o >= 2, 0j, res), allow))
    has_delay = bool(np.any(red.delay != 0))
    if not has_delay:
        o, c = red.leading_at_infinity()
        axis.append(AxisPole(complex(np.inf), np.inf, "s=inf", o, np.where(o == 1, c, 0.0).astype(complex)))
    return Exact(red, red.rhp_poles(), tuple(axis), has_delay)


_CONTOUR_POINTS = 64


def _contour_residue(net: NPort, p: complex, poles: np.ndarray) -> tuple[np.ndarray, float]:
    """Residue matrix at ``p`` by the trapezoidal rule on a circle, from the network's own values.

    ``(1 / 2 pi j) oint M(s) ds`` over ``|s - p| = r``, ``r`` at most 0.3 times the distance
    ``d`` to the next pole (the rule converges like ``0.3 ** points``) and at most
    ``1e-5 max(|p|, d)`` (the rounding of the sum scales with the regular part, the residue with
    ``1 / r``). Unlike the leading Laurent coefficient of each entry's computed roots, it does
    not depend on where rounding put the pole nor on whether a near pole-zero pair of one entry
    was taken to cancel (an entry whose residue is small but not zero keeps it, so a rank-one
    residue stays positive semidefinite). Rational entries are evaluated exactly
    (:func:`analysis.laurent.exact_values`), others by the network. Returns the residue and the
    rounding of the sum (``~ eps r max ||M||`` on the circle, Frobenius), which the residue tests
    add to their allowance.
    """
    others = poles[np.abs(poles - p) > 1e-9 * max(1.0, abs(p))]
    d = float(np.min(np.abs(others - p))) if others.size else max(1.0, abs(p))
    r = min(0.3 * d, 1e-5 * max(abs(p), d))  # small: the pole part dominates the rounding of the sum
    ring = r * np.exp(2j * np.pi * (np.arange(_CONTOUR_POINTS) + 0.5) / _CONTOUR_POINTS)
    with np.errstate(all="ignore"):
        vals = net(p + ring) if net.rational is None else exact_values(net.rational, p + ring)
    terms = ring[:, None, None] * vals
    rounding = 4.0 * _CONTOUR_POINTS * np.finfo(float).eps * float(np.max(np.abs(terms)))
    return np.mean(terms, axis=0), rounding * net.n


def _rounding_allowance(rm: RationalMatrix, p: complex, orders: np.ndarray) -> float:
    """How much rounding the coefficients can move the residues at the simple pole ``p``.

    Per entry ``n / d`` whose ``d`` vanishes at ``p``: ``8 u k sum_i |n_i| |p|^i / |d'(p)|`` (``u`` the unit
    roundoff, ``k`` the degree): a coefficient rounded by ``u`` changes ``n(p)`` by up to
    ``u sum |n_i||p|^i``, which cancellation in ``n(p)`` does not reduce. A lossless mesh with
    masses from 1e-3 to 1e3 kg has residues at its top resonance that its own coefficients fix
    only to about 1e-7 relative.
    """
    if rm.has_delay:
        return 0.0
    u = np.finfo(float).eps / 2
    out = np.zeros(orders.shape)
    mag = abs(p)
    for i, j in np.argwhere(orders < 2):
        num = np.trim_zeros(rm.num[i, j], "f")
        den = np.trim_zeros(rm.den[i, j], "f")
        if num.size == 0 or den.size < 2:
            continue
        dsize = float(np.sum(np.abs(den) * mag ** np.arange(den.size - 1, -1, -1)))
        if abs(np.polyval(den, p)) > 1e-6 * dsize:
            continue  # no pole of this entry here (an apparent cancellation keeps its allowance)
        dp = abs(np.polyval(np.polyder(den), p))
        if dp == 0:
            continue
        pw = mag ** np.arange(num.size - 1, -1, -1)
        out[i, j] = 8.0 * u * den.size * float(np.sum(np.abs(num) * pw)) / dp
    return float(np.linalg.norm(out))


_PREPARED: list[tuple[NPort, NPort, Exact | None]] = []
"""The last few networks :func:`prepare` was given (held, compared by identity) with its answer: the
criteria of one analysis prepare the same network one after the other."""


def prepare(net: NPort) -> tuple[NPort, Exact | None]:
    """Immittance form of ``net`` (scattering is converted to impedance) and its pole information.

    Networks are immutable, so the answer for the same object is reused (the last four kept).
    """
    for given, conv, exact in _PREPARED:
        if given is net:
            return conv, exact
    conv = net.to("impedance") if net.form == "scattering" else net
    exact = exact_model(conv)
    _PREPARED.insert(0, (net, conv, exact))
    del _PREPARED[4:]
    return conv, exact


def evaluator(net: NPort, exact: Exact | None) -> Callable[[np.ndarray], np.ndarray]:
    """``omega -> M(j omega)``: the network's own values when it is rational (its coefficients, or
    the realization it was built from), the reduced zero-pole-gain form of a state-space network.

    The reduced form drops a near pole-zero pair of an entry as a cancellation, which changes its
    values next to that pole by ``(p - z) / (s - p)``: close to a lightly damped resonance shared
    by other entries, ``He M`` then loses its sign there.

    The last evaluation is remembered, so that a criterion that looks at the grid before sweeping
    it does not evaluate it twice.
    """
    last: list[tuple[np.ndarray, np.ndarray]] = []

    def ev(w: np.ndarray) -> np.ndarray:
        w = np.asarray(w, dtype=float)
        if last and last[0][0].shape == w.shape and np.array_equal(last[0][0], w):
            return last[0][1]
        if exact is None or net.rational is None:
            m = net(1j * w) if exact is None else exact.reduced(1j * w)
        else:
            with np.errstate(all="ignore"):
                m = net(1j * w)
            bad = ~np.all(np.isfinite(m), axis=(-1, -2))
            if bad.any():  # exactly on a pole: the reduced form, as before
                m[bad] = exact.reduced(1j * np.atleast_1d(w)[bad])
        last[:] = [(w.copy(), m)]
        return m

    return ev


@dataclass(frozen=True)
class Setup:
    """What every criterion starts from.

    Attributes
    ----------
    net
        The network in an immittance form (scattering converted to impedance).
    exact
        Its pole information, or None.
    ev
        ``omega -> M(j omega)`` (reduced zero-pole-gain form when exact).
    grid
        Sweep frequencies (rad/s).
    noise
        Rounding-noise floor of the evaluation (:data:`~analysis.criteria.frequency_sweep.NOISE_EXACT` or
        :data:`~analysis.criteria.frequency_sweep.NOISE_EVALUATED`), away from poles; :meth:`noise_at`
        adds the growth next to them.
    refine
        Whether minima may be refined between grid points (not for sampled data).
    """

    net: NPort
    exact: Exact | None
    ev: Callable[[np.ndarray], np.ndarray]
    grid: np.ndarray
    noise: float
    refine: bool

    def noise_at(self, omega: np.ndarray | float) -> np.ndarray | float:
        """The rounding floor at ``omega`` (relative to ``||M||_F``): :attr:`noise` plus ``eps_mach``
        times the pole condition ``kappa(omega)`` (:meth:`analysis.network.NPort.pole_condition`),
        the growth of the values' rounding next to a lightly damped or lossless pole."""
        k = self.noise + np.finfo(float).eps * self.net.pole_condition(omega)
        return k if np.ndim(omega) else float(k[0])


def setup(net: NPort, grid: np.ndarray | None) -> Setup:
    """Prepare ``net`` for a criterion: form, pole information, evaluator, grid, noise floor."""
    net, exact = prepare(net)
    if grid is None:
        w = default_grid(net, exact.freqs() if exact is not None else None)
    else:
        w = np.asarray(grid, dtype=float)
    noise = NOISE_EXACT if exact is not None else NOISE_EVALUATED
    return Setup(net, exact, evaluator(net, exact), w, noise, not net.is_sampled)


def check_psd(k: np.ndarray, allowance: float = 0.0) -> tuple[bool, float, float]:
    """Is ``k`` Hermitian positive semidefinite (to :data:`RTOL_RESIDUE` relative, or to the
    rounding ``allowance`` of the data when that is larger)?

    Returns
    -------
    (ok, min_eig, herm_residual)
        ``min_eig`` is the smallest eigenvalue of ``He k``; ``herm_residual`` is
        ``||k - k^H||_F / ||k||_F``.
    """
    scale = float(np.linalg.norm(k))
    if scale == 0.0:
        return True, 0.0, 0.0
    herm = float(np.linalg.norm(k - k.conj().T)) / scale
    lam = float(np.linalg.eigvalsh(hermitian_part(k))[0])
    tol = max(RTOL_RESIDUE, allowance / scale)
    return bool(herm <= tol and lam >= -tol * scale), lam, herm


def block_norms(m: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Frobenius norms of the port blocks of ``m`` (``(..., n, n)`` -> ``(..., p, p)``)."""
    p = offsets.size - 1
    out = np.zeros(m.shape[:-2] + (p, p))
    for k in range(p):
        for ll in range(p):
            blk = m[..., offsets[k] : offsets[k + 1], offsets[ll] : offsets[ll + 1]]
            out[..., k, ll] = np.sqrt(np.sum(np.abs(blk) ** 2, axis=(-2, -1)))
    return out


def coupling_components(coupled: np.ndarray) -> np.ndarray:
    """Strongly connected components of the directed port-coupling graph.

    ``coupled[k, l]`` is True when block ``Z_kl`` is not identically zero. Blocks between
    different components can be ordered block-triangular, so they do not enter ``det(Z + T)``
    for block-diagonal ``T`` and the symmetrized matrix has zero blocks there.

    Returns
    -------
    numpy.ndarray
        Component label of every port (``(p,)`` ints).
    """
    p = coupled.shape[0]
    reach = coupled.astype(bool) | np.eye(p, dtype=bool)
    for _ in range(max(p.bit_length(), 1)):
        reach = reach | ((reach.astype(int) @ reach.astype(int)) > 0)
    same = reach & reach.T
    return np.argmax(same, axis=1)


def spanning_tree(weights: np.ndarray) -> list[tuple[int, int]]:
    """Edges ``(parent, child)`` of a maximum-weight spanning forest of the port graph (Prim), in tree order.

    ``weights[k, l]`` is the coupling strength between ports ``k`` and ``l`` (0: no edge).
    """
    p = weights.shape[0]
    w = np.maximum(weights, weights.T)
    seen = np.zeros(p, bool)
    edges: list[tuple[int, int]] = []
    for root in range(p):
        if seen[root]:
            continue
        seen[root] = True
        while True:
            cand = np.where(seen[:, None] & ~seen[None, :], w, 0.0)
            k, ll = np.unravel_index(int(np.argmax(cand)), cand.shape)
            if cand[k, ll] <= 0.0:
                break
            seen[ll] = True
            edges.append((int(k), int(ll)))
    return edges


_ONE_SIDED = 1e-13
"""A coupling block smaller than this fraction of its partner counts as zero (one-sided coupling)."""


def _subtree(edges: list[tuple[int, int]], root: int) -> set[int]:
    out, todo = {root}, [root]
    while todo:
        k = todo.pop()
        for parent, child in edges:
            if parent == k and child not in out:
                out.add(child)
                todo.append(child)
    return out


def block_similarity(
    m: np.ndarray, ports: tuple[int, ...], edges: list[tuple[int, int]]
) -> tuple[np.ndarray, np.ndarray]:
    """Block-scalar similarity ``D = diag(d_k I_{m_k})`` that best symmetrizes ``m`` along ``edges``.

    For every tree edge ``(k, l)`` the ratio ``rho = (d_k / d_l)^2`` solves
    ``rho M_kl = M_lk^T`` in the least-squares sense (from the larger of the two blocks).
    A one-sided edge (one block zero, the other not) is the limit ``rho -> 0`` or ``infinity``:
    the network is block-triangular across that tree edge, ``det(M + T)`` factors, and the
    symmetrized matrix has zero blocks across the cut -- provided every block across the cut
    vanishes in the same direction; otherwise the result is NaN there (not symmetrizable).

    Parameters
    ----------
    m
        Stacked matrices ``(..., n, n)``.
    ports
        Block sizes.
    edges
        ``(parent, child)`` pairs from :func:`spanning_tree`.

    Returns
    -------
    (m_sym, d)
        ``D m D^-1`` and the per-DOF scalings ``(..., n)``.
    """
    offsets = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    p = len(ports)
    d = np.ones(m.shape[:-2] + (p,), complex)
    cuts = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for k, ll in edges:
            a = m[..., offsets[k] : offsets[k + 1], offsets[ll] : offsets[ll + 1]]
            b = np.swapaxes(m[..., offsets[ll] : offsets[ll + 1], offsets[k] : offsets[k + 1]], -1, -2)
            na = np.sum(np.abs(a) ** 2, axis=(-2, -1))
            nb = np.sum(np.abs(b) ** 2, axis=(-2, -1))
            big = np.maximum(na, nb)
            one = (np.minimum(na, nb) <= _ONE_SIDED**2 * big) & (big > 0)
            inner = np.sum(np.conj(a) * b, axis=(-2, -1))
            # rho = <a, b> / |a|^2 if |a| >= |b| else |b|^2 / <b, a>; no coupling: rho = 1
            rho = np.where(na >= nb, inner / na, nb / np.conj(inner))
            rho = np.where((big == 0) | one, 1.0, rho)
            rho = np.where(np.isfinite(rho) & (rho != 0), rho, np.nan)
            d[..., ll] = d[..., k] / np.sqrt(rho)
            if np.any(one):
                cuts.append((ll, one))
        dd = np.repeat(d, np.diff(offsets), axis=-1)
        out = dd[..., :, None] * m / dd[..., None, :]
    for ll, one in cuts:
        inside = np.zeros(offsets[-1], bool)
        for k in _subtree(edges, ll):
            inside[offsets[k] : offsets[k + 1]] = True
        up = np.linalg.norm(m[..., inside, :][..., :, ~inside], axis=(-2, -1))
        down = np.linalg.norm(m[..., ~inside, :][..., :, inside], axis=(-2, -1))
        big = np.maximum(up, down)
        consistent = np.minimum(up, down) <= _ONE_SIDED * big
        cross = inside[:, None] ^ inside[None, :]
        out = np.where((one & consistent)[..., None, None] & cross, 0.0, out)
        out = np.where((one & ~consistent)[..., None, None], np.nan, out)
    return out, dd


def symmetrized_residue(pole: AxisPole, ports: tuple[int, ...]) -> tuple[np.ndarray | None, str]:
    """The residue of the block-scalar symmetrization ``Z' = D Z D^-1`` at an imaginary-axis pole.

    Near the pole ``Z ~ K / (s - p)`` (entries simple). The symmetrizing ratios there are those of
    ``K``: a block pair with both residue blocks non-zero gets the ratio from ``K``; a pair with
    both zero does not couple the residue; a pair with only ``K_kl`` non-zero is consistent only
    when the opposite block ``Z_lk`` vanishes at the pole (then the product ``Z_kl Z_lk`` has no
    pole and the symmetrized residue block is zero), otherwise ``Z'`` has a branch point there
    and no symmetric residue exists.

    Returns
    -------
    (K', reason)
        ``K'`` (``(n, n)``), or None with a sentence saying why.
    """
    k = pole.residue.copy()
    offsets = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    p = len(ports)
    norms = block_norms(k, offsets)
    tol = RTOL_RESIDUE * max(float(np.linalg.norm(k)), np.finfo(float).tiny)
    for a in range(p):
        for b in range(p):
            if a == b or norms[a, b] <= tol or norms[b, a] > tol:
                continue
            opposite = pole.orders[offsets[b] : offsets[b + 1], offsets[a] : offsets[a + 1]]
            if np.all(opposite < 0):
                k[offsets[a] : offsets[a + 1], offsets[b] : offsets[b + 1]] = 0.0
            else:
                return None, (
                    f"at {pole.label} the residue couples port {a} to port {b} but not back, while "
                    f"the opposite entries do not vanish there: no symmetric residue exists"
                )
    norms = block_norms(k, offsets)
    w = np.where(norms > tol, norms, 0.0)
    ks, _ = block_similarity(k, ports, spanning_tree(w))
    res = float(np.linalg.norm(ks - ks.T)) / max(float(np.linalg.norm(ks)), np.finfo(float).tiny)
    if not np.isfinite(res) or res > RTOL_RESIDUE:
        return None, f"the residue at {pole.label} is not symmetrizable by a block-scalar similarity"
    return 0.5 * (ks + ks.T), ""


def limit_matrices(exact: Exact) -> list[tuple[float, np.ndarray]]:
    """Constant terms of the expansions at ``s = 0`` and ``s = infinity``.

    Where the residue there is Hermitian, ``He M(j omega)`` tends to ``He`` of these constants:
    the Laurent coefficient of ``s^0`` at the origin, and the constant of the polynomial part at
    infinity (the proper remainder vanishes). Empty for networks with delays.

    Returns
    -------
    list of (omega, constant)
        ``omega`` is 0 and ``inf``.
    """
    if exact.has_delay:
        return []
    red = exact.reduced
    _, c0 = red.laurent_at_zero(0)
    return [(0.0, c0[-1]), (np.inf, red.polynomial_part()[0])]
