"""Every verdict about one network, assembled in the schema of ``teleop analyze --json``.

The exact test decides absolute stability; the n-port passivity test decides passivity; the
published criteria (corrected) are reported beside them, each with whether it applies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis import criteria
from analysis.exact import ExactResult, absolute_stability, analysis_grid, port_scale
from analysis.network import NetworkError, NPort
from analysis.response import MarginResponse, margin_response
from analysis.results import CriterionResult, jsonable
from analysis.witness import Witness

__all__ = ["Analysis", "analyze"]

_CRITERIA = ("llewellyn", "raisbeck", "three_port", "nport_passivity", "block_two_port")


class Analysis:
    """All verdicts about one network (what :func:`analyze` returns).

    Attributes
    ----------
    network
        The network analysed.
    grid
        The frequencies (rad/s) the criteria and the exact test were evaluated on.
    absolute_stability
        The exact absolute-stability result (:class:`analysis.exact.ExactResult`): ``.verdict``
        (``"stable"``, ``"marginal"``, ``"unstable"``, ``"inconclusive"``), ``.damping_margin``
        (N s/m), ``.mu_peak``, ``.witness``.
    passivity
        The n-port passivity result (:class:`analysis.results.CriterionResult`); ``.verdict`` is
        ``"passive"`` or ``"not_passive"``.
    criteria
        Every published criterion (corrected forms) by name: ``"llewellyn"``, ``"raisbeck"``,
        ``"three_port"``, ``"nport_passivity"``, ``"block_two_port"``; each says whether it applies.
    """

    def __init__(
        self,
        exact: ExactResult,
        crit: dict[str, CriterionResult],
        network: NPort | None = None,
        grid: np.ndarray | None = None,
    ) -> None:
        self.absolute_stability = exact
        self.criteria = crit
        self.passivity = crit["nport_passivity"]
        self.network = network
        self.grid = grid

    @property
    def exact(self) -> ExactResult:
        """The exact absolute-stability result (same object as :attr:`absolute_stability`)."""
        return self.absolute_stability

    @property
    def verdict(self) -> str:
        """The absolute-stability verdict: ``stable``, ``marginal``, ``unstable`` or ``inconclusive``."""
        return self.absolute_stability.verdict

    @property
    def damping_margin(self) -> float:
        """Damping margin, N s/m (N m s/rad on rotational DOFs): ``0.0`` when marginal, may be ``-inf``."""
        return float(self.absolute_stability.damping_margin)

    @property
    def mu_peak(self) -> float:
        """``sup_w mu(S(jw))`` (upper bound; exact for up to three port blocks); at most 1 when stable."""
        return float(self.absolute_stability.mu_peak)

    @property
    def witness(self) -> Witness | None:
        """For an ``unstable`` verdict: passive terminations with a verified right-half-plane pole."""
        return self.absolute_stability.witness

    @property
    def passive(self) -> bool:
        """Whether the network is passive (the corrected n-port test)."""
        return bool(self.passivity.holds)

    def __repr__(self) -> str:
        ports = list(self.network.ports) if self.network is not None else "?"
        held = [n for n, c in self.criteria.items() if c.applicable]
        return (
            f"<Analysis {self.verdict} (damping margin {self.damping_margin:.6g} N s/m, "
            f"mu peak {self.mu_peak:.6g}), {'passive' if self.passive else 'not passive'}; "
            f"ports {ports}; criteria applicable: {', '.join(held) or 'none'}>"
        )

    def response(self, omega: np.ndarray | None = None) -> MarginResponse:
        """``eps(w)`` and ``mu(w)`` over frequency, extrema marked.

        The default frequencies are the analysis grid within three decades of the network's poles
        and zeros (the whole grid when they are unknown).

        Raises
        ------
        NetworkError
            When the analysis was built without its network.
        """
        if self.network is None:
            raise NetworkError("this analysis does not hold its network: call analysis.analyze(net)")
        if omega is None:
            omega = self.grid
            cf = self.network.characteristic_frequencies()
            if omega is not None and cf.size:  # the band that shows something: 3 decades around
                inside = (omega >= cf.min() * 1e-3) & (omega <= cf.max() * 1e3)
                omega = omega[inside] if np.count_nonzero(inside) > 1 else omega
        resp = margin_response(self.network, omega)
        ex = self.absolute_stability
        marks = {
            "omega_margin": float(ex.omega_margin),
            "damping_margin": float(ex.damping_margin),
            "omega_peak": float(ex.omega_peak),
            "mu_peak": float(ex.mu_peak),
        }
        return MarginResponse(resp.omega, resp.damping, resp.mu, resp.ports, marks)

    def plot(self, omega: np.ndarray | None = None, ax: Any = None) -> Any:
        """Draw ``mu`` and the damping margin over frequency, boundaries and extrema marked.

        Parameters
        ----------
        omega
            Frequencies, rad/s (default: the analysis grid).
        ax
            Two matplotlib axes ``(ax_mu, ax_eps)``; by default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        fig = self.response(omega).plot(ax)
        fig.suptitle(
            f"{self.verdict}: damping margin {self.damping_margin:.4g} N s/m, mu peak {self.mu_peak:.4g}"
        )
        return fig

    def to_json(self) -> dict[str, Any]:
        """The ``teleop analyze --json`` schema (extra keys allowed)."""
        ex = self.exact.to_json()
        pas = self.passivity
        out = {
            "absolute_stability": ex,
            "passivity": {
                "verdict": "passive" if pas.holds else "not_passive",
                "min_eig": pas.extra.get("min_eig", pas.margin),
                "omega": pas.extra.get("omega", pas.omega),
                "failed": pas.failed,
                "detail": pas.detail,
            },
            "criteria": {
                name: {
                    "applicable": r.applicable,
                    "holds": r.holds if r.applicable else None,
                    "detail": r.detail,
                    "verdict": r.verdict,
                    "failed": r.failed,
                    "omega": r.omega,
                    "margin": r.margin,
                }
                for name, r in self.criteria.items()
            },
        }
        return jsonable(out)


def analyze(net: NPort, *, grid: np.ndarray | None = None, frequency_unit: float = 1.0) -> Analysis:
    """Run the exact test, the passivity test and every published criterion on ``net``.

    Parameters
    ----------
    net
        The network (any immittance form, ports as in ``net.ports``).
    grid
        Frequencies (rad/s); default designed from the network's poles and zeros.
    frequency_unit
        The unit (rad/s) of the network's frequency variable (``2 / T`` for the Cayley image of a
        sampled network), for judging a witness against physical ranges
        (:func:`analysis.exact.absolute_stability`).

    Returns
    -------
    Analysis
        ``.absolute_stability.verdict``, ``.damping_margin`` (N s/m), ``.mu_peak``,
        ``.passivity.verdict``, ``.criteria[name]``; ``.to_json()`` is what
        ``teleop analyze --json`` prints.

    Examples
    --------
    >>> import control
    >>> from analysis import NPort, analyze
    >>> a = analyze(NPort.from_control(control.tf([[[1, 0]]], [[[1, 2]]])))  # Z = s/(s+2)
    >>> a.absolute_stability.verdict, a.passivity.verdict
    ('marginal', 'passive')
    """
    if not net.batch_shape:
        port_scale(net, grid)  # a network beyond double precision is refused before any criterion
    grid = analysis_grid(net, grid)
    crit = {name: getattr(criteria, name)(net, grid=grid) for name in _CRITERIA}
    return Analysis(absolute_stability(net, grid=grid, frequency_unit=frequency_unit), crit, net, grid)
