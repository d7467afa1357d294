"""``teleop compare [CASE ...]``: each run-time guard beside the gate's corrected design, on the bundled
unstable designs (:mod:`teleop.compare`).

Exit status: 0 done; 2 bad input (an unknown case, a duration that is not positive, an output that
cannot be written); 130 interrupted (Ctrl-C), 143 terminated (SIGTERM).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from teleop.cli.options import add_json, add_progress, progress_wanted

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``compare`` subcommand."""
    p = sub.add_parser(
        "compare", help="run-time guards (TDPA, energy tanks, wave channels) vs the gate's corrected design"
    )
    p.add_argument(
        "cases",
        nargs="*",
        metavar="CASE",
        help="cases: dual-user-peb-b, two-handed-3dof, two-handed-3dof-b, triple-user-ve, "
        "triple-user-ve-resonant, delayed-peb (default: all)",
    )
    p.add_argument(
        "--duration", type=float, default=20.0, metavar="S", help="simulated time of every run (s)"
    )
    p.add_argument("--no-gate", action="store_true", help="leave out the gate's decisions (faster)")
    add_json(p, "the comparison", instead="instead of the tables")
    add_progress(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from teleop.compare import compare, format_compare
    from teleop.outputs import check_output
    from teleop.progress import ProgressBar

    out = check_output(args.json, "--json")
    bar = ProgressBar(sys.stderr, progress_wanted(args), label="compare")

    def show(done: int, total: int, what: str) -> None:
        bar.draw(done, total, f"{what:<28} {bar.wall:6.1f} s")

    try:
        res = compare(args.cases, duration=args.duration, progress=show, gate=not args.no_gate)
    finally:
        bar.close()
    if out is not None:
        out.write_json(res)
    if out is None or out.target is not None:
        print(format_compare(res))
    return 0
