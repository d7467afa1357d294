"""Batched structured singular value bounds and the D-scaled damping margin.

Both quantities are extreme eigenvalues optimized over a block-scalar diagonal scaling
``D = diag(exp(x_k) I_{m_k})`` (``x_0 = 0``; ``q = p - 1`` free variables for ``p`` blocks):

* the frequency-wise structured damping margin
  ``eps(w) = sup_x lambda_min(He(D Z(jw) D^-1))`` (concave in ``x``);
* the mu upper bound ``mu_upper(S) = inf_x sigma_max(D S D^-1)`` (``log`` of it is convex in ``x``).

For up to three blocks both are exact: ``eps(w) >= 0`` exactly when ``mu(S(jw)) <= 1`` for
``S = (Z - I)(Z + I)^-1`` (a Cayley transform maps ``||D S D^-1|| <= 1`` onto
``He(D Z D^-1) >= 0``). Any scaling gives a certified bound (a lower bound of ``eps``, an upper
bound of ``mu``), so optimization error only makes a test conservative.

The optimizer is a damped Newton ascent batched over every frequency and parameter set, with the
analytic eigenvalue gradient and Hessian (first- and second-order perturbation theory),
Armijo backtracking and per-point masking. Where the extreme eigenvalue coalesces at the optimum
(a nonsmooth maximum) or Newton stalls, a derivative-free fallback takes over: golden section for
one variable, a central-cut ellipsoid method on supergradients for more (both exact for concave
functions). The starting point balances the off-diagonal block norms (least squares in ``log d``),
which is the exact symmetrizer whenever the matrix is diagonally similar to a symmetric one.
A scalar two-port uses the closed form (Llewellyn's bound written as a margin).

The mu lower bound is the power iteration of Packard and Doyle for full complex blocks; each
iterate yields a block-diagonal ``Delta`` with ``||Delta_k|| = 1``, and ``rho(S Delta)`` certifies
``mu >= rho``; the scaled ``Delta / lambda`` makes ``I - S Delta`` singular with
``||Delta|| = 1 / rho``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "LOG_D_BOUND",
    "block_index",
    "scaled",
    "damping_margin_batch",
    "eps_at_scaling",
    "lambda_min_herm3",
    "mu_upper_batch",
    "mu_upper_with_scalings",
    "mu_at_scaling",
    "mu_lower_batch",
    "two_port_margin",
]

LOG_D_BOUND = 60.0
"""Box ``|x_k| <= LOG_D_BOUND`` for the log-scalings. A supremum approached only as some
``d_k -> 0`` or ``infinity`` (triangular, unilateral couplings) is then reached within
``exp(-60 / (p - 1))`` relative (``1e-13`` for three blocks)."""

_GOLD = (np.sqrt(5.0) - 1.0) / 2.0


def block_index(ports: Sequence[int]) -> np.ndarray:
    """Block number of every DOF, e.g. ``[1, 2] -> [0, 1, 1]``."""
    return np.repeat(np.arange(len(ports)), np.asarray(ports, dtype=int))


def _indicators(ports: Sequence[int]) -> np.ndarray:
    """``a[k, i] = [b_i == k + 1]``: the DOFs of the scaled blocks ``1 .. p - 1``, shape ``(q, n)``."""
    b = block_index(ports)
    return (b[None, :] == np.arange(1, len(ports))[:, None]).astype(float)


def scaled(m: np.ndarray, x: np.ndarray, ports: Sequence[int]) -> np.ndarray:
    """``D M D^-1`` for log-scalings ``x`` (shape ``(..., p - 1)``) broadcast against ``m``."""
    ind = _indicators(ports)
    if ind.shape[0] == 0:
        return m
    e = np.asarray(x) @ ind  # log d per DOF
    return m * np.exp(e[..., :, None] - e[..., None, :])


def _herm(m: np.ndarray) -> np.ndarray:
    return 0.5 * (m + np.conj(np.swapaxes(m, -1, -2)))


def lambda_min_herm3(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest eigenvalue of Hermitian ``3 x 3`` matrices in closed form (batched, ``(N, 3, 3)``).

    The trigonometric solution of the characteristic cubic: with ``q = tr H / 3`` and
    ``p = ||H - q I||_F / sqrt(6)``, ``r = det((H - q I) / p) / 2`` and
    ``lambda_min = q + 2 p cos(acos(r) / 3 + 2 pi / 3)``. Only the upper triangle is read.

    Returns
    -------
    (lam, ok)
        ``lam`` with shape ``(N,)`` and the mask of the matrices where it is accurate to a few
        ``eps ||H||``. Elsewhere (``1 - r < 1e-2``: the two smallest eigenvalues nearly coalesce,
        where ``d lambda / d r`` grows like ``1 / sqrt(1 - r)``; or values that are not finite)
        ``lam`` must be recomputed (``numpy.linalg.eigvalsh``).
    """
    return _lambda_min_entries(
        h[:, 0, 0].real, h[:, 1, 1].real, h[:, 2, 2].real, h[:, 0, 1], h[:, 1, 2], h[:, 0, 2]
    )


def _lambda_min_entries(a, b, c, d, e, f):  # noqa: ANN001, ANN202
    """:func:`lambda_min_herm3` on the entries ``[[a, d, f], [., b, e], [., ., c]]``: ``(lam, ok)``."""
    q = (a + b + c) / 3.0
    a, b, c = a - q, b - q, c - q
    d2, e2, f2 = d.real**2 + d.imag**2, e.real**2 + e.imag**2, f.real**2 + f.imag**2
    p2 = (a * a + b * b + c * c + 2.0 * (d2 + e2 + f2)) / 6.0
    p = np.sqrt(p2)
    det = a * b * c - a * e2 - b * f2 - c * d2 + 2.0 * (d * e * np.conj(f)).real
    with np.errstate(divide="ignore", invalid="ignore"):
        r = det / (2.0 * p2 * p)
    ok = (r < 1.0 - 1e-2) & np.isfinite(r)
    r = np.where(ok, np.maximum(r, -1.0), 0.0)
    return q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0), ok


