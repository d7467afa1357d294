"""``teleop reproduce [--out DIR] [--quick]``: the three papers' claims, measured, in a report."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``reproduce`` subcommand."""
    p = sub.add_parser("reproduce", help="reproduce the three papers: report.md, figures, results.json")
    p.add_argument("--out", type=Path, default=Path("reproduce"), metavar="DIR", help="output directory")
    p.add_argument(
        "--quick", action="store_true", help="shorter simulations of papers 000, 001 (5 s instead of 20 s)"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from teleop.reproduce import reproduce

    res = reproduce(args.out, quick=args.quick)
    for c in res["claims"]:
        print(f"{c['paper']:<4} {c['item']:<36} {c['agree']}")
    print(f"wrote {args.out / 'report.md'}, {args.out / 'results.json'} and the figures")
    return 0
