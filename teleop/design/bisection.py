"""Design by bisection: the largest or smallest value of one scenario key that keeps the design
admissible, each candidate decided by the exact absolute-stability test of the scenario as built.

Admissible (:func:`admissible`): the exact verdict is ``stable`` with a damping margin of at least
the required one (N s/m).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from analysis.exact import ExactResult, absolute_stability
from teleop.design.sweep import key_value, setting
from teleop.errors import UserError
from teleop.pipeline import build
from teleop.scenario import Scenario

__all__ = ["evaluate", "admissible", "bisect", "search_range"]


def evaluate(name: str, sets: Sequence[str], key: str, value: float) -> ExactResult:
    """The exact test of scenario ``name`` with ``--set`` lines ``sets`` and ``key = value``."""
    return absolute_stability(build(name, [*sets, setting(key, value)]).teleoperator)


def admissible(r: ExactResult, margin: float) -> bool:
    """Whether an exact result meets the design condition: ``stable`` with damping margin ``>= margin``."""
    return r.verdict == "stable" and r.damping_margin >= margin


def search_range(scn: Scenario, key: str, *, maximize: bool) -> tuple[float, float]:
    """The default search interval of ``key``: from its nominal value (the feasible end) to ten times
    it when maximizing, from zero to it when minimizing.

    Raises
    ------
    UserError
        The scenario has no nonzero nominal value of ``key``.
    """
    nominal = key_value(scn.raw, key)
    if nominal is None or nominal == 0:
        raise UserError(f"{key}: no nonzero nominal value in the scenario; give --range LO:HI")
    lo, hi = sorted((nominal, 10.0 * nominal) if maximize else (0.0, nominal))
    return lo, hi


def bisect(
    name: str,
    sets: Sequence[str],
    key: str,
    lo: float,
    hi: float,
    margin: float,
    *,
    maximize: bool,
    rtol: float = 1e-6,
) -> dict[str, Any]:
    """The largest (``maximize``) or smallest value of ``key`` in ``[lo, hi]`` that keeps the design
    :func:`admissible` (exact verdict ``stable``, damping margin ``>= margin``), by bisection.

    The feasible end (``lo`` when maximizing, ``hi`` when minimizing) must be feasible; when the other
    end is feasible too, it is the answer. Bisection assumes one boundary in between and stops when
    the bracket is below ``rtol * max(|lo|, |hi|, 1)``.

    Returns
    -------
    dict
        ``value`` (feasible side), ``infeasible`` (the other side of the final bracket or ``None``),
        ``result`` (:class:`ExactResult` at ``value``), ``evaluations``, ``found``.
    """
    good, bad = (lo, hi) if maximize else (hi, lo)
    r_good = evaluate(name, sets, key, good)
    count = 1
    if not admissible(r_good, margin):
        return {"found": False, "value": good, "infeasible": good, "result": r_good, "evaluations": count}
    r_bad = evaluate(name, sets, key, bad)
    count += 1
    if admissible(r_bad, margin):
        return {"found": True, "value": bad, "infeasible": None, "result": r_bad, "evaluations": count}
    width = rtol * max(abs(lo), abs(hi), 1.0)
    while abs(bad - good) > width:
        mid = 0.5 * (good + bad)
        r = evaluate(name, sets, key, mid)
        count += 1
        if admissible(r, margin):
            good, r_good = mid, r
        else:
            bad = mid
    return {"found": True, "value": good, "infeasible": bad, "result": r_good, "evaluations": count}
