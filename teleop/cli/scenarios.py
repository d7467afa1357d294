"""``teleop list`` and ``teleop check SCENARIO``: the bundled scenarios and the stability gate."""

from __future__ import annotations

import argparse
import json
from typing import Any

from teleop.catalog import list_scenarios

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``list`` and ``check`` subcommands."""
    p = sub.add_parser("list", help="the bundled scenarios, one line each")
    p.set_defaults(func=_list)
    c = sub.add_parser("check", help="every criterion and the gate decision for a scenario")
    c.add_argument("scenario", help="bundled scenario name or path to a .toml file")
    c.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any scenario field (dotted key, TOML value); repeatable",
    )
    c.add_argument("--json", action="store_true", help="machine-readable output")
    c.set_defaults(func=_check)


def _list(args: argparse.Namespace) -> int:
    rows = list_scenarios()
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from teleop.cli.analyze import format_report
    from teleop.pipeline import check, load

    chk = check(load(args.scenario, args.overrides))
    scn, system, report = chk.scenario, chk.system, chk.gate
    rep = chk.to_json()
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        net = system.teleoperator
        print(format_report(f"scenario {scn.name}", net.form, list(net.ports), rep))
        print(f"sampled loop       {report.sampled.detail}")
        for note in system.notes:
            print(f"note               {note}")
        for w in report.warnings:
            print(f"warning            {w}")
        print(f"gate               {report.decision.upper()}: {report.reason}")
    return 0 if report.passes else 1
