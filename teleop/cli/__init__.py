"""The ``teleop`` command line: one module per subcommand, registered here.

:func:`main` is the one error boundary: bad input is one line and exit status 2, any other
exception one line and exit status 1 with a hint to rerun with ``--debug`` (which shows the
traceback), Ctrl-C 130 and SIGTERM 143 (:mod:`teleop.signals`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence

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
    "compare": "teleop.cli.compare",
    "batch": "teleop.cli.batch",
    "zwidth": "teleop.cli.zwidth",
}

DESCRIPTION = """\
Simulate multilateral haptic teleoperation in MuJoCo, gated by an exact n-port stability analysis.

Start with 'teleop list' (the bundled scenarios), 'teleop check dual-user-peb' (is it stable, and
why) and 'teleop run dual-user-peb' (simulate it). 'teleop COMMAND --help' explains each command.
"""

EPILOG = """\
exit status:
  0    done (and, for check/analyze --gate/run, the gate passes)
  1    the gate refuses, the analysis is not stable (analyze --gate), or an unexpected error
       (rerun with --debug for its traceback)
  2    bad input (a file, an option or a value), or a job over its memory or time limit
  3    the run diverged
  130  interrupted (Ctrl-C); 143 terminated (SIGTERM): files written so far are marked partial

Units are SI: forces in N (or N m), positions in m (or rad), energies in J, damping in N s/m."""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("teleop")
    except PackageNotFoundError:  # pragma: no cover - run from a source tree without installing
        return "unknown"


class _Version(argparse.Action):
    """``--version``: the installed version, read (importlib.metadata, ~50 ms) only when asked."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)  # type: ignore[arg-type]

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> None:
        print(f"teleop {_version()}")
        parser.exit()


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser: with ``command``, only that subcommand's module; else every subcommand."""
    return _build(command)[0]


def subcommand_parsers() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand's parser by name (the CLI reference in the documentation renders them)."""
    return _build(None)[1]


def _build(command: str | None) -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    import importlib

    parser = argparse.ArgumentParser(
        prog="teleop",
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action=_Version, help="show the version and exit")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    parser.add_argument(
        "--max-memory",
        type=float,
        metavar="GIB",
        help="memory a job may use (GiB; default half the machine's memory, at most 8)",
    )
    parser.add_argument(
        "--max-time",
        type=float,
        metavar="S",
        help="seconds an uninterruptible computation may take (default 120)",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    mods = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for mod in mods:
        importlib.import_module(mod).register(sub)
    return parser, dict(sub.choices)


_BREAKS = {c: ascii(chr(c))[1:-1] for c in (0x0A, 0x0B, 0x0C, 0x0D, 0x1C, 0x1D, 0x1E, 0x85, 0x2028, 0x2029)}
"""Every character that ends a line (``str.splitlines``), and its escape (``\\n``, ``\\x85``, ...)."""


def _one_line(text: str) -> str:
    """``text`` on one line: every line break shown escaped."""
    return text.translate(_BREAKS)


def guarded(func: Callable[[], int], debug: bool = False) -> int:
    """Run ``func`` inside the error boundary; returns its exit status (see the module docstring)."""
    from teleop.signals import interrupted_status

    try:
        return int(func())
    except UserError as exc:  # one line, whatever the message quotes (a key with a newline in it)
        print(f"teleop: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into e.g. `head`: not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        status = interrupted_status()
        print("teleop: terminated" if status == 143 else "teleop: interrupted", file=sys.stderr)
        return status
    except MemoryError:
        print("teleop: error: out of memory (lower teleop --max-memory to refuse such jobs)", file=sys.stderr)
        return 1
    except Exception as exc:  # the boundary: anything unexpected is one line, exit 1
        if debug:
            import traceback

            traceback.print_exc()
        line = _one_line(str(exc)) or "(no message)"
        print(
            f"teleop: internal error: {type(exc).__name__}: {line[:300]}"
            + ("" if debug else " (rerun with --debug for the traceback)"),
            file=sys.stderr,
        )
        return 1


_VALUED = ("--max-memory", "--max-time")
"""Top-level options that take a value (skipped when looking for the subcommand)."""


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is neither an option nor an option's
    value), if any."""
    words = iter(argv)
    for a in words:
        if a in _VALUED:
            next(words, None)
        elif not a.startswith("-"):
            return a
    return None


def _dispatch(argv: list[str]) -> int:
    from teleop.limits import set_limits

    args = build_parser(_command(argv)).parse_args(argv)
    set_limits(args.max_memory, args.max_time)
    return int(args.func(args))


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (listed in ``teleop --help``).

    Unless the environment says otherwise, OpenBLAS runs one thread (``OPENBLAS_NUM_THREADS=1``,
    set before numpy is first imported): every product here is small, and idle OpenBLAS workers
    spin for ~0.1 s after each threaded call, which would double the CPU time of the 1 kHz loop.
    """
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from teleop.signals import install

    install()
    args = list(sys.argv[1:] if argv is None else argv)
    return guarded(lambda: _dispatch(args), debug="--debug" in args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
