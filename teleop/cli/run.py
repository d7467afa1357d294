"""``teleop run SCENARIO``: gate a scenario, simulate it in MuJoCo, write the recording and the summary.

Exit status: 0 the run completed, 1 the gate refuses (unless ``--allow-unstable``), 2 bad input,
3 the run diverged, 130 interrupted (Ctrl-C). Both output files are written whenever the run
started, completely or not at all, and marked partial when it did not complete.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, TextIO

from teleop.cli.options import add_progress, progress_wanted
from teleop.errors import UserError
from teleop.progress import ProgressBar

__all__ = ["register", "run", "Progress"]

_PROGRESS_AFTER = 2.0  # s of wall time before the bar appears


def register(sub: Any) -> None:
    """Add the ``run`` subcommand."""
    p = sub.add_parser("run", help="simulate a scenario in MuJoCo after the stability gate")
    p.add_argument("scenario", help="bundled scenario name or path to a scenario TOML file")
    p.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="override a value"
    )
    p.add_argument("--duration", type=float, metavar="S", help="simulated time (s), overrides the scenario's")
    p.add_argument("--record", type=Path, metavar="OUT.rrd", help="write a rerun recording")
    p.add_argument("--summary", type=Path, metavar="OUT.json", help="write the summary as JSON")
    p.add_argument("--allow-unstable", action="store_true", help="run even when the gate refuses")
    add_progress(p)
    p.set_defaults(func=run)


class Progress(ProgressBar):
    """The run's progress bar, shown once a run has taken a few seconds of wall time."""

    def __init__(self, stream: TextIO, dt: float, enabled: bool, width: int = 30) -> None:
        super().__init__(stream, enabled, width)
        self.dt = dt

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled or (self.wall < _PROGRESS_AFTER and not self.shown):
            return
        wall = self.wall
        frac = done / total if total else 1.0
        rtf = done * self.dt / wall if wall > 0 else 0.0
        self.draw(
            done,
            total,
            f"{100 * frac:5.1f}%  t = {done * self.dt:.3f} / {total * self.dt:.3f} s  ({rtf:.3g}x real time)",
        )


def _check_output(path: Path | None, what: str) -> None:
    if path is not None and not path.resolve().parent.is_dir():
        raise UserError(f"--{what} {path}: directory {path.resolve().parent} does not exist")


def run(args: argparse.Namespace) -> int:
    """Run the subcommand; returns the exit status."""
    from teleop.pipeline import check, load, simulate
    from teleop.summary import format_summary, write_json

    _check_output(args.record, "record")
    _check_output(args.summary, "summary")
    chk = check(load(args.scenario, args.overrides, duration=args.duration))
    name, report = chk.scenario.name, chk.gate
    if report.decision == "refuse" and not args.allow_unstable:
        print(f"teleop: {chk.refusal} (--allow-unstable runs it anyway)", file=sys.stderr)
        return 1
    if report.decision == "pass-marginal":
        print(f"teleop: warning: {name} is {report.reason}", file=sys.stderr)
    for warning in report.warnings:
        print(f"teleop: warning: {warning}", file=sys.stderr)
    if not chk.passes and not args.allow_unstable:  # refused in contact (a scripted task)
        print(f"teleop: {chk.refusal}", file=sys.stderr)
        return 1
    enabled = progress_wanted(args)
    bar = Progress(sys.stderr, chk.scenario.dt, enabled)
    try:
        done = simulate(chk, allow_unstable=args.allow_unstable, progress=bar)
    finally:
        bar.close()
    result, summary = done.result, done.summary()
    if args.record is not None:  # rerun is imported only to record
        from teleop.record import write_recording

        write_recording(args.record, result)
    if args.summary is not None:
        write_json(args.summary, summary)
    print(format_summary(summary))
    if done.task is not None:
        from teleop.peg import format_metrics

        gc = summary["gate_contact"]
        print(f"gate      in contact: {gc['decision']} ({gc['reason']})")
        print(format_metrics(summary["task"]))
    if result.status == "diverged":
        print(f"teleop: {result.message}", file=sys.stderr)
        return 3
    if result.status == "interrupted":
        print(f"teleop: {result.message}", file=sys.stderr)
        return 130
    return 0
