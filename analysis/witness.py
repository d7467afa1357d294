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
summands, is recorded (``residual``; accepted below ``1e-6``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from analysis import descriptor as cl
from analysis.immittance import dof_indices
from analysis.mu import block_index, scaled
from analysis.network import NetworkError, NPort, RationalMatrix
from analysis.results import jsonable

__all__ = [
    "Witness",
    "pr_realization",
    "blocks_from_eigvec",
    "blocks_from_delta",
    "loop_residual",
    "unit_damper_witness",
    "frequency_witness",
    "large_damper_witness",
]

Entries = list[list[dict[str, list[float]]]]

_RESIDUAL_OK = 1e-6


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


# ---------------------------------------------------------------------------- rational terminations
def _clean(c: np.ndarray, scale: float) -> list[float]:
    c = np.where(np.abs(c) <= 1e-14 * scale, 0.0, c)
    c = np.trim_zeros(c, "f")
    return [float(v) for v in c] if c.size else [0.0]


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
    t0 = np.atleast_2d(np.asarray(t0, dtype=complex))
    m = t0.shape[0]
    a = t0.real + delta * np.eye(m)
    b = t0.imag
    bs = 0.5 * (b + b.T)
    bk = 0.5 * (b - b.T)
    lam, vec = np.linalg.eigh(bs)
    bplus = (vec * np.maximum(lam, 0.0)) @ vec.T
    bminus = (vec * np.maximum(-lam, 0.0)) @ vec.T
    scale = max(float(np.max(np.abs(t0))), 1e-300)
    small = 1e-14 * scale
    factors = []
    if np.any(np.abs(bminus) > small):
        factors.append(np.array([1.0, 0.0]))  # B- w / s
    if np.any(np.abs(bk) > small):
        factors.append(np.array([1.0, omega]))  # skew(B) (s - w) / (s + w)
    if resonant > 0:
        factors.append(np.array([1.0, omega, omega**2]))  # c (r(s) - 1)
    den = np.array([1.0])
    for fac in factors:
        den = np.polymul(den, fac)

    def others(skip: np.ndarray) -> np.ndarray:
        return np.polydiv(den, skip)[0]

    out: Entries = []
    for i in range(m):
        row = []
        for j in range(m):
            num = np.polyadd(a[i, j] * den, (bplus[i, j] / omega) * np.polymul(den, [1.0, 0.0]))
            if abs(bminus[i, j]) > small:
                num = np.polyadd(num, bminus[i, j] * omega * others(np.array([1.0, 0.0])))
            if abs(bk[i, j]) > small:
                num = np.polyadd(num, bk[i, j] * np.polymul([1.0, -omega], others(np.array([1.0, omega]))))
            if resonant > 0 and i == j:
                rest = others(np.array([1.0, omega, omega**2]))
                num = np.polyadd(num, resonant * np.polymul([-1.0, 0.0, -(omega**2)], rest))
            row.append({"num": _clean(np.asarray(num), scale), "den": [float(v) for v in den]})
        out.append(row)
    return out


def _block_eval(entries: Entries, s: np.ndarray) -> np.ndarray:
    return RationalMatrix.from_entries(entries)(s)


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


def blocks_from_delta(delta: np.ndarray, ports: Sequence[int], roles: np.ndarray) -> list[np.ndarray]:
    """Impedance blocks from a destabilizing ``Delta`` of the network's own-form scattering matrix.

    ``T0 = (I + Delta)(I - Delta)^-1`` is the termination in the network's form; effort-driven
    ports (admittance role) are inverted to impedance form.
    """
    out = []
    off = np.concatenate([[0], np.cumsum(ports)]).astype(int)
    for k, m in enumerate(ports):
        dk = delta[off[k] : off[k + 1], off[k] : off[k + 1]]
        tk = np.linalg.solve((np.eye(m) - dk).T, (np.eye(m) + dk).T).T
        if roles[off[k]] == 1:
            tk = np.linalg.inv(tk)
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
    m = net(s)
    tv = [_block_eval(e, s) for e in terms]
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


def _poles(net: NPort, terms: list[Entries], system: cl.Descriptor | None) -> np.ndarray | None:
    if net.rational is not None and net.rational.has_delay:
        return None
    if net.rational is None and net.statespace is None:
        return None
    try:
        return cl.closed_loop_poles(net, terms, system=system)
    except NetworkError:  # an ill-posed interconnection: no pole to report
        return np.zeros(0, complex)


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


def _rhp_pole(
    net: NPort, terms: list[Entries], system: cl.Descriptor | None, guess: complex | None = None
) -> tuple[complex | None, float, str]:
    """The closed-loop pole with the largest real part if it is in the open RHP."""
    poles = _poles(net, terms, system)
    if poles is not None:
        if poles.size == 0:
            return None, float("nan"), "descriptor pencil"
        k = int(np.argmax(poles.real))
        p = complex(poles[k])
        if p.real <= 1e-9 * max(1.0, abs(p)):
            return None, float("nan"), "descriptor pencil"
        # a conjugate pair: report the one in the upper half-plane
        p = complex(p.real, abs(p.imag))
        return p, loop_residual(net, terms, p), "descriptor pencil"
    if guess is None or net.is_sampled:
        return None, float("nan"), "none"
    p = _newton_root(net, terms, guess)
    if p is None or p.real <= 1e-9 * max(1.0, abs(p)):
        return None, float("nan"), "newton on det"
    return p, loop_residual(net, terms, p), "newton on det"


def _accept(net: NPort, p: complex | None, res: float, method: str) -> bool:
    """A pole is verified when it is in the open RHP and the loop matrix is singular there.

    For a state-space network the pencil is the exact closed loop, whose states may include modes
    hidden from the ports (the loop matrix is regular there): the pencil alone then suffices.
    """
    if p is None:
        return False
    return bool(res <= _RESIDUAL_OK or (net.statespace is not None and method == "descriptor pencil"))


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
    if poles is not None and poles.size and poles.real.max() > 0:
        p = complex(poles[int(np.argmax(poles.real))])
        p = complex(p.real, abs(p.imag))
        res = loop_residual(net, terms, p)
        method = "descriptor pencil"
        return Witness("unit_dampers", terms, p, None, res, _accept(net, p, res, method), method)
    found: tuple[complex | None, float, str] = (None, float("nan"), "none")
    for g in [None, *guesses]:
        if g is None and (system is None and net.statespace is None):
            continue
        found = _rhp_pole(net, terms, system, g)
        if _accept(net, *found):
            break
    p, res, method = found
    pole = complex("nan") if p is None else p
    return Witness("unit_dampers", terms, pole, None, res, _accept(net, p, res, method), method)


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

    tried: list[tuple[float, float]] = []
    for resonant in (0.0, 0.5 * mu0):

        def terms_at(delta: float, c: float = resonant) -> list[Entries]:
            return [pr_realization(t, omega, delta, c) for t in blocks]

        base = terms_at(0.0)

        def lm(terms: list[Entries], s: complex) -> np.ndarray:
            return _loop(net, terms, np.array([s]))[0][0]

        u_, _, vh = np.linalg.svd(lm(base, jw))
        left, right = u_[:, -1], vh[-1].conj()
        hs = 1e-6 * omega
        hd = 1e-6 * mu0
        dl_ds = (lm(base, jw + hs) - lm(base, jw - hs)) / (2 * hs)
        dl_dd = (lm(terms_at(hd), jw) - lm(terms_at(-hd), jw)) / (2 * hd)
        den = np.vdot(left, dl_ds @ right)
        sens = complex(-np.vdot(left, dl_dd @ right) / den) if den != 0 else 0j
        sign = 1.0 if sens.real >= 0 else -1.0
        for sgn in (sign, -sign):
            for frac in (0.3, 0.1, 0.03, 0.01, 1e-3):
                delta = sgn * frac * mu0
                terms = terms_at(delta)
                p, res, method = _rhp_pole(net, terms, system, jw + sens * delta)
                tried.append((resonant, delta))
                if _accept(net, p, res, method):
                    return Witness(
                        "frequency",
                        terms,
                        p,  # type: ignore[arg-type]
                        float(omega),
                        res,
                        True,
                        method,
                        f"T(j w*) = T0, det(M + T0) = 0 at w* = {omega:.6g} rad/s, shifted by {delta:.3g}",
                        {"delta": delta, "resonant": resonant, "sensitivity": sens},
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


def large_damper_witness(
    net: NPort, scale: float, system: cl.Descriptor | None = None, guesses: Sequence[complex] = ()
) -> Witness | None:
    """Dampers ``R I`` (``R`` from ``10 scale`` to ``1e8 scale``) that move a pole into the RHP.

    Without a realization (delays) Newton's method starts at the network's RHP poles ``guesses``.
    """
    for r in scale * 10.0 ** np.arange(1, 9):
        terms = _dampers(net, float(r))
        for g in [None, *guesses] if system is None else [None]:
            p, res, method = _rhp_pole(net, terms, system, None if g is None else g * (1 + 1e-3))
            if _accept(net, p, res, method):
                break
        if _accept(net, p, res, method):
            return Witness(
                "large_dampers",
                terms,
                p,
                None,
                res,
                True,
                method,
                f"dampers of {r:.3g} in the network's own form",
            )
    return None
