"""Design by bisection: the largest or smallest value of one scenario key that keeps the design
admissible, each candidate decided by the exact absolute-stability test of the scenario as built.

Admissible (:func:`admissible`): the exact verdict is ``stable`` with a damping margin of at least
the required one (N s/m); on the ``hardware`` basis, ``passive`` with at least that much damping to
spare. The search runs over the values the scenario accepts, so that the
reported value, written as a ``--set`` line, is one ``teleop check`` runs and decides the same way:
a delay over whole samples of the scenario's ``dt`` (the sampled loop holds delays as sample
counts; :func:`sample_step`), and a value the scenario refuses (a gain that must be positive, a
delay that is negative) counts as not admissible.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from analysis.exact import ExactResult
from analysis.hardware import HardwareResult
from teleop.design.sweep import basis_result, key_value, setting
from teleop.errors import UserError
from teleop.pipeline import build
from teleop.scenario import Scenario

__all__ = ["evaluate", "admissible", "bisect", "search_range", "sample_step"]


def evaluate(
    name: str, sets: Sequence[str], key: str, value: float, basis: str = "sampled"
) -> ExactResult | HardwareResult | None:
    """The exact test of scenario ``name`` with ``--set`` lines ``sets`` and ``key = value``, on
    ``basis`` (:data:`teleop.design.sweep.BASES`); ``None`` when the scenario refuses the value (it is
    outside the admissible set)."""
    try:
        system = build(name, [*sets, setting(key, value)])
    except UserError:
        return None
    return basis_result(system, basis)


def admissible(r: ExactResult | HardwareResult | None, margin: float) -> bool:
    """Whether a result meets the design condition: ``stable`` with damping margin ``>= margin``; on
    the hardware basis (:class:`analysis.hardware.HardwareResult`) ``passive`` with damping to spare
    ``>= margin``."""
    if isinstance(r, HardwareResult):
        return r.verdict == "passive" and r.margin >= margin
    return r is not None and r.verdict == "stable" and r.damping_margin >= margin


def sample_step(scn: Scenario, key: str) -> float | None:
    """The grid the values of ``key`` live on: the scenario's ``dt`` for a delay, else ``None``."""
    return float(scn.dt) if "delay" in key.split(".") else None


def _on_grid(k: int, step: float) -> float:
    """``k`` samples of ``step`` written as the shortest decimal (``3 * 0.001`` is ``0.003``)."""
    return float(f"{k * step:.12g}")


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
    step: float | None = None,
    basis: str = "sampled",
) -> dict[str, Any]:
    """The largest (``maximize``) or smallest value of ``key`` in ``[lo, hi]`` that keeps the design
    :func:`admissible` (exact verdict ``stable``, damping margin ``>= margin``, on ``basis``), by
    bisection.

    The feasible end (``lo`` when maximizing, ``hi`` when minimizing) must be feasible; when the other
    end is feasible too, it is the answer. Bisection assumes one boundary in between and stops when
    the bracket is below ``rtol * max(|lo|, |hi|, 1)``. With ``step`` (:func:`sample_step`) the
    values are the multiples of ``step`` in ``[lo, hi]`` and the bisection runs over their count.

    Returns
    -------
    dict
        ``value`` (feasible side), ``infeasible`` (the other side of the final bracket or ``None``),
        ``result`` (:class:`ExactResult` at ``value``), ``evaluations``, ``found``.
    """
    if step is not None:
        return _bisect_samples(name, sets, key, lo, hi, margin, maximize=maximize, step=step, basis=basis)
    good, bad = (lo, hi) if maximize else (hi, lo)
    r_good = evaluate(name, sets, key, good, basis)
    count = 1
    if not admissible(r_good, margin):
        return {"found": False, "value": good, "infeasible": good, "result": r_good, "evaluations": count}
    r_bad = evaluate(name, sets, key, bad, basis)
    count += 1
    if admissible(r_bad, margin):
        return {"found": True, "value": bad, "infeasible": None, "result": r_bad, "evaluations": count}
    width = rtol * max(abs(lo), abs(hi), 1.0)
    while abs(bad - good) > width:
        mid = 0.5 * (good + bad)
        r = evaluate(name, sets, key, mid, basis)
        count += 1
        if admissible(r, margin):
            good, r_good = mid, r
        else:
            bad = mid
    return {"found": True, "value": good, "infeasible": bad, "result": r_good, "evaluations": count}


def _bisect_samples(
    name: str,
    sets: Sequence[str],
    key: str,
    lo: float,
    hi: float,
    margin: float,
    *,
    maximize: bool,
    step: float,
    basis: str = "sampled",
) -> dict[str, Any]:
    """:func:`bisect` over the whole multiples ``k step`` in ``[lo, hi]``."""
    k_lo, k_hi = int(np.ceil(lo / step - 1e-9)), int(np.floor(hi / step + 1e-9))
    if k_lo > k_hi:
        raise UserError(f"{key}: no whole number of samples of dt = {step:g} s in [{lo:g}, {hi:g}]")
    good, bad = (k_lo, k_hi) if maximize else (k_hi, k_lo)
    r_good = evaluate(name, sets, key, _on_grid(good, step), basis)
    count = 1
    if not admissible(r_good, margin):
        value = _on_grid(good, step)
        return {"found": False, "value": value, "infeasible": value, "result": r_good, "evaluations": count}
    r_bad = evaluate(name, sets, key, _on_grid(bad, step), basis)
    count += 1
    if admissible(r_bad, margin):
        return {
            "found": True,
            "value": _on_grid(bad, step),
            "infeasible": None,
            "result": r_bad,
            "evaluations": count,
        }
    while abs(bad - good) > 1:
        mid = (good + bad) // 2
        r = evaluate(name, sets, key, _on_grid(mid, step), basis)
        count += 1
        if admissible(r, margin):
            good, r_good = mid, r
        else:
            bad = mid
    return {
        "found": True,
        "value": _on_grid(good, step),
        "infeasible": _on_grid(bad, step),
        "result": r_good,
        "evaluations": count,
    }
