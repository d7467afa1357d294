"""Every verdict about one network, assembled in the schema of ``teleop analyze --json``.

The exact test decides absolute stability; the n-port passivity test decides passivity; the
published criteria (corrected) are reported beside them, each with whether it applies.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from analysis import criteria
from analysis.exact import ExactResult, absolute_stability, analysis_grid
from analysis.network import NPort
from analysis.results import CriterionResult, jsonable

__all__ = ["Analysis", "analyze"]

_CRITERIA = ("llewellyn", "raisbeck", "three_port", "nport_passivity", "block_two_port")


class Analysis:
    """All verdicts about one network.

    Attributes
    ----------
    exact
        The exact absolute-stability result.
    passivity
        The n-port passivity result (decides ``passive`` / ``not_passive``).
    criteria
        Every published criterion by name.
    """

    def __init__(self, exact: ExactResult, crit: dict[str, CriterionResult]) -> None:
        self.exact = exact
        self.criteria = crit
        self.passivity = crit["nport_passivity"]

    @property
    def passive(self) -> bool:
        return bool(self.passivity.holds)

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


def analyze(net: NPort, *, grid: np.ndarray | None = None) -> Analysis:
    """Run the exact test, the passivity test and every published criterion on ``net``.

    Parameters
    ----------
    net
        The network (any immittance form).
    grid
        Frequencies (rad/s); default designed from the network's poles and zeros.
    """
    grid = analysis_grid(net, grid)
    crit = {name: getattr(criteria, name)(net, grid=grid) for name in _CRITERIA}
    return Analysis(absolute_stability(net, grid=grid), crit)
