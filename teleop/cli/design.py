"""``teleop sweep`` (stability maps over one or two scenario keys) and ``teleop design`` (bisection).

Keys are the dotted keys of ``--set`` with list entries by index: ``controller.Kp.1`` is master 2's
position gain of a PEB law (``Kp = [m1, m2, s]``), ``controller.alpha``, ``controller.delay``,
``controller.Bd.0``. A sweep varies controller keys over the scenario's devices (linearized once);
a key outside ``[controller]`` is validated per cell and must leave the devices unchanged
(terminations do not enter an absolute-stability verdict, so the map is constant along them).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from analysis.exact import ExactResult, absolute_stability
from analysis.results import jsonable
from controllers.errors import GainError
from controllers.linear import LinearLaw
from controllers.registry import build_law
from teleop.design.maps import VERDICTS, MapResult, stability_map
from teleop.errors import UserError
from teleop.limits import SWEEP_BYTES_PER_VALUE, SWEEP_FREQUENCIES, check_job
from teleop.outputs import IMAGE_SUFFIXES, Output, check_output
from teleop.progress import ProgressBar
from teleop.scenario import Scenario, apply_overrides, load_scenario, validate
from teleop.system import build_system

__all__ = ["register", "parse_grid", "key_value", "unit_of", "sweep_laws", "bisect", "Axis"]

_UNITS = {"Kp": "N/m", "Kv": "N s/m", "Bd": "N s/m", "alpha": "-", "delay": "s", "velocity_cutoff": "rad/s"}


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
    check_job(
        f"{n} grid points", "--grid", memory=float(n) * SWEEP_FREQUENCIES * SWEEP_BYTES_PER_VALUE,
        lower="use fewer grid points",
    )
    return Axis(key.strip(), np.linspace(lo, hi, n))


def key_value(raw: dict[str, Any], key: str) -> float | None:
    """The number at a dotted key of the scenario tree (``None`` when absent or not a number)."""
    node: Any = raw
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return float(node) if isinstance(node, (int, float)) and not isinstance(node, bool) else None


def unit_of(key: str) -> str:
    """The unit of a key, from its name (``controller.Kp.1`` -> ``N/m``); ``SI`` when unknown."""
    for part in reversed(key.split(".")):
        if part in _UNITS:
            return _UNITS[part]
    return "SI"


def _sets(key: str, value: float) -> str:
    return f"{key}={value!r}"


def sweep_laws(scn: Scenario, axes: Sequence[Axis], sizes: Sequence[int]) -> list[LinearLaw]:
    """One law per cell (C order over ``axes``), each from the scenario tree with the cell's values set."""
    mesh = np.meshgrid(*[a.values for a in axes], indexing="ij")
    cells = np.stack([m.ravel() for m in mesh], axis=1)
    only_controller = all(a.key.startswith("controller.") for a in axes)
    laws = []
    for vals in cells:
        sets = [_sets(a.key, float(v)) for a, v in zip(axes, vals, strict=True)]
        raw, _ = apply_overrides(scn.raw, sets)
        if not only_controller:
            cell = validate(raw, path=scn.path)
            if cell.devices != scn.devices:
                raise UserError(f"--grid {axes[0].key}: sweeping device keys is not supported")
        try:
            laws.append(build_law(raw["controller"], sizes))
        except GainError as exc:
            raise UserError(f"{exc} (at {', '.join(sets)})") from None
    return laws


