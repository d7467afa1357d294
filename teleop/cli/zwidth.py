"""``teleop zwidth MODEL.xml --port NAME --dt T ...``: the largest virtual stiffness a device renders
passively at a port, over a range of virtual damping (computed by :mod:`teleop.zwidth`)."""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from teleop.cli.options import add_json
from teleop.errors import UserError
from teleop.outputs import IMAGE_SUFFIXES, check_output

__all__ = ["register", "run", "parse_b_range"]


def register(sub: Any) -> None:
    """Add the ``zwidth`` subcommand."""
    p = sub.add_parser(
        "zwidth",
        help="Z-width: the stiffest virtual wall a device renders passively at a port, over virtual damping",
        description=(
            "The largest virtual stiffness K_max(B) of the wall U = -(K x + B v) (the project's law, "
            "velocity by backward difference of the sampled positions, forces held between samples) that "
            "keeps the device's port passive. --basis hardware: the continuous device around the wall "
            "(Colgate & Schenkel's condition, exact); --basis sampled: the device as the simulator's "
            "integrator steps it."
        ),
    )
    p.add_argument("model", help="MJCF model file")
    p.add_argument("--port", required=True, metavar="NAME", help="the declared port (or a joint) to map")
    p.add_argument("--dt", required=True, type=float, metavar="T", help="sample period of the controller (s)")
    p.add_argument(
        "--delay", type=int, default=0, metavar="SAMPLES", help="delay of the wall in whole samples"
    )
    p.add_argument(
        "--filter", type=float, metavar="HZ", help="first-order low-pass cutoff on the velocity estimate (Hz)"
    )
    p.add_argument(
        "--filter-form",
        choices=("zoh", "backward"),
        default="zoh",
        help="the filter's discretization: zoh (the project's law, one sample behind; default) or backward "
        "(B s/(tau s + 1) mapped by the backward difference, as Brown & Colgate)",
    )
    p.add_argument(
        "--quantization", type=float, metavar="DELTA", help="encoder resolution at the port (m or rad)"
    )
    p.add_argument(
        "--coulomb", type=float, metavar="F", help="Coulomb friction of the device at the port (N or N m)"
    )
    p.add_argument(
        "--electrical",
        type=float,
        metavar="T_E",
        help="the motor's electrical time constant L/R at a joint port (s): the wall's torque through the "
        "winding's lag",
    )
    p.add_argument(
        "--B",
        dest="b_range",
        metavar="LO:HI:N",
        help="virtual dampings: N values from LO to HI (N s/m or N m s/rad; default 0 to twice the device's; "
        "write --B=-1:1:21 when LO is negative)",
    )
    p.add_argument(
        "--basis",
        choices=("hardware", "sampled"),
        default="hardware",
        help="which passivity (default hardware)",
    )
    p.add_argument(
        "--png", metavar="FILE", help="draw the map into FILE (.png, .pdf, .svg, ...; - for PNG on stdout)"
    )
    add_json(p, "the map", instead="instead of the table")
    p.set_defaults(func=run)


def parse_b_range(text: str | None) -> tuple[float, float, int] | None:
    """``LO:HI:N`` -> ``(lo, hi, n)``; ``UserError`` otherwise."""
    if text is None:
        return None
    parts = text.split(":")
    if len(parts) != 3:
        raise UserError(f"--B {text}: expected LO:HI:N")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise UserError(f"--B {text}: expected LO:HI:N (numbers, N a whole number)") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise UserError(f"--B {text}: LO and HI must be finite")
    return lo, hi, n


def run(args: argparse.Namespace) -> int:
    """Run ``teleop zwidth``; returns 0."""
    from teleop.zwidth import format_table, zwidth, zwidth_plot

    json_out = check_output(args.json, "--json")
    png_out = check_output(args.png, "--png", suffixes=IMAGE_SUFFIXES)
    if not math.isfinite(args.dt) or args.dt <= 0:
        raise UserError(f"--dt must be a positive number of seconds, got {args.dt:g}")
    res = zwidth(
        args.model,
        args.port,
        args.dt,
        b_range=parse_b_range(args.b_range),
        delay=args.delay,
        filter_hz=args.filter,
        filter_form=args.filter_form,
        quantization=args.quantization,
        coulomb=args.coulomb,
        basis=args.basis,
        electrical=args.electrical,
    )
    on_stdout = any(o is not None and o.target is None for o in (json_out, png_out))
    table = sys.stderr if on_stdout else sys.stdout
    print(format_table(res), file=table)
    if json_out is not None:
        json_out.write_json(res.to_json())
    if png_out is not None:
        fmt = png_out.target.suffix.lstrip(".").lower() if png_out.target is not None else "png"
        with png_out.staged() as tmp:
            zwidth_plot(res, tmp, fmt=fmt or "png")
        print(f"  map written to {png_out}", file=table)
    return 0
