"""The peg-in-hole study: two hands against one 3-DOF hand over seeds, cross-talk, tilt and offset.

Operator model
--------------
Both modes use the *same* decoupled hand: the scenario's ``msd`` terminations (the nominal hand of
the device notes on every master DOF, on the phi knob in rotational units) and the same scripted
procedure (:class:`teleop.operators.Procedure`). What a single 3-DOF hand adds is the only modelled
difference, and it is not fixed but swept: the z-to-phi ``crosstalk`` (rad per m of commanded z,
paper 002 gives no figure; 0 is a single hand without cross-talk) and, in the single mode, phi held
at its set point while pushing. The operator's own choices (speeds, pushes, angles) vary per seed by
factors ``1 +- scale`` (:meth:`Procedure.perturbed`), the same draw in both modes (paired).

Design
------
One factor at a time around the nominal point (``crosstalk`` 0.4 rad/m, ``tilt`` 0.05 rad, tip
``offset`` 0 m): each level of each factor in both modes for every seed (the two-handed mode does not
depend on the cross-talk: its runs are the nominal ones). Every run is a variant of the scenario given
by ``--set`` overrides (``task.*``), run in chunks by :func:`teleop.study.run_sweep` (the batch
machinery: in this process or on Dask workers), so each is re-runnable alone with ``teleop run``.

Statistics (per factor, level and mode)
---------------------------------------
Success rate with its Wilson 95 % interval; completion time (``time_to_bottom`` of the successes),
jams per run (in all, and by the phase they start in) and peak contact moment with Student-t 95 %
intervals of the mean; the paired difference of completion time (single minus two-handed, seeds
where both succeed) with its t interval.
:func:`verdict` turns them into the report's row: ``agree`` only if the paper's effect (two hands
faster or more successful) is outside the uncertainty at the nominal point.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import fields
from typing import Any

import numpy as np
from scipy import stats

from teleop.errors import UserError
from teleop.operators import MODES, PHASES, Procedure
from teleop.peg import run_peg, task_procedure
from teleop.scenario import load_scenario
from teleop.study import run_sweep

__all__ = [
    "FACTORS",
    "QUICK_FACTORS",
    "NOMINAL",
    "wilson",
    "t_interval",
    "study_variants",
    "peg_chunk",
    "peg_study",
    "verdict",
    "study_table",
]

FACTORS: dict[str, tuple[float, ...]] = {
    "crosstalk": (0.0, 0.4, 0.8),
    "tilt": (0.05, 0.1, 0.15),
    "offset": (0.0, 0.0015, 0.003),
}
"""Levels of each factor (rad/m, rad, m)."""

QUICK_FACTORS: dict[str, tuple[float, ...]] = {
    "crosstalk": (0.0, 0.4, 0.8),
    "tilt": (0.05, 0.15),
    "offset": (0.0, 0.003),
}
"""The levels of the quick study (``teleop reproduce --quick``, the tests)."""

NOMINAL: dict[str, float] = {"crosstalk": 0.4, "tilt": 0.05, "offset": 0.0}
"""The point every factor is varied around."""

_TASK_KEY = {"crosstalk": "crosstalk", "tilt": "tilt", "offset": "tip_y"}
_Z = 1.959963984540054  # two-sided 95 % normal quantile


def wilson(k: int, n: int, z: float = _Z) -> tuple[float, float]:
    """Wilson score interval of a proportion ``k / n`` (``(0, 1)`` for ``n = 0``)."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


def t_interval(values: Sequence[float], level: float = 0.95) -> dict[str, float | int | None]:
    """Mean and its Student-t interval: ``{n, mean, lo, hi}`` (``lo = hi = mean`` for one value, all
    ``None`` for none)."""
    x = np.asarray([v for v in values if v is not None], dtype=float)
    if x.size == 0:
        return {"n": 0, "mean": None, "lo": None, "hi": None}
    m = float(x.mean())
    if x.size == 1:
        return {"n": 1, "mean": m, "lo": m, "hi": m}
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return {"n": int(x.size), "mean": m, "lo": m - half, "hi": m + half}


def _point(factor: str, level: float) -> dict[str, float]:
    point = dict(NOMINAL)
    point[factor] = level
    return point


