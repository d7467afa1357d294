"""``teleop sweep`` (stability maps over one or two scenario keys) and ``teleop design`` (bisection).

Keys are the dotted keys of ``--set`` with list entries by index: ``controller.Kp.1`` is master 2's
position gain of a PEB law (``Kp = [m1, m2, s]``), ``controller.alpha``, ``controller.delay``,
``controller.Bd.0``. A sweep varies controller keys over the scenario's devices (linearized once);
a key outside ``[controller]`` is validated per cell and must leave the devices unchanged
(terminations do not enter an absolute-stability verdict, so the map is constant along them).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.exact import ExactResult, absolute_stability
from analysis.results import jsonable
from controllers.linear import LinearLaw
from teleop.design.maps import VERDICTS, MapResult, key_value, stability_map
from teleop.design.maps import sweep_laws as maps_sweep_laws
from teleop.design.plots import draw_map, unit_of
from teleop.errors import UserError
from teleop.progress import ProgressBar
from teleop.scenario import Scenario, load_scenario
from teleop.system import build_system

__all__ = ["register", "parse_grid", "key_value", "unit_of", "sweep_laws", "bisect", "Axis"]

class Axis:
    """One swept key: its name and values."""

    def __init__(self, key: str, values: np.ndarray) -> None:
        self.key, self.values = key, values


def parse_grid(text: str) -> Axis:
    """``"controller.Kp.1=0.5:100:50"`` -> an :class:`Axis` of 50 values from 0.5 to 100."""
    key, sep, rng = text.partition("=")
    parts = rng.split(":")
    try:
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except (IndexError, ValueError):
        raise UserError(f"--grid {text}: expected KEY=LO:HI:N") from None
    if not sep or not key.strip() or len(parts) != 3 or n < 2 or not (np.isfinite(lo) and np.isfinite(hi)):
        raise UserError(f"--grid {text}: expected KEY=LO:HI:N with N >= 2")
    return Axis(key.strip(), np.linspace(lo, hi, n))


def _sets(key: str, value: float) -> str:
    return f"{key}={value!r}"


def sweep_laws(scn: Scenario, axes: Sequence[Axis], sizes: Sequence[int]) -> list[LinearLaw]:
    """One law per cell (C order over ``axes``): :func:`teleop.design.maps.sweep_laws`."""
    return maps_sweep_laws(scn, [(a.key, a.values) for a in axes], sizes)


def _progress(label: str) -> Any:
    bar = ProgressBar(sys.stderr, label=label)

    def show(done: int, total: int) -> None:
        bar.draw(done, total, f"{100 * done / max(total, 1):5.1f}% {bar.wall:6.1f} s")
        if done >= total:
            bar.close()

    return show


# ---------------------------------------------------------------------- sweep
def _cmd_sweep(args: argparse.Namespace) -> int:
    t0 = time.perf_counter()
    if not 1 <= len(args.grid) <= 2:
        raise UserError("--grid: give one or two axes")
    axes = [parse_grid(g) for g in args.grid]
    scn = load_scenario(args.scenario, args.set)
    system = build_system(scn)
    laws = sweep_laws(scn, axes, system.port_sizes)
    shape = tuple(a.values.size for a in axes)
    res = stability_map(system.device_impedance, laws, shape, progress=_progress("sweep"))
    nominal = [key_value(scn.raw, a.key) for a in axes]
    elapsed = time.perf_counter() - t0
    counts = {v: int(np.sum(res.verdict == v)) for v in VERDICTS}
    best = np.unravel_index(int(np.argmax(res.margin)), shape)
    where = ", ".join(f"{a.key} = {a.values[i]:.6g}" for a, i in zip(axes, best, strict=True))
    print(f"{scn.name}: {res.verdict.size} cells, {res.grid_points} frequencies, {elapsed:.1f} s")
    print("  " + ", ".join(f"{v}: {counts[v]}" for v in VERDICTS))
    print(f"  largest damping margin {float(res.margin[best]):.4g} N s/m at {where}")
    if args.json:
        out = {
            "scenario": scn.name,
            "axes": [{"key": a.key, "unit": unit_of(a.key), "values": a.values} for a in axes],
            "nominal": nominal,
            "elapsed_s": elapsed,
            **res.to_json(),
        }
        Path(args.json).write_text(json.dumps(jsonable(out), indent=1))
    if args.png:
        _draw(Path(args.png), scn.name, axes, res, nominal)
        print(f"  map written to {args.png}")
    return 0


def _draw(
    path: Path, name: str, axes: Sequence[Axis], res: MapResult, nominal: Sequence[float | None]
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = draw_map(name, [(a.key, a.values) for a in axes], res, nominal)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------- design
def _parse_constraint(text: str | None) -> float:
    if text is None:
        return 0.0
    t = text.replace(" ", "")
    if not t.startswith("margin>="):
        raise UserError(f"--subject-to {text}: expected margin>=X (N s/m)")
    try:
        return float(t[len("margin>=") :])
    except ValueError:
        raise UserError(f"--subject-to {text}: expected margin>=X (N s/m)") from None


def evaluate(name: str, sets: Sequence[str], key: str, value: float) -> ExactResult:
    """The exact test of scenario ``name`` with ``--set`` lines ``sets`` and ``key = value``."""
    return absolute_stability(build_system(load_scenario(name, [*sets, _sets(key, value)])).teleoperator)


def _feasible(r: ExactResult, margin: float) -> bool:
    return r.verdict == "stable" and r.damping_margin >= margin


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
    """The largest (``maximize``) or smallest value of ``key`` in ``[lo, hi]`` that keeps the exact
    verdict ``stable`` with a damping margin ``>= margin``, by bisection.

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
    if not _feasible(r_good, margin):
        return {"found": False, "value": good, "infeasible": good, "result": r_good, "evaluations": count}
    r_bad = evaluate(name, sets, key, bad)
    count += 1
    if _feasible(r_bad, margin):
        return {"found": True, "value": bad, "infeasible": None, "result": r_bad, "evaluations": count}
    width = rtol * max(abs(lo), abs(hi), 1.0)
    while abs(bad - good) > width:
        mid = 0.5 * (good + bad)
        r = evaluate(name, sets, key, mid)
        count += 1
        if _feasible(r, margin):
            good, r_good = mid, r
        else:
            bad = mid
    return {"found": True, "value": good, "infeasible": bad, "result": r_good, "evaluations": count}


