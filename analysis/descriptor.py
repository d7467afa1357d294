"""Descriptor realizations of networks and terminations, and closed-loop poles.

A rational matrix is realized entry by entry: the strictly proper part of each entry by a
controller-form (companion) realization, the polynomial part by a nilpotent chain
(``P(s) = sum_k P_k s^k = C (s N - I)^-1 B`` with ``-C N^k B = P_k``), the constant part as the
feedthrough. That realization is not minimal (an entry pole shared by several entries, common
factors of a numerator and its denominator): its extra modes are fixed modes of any feedback
loop and would show up as spurious closed-loop poles at entry poles. Instead of filtering
eigenvalues that happen to coincide with entry poles, the finite part and the nilpotent part
are each reduced to a minimal realization (orthogonal block-Krylov bases of the controllable and
then the observable subspace), which removes exactly those decoupling modes and keeps a true
closed-loop pole that sits at an entry pole. State-space networks are used as given (their
states are physical).

The closed loop of a network with terminations ``F_k = -T_k(s) V_k`` (impedance-form
``T_k``) is the Rosenbrock pencil in the unknowns ``(x_net, x_term, u, y, v_T, f_T)``: both
descriptor systems plus, per DOF, the two algebraic relations that tie the network's input and
output (flow, effort or wave variables by the network's form) to the termination's velocity and
force. Its finite generalized eigenvalues are the closed-loop poles.

Networks with delays have no finite realization; for them :func:`rhp_zeros_by_winding` counts the
right-half-plane zeros of a return difference by the argument principle (a numerical result).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from analysis.network import NetworkError, NPort, RationalMatrix, StateSpaceMatrix
from analysis.polymatrix import strip_leading_zeros

__all__ = [
    "Descriptor",
    "descriptor_from_rational",
    "descriptor_from_statespace",
    "descriptor_of",
    "termination_descriptor",
    "dof_roles",
    "closed_loop_pencil",
    "finite_eigenvalues",
    "finite_eigenvalues_batch",
    "closed_loop_poles",
    "unit_damper_poles",
    "network_poles",
    "return_difference",
    "rhp_zeros_by_winding",
]

TerminationSpec = NPort | float | int | dict | Sequence


@dataclass(frozen=True)
class Descriptor:
    """``E x' = A x + B u``, ``y = C x + D u`` (``E`` may be singular)."""

    e: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @property
    def nx(self) -> int:
        return self.a.shape[0]

    def __call__(self, s: np.ndarray) -> np.ndarray:
        """Transfer matrix at complex ``s`` (shape ``(F,)``) -> ``(F, ny, nu)``."""
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        if self.nx == 0:
            return np.broadcast_to(self.d.astype(complex), (s.size,) + self.d.shape).copy()
        pencil = s[:, None, None] * self.e - self.a
        x = np.linalg.solve(pencil, np.broadcast_to(self.b, (s.size,) + self.b.shape))
        return self.c @ x + self.d

    def poles(self) -> np.ndarray:
        """Finite generalized eigenvalues of ``(A, E)``."""
        return finite_eigenvalues(self.a, self.e)


def _orth(m: np.ndarray, atol: float) -> np.ndarray:
    if m.size == 0:
        return np.zeros((m.shape[0], 0))
    u, sv, _ = np.linalg.svd(m, full_matrices=False)
    return u[:, sv > atol]


def _krylov_basis(a: np.ndarray, b: np.ndarray, tol: float) -> np.ndarray:
    """Orthonormal basis of ``span{B, A B, A^2 B, ...}``."""
    nx = a.shape[0]
    nb = max(np.linalg.norm(b, 2), 1e-300) if b.size else 1.0
    na = max(np.linalg.norm(a, 2), nb, 1e-300)
    q = _orth(b, tol * nb)
    new = q
    while new.shape[1] and q.shape[1] < nx:
        w = a @ new
        for _ in range(2):
            w = w - q @ (q.T @ w)
        new = _orth(w, tol * na)
        q = np.hstack([q, new])
    return q