def study_variants(
    seeds: Sequence[int],
    factors: dict[str, tuple[float, ...]],
    scale: float = 0.2,
    scenario: str = "peg-in-hole",
) -> list[tuple[str, dict[str, float], int, list[str]]]:
    """The distinct runs ``(mode, point, seed, overrides)`` of the study (the two-handed mode ignores
    the cross-talk, so its runs at the cross-talk levels are the nominal one)."""
    _, nominal = task_procedure(load_scenario(scenario))
    swept = set(_TASK_KEY.values())
    out: list[tuple[str, dict[str, float], int, list[str]]] = []
    seen: set[tuple] = set()
    for seed in seeds:
        proc = nominal.perturbed(np.random.default_rng(seed), scale)
        base = [f"task.{f.name}={getattr(proc, f.name)!r}" for f in fields(Procedure) if f.name not in swept]
        for factor, levels in factors.items():
            for level in levels:
                point = _point(factor, level)
                for mode in MODES:
                    at = {**point, "crosstalk": NOMINAL["crosstalk"]} if mode == "two-handed" else point
                    key = (mode, seed, tuple(sorted(at.items())))
                    if key in seen:
                        continue
                    seen.add(key)
                    task = [f"task.{_TASK_KEY[n]}={v!r}" for n, v in at.items()]
                    out.append((mode, at, seed, [f'task.mode="{mode}"', *base, *task]))
    return out


def peg_chunk(
    scenario: str, overrides: list[list[str]], allow_unstable: bool = False, nthread: int = 1
) -> list[dict[str, Any]]:
    """Run the peg variants ``scenario --set overrides[i]`` one after the other (a chunk of
    :func:`teleop.study.run_sweep`; the scripted operator reads each run's contacts, so the runs are
    not stepped in lockstep), each ended 0.5 s after the peg rests at the bottom
    (:meth:`teleop.operators.PegOperator.finished`: nothing of the metrics happens later). Returns the
    task metrics of each (:meth:`teleop.peg.PegTask.metrics`) with ``status`` and ``overrides``."""
    out = []
    for o in overrides:
        result, met = run_peg(scenario, o, until_done=True)
        met.pop("energy", None)
        out.append({"overrides": list(o), "status": result.status, **met})
    return out


def _cell(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["success"]]
    lo, hi = wilson(len(ok), len(runs))
    return {
        "runs": len(runs),
        "successes": len(ok),
        "success_rate": len(ok) / len(runs) if runs else None,
        "success_ci": [lo, hi],
        "time": t_interval([r["time_to_bottom"] for r in ok]),
        "jams": t_interval([r["jams"] for r in runs]),
        "jams_by_phase": {ph: t_interval([r["jams_by_phase"][ph] for r in runs]) for ph in PHASES},
        "peak_moment": t_interval([r["peak_contact_moment"] for r in runs]),
    }