def _cmd_design(args: argparse.Namespace) -> int:
    key = args.maximize or args.minimize
    margin = _parse_constraint(args.subject_to)
    scn = load_scenario(args.scenario, args.set)
    if args.range is not None:
        try:
            lo, hi = (float(v) for v in args.range.split(":"))
        except ValueError:
            raise UserError(f"--range {args.range}: expected LO:HI") from None
    else:
        nominal = key_value(scn.raw, key)
        if nominal is None or nominal == 0:
            raise UserError(f"{key}: no nonzero nominal value in the scenario; give --range LO:HI")
        # from the nominal value (the feasible end) towards ten times it, or towards zero
        lo, hi = sorted((nominal, 10.0 * nominal) if args.maximize else (0.0, nominal))
    if not lo < hi:
        raise UserError(f"--range {lo:g}:{hi:g}: needs LO < HI")
    out = bisect(args.scenario, args.set, key, lo, hi, margin, maximize=args.maximize is not None)
    r: ExactResult = out["result"]
    goal = "largest" if args.maximize else "smallest"
    cond = f"stable with damping margin >= {margin:g} N s/m"
    if not out["found"]:
        print(
            f"{scn.name}: no {goal} {key} in [{lo:g}, {hi:g}] is {cond}: "
            f"at {out['value']:.6g} the verdict is {r.verdict} (margin {r.damping_margin:.4g} N s/m)"
        )
        code = 1
    else:
        v = out["value"]
        edge = "" if out["infeasible"] is not None else f" (the whole range is; {goal} in range)"
        print(f"{scn.name}: {goal} {key} = {v:.6g} {unit_of(key)} keeps it {cond}{edge}")
        print(
            f"  verdict {r.verdict}, damping margin {r.damping_margin:.4g} N s/m "
            f"at {r.omega_margin:.4g} rad/s, mu peak {r.mu_peak:.6g} ({out['evaluations']} exact tests)"
        )
        print("  --set " + " --set ".join([*args.set, _sets(key, v)]))
        code = 0
    if args.json:
        doc = {k: v for k, v in out.items() if k != "result"} | {
            "key": key,
            "margin_required": margin,
            "range": [lo, hi],
            "exact": r.to_json(),
        }
        Path(args.json).write_text(json.dumps(jsonable(doc), indent=1))
    return code


def register(sub: Any) -> None:
    """Add the ``sweep`` and ``design`` subcommands."""
    p = sub.add_parser("sweep", help="stability map over one or two scenario keys")
    p.add_argument("scenario")
    p.add_argument(
        "--grid", action="append", default=[], metavar="KEY=LO:HI:N", help="an axis (once or twice)"
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override before sweeping")
    p.add_argument("--png", help="draw the map into this PNG file")
    p.add_argument("--json", help="write the map's numbers into this JSON file")
    p.set_defaults(func=_cmd_sweep)

    d = sub.add_parser("design", help="largest/smallest value of a key keeping the design stable (bisection)")
    d.add_argument("scenario")
    g = d.add_mutually_exclusive_group(required=True)
    g.add_argument("--maximize", metavar="KEY")
    g.add_argument("--minimize", metavar="KEY")
    d.add_argument("--subject-to", metavar="margin>=X", help="required damping margin (default: > 0)")
    d.add_argument(
        "--range", metavar="LO:HI", help="search interval (default nominal .. 10 x nominal, or 0 .. nominal)"
    )
    d.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override before designing"
    )
    d.add_argument("--json", help="write the result into this JSON file")
    d.set_defaults(func=_cmd_design)
