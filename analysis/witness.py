"""Constructive witnesses of instability: explicit passive terminations with an RHP closed-loop pole.

Three kinds, by what failed:

* ``unit_dampers``: the network closed by 1 N s/m on every DOF already has an RHP pole.
* ``frequency``: at a frequency ``w*`` where the structured damping margin is negative there is
  a block-diagonal ``T0`` with ``He T0 > 0`` and ``det(M(jw*) + T0) = 0``. It comes either from
  the optimal D-scaling (``v`` the eigenvector of ``lambda_min(He Z')``, ``y = Z' v``; at the
  optimum ``Re(v_k^H y_k) = lambda ||v_k||^2 < 0`` for every block, so a block ``T_k`` with
  ``T_k v_k = -y_k`` and ``He T_k = c_k I``, ``c_k > 0`` exists) or from the mu lower bound's
  ``Delta`` (``T0 = (I + Delta)(I - Delta)^-1``). Each block ``T0_k = A + jB`` is realized as a
  real-rational positive-real impedance with ``T(jw*) = T0_k``:
  ``T(s) = A + B+ s / w* + B- w* / s + skew(B) (s - w*) / (s + w*)`` (``sym(B) = B+ - B-``, the
  PSD parts). Its Hermitian part on the axis is ``sym(A) + j t skew(B)``, ``|t| <= 1``, which is
  at least ``lambda_min(He T0_k) I``; so ``T -+ delta I`` stays positive real for
  ``delta < lambda_min(He T0_k)``. The closed loop has a pole at ``jw*``; shifting every
  termination by ``delta I`` with the sign of ``Re(ds/d delta)`` (from the null vectors of the
  loop matrix) pushes it into the open RHP. A static network closed by a static ``T0`` has no
  dynamics to push; the second attempt adds ``c (r(s) - 1) I`` with a band-pass ``r``,
  ``r(jw*) = 1``, which leaves ``T(jw*)`` unchanged and keeps ``T`` positive real.
* ``large_dampers``: an RHP pole of the network itself; large dampers ``R I`` have closed-loop
  poles near it.

Every witness is checked: the closed-loop poles are recomputed from the descriptor pencil (or by
Newton's method on the return difference for networks without a finite realization), and the
smallest singular value of the loop matrix at the reported pole, relative to the size of its
summands, is recorded (``residual``; accepted below ``1e-6``). A small residual alone can be
fooled next to a pole of the network (the loop matrix is large in a few directions there), so
the pole must also be confirmed by the residue of the inverse loop matrix on a small circle
around it (:func:`pole_confirmation`, recorded as ``extra["confirmation"]``): a route that uses
only the network's and the terminations' values, independent of the realization that produced
the pole.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from analysis import descriptor as cl
from analysis.immittance import dof_indices
from analysis.mu import block_index, scaled
from analysis.network import NetworkError, NPort, RationalMatrix
from analysis.polymatrix import strip_leading_zeros
from analysis.results import jsonable

__all__ = [
    "Witness",
    "pr_realization",
    "pr_descriptor",
    "blocks_from_eigvec",
    "blocks_from_delta",
    "loop_residual",
    "pole_confirmation",
    "circle_residue_ratio",
    "confirmation_radius",
    "unit_damper_witness",
    "frequency_witness",
    "large_damper_witness",
    "PHYSICAL_RANGES",
    "excess",
    "circle_residue",
    "termination_sizes",
    "assess",
    "rank_key",
]

Entries = list[list[dict[str, list[float]]]]

_RESIDUAL_OK = 1e-6
_CONFIRM_OK = 1e-6
_CONFIRM_POINTS = 32


@dataclass
class Witness:
    """Passive terminations (impedance form, one ``m_k x m_k`` block per port) and the RHP pole.

    Attributes
    ----------
    kind
        ``"unit_dampers"``, ``"frequency"`` or ``"large_dampers"``.
    terminations
        Per port, an ``m x m`` nested list of ``{"num": [...], "den": [...]}`` (highest power
        first) in impedance form (N s/m).
    pole
        The closed-loop pole in the open right half-plane (rad/s).
    omega
        For ``"frequency"``: the frequency of the marginal pole before the push.
    residual
        ``sigma_min`` of the loop matrix at ``pole`` relative to ``||M|| + ||T||`` (evaluated from
        the network and the termination entries, independently of the pencil).
    verified
        Whether the pole was recomputed from the closed loop, lies in the open RHP and the loop
        matrix is singular there.
    method
        How the pole was obtained (``"descriptor pencil"``, ``"newton on det"``, ``"none"``).
    detail, extra
        How the terminations were built (shift ``delta``, ``resonant`` term, sensitivity).
    """

    kind: str
    terminations: list[Entries]
    pole: complex
    omega: float | None = None
    residual: float = float("nan")
    verified: bool = False
    method: str = "descriptor pencil"
    detail: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return (
            f"<Witness {self.kind}: closed-loop pole s = {complex(self.pole):.6g} rad/s, "
            f"{len(self.terminations)} passive terminations, verified {self.verified} ({self.method})>"
        )

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict."""
        return jsonable(asdict(self))


