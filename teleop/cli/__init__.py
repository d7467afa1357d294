"""The ``teleop`` command line: one module per subcommand, registered here."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from teleop.errors import UserError

# The module of every subcommand; each module defines ``register(subparsers) -> None`` which adds
# its parsers and sets ``func`` (a callable ``args -> int`` exit status) on each. Only the module of
# the command being run is imported (``teleop list`` stays free of numpy, scipy and mujoco); help
# and usage errors register them all.
COMMANDS: dict[str, str] = {
    "analyze": "teleop.cli.analyze",
    "linearize": "teleop.cli.linearize",
    "list": "teleop.cli.scenarios",
    "check": "teleop.cli.scenarios",
    "run": "teleop.cli.run",
    "sweep": "teleop.cli.design",
    "design": "teleop.cli.design",
    "reproduce": "teleop.cli.reproduce",
    "batch": "teleop.cli.batch",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: with ``command``, only that subcommand's module; else every subcommand."""
    import importlib

    parser = argparse.ArgumentParser(prog="teleop", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    mods = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for mod in mods:
        importlib.import_module(mod).register(sub)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word not starting with ``-``), if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 refused/unstable gate, 2 bad input, 3 diverged).

    Unless the environment says otherwise, OpenBLAS runs one thread (``OPENBLAS_NUM_THREADS=1``,
    set before numpy is first imported): every product here is small, and idle OpenBLAS workers
    spin for ~0.1 s after each threaded call, which would double the CPU time of the 1 kHz loop.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command(words))
    args = parser.parse_args(words)
    try:
        return int(args.func(args))
    except UserError as exc:  # analysis.network.NetworkError included
        print(f"teleop: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("teleop: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
