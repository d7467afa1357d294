"""Start-up: each command imports only what it needs (checked on ``sys.modules``, never timed).

``teleop list`` reads the scenario files without numpy; ``check`` and ``run`` stay off
``scipy.signal`` (and its ``scipy.stats``/``scipy.interpolate``); ``run`` imports rerun only to
write ``--record``; OpenBLAS defaults to one thread. The commands run in a fresh interpreter, so
no earlier import can hide one.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import teleop.cli as cli

ROOT = Path(__file__).resolve().parents[1]


def _modules_after_each(commands: list[list[str]], tmp_path: Path) -> list[tuple[int, set[str]]]:
    """Run ``commands`` in order in one fresh interpreter; exit status and ``sys.modules`` after each.

    ``sys.modules`` only grows, so a module absent after a command was imported by none before it.
    """
    out = tmp_path / "modules.json"
    code = (
        "import json, sys\n"
        "from teleop.cli import main\n"
        "import os\n"
        "seen = []\n"
        f"for argv in {commands!r}:\n"
        "    rc = main(argv)\n"
        "    seen.append([rc, sorted(sys.modules) + ['$BLAS=' + os.environ['OPENBLAS_NUM_THREADS']]])\n"
        f"open({str(out)!r}, 'w').write(json.dumps(seen))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env)
    assert proc.returncode == 0, proc.stderr
    return [(rc, set(mods)) for rc, mods in json.loads(out.read_text())]


def _loaded(mods: set[str], top: str) -> bool:
    return any(m == top or m.startswith(top + ".") for m in mods)


def test_each_command_imports_only_what_it_needs(tmp_path: Path) -> None:
    rrd = tmp_path / "r.rrd"
    short = ["--duration", "0.01"]
    steps = _modules_after_each(
        [
            ["list"],
            ["check", "dual-user-peb"],
            ["run", "dual-user-peb", *short],
            ["run", "dual-user-peb", *short, "--record", str(rrd)],
        ],
        tmp_path,
    )
    assert [rc for rc, _ in steps] == [0, 0, 0, 0]
    (_, listed), (_, checked), (_, ran), (_, recorded) = steps
    for heavy in ("numpy", "scipy", "mujoco", "rerun", "controllers", "teleop.scenario", "analysis.network"):
        assert not _loaded(listed, heavy), heavy
    assert {m for m in listed if m.startswith("analysis.")} == {"analysis.errors", "analysis.lazy"}
    for heavy in ("scipy.signal", "scipy.stats", "scipy.interpolate", "rerun", "matplotlib"):
        assert not _loaded(ran, heavy), heavy  # ran includes everything check imported
    # a stable design needs no witness search (scipy.optimize, and the scipy.sparse it loads), no
    # scripted task (teleop.peg) and no batch (mujoco.batch)
    for heavy in ("scipy.optimize", "scipy.sparse", "teleop.peg", "teleop.sim.batch", "mujoco.batch"):
        assert not _loaded(ran, heavy), heavy
    assert _loaded(checked, "analysis.exact") and _loaded(ran, "mujoco")
    assert _loaded(recorded, "rerun") and rrd.is_file()
    # one OpenBLAS thread unless the user asks for more, set before numpy was imported (by list)
    assert "$BLAS=1" in listed


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_command_is_registered_by_its_module(command: str) -> None:
    # the parser built for one command knows it (and lists it in its usage line)
    usage = cli.build_parser(command).format_usage()
    assert command in usage.partition("{")[2].partition("}")[0].split(",")
    # the full parser (help, usage errors) lists exactly the table's commands
    full = cli.build_parser().format_usage().partition("{")[2].partition("}")[0].split(",")
    assert set(full) == set(cli.COMMANDS)