def _minimal(a: np.ndarray, b: np.ndarray, c: np.ndarray, tol: float) -> tuple[np.ndarray, ...]:
    """Remove uncontrollable, then unobservable modes (orthogonal projections)."""
    if a.shape[0] == 0:
        return a, b, c
    q = _krylov_basis(a, b, tol)
    a, b, c = q.T @ a @ q, q.T @ b, c @ q
    if a.shape[0] == 0:
        return a, b, c
    q = _krylov_basis(a.T, c.T, tol)
    return q.T @ a @ q, q.T @ b, c @ q


def _entry_parts(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split ``num/den`` into ``(poly, rem, den_monic)``: polynomial part and strictly proper remainder."""
    nn = strip_leading_zeros(np.asarray(num, dtype=float))
    dd = strip_leading_zeros(np.asarray(den, dtype=float))
    if nn.size == 0:
        return np.zeros(1), np.zeros(1), np.ones(1)
    lead = dd[0]
    dd = dd / lead
    nn = nn / lead
    if dd.size == 1:
        return nn, np.zeros(1), dd
    quo, rem = np.polydiv(nn, dd)
    return np.atleast_1d(quo), np.atleast_1d(rem), dd


def _frequency_scale(den: np.ndarray) -> float:
    """A power of two near the geometric mean of the non-zero roots of a monic ``den``.

    Realizing ``n(s)/d(s)`` in ``sigma = s / w0`` puts those roots near the unit circle, so the
    companion matrix has entries of order one instead of spanning the roots' powers (exact:
    scaling by a power of two rounds nothing).
    """
    nz = np.flatnonzero(den[1:])
    if nz.size == 0:
        return 1.0
    last = int(nz[-1]) + 1  # index of the lowest non-zero coefficient: den = s^z q(s), q(0) = den[last]
    gm = abs(float(den[last])) ** (1.0 / last)
    return float(2.0 ** np.round(np.log2(gm))) if gm > 0 and np.isfinite(gm) else 1.0


def _controller_block(den: np.ndarray, rems: np.ndarray, col: int, n: int) -> tuple[np.ndarray, ...]:
    """Balanced controller-form realization of the column ``rems[i] / den`` (input ``col``).

    ``rems`` is ``(n, k)``: the strictly proper numerators of the column's entries over the monic
    ``den`` of degree ``k``. The companion matrix is built in ``sigma = s / w0``
    (:func:`_frequency_scale`) and diagonally balanced; the realization is controllable.
    """
    k = den.size - 1
    w0 = _frequency_scale(den)
    pw = w0 ** -np.arange(1, k + 1)
    comp = np.zeros((k, k))
    comp[0, :] = -den[1:] * pw
    comp[1:, :-1] = np.eye(k - 1)
    bb = np.zeros((k, n))
    bb[0, col] = 1.0
    cc = rems * pw[None, :]
    a, c = w0 * comp, w0 * cc
    _, (sc, _) = sla.matrix_balance(a, permute=False, separate=True)
    return a * (1.0 / sc)[:, None] * sc[None, :], bb / sc[:, None], c * sc[None, :]


def descriptor_from_rational(rm: RationalMatrix, *, minimal: bool = True, tol: float = 1e-10) -> Descriptor:
    """Descriptor realization of a delay-free rational matrix (one parameter set).

    The strictly proper part is realized column by column: entries of one column that share a
    denominator share one controller-form block (a pole common to a whole column is realized
    once, not once per entry), each block frequency-scaled and balanced
    (:func:`_controller_block`); the polynomial part by nilpotent chains.

    Parameters
    ----------
    rm
        The rational matrix (``batch_shape == ()``, no delays).
    minimal
        Reduce the finite and the nilpotent (polynomial) parts to minimal realizations.
    tol
        Relative rank tolerance of the reduction.
    """
    if rm.batch_shape:
        raise NetworkError("a realization needs a single parameter set (batch_shape == ())")
    if rm.has_delay:
        raise NetworkError("a network with delays has no finite-dimensional realization")
    n = rm.n
    fa, fb, fc = [], [], []  # finite blocks, one per (column, denominator)
    na_, nb_, nc_ = [], [], []  # per-entry nilpotent chains
    dmat = np.zeros((n, n))
    for j in range(n):
        groups: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        for i in range(n):
            poly, rem, den = _entry_parts(rm.num[i, j], rm.den[i, j])
            dmat[i, j] = poly[-1]
            k = den.size - 1
            if k > 0 and np.any(rem != 0):
                key = den.tobytes()
                if key not in groups:
                    groups[key] = (den, np.zeros((n, k)))
                r = groups[key][1][i]
                r[k - min(rem.size, k) :] = rem[-k:]
            m = poly.size - 1  # polynomial degree
            if m > 0 and np.any(poly[:-1] != 0):
                q_k = poly[::-1]  # q_0 .. q_m
                nil = np.diag(np.ones(m), -1)  # (m+1) x (m+1), N e_i = e_{i+1}
                bb = np.zeros((m + 1, n))
                bb[0, j] = 1.0
                cc = np.zeros((n, m + 1))
                cc[i, 1:] = -q_k[1:]
                na_.append(nil)
                nb_.append(bb)
                nc_.append(cc)
        for den, rems in groups.values():
            a, b, c = _controller_block(den, rems, j, n)
            fa.append(a)
            fb.append(b)
            fc.append(c)
    af = sla.block_diag(*fa) if fa else np.zeros((0, 0))
    bf = np.vstack(fb) if fb else np.zeros((0, n))
    cf = np.hstack(fc) if fc else np.zeros((n, 0))
    an = sla.block_diag(*na_) if na_ else np.zeros((0, 0))
    bn = np.vstack(nb_) if nb_ else np.zeros((0, n))
    cn = np.hstack(nc_) if nc_ else np.zeros((n, 0))
    if minimal:
        af, bf, cf = _minimal(af, bf, cf, tol)
        an, bn, cn = _minimal(an, bn, cn, tol)
    nf, nn = af.shape[0], an.shape[0]
    e = sla.block_diag(np.eye(nf), an) if nf + nn else np.zeros((0, 0))
    a = sla.block_diag(af, np.eye(nn)) if nf + nn else np.zeros((0, 0))
    return Descriptor(e, a, np.vstack([bf, bn]), np.hstack([cf, cn]), dmat)


def descriptor_from_statespace(ss: StateSpaceMatrix) -> Descriptor:
    """``E = I`` descriptor of a state-space network (states kept as given)."""
    nx = ss.a.shape[0]
    return Descriptor(np.eye(nx), ss.a, ss.b, ss.c, ss.d)


def descriptor_of(net: NPort) -> Descriptor:
    """Exact descriptor realization of a network that carries a rational or state-space description."""
    if net.batch_shape:
        raise NetworkError("closed-loop poles need a single parameter set (batch_shape == ())")
    if net.statespace is not None:
        return descriptor_from_statespace(net.statespace)
    if net.rational is not None:
        return descriptor_from_rational(net.rational)
    raise NetworkError("closed-loop poles need a rational or state-space network (callable/sampled given)")


def network_poles(net: NPort, *, system: Descriptor | None = None) -> np.ndarray | None:
    """Poles of the network's transfer matrix (minimal realization) or ``None`` when unknown.

    For a network with delays: the entry poles of its rational part.
    """
    if net.batch_shape:
        raise NetworkError("poles need a single parameter set")
    if net.statespace is not None:
        return net.statespace.poles()
    if net.rational is None:
        return None
    if net.rational.has_delay:
        return net.rational.poles()
    return (descriptor_from_rational(net.rational) if system is None else system).poles()


def termination_descriptor(spec: TerminationSpec, m: int) -> tuple[Descriptor, bool]:
    """Realize one port's termination.

    Parameters
    ----------
    spec
        An :class:`NPort` (impedance or admittance form, rational or state-space, ``m x m``),
        a :class:`Descriptor` (impedance form, ``m`` inputs and outputs),
        a number (a damper ``b I``), an entry dict / tuple (scalar ports), or an ``m x m`` nested
        list of entries (see :meth:`RationalMatrix.from_entries`) in impedance form.
    m
        The port's DOF count.

    Returns
    -------
    (descriptor, admittance)
        ``admittance`` is true when the descriptor maps force to velocity.
    """
    if isinstance(spec, Descriptor):  # already realized (impedance form)
        if spec.d.shape != (m, m):
            raise NetworkError(f"termination is {spec.d.shape[0]}x{spec.d.shape[1]}, the port has {m} DOFs")
        return spec, False
    if isinstance(spec, NPort):
        if spec.n != m:
            raise NetworkError(f"termination is {spec.n}x{spec.n}, the port has {m} DOFs")
        if spec.form not in ("impedance", "admittance"):
            raise NetworkError("a termination must be given in impedance or admittance form")
        return descriptor_of(spec), spec.form == "admittance"
    if np.isscalar(spec):
        val = float(spec)  # type: ignore[arg-type]
        empty = np.zeros((0, 0))
        return Descriptor(empty, empty, np.zeros((0, m)), np.zeros((m, 0)), val * np.eye(m)), False
    if isinstance(spec, dict) or (isinstance(spec, tuple) and m == 1):
        rm = RationalMatrix.from_entries([[spec]])
    else:
        rm = RationalMatrix.from_entries(spec)  # type: ignore[arg-type]
    if rm.n != m:
        raise NetworkError(f"termination is {rm.n}x{rm.n}, the port has {m} DOFs")
    return descriptor_from_rational(rm), False


def dof_roles(net: NPort) -> np.ndarray:
    """Per DOF: 0 flow input (impedance), 1 effort input (admittance), 2 wave (scattering)."""
    roles = np.zeros(net.n, dtype=int)
    if net.form == "admittance":
        roles[:] = 1
    elif net.form == "hybrid":
        roles[net.effort_dofs()] = 1
    elif net.form == "scattering":
        roles[:] = 2
    return roles


def closed_loop_pencil(
    sys: Descriptor,
    roles: np.ndarray,
    terms: Sequence[tuple[Descriptor, bool]],
    ports: Sequence[int],
    reference: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Rosenbrock pencil ``(A, E)`` of the network ``sys`` closed by the port terminations.

    Unknowns ``(x_net, x_term, u, y, v, f)``: network states, termination states, network input
    and output, and per DOF the termination's velocity ``v`` and force ``f`` (``F = -f``).
    Returns ``(A, E)`` with the closed-loop poles the finite eigenvalues of ``s E - A``.
    """
    n = sys.d.shape[0]
    offs = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    nt = int(sum(dk.nx for dk, _ in terms))
    n1 = sys.nx
    size = n1 + nt + 4 * n
    e_big = np.zeros((size, size))
    k_big = np.zeros((size, size))  # equations: (s E + K) z = 0
    ix1 = slice(0, n1)
    iu = slice(n1 + nt, n1 + nt + n)
    iy = slice(n1 + nt + n, n1 + nt + 2 * n)
    iv = slice(n1 + nt + 2 * n, n1 + nt + 3 * n)
    i_f = slice(n1 + nt + 3 * n, n1 + nt + 4 * n)
    r = 0
    # network: s E1 x1 - A1 x1 - B1 u = 0 ; y - C1 x1 - D1 u = 0
    e_big[r : r + n1, ix1] = sys.e
    k_big[r : r + n1, ix1] = -sys.a
    k_big[r : r + n1, iu] = -sys.b
    r += n1
    k_big[r : r + n, iy] = np.eye(n)
    k_big[r : r + n, ix1] = -sys.c
    k_big[r : r + n, iu] = -sys.d
    r += n
    # terminations: input v (impedance) or f (admittance), output the other one
    col = n1
    for k, (dk, is_adm) in enumerate(terms):
        nx = dk.nx
        lo, hi = offs[k], offs[k + 1]
        rows = slice(r, r + nx)
        cols = slice(col, col + nx)
        e_big[rows, cols] = dk.e
        k_big[rows, cols] = -dk.a
        inp = slice(n1 + nt + (3 if is_adm else 2) * n + lo, n1 + nt + (3 if is_adm else 2) * n + hi)
        out = slice(n1 + nt + (2 if is_adm else 3) * n + lo, n1 + nt + (2 if is_adm else 3) * n + hi)
        k_big[rows, inp] = -dk.b
        r += nx
        col += nx
        orow = slice(r, r + (hi - lo))
        k_big[orow, out] = np.eye(hi - lo)
        k_big[orow, cols] = -dk.c
        k_big[orow, inp] = -dk.d
        r += hi - lo
    # port relations per DOF
    for i in range(n):
        rv, rf = r + i, r + n + i
        u_, y_, v_, f_ = iu.start + i, iy.start + i, iv.start + i, i_f.start + i
        if roles[i] == 0:  # u = V, y = F
            k_big[rv, v_], k_big[rv, u_] = 1.0, -1.0
            k_big[rf, y_], k_big[rf, f_] = 1.0, 1.0
        elif roles[i] == 1:  # u = F, y = V
            k_big[rv, v_], k_big[rv, y_] = 1.0, -1.0
            k_big[rf, u_], k_big[rf, f_] = 1.0, 1.0
        else:  # u = a = F + R V, y = b = F - R V
            k_big[rv, v_], k_big[rv, u_], k_big[rv, y_] = 2.0 * reference, -1.0, 1.0
            k_big[rf, u_], k_big[rf, y_], k_big[rf, f_] = 0.5, 0.5, 1.0
    r += 2 * n
    return -k_big, e_big


