"""The exact test's two frequency functions, as data to inspect or plot.

:func:`margin_response` evaluates, on a frequency grid, the structured damping margin
``eps(w) = sup_D lambda_min(He(D Z(jw) D^-1))`` (N s/m) and the D-scaled upper bound of
``mu(S(jw))`` (unit reference, block-diagonal uncertainty with the port sizes) -- the two curves whose
extrema :func:`analysis.exact.absolute_stability` decides on. Computing and drawing are apart (as in
python-control's ``*_response`` / ``*_plot`` pairs): :meth:`MarginResponse.plot` only draws.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from analysis import immittance as imm
from analysis.exact import analysis_grid, impedance_values
from analysis.mu import damping_margin_batch, mu_upper_batch
from analysis.network import NetworkError, NPort

__all__ = ["MarginResponse", "margin_response"]


@dataclass(frozen=True)
class MarginResponse:
    """``eps(w)`` and ``mu(w)`` of one network over frequency.

    Attributes
    ----------
    omega
        Frequencies, rad/s, shape ``(F,)``.
    damping
        Structured damping margin at each frequency, N s/m (N m s/rad on rotational DOFs),
        shape ``(F,)``; ``nan`` where the impedance form does not exist.
    mu
        D-scaled upper bound of ``mu(S(jw))`` (dimensionless), shape ``(F,)``; at most 1 on a
        frequency where no passive termination can close a loop pole on the axis.
    ports
        Block sizes of the structure.
    marks
        Where the analysis found its extrema: ``omega_margin`` / ``damping_margin`` and
        ``omega_peak`` / ``mu_peak`` (set by :meth:`analysis.verdicts.Analysis.plot`).
    """

    omega: np.ndarray
    damping: np.ndarray
    mu: np.ndarray
    ports: tuple[int, ...]
    marks: dict[str, float] = field(default_factory=dict)

    def __repr__(self) -> str:
        def rng(x: np.ndarray) -> str:
            ok = x[np.isfinite(x)]
            return f"[{ok.min():.4g}, {ok.max():.4g}]" if ok.size else "[-]"

        return (
            f"MarginResponse({self.omega.size} frequencies {self.omega[0]:.3g}..{self.omega[-1]:.3g} rad/s, "
            f"damping {rng(self.damping)} N s/m, mu {rng(self.mu)}, ports {list(self.ports)})"
        )

    def plot(self, ax: Any = None) -> Any:
        """Draw ``mu(w)`` and ``eps(w)`` on two log-frequency axes, their boundaries marked.

        Parameters
        ----------
        ax
            Two matplotlib axes ``(ax_mu, ax_eps)`` to draw into; by default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
            The figure: top ``mu`` with the line ``mu = 1`` (absolute-stability boundary), bottom the
            damping margin with ``eps = 0`` and the extrema the analysis found.
        """
        import matplotlib.pyplot as plt  # lazy: plotting is optional for the analysis

        if ax is None:
            fig, (a_mu, a_eps) = plt.subplots(2, 1, sharex=True, figsize=(7, 5.5), layout="constrained")
        else:
            a_mu, a_eps = ax
            fig = a_mu.figure
        a_mu.semilogx(self.omega, self.mu, color="C0", label="mu upper bound")
        a_mu.axhline(1.0, color="k", lw=0.8, ls="--", label="mu = 1 (boundary)")
        a_mu.set_ylabel("mu(S(jw))")
        a_eps.semilogx(self.omega, self.damping, color="C1", label="eps(w)")
        a_eps.axhline(0.0, color="k", lw=0.8, ls="--", label="eps = 0 (boundary)")
        a_eps.set_ylabel("damping margin (N s/m)")
        a_eps.set_xlabel("frequency (rad/s)")
        w_m, e_m = self.marks.get("omega_margin"), self.marks.get("damping_margin")
        if w_m is not None and e_m is not None and np.isfinite(e_m) and 0 < w_m < np.inf:
            a_eps.plot([w_m], [e_m], "o", color="C3", label=f"margin {e_m:.4g} N s/m")
        w_p, m_p = self.marks.get("omega_peak"), self.marks.get("mu_peak")
        if w_p is not None and m_p is not None and np.isfinite(m_p) and 0 < w_p < np.inf:
            a_mu.plot([w_p], [m_p], "o", color="C3", label=f"peak {m_p:.4g}")
        for a in (a_mu, a_eps):
            a.grid(True, which="both", alpha=0.3)
            a.legend(loc="best", fontsize="small")
        return fig


def margin_response(net: NPort, omega: np.ndarray | None = None) -> MarginResponse:
    """Evaluate the structured damping margin and the mu upper bound of ``net`` over frequency.

    Parameters
    ----------
    net
        The network, any immittance form; its port structure ``net.ports`` is the block structure.
    omega
        Frequencies, rad/s (positive); by default the grid the exact test uses
        (:func:`analysis.exact.analysis_grid`: designed from the network's poles and zeros, or the
        sampled frequencies of a sampled network).

    Returns
    -------
    MarginResponse

    Raises
    ------
    NetworkError
        Non-positive or non-finite frequencies; a network with batch axes.
    """
    if net.batch_shape:
        raise NetworkError(f"the network carries parameter sets (batch axes {net.batch_shape}); pick one")
    w = analysis_grid(net) if omega is None else np.atleast_1d(np.asarray(omega, dtype=float))
    if w.ndim != 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise NetworkError("frequencies must be a non-empty list of positive finite numbers (rad/s)")
    values = net.freqresp(w)
    z = _impedance(net, values)
    eps = np.full(w.size, np.nan)
    mu = np.full(w.size, np.nan)
    ok = np.all(np.isfinite(z), axis=(-1, -2))
    if np.any(ok):
        eps[ok] = damping_margin_batch(z[ok], net.ports)[0]
        with np.errstate(all="ignore"):
            try:
                s = imm.z2s(z[ok])
            except np.linalg.LinAlgError:
                s = None
        if s is not None:
            good = np.all(np.isfinite(s), axis=(-1, -2))
            vals = np.full(int(ok.sum()), np.nan)
            if np.any(good):
                vals[good] = mu_upper_batch(s[good], net.ports)
            mu[ok] = vals
    return MarginResponse(omega=w, damping=eps, mu=mu, ports=tuple(net.ports))


def _impedance(net: NPort, values: np.ndarray) -> np.ndarray:
    """Impedance values from the network's own form; ``nan`` at frequencies where it does not exist."""
    z = impedance_values(net, values)
    if z is not None:
        return z
    out = np.full(values.shape, np.nan + 0j)
    for k in range(values.shape[0]):
        zk = impedance_values(net, values[k : k + 1])
        if zk is not None:
            out[k] = zk[0]
    return out