def peg_study(
    seeds: Sequence[int],
    *,
    quick: bool = False,
    scenario: str = "peg-in-hole",
    scale: float = 0.2,
    duration: float = 20.0,
    chunk: int = 8,
    client: Any = None,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Run the study (module docstring) and summarize it.

    Parameters
    ----------
    seeds
        Operator seeds (each seed: one perturbed operator, run in both modes at every level).
    quick
        The levels of :data:`QUICK_FACTORS` instead of :data:`FACTORS`.
    scenario, scale, duration
        The peg scenario, the operator perturbation and the simulated time per run (s): long enough
        that a slow, jamming operator can finish, so that a failure is a failure, not a cut-off.
    chunk, client, progress
        Passed to :func:`teleop.study.run_sweep`.

    Returns
    -------
    dict
        ``seeds``, ``factors``, ``runs`` (one record per run: mode, point, seed, metrics), ``cells``
        (per factor, level and mode: :func:`_cell`) and ``paired`` (per factor and level: the
        single-minus-two-handed completion time, t interval).
    """
    seeds = list(seeds)
    if not seeds:
        raise UserError("peg study: at least one seed")
    factors = QUICK_FACTORS if quick else FACTORS
    variants = study_variants(seeds, factors, scale, scenario)
    overrides = [[*o, f"duration={duration!r}"] for *_, o in variants]
    recs, _ = run_sweep(
        scenario, overrides, chunk=chunk, client=client, progress=progress, chunk_fn=peg_chunk
    )
    runs = []
    for (mode, point, seed, _), rec in zip(variants, recs, strict=True):
        runs.append({"mode": mode, "point": point, "seed": seed, **rec})

    def find(mode: str, point: dict[str, float]) -> list[dict[str, Any]]:
        if mode == "two-handed":
            point = {**point, "crosstalk": NOMINAL["crosstalk"]}
        return [r for r in runs if r["mode"] == mode and r["point"] == point]

    cells: dict[str, dict[str, dict[str, Any]]] = {}
    paired: dict[str, dict[str, Any]] = {}
    for factor, levels in factors.items():
        cells[factor], paired[factor] = {}, {}
        for level in levels:
            point = _point(factor, level)
            two, one = find("two-handed", point), find("single", point)
            cells[factor][repr(level)] = {"two-handed": _cell(two), "single": _cell(one)}
            by_seed = {r["seed"]: r for r in two}
            diff = [
                r["time_to_bottom"] - by_seed[r["seed"]]["time_to_bottom"]
                for r in one
                if r["success"] and by_seed[r["seed"]]["success"]
            ]
            paired[factor][repr(level)] = t_interval(diff)
    return {
        "seeds": seeds,
        "scale": scale,
        "duration": duration,
        "nominal": NOMINAL,
        "factors": {k: list(v) for k, v in factors.items()},
        "runs": runs,
        "cells": cells,
        "paired": paired,
    }


def _favours_two(cell: dict[str, Any], diff: dict[str, Any]) -> bool | None:
    """True: two hands better beyond the uncertainty; False: one hand better beyond it; None: neither."""
    two, one = cell["two-handed"], cell["single"]
    if two["success_ci"][0] > one["success_ci"][1] or (diff["n"] > 1 and diff["lo"] > 0.0):
        return True
    if one["success_ci"][0] > two["success_ci"][1] or (diff["n"] > 1 and diff["hi"] < 0.0):
        return False
    return None


def verdict(study: dict[str, Any]) -> tuple[str, str]:
    """The report's ``agree`` and a sentence: ``agree`` if the paper's effect (two hands more successful,
    or faster paired) is beyond the 95 % uncertainty at the nominal point; ``partly`` if only at some
    other level; ``disagree`` otherwise (then the sentence says where, if anywhere, one hand was better)."""
    nominal = repr(NOMINAL["crosstalk"])
    found, against = [], []
    for factor, levels in study["cells"].items():
        for level, cell in levels.items():
            f = _favours_two(cell, study["paired"][factor][level])
            if f is True:
                found.append(f"{factor} {level}")
            elif f is False:
                against.append(f"{factor} {level}")
    at_nominal = _favours_two(study["cells"]["crosstalk"][nominal], study["paired"]["crosstalk"][nominal])
    if at_nominal:
        return "agree", "two hands better beyond the 95 % intervals at the nominal point"
    where = f"; two hands better only at {', '.join(found)}" if found else ""
    worse = f"; one hand better beyond the intervals at {', '.join(against)}" if against else ""
    if found:
        return "partly", "no difference beyond the 95 % intervals at the nominal point" + where + worse
    return "disagree", "no difference beyond the 95 % intervals at any level" + worse


def study_table(study: dict[str, Any]) -> str:
    """The study as a Markdown table: one row per factor, level and mode (success with its Wilson
    interval, completion time, jams per run and peak contact moment with t intervals), and the paired
    single-minus-two-handed time."""

    def ci(c: dict[str, Any], digits: int = 3) -> str:
        if c["mean"] is None:
            return "-"
        return f"{c['mean']:.{digits}g} [{c['lo']:.{digits}g}, {c['hi']:.{digits}g}]"

    lines = [
        "| factor | level | mode | success | time (s) | jams / run | peak moment (N m) | single - two (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for factor, levels in study["cells"].items():
        for level, cell in levels.items():
            for mode in MODES:
                c = cell[mode]
                lo, hi = c["success_ci"]
                diff = ci(study["paired"][factor][level]) if mode == "single" else ""
                lines.append(
                    f"| {factor} | {level} | {mode} | {c['successes']}/{c['runs']} [{lo:.2f}, {hi:.2f}] | "
                    f"{ci(c['time'])} | {ci(c['jams'], 2)} | {ci(c['peak_moment'])} | {diff} |"
                )
    return "\n".join(lines)
