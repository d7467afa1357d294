"""``teleop sweep`` (stability maps over one or two scenario keys) and ``teleop design`` (bisection).

The computing is :mod:`teleop.design` (:func:`teleop.design.sweep.sweep`,
:func:`teleop.design.plots.sweep_plot`, :func:`teleop.design.bisection.bisect`); the keys are
described in :mod:`teleop.design.sweep`.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from analysis.exact import ExactResult
from analysis.hardware import HardwareResult
from analysis.results import jsonable
from controllers.registry import build_law
from teleop.cli.options import add_json, add_progress, progress_wanted
from teleop.design.bisection import bisect, sample_step, search_range
from teleop.design.sweep import BASES, key_value, parse_grid, setting, sweep, unit_of
from teleop.errors import UserError
from teleop.outputs import IMAGE_SUFFIXES, Output, check_output
from teleop.progress import ProgressBar
from teleop.scenario import load_scenario

__all__ = ["register"]


def _progress(label: str, enabled: bool) -> Any:
    bar = ProgressBar(sys.stderr, enabled, label=label)

    def show(done: int, total: int) -> None:
        bar.draw(done, total, f"{100 * done / max(total, 1):5.1f}% {bar.wall:6.1f} s")
        if done >= total:
            bar.close()

    return show


# ---------------------------------------------------------------------- sweep
def _cmd_sweep(args: argparse.Namespace) -> int:
    if not 1 <= len(args.grid) <= 2:
        raise UserError("--grid: give one or two axes")
    axes = [parse_grid(g) for g in args.grid]
    json_out = check_output(args.json, "--json")
    png_out = check_output(args.png, "--png", suffixes=IMAGE_SUFFIXES)
    enabled = progress_wanted(args)
    res = sweep(args.scenario, args.set, axes, progress=_progress("sweep", enabled), basis=args.basis)
    table = sys.stderr if _on_stdout(json_out, png_out) else sys.stdout
    counts = res.counts()
    margin, cell = res.best()
    where = ", ".join(f"{key} = {value:.6g}" for key, value in cell)
    cells, points = res.map.verdict.size, res.map.grid_points
    freq = f"{points} frequencies, " if res.basis == "continuous" else ""
    print(f"{res.scenario}: {cells} cells, {freq}{res.elapsed:.1f} s ({res.basis})", file=table)
    print("  " + ", ".join(f"{v}: {counts[v]}" for v in res.verdicts), file=table)
    what = "damping to spare" if res.basis == "hardware" else "damping margin"
    print(f"  largest {what} {margin:.4g} N s/m at {where}", file=table)
    if json_out is not None:
        json_out.write_json(res.to_json())
    if png_out is not None:
        from teleop.design.plots import sweep_plot

        fmt = png_out.target.suffix.lstrip(".").lower() if png_out.target is not None else "png"
        with png_out.staged() as tmp:
            sweep_plot(res, tmp, fmt=fmt or "png")
        print(f"  map written to {png_out}", file=table)
    return 0


def _on_stdout(*outs: Output | None) -> bool:
    """Whether one of the outputs is standard output (``-``): then the table goes to stderr."""
    return any(o is not None and o.target is None for o in outs)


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


def _cmd_design(args: argparse.Namespace) -> int:
    key = args.maximize or args.minimize
    margin = _parse_constraint(args.subject_to)
    json_out = check_output(args.json, "--json")
    scn = load_scenario(args.scenario, args.set)
    if key_value(scn.raw, key) is None:  # an unknown key fails here, as any --set of it would
        goal = "--maximize" if args.maximize else "--minimize"
        sources = [f"--set {o}" for o in args.set] + [f"{goal} {key}"]
        trial = load_scenario(args.scenario, [*args.set, setting(key, 1.0)], sources=sources)
        build_law(trial.controller, [p.dof for p in trial.ports.values()])
    if args.range is not None:
        try:
            lo, hi = (float(v) for v in args.range.split(":"))
        except ValueError:
            raise UserError(f"--range {args.range}: expected LO:HI") from None
    else:
        lo, hi = search_range(scn, key, maximize=args.maximize is not None)
    if not lo < hi:
        raise UserError(f"--range {lo:g}:{hi:g}: needs LO < HI")
    step = sample_step(scn, key)
    out = bisect(
        args.scenario,
        args.set,
        key,
        lo,
        hi,
        margin,
        maximize=args.maximize is not None,
        step=step,
        basis=args.basis,
    )
    r: ExactResult | HardwareResult | None = out["result"]
    hw = args.basis == "hardware"
    table = sys.stderr if _on_stdout(json_out) else sys.stdout
    goal = "largest" if args.maximize else "smallest"
    cond = (
        f"hardware-passive with damping to spare >= {margin:g} N s/m"
        if hw
        else f"{args.basis}-stable with damping margin >= {margin:g} N s/m"
    )
    grid = "" if step is None else f" (whole samples of dt = {step:g} s)"
    if not out["found"]:
        why = (
            "the scenario refuses that value"
            if r is None
            else f"the verdict is {r.verdict} (margin {_margin(r):.4g} N s/m)"
        )
        print(
            f"{scn.name}: no {goal} {key} in [{lo:g}, {hi:g}]{grid} is {cond}: at {out['value']:.6g} {why}",
            file=table,
        )
        code = 1
    else:
        v = out["value"]
        edge = "" if out["infeasible"] is not None else f" (the whole range is; {goal} in range)"
        print(f"{scn.name}: {goal} {key} = {v:.6g} {unit_of(key)}{grid} keeps it {cond}{edge}", file=table)
        if isinstance(r, HardwareResult):
            print(
                f"  {r.summary()}, damping to spare {r.margin:.4g} N s/m at {r.omega_peak:.4g} rad/s "
                f"({out['evaluations']} hardware tests)",
                file=table,
            )
        else:
            print(
                f"  verdict {r.verdict}, damping margin {r.damping_margin:.4g} N s/m "
                f"at {r.omega_margin:.4g} rad/s, mu peak {r.mu_peak:.6g} ({out['evaluations']} exact tests)",
                file=table,
            )
        print("  --set " + " --set ".join([*args.set, setting(key, v)]), file=table)
        code = 0
    if json_out is not None:
        doc = {k: v for k, v in out.items() if k != "result"} | {
            "key": key,
            "basis": args.basis,
            "margin_required": margin,
            "range": [lo, hi],
            "exact": None if r is None or hw else r.to_json(),
        }
        if hw:
            doc["hardware"] = None if r is None else r.to_json()
        json_out.write_json(jsonable(doc))
    return code


def _margin(r: ExactResult | HardwareResult) -> float:
    """The damping margin of an exact result, the damping to spare of a hardware one (N s/m)."""
    return r.margin if isinstance(r, HardwareResult) else r.damping_margin


def _add_basis(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--basis",
        choices=BASES,
        default="sampled",
        help="decide on the loop as simulated at the scenario's dt (sampled, the gate's basis; the "
        "default), on the continuous-time idealization (continuous, batched, faster) or on whether the "
        "continuous devices around the sampled law are passive at their ports (hardware: the verdict "
        "'teleop check' reports as hardware; the margin is the damping to spare)",
    )


def register(sub: Any) -> None:
    """Add the ``sweep`` and ``design`` subcommands."""
    p = sub.add_parser("sweep", help="stability map over one or two scenario keys")
    p.add_argument("scenario", help="bundled scenario name or path to a scenario TOML file")
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=LO:HI:N",
        help="an axis: N values of KEY from LO to HI (once or twice, two different keys)",
    )
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override before sweeping")
    p.add_argument(
        "--png", metavar="FILE", help="draw the map into FILE (.png, .pdf, .svg, ...; - for PNG on stdout)"
    )
    _add_basis(p)
    add_json(p, "the map's numbers")
    add_progress(p)
    p.set_defaults(func=_cmd_sweep)

    d = sub.add_parser("design", help="largest/smallest value of a key keeping the design stable (bisection)")
    d.add_argument("scenario", help="bundled scenario name or path to a scenario TOML file")
    g = d.add_mutually_exclusive_group(required=True)
    g.add_argument("--maximize", metavar="KEY", help="find the largest value of this dotted scenario key")
    g.add_argument("--minimize", metavar="KEY", help="find the smallest value of this dotted scenario key")
    d.add_argument("--subject-to", metavar="margin>=X", help="required damping margin (default: > 0)")
    d.add_argument(
        "--range", metavar="LO:HI", help="search interval (default nominal .. 10 x nominal, or 0 .. nominal)"
    )
    d.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override before designing"
    )
    _add_basis(d)
    add_json(d, "the result")
    d.set_defaults(func=_cmd_design)