def _progress(label: str, enabled: bool) -> Any:
    bar = ProgressBar(sys.stderr, enabled, label=label)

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
    if len(axes) == 2 and axes[0].key == axes[1].key:
        raise UserError(f"--grid {axes[1].key}: the same key twice (give two different keys)")
    json_out = check_output(args.json, "--json")
    png_out = check_output(args.png, "--png", suffixes=IMAGE_SUFFIXES)
    cells = int(np.prod([a.values.size for a in axes]))
    scn = load_scenario(args.scenario, args.set)
    system = build_system(scn)
    n = int(sum(system.port_sizes))
    check_job(
        f"{cells} cells of {n} x {n} values at ~{SWEEP_FREQUENCIES} frequencies",
        "--grid",
        memory=float(cells) * SWEEP_FREQUENCIES * n * n * SWEEP_BYTES_PER_VALUE,
        lower="use fewer grid points",
    )
    laws = sweep_laws(scn, axes, system.port_sizes)
    shape = tuple(a.values.size for a in axes)
    res = stability_map(system.device_impedance, laws, shape, progress=_progress("sweep", _progress_on(args)))
    nominal = [key_value(scn.raw, a.key) for a in axes]
    elapsed = time.perf_counter() - t0
    counts = {v: int(np.sum(res.verdict == v)) for v in VERDICTS}
    best = np.unravel_index(int(np.argmax(res.margin)), shape)
    where = ", ".join(f"{a.key} = {a.values[i]:.6g}" for a, i in zip(axes, best, strict=True))
    table = sys.stderr if _on_stdout(json_out, png_out) else sys.stdout
    print(f"{scn.name}: {res.verdict.size} cells, {res.grid_points} frequencies, {elapsed:.1f} s", file=table)
    print("  " + ", ".join(f"{v}: {counts[v]}" for v in VERDICTS), file=table)
    print(f"  largest damping margin {float(res.margin[best]):.4g} N s/m at {where}", file=table)
    if json_out is not None:
        out = {
            "scenario": scn.name,
            "axes": [{"key": a.key, "unit": unit_of(a.key), "values": a.values} for a in axes],
            "nominal": nominal,
            "elapsed_s": elapsed,
            **res.to_json(),
        }
        json_out.write_json(jsonable(out))
    if png_out is not None:
        with png_out.staged() as tmp:
            _draw(tmp, png_out.target.suffix if png_out.target else ".png", scn.name, axes, res, nominal)
        print(f"  map written to {png_out}", file=sys.stderr if png_out.target is None else sys.stdout)
    return 0


def _progress_on(args: argparse.Namespace) -> bool:
    return sys.stderr.isatty() if args.progress is None else bool(args.progress)


def _on_stdout(*outs: Output | None) -> bool:
    """Whether one of the outputs is standard output (``-``): then the table goes to stderr."""
    return any(o is not None and o.target is None for o in outs)


def _draw(
    path: Path,
    suffix: str,
    name: str,
    axes: Sequence[Axis],
    res: MapResult,
    nominal: Sequence[float | None],
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    from matplotlib.colors import TwoSlopeNorm

    code = np.vectorize({v: i for i, v in enumerate(VERDICTS)}.get)(res.verdict).astype(float)
    margin = np.where(np.isfinite(res.margin), res.margin, np.nan)
    finite = margin[np.isfinite(margin)]
    low = float(min(np.min(finite, initial=0.0), 0.0))
    high = float(max(np.max(finite, initial=0.0), 0.0))
    # each side of zero scaled on its own, so that small positive margins still read as green
    norm = TwoSlopeNorm(vcenter=0.0, vmin=low if low < 0 else -1e-12, vmax=high if high > 0 else 1e-12)
    fig, ax = plt.subplots(figsize=(7.5, 5.8))
    x = axes[0].values
    ax.set_xlabel(f"{axes[0].key} ({unit_of(axes[0].key)})")
    if len(axes) == 2:
        y = axes[1].values
        im = ax.pcolormesh(x, y, margin.T, cmap="RdYlGn", norm=norm, shading="nearest")
        for i in range(len(VERDICTS) - 1):  # the boundary of each region (once where two regions meet)
            mask = (code <= i).astype(float)
            if 0 < mask.sum() < mask.size and (i == 0 or np.any(code == i)):
                ax.contour(x, y, mask.T, levels=[0.5], colors="k", linewidths=1.2)
        for i, v in enumerate(VERDICTS):
            ii, jj = np.nonzero(code == i)
            if ii.size:
                k = np.argmin((ii - ii.mean()) ** 2 + (jj - jj.mean()) ** 2)
                ax.text(
                    x[ii[k]],
                    y[jj[k]],
                    v,
                    ha="center",
                    va="center",
                    fontsize=12,
                    weight="bold",
                    bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none"},
                )
        ax.set_ylabel(f"{axes[1].key} ({unit_of(axes[1].key)})")
        if nominal[0] is not None and nominal[1] is not None:
            ax.plot(
                [nominal[0]], [nominal[1]], marker="*", ms=16, mfc="white", mec="k", ls="", label="nominal"
            )
            ax.legend(loc="upper right")
        bar = fig.colorbar(im, ax=ax, label="damping margin (N s/m)")
        bar.set_ticks(_round_ticks(low, high))
        bar.ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    else:
        colors = {"stable": "tab:green", "marginal": "tab:olive", "unstable": "tab:red"}
        ax.plot(x, margin, "k-", lw=1.5, label="damping margin")
        ax.axhline(0.0, color="0.3", lw=0.8)
        for i, v in enumerate(VERDICTS):
            sel = code == i
            if sel.any():
                ax.scatter(x[sel], margin[sel], color=colors[v], s=18, zorder=3, label=v)
        if nominal[0] is not None:
            ax.axvline(nominal[0], color="k", ls="--", lw=1, label="nominal")
        ax.set_ylabel("damping margin (N s/m)")
        ax.legend()
    ax.set_title(f"{name}: exact absolute stability ({res.grid_points} frequencies per cell)")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=suffix.lstrip(".").lower() or "png")
    plt.close(fig)