def _equilibrate(a: np.ndarray, e: np.ndarray, sweeps: int = 12) -> tuple[np.ndarray, np.ndarray]:
    """Ruiz scaling ``D1 (s E - A) D2`` by powers of two (exact, eigenvalues unchanged).

    Batched over leading axes (``(..., m, m)``; ``e`` broadcasts against ``a``), each pencil scaled
    on its own.
    """
    mag = np.abs(a) + np.abs(e)
    r = np.ones(mag.shape[:-1])
    c = np.ones(mag.shape[:-2] + mag.shape[-1:])
    for _ in range(sweeps):
        m = mag * r[..., :, None] * c[..., None, :]
        rn = np.max(m, axis=-1)
        fr = np.where(rn > 0, 2.0 ** -np.round(np.log2(np.sqrt(np.where(rn > 0, rn, 1.0)))), 1.0)
        r = r * fr
        m = mag * r[..., :, None] * c[..., None, :]
        cn = np.max(m, axis=-2)
        fc = np.where(cn > 0, 2.0 ** -np.round(np.log2(np.sqrt(np.where(cn > 0, cn, 1.0)))), 1.0)
        c = c * fc
        if np.all(fr == 1.0) and np.all(fc == 1.0):
            break  # a fixed point: every further sweep would leave the scaling as it is
    scale = r[..., :, None] * c[..., None, :]
    return a * scale, e * scale


