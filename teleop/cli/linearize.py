"""``teleop linearize MODEL.xml --port P ... --omega W ...``: the impedance of a device at its ports.

Prints the port names and ``Z(j omega)`` (real and imaginary parts) at every requested frequency, and
the port inertia, damping and stiffness matrices when the rigid form ``Z = M s + B + K/s`` applies.
``--json`` prints ``{"ports", "omega", "real", "imag", ...}`` (frequency x row x column).

The model is loaded, linearized and evaluated by :mod:`teleop.impedance` (no argument parsing there),
so other front ends can reuse it.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from analysis.linearize import ROUTES, QposSpec
from teleop.cli.options import add_json
from teleop.errors import UserError
from teleop.impedance import is_scenario, linearize_model, model_response, scenario_response
from teleop.outputs import Output, check_output

__all__ = ["register", "run", "parse_qpos", "parse_omega", "format_report"]


def register(sub: Any) -> None:
    """Add the ``linearize`` subcommand."""
    p = sub.add_parser(
        "linearize",
        help="impedance of a MuJoCo model at its ports, or of a scenario's closed-loop teleoperator",
    )
    p.add_argument("model", help="MJCF model file, or a scenario (bundled name or .toml path)")
    p.add_argument(
        "--port", action="extend", nargs="+", metavar="NAME", help="declared ports or joints (models only)"
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="scenario override (scenarios only); repeatable",
    )
    p.add_argument("--omega", nargs="+", required=True, metavar="W", help="frequencies in rad/s (positive)")
    p.add_argument(
        "--lock", nargs="+", default=[], metavar="J", help="joints to remove (welded at the operating point)"
    )
    p.add_argument(
        "--qpos",
        nargs="+",
        metavar="Q",
        help="operating point: a keyframe, NAME=VALUE pairs (joints) or all nq values; default qpos0",
    )
    p.add_argument("--route", choices=ROUTES, default="structural", help="how M, B, K are obtained")
    add_json(p, "the port impedance", instead="instead of the table")
    p.set_defaults(func=run)


def parse_qpos(tokens: Sequence[str] | None) -> QposSpec:
    """``--qpos`` tokens -> ``None``, a keyframe name, a ``{joint: value}`` dict or a vector.

    Raises
    ------
    UserError
        On a mix of forms or a value that is not a finite number.
    """
    if not tokens:
        return None
    if all("=" in t for t in tokens):
        out = {}
        for t in tokens:
            name, _, val = t.partition("=")
            out[name] = _number(val, f"--qpos {t}")
        return out
    if any("=" in t for t in tokens):
        raise UserError("--qpos: give either NAME=VALUE pairs, or all nq values, or one keyframe name")
    if len(tokens) == 1 and not _is_number(tokens[0]):
        return tokens[0]
    return np.array([_number(t, "--qpos") for t in tokens])


MAX_OMEGA = 1e12
"""Largest frequency (rad/s) asked for: beyond it ``Z(j omega)`` of a mass overflows no longer but
loses every digit of the other terms."""


def parse_omega(tokens: Sequence[str]) -> np.ndarray:
    """``--omega`` tokens -> positive finite frequencies (rad/s); ``UserError`` otherwise."""
    w = np.array([_number(t, "--omega") for t in tokens])
    if np.any(w <= 0):
        raise UserError(f"--omega: frequencies must be positive, got {w[w <= 0][0]:g}")
    if np.any(w > MAX_OMEGA):
        raise UserError(
            f"--omega: {w[w > MAX_OMEGA][0]:g} rad/s is outside the numerically meaningful range "
            f"(at most {MAX_OMEGA:g} rad/s)"
        )
    return w


def _is_number(t: str) -> bool:
    try:
        float(t)
    except ValueError:
        return False
    return True


def _number(t: str, what: str) -> float:
    try:
        x = float(t)
    except ValueError:
        raise UserError(f"{what}: {t!r} is not a number") from None
    if not math.isfinite(x):
        raise UserError(f"{what}: {t!r} is not finite")
    return x


def _matrix(rows: list[list[float]], labels: Sequence[str], indent: str = "    ") -> list[str]:
    width = max(len(lab) for lab in labels)
    return [
        indent + f"{lab:<{width}}  " + "  ".join(f"{x:>13.6g}" for x in row)
        for lab, row in zip(labels, rows, strict=True)
    ]


def format_report(model: str, rep: dict[str, Any]) -> str:
    """Human-readable form of :func:`teleop.impedance.model_response`."""
    labels = rep["labels"]
    lines = [
        f"model   {model}",
        f"ports   {', '.join(rep['ports'])}   (rows/columns: {', '.join(labels)})",
        f"route   {rep['route']}, form {rep['form']}",
    ]
    if rep["locked"]:
        lines.append(f"locked  {', '.join(rep['locked'])} ({rep['lock_method']})")
    if rep["qpos_shift"]:
        lines.append(f"note    qpos moved by {rep['qpos_shift']:.3g} onto the equality constraints")
    for k, w in enumerate(rep["omega"]):
        lines.append(f"omega = {w:.6g} rad/s")
        lines.append("  Re Z")
        lines += _matrix(rep["real"][k], labels)
        lines.append("  Im Z")
        lines += _matrix(rep["imag"][k], labels)
    if rep["M"] is not None:
        for key, unit in (("M", "inertia"), ("B", "damping"), ("K", "stiffness")):
            lines.append(f"{key} ({unit}) at the ports")
            lines += _matrix(rep[key], labels)
    return "\n".join(lines)


def _format_scenario(rep: dict[str, Any]) -> str:
    lines = [f"scenario {rep['scenario']}: closed-loop teleoperator impedance, ports {rep['ports']}"]
    for k, w in enumerate(rep["omega"]):
        lines.append(f"  w = {w:g} rad/s")
        z = np.asarray(rep["real"][k]) + 1j * np.asarray(rep["imag"][k])
        width = max(len(lab) for lab in rep["labels"])
        lines += [
            f"    {lab:<{width}}  " + "  ".join(f"{f'{v.real:.6g}{v.imag:+.6g}j':>24}" for v in row)
            for lab, row in zip(rep["labels"], z, strict=True)
        ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run ``teleop linearize``; returns 0."""
    out = check_output(args.json, "--json")
    omega = parse_omega(args.omega)
    if is_scenario(args.model):
        if args.port:
            raise UserError("--port applies to model files; a scenario's ports are its own")
        rep = scenario_response(args.model, args.overrides, omega)
        _emit(out, rep, _format_scenario)
        return 0
    if not args.port:
        raise UserError("--port is required for a model file")
    if args.overrides:
        raise UserError("--set applies to scenarios, not model files")
    qpos = parse_qpos(args.qpos)
    lin = linearize_model(args.model, args.port, lock=args.lock, qpos=qpos, route=args.route)
    rep = model_response(lin, omega)
    _emit(out, rep, lambda r: format_report(args.model, r))
    return 0


def _emit(out: Output | None, rep: dict[str, Any], table: Callable[[dict[str, Any]], str]) -> None:
    """The JSON to ``--json`` and the table to stdout unless the JSON went there."""
    if out is not None:
        out.write_json(rep)
    if out is None or out.target is not None:
        print(table(rep))