def _round_ticks(low: float, high: float) -> np.ndarray:
    """Colour-bar ticks at round values (1, 2, 2.5, 5 times a power of ten) on each side of zero."""
    from matplotlib.ticker import MaxNLocator

    ticks = [0.0]
    for end, count in ((low, 4), (high, 3)):
        if end != 0:
            side = MaxNLocator(nbins=count, steps=[1, 2, 2.5, 5, 10]).tick_values(min(end, 0), max(end, 0))
            ticks += [t for t in side if min(end, 0) <= t <= max(end, 0)]
    return np.unique(np.round(ticks, 12))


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
    json_out = check_output(args.json, "--json")
    scn = load_scenario(args.scenario, args.set)
    if key_value(scn.raw, key) is None:  # an unknown key fails here, as any --set of it would
        goal = "--maximize" if args.maximize else "--minimize"
        sources = [f"--set {o}" for o in args.set] + [f"{goal} {key}"]
        trial = load_scenario(args.scenario, [*args.set, _sets(key, 1.0)], sources=sources)
        build_law(trial.controller, [p.dof for p in trial.ports.values()])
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
    table = sys.stderr if _on_stdout(json_out) else sys.stdout
    goal = "largest" if args.maximize else "smallest"
    cond = f"stable with damping margin >= {margin:g} N s/m"
    if not out["found"]:
        print(
            f"{scn.name}: no {goal} {key} in [{lo:g}, {hi:g}] is {cond}: "
            f"at {out['value']:.6g} the verdict is {r.verdict} (margin {r.damping_margin:.4g} N s/m)",
            file=table,
        )
        code = 1
    else:
        v = out["value"]
        edge = "" if out["infeasible"] is not None else f" (the whole range is; {goal} in range)"
        print(f"{scn.name}: {goal} {key} = {v:.6g} {unit_of(key)} keeps it {cond}{edge}", file=table)
        print(
            f"  verdict {r.verdict}, damping margin {r.damping_margin:.4g} N s/m "
            f"at {r.omega_margin:.4g} rad/s, mu peak {r.mu_peak:.6g} ({out['evaluations']} exact tests)",
            file=table,
        )
        print("  --set " + " --set ".join([*args.set, _sets(key, v)]), file=table)
        code = 0
    if json_out is not None:
        doc = {k: v for k, v in out.items() if k != "result"} | {
            "key": key,
            "margin_required": margin,
            "range": [lo, hi],
            "exact": r.to_json(),
        }
        json_out.write_json(jsonable(doc))
    return code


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
    p.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="write the map's numbers as JSON to FILE (default: standard output)",
    )
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar on stderr (default: when stderr is a terminal)",
    )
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
    d.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help="write the result as JSON to FILE (default: standard output)",
    )
    d.set_defaults(func=_cmd_design)
