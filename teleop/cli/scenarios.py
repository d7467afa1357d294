"""``teleop list`` and ``teleop check SCENARIO``: the bundled scenarios and the stability gate."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from teleop.catalog import list_scenarios
from teleop.cli.options import add_json, add_progress, progress_wanted
from teleop.outputs import check_output

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``list`` and ``check`` subcommands."""
    p = sub.add_parser(
        "list", help="the bundled scenarios, one line each (exit 2 when there are none: a broken install)"
    )
    p.set_defaults(func=_list)
    c = sub.add_parser("check", help="every criterion and the gate decision for a scenario")
    c.add_argument("scenario", help="bundled scenario name or path to a scenario TOML file")
    c.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any scenario field (dotted key, TOML value); repeatable",
    )
    add_json(c, "the verdicts and gate", instead="not the table")
    c.add_argument(
        "--confirm-witness",
        action="store_true",
        help="for an unstable verdict, simulate the witness terminations and compare growth and pole; "
        "check the hardware basis's witness by the fine-step rig",
    )
    add_progress(c)
    c.set_defaults(func=_check)


def _list(args: argparse.Namespace) -> int:
    rows = list_scenarios()
    width = max((len(n) for n, _ in rows), default=0)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def _print_sampled(report: Any) -> None:
    """The ``sampled`` basis (what decides the gate) and the scenario's own loop, in lines."""
    disc = report.discrete
    if disc is not None:
        ana, dt = disc.analysis, disc.dt
        print(f"sampled basis      {disc.verdict.upper()} at dt = {dt:g} s (decides the gate)")
        print(
            f"  damping margin   {ana.damping_margin:.6g} N s/m at theta = {ana.theta_margin:.4g} "
            f"rad/sample ({ana.theta_margin / dt:.4g} rad/s)"
        )
        print(
            f"  mu peak          {ana.mu_peak:.6g} at theta = {ana.theta_peak:.4g} rad/sample "
            f"({ana.theta_peak / dt:.4g} rad/s)"
        )
        word = "PASSIVE" if ana.passive else "NOT PASSIVE"
        print(f"  passivity        {word} (discrete: He Z_d on the unit circle)")
        w = disc.witness
        if w is not None and w.verified:
            print(f"  witness          max |z| = {w.rho_plan:.9g} with (verified on its own plan):")
            for line in w.sets:
                print(f"                     --set '{line}'")
    print(f"own loop           {report.sampled.detail}")


def _print_hardware(hw: Any) -> None:
    """The ``hardware`` basis (reported, not gated on), in lines."""
    if hw is None:
        return
    word = hw.summary().removeprefix("hardware: ").upper()
    margin = (
        f"margin {hw.margin:.6g} N s/m (N m s/rad) at {hw.omega_peak:.4g} rad/s; "
        if hw.margin == hw.margin
        else ""
    )
    lag = " through the motors' electrical lag" if "electrical_lag" in hw.extra else ""
    print(f"hardware basis     {word} ({margin}continuous devices around the sampled law{lag}; not gated on)")
    w = hw.witness
    if w is not None:
        checked = {
            None: "not checked by the fine-step rig (--confirm-witness checks it)",
            True: "confirmed by the fine-step rig",
            False: "not confirmed by the fine-step rig",
        }[w.verified]
        print(
            f"  witness          a {w.kind} motion of the ports at {w.omega:.4g} rad/s draws energy out; "
            f"{checked}"
        )


def _check(args: argparse.Namespace) -> int:
    from analysis.results import jsonable
    from teleop.cli.analyze import format_report
    from teleop.confirm import describe
    from teleop.pipeline import check, load
    from teleop.progress import PhaseBar

    out = check_output(args.json, "--json")
    scn = load(args.scenario, args.overrides)
    bar = PhaseBar(sys.stderr, progress_wanted(args), label="check")
    try:
        chk = check(scn, progress=bar)
    finally:
        bar.close()
    scn, system, report = chk.scenario, chk.system, chk.gate
    rep = chk.to_json()
    run = describe(system, report.witness, simulate=args.confirm_witness)
    rep["witness_run"] = jsonable(run)
    hardware = report.hardware
    if args.confirm_witness and hardware is not None and hardware.witness is not None:
        from teleop.sim.hardware_basis import hardware_check

        hardware = hardware_check(system, verify=True)
        rep["hardware"] = hardware.to_json()
    if out is not None:
        out.write_json(rep)
    if out is None or out.target is not None:
        net = system.teleoperator
        print(format_report(f"scenario {scn.name}", net.form, list(net.ports), rep))
        _print_sampled(report)
        _print_hardware(hardware)
        for note in system.notes:
            print(f"note               {note}")
        for w in report.warnings:
            print(f"warning            {w}")
        print(f"gate               {report.decision.upper()}: {report.reason}")
        if run is not None:
            print(f"witness run        {run['detail']}")
    return 0 if report.passes else 1
