"""Start-up: each command imports only what it needs (checked on ``sys.modules``, never timed).

``teleop list`` reads the scenario files without numpy; ``check`` and ``run`` stay off
``scipy.signal`` (and its ``scipy.stats``/``scipy.interpolate``); ``run`` imports rerun only to
write ``--record``. Each check runs in a fresh interpreter, so earlier imports cannot hide one.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import teleop.cli as cli

ROOT = Path(__file__).resolve().parents[1]


def _modules_after(argv: list[str], tmp_path: Path) -> tuple[int, set[str]]:
    out = tmp_path / "modules.json"
    code = (
        "import json, sys\n"
        "from teleop.cli import main\n"
        f"rc = main({argv!r})\n"
        f"open({str(out)!r}, 'w').write(json.dumps(sorted(sys.modules)))\n"
        "sys.exit(rc)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    return proc.returncode, set(json.loads(out.read_text()))


def _loaded(mods: set[str], top: str) -> bool:
    return any(m == top or m.startswith(top + ".") for m in mods)


def test_list_imports_no_numpy(tmp_path: Path) -> None:
    rc, mods = _modules_after(["list"], tmp_path)
    assert rc == 0
    for heavy in ("numpy", "scipy", "mujoco", "rerun", "controllers", "teleop.scenario", "analysis.network"):
        assert not _loaded(mods, heavy), heavy
    assert {m for m in mods if m.startswith("analysis.")} == {"analysis.errors"}


def test_check_and_run_stay_off_scipy_signal_and_rerun(tmp_path: Path) -> None:
    rc, mods = _modules_after(["check", "dual-user-peb"], tmp_path)
    assert rc == 0
    rc, run_mods = _modules_after(["run", "dual-user-peb", "--duration", "0.01"], tmp_path)
    assert rc == 0
    for m in (mods, run_mods):
        for heavy in ("scipy.signal", "scipy.stats", "scipy.interpolate", "rerun", "matplotlib"):
            assert not _loaded(m, heavy), heavy
    assert _loaded(run_mods, "mujoco")


def test_record_imports_rerun(tmp_path: Path) -> None:
    rrd = tmp_path / "r.rrd"
    rc, mods = _modules_after(["run", "dual-user-peb", "--duration", "0.01", "--record", str(rrd)], tmp_path)
    assert rc == 0 and rrd.is_file() and _loaded(mods, "rerun")


@pytest.mark.parametrize("command", sorted(cli.COMMANDS))
def test_every_command_is_registered_by_its_module(command: str) -> None:
    # the parser built for one command knows it (and lists it in its usage line)
    usage = cli.build_parser(command).format_usage()
    assert command in usage.partition("{")[2].partition("}")[0].split(",")
    # the full parser (help, usage errors) lists exactly the table's commands
    full = cli.build_parser().format_usage().partition("{")[2].partition("}")[0].split(",")
    assert set(full) == set(cli.COMMANDS)