PHYSICAL_RANGES: dict[str, float] = {"mass": 2.0, "damping": 100.0, "stiffness": 1e5}
"""Largest termination sizes a person or an object at a port plausibly presents, per DOF (SI: kg,
N s/m, N/m; the same numbers in kg m^2, N m s/rad, N m/rad on rotational DOFs). A hand: 0.05 to
2 kg, 0.5 to 40 N s/m, 0 to 1000 N/m (light grip to co-contracted); an environment: free space,
springs of 100 to 1000 N/m, stiff walls of 1e4 to 1e5 N/m with 10 to 100 N s/m. A witness whose
terminations exceed these shows an instability that needs an extreme operator or object."""

_SIZE_GRID = np.logspace(-3, 5, 161)


# ---------------------------------------------------------------------------- observability
def termination_sizes(entries: Entries, frequency_unit: float = 1.0) -> dict[str, float]:
    """Equivalent mass, damping and stiffness of one termination block (impedance entries).

    ``mass``: the norm of the ``s`` coefficient of the polynomial part (``T ~ M s`` at high
    frequency); ``stiffness``: the norm of the residue at ``s = 0`` (``T ~ K / s`` at low
    frequency); ``damping``: the largest eigenvalue of ``He T(j w)`` over ``1e-3 .. 1e5`` rad/s
    (what a resonant or band-pass part dissipates at its peak).

    ``frequency_unit`` (rad/s) is the unit of the entries' frequency variable ``sigma = s /
    frequency_unit`` (1 for a continuous network; ``2 / T`` for the Cayley image ``s' = (z - 1) / (z +
    1)`` of a network sampled at period ``T``, where ``s' ~ s T / 2`` below the Nyquist frequency):
    ``T ~ M' sigma`` is the mass ``M' / frequency_unit``, ``T ~ K' / sigma`` the stiffness
    ``K' frequency_unit``, and the damping is read over ``sigma = j w / frequency_unit``.
    """
    m = len(entries)
    mass = np.zeros((m, m))
    stiff = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            num = strip_leading_zeros(np.asarray(entries[i][j]["num"], dtype=float))
            den = strip_leading_zeros(np.asarray(entries[i][j].get("den", [1.0]), dtype=float))
            if num.size == 0:
                continue
            quo = _quotient(num, den)
            if quo.size >= 2:
                mass[i, j] = quo[-2]
            if den.size >= 2 and den[-1] == 0.0:
                stiff[i, j] = np.polyval(num, 0.0) / np.polyval(np.polyder(den), 0.0)
    sg = 1j * _SIZE_GRID / frequency_unit
    vals = np.empty((sg.size, m, m), dtype=complex)
    for i in range(m):
        for j in range(m):
            e = entries[i][j]
            vals[:, i, j] = np.polyval(e["num"], sg) / np.polyval(e.get("den", [1.0]), sg)
    if m == 1:  # the same numbers without the 1 x 1 eigenvalue and norm calls
        damp, mnorm, knorm = float(np.max(vals[:, 0, 0].real)), abs(mass[0, 0]), abs(stiff[0, 0])
    else:
        herm = 0.5 * (vals + np.conj(np.swapaxes(vals, -1, -2)))
        damp = float(np.max(np.linalg.eigvalsh(herm)[:, -1]))
        mnorm, knorm = float(np.linalg.norm(mass, 2)), float(np.linalg.norm(stiff, 2))
    return {
        "mass": float(mnorm) / frequency_unit,
        "damping": max(damp, 0.0),
        "stiffness": float(knorm) * frequency_unit,
    }


