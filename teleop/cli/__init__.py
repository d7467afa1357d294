"""The ``teleop`` command line: one module per subcommand, registered here."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from analysis.network import NetworkError
from teleop.errors import UserError

# (module, name) pairs; each module defines ``register(subparsers) -> None`` which adds its parser and
# sets ``func`` (a callable ``args -> int`` exit status) on it.
_COMMANDS: tuple[str, ...] = (
    "teleop.cli.analyze",
    "teleop.cli.linearize",
    "teleop.cli.scenarios",
    "teleop.cli.run",
    "teleop.cli.design",
    "teleop.cli.reproduce",
    "teleop.cli.batch",
)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    import importlib

    parser = argparse.ArgumentParser(prog="teleop", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for mod in _COMMANDS:
        importlib.import_module(mod).register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (0 ok, 1 refused/unstable gate, 2 bad input, 3 diverged)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (UserError, NetworkError) as exc:
        print(f"teleop: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("teleop: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