def finite_eigenvalues(a: np.ndarray, e: np.ndarray, *, tol: float = 1e-9) -> np.ndarray:
    """Finite generalized eigenvalues of ``s E - A``.

    The pencil is equilibrated (row and column scaling by powers of two) and both matrices are
    scaled to unit norm; an eigenvalue ``alpha / beta`` is infinite when ``|beta| <= tol |alpha|``.
    A pair with both ``alpha`` and ``beta`` negligible is dropped, unless the pencil is singular
    (``det(s E - A)`` vanishes at random points), which raises :class:`NetworkError`.
    """
    return finite_eigenvalues_batch(a[None], e[None], tol=tol)[0]


def finite_eigenvalues_batch(a: np.ndarray, e: np.ndarray, *, tol: float = 1e-9) -> list[np.ndarray]:
    """:func:`finite_eigenvalues` of a batch of pencils ``(N, m, m)`` (``e`` may be one ``(m, m)``).

    The scaling is batched; the QZ step runs per pencil. Returns one array per pencil.
    """
    a = np.asarray(a, dtype=float)
    e = np.broadcast_to(np.asarray(e, dtype=float), a.shape)
    if a.shape[-1] == 0:
        return [np.zeros(0, complex) for _ in range(a.shape[0])]
    empty = ~np.any(e, axis=(-1, -2))
    a, e = _equilibrate(a, e)
    na = np.maximum(np.max(np.sum(np.abs(a), axis=-2), axis=-1), 1e-300)  # 1-norms
    ne = np.maximum(np.max(np.sum(np.abs(e), axis=-2), axis=-1), 1e-300)
    an, en = a / na[:, None, None], e / ne[:, None, None]
    if not (np.all(np.isfinite(an)) and np.all(np.isfinite(en))):
        raise ValueError("array must not contain infs or NaNs")
    # LAPACK's QZ (what scipy.linalg.eig calls, with the workspace it queries), one call per pencil
    ggev = sla.get_lapack_funcs("ggev", (an[0], en[0]))
    lwork = int(ggev(an[0], en[0], lwork=-1)[-2][0].real)
    n_p, m = a.shape[0], a.shape[-1]
    alphas = np.zeros((n_p, m), dtype=complex)
    betas = np.zeros((n_p, m))
    for i in np.flatnonzero(~empty):
        alphar, alphai, beta, _, _, _, info = ggev(an[i], en[i], 0, 0, lwork)
        if info != 0:
            raise NetworkError(f"the QZ algorithm did not converge (ggev info {info})")
        alphas[i].real, alphas[i].imag, betas[i] = alphar, alphai, beta
    mag_a, mag_b = np.abs(alphas), np.abs(betas)
    vague = (mag_a < 1e-12) & (mag_b < 1e-12)
    for i in np.flatnonzero(vague.any(axis=1) & ~empty):
        rng = np.random.default_rng(0)
        for z in rng.normal(size=2) + 1j * rng.normal(size=2):
            sv = np.linalg.svd(z * en[i] - an[i], compute_uv=False)
            if sv[-1] > 1e-13 * sv[0]:
                break
        else:
            raise NetworkError("the closed loop is singular (det(sE - A) vanishes identically)")
    fin = (mag_b > tol * mag_a) & ~vague & ~empty[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        vals = (alphas / np.where(fin, betas, 1.0)) * (na / ne)[:, None]
    return [vals[i][fin[i]] for i in range(n_p)]


def _terms_of(net: NPort, terminations: Sequence[TerminationSpec]) -> list[tuple[Descriptor, bool]]:
    if len(terminations) != net.n_ports:
        raise NetworkError(f"{len(terminations)} terminations given for {net.n_ports} ports")
    return [termination_descriptor(t, m) for t, m in zip(terminations, net.ports, strict=True)]


def closed_loop_poles(
    net: NPort, terminations: Sequence[TerminationSpec], *, system: Descriptor | None = None
) -> np.ndarray:
    """Closed-loop poles of ``net`` with one passive (or any) termination per port.

    Parameters
    ----------
    net
        A rational (delay-free) or state-space network in impedance, admittance, hybrid or
        scattering form, single parameter set.
    terminations
        One per port: an impedance (number, entry, ``m x m`` nested entries, or an impedance /
        admittance :class:`NPort`); ``F_k = F*_k - T_k(s) V_k``.
    system
        The network's realization when already computed (:func:`descriptor_of`).

    Returns
    -------
    numpy.ndarray
        The finite closed-loop poles (complex). Modes shared by the network and a termination
        (a common pole, e.g. springs at ``s = 0`` on both sides) are fixed modes of the
        interconnection and appear here; they are never in the open right half-plane when the
        terminations are passive.
    """
    sys = descriptor_of(net) if system is None else system
    a, e = closed_loop_pencil(sys, dof_roles(net), _terms_of(net, terminations), net.ports, net.reference)
    return finite_eigenvalues(a, e)


def closed_loop_poles_batch(
    net: NPort, terminations: Sequence[Sequence[TerminationSpec]], *, system: Descriptor | None = None
) -> list[np.ndarray]:
    """:func:`closed_loop_poles` for several termination sets at once (one QZ batch).

    The sets whose closed-loop pencils have the same size share one call of
    :func:`finite_eigenvalues_batch` (the scaling vectorized over them); returns one array of
    finite poles per set, in order.
    """
    sys = descriptor_of(net) if system is None else system
    roles = dof_roles(net)
    pencils = [
        closed_loop_pencil(sys, roles, _terms_of(net, t), net.ports, net.reference) for t in terminations
    ]
    out: list[np.ndarray | None] = [None] * len(pencils)
    sizes = sorted({a.shape[0] for a, _ in pencils})
    for size in sizes:
        idx = [i for i, (a, _) in enumerate(pencils) if a.shape[0] == size]
        vals = finite_eigenvalues_batch(
            np.stack([pencils[i][0] for i in idx]), np.stack([pencils[i][1] for i in idx])
        )
        for i, v in zip(idx, vals, strict=True):
            out[i] = v
    return out  # type: ignore[return-value]


def unit_damper_poles(net: NPort, *, system: Descriptor | None = None) -> np.ndarray:
    """Poles of the network closed by a unit damper (1 N s/m) on every DOF."""
    return closed_loop_poles(net, [1.0] * net.n_ports, system=system)


def return_difference(net: NPort, s: np.ndarray) -> np.ndarray:
    """``det`` of the unit-damper return difference: ``M + I`` (immittances) or ``I - Gamma S``."""
    m = net(s)
    n = net.n
    if net.form == "scattering":
        gam = (1.0 - net.reference) / (1.0 + net.reference)
        return np.linalg.det(np.eye(n) - gam * m)
    return np.linalg.det(m + np.eye(n))


def rhp_zeros_by_winding(
    fun: Callable[[np.ndarray], np.ndarray],
    omega: np.ndarray,
    *,
    sigma: float = 0.0,
    max_rounds: int = 12,
) -> tuple[int, float]:
    """Right-half-plane zeros of an analytic ``g(s)`` without RHP poles, by the argument principle.

    ``g`` is evaluated on ``s = sigma + j omega`` (``omega`` sorted, from near 0 to a frequency
    beyond which ``g`` behaves like ``c s^k``; ``k`` is read off the growth of ``|g|`` over the
    top decade); the grid is refined where the phase jumps by more than 0.5 rad. With conjugate
    symmetry, the closed contour's phase change is twice that over ``omega > 0`` plus ``-k pi``
    on the large arc, and ``Z = (k pi - 2 dphi) / 2 pi``.

    Returns
    -------
    (zeros, residual)
        The rounded count and the distance of the raw count from an integer (a quality figure).
    """
    w = np.unique(np.concatenate([[0.0], np.asarray(omega, dtype=float)]))
    g = fun(sigma + 1j * w)
    for _ in range(max_rounds):
        dph = np.abs(np.angle(g[1:] / g[:-1]))
        bad = np.flatnonzero(dph > 0.5)
        if bad.size == 0:
            break
        mid = 0.5 * (w[bad] + w[bad + 1])
        w = np.concatenate([w, mid])
        order = np.argsort(w)
        w = w[order]
        g = np.concatenate([g, fun(sigma + 1j * mid)])[order]
    dphi = float(np.sum(np.angle(g[1:] / g[:-1])))
    j = int(np.argmin(np.abs(np.log(w[1:] / (w[-1] / 10.0))))) + 1  # a decade below the top
    tail = np.log(np.abs(g[-1]) / np.abs(g[j])) / np.log(w[-1] / w[j]) if j < w.size - 1 else 0.0
    k = int(np.round(tail))
    raw = (k * np.pi - 2.0 * dphi) / (2.0 * np.pi)
    return int(np.round(raw)), float(abs(raw - np.round(raw)))