def _quotient(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """Polynomial part of ``num / den`` (highest power first; ``den[0] != 0``): long division, as
    :func:`numpy.polydiv` without its checks (a witness search divides short polynomials often)."""
    k = num.size - den.size + 1
    if k <= 0:
        return np.zeros(1)
    rem = np.array(num, dtype=float)
    quo = np.zeros(k)
    for i in range(k):
        quo[i] = rem[i] / den[0]
        rem[i : i + den.size] -= quo[i] * den
    return quo


def _ratios(sizes: dict[str, float]) -> list[tuple[float, str]]:
    """Each size of :func:`termination_sizes` over its :data:`PHYSICAL_RANGES` bound, with its name."""
    return [(sizes[q] / lim, q) for q, lim in PHYSICAL_RANGES.items()]


def excess(terminations: Sequence[Entries], frequency_unit: float = 1.0) -> float:
    """The largest ratio of a termination's size to its :data:`PHYSICAL_RANGES` bound, at least 1
    (1: every size is physical); ``assess(...)["excess"]`` without the rest of the assessment."""
    return max([1.0] + [r for t in terminations for r, _ in _ratios(termination_sizes(t, frequency_unit))])


def assess(w: Witness, names: Sequence[str] | None = None, frequency_unit: float = 1.0) -> dict[str, Any]:
    """How observable a witness is: growth rate, e-folding time, termination sizes per port, and
    whether every size lies within :data:`PHYSICAL_RANGES` (else the worst excess, in words).
    The result is also stored in ``w.extra["observability"]``. ``frequency_unit``: the unit (rad/s)
    of the network's frequency variable (:func:`termination_sizes`); the growth rate is
    ``Re(pole) frequency_unit`` 1/s."""
    ports = []
    worst: tuple[float, str] = (1.0, "")
    for k, t in enumerate(w.terminations):
        sizes = termination_sizes(t, frequency_unit)
        name = names[k] if names is not None and k < len(names) else f"port {k}"
        ports.append({"port": name, **sizes})
        for ratio, q in _ratios(sizes):
            if ratio > worst[0]:
                lim = PHYSICAL_RANGES[q]
                unit = {"mass": "kg", "damping": "N s/m", "stiffness": "N/m"}[q]
                worst = (ratio, f"a {q} of {sizes[q]:.3g} {unit} at {name} (physical: <= {lim:g} {unit})")
    growth = float(w.pole.real) * frequency_unit if np.isfinite(w.pole.real) else float("nan")
    out = {
        "growth_rate": growth,
        "e_folding_time": 1.0 / growth if growth > 0 else float("inf"),
        "ports": ports,
        "physical": worst[0] <= 1.0,
        "excess": worst[0],
        "extreme": worst[1],
    }
    w.extra["observability"] = out
    return out


def rank_key(w: Witness, frequency_unit: float = 1.0) -> tuple[float, float]:
    """Sort key, most observable first: terminations within physical ranges (else by how far
    beyond), then the fastest growth (:func:`assess` with ``frequency_unit``, unless already assessed)."""
    obs = w.extra.get("observability") or assess(w, frequency_unit=frequency_unit)
    return (float(np.log10(max(obs["excess"], 1.0))), -float(obs["growth_rate"]))


# ---------------------------------------------------------------------------- rational terminations
def _clean(c: np.ndarray, omega: float) -> list[float]:
    """Coefficients (highest power first) with rounding residue dropped: terms ``c_k s^k`` below
    ``1e-14`` of the polynomial's largest term at ``|s| = omega`` (a threshold on ``|c_k|`` alone
    would drop genuine coefficients ``~ omega^k`` of a termination realized at a low frequency)."""
    c = np.asarray(c, dtype=float)
    with np.errstate(over="ignore", under="ignore"):
        size = np.abs(c) * float(omega) ** np.arange(c.size - 1, -1, -1)
    c = np.where(size <= 1e-14 * np.max(size, initial=0.0), 0.0, c)
    c = strip_leading_zeros(c)
    return [float(v) for v in c] if c.size else [0.0]


def _pr_parts(
    t0: np.ndarray, delta: float
) -> tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The blocks of the positive-real termination through ``t0 + delta I`` (:func:`pr_realization`,
    :func:`pr_descriptor`): ``(m, A, skew(B), eigenvalues and eigenvectors of sym(B), scale)`` with
    ``A = Re t0 + delta I``, ``B = Im t0`` and ``scale = max |t0|``."""
    t0 = np.atleast_2d(np.asarray(t0, dtype=complex))
    m = t0.shape[0]
    b = t0.imag
    lam, vec = np.linalg.eigh(0.5 * (b + b.T))
    return m, t0.real + delta * np.eye(m), 0.5 * (b - b.T), lam, vec, max(float(np.max(np.abs(t0))), 1e-300)


def pr_realization(t0: np.ndarray, omega: float, delta: float = 0.0, resonant: float = 0.0) -> Entries:
    """Real-rational positive-real ``T(s)`` with ``T(j omega) = t0 + delta I``.

    Parameters
    ----------
    t0
        ``m x m`` complex matrix with ``He t0 > 0``.
    omega
        Frequency (rad/s), ``> 0``.
    delta
        Constant added to the diagonal.
    resonant
        ``c >= 0``: add ``c (r(s) - 1) I`` with the band-pass ``r(s) = s w / (s^2 + s w + w^2)``
        (``r(j omega) = 1``, ``0 <= Re r(jw) <= 1``), which gives a static ``t0`` dynamics of its
        own. ``T`` is positive real when ``delta - c > -lambda_min(He t0)``.

    Returns
    -------
    list
        ``m x m`` nested list of ``{"num", "den"}`` entries.
    """
    m, a, bk, lam, vec, scale = _pr_parts(t0, delta)
    bplus = (vec * np.maximum(lam, 0.0)) @ vec.T
    bminus = (vec * np.maximum(-lam, 0.0)) @ vec.T
    small = 1e-14 * scale
    factors = []
    bminus_on, skew_on = bool(np.any(np.abs(bminus) > small)), bool(np.any(np.abs(bk) > small))
    if bminus_on:
        factors.append(np.array([1.0, 0.0]))  # B- w / s
    if skew_on:
        factors.append(np.array([1.0, omega]))  # skew(B) (s - w) / (s + w)
    if resonant > 0:
        factors.append(np.array([1.0, omega, omega**2]))  # c (r(s) - 1)
    den = np.array([1.0])
    for fac in factors:
        den = np.convolve(den, fac)
    size = den.size + 1  # every numerator term has degree <= deg(den) + 1

    def padded(c: np.ndarray) -> np.ndarray:
        out = np.zeros(size)
        out[size - c.size :] = c
        return out

    # the numerator of each term over the common denominator, highest power first
    p_a = padded(den)
    p_plus = padded(np.convolve(den, [1.0, 0.0]) / omega)
    p_minus = padded(omega * _quotient(den, np.array([1.0, 0.0]))) if bminus_on else np.zeros(size)
    p_skew = padded(np.convolve([1.0, -omega], _quotient(den, np.array([1.0, omega])))) if skew_on else 0.0
    p_res = 0.0
    if resonant > 0:
        p_res = padded(resonant * np.convolve([-1.0, 0.0, -(omega**2)], _quotient(den, factors[-1])))
    nums = a[:, :, None] * p_a + bplus[:, :, None] * p_plus
    nums = nums + np.where(np.abs(bminus) > small, bminus, 0.0)[:, :, None] * p_minus
    nums = nums + np.where(np.abs(bk) > small, bk, 0.0)[:, :, None] * p_skew
    nums[np.arange(m), np.arange(m)] += p_res
    dl = [float(v) for v in den]
    out = [[{"num": _clean(nums[i, j], omega), "den": list(dl)} for j in range(m)] for i in range(m)]
    # the evaluator of these entries, from the same coefficients (no parsing when a loop evaluates them)
    rows = [[(np.asarray(e["num"], dtype=float), den) for e in row] for row in out]
    _remember(out, RationalMatrix.from_pairs(rows))
    return out


def pr_descriptor(t0: np.ndarray, omega: float, delta: float = 0.0, resonant: float = 0.0) -> cl.Descriptor:
    """A minimal descriptor realization of :func:`pr_realization`'s ``T(s)`` (the same arguments).

    Term by term, each on the range of its coefficient: ``B+ s / w`` as nilpotent pairs,
    ``B- w / s`` as integrators, ``skew(B) (s - w) / (s + w) = skew(B) - 2 w skew(B) / (s + w)`` as
    first-order lags, ``c (r(s) - 1) I`` as one band-pass pair per DOF. Built directly from the
    blocks (no entry polynomials, no Krylov reduction): what the closed-loop pencil of a witness
    search needs for each of its many trial terminations. The entries (:func:`pr_realization`)
    stay the witness's record and the loop matrix's independent route.
    """
    m, a, bk, lam, vec, scale = _pr_parts(t0, delta)
    small = 1e-14 * scale
    es, as_, bs_, cs = [], [], [], []
    d = a.copy()
    plus = lam > small
    if plus.any():  # B+ s / w = L L^T s: E = [[0, 0], [I, 0]], A = I, B = [L^T; 0], C = [0, -L]
        lp = vec[:, plus] * np.sqrt(lam[plus] / omega)
        r = lp.shape[1]
        e = np.zeros((2 * r, 2 * r))
        e[r:, :r] = np.eye(r)
        es.append(e)
        as_.append(np.eye(2 * r))
        bs_.append(np.vstack([lp.T, np.zeros((r, m))]))
        cs.append(np.hstack([np.zeros((m, r)), -lp]))
    minus = lam < -small
    if minus.any():  # B- w / s = L L^T w / s
        lm = vec[:, minus] * np.sqrt(-lam[minus])
        r = lm.shape[1]
        es.append(np.eye(r))
        as_.append(np.zeros((r, r)))
        bs_.append(lm.T)
        cs.append(omega * lm)
    if np.any(np.abs(bk) > small):  # skew(B) - 2 w skew(B) / (s + w) on the range of skew(B)
        u, sv, vh = np.linalg.svd(bk)
        keep = sv > small
        r = int(keep.sum())
        es.append(np.eye(r))
        as_.append(-omega * np.eye(r))
        bs_.append(vh[keep])
        cs.append(-2.0 * omega * u[:, keep] * sv[keep])
        d = d + bk
    if resonant > 0:  # c (s w / (s^2 + s w + w^2) - 1) I: per DOF i, states (2 i, 2 i + 1)
        ar, br, cr = np.zeros((2 * m, 2 * m)), np.zeros((2 * m, m)), np.zeros((m, 2 * m))
        i0 = 2 * np.arange(m)
        ar[i0, i0 + 1] = 1.0
        ar[i0 + 1, i0] = -(omega**2)
        ar[i0 + 1, i0 + 1] = -omega
        br[i0 + 1, np.arange(m)] = 1.0
        cr[np.arange(m), i0 + 1] = resonant * omega
        es.append(np.eye(2 * m))
        as_.append(ar)
        bs_.append(br)
        cs.append(cr)
        d = d - resonant * np.eye(m)
    nx = sum(x.shape[0] for x in as_)
    e_all, a_all = np.zeros((nx, nx)), np.zeros((nx, nx))
    i = 0
    for e, aa in zip(es, as_, strict=True):
        k = aa.shape[0]
        e_all[i : i + k, i : i + k], a_all[i : i + k, i : i + k] = e, aa
        i += k
    b_all = np.vstack(bs_) if bs_ else np.zeros((0, m))
    c_all = np.hstack(cs) if cs else np.zeros((m, 0))
    return cl.Descriptor(e_all, a_all, b_all, c_all, d)


_PARSED: dict[int, tuple[Entries, RationalMatrix]] = {}
"""The last few termination entries parsed, by identity (a Newton search evaluates one set often)."""


def _remember(entries: Entries, rm: RationalMatrix) -> RationalMatrix:
    if len(_PARSED) >= 64:
        _PARSED.clear()
    _PARSED[id(entries)] = (entries, rm)
    return rm


def _block_eval(entries: Entries, s: np.ndarray) -> np.ndarray:
    hit = _PARSED.get(id(entries))
    if hit is None or hit[0] is not entries:
        return _remember(entries, RationalMatrix.from_entries(entries))(s)
    return hit[1](s)


def blocks_from_eigvec(z: np.ndarray, x: np.ndarray, ports: Sequence[int]) -> list[np.ndarray] | None:
    """Blocks ``T_k`` (impedance) with ``He T_k = c_k I > 0`` and ``det(Z + blkdiag(T_k)) = 0``.

    ``z`` is the impedance at one frequency, ``x`` the log-scalings of the structured margin's
    optimum. Returns ``None`` when some block has ``Re(v_k^H y_k) >= 0`` (not at a smooth
    optimum).
    """
    zs = scaled(z, x, ports)
    lam, vec = np.linalg.eigh(0.5 * (zs + zs.conj().T))
    v = vec[:, 0]
    y = zs @ v
    b = block_index(ports)
    blocks = []
    for k, m in enumerate(ports):
        vk, zk = v[b == k], -y[b == k]
        nv = float(np.vdot(vk, vk).real)
        if nv <= 1e-24:
            if np.linalg.norm(zk) > 1e-12 * max(np.linalg.norm(y), 1e-300):
                return None
            blocks.append(np.eye(m, dtype=complex))
            continue
        inner = np.vdot(vk, zk)  # v^H z
        c = inner.real / nv
        if c <= 1e-12 * max(abs(lam[0]), 1e-300):
            return None
        proj = np.outer(vk, vk.conj()) / nv
        zperp = zk - vk * (inner / nv)
        t = (inner / nv) * proj + (np.outer(zperp, vk.conj()) - np.outer(vk, zperp.conj())) / nv
        t = t + c * (np.eye(m) - proj)
        blocks.append(t)
    return blocks


def blocks_from_delta(delta: np.ndarray, ports: Sequence[int], roles: np.ndarray) -> list[np.ndarray] | None:
    """Impedance blocks from a destabilizing ``Delta`` of the network's own-form scattering matrix.

    ``T0 = (I + Delta)(I - Delta)^-1`` is the termination in the network's form; effort-driven
    ports (admittance role) are inverted to impedance form. ``None`` when a block has no finite
    impedance (``Delta_k`` with an eigenvalue 1 is a locked port, ``-1`` a free one in admittance role).
    """
    out = []
    off = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    for k, m in enumerate(ports):
        dk = delta[off[k] : off[k + 1], off[k] : off[k + 1]]
        try:
            tk = np.linalg.solve((np.eye(m) - dk).T, (np.eye(m) + dk).T).T
            if roles[off[k]] == 1:
                tk = np.linalg.inv(tk)
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(tk)):
            return None
        out.append(tk)
    return out


# ---------------------------------------------------------------------------- loop matrices
def _term_in_form(net: NPort, term_values: list[np.ndarray]) -> np.ndarray:
    """Block-diagonal termination matrix in the network's form (F = -T V in impedance terms)."""
    fsize = term_values[0].shape[0]
    t = np.zeros((fsize, net.n, net.n), dtype=complex)
    off = np.concatenate([[0], np.cumsum(net.ports)]).astype(int)
    eff = set(dof_indices(net.ports, net.effort_ports).tolist()) if net.form == "hybrid" else set()
    for k, tv in enumerate(term_values):
        lo, hi = off[k], off[k + 1]
        if net.form == "admittance" or lo in eff:
            tv = np.linalg.inv(tv)
        t[:, lo:hi, lo:hi] = tv
    return t


def _loop(net: NPort, terms: list[Entries], s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Loop matrix (singular exactly at a closed-loop pole) at each ``s``, and its size.

    Immittance forms: ``M + T`` with ``T`` in the network's form (size ``||M|| + ||T||``);
    scattering: ``I - S Gamma``, ``Gamma_k = (T_k - R)(T_k + R)^-1`` (size ``1 + ||S|| ||Gamma||``).
    """
    s = np.atleast_1d(np.asarray(s, dtype=complex))
    return _loop_of(net, net(s), [_block_eval(e, s) for e in terms])


def _loop_of(net: NPort, m: np.ndarray, tv: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_loop` from the network's values ``m`` and the terminations' values ``tv``."""
    if net.form == "scattering":
        r = net.reference
        gam = np.zeros_like(m)
        off = np.concatenate([[0], np.cumsum(net.ports)]).astype(int)
        for k, tk in enumerate(tv):
            eye = np.eye(tk.shape[-1])
            lo, hi = off[k], off[k + 1]
            gk = np.linalg.solve(np.swapaxes(tk + r * eye, -1, -2), np.swapaxes(tk - r * eye, -1, -2))
            gam[:, lo:hi, lo:hi] = np.swapaxes(gk, -1, -2)
        size = 1.0 + np.linalg.norm(m, axis=(-1, -2)) * np.linalg.norm(gam, axis=(-1, -2))
        return np.eye(net.n) - m @ gam, size
    t = _term_in_form(net, tv)
    return m + t, np.linalg.norm(m, axis=(-1, -2)) + np.linalg.norm(t, axis=(-1, -2))


def loop_residual(net: NPort, terms: list[Entries], s: complex) -> float:
    """``sigma_min`` of the loop matrix at ``s`` relative to its summands (0 at an exact pole)."""
    lmat, size = _loop(net, terms, np.array([s]))
    sv = np.linalg.svd(lmat[0], compute_uv=False)
    return float(sv[-1] / max(size[0], 1e-300))


def _poles(
    net: NPort,
    terms: list[Entries],
    system: cl.Descriptor | None,
    realized: list[cl.Descriptor] | None = None,
) -> np.ndarray | None:
    """Closed-loop poles from the pencil; ``realized``: the terminations' realizations, if built."""
    if net.rational is not None and net.rational.has_delay:
        return None
    if net.rational is None and net.statespace is None:
        return None
    try:
        return cl.closed_loop_poles(net, terms if realized is None else realized, system=system)
    except NetworkError:  # an ill-posed interconnection: no pole to report
        return np.zeros(0, complex)


def _poles_batch(
    net: NPort, system: cl.Descriptor | None, realized: list[list[cl.Descriptor]]
) -> list[np.ndarray] | None:
    """:func:`_poles` for several sets of realized terminations of one structure, in one batch."""
    if net.rational is None and net.statespace is None:
        return None
    if net.rational is not None and net.rational.has_delay:
        return None
    try:
        return cl.closed_loop_poles_batch(net, realized, system=system)
    except NetworkError:
        return [np.zeros(0, complex) for _ in realized]


def _newton_root(net: NPort, terms: list[Entries], s0: complex, iters: int = 60) -> complex | None:
    """Newton's method on ``det(loop(s))`` (normalized), for networks without a realization."""
    s = complex(s0)
    h = 1e-7 * max(1.0, abs(s))

    def f(z: complex) -> complex:
        with np.errstate(all="ignore"):
            return complex(np.linalg.det(_loop(net, terms, np.array([z]))[0][0]))

    for _ in range(iters):
        try:
            fs = f(s)
            df = (f(s + h) - f(s - h)) / (2 * h)
        except (np.linalg.LinAlgError, NetworkError):
            return None
        if not np.isfinite(fs) or df == 0 or not np.isfinite(df):
            return None
        step = fs / df
        cap = 0.25 * max(1.0, abs(s))  # damped: the return difference of a delay system oscillates
        if abs(step) > cap:
            step *= cap / abs(step)
        s -= step
        if abs(step) <= 1e-13 * max(1.0, abs(s)):
            break
    return s


def circle_residue_ratio(fun: Callable[[np.ndarray], np.ndarray], p: complex, r: float) -> float:
    """``||R|| / max_s r ||f(s)||`` with ``R = (1 / 2 pi j) oint f(s) ds`` over ``|s - p| = r``.

    ``f`` maps ``(F,)`` complex points to ``(F, n, n)`` values. About 1 when ``f`` has a pole
    inside the circle and nothing else near it, rounding level (``1e-14``) when ``f`` is analytic
    inside (the trapezoidal rule converges geometrically on a circle). 0 when ``r <= 0`` or ``f``
    is not finite on the circle.
    """
    res, size = circle_residue(fun, p, r)
    return float(np.linalg.norm(res) / size) if res is not None else 0.0


def circle_residue(
    fun: Callable[[np.ndarray], np.ndarray], p: complex, r: float
) -> tuple[np.ndarray | None, float]:
    """``(R, size)`` of :func:`circle_residue_ratio`: the residue ``(1 / 2 pi j) oint f(s) ds`` over
    ``|s - p| = r`` (trapezoidal rule, :data:`_CONFIRM_POINTS` points) and ``r max ||f(s)||`` on the
    circle, the scale of its rounding; ``(None, 0)`` when ``r <= 0``, ``f`` is not finite on the
    circle or vanishes there."""
    if not r > 0:
        return None, 0.0
    ring = r * np.exp(2j * np.pi * (np.arange(_CONFIRM_POINTS) + 0.5) / _CONFIRM_POINTS)
    with np.errstate(all="ignore"):
        try:
            vals = fun(p + ring)
        except (np.linalg.LinAlgError, NetworkError):
            return None, 0.0
    if not np.all(np.isfinite(vals)):
        return None, 0.0
    size = r * float(np.max(np.linalg.norm(vals, axis=(-1, -2))))
    if not size > 0:
        return None, 0.0
    return np.mean(ring[:, None, None] * vals, axis=0), size


def confirmation_radius(p: complex, others: np.ndarray | None = None) -> float:
    """Half of ``Re p``, at most 0.3 times the distance to the nearest other pole in ``others``."""
    r = 0.5 * p.real
    if others is not None and others.size:
        far = np.abs(others - p)
        far = far[far > 1e-12 * max(1.0, abs(p))]
        if far.size:
            r = min(r, 0.3 * float(np.min(far)))
    return r


def pole_confirmation(
    net: NPort, terms: list[Entries], p: complex, others: np.ndarray | None = None
) -> float:
    """How surely ``p`` is a closed-loop pole: the residue of the inverse loop matrix around it.

    ``L(s)^-1`` (``L`` the loop matrix of :func:`_loop`, from the network's and the terminations'
    own values, not from any realization) has a pole exactly where the closed loop has one.
    :func:`circle_residue_ratio` on the circle of :func:`confirmation_radius` (inside the open
    right half-plane): about 1 when a pole lies inside, rounding level when none does -- for
    instance at a fixed mode of a non-minimal realization, where ``L^-1`` stays analytic although
    ``L`` is nearly singular relative to its size.
    """
    return circle_residue_ratio(
        lambda s: np.linalg.inv(_loop(net, terms, s)[0]), p, confirmation_radius(p, others)
    )


Found = tuple[complex | None, float, str, float]


def _checked(net: NPort, terms: list[Entries], p: complex, poles: np.ndarray) -> Found:
    """A pencil eigenvalue with its residual and confirmation."""
    return p, loop_residual(net, terms, p), "descriptor pencil", pole_confirmation(net, terms, p, poles)


def _rhp_pole(
    net: NPort,
    terms: list[Entries],
    system: cl.Descriptor | None,
    guess: complex | None = None,
    realized: list[cl.Descriptor] | None = None,
    poles: np.ndarray | None = None,
) -> Found:
    """The confirmed closed-loop pole with the largest real part if it is in the open RHP.

    Returns ``(pole, residual, method, confirmation)`` (:func:`loop_residual`,
    :func:`pole_confirmation`). From the pencil, RHP eigenvalues are tried by decreasing real
    part and the first one confirmed is returned (a spurious eigenvalue does not hide a real pole).
    ``realized``: realizations of ``terms`` for the pencil (:func:`pr_descriptor`), and ``poles``
    the pencil's eigenvalues when already computed from them; the residual and the confirmation
    always evaluate the entries ``terms``.
    """
    if poles is None:
        poles = _poles(net, terms, system, realized)
    if poles is not None:
        rhp = poles[poles.real > _axis_tol(poles)]
        rhp = rhp[rhp.imag >= 0] if np.any(rhp.imag >= 0) else rhp
        first: Found = (None, float("nan"), "descriptor pencil", 0.0)
        for q in rhp[np.argsort(-rhp.real)][:8]:
            p = complex(q.real, abs(q.imag))  # a conjugate pair: the one in the upper half-plane
            found = _checked(net, terms, p, poles)
            if _accept(net, *found):
                return found
            if first[0] is None:
                first = found
        if guess is None or net.statespace is not None:
            return first
        # the pencil can lose a pole whose position rests on tiny differences of large entries
        # (a termination tuned to 1e-6 of the network's size): Newton on the loop's values
        p = _newton_root(net, terms, guess)
        if p is None or not p.real > _axis_tol(np.array([p]))[0]:
            return first
        found = (p, loop_residual(net, terms, p), "newton on det", pole_confirmation(net, terms, p, poles))
        return found if _accept(net, *found) else first
    if guess is None or net.is_sampled:
        return None, float("nan"), "none", 0.0
    p = _newton_root(net, terms, guess)
    if p is None or not p.real > _axis_tol(np.array([p]))[0]:
        return None, float("nan"), "newton on det", 0.0
    return p, loop_residual(net, terms, p), "newton on det", pole_confirmation(net, terms, p)


def _axis_tol(poles: np.ndarray) -> np.ndarray:
    """``1e-9 max(1, |p|)``: a pole this close to the imaginary axis is on it within rounding (the
    same rule as the unit-damper loop's stability), neither in the open RHP nor confirmable there
    (a residue circle of radius ``Re p / 2`` would be a few units in the last place)."""
    return 1e-9 * np.maximum(1.0, np.abs(poles))


def _accept(net: NPort, p: complex | None, res: float, method: str, confirmation: float) -> bool:
    """A pole is verified when it is in the open RHP, the loop matrix is singular there and the
    inverse loop matrix has a residue there (:func:`pole_confirmation` above ``1e-6``).

    For a state-space network the pencil is the exact closed loop, whose states may include modes
    hidden from the ports (the loop matrix is regular there): the pencil alone then suffices.
    """
    if p is None or not p.real > _axis_tol(np.array([p]))[0]:
        return False
    if net.statespace is not None and method == "descriptor pencil":
        return True
    return bool(res <= _RESIDUAL_OK and confirmation >= _CONFIRM_OK)


def _dampers(net: NPort, value_m_form: float) -> list[Entries]:
    """``R I`` in the network's form, as impedance entries (effort ports get ``1/R``)."""
    off = np.concatenate([[0], np.cumsum(net.ports)]).astype(int)
    eff = set(dof_indices(net.ports, net.effort_ports).tolist()) if net.form == "hybrid" else set()
    out = []
    for k, m in enumerate(net.ports):
        inv = net.form == "admittance" or off[k] in eff
        val = 1.0 / value_m_form if inv else value_m_form
        out.append([[{"num": [val if i == j else 0.0], "den": [1.0]} for j in range(m)] for i in range(m)])
    return out


# ---------------------------------------------------------------------------- witnesses
def unit_damper_witness(
    net: NPort,
    poles: np.ndarray | None = None,
    system: cl.Descriptor | None = None,
    guesses: Sequence[complex] = (),
) -> Witness:
    """Witness for an unstable unit-damper loop.

    ``poles`` are its closed-loop poles when known (descriptor pencil); without a realization
    (delays) Newton's method on ``det(M + I)`` starts from ``guesses``.
    """
    terms = _dampers(net, 1.0)
    found: Found = (None, float("nan"), "none", 0.0)
    rhp = np.zeros(0, complex) if poles is None else poles[poles.real > _axis_tol(poles)]
    if rhp.size:
        for q in rhp[np.argsort(-rhp.real)][:8]:
            p = complex(q.real, abs(q.imag))
            cand = _checked(net, terms, p, poles)
            if found[0] is None or _accept(net, *cand):
                found = cand
            if _accept(net, *found):
                break
    else:
        for g in [None, *guesses]:
            if g is None and (system is None and net.statespace is None):
                continue
            found = _rhp_pole(net, terms, system, g)
            if _accept(net, *found):
                break
    p, res, method, conf = found
    pole = complex("nan") if p is None else p
    ok = _accept(net, *found)
    return Witness("unit_dampers", terms, pole, None, res, ok, method, extra={"confirmation": conf})


def frequency_witness(
    net: NPort, omega: float, blocks: list[np.ndarray], system: cl.Descriptor | None = None
) -> Witness | None:
    """Realize the impedance blocks ``T0_k`` (``det(M(j omega) + T0) = 0``) and push the pole right."""
    if not (np.isfinite(omega) and omega > 0):
        return None
    mu0 = min(float(np.linalg.eigvalsh(0.5 * (t + t.conj().T))[0]) for t in blocks)
    if not mu0 > 0:
        return None
    jw = 1j * omega

    # the pushes to try, in order: per resonant term (none, then 0.5 mu0) the sign the first-order
    # sensitivity predicts, then the other, each a ladder of shifts (delta I enters the
    # realizations' feedthrough only). State-space networks: the pencil decides alone, so a push
    # without an RHP eigenvalue needs no entries and no confirmation; the first push's pencil alone
    # (it usually verifies), the rest of each resonant term's pushes in one batch.
    tried: list[tuple[float, float]] = []
    for resonant in (0.0, 0.5 * mu0):
        unshifted = [pr_descriptor(t, omega, 0.0, resonant) for t in blocks]
        tv = [r(np.array([jw, jw + 1e-6 * omega, jw - 1e-6 * omega])) for r in unshifted]
        sens = _sensitivity(net, jw, tv, 1e-6 * omega, 1e-6 * mu0)
        sign = 1.0 if sens.real >= 0 else -1.0
        deltas = [sgn * frac * mu0 for sgn in (sign, -sign) for frac in (0.3, 0.1, 0.03, 0.01, 1e-3)]
        realized = [[replace(r, d=r.d + d * np.eye(r.d.shape[0])) for r in unshifted] for d in deltas]
        ladder: list[np.ndarray | None] = [None] * len(deltas)
        first = 1 if resonant == 0.0 else 0  # the batch after the first push, or the whole second pass
        for i, delta in enumerate(deltas):
            tried.append((resonant, delta))
            if net.statespace is not None and i in (0, first):
                part = realized[:1] if i < first else realized[i:]
                more = _poles_batch(net, system, part)
                if more is not None:
                    ladder[i : i + len(more)] = more
            poles = ladder[i]
            if poles is not None and not np.any(poles.real > _axis_tol(poles)):
                continue
            terms = [pr_realization(t, omega, delta, resonant) for t in blocks]
            p, res, method, conf = _rhp_pole(net, terms, system, jw + sens * delta, realized[i], poles)
            if _accept(net, p, res, method, conf):
                return Witness(
                    "frequency",
                    terms,
                    p,  # type: ignore[arg-type]
                    float(omega),
                    res,
                    True,
                    method,
                    f"T(j w*) = T0, det(M + T0) = 0 at w* = {omega:.6g} rad/s, shifted by {delta:.3g}",
                    {"delta": delta, "resonant": resonant, "sensitivity": sens, "confirmation": conf},
                )
    # not verified (no realization, or the pole did not move right): report the marginal one
    base = [pr_realization(t, omega) for t in blocks]
    return Witness(
        "frequency",
        base,
        complex(jw),
        float(omega),
        loop_residual(net, base, jw),
        False,
        "none",
        "marginal pole at j w*; the push into the open RHP was not verified",
        {"tried": tried},
    )


def _sensitivity(net: NPort, jw: complex, tv: list[np.ndarray], hs: float, hd: float) -> complex:
    """``ds / d delta`` of the closed-loop pole at ``jw`` when every termination shifts by ``delta I``.

    ``tv``: the terminations' values at ``jw, jw + hs, jw - hs``. From the null vectors of the loop
    matrix ``L`` at ``jw`` and its central differences in ``s`` and in ``delta`` (``T +- hd I``).
    """
    pts = np.array([jw, jw + hs, jw - hs])
    loops = _loop_of(net, net(pts), tv)[0]
    m0 = net(pts[:1])
    at = [t[:1] for t in tv]
    lp = _loop_of(net, m0, [t + hd * np.eye(t.shape[-1]) for t in at])[0][0]
    lmn = _loop_of(net, m0, [t - hd * np.eye(t.shape[-1]) for t in at])[0][0]
    u_, _, vh = np.linalg.svd(loops[0])
    left, right = u_[:, -1], vh[-1].conj()
    dl_ds = (loops[1] - loops[2]) / (2 * hs)
    dl_dd = (lp - lmn) / (2 * hd)
    den = np.vdot(left, dl_ds @ right)
    return complex(-np.vdot(left, dl_dd @ right) / den) if den != 0 else 0j


def large_damper_witness(
    net: NPort, scale: float, system: cl.Descriptor | None = None, guesses: Sequence[complex] = ()
) -> Witness | None:
    """Dampers ``R I`` (``R`` from ``10 scale`` to ``1e8 scale``) that move a pole into the RHP.

    Without a realization (delays) Newton's method starts at the network's RHP poles ``guesses``.
    """
    for r in scale * 10.0 ** np.arange(1, 9):
        terms = _dampers(net, float(r))
        for g in [None, *guesses] if system is None else [None]:
            found = _rhp_pole(net, terms, system, None if g is None else g * (1 + 1e-3))
            if _accept(net, *found):
                break
        p, res, method, conf = found
        if _accept(net, *found):
            return Witness(
                "large_dampers",
                terms,
                p,
                None,
                res,
                True,
                method,
                f"dampers of {r:.3g} in the network's own form",
                {"confirmation": conf},
            )
    return None
