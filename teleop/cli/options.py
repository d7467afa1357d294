"""Options that several subcommands share (argument parsing only)."""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_json", "add_guard", "guard_overrides", "add_progress", "progress_wanted"]


def add_json(parser: argparse.ArgumentParser, what: str, *, instead: str = "") -> None:
    """Add ``--json [FILE]``: ``what`` as JSON to FILE, or to standard output with ``-`` or no value.

    The same option, with the same meaning, on every subcommand; ``instead`` says what standard
    output then leaves out (e.g. ``"instead of the table"``).
    """
    tail = f", {instead}" if instead else ""
    parser.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="FILE",
        help=f"write {what} as JSON to FILE (default: standard output{tail})",
    )


def add_progress(parser: argparse.ArgumentParser) -> None:
    """Add ``--progress`` / ``--no-progress`` (default: a bar when stderr is a terminal)."""
    parser.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar on stderr (default: when stderr is a terminal)",
    )


def progress_wanted(args: argparse.Namespace) -> bool:
    """Whether to draw the progress bar: as ``--progress`` / ``--no-progress`` say, else when stderr is a
    terminal."""
    return sys.stderr.isatty() if args.progress is None else bool(args.progress)


def add_guard(parser: argparse.ArgumentParser) -> None:
    """Add ``--guard NAME``: the run-time guard (replaces the scenario's ``[guard]`` table)."""
    from teleop.guards import GUARDS

    parser.add_argument(
        "--guard",
        choices=GUARDS,
        metavar="NAME",
        help="run-time passivity guard: " + ", ".join(GUARDS) + " (replaces the scenario's [guard] table; "
        "tdpa = time-domain passivity observer/controller, per channel on a delayed law; tank = energy "
        "tank; wave = wave variables on the law's delayed channels)",
    )


def guard_overrides(args: argparse.Namespace) -> list[str]:
    """The ``--set`` line that ``--guard NAME`` stands for (none without the option)."""
    return [] if args.guard is None else [f'guard={{type="{args.guard}"}}']