def _min_eigenpair(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest eigenvalue and a unit eigenvector of Hermitian matrices ``(N, n, n)``.

    For ``n = 3`` the eigenvalue is the closed form (:func:`lambda_min_herm3`) and the vector the
    largest cross product of two rows of ``H - lambda I`` (each row is orthogonal to the null vector
    in the bilinear product); kept where the residual ``||H v - lambda v||`` is below
    ``1e-14 ||H||_F``, ``numpy.linalg.eigh`` elsewhere and for other sizes.
    """
    if h.shape[-1] != 3:
        lam, vec = np.linalg.eigh(h)
        return lam[:, 0], vec[..., 0]
    lam, ok = lambda_min_herm3(h)
    a, b, c = h[:, 0, 0].real - lam, h[:, 1, 1].real - lam, h[:, 2, 2].real - lam
    d, e, f = h[:, 0, 1], h[:, 1, 2], h[:, 0, 2]
    dc, ec, fc = np.conj(d), np.conj(e), np.conj(f)
    # rows (a, d, f), (d*, b, e), (f*, e*, c): their pairwise cross products
    crosses = (
        (d * e - f * b, f * dc - a * e, a * b - d * dc),
        (d * c - f * ec, f * fc - a * c, a * ec - d * fc),
        (b * c - e * ec, e * fc - dc * c, dc * ec - b * fc),
    )
    sizes = [sum(x.real**2 + x.imag**2 for x in cr) for cr in crosses]
    pick = np.argmax(np.stack(sizes), axis=0)
    v = np.empty((h.shape[0], 3), dtype=complex)
    size = np.choose(pick, sizes)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = 1.0 / np.sqrt(size)
        for j in range(3):
            v[:, j] = np.choose(pick, [cr[j] for cr in crosses]) * scale
        r0 = a * v[:, 0] + d * v[:, 1] + f * v[:, 2]
        r1 = dc * v[:, 0] + b * v[:, 1] + e * v[:, 2]
        r2 = fc * v[:, 0] + ec * v[:, 1] + c * v[:, 2]
        res = (r0.real**2 + r0.imag**2 + r1.real**2 + r1.imag**2 + r2.real**2 + r2.imag**2) ** 0.5
        hn = np.sqrt(np.einsum("nij,nij->n", h.real, h.real) + np.einsum("nij,nij->n", h.imag, h.imag))
    ok &= res <= 1e-14 * hn
    if not ok.all():
        bad = np.flatnonzero(~ok)
        lb, vb = np.linalg.eigh(h[bad])
        lam[bad], v[bad] = lb[:, 0], vb[..., 0]
    return lam, v


def _lambda_min(h: np.ndarray) -> np.ndarray:
    """Smallest eigenvalue of Hermitian matrices ``(N, n, n)``: closed form for ``n = 3`` where it is
    accurate (:func:`lambda_min_herm3`), ``numpy.linalg.eigvalsh`` otherwise."""
    if h.shape[-1] != 3:
        return np.linalg.eigvalsh(h)[..., 0]
    lam, ok = lambda_min_herm3(h)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        lam[bad] = np.linalg.eigvalsh(h[bad])[:, 0]
    return lam


def _block_norms(m: np.ndarray, ports: Sequence[int]) -> np.ndarray:
    """Frobenius norms of the ``p x p`` blocks, shape ``(N, p, p)``."""
    if all(int(k) == 1 for k in ports):  # scalar blocks: the entries' moduli
        return np.abs(m)
    b = block_index(ports)
    p = len(ports)
    a2 = np.abs(m) ** 2
    out = np.zeros(m.shape[:-2] + (p, p))
    for k in range(p):
        for ll in range(p):
            out[..., k, ll] = a2[..., b == k, :][..., :, b == ll].sum(axis=(-1, -2))
    return np.sqrt(out)


def _pair_weights(a: np.ndarray, b: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Weights of the balance equations of the block pairs ``(k, l)``, shape ``(N, pairs)``: the
    geometric mean ``sqrt(||M_kl|| ||M_lk||)`` of the pair relative to the largest pair's.

    A pair's equation says how the scaling balances its two blocks; one whose blocks are at
    rounding level (a coupling that is zero up to the noise of a linearization by differences)
    says nothing, and with equal weights would pull a consistent solution of the large pairs
    (the exact symmetrizer) arbitrarily far. Any positive weights give the same solution when the
    equations are consistent.
    """
    with np.errstate(invalid="ignore"):
        g = np.where(ok, np.sqrt(np.where(ok, a, 0.0) * np.where(ok, b, 0.0)), 0.0)
    top = np.max(g, axis=-1, keepdims=True, initial=0.0)
    return np.where(top > 0, g / np.where(top > 0, top, 1.0), 0.0)


def _balance_start(m: np.ndarray, ports: Sequence[int]) -> np.ndarray:
    """Log-scalings balancing ``||M_kl||`` against ``||M_lk||`` (least squares), shape ``(N, q)``.

    With ``x_0 = 0`` the scaled block ``(k, l)`` is ``M_kl exp(x_k - x_l)``; equal norms of
    ``(k, l)`` and ``(l, k)`` need ``x_k - x_l = log(||M_lk|| / ||M_kl||) / 2``.
    """
    p = len(ports)
    q = p - 1
    nrm = _block_norms(m, ports)
    rows, cols = np.triu_indices(p, 1)
    a = nrm[:, rows, cols]
    b = nrm[:, cols, rows]
    ok = (a > 0) & (b > 0) & np.isfinite(a) & np.isfinite(b)
    tgt = np.where(ok, 0.5 * np.log(np.where(ok, b, 1.0) / np.where(ok, a, 1.0)), 0.0)
    # incidence: x_k - x_l for pair (k, l); column j of x is block j + 1
    inc = np.zeros((rows.size, q))
    for r, (k, ll) in enumerate(zip(rows, cols, strict=True)):
        if k > 0:
            inc[r, k - 1] += 1.0
        if ll > 0:
            inc[r, ll - 1] -= 1.0
    w = _pair_weights(a, b, ok)
    ata = np.einsum("rk,nr,rl->nkl", inc, w, inc) + 1e-13 * np.eye(q)
    atb = np.einsum("rk,nr->nk", inc, w * tgt)
    x = np.linalg.solve(ata, atb[..., None])[..., 0]
    return np.clip(x, -LOG_D_BOUND, LOG_D_BOUND)


# ---------------------------------------------------------------------------- objective models
@dataclass
class _Model:
    """``phi(x) = lambda_min(H(x))`` for ``H = He(D Z D^-1)`` (eps) or ``-(D S D^-1)^H (D S D^-1)`` (mu)."""

    m: np.ndarray  # (N, n, n) complex
    ports: tuple[int, ...]
    kind: str  # "eps" | "mu"

    def __post_init__(self) -> None:
        self.ind = _indicators(self.ports)  # (q, n)

    def _scaled(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        e = x @ self.ind
        return self.m[idx] * np.exp(e[:, :, None] - e[:, None, :])

    def matrix(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        ms = self._scaled(x, idx)
        if self.kind == "eps":
            return _herm(ms)
        return -np.conj(np.swapaxes(ms, -1, -2)) @ ms

    def value(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        return _lambda_min(self.matrix(x, idx))

    def ceiling(self, idx: np.ndarray) -> np.ndarray:
        """A scaling-independent upper bound of ``phi`` (optimality certificate when attained).

        eps: ``min_k lambda_min(He Z_kk)`` (the diagonal blocks do not change under D);
        mu: ``-max(rho(S), max_k ||S_kk||)^2`` (both are lower bounds of mu).
        """
        m = self.m[idx]
        b = block_index(self.ports)
        blocks = [m[:, b == k][:, :, b == k] for k in range(len(self.ports))]
        if self.kind == "eps":
            return np.min([np.linalg.eigvalsh(_herm(blk))[:, 0] for blk in blocks], axis=0)
        low = np.max([np.linalg.norm(blk, ord=2, axis=(-1, -2)) for blk in blocks], axis=0)
        low = np.maximum(low, np.max(np.abs(np.linalg.eigvals(m)), axis=-1))
        return -(low**2)

    def supergradient(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Value and a supergradient ``(d/dx_k) v^H H v`` for any unit eigenvector ``v`` of ``lambda_min``."""
        ms = self._scaled(x, idx)
        h = _herm(ms) if self.kind == "eps" else -np.conj(np.swapaxes(ms, -1, -2)) @ ms
        lam, v0 = _min_eigenpair(h)
        if self.kind == "eps":
            kv0 = (ms - h) @ v0[..., None]  # the skew-Hermitian part
            p0 = 2.0 * (np.conj(v0) * kv0[..., 0]).real
        else:
            t0 = (ms @ v0[..., None])[..., 0]
            p0 = -2.0 * (np.abs(t0) ** 2 + lam[:, None] * np.abs(v0) ** 2)
        return lam, p0 @ self.ind.T

    def derivatives(
        self, x: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Value, gradient ``(N, q)``, Hessian ``(N, q, q)`` and the gap to the next eigenvalue.

        With ``a_k`` the indicator of block ``k``, ``d(D M D^-1)/dx_k = diag(a_k) M' - M' diag(a_k)``,
        so every projection ``v0^H H_k V`` is a block sum ``sum_i a_k,i P_i`` of one ``n x n``
        array ``P`` (no ``q``-fold products), and the pattern sums ``sum_ij C_k,ij C_l,ij G_ij``
        of the second derivatives reduce to ``delta_kl a_k.(r + c) - X_kl - X_lk`` with the row
        and column sums ``r``, ``c`` of ``G`` and ``X = A G A^T``.
        """
        ms = self._scaled(x, idx)
        ind = self.ind  # (q, n)
        if self.kind == "eps":
            h = _herm(ms)
        else:
            h = -np.conj(np.swapaxes(ms, -1, -2)) @ ms
        lam, vec = np.linalg.eigh(h)
        v0 = vec[..., 0]
        if self.kind == "eps":
            kv = (ms - h) @ vec  # the skew-Hermitian part  # K V, its first column K v0
            p = np.conj(v0)[:, :, None] * kv + np.conj(kv[:, :, :1]) * vec
            gmat = np.conj(v0)[:, :, None] * h * v0[:, None, :]
            sign = 1.0
        else:
            t = ms @ vec  # S' V, its first column S' v0
            t0 = t[:, :, 0]
            p = -(
                2.0 * np.conj(t0)[:, :, None] * t
                + np.conj(v0)[:, :, None] * vec * (lam + lam[:, :1])[:, None, :]
            )
            gmat = np.conj(t0)[:, :, None] * ms * v0[:, None, :]
            sign = -2.0
        row = np.einsum("ki,nim->nkm", ind, p)  # v0^H H_k V, (N, q, n)
        g = row[..., 0].real
        rc = gmat.sum(axis=2) + gmat.sum(axis=1)
        xg = np.einsum("ki,nij,lj->nkl", ind, gmat, ind)
        first = (
            sign
            * (np.einsum("kl,ki,ni->nkl", np.eye(ind.shape[0]), ind, rc) - xg - np.swapaxes(xg, 1, 2)).real
        )
        if self.kind == "mu":  # + (d S'/dx_k v0)^H (d S'/dx_l v0) terms
            akv = ind[None] * t0[:, None, :] - np.einsum("nij,kj,nj->nki", ms, ind, v0)
            first -= 2.0 * np.einsum("nki,nli->nkl", np.conj(akv), akv).real
        d = lam[:, None, 0] - lam[:, 1:]  # (N, n-1), <= 0
        gap = -d[:, 0] if d.shape[1] else np.full(lam.shape[0], np.inf)
        inv = np.where(d < 0, 1.0 / np.where(d < 0, d, -1.0), 0.0)
        second = 2.0 * np.einsum("nkj,nlj,nj->nkl", row[..., 1:], np.conj(row[..., 1:]), inv).real
        return lam[:, 0], g, first + second, gap


class _Scalar3:
    """``phi(x) = lambda_min He(D Z D^-1)`` for three scalar blocks (ports ``(1, 1, 1)``), in closed form.

    The same objective, gradient, Hessian and ceiling as :class:`_Model` with ``kind="eps"``,
    computed entry by entry on ``(N,)`` arrays (no batched ``3 x 3`` LAPACK calls): the smallest
    eigenvalue by :func:`lambda_min_herm3`'s trigonometric formula; its eigenvector as the column
    of ``adj(H - lambda I)`` with the largest diagonal entry (for a rank-2 Hermitian ``B``,
    ``adj B = kappa v v^H``: the cross product of two rows, as :func:`_min_eigenpair`); and the
    second-order term ``-2 Re u_k^H (H - lambda I)^+ u_l`` of the Hessian (``u_k`` the derivative
    ``H_k v0`` projected off ``v0``) from the Cayley-Hamilton identity of ``B = H - lambda I`` on
    ``v0``'s complement, where its eigenvalues ``mu_1, mu_2`` have the sum ``tr B`` and the
    product ``sigma_2`` (the sum of its principal ``2 x 2`` minors):
    ``B^+ u = (tr B u - B u) / sigma_2``. Points where a closed form is not accurate (the two
    smallest eigenvalues within ``1e-2`` of coalescing in :func:`lambda_min_herm3`'s sense, an
    eigenvector residual above ``1e-14 ||H||_F``, non-finite values) are handed to :class:`_Model`.
    """

    kind = "eps"
    ports = (1, 1, 1)

    def __init__(self, m: np.ndarray) -> None:
        self.m = m
        self._generic: _Model | None = None
        self._z = {(i, j): m[:, i, j] for i in range(3) for j in range(3)}
        self._cache: tuple | None = None  # the last full-batch gradient, reused by derivatives

    @property
    def generic(self) -> _Model:
        if self._generic is None:
            self._generic = _Model(self.m, self.ports, "eps")
        return self._generic

    @property
    def ind(self) -> np.ndarray:
        return _indicators(self.ports)

    def _entries(self, idx: np.ndarray) -> dict[tuple[int, int], np.ndarray]:
        if idx.size == self.m.shape[0]:  # every point (idx is sorted and unique)
            return self._z
        return {k: v[idx] for k, v in self._z.items()}

    def start(self) -> np.ndarray:
        """:func:`_balance_start` for scalar blocks: ``||M_kl|| = |m_kl|``, a ``2 x 2`` solve."""
        z = self._z
        t, aa, bb, oks = [], [], [], []
        for k, ll in ((0, 1), (0, 2), (1, 2)):
            a, b = np.abs(z[k, ll]), np.abs(z[ll, k])
            ok = (a > 0) & (b > 0) & np.isfinite(a) & np.isfinite(b)
            t.append(np.where(ok, 0.5 * np.log(np.where(ok, b, 1.0) / np.where(ok, a, 1.0)), 0.0))
            aa.append(a)
            bb.append(b)
            oks.append(ok)
        wts = _pair_weights(np.stack(aa, -1), np.stack(bb, -1), np.stack(oks, -1))
        (t01, t02, t12), (w01, w02, w12) = t, (wts[:, 0], wts[:, 1], wts[:, 2])
        p, r, s = w01 + w12 + 1e-13, -w12, w02 + w12 + 1e-13
        b1, b2 = -w01 * t01 + w12 * t12, -w02 * t02 - w12 * t12
        det = p * s - r * r
        x = np.stack([(s * b1 - r * b2) / det, (p * b2 - r * b1) / det], axis=1)
        return np.clip(x, -LOG_D_BOUND, LOG_D_BOUND)

    def _scaled(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """Entries ``a, b, c`` (real diagonal) and ``d, e, f`` (``h01, h12, h02``) of ``H`` and
        ``k01, k12, k02`` of the skew-Hermitian part ``K`` of ``D Z D^-1``."""
        z = self._entries(idx)
        u1, u2 = np.exp(x[:, 0]), np.exp(x[:, 1])
        m01, m10 = z[0, 1] / u1, z[1, 0] * u1
        m02, m20 = z[0, 2] / u2, z[2, 0] * u2
        u12 = u1 / u2
        m12, m21 = z[1, 2] * u12, z[2, 1] / u12
        c10, c20, c21 = np.conj(m10), np.conj(m20), np.conj(m21)
        return (
            z[0, 0].real,
            z[1, 1].real,
            z[2, 2].real,
            0.5 * (m01 + c10),
            0.5 * (m12 + c21),
            0.5 * (m02 + c20),
            0.5 * (m01 - c10),
            0.5 * (m12 - c21),
            0.5 * (m02 - c20),
        )

    @staticmethod
    def _vector(a, b, c, d, e, f, lam, ok):  # noqa: ANN001, ANN205
        """Unit null vector of ``B = H - lam I``: the column ``i`` of ``adj B`` with the largest
        ``|adj B_ii|`` (the cross product of rows ``j, k``, ``(i, j, k)`` cyclic); ``ok`` cleared
        where its residual exceeds ``1e-14 ||H||_F``."""
        ab, bb, cb = a - lam, b - lam, c - lam
        dc, ec, fc = np.conj(d), np.conj(e), np.conj(f)
        d2, e2, f2 = d.real**2 + d.imag**2, e.real**2 + e.imag**2, f.real**2 + f.imag**2
        diag = (bb * cb - e2, ab * cb - f2, ab * bb - d2)
        m0, m1, m2 = (np.abs(x) for x in diag)
        pick = np.where((m0 >= m1) & (m0 >= m2), 0, np.where(m1 >= m2, 1, 2))
        ent = {(0, 0): ab, (1, 1): bb, (2, 2): cb, (0, 1): d, (1, 0): dc, (1, 2): e}
        ent.update({(2, 1): ec, (0, 2): f, (2, 0): fc})
        n = lam.size
        v = [np.zeros(n, dtype=complex) for _ in range(3)]
        for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
            sel = pick == i
            full = bool(sel.all())
            if not (full or sel.any()):
                continue
            pairs = ((j, j), (k, k), (j, k), (k, i), (j, i), (k, j))
            bjj, bkk, bjk, bki, bji, bkj = (ent[p] if full else ent[p][sel] for p in pairs)
            col = (diag[i] if full else diag[i][sel], bjk * bki - bji * bkk, bji * bkj - bjj * bki)
            for pos, val in zip((i, j, k), col, strict=True):
                if full:
                    v[pos] = val.astype(complex)
                else:
                    v[pos][sel] = val
        v0, v1, v2 = v
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            scale = 1.0 / np.sqrt(v0.real**2 + v0.imag**2 + v1.real**2 + v1.imag**2 + v2.real**2 + v2.imag**2)
            v0, v1, v2 = v0 * scale, v1 * scale, v2 * scale
            r0 = ab * v0 + d * v1 + f * v2
            r1 = dc * v0 + bb * v1 + e * v2
            r2 = fc * v0 + ec * v1 + cb * v2
            res2 = r0.real**2 + r0.imag**2 + r1.real**2 + r1.imag**2 + r2.real**2 + r2.imag**2
            hn2 = a * a + b * b + c * c + 2.0 * (d2 + e2 + f2)
        return v0, v1, v2, ok & (res2 <= 1e-28 * hn2)

    def value(self, x: np.ndarray, idx: np.ndarray) -> np.ndarray:
        lam, ok = _lambda_min_entries(*self._scaled(x, idx)[:6])
        if not ok.all():
            bad = np.flatnonzero(~ok)
            lam[bad] = self.generic.value(x[bad], idx[bad])
        return lam

    def ceiling(self, idx: np.ndarray) -> np.ndarray:
        """``min_k Re z_kk`` (the diagonal does not change under ``D``)."""
        z = self._entries(idx)
        return np.minimum(np.minimum(z[0, 0].real, z[1, 1].real), z[2, 2].real)

    def _gradient(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(s, lam, ok, v0, v1, v2, g1, g2)``: the entries, the eigenpair and the gradient."""
        s = self._scaled(x, idx)
        a, b, c, d, e, f, k01, k12, k02 = s
        lam, ok = _lambda_min_entries(a, b, c, d, e, f)
        v0, v1, v2, ok = self._vector(a, b, c, d, e, f, lam, ok)
        # (K v0)_1 and (K v0)_2 without their purely imaginary diagonal terms
        g1 = 2.0 * (np.conj(v1) * (k12 * v2 - np.conj(k01) * v0)).real
        g2 = 2.0 * (np.conj(v2) * (-np.conj(k02) * v0 - np.conj(k12) * v1)).real
        return s, lam, ok, v0, v1, v2, g1, g2

    def supergradient(self, x: np.ndarray, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = self._gradient(x, idx)
        self._cache = (x.copy(), out) if idx.size == self.m.shape[0] else None
        _, lam, ok, _, _, _, g1, g2 = out
        lam, g = lam.copy(), np.stack([g1, g2], axis=1)
        if not ok.all():  # LAPACK where the closed forms are not accurate (near-coalescence)
            bad = np.flatnonzero(~ok)
            ms = self.generic._scaled(x[bad], idx[bad])
            h = _herm(ms)
            w, vec = np.linalg.eigh(h)
            v0 = vec[..., 0]
            kv0 = ((ms - h) @ v0[..., None])[..., 0]  # the skew-Hermitian part
            lam[bad], g[bad] = w[:, 0], 2.0 * (np.conj(v0[:, 1:]) * kv0[:, 1:]).real
        return lam, g

    def derivatives(
        self, x: np.ndarray, idx: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """As :meth:`_Model.derivatives` (see the class docstring for the second-order term)."""
        cache = self._cache
        if cache is not None and idx.size and np.array_equal(cache[0][idx], x):
            out = tuple(y[idx] for y in cache[1][1:])
            s = tuple(y if y.ndim == 0 else y[idx] for y in cache[1][0])
        else:
            s, *rest = self._gradient(x, idx)
            out = tuple(rest)
        lam, ok, v0, v1, v2, g1, g2 = out
        lam = lam.copy()
        a, b, c, d, e, f, k01, k12, k02 = s
        k10, k21, k20 = -np.conj(k01), -np.conj(k12), -np.conj(k02)
        # first-order term: sum_ij C_k,ij C_l,ij G_ij with G_ij = conj(v_i) h_ij v_j
        g01 = (np.conj(v0) * d * v1).real
        g12 = (np.conj(v1) * e * v2).real
        g02 = (np.conj(v0) * f * v2).real
        h11 = 2.0 * (g01 + g12)
        h22 = 2.0 * (g02 + g12)
        h12 = -2.0 * g12
        # second-order term: u_k = (C_k o K) v0 - g_k v0, then -2 Re u_k^H B^+ u_l
        u = (
            (-k01 * v1 - g1 * v0, k10 * v0 + k12 * v2 - g1 * v1, -k21 * v1 - g1 * v2),
            (-k02 * v2 - g2 * v0, -k12 * v2 - g2 * v1, k20 * v0 + k21 * v1 - g2 * v2),
        )
        ab, bb, cb = a - lam, b - lam, c - lam
        sigma1 = ab + bb + cb
        d2, e2, f2 = d.real**2 + d.imag**2, e.real**2 + e.imag**2, f.real**2 + f.imag**2
        sigma2 = ab * bb - d2 + ab * cb - f2 + bb * cb - e2  # mu_1 mu_2 (> 0 off coalescence)
        dc, ec, fc = np.conj(d), np.conj(e), np.conj(f)

        def dot(p: tuple[np.ndarray, ...], r: tuple[np.ndarray, ...]) -> np.ndarray:
            return (np.conj(p[0]) * r[0] + np.conj(p[1]) * r[1] + np.conj(p[2]) * r[2]).real

        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            inv = 1.0 / sigma2
            y = [
                (
                    (sigma1 * u0 - (ab * u0 + d * u1 + f * u2)) * inv,
                    (sigma1 * u1 - (dc * u0 + bb * u1 + e * u2)) * inv,
                    (sigma1 * u2 - (fc * u0 + ec * u1 + cb * u2)) * inv,
                )
                for u0, u1, u2 in u
            ]
            gap = 2.0 * sigma2 / (sigma1 + np.sqrt(np.maximum(sigma1 * sigma1 - 4.0 * sigma2, 0.0)))
            s11, s22 = dot(u[0], y[0]), dot(u[1], y[1])
            s12 = 0.5 * (dot(u[0], y[1]) + dot(u[1], y[0]))
        hess = np.empty((lam.size, 2, 2))
        hess[:, 0, 0] = h11 - 2.0 * s11
        hess[:, 1, 1] = h22 - 2.0 * s22
        hess[:, 0, 1] = hess[:, 1, 0] = h12 - 2.0 * s12
        g = np.stack([g1, g2], axis=1)
        ok = ok & np.isfinite(gap) & (sigma2 > 0)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            lam[bad], g[bad], hess[bad], gap[bad] = self.generic.derivatives(x[bad], idx[bad])
        return lam, g, hess, gap


def _model(m: np.ndarray, ports: tuple[int, ...], kind: str) -> _Model | _Scalar3:
    """The objective model: closed form for the margin of three scalar blocks, batched LAPACK otherwise."""
    if kind == "eps" and ports == (1, 1, 1):
        return _Scalar3(m)
    return _Model(m, ports, kind)


def _top_eig(h: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of symmetric ``(N, q, q)`` matrices (closed form for ``q <= 2``)."""
    q = h.shape[-1]
    if q == 1:
        return h[:, 0, 0]
    if q == 2:
        a, b, c = h[:, 0, 0], h[:, 0, 1], h[:, 1, 1]
        return 0.5 * (a + c) + np.hypot(0.5 * (a - c), b)
    return np.linalg.eigvalsh(h)[:, -1]


def _solve_small(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 b`` for ``(N, q, q)`` and ``(N, q)`` (Cramer's rule for the negative definite ``q = 2``
    systems of the Newton step, LAPACK otherwise)."""
    if a.shape[-1] == 2:
        p, r, s = a[:, 0, 0], a[:, 0, 1], a[:, 1, 1]
        det = p * s - r * a[:, 1, 0]
        return np.stack(
            [(s * b[:, 0] - r * b[:, 1]) / det, (p * b[:, 1] - a[:, 1, 0] * b[:, 0]) / det], axis=1
        )
    return np.linalg.solve(a, b[..., None])[..., 0]


def _newton(
    model: _Model | _Scalar3,
    x0: np.ndarray,
    scale: np.ndarray,
    *,
    iters: int = 40,
    ftol: float = 1e-14,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched damped Newton ascent of ``phi``; returns ``(x, phi, flagged)``.

    A point stops when the Newton decrement falls below ``ftol * scale`` or the line search
    fails; points where the extreme eigenvalue coalesces (the Hessian is meaningless there), that
    stall or that exhaust the iterations are flagged (for a certificate or the fallback). Starts
    that are already stationary (a simple extreme eigenvalue with a vanishing gradient, e.g. the
    exact symmetrizer) stop before any Hessian is formed.
    """
    n_pts, q = x0.shape
    x = x0.copy()
    f, g0 = model.supergradient(x, np.arange(n_pts))
    fallback = np.zeros(n_pts, dtype=bool)
    active = np.max(np.abs(g0), axis=1) > 1e-13 * scale
    for _ in range(iters):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        lam, g, hess, gap = model.derivatives(x[idx], idx)
        f[idx] = lam
        sc = scale[idx]
        kink = gap <= 1e-12 * sc
        # projected gradient at the box
        frozen = ((x[idx] <= -LOG_D_BOUND) & (g < 0)) | ((x[idx] >= LOG_D_BOUND) & (g > 0))
        g = np.where(frozen, 0.0, g)
        hsym = 0.5 * (hess + np.swapaxes(hess, -1, -2))
        hsym = np.where(np.isfinite(hsym) & ~kink[:, None, None], hsym, -np.eye(q))
        shift = np.maximum(_top_eig(hsym), 0.0) + 1e-10 * (sc + np.max(np.abs(hsym), axis=(1, 2))) + 1e-300
        p = -_solve_small(hsym - shift[:, None, None] * np.eye(q), g)
        p = np.where(frozen, 0.0, p)
        big = np.max(np.abs(p), axis=1)
        p = p * np.minimum(1.0, 8.0 / np.maximum(big, 1e-300))[:, None]
        dec = np.einsum("nk,nk->n", g, p)
        done = (dec <= ftol * sc) | (np.max(np.abs(p), axis=1) < 1e-13)
        fallback[idx[kink & ~done]] = True
        done |= kink
        active[idx[done]] = False
        idx, p, dec = idx[~done], p[~done], dec[~done]
        alpha = np.ones(idx.size)
        pending = np.ones(idx.size, dtype=bool)
        for _ls in range(30):
            if not pending.any():
                break
            sel = np.flatnonzero(pending)
            trial = np.clip(x[idx[sel]] + alpha[sel, None] * p[sel], -LOG_D_BOUND, LOG_D_BOUND)
            ft = model.value(trial, idx[sel])
            ok = ft >= f[idx[sel]] + 1e-4 * alpha[sel] * dec[sel]
            x[idx[sel[ok]]] = trial[ok]
            f[idx[sel[ok]]] = ft[ok]
            pending[sel[ok]] = False
            alpha[sel[~ok]] *= 0.5
        # expansion: a full step that succeeds is doubled while it keeps improving (exponential
        # tails towards a supremum at d -> 0 or infinity converge in a few iterations)
        grow = np.flatnonzero(~pending & (alpha == 1.0))
        step = 1.0
        for _ex in range(6):
            if grow.size == 0:
                break
            step *= 2.0
            trial = np.clip(x[idx[grow]] + (step - step / 2.0) * p[grow], -LOG_D_BOUND, LOG_D_BOUND)
            ft = model.value(trial, idx[grow])
            ok = ft > f[idx[grow]]
            x[idx[grow[ok]]] = trial[ok]
            f[idx[grow[ok]]] = ft[ok]
            grow = grow[ok]
        fallback[idx[pending]] = True
        active[idx[pending]] = False
    fallback |= active  # iteration budget exhausted
    return x, f, fallback


def _golden_1d(
    model: _Model | _Scalar3, x: np.ndarray, f: np.ndarray, idx: np.ndarray, iters: int = 72
) -> None:
    """Golden section over the whole box for one variable (concave: unimodal); updates in place."""
    a = np.full(idx.size, -LOG_D_BOUND)
    b = np.full(idx.size, LOG_D_BOUND)
    x1 = b - _GOLD * (b - a)
    x2 = a + _GOLD * (b - a)
    f1 = model.value(x1[:, None], idx)
    f2 = model.value(x2[:, None], idx)
    for _ in range(iters):
        right = f1 < f2  # maximum to the right of x1
        a = np.where(right, x1, a)
        b = np.where(right, b, x2)
        xn = np.where(right, a + _GOLD * (b - a), b - _GOLD * (b - a))
        fn = model.value(xn[:, None], idx)
        x1, x2, f1, f2 = (
            np.where(right, x2, xn),
            np.where(right, xn, x1),
            np.where(right, f2, fn),
            np.where(right, fn, f1),
        )
    xb = np.where(f1 >= f2, x1, x2)
    fb = np.maximum(f1, f2)
    better = fb > f[idx]
    x[idx[better], 0] = xb[better]
    f[idx[better]] = fb[better]


def _ellipsoid(
    model: _Model | _Scalar3,
    x: np.ndarray,
    f: np.ndarray,
    idx: np.ndarray,
    iters: int | None = None,
    radius: float | None = None,
) -> np.ndarray | None:
    """Central-cut ellipsoid method on supergradients over the box (concave ``phi``); in place.

    The first ellipsoid is the ball around the box's centre that covers the box, or with
    ``radius`` the ball of that radius around each point's current ``x``; the iterations (default)
    shrink it to a resolution of ``1e-11`` either way. With ``radius`` the method returns the mask
    of the points whose result is certified: the last ellipsoid lies inside the first ball and the
    best point found is in it. By concavity the maximizer over the box then lies in the last
    ellipsoid (a segment from the best point to a maximizer outside the ball keeps ``phi`` at least
    the best value, and every cut keeps those points, so the last ellipsoid would reach the ball's
    boundary): the same certificate as the run over the whole box. Elsewhere it must be rerun.
    """
    q = x.shape[1]
    r0 = LOG_D_BOUND * np.sqrt(q) if radius is None else radius
    if iters is None:
        iters = int(np.ceil(2.0 * q * (q + 1) * np.log(2.0 * r0 / 1e-11)))
    start = x[idx].copy()
    c = np.zeros((idx.size, q)) if radius is None else start.copy()
    pmat = np.broadcast_to(r0**2 * np.eye(q), (idx.size, q, q)).copy()
    for _ in range(iters):
        outside = np.abs(c) > LOG_D_BOUND
        # feasibility cut for centres outside the box, objective cut otherwise
        g = np.zeros((idx.size, q))
        inside = ~outside.any(axis=1)
        if inside.any():
            sel = np.flatnonzero(inside)
            lam, gs = model.supergradient(c[sel], idx[sel])
            better = lam > f[idx[sel]]
            x[idx[sel[better]]] = c[sel[better]]
            f[idx[sel[better]]] = lam[better]
            g[sel] = -gs  # cut: keep {y: gs . (y - c) >= 0}  <=>  (-gs) . (y - c) <= 0
        if (~inside).any():
            sel = np.flatnonzero(~inside)
            kk = np.argmax(np.abs(c[sel]) - LOG_D_BOUND, axis=1)
            g[sel, kk] = np.sign(c[sel, kk])
        pg = (pmat @ g[..., None])[..., 0]
        gpg = np.sum(g * pg, axis=1)
        ok = gpg > 1e-300
        if not ok.any():
            break
        gt = np.where(ok[:, None], pg / np.sqrt(np.where(ok, gpg, 1.0))[:, None], 0.0)
        if q == 1:
            c = c - gt / 2.0
            pmat = np.where(ok[:, None, None], pmat / 4.0, pmat)
        else:
            c = c - gt / (q + 1.0)
            upd = q * q / (q * q - 1.0) * (pmat - 2.0 / (q + 1.0) * (gt[:, :, None] * gt[:, None, :]))
            pmat = np.where(ok[:, None, None], upd, pmat)
    if radius is None:
        return None
    reach = np.sqrt(np.max(np.linalg.eigvalsh(pmat), axis=1, initial=0.0))  # half the longest axis
    within = np.linalg.norm(c - start, axis=1) + reach < radius * (1.0 - 1e-9)
    best_in = np.linalg.norm(x[idx] - start, axis=1) <= radius
    return within & best_in


_CUT_RADII = (1e-13, 1e-12, 1e-10, 1e-7)
"""Radii (log-scaling units) of the rings of supergradient samples around a flagged Newton point
that :func:`_cut_certificate` tries (all in one batch; any one certifies)."""

_CUT_SLACK = 1e-13
"""How close (relative to ``||Z||_F``, or ``||S||_F^2`` for mu) the cuts' bound must come to a flagged
point's value for it to count as the maximizer without the ellipsoid method: the rounding allowance
the exact test gives every value of ``eps`` (:mod:`analysis.exact`), ten times tighter than the
ceiling's ``1e-12``."""

_RING = np.stack([np.cos(np.arange(8) * np.pi / 4.0), np.sin(np.arange(8) * np.pi / 4.0)], axis=1)
_TRIPLES = np.array([(i, j, k) for i in range(8) for j in range(i + 1, 8) for k in range(j + 1, 8)])


def _cut_certificate(
    model: _Model | _Scalar3, x: np.ndarray, f: np.ndarray, idx: np.ndarray, slack: np.ndarray
) -> np.ndarray:
    """Which flagged points ``idx`` (two free scalings) are maximizers within ``slack`` (per point), by cuts.

    ``phi`` is concave, so a supergradient ``s_i`` at any point ``y_i`` gives the global cut
    ``phi(z) <= phi(y_i) + s_i (z - y_i)``. With samples ``y_i`` on a small ring around ``x`` and
    convex weights ``alpha`` with ``sum alpha_i s_i = r ~ 0`` (three samples whose supergradients
    surround the origin: a kink where the extreme eigenvalue coalesces has them on both sides),
    ``phi(z) <= sum alpha_i (phi(y_i) + s_i (x - y_i)) + r (z - x)`` for every ``z`` in the box:
    an upper bound of the maximum from eight supergradients, in place of the ellipsoid's
    iterations. The smallest such bound over the triples is compared with ``phi(x)``.
    """
    if x.shape[1] != 2 or idx.size == 0:
        return np.zeros(idx.size, dtype=bool)
    # every radius's ring at once (each point is certified when any radius certifies it)
    nr = len(_CUT_RADII)
    xl = np.repeat(x[idx], nr, axis=0)  # (N * R, 2): point-major, radius-minor
    pts = np.repeat(idx, nr)
    radii = np.tile(np.asarray(_CUT_RADII), idx.size)
    y = xl[:, None, :] + radii[:, None, None] * _RING[None]  # (N * R, 8, 2)
    lam, g = model.supergradient(y.reshape(-1, 2), np.repeat(pts, 8))
    lam, g = lam.reshape(-1, 8), g.reshape(-1, 8, 2)
    c = lam + np.einsum("nik,nik->ni", g, xl[:, None, :] - y)  # each cut's value at x
    gt = g[:, _TRIPLES]  # (N * R, T, 3, 2)
    a = np.ones(gt.shape[:2] + (3, 3))
    a[..., :2, :] = np.swapaxes(gt, -1, -2)  # rows: sum alpha s_1, sum alpha s_2, sum alpha
    rhs = np.zeros(gt.shape[:2] + (3,))
    rhs[..., 2] = 1.0
    with np.errstate(all="ignore"):
        det = np.linalg.det(a)
        good = np.isfinite(det) & (np.abs(det) > 1e-300)
        alpha = np.linalg.solve(np.where(good[..., None, None], a, np.eye(3)), rhs[..., None])[..., 0]
        resid = np.einsum("ntik,nti->ntk", gt, alpha)  # sum alpha_i s_i, ~ 0
        bound = np.einsum("nti,nti->nt", c[:, _TRIPLES], alpha)
        bound = bound + np.sum(np.abs(resid) * (LOG_D_BOUND + np.abs(xl))[:, None, :], axis=-1)
    valid = good & np.all(alpha >= 0.0, axis=-1) & np.all(np.isfinite(alpha), axis=-1)
    best = np.min(np.where(valid, bound, np.inf), axis=1).reshape(idx.size, nr)
    return np.any(best <= (f[idx] + slack)[:, None], axis=1)


_LOCAL_RADII = (1e-9, 1e-4)
"""Radii (log-scaling units) of the first ellipsoids around the Newton point (:func:`_ellipsoid`),
tried in turn on the points the previous one did not certify: a Newton point stopped at a
coalescence that is already the maximizer to rounding (``He Z`` with a double smallest eigenvalue
at the optimum) is certified by the small ball in a third of the iterations of the larger one."""


def _optimize(
    m: np.ndarray,
    ports: Sequence[int],
    kind: str,
    x0: np.ndarray | None,
    scale: np.ndarray,
    atol: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Maximize ``phi`` for every matrix of ``m`` (``(N, n, n)``); returns ``(phi, x)``.

    Flagged points (coalescing eigenvalues, stalls) that are within ``max(1e-12 scale, atol)`` of
    the certified ceiling are optimal; the others go to the derivative-free fallback.
    """
    model = _model(m, tuple(int(k) for k in ports), kind)
    if x0 is not None:
        start = np.clip(x0, -LOG_D_BOUND, LOG_D_BOUND)
    else:
        start = model.start() if isinstance(model, _Scalar3) else _balance_start(m, ports)
    x, f, fb = _newton(model, start, scale)
    if fb.any():
        idx = np.flatnonzero(fb)
        slack = 1e-12 * scale[idx] if atol is None else np.maximum(1e-12 * scale[idx], atol[idx])
        idx = idx[f[idx] < model.ceiling(idx) - slack]
        # the cuts certify within the exact test's rounding allowance of eps (1e-13 |Z|)
        idx = idx[~_cut_certificate(model, x, f, idx, _CUT_SLACK * scale[idx])]
    if fb.any() and idx.size:
        # the fallback on a model of the flagged points alone (its per-iteration indexing is then free),
        # the batched-LAPACK one: they are where the extreme eigenvalues coalesce, which the closed
        # forms of _Scalar3 hand to LAPACK anyway
        sub = _Model(m[idx], model.ports, kind)
        loc = np.arange(idx.size)
        xs, fs = x[idx], f[idx]
        if x.shape[1] == 1:
            _golden_1d(sub, xs, fs, loc)
        else:  # small balls around the Newton point first, the whole box where they do not certify
            left = loc
            for radius in _LOCAL_RADII:
                left = left[~_ellipsoid(sub, xs, fs, left, radius=radius)]
                if left.size == 0:
                    break
            if left.size:
                _ellipsoid(sub, xs, fs, left)
        x[idx], f[idx] = xs, fs
        # polish from the fallback point (never worse: Newton only accepts increases)
        x2, f2, _ = _newton(sub, x[idx], scale[idx], iters=8)
        better = f2 > f[idx]
        x[idx[better]] = x2[better]
        f[idx[better]] = f2[better]
    return f, x


def _flatten(values: np.ndarray) -> tuple[np.ndarray, tuple[int, ...]]:
    v = np.asarray(values, dtype=complex)
    if v.ndim < 3 or v.shape[-1] != v.shape[-2]:
        raise ValueError("values must have shape batch + (F, n, n)")
    return v.reshape((-1,) + v.shape[-2:]), v.shape[:-2]


def _check_ports(ports: Sequence[int], n: int) -> tuple[int, ...]:
    p = tuple(int(k) for k in ports)
    if sum(p) != n or any(k < 1 for k in p):
        raise ValueError(f"block sizes {list(p)} do not partition a {n}x{n} matrix")
    return p


def two_port_margin(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form structured margin of scalar two-ports (``(..., 2, 2)``) and its log-scaling.

    ``eps = (r11 + r22)/2 - sqrt(((r11 - r22)/2)^2 + (|z12 z21| + Re(z12 z21))/2)``, attained at
    ``exp(2 x) = |z21| / |z12|`` (clipped to the box when a coupling vanishes). The coupling term
    is evaluated as ``(Re sqrt(z12 z21))^2``, free of the cancellation ``|p| + Re p`` suffers for
    mostly reactive couplings (``Re p ~ -|p|``).
    """
    r11 = z[..., 0, 0].real
    r22 = z[..., 1, 1].real
    root = np.sqrt(z[..., 0, 1] * z[..., 1, 0])  # principal branch: Re >= 0
    eps = 0.5 * (r11 + r22) - np.hypot(0.5 * (r11 - r22), root.real)
    a = np.abs(z[..., 0, 1])
    b = np.abs(z[..., 1, 0])
    with np.errstate(divide="ignore", invalid="ignore"):  # no coupling either way: log 0 - log 0
        x = 0.5 * (np.log(b) - np.log(a))
    x = np.where(np.isnan(x), 0.0, x)
    # block 1 is scaled by exp(x1) relative to block 0: Z'_01 = z01 exp(-x1), Z'_10 = z10 exp(x1)
    return eps, np.clip(-x, -LOG_D_BOUND, LOG_D_BOUND)[..., None]


def damping_margin_batch(
    values: np.ndarray, ports: Sequence[int], x0: np.ndarray | None = None, scale: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Frequency-wise structured damping margin ``eps(w) = sup_D lambda_min(He(D Z D^-1))``.

    Parameters
    ----------
    values
        Impedance values ``Z(jw)``, shape ``batch + (F, n, n)``.
    ports
        Block sizes ``[m_1, ..., m_p]``.
    x0
        Optional warm start for the log-scalings, shape ``batch + (F, p - 1)``.
    scale
        ``||Z(jw)||_F`` (shape ``batch + (F,)``) where the caller has it already; the optimizer's
        stopping tolerances are relative to it.

    Returns
    -------
    (eps, x)
        ``eps`` with shape ``batch + (F,)`` (N s/m; exact for up to three blocks, a certified
        lower bound beyond) and the optimal log-scalings ``x`` with shape ``batch + (F, p - 1)``
        (``D = diag(1, exp(x_1), ...)`` per block).
    """
    z, lead = _flatten(values)
    p = _check_ports(ports, z.shape[-1])
    q = len(p) - 1
    if q == 0:
        eps = np.linalg.eigvalsh(_herm(z))[..., 0]
        return eps.reshape(lead), np.zeros(lead + (0,))
    if p == (1, 1):
        eps, x = two_port_margin(z)
        return eps.reshape(lead), x.reshape(lead + (1,))
    scale = np.linalg.norm(z, axis=(-1, -2)) if scale is None else np.asarray(scale, dtype=float).reshape(-1)
    start = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1, q)
    eps, x = _optimize(z, p, "eps", start, scale)
    return eps.reshape(lead), x.reshape(lead + (q,))


def eps_at_scaling(values: np.ndarray, x: np.ndarray, ports: Sequence[int]) -> np.ndarray:
    """``lambda_min(He(D Z D^-1))`` at given log-scalings (a certified lower bound of ``eps``)."""
    return np.linalg.eigvalsh(_herm(scaled(np.asarray(values, dtype=complex), x, ports)))[..., 0]


def mu_upper_batch(values: np.ndarray, ports: Sequence[int], x0: np.ndarray | None = None) -> np.ndarray:
    """D-scaled upper bound ``inf_D sigma_max(D S D^-1)`` of the structured singular value.

    Parameters
    ----------
    values
        Matrices ``S`` (e.g. unit-reference scattering values), shape ``batch + (F, n, n)``.
    ports
        Block sizes; the uncertainty is block-diagonal with full complex blocks of these sizes.
    x0
        Optional warm start, shape ``batch + (F, p - 1)``.

    Returns
    -------
    numpy.ndarray
        Upper bound per matrix, shape ``batch + (F,)`` (exact for up to three blocks).
    """
    return mu_upper_with_scalings(values, ports, x0)[0]


def mu_upper_with_scalings(
    values: np.ndarray, ports: Sequence[int], x0: np.ndarray | None = None, atol: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`mu_upper_batch` and the optimal log-scalings ``x`` (shape ``batch + (F, p - 1)``).

    ``atol`` (per matrix, in units of ``sigma^2``) is an accuracy below which a coalesced optimum
    needs no derivative-free polish (rounding of ``S`` itself where it is ill conditioned).
    """
    s, lead = _flatten(values)
    p = _check_ports(ports, s.shape[-1])
    q = len(p) - 1
    if q == 0:
        mu = np.linalg.norm(s, ord=2, axis=(-1, -2))
        return mu.reshape(lead), np.zeros(lead + (0,))
    scale = np.linalg.norm(s, axis=(-1, -2)) ** 2
    start = None if x0 is None else np.asarray(x0, dtype=float).reshape(-1, q)
    slack = None if atol is None else np.asarray(atol, dtype=float).reshape(-1)
    phi, x = _optimize(s, p, "mu", start, scale, slack)
    mu = np.sqrt(np.maximum(-phi, 0.0))
    return mu.reshape(lead), x.reshape(lead + (q,))


def mu_at_scaling(values: np.ndarray, x: np.ndarray, ports: Sequence[int]) -> np.ndarray:
    """``sigma_max(D S D^-1)`` at given log-scalings (a certified upper bound of mu)."""
    return np.linalg.norm(scaled(np.asarray(values, dtype=complex), x, ports), ord=2, axis=(-1, -2))


def mu_lower_batch(
    values: np.ndarray,
    ports: Sequence[int],
    *,
    scalings: np.ndarray | None = None,
    iters: int = 80,
    restarts: int = 3,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Power-iteration lower bound of mu with its destabilizing perturbation.

    Parameters
    ----------
    values
        Matrices ``S``, shape ``batch + (F, n, n)``.
    ports
        Block sizes (full complex blocks).
    scalings
        Optimal log-scalings of the upper bound (``batch + (F, p - 1)``), computed when omitted;
        the singular vectors there seed the first start.
    iters, restarts, seed
        Power iterations (each start stops once its bound has converged), and the random
        starts tried where the seeded start falls short of the upper bound at ``scalings``.

    Returns
    -------
    (mu_lower, delta)
        ``mu_lower`` with shape ``batch + (F,)`` and block-diagonal ``delta`` with shape
        ``batch + (F, n, n)`` such that ``det(I - S delta) = 0`` and
        ``||delta|| = 1 / mu_lower`` (``delta = 0`` where ``mu_lower = 0``).

    Notes
    -----
    Packard and Doyle's iteration for full complex blocks: ``beta a = S b``,
    ``z_k = (|w_k| / |a_k|) a_k``, ``beta w = S^H z``, ``b_k = (|a_k| / |w_k|) w_k``. Every iterate
    defines ``Delta = blkdiag(w_k a_k^H / (|w_k| |a_k|))`` of unit block norms, and
    ``rho(S Delta) = rho(A^H S W)`` (a ``p x p`` eigenproblem) is a certified lower bound.
    """
    s0, lead = _flatten(values)
    p = _check_ports(ports, s0.shape[-1])
    n = s0.shape[-1]
    nf = s0.shape[0]
    b_of = block_index(p)
    if scalings is None:
        _, xs = mu_upper_with_scalings(s0, p)
    else:
        xs = np.asarray(scalings, dtype=float).reshape(nf, len(p) - 1)
    d = np.exp(np.concatenate([np.zeros((nf, 1)), xs], axis=1))[:, b_of]  # (F, n)
    u_, sv, vh = np.linalg.svd(s0 * d[:, :, None] / d[:, None, :])
    best, best_delta = _power_iteration(s0, b_of, vh[:, 0, :].conj() / d, u_[:, :, 0] * d, iters)
    # random restarts only where the seeded start falls short of the upper bound
    short = np.flatnonzero(best < sv[:, 0] * (1.0 - 1e-9))
    if short.size and restarts:
        rng = np.random.default_rng(seed)
        shp = (restarts * short.size, n)
        b = rng.normal(size=shp) + 1j * rng.normal(size=shp)
        z = rng.normal(size=shp) + 1j * rng.normal(size=shp)
        sub = np.tile(s0[short], (restarts, 1, 1))
        low, dl = _power_iteration(sub, b_of, b, z, iters)
        low, dl = low.reshape(restarts, short.size), dl.reshape(restarts, short.size, n, n)
        k = np.argmax(low, axis=0)
        cand, cand_delta = low[k, np.arange(short.size)], dl[k, np.arange(short.size)]
        better = cand > best[short]
        best[short[better]] = cand[better]
        best_delta[short[better]] = cand_delta[better]
    return best.reshape(lead), best_delta.reshape(lead + (n, n))


def _power_iteration(
    s: np.ndarray, b_of: np.ndarray, b: np.ndarray, z: np.ndarray, iters: int
) -> tuple[np.ndarray, np.ndarray]:
    """Packard-Doyle iteration from the starts ``(b, z)``; the best certified bound and its ``Delta``."""
    n = s.shape[-1]
    ind = (b_of[None, :] == np.arange(int(b_of.max()) + 1)[:, None]).astype(float)  # (p, n)
    sh = np.conj(np.swapaxes(s, -1, -2))

    def bnorm(v: np.ndarray) -> np.ndarray:  # (N, n) -> (N, n): the norm of each DOF's block
        return np.maximum(np.sqrt(np.einsum("kn,Nn->Nk", ind, np.abs(v) ** 2))[:, b_of], 1e-300)

    def unit(v: np.ndarray) -> np.ndarray:
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)

    best = np.zeros(s.shape[0])
    best_delta = np.zeros((s.shape[0], n, n), dtype=complex)
    w = unit((sh @ z[..., None])[..., 0])
    last = np.full(s.shape[0], -1.0)
    live = np.arange(s.shape[0])
    for _ in range(iters):
        a = unit((s[live] @ b[..., None])[..., 0])
        na = bnorm(a)
        w = unit((sh[live] @ (a * (bnorm(w) / na))[..., None])[..., 0])
        nw = bnorm(w)
        b = w * (na / nw)
        wmat = (w / nw)[:, :, None] * ind.T[None]  # (N, n, p)
        amat = (a / na)[:, :, None] * ind.T[None]
        ev = np.linalg.eigvals(np.conj(np.swapaxes(amat, -1, -2)) @ s[live] @ wmat)
        lam = np.take_along_axis(ev, np.argmax(np.abs(ev), axis=-1)[:, None], -1)[:, 0]
        rho = np.abs(lam)
        upd = rho > best[live]
        if upd.any():
            delta = wmat[upd] @ np.conj(np.swapaxes(amat[upd], -1, -2))
            best[live[upd]] = rho[upd]
            best_delta[live[upd]] = delta / lam[upd, None, None]
        going = np.abs(rho - last[live]) > 1e-14 * np.maximum(rho, 1e-300)
        last[live] = rho
        live, b, w = live[going], b[going], w[going]
        if live.size == 0:
            break
    return best, best_delta
