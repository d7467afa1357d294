"""The exact absolute-stability test of an n-port, its damping margin and mu peak, with witnesses.

Absolute stability of a network with block structure ``ports = [m_1, ..., m_p]`` (``docs/conventions.md``):
stable for every passive termination (positive-real ``m_k x m_k`` blocks). The test:

1. **Terminated stability.** The network closed by a unit damper on every DOF (poles of
   ``(M + I)^-1`` in its own form ``M``) must be stable: descriptor pencil for rational and
   state-space networks; the argument principle on ``det(M(jw) + I)`` for networks with delays
   (numerical); assumed for callable and sampled networks (``terminated_stable_assumed``).
2. **Structured margin over frequency.** ``eps(w) = sup_D lambda_min(He(D Z(jw) D^-1))`` on the
   impedance ``Z`` (:mod:`analysis.mu`); ``eps(w) >= 0`` exactly when ``mu(S(jw)) <= 1`` for up to
   three blocks. Evaluated on ``frequency_grid(net.characteristic_frequencies())`` (with delays
   also on :func:`analysis.frequency.delay_grid`: points across every period ``2 pi / T`` up to
   the band edge), or a given grid; every genuine local minimum (a dip beyond rounding) is
   refined by golden section in ``log w`` with warm-started scalings (the mu peaks by nested
   dense sampling, all peaks at once per level: :func:`analysis.frequency.zoom_minima`). The
   decision uses the grid's band (for the default grid: up to 4 decades beyond the outermost
   pole or zero; its two far end points, 10 decades out, resolve no finite damping against
   ``|Z|`` and only stand in for the limits).
3. **Limits** ``s -> 0`` and ``s -> infinity``: three samples a factor 10 apart outward from
   each end of the band (the asymptotic regime of a rational network). A monotone sequence
   decreasing beyond rounding that converges geometrically is extrapolated by Aitken's
   delta-squared (exact for a power-law tail ``e + c w^-a``); one that does not converge is a
   divergence (``-inf``); anything else counts with its sampled values. The same for mu. With
   delays the values oscillate in ``w`` without a limit at infinity: there the samples count as
   they are (the delay grid has sampled the periods up to the band edge).
4. **Network poles.** An RHP pole of ``M`` itself makes large dampers destabilizing.

Verdicts: ``unstable`` (only with a verified witness: its RHP pole recomputed from the closed
loop and confirmed by the residue of the inverse loop matrix around it, see
:mod:`analysis.witness`), ``marginal`` (margin zero within tolerance), ``stable`` (margin ``> 0``),
``inconclusive`` (more than three blocks and mu bounds straddling 1, or an instability that no
witness confirms). When the unit-damper witness does not verify, the loop is recomputed from the
unreduced realization (second route); if neither confirms a pole the verdict is
``inconclusive`` and ``detail`` gives both routes' largest real parts. A realization's RHP
network pole counts only where the network's values have a residue there; an ``unstable``
verdict never carries a positive damping margin, and an inconclusive one carries ``nan`` rather
than a positive margin.
A sample ``eps(w)`` counts as zero when ``|eps(w)| <= max(tol * median_w ||Z||_F, (1e-13 +
eps_mach kappa(w)) ||Z(jw)||_F)``: the first term is the user's tolerance on the network's typical
size, the second the rounding of ``eps`` where ``|Z|`` is large, with ``kappa(w)`` the condition
number of the values next to the impedance's known poles (:meth:`analysis.network.NPort.pole_condition`):
at relative distance ``delta`` from a lossless pole the Hermitian part of the computed ``Z`` carries
rounding that grows like ``1 / delta`` relative to ``|Z|`` (``1 / delta^2`` absolute), while a genuine
loss or gain there grows like ``|Z|`` alone. The minimum is chosen rounding-pessimistically
(smallest ``eps + allowance``).

The damping margin is the largest ``eps`` with ``Z - eps I`` absolutely stable: ``min_w eps(w)``
when ``Z + (1 - min(eps, 0)) I`` is stable (no jw-axis crossing can occur in between, since
``He(D(Z + r I)D^-1) > 0`` for ``r > -min eps``), else ``-inf``. Beside a pole of ``Z`` on the
imaginary axis whose residue no scaling makes Hermitian, ``eps(w)`` diverges to ``-inf``
(:func:`axis_poles`, from the Laurent term): the minimum is taken as that limit, not as the
resolution-bound value of the samples near the pole. Where the impedance form does not
exist (a singular pivot) the margin's sign, which is form independent, is taken on the network's
own form.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import numpy as np

from analysis import descriptor as cl
from analysis import immittance as imm
from analysis import mu as mumod
from analysis import witness as wit
from analysis.frequency import base_range, delay_grid, frequency_grid, refine_minima, zoom_minima
from analysis.network import NetworkError, NPort
from analysis.results import jsonable
from analysis.witness import Witness

__all__ = [
    "ExactResult",
    "impedance_values",
    "Witness",
    "absolute_stability",
    "analysis_grid",
    "port_scale",
    "MAX_PORT_SPREAD",
    "unit_damper_loop",
    "aitken_limit",
    "REFINE_ITERS",
    "ROUNDING",
    "POLE_ROUNDING",
    "ZERO_TOL",
    "POLE_TOL",
    "TerminatedLoop",
    "AxisPole",
    "axis_poles",
    "damping_margin_batch",
    "mu_upper_batch",
    "closed_loop_poles",
]

damping_margin_batch = mumod.damping_margin_batch
mu_upper_batch = mumod.mu_upper_batch
closed_loop_poles = cl.closed_loop_poles

REFINE_ITERS = 14
"""Golden-section steps per margin dip (the batched maps refine with the same count)."""
_REFINE_LEVELS = 5  # zoom levels per mu peak, each of _REFINE_POINTS samples in one call
_REFINE_POINTS = 15  # final bracket (2 / 16)^5 = 3e-5 of the first (a sharp peak's value rests on these)
ROUNDING = 1e-13
"""Rounding allowance of ``eps(w)``, relative to ``||Z(jw)||_F`` ..."""
POLE_ROUNDING = np.finfo(float).eps
"""... plus this times the pole condition ``kappa(w)`` (module docstring)."""
ZERO_TOL = 1e-9
"""Relative zero tolerance of the margin (``absolute_stability``'s ``tol``)."""
POLE_TOL = 1e-9
"""A pole is in the open right half-plane beyond ``POLE_TOL max(1, max |p|)``."""
_AXIS_RESIDUE = 1e-6  # an axis pole's residue relative to its contour's scale (witness._CONFIRM_OK's rule)
_AXIS_ROUNDING = 1e-12  # the contour residue's rounding relative to its scale
_AXIS_OFFSET = 1e-6  # relative distance of the sample beside a diverging axis pole
_EXTRAP = 10.0


@dataclass
class ExactResult:
    """Outcome of :func:`absolute_stability`.

    Attributes
    ----------
    verdict
        ``"stable"``, ``"marginal"``, ``"unstable"`` or ``"inconclusive"``.
    mu_peak, mu_peak_lower
        Upper and lower bounds of ``sup_w mu(S(jw))`` (unit reference; equal for <= 3 blocks).
    omega_peak
        Where the peak is attained (rad/s; ``0.0`` or ``inf`` for a limit).
    damping_margin
        N s/m on the impedance form; ``0.0`` when marginal; may be ``-inf``.
    omega_margin
        Where the margin is attained (rad/s; ``0.0`` or ``inf`` for a limit).
    terminated_stable, terminated_stable_assumed, terminated_poles_max_real
        The unit-damper closed loop: stable, assumed stable (no model), largest pole real part.
    witness
        For ``"unstable"``: passive terminations with an RHP closed-loop pole.
    exact
        True for up to three blocks (the bounds are exact).
    detail
        One sentence.
    extra
        Diagnostics (grid size, network poles, numbers behind the decision).
    """

    verdict: str
    mu_peak: float
    mu_peak_lower: float
    omega_peak: float
    damping_margin: float
    omega_margin: float
    terminated_stable: bool
    terminated_stable_assumed: bool
    terminated_poles_max_real: float | None
    witness: Witness | None
    exact: bool
    detail: str
    extra: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        wit = "" if self.witness is None else f", witness pole {complex(self.witness.pole):.6g}"
        return (
            f"<ExactResult {self.verdict}: damping margin {self.damping_margin:.6g} N s/m at "
            f"w = {self.omega_margin:.6g} rad/s, mu peak {self.mu_peak:.6g} "
            f"at w = {self.omega_peak:.6g} rad/s{wit}>"
        )

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (the witness included)."""
        d = asdict(self)
        d["witness"] = None if self.witness is None else self.witness.to_json()
        return jsonable(d)


# ---------------------------------------------------------------------------- frequency functions
def impedance_values(net: NPort, m: np.ndarray) -> np.ndarray | None:
    """Impedance values from the network's own-form values (``None`` where it does not exist)."""
    with np.errstate(all="ignore"):
        try:
            if net.form == "impedance":
                z = m
            elif net.form == "admittance":
                z = imm.y2z(m)
            elif net.form == "hybrid":
                z = imm.h2z(m, net.effort_dofs())
            else:
                z = imm.s2z(m, net.reference)
        except np.linalg.LinAlgError:
            return None
    return z if np.all(np.isfinite(z)) else None


def _scattering(net: NPort, m: np.ndarray, omega: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unit-reference scattering values and a rounding allowance for their mu.

    In the network's own immittance form (``S_Y = -S_Z``, ``S_H = J S_Z`` have the same mu).
    The allowance ``1e-14 cond(M + I)`` (``(M + I)^-1 = (I - S) / 2``) bounds the rounding of
    ``S`` where ``M + I`` is ill conditioned (for instance ``|M| -> infinity``, ``S -> unitary``).
    With the frequencies ``omega`` of an impedance-form network the relative rounding of ``M`` is
    ``1e-14 + eps_mach kappa(w)`` instead, with the pole condition ``kappa`` that the margin's
    allowance carries too (module docstring): next to a lossless pole the computed ``S`` carries
    the rounding of ``Z`` amplified by ``kappa``.
    """
    n = m.shape[-1]
    eye = np.eye(n)
    with np.errstate(all="ignore"):
        if net.form == "scattering" and net.reference == 1.0:
            s = m
            allow = 1e-14 * (1.0 + np.linalg.norm(m, axis=(-1, -2)))
        else:
            own = m if net.form != "scattering" else impedance_values(net, m)
            if own is None:
                return np.full(m.shape, np.inf + 0j), np.full(m.shape[:-2], np.inf)
            try:
                s = imm.z2s(own)
            except np.linalg.LinAlgError:
                return np.full(m.shape, np.inf + 0j), np.full(m.shape[:-2], np.inf)
            cond = np.linalg.norm(own + eye, axis=(-1, -2)) * np.linalg.norm(eye - s, axis=(-1, -2)) / 2.0
            rel = 1e-14
            if omega is not None and net.form == "impedance":
                rel = rel + POLE_ROUNDING * net.pole_condition(omega)
            allow = rel * cond
    bad = ~np.all(np.isfinite(s), axis=(-1, -2))
    s = np.where(bad[..., None, None], np.inf, s)
    return s, np.where(bad | ~np.isfinite(allow), np.inf, allow)


def _nearest(grid: np.ndarray, omega: np.ndarray) -> np.ndarray:
    lg = np.log(grid)
    lo = np.log(np.maximum(omega, 1e-300))
    k = np.clip(np.searchsorted(lg, lo), 1, grid.size - 1)
    return np.where(np.abs(lo - lg[k - 1]) <= np.abs(lg[k] - lo), k - 1, k)


class _Sweep:
    """eps(w) (on Z) or mu(w) (on S) over a grid, with warm-started evaluation anywhere.

    ``allow`` is the rounding allowance of each value (eps: ``(1e-13 + eps_mach kappa(w)) ||Z||_F``
    with the pole condition ``kappa`` of an impedance-form network; mu: see :func:`_scattering`);
    ``scale`` is ``||Z(jw)||_F``. ``grid_values``: the network's values on ``grid``, when already
    evaluated.
    """

    def __init__(
        self,
        net: NPort,
        grid: np.ndarray,
        kind: str,
        ports: tuple[int, ...],
        grid_values: np.ndarray | None = None,
    ) -> None:
        self.net, self.grid, self.kind, self.ports = net, grid, kind, ports
        self.own_form = False
        self.values, self.x, self.scale, self.allow = self.evaluate(grid, None, grid_values)

    def evaluate(
        self, omega: np.ndarray, x0: np.ndarray | None, m: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The swept quantity at ``omega`` (warm-started at ``x0``); ``m``: the network's values
        there, when already evaluated."""
        m = self.net.freqresp(omega) if m is None else m
        if self.kind == "eps":
            z = impedance_values(self.net, m)
            if z is None:  # sign-equivalent: the margin's sign is form independent
                self.own_form = True
                z = m
            mats = z
            scale = np.linalg.norm(z, axis=(-1, -2))
            kappa = self.net.pole_condition(omega) if self.net.form == "impedance" else 1.0
            allow = (ROUNDING + POLE_ROUNDING * kappa) * scale
        else:
            mats, allow = _scattering(self.net, m, omega)
            scale = np.ones(omega.shape)
        finite = np.all(np.isfinite(mats), axis=(-1, -2))
        vals = np.full(omega.shape, -np.inf if self.kind == "eps" else np.inf)
        xs = np.zeros(omega.shape + (len(self.ports) - 1,))
        if finite.any():
            start = None if x0 is None else x0[finite]
            if self.kind == "eps":
                vals[finite], xs[finite] = mumod.damping_margin_batch(mats[finite], self.ports, start)
            else:
                vals[finite], xs[finite] = mumod.mu_upper_with_scalings(
                    mats[finite], self.ports, start, 2.0 * allow[finite]
                )
        return vals, xs, np.where(finite, scale, np.inf), np.where(finite, allow, np.inf)

    def start(self, omega: np.ndarray) -> np.ndarray:
        """Warm starts at ``omega`` inside the grid: the optimal log-scalings interpolated linearly in
        ``log w`` between the two grid points around each (the nearest one's where either is not
        finite); beyond the grid, the end point's."""
        near = self.x[_nearest(self.grid, omega)]
        if self.x.shape[1] == 0 or self.grid.size < 2:
            return near
        lg, lo = np.log(self.grid), np.log(np.maximum(omega, 1e-300))
        k = np.clip(np.searchsorted(lg, lo), 1, self.grid.size - 1)
        t = np.clip((lo - lg[k - 1]) / (lg[k] - lg[k - 1]), 0.0, 1.0)[:, None]
        both = np.isfinite(self.values[k - 1]) & np.isfinite(self.values[k])
        mid = (1.0 - t) * self.x[k - 1] + t * self.x[k]
        return np.where(both[:, None], mid, near)

    def objective(self) -> Callable[[np.ndarray], np.ndarray]:
        """A warm-started function to minimize over frequency: eps, or -mu."""
        sign = 1.0 if self.kind == "eps" else -1.0

        def f(omega: np.ndarray) -> np.ndarray:
            return sign * self.evaluate(omega, self.start(omega))[0]

        return f

    def _refine(self) -> np.ndarray:
        """Refinement of every genuine local extremum (a dip beyond rounding), batched per level.

        Noise-level extrema (lossless networks: ``eps(w) ~ 1e-16 ||Z||`` everywhere) are left
        out; each kept extremum is handed to :func:`~analysis.frequency.refine_minima` (margin dips)
        or :func:`~analysis.frequency.zoom_minima` (mu peaks) as its own bracketing triple.
        """
        sign = 1.0 if self.kind == "eps" else -1.0
        v = sign * self.values
        a = self.allow
        if v.size < 3:
            return np.zeros(0)
        with np.errstate(invalid="ignore"):  # inf + -inf at a far end point: not an extremum
            mid = v[1:-1] + a[1:-1]
        keep = np.flatnonzero(np.isfinite(mid) & (mid < v[:-2]) & (mid < v[2:])) + 1
        if keep.size == 0:
            return np.zeros(0)
        tri = (keep[:, None] + np.arange(-1, 2)[None, :]).ravel()
        if self.kind == "mu":
            wr, _ = zoom_minima(
                self.objective(), self.grid[tri], v[tri], levels=_REFINE_LEVELS, points=_REFINE_POINTS
            )
        else:
            wr, _ = refine_minima(self.objective(), self.grid[tri], v[tri], iters=REFINE_ITERS)
        return wr

    def candidates(
        self, extrapolate: bool, band: tuple[float, float], axis: Sequence[AxisPole] = ()
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, float]]:
        """Samples the decision rests on: ``(omega, value, scale, allow, limits)``.

        The grid points inside ``band`` (the grid's far end points, ten decades beyond the
        features, carry no resolvable information about finite damping), the refined extrema,
        three samples a factor 10 apart outward from each end of the band, and the two limits;
        for each imaginary-axis pole in ``axis`` (:func:`axis_poles`, margin only) a sample
        :data:`_AXIS_OFFSET` beside it on its diverging side and the limit ``-inf`` there (with an
        infinite scale: no frequency for a witness).
        """
        inside = (self.grid >= band[0]) & (self.grid <= band[1])
        ws, vs, ss, al = (
            [self.grid[inside]],
            [self.values[inside]],
            [self.scale[inside]],
            [self.allow[inside]],
        )
        sign = 1.0 if self.kind == "eps" else -1.0
        limits = {}
        if extrapolate:
            # beside an axis pole where eps diverges the minimum is -inf: no dip refines it
            wr = self._refine() if not (axis and self.kind == "eps") else np.zeros(0)
            outward = _EXTRAP ** np.arange(3)
            ends = (("0", band[0] / outward), ("inf", band[1] * outward))
            beside = np.array([a.omega * (1.0 + a.side * _AXIS_OFFSET) for a in axis])
            # the refined extrema and the limit samples: one batched evaluation (pointwise, warm-started)
            pts_all = np.concatenate([wr, ends[0][1], ends[1][1], beside])
            v_all, _, sc_all, a_all = self.evaluate(pts_all, self.x[_nearest(self.grid, pts_all)])
            if wr.size:
                k = wr.size
                ws, vs, ss, al = ws + [wr], vs + [v_all[:k]], ss + [sc_all[:k]], al + [a_all[:k]]
            for e, (label, pts) in enumerate(ends):
                sl = slice(wr.size + 3 * e, wr.size + 3 * e + 3)
                v, sc, a = v_all[sl], sc_all[sl], a_all[sl]
                if label == "inf" and self.net.has_delay:  # exp(-jwT) oscillates: no limit to extrapolate
                    lim = sign * float(np.min(sign * v))
                else:
                    noise = np.array([np.max(a[np.isfinite(a)], initial=0.0)])
                    lim = sign * float(aitken_limit(sign * v[None], noise)[0])
                limits[label] = lim
                ws += [pts, np.array([0.0 if label == "0" else np.inf])]
                vs += [v, np.array([lim])]
                ss += [sc, sc[-1:]]
                al += [a, a[-1:]]
            if axis:
                k = wr.size + 2 * outward.size  # after the refined extrema and both ends' samples
                n = len(axis)
                ws += [beside, np.array([a.omega for a in axis])]
                vs += [v_all[k:], np.full(n, -np.inf)]
                ss += [sc_all[k:], np.full(n, np.inf)]
                al += [a_all[k:], np.zeros(n)]
        return np.concatenate(ws), np.concatenate(vs), np.concatenate(ss), np.concatenate(al), limits


def aitken_limit(vals: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Limits of sequences sampled outward at geometric frequencies (see module docstring), per row.

    ``vals`` (``(N, 3)``) are to be minimized; a monotone decrease beyond ``noise`` (``(N,)``) that
    converges geometrically is extrapolated (Aitken's delta-squared), one that does not is ``-inf``,
    anything else (or a row with a non-finite sample) is its smallest sample.
    """
    vals = np.asarray(vals, dtype=float)
    d1, d2 = vals[:, 1] - vals[:, 0], vals[:, 2] - vals[:, 1]
    low = np.min(vals, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        dec = (d1 < -noise) & (d2 < -noise)
        ext = np.minimum(vals[:, 2] - d2 * d2 / (d2 - d1), vals[:, 2])
        out = np.where(dec, np.where(d2 / d1 < 0.9, ext, -np.inf), low)
    return np.where(np.all(np.isfinite(vals), axis=1), out, low)


# ---------------------------------------------------------------------------- terminated stability
class TerminatedLoop(NamedTuple):
    """The unit-damper closed loop."""

    stable: bool
    assumed: bool
    max_real: float | None
    poles: np.ndarray | None  # from the descriptor pencil
    guesses: np.ndarray | None  # Newton starting points where there is no realization
    note: str


def unit_damper_loop(net: NPort, grid: np.ndarray, system: cl.Descriptor | None) -> TerminatedLoop:
    """Stability of the network closed by unit dampers on every DOF (see the module docstring).

    Parameters
    ----------
    net
        The network; delays are handled by the argument principle on ``det(M + I)``.
    grid
        Frequencies (rad/s) for the winding count.
    system
        Its descriptor realization, or ``None`` when there is no model (stability then assumed).
    """
    if net.has_delay:
        rp = net.rational.poles()  # type: ignore[union-attr]
        chars = net.characteristic_frequencies()
        cmax = max(float(np.max(chars, initial=1.0)), 1.0)
        tmax = float(np.max(net.rational.delay))  # type: ignore[union-attr]
        top = 1e4 * cmax
        dense = np.linspace(0.0, min(top, 4000.0 / tmax), 20001)[1:]
        w = np.unique(np.concatenate([grid[grid <= top], dense, [top]]))
        guesses = _root_guesses(net, w)
        if rp.size and np.max(rp.real) > 0:  # the argument principle would need the pole count
            note = "the rational part has an RHP pole; unit-damper stability not evaluated"
            return TerminatedLoop(True, True, None, None, guesses, note)
        sigma = 1e-9 * min(1.0, float(np.min(chars, initial=1.0)))
        zeros, defect = cl.rhp_zeros_by_winding(lambda s: cl.return_difference(net, s), w, sigma=sigma)
        note = f"argument principle on det(M + I) (numerical; integer defect {defect:.2g})"
        return TerminatedLoop(zeros == 0, False, None, None, guesses, note)
    if system is None:
        return TerminatedLoop(
            True, True, None, None, None, "no model of the network: unit-damper stability assumed"
        )
    poles = cl.unit_damper_poles(net, system=system)
    mr = float(np.max(poles.real)) if poles.size else None
    tol = POLE_TOL * max(1.0, float(np.max(np.abs(poles), initial=1.0)))
    return TerminatedLoop(mr is None or mr <= tol, False, mr, poles, None, "descriptor pencil")


def _root_guesses(net: NPort, omega: np.ndarray, count: int = 8) -> np.ndarray:
    """Starting points for Newton's method on ``det(M(s) + I)`` in the right half-plane.

    The deepest local minima of ``|det(M(jw) + I)|`` and a log-spaced set of frequencies, each
    moved right by 1, 10 and 30 % of its magnitude.
    """
    with np.errstate(all="ignore"):
        g = np.abs(cl.return_difference(net, 1j * omega))
    k = np.flatnonzero((g[1:-1] <= g[:-2]) & (g[1:-1] <= g[2:]) & (omega[1:-1] > 0)) + 1
    k = k[np.argsort(g[k])][:count]
    chars = net.characteristic_frequencies()
    lo, hi = (chars.min() / 10.0, chars.max() * 10.0) if chars.size else (omega[1], omega[-1])
    w = np.concatenate([omega[k], np.geomspace(lo, hi, 24)])
    return (1j * w[:, None] + w[:, None] * np.array([0.01, 0.1, 0.3])[None, :]).ravel()


class AxisPole(NamedTuple):
    """An imaginary-axis pole of ``Z`` beside which ``eps(w)`` diverges to ``-inf`` (:func:`axis_poles`)."""

    omega: float  # rad/s
    side: int  # +1: eps -> -inf as w -> omega from above; -1: from below
    ratio: float  # the residue's margin on that side over its size, ``< -ZERO_TOL``


def axis_poles(net: NPort, poles: np.ndarray) -> list[AxisPole]:
    """The poles of an impedance-form ``Z`` on the imaginary axis (within :data:`POLE_TOL`,
    ``w0 > 0``) beside which the structured margin diverges, by their Laurent term.

    Near ``j w0`` the values are ``Z(jw) ~ R / (j (w - w0))`` with the residue ``R``
    (:func:`analysis.witness.circle_residue` on the circle of radius ``0.3`` times the distance to
    the nearest other pole, at most ``0.1 |p|``, around it and every pole within ``1e-7 |p|``), so
    ``eps(w) ~ eps(-j R) / (w - w0)`` above ``w0`` and ``eps(j R) / (w0 - w)`` below (``eps`` is
    positively homogeneous): a negative ``eps(-+j R)`` is a divergence on that side,
    ``min_w eps(w) = -inf``, whatever a finite sampling near the pole would show. Both are zero
    exactly when some scaling makes ``R`` Hermitian (a lossless pole), where the next terms decide
    and the sampled dips stand. A pole counts only with a residue (``||R||`` at least
    :data:`_AXIS_RESIDUE` of the contour's scale; a mode hidden from the ports has none) and a
    divergence only beyond ``ZERO_TOL ||R||`` and the contour's rounding (:data:`_AXIS_ROUNDING`
    of its scale). Other forms and poles at ``s = 0`` (the limit ``w -> 0``) are not examined here.
    """
    if net.form != "impedance" or poles.size == 0:
        return []
    ports = tuple(int(k) for k in net.ports)
    tol = POLE_TOL * max(1.0, float(np.max(np.abs(poles))))
    on = poles[(np.abs(poles.real) <= tol) & (poles.imag > tol)]
    done: list[float] = []
    found: list[tuple[float, np.ndarray, float]] = []  # (w0, residue, contour scale)
    for p in on[np.argsort(on.imag)]:
        if any(abs(p.imag - w0) <= 1e-7 * abs(p) for w0 in done):
            continue
        done.append(float(p.imag))
        far = np.abs(poles - p)
        far = far[far > 1e-7 * abs(p)]
        r = min(0.1 * abs(p), 0.3 * float(np.min(far, initial=np.inf)))
        res, size = wit.circle_residue(net, complex(p), r)
        if res is not None and np.linalg.norm(res) >= _AXIS_RESIDUE * size:
            found.append((float(p.imag), res, size))
    if not found:
        return []
    # eps(-j R) and eps(j R) of every residue in one batch
    e, _ = mumod.damping_margin_batch(np.stack([f * res for _, res, _ in found for f in (-1j, 1j)]), ports)
    out: list[AxisPole] = []
    for k, (w0, res, size) in enumerate(found):
        side, norm = int(np.argmin(e[2 * k : 2 * k + 2])), float(np.linalg.norm(res))
        if e[2 * k + side] < -max(ZERO_TOL * norm, _AXIS_ROUNDING * size):
            out.append(AxisPole(w0, 1 if side == 0 else -1, float(e[2 * k + side] / norm)))
    return out


def _stable_with_dampers(net: NPort, r: float, system: cl.Descriptor | None) -> bool | None:
    if system is None:
        return None
    poles = cl.closed_loop_poles(net, [r] * net.n_ports, system=system)
    tol = POLE_TOL * max(1.0, float(np.max(np.abs(poles), initial=1.0)))
    return bool(poles.size == 0 or np.max(poles.real) <= tol)


# ---------------------------------------------------------------------------- main entry
def absolute_stability(
    net: NPort,
    *,
    grid: np.ndarray | None = None,
    tol: float = ZERO_TOL,
    margin_only: bool = False,
    frequency_unit: float = 1.0,
) -> ExactResult:
    """Decide absolute stability of ``net`` exactly (up to three blocks) and measure its margins.

    Parameters
    ----------
    net
        The network in impedance, admittance, hybrid or scattering form; one parameter set
        (use :func:`damping_margin_batch` for sweeps over parameter sets).
    grid
        Frequencies (rad/s, positive, increasing); default
        ``frequency_grid(net.characteristic_frequencies())``, or the sampled frequencies.
    tol
        Relative tolerance of the zero decision: ``eps(w)`` counts as zero when
        ``|eps(w)| <= max(tol * median_w ||Z(jw)||_F, (1e-13 + eps_mach kappa(w)) ||Z(jw)||_F)``
        (``kappa``: the pole condition, module docstring).
    margin_only
        Only what the verdict class and the damping margin need, for callers that show nothing else
        (the sampled gain map, which counts ``inconclusive`` as ``unstable``): a negative structured
        margin (with a stable unit-damper loop) is ``inconclusive`` without the frequency witness
        search (the most expensive step; ``unstable`` needs that verified witness), and for up to
        three blocks the mu sweep is skipped (``mu_peak``, ``mu_peak_lower`` and ``omega_peak`` are
        NaN). The margin, ``omega_margin`` and the terminated verdict are the same as without it.
    frequency_unit
        The unit (rad/s) of the network's frequency variable, for judging a witness's terminations
        against :data:`analysis.witness.PHYSICAL_RANGES` in SI units (:func:`analysis.witness.assess`):
        1 for a continuous network, ``2 / T`` for the Cayley image of a network sampled at period
        ``T``. It changes which witness is reported first, never a verdict or a margin.

    Returns
    -------
    ExactResult
    """
    if net.batch_shape:
        raise NetworkError("absolute_stability takes one parameter set; use damping_margin_batch for sweeps")
    ports = tuple(int(k) for k in net.ports)
    exact = len(ports) <= 3
    w = analysis_grid(net, grid)
    values = net.freqresp(w)  # the grid's values, shared by the sweeps and the zero scale
    logs = ~_delay_points(net, w, grid)
    zero_scale = _port_scale(net, w[logs], ports, values[logs])
    model = not net.is_sampled
    system = None
    if not net.has_delay and (net.rational is not None or net.statespace is not None):
        system = cl.descriptor_of(net)

    # ---- structured margin and mu over frequency (grid, refined extrema, limits)
    net_poles = cl.network_poles(net, system=system) if model else None
    axis = axis_poles(net, net_poles) if net_poles is not None else []
    eps_sw = _Sweep(net, w, "eps", ports, values)
    band = _band(net, w) if model else (float(w[0]), float(w[-1]))
    ew, ev, es, ea, elim = eps_sw.candidates(model, band, axis)
    # zero within max(tol * typical size, rounding allowance); the minimum chosen pessimistically
    # (over the log grid only: the delay grid's many points high in the band would weigh |Z| there)
    sized = np.isfinite(eps_sw.scale) & ~_delay_points(net, w, grid)
    typical = np.median(eps_sw.scale[sized]) if np.any(sized) else 1.0
    thr = np.maximum(tol * zero_scale, np.where(np.isfinite(ea), ea, 0.0))
    with np.errstate(invalid="ignore"):
        rel = np.where(np.isnan(ev), 0.0, ev / thr)  # < -1: negative, <= 1: zero
    k_min = int(np.argmin(np.where(np.isfinite(ea), ev + ea, ev)))
    eps_min, omega_margin = float(ev[k_min]), float(ew[k_min])
    negative = bool(np.min(rel) < -1.0)
    touches_zero = bool(np.min(rel) <= 1.0)

    skip_mu = margin_only and exact  # mu enters the verdict only beyond three blocks
    if not skip_mu:
        mu_sw = _Sweep(net, w, "mu", ports, values)
        mw, mv, _, ma, mlim = mu_sw.candidates(model, band)
        with np.errstate(invalid="ignore"):
            k_pk = int(np.argmax(np.where(np.isfinite(mv), mv - ma, mv)))
        mu_peak, omega_peak = float(mv[k_pk]), float(mw[k_pk])
    else:
        mu_peak = omega_peak = float("nan")
        mlim = None

    # ---- terminated stability and the network's own poles
    loop = unit_damper_loop(net, w, system)
    rhp_net = bool(
        net_poles is not None
        and net_poles.size
        and np.max(net_poles.real) > POLE_TOL * max(1.0, float(np.max(np.abs(net_poles))))
    )

    # ---- mu lower bound at the peak and at the margin frequency
    # (beside the axis pole where the margin diverges: not at the pole, where Z is infinite)
    at_pole = [a.omega * (1.0 + a.side * _AXIS_OFFSET) for a in axis if a.omega == omega_margin]
    near = at_pole[0] if at_pole else omega_margin
    probe = np.array([x for x in (omega_peak, near) if np.isfinite(x) and x > 0] or [w[-1]])
    mu_lower = float("nan") if skip_mu else 0.0
    if not skip_mu:
        s_probe, _ = _scattering(net, net.freqresp(probe))
        ok = np.all(np.isfinite(s_probe), axis=(-1, -2))
        if ok.any():
            _, xs = mumod.mu_upper_with_scalings(s_probe[ok], ports, mu_sw.x[_nearest(w, probe[ok])])
            mu_lower = float(np.max(mumod.mu_lower_batch(s_probe[ok], ports, scalings=xs)[0]))

    verdict, witness = "stable", None
    routes: dict[str, Any] = {}
    confirmed = np.zeros(0, complex)
    if rhp_net:  # a realization's RHP pole counts only where the network's values have a residue
        rhp = net_poles[net_poles.real > 0] if net_poles is not None else np.zeros(0)
        confirmed = _confirmed_network_poles(net, rhp, net_poles)
        routes = {"network_rhp_poles": rhp, "network_rhp_poles_confirmed": confirmed}
        rhp_net = bool(confirmed.size)
    net_pole_verdict = False
    loop_witness, loop_routes, loop = _unit_damper_routes(net, loop, system)
    routes.update(loop_routes)
    if not loop.stable:
        witness = loop_witness
        where = "" if loop.max_real is None else f", largest real part {loop.max_real:.4g} 1/s"
        detail = f"the network closed by unit dampers is unstable ({loop.note}{where})"
        if routes.get("second_route_confirmed"):
            detail += f"; confirmed by {routes['second_route']}"
        if witness.verified:
            verdict = "unstable"
        else:
            verdict = "inconclusive"
            detail += "; no pole confirmed by the inverse loop matrix" + _route_text(routes)
    elif negative:
        witness = (
            None if margin_only else _frequency_witness(net, ew, ev, es, rel, ports, system, frequency_unit)
        )
        where = f"eps = {eps_min:.4g} N s/m at {omega_margin:.4g} rad/s"
        if axis:
            where += (
                f"; eps diverges beside the imaginary-axis pole at {axis[0].omega:.6g} rad/s, "
                "whose residue no scaling makes Hermitian"
            )
        if witness is not None and witness.verified:
            verdict = "unstable"
            detail = f"a passive termination gives an RHP closed-loop pole ({where})"
        elif margin_only:
            verdict = "inconclusive"
            detail = f"the structured margin is negative ({where}); no witness searched (margin_only)"
        elif exact:
            verdict = "inconclusive"
            detail = (
                f"the structured margin is negative ({where}; mu lower bound {mu_lower:.4g}), "
                "but no witness termination with a confirmed RHP pole was found"
            )
        else:
            verdict = "inconclusive"
            detail = f"the D-scaled bound is negative but the mu lower bound is {mu_lower:.4g} <= 1"
    elif rhp_net:
        witness = wit.large_damper_witness(net, max(float(typical), 1.0), system, _as_list(confirmed))
        if witness is not None and witness.verified:
            verdict, net_pole_verdict = "unstable", True
            detail = (
                f"the network has a pole in the open RHP (s = {complex(confirmed[0]):.4g}): "
                "large dampers destabilize it"
            )
        else:
            verdict = "inconclusive"
            detail = (
                f"the network has a pole in the open RHP (s = {complex(confirmed[0]):.4g}), but no "
                f"large-damper witness verifies, while the structured margin is {eps_min:.4g} N s/m"
            )
    elif touches_zero:
        if exact or mu_lower >= 1.0 - 1e-6:
            verdict = "marginal"
            detail = "no passive termination destabilizes it, but the damping margin is zero"
        else:
            verdict = "inconclusive"
            detail = "the D-scaled margin is zero but the mu lower bound is below 1 (more than three blocks)"
    else:
        detail = f"absolutely stable with a damping margin of {eps_min:.4g} N s/m at {omega_margin:.4g} rad/s"

    # ---- the damping margin's value (largest eps with Z - eps I absolutely stable)
    zero = verdict == "marginal" or (verdict == "inconclusive" and touches_zero and not negative)
    margin = 0.0 if zero else eps_min
    if np.isfinite(margin) and (not loop.stable or margin < 0):
        if _stable_with_dampers(net, 1.0 - min(margin, 0.0), system) is False:
            margin = -np.inf
    if net_pole_verdict:
        margin = -np.inf  # a pole of Z stays a pole of Z - eps I: no eps makes it absolutely stable
    elif verdict == "inconclusive" and margin > 0:
        margin = float("nan")  # the routes disagree: no margin is claimed next to a possible RHP pole
    if verdict == "unstable" and witness is not None:
        obs = wit.assess(witness, net.names, frequency_unit)
        if not obs["physical"]:
            detail += f"; no witness within physical ranges found: the most observable needs {obs['extreme']}"
    if eps_sw.own_form:
        detail += "; the impedance form does not exist there: margin taken on the network's own form"
    if loop.assumed:
        detail += f"; {loop.note}"

    extra: dict[str, Any] = {
        "grid_points": int(w.size),
        "eps_limits": elim,
        "mu_limits": mlim,
        "terminated_method": loop.note,
        "network_rhp_pole": rhp_net,
        "mu_lower_at": probe,
        "eps_axis_poles": [a._asdict() for a in axis],
        **routes,
    }
    if net_poles is not None and net_poles.size:
        extra["network_poles_max_real"] = float(np.max(net_poles.real))
    return ExactResult(
        verdict=verdict,
        mu_peak=mu_peak,
        mu_peak_lower=min(mu_lower, mu_peak),
        omega_peak=omega_peak,
        damping_margin=float(margin),
        omega_margin=omega_margin,
        terminated_stable=bool(loop.stable),
        terminated_stable_assumed=bool(loop.assumed),
        terminated_poles_max_real=loop.max_real,
        witness=witness if verdict == "unstable" else None,
        exact=exact,
        detail=detail,
        extra=extra,
    )


MAX_PORT_SPREAD = 1e12
"""Largest ratio of the network's size (median ``||Z(jw)||_F``) to its smallest port's: beyond it the
rounding of the largest entries (``1e-13 ||Z||``) swamps the damping of the smallest port, and no
verdict can be resolved in double precision (measured: a resistive counterexample scaled ``D Z D``
keeps its verdict up to a ratio of ``1e12`` and loses it at ``1e14``)."""


def port_scale(net: NPort, grid: np.ndarray | None = None) -> float:
    """The smallest port's typical size on the analysis grid (:func:`analysis_grid`), the size the
    exact test's zero tolerance is relative to; checked first by :func:`analysis.verdicts.analyze`.

    Raises
    ------
    NetworkError
        The network is more than :data:`MAX_PORT_SPREAD` times larger than its smallest port.
    """
    w = analysis_grid(net, grid)
    return _port_scale(net, w[~_delay_points(net, w, grid)], tuple(int(k) for k in net.ports))


def _port_scale(net: NPort, w: np.ndarray, ports: tuple[int, ...], values: np.ndarray | None = None) -> float:
    """The size the zero decision's tolerance is relative to: the smallest port's typical size.

    ``eps`` is a damping every port must supply, so it is small or not against the port with the
    smallest self-impedance: ``min_k median_w ||Z_kk(jw)||_F`` over the ports whose diagonal block
    is not zero (the median of ``||Z(jw)||_F`` where every one is; 1 where the impedance form does
    not exist). A size of the whole matrix would hide a real negative margin of a port ``1e10``
    times smaller than another (a per-port scaling ``D Z D`` leaves every verdict unchanged, not
    ``||Z||``). ``values``: the network's values at ``w``, when already evaluated.

    Raises
    ------
    NetworkError
        The network is more than :data:`MAX_PORT_SPREAD` times larger than its smallest port.
    """
    with np.errstate(all="ignore"):
        z = impedance_values(net, net.freqresp(w) if values is None else values) if w.size else None
    if z is None:
        return 1.0
    b = mumod.block_index(ports)
    sizes = [
        float(np.median(np.linalg.norm(z[:, b == k][:, :, b == k], axis=(-1, -2)))) for k in range(len(ports))
    ]
    whole = float(np.median(np.linalg.norm(z, axis=(-1, -2))))
    nonzero = [v for v in sizes if v > 0 and np.isfinite(v)]
    if not nonzero:
        return whole if whole > 0 and np.isfinite(whole) else 1.0
    smallest = min(nonzero)
    if whole > MAX_PORT_SPREAD * smallest:
        k = sizes.index(smallest)
        raise NetworkError(
            f"the network (median |Z| {whole:.3g}) is {whole / smallest:.3g} times larger than its port {k} "
            f"(median |Z_kk| {smallest:.3g}): outside the numerically meaningful range (at most "
            f"{MAX_PORT_SPREAD:g}; rescale the ports' units)"
        )
    return smallest


def _unit_damper_routes(
    net: NPort, loop: TerminatedLoop, system: cl.Descriptor | None
) -> tuple[Witness | None, dict[str, Any], TerminatedLoop]:
    """The unit-damper loop decided by both routes when the first finds an RHP eigenvalue.

    Returns the witness (verified when a pole is confirmed), the second route's numbers and the
    loop. When no RHP eigenvalue of the reduced realization is a pole of the inverse loop matrix
    and the unreduced realization's loop has none beyond rounding (``1e-9 |p|``), the eigenvalue
    is spurious and the loop is stable: the returned loop says so in its note.
    """
    if loop.stable:
        return None, {}, loop
    witness = wit.unit_damper_witness(net, loop.poles, system, _as_list(loop.guesses))
    if witness.verified:
        return witness, {}, loop
    second, routes = _unit_damper_second_route(net)
    if second is not None and second.verified:
        return second, routes, loop
    mr, poles = routes.get("second_route_max_real"), routes.pop("second_route_poles", None)
    if mr is not None and poles is not None and mr <= POLE_TOL * max(1.0, float(np.max(np.abs(poles)))):
        note = (
            f"{loop.note}: the reduced realization's RHP eigenvalue (largest real part "
            f"{loop.max_real:.4g} 1/s) is no pole of the inverse loop matrix and the unreduced "
            f"realization's loop is stable (largest real part {mr:.4g} 1/s): rejected as spurious"
        )
        return None, routes, loop._replace(stable=True, note=note)
    return witness, routes, loop


def _unit_damper_second_route(net: NPort) -> tuple[Witness | None, dict[str, Any]]:
    """The unit-damper loop recomputed from the unreduced, frequency-scaled realization.

    Each entry of the rational matrix is realized on its own (no Krylov reduction, the prime
    suspect of a spurious eigenvalue); the extra modes of that realization are fixed modes at
    entry poles, which :func:`analysis.witness.pole_confirmation` rejects (the inverse loop
    matrix is analytic there). Returns the witness built from its eigenvalues (verified when one
    of them is confirmed) and the numbers behind it.
    """
    if net.rational is None or net.has_delay:
        return None, {"second_route": "none (no finite realization)"}
    full = cl.descriptor_from_rational(net.rational, minimal=False)
    poles = cl.unit_damper_poles(net, system=full)
    mr = float(np.max(poles.real)) if poles.size else None
    second = wit.unit_damper_witness(net, poles, full)
    info = {
        "second_route": "the unreduced realization's unit-damper loop",
        "second_route_max_real": mr,
        "second_route_confirmed": bool(second.verified),
        "second_route_poles": poles,
    }
    return second, info


def _route_text(routes: dict[str, Any]) -> str:
    mr = routes.get("second_route_max_real")
    if mr is None:
        return ""
    ok = routes["second_route_confirmed"]
    return f"; {routes['second_route']}: largest real part {mr:.4g} 1/s (confirmed: {ok})"


def _confirmed_network_poles(net: NPort, rhp: np.ndarray, poles: np.ndarray | None) -> np.ndarray:
    """The RHP poles of the realization at which the network's own values have a residue."""
    out = [
        p
        for p in rhp
        if wit.circle_residue_ratio(net, complex(p), wit.confirmation_radius(complex(p), poles)) >= 1e-6
    ]
    return np.array(out, complex)


def _band(net: NPort, w: np.ndarray) -> tuple[float, float]:
    """The frequency band the decision samples: the base range of :func:`frequency_grid`.

    Four decades beyond the outermost characteristic frequency (at least ``1e-3 .. 1e4``
    rad/s), clipped to the grid. Beyond it ``|Z|`` can be so large that rounding hides finite
    damping; the limit analysis samples outward from the band's ends instead.
    """
    lo, hi = base_range(net.characteristic_frequencies())
    lo, hi = max(lo, float(w[0])), min(hi, float(w[-1]))
    return (lo, hi) if lo < hi else (float(w[0]), float(w[-1]))


def _as_list(x: np.ndarray | None) -> list[complex]:
    return [] if x is None else [complex(v) for v in np.ravel(x)]


def _delay_points(net: NPort, w: np.ndarray, grid: np.ndarray | None) -> np.ndarray:
    """Which points of the default grid ``w`` the delay grid added (none for a given grid)."""
    if grid is not None or net.is_sampled or not net.has_delay:
        return np.zeros(w.shape, dtype=bool)
    chars = net.characteristic_frequencies()
    added = delay_grid(net.rational.delay, base_range(chars))  # type: ignore[union-attr]
    return np.isin(w, added) & ~np.isin(w, frequency_grid(chars))


def analysis_grid(net: NPort, grid: np.ndarray | None = None) -> np.ndarray:
    """The frequencies (rad/s) every verdict about ``net`` is computed on: the one grid rule.

    Default: :func:`analysis.frequency.frequency_grid` of the network's characteristic
    frequencies, or the positive sampled frequencies of sampled data. A given ``grid`` is sorted
    and checked (at least 3 positive finite frequencies; for sampled data, sampled ones).

    Raises
    ------
    NetworkError
        A grid that does not meet those conditions.
    """
    if net.is_sampled:
        known = net.omega[net.omega > 0]  # type: ignore[index]
        if grid is None:
            return known
        g = np.unique(np.asarray(grid, dtype=float))
        if not np.all(np.isin(g, known)):
            raise NetworkError("a sampled network is only known at its sampled frequencies")
        return g
    if grid is None:
        chars = net.characteristic_frequencies()
        g = frequency_grid(chars)
        if net.has_delay:
            delays = net.rational.delay  # type: ignore[union-attr]
            g = np.unique(np.concatenate([g, delay_grid(delays, base_range(chars))]))
        return g
    g = np.unique(np.asarray(grid, dtype=float))
    if g.size < 3 or g[0] <= 0 or not np.all(np.isfinite(g)):
        raise NetworkError("the frequency grid needs at least 3 positive finite frequencies")
    return g


_TIERS = np.array([2.0, 100.0])
"""Bounds of the tiers of a witness candidate by its unshifted realization's excess over
:data:`analysis.witness.PHYSICAL_RANGES` (:func:`analysis.witness.excess`): up to twice the ranges
(it may be physical once pushed), up to a hundred times, beyond (:func:`_frequency_witness`)."""


def _frequency_witness(
    net: NPort,
    omega: np.ndarray,
    value: np.ndarray,
    scale: np.ndarray,
    rel: np.ndarray,
    ports: tuple[int, ...],
    system: cl.Descriptor | None,
    frequency_unit: float = 1.0,
) -> Witness | None:
    """Try the most negative finite frequencies: D-scaling eigenvector first, then the mu lower bound.

    Verified candidates are ranked by observability (terminations within physical ranges first, then
    the fastest growth; :func:`analysis.witness.rank_key`); the search stops at the first physical
    one (the first candidate, not the rest of its frequency) or after six frequencies. The
    frequencies are tried by the best tier of their candidates' unshifted realizations, by their
    excess over the physical ranges (:data:`_TIERS`; the pushes shift a realization by a fraction of
    its size only), in the order above within a tier, those beyond the first tier after the six
    frequencies' first-tier ones; the candidates after a first one in the first or the last tier are
    computed in the frequency's turn only. The candidates are those of the plain order; terminations
    that cannot be the physical witness are no longer pushed before one that can.
    """

    def rank(w: Witness) -> tuple[float, float]:
        return wit.rank_key(w, frequency_unit)

    finite = np.isfinite(omega) & (omega > 0) & (rel < -1.0) & np.isfinite(scale) & (scale > 0)
    # the strongest violation relative to the size of Z there (well-scaled terminations)
    order = np.flatnonzero(finite)[np.argsort((value / np.where(finite, scale, 1.0))[finite])]
    tried: list[float] = []
    best: Witness | None = None
    verified: list[Witness] = []  # ranked by observability (analysis.witness.rank_key)
    deferred: list[tuple[int, float, list[Callable[[], list[np.ndarray] | None]]]] = []

    def physical() -> bool:
        return bool(verified) and rank(min(verified, key=rank))[0] == 0.0

    def attempt(om: float, options: list[Callable[[], list[np.ndarray] | None]]) -> None:
        nonlocal best
        for make in options:
            blocks = make()
            if blocks is None:
                continue
            found = wit.frequency_witness(net, om, blocks, system)
            if found is not None and found.verified:
                verified.append(found)
            best = best or found
            if physical():
                return

    for k in order:  # the six frequencies: the most violating ones 1e-3 (relative) apart
        om = float(omega[k])
        if len(tried) < 6 and not any(abs(np.log(om / t)) < 1e-3 for t in tried):
            tried.append(om)
    if not tried:
        return None
    # their values, impedances and margins in one batch each (per frequency where a batch fails)
    m_all = net.freqresp(np.array(tried))
    z_all = impedance_values(net, m_all)
    rows = [slice(i, i + 1) for i in range(len(tried))]
    zs = [z_all[r] for r in rows] if z_all is not None else [impedance_values(net, m_all[r]) for r in rows]
    have = [i for i, z in enumerate(zs) if z is not None]
    eps_all, x_all = np.zeros(len(tried)), np.zeros((len(tried), len(ports) - 1))
    if have:
        eps_all[have], x_all[have] = mumod.damping_margin_batch(np.concatenate([zs[i] for i in have]), ports)
    for i, om in enumerate(tried):
        m, z = m_all[i : i + 1], zs[i]
        options: list[Callable[[], list[np.ndarray] | None]] = []
        if z is not None and eps_all[i] < 0:
            options.append(lambda z=z, x=x_all[i]: wit.blocks_from_eigvec(z[0], x, ports))
        s, _ = _scattering(net, m)
        if np.all(np.isfinite(s)):

            def from_delta(s: np.ndarray = s) -> list[np.ndarray] | None:
                low, delta = mumod.mu_lower_batch(s, ports)
                return wit.blocks_from_delta(delta[0], ports, cl.dof_roles(net)) if low[0] > 1.0 else None

            options.append(from_delta)
        tier = len(_TIERS)
        for i, make in enumerate(options):
            blocks = make()
            if blocks is None:
                continue
            excess = wit.excess([wit.pr_realization(t, om) for t in blocks], frequency_unit)
            tier = min(tier, int(np.searchsorted(_TIERS, excess)))
            options[i] = lambda blocks=blocks: blocks
            if tier in (0, len(_TIERS)):  # tried now, or far beyond: the rest examined in its turn
                break
        if tier == 0:
            attempt(om, options)
        else:
            deferred.append((tier, om, options))
        if physical():
            break
    for _, om, options in sorted(deferred, key=lambda d: d[0]):  # stable: the order above within a tier
        if physical():
            break
        attempt(om, options)
    return min(verified, key=rank) if verified else best
