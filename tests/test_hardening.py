"""Every entry point hardened (issue 15's reproducers): bad input is exit 2 and one line, jobs over their
estimated limits are refused before anything is allocated, output paths are checked before the work,
no file that is not a regular one is replaced, an unexpected error is one line (exit 1) with a hint to
rerun with --debug, SIGTERM behaves like Ctrl-C (exit 143), an interrupted batch keeps its finished
chunks and an interrupted reproduce never exits 0 on a truncated report."""

from __future__ import annotations

import functools
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from teleop.cli import build_parser, main, subcommand_parsers

ROOT = Path(__file__).resolve().parents[1]


def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str], status: int = 2) -> str:
    """Run ``teleop argv`` in-process: the exit status, and stderr is exactly one ``teleop:`` line."""
    assert main(argv) == status
    err = capsys.readouterr().err.strip().splitlines()
    err = [e for e in err if not e.startswith("teleop: warning:")]
    assert len(err) == 1, err
    assert err[0].startswith("teleop: error: ") and "Traceback" not in err[0]
    return err[0].removeprefix("teleop: error: ")


def never(*args: object, **kwargs: object) -> None:
    raise AssertionError("the work started although its output path is bad")


# ---------------------------------------------------------------------- bad input, one line
@pytest.fixture
def files(tmp_path: Path) -> Path:
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00bad")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00bad")
    (tmp_path / "dir.toml").mkdir()
    (tmp_path / "abc.json").write_text('{"entries": [[{"num": "abc", "den": [1]}]]}')
    (tmp_path / "tiny.json").write_text('{"entries": [[{"num": [1e-308, 10.0, 5.0], "den": [1.0, 0.0]}]]}')
    huge = json.dumps({"entries": [[{"num": [1.0] * 20000, "den": [1.0, 0.0]}]]})
    (tmp_path / "huge.json").write_text(huge)  # roots of a degree-19999 polynomial: minutes and GBs
    text = (ROOT / "assets" / "scenarios" / "dual-user-peb.toml").read_text()
    (tmp_path / "key.toml").write_text('"a\\u0085b\\nc" = 1\n' + text)  # a key with two line breaks
    return tmp_path


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["check", "{d}/bin.toml"], "bin.toml: not a TOML file (not UTF-8 text at byte 0)"),
        (["analyze", "{d}/bin.json"], "bin.json: not a JSON file (not UTF-8 text at byte 0)"),
        (["check", "{d}/dir.toml"], "dir.toml: is a directory, not a scenario file"),
        (["check", "{d}/key.toml"], "a\\x85b\\nc: unknown key"),
        (["analyze", "{d}/huge.json"], "entries: polynomial degree 19999 is over the limit of 64"),
        (["analyze", "{d}/tiny.json"], "entry [0][0] num: coefficients from 1e-308 to 10 are outside"),
        (["analyze", "{d}"], "is a directory, not a network file"),
        (["analyze", "{d}/abc.json"], "entry [0][0] num: coefficients must be a non-empty list of numbers"),
        (["run", "dual-user-peb", "--duration", "-5"], "duration: must be > 0 (set by --duration -5)"),
        (["check", "dual-user-peb", "--set", "controller.Kp=[5,"], "--set controller.Kp=[5,: cannot parse"),
        (["check", "dual-user-peb", "--set", "controller.alpha=true"], "alpha must be a number in [0, 1]"),
        (["check", "dual-user-peb", "--set", "controller.Kv=[true,5,5]"], "Kv_m1 must be a number or a"),
        (
            ["check", "dual-user-peb", "--set", "controller.Kp=[1e300,5,5]"],
            "controller.Kp.0: 1e+300 is outside the numerically meaningful range "
            "(1e-30 <= |value| <= 1e+09, or 0)",
        ),
        (["check", "dual-user-peb", "--set", "controller.Kv=[1e200,5,5]"], "outside the numerically"),
        (["check", "dual-user-peb", "--set", "controller.Kp=[1e100,5,5]"], "outside the numerically"),
        (["linearize", "two-handed-3dof", "--omega", "1e300"], "--omega: 1e+300 rad/s is outside"),
        (["batch", "dual-user-peb", "--samples", "2", "--seed", "-1"], "--seed must be >= 0"),
        (["batch", "dual-user-peb", "--samples", "2", "--worst", "-3"], "--worst must be >= 0"),
        (["batch", "dual-user-peb", "--samples", "2", "--threads", "0"], "--threads must be at least 1"),
        (
            ["batch", "dual-user-peb", "--samples", "2", "--vary", "duration=uniform:-2:-1"],
            "duration: must be > 0 (set by --vary duration=uniform:-2:-1)",
        ),
        (["design", "dual-user-peb", "--maximize", "controller.wibble"], "controller.wibble: unknown key"),
        (
            ["sweep", "dual-user-peb", "--grid", "controller.Kp.1=1:2:3", "--grid", "controller.Kp.1=1:2:3"],
            "--grid controller.Kp.1: the same key twice",
        ),
        (["sweep", "dual-user-peb", "--grid", "controller.Kp.1=1:2:3", "--png", "x.jpgg"], "type '.jpgg'"),
        (["sweep", "dual-user-peb", "--grid", "controller.Kp.1=1:2:3", "--png", "m"], "'(no suffix)'"),
        (["reproduce", "--out", "{d}/abc.json"], "exists and is not a directory"),
    ],
)
def test_bad_input_is_one_line(
    files: Path, capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    line = one_line_error(capsys, [a.format(d=files) for a in argv])
    assert message in line


def test_a_termination_of_huge_degree_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    den = "[1" + ",1" * 40 + "]"
    argv = ["check", "dual-user-peb", "--set", f"ports.h1.termination={{type='tf', num=[1], den={den}}}"]
    assert "ports.h1.termination.den: degree 40 is over the limit of 32" in one_line_error(capsys, argv)


def test_a_missing_scheduler_fails_fast_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["batch", "dual-user-peb", "--samples", "2", "--scheduler", "tcp://127.0.0.1:1"]
    assert "--scheduler: no scheduler at tcp://127.0.0.1:1" in one_line_error(capsys, argv)


def test_the_scheduler_probe_passes_a_listening_address_on_to_dask() -> None:
    """The refusal above comes from a plain TCP connect (at once, not after Dask's 5 s of retries); an
    address where something listens, and any other kind of address, is left to Dask's client."""
    import socket

    from teleop.errors import UserError
    from teleop.study import _probe

    with socket.create_server(("127.0.0.1", 0)) as srv:
        port = srv.getsockname()[1]
        assert _probe(f"tcp://127.0.0.1:{port}") is None and _probe(f"127.0.0.1:{port}") is None
    with pytest.raises(
        UserError, match=f"no scheduler at tcp://127.0.0.1:{port} \\(ConnectionRefusedError\\)"
    ):
        _probe(f"tcp://127.0.0.1:{port}")
    assert _probe("inproc://10.0.0.1/1/1") is None and _probe("tcp://host:notaport") is None


# ---------------------------------------------------------------------- resource limits
@pytest.mark.parametrize(
    ("argv", "limit"),
    [
        (["check", "dual-user-peb", "--set", "controller.delay=1e6"], "--max-memory"),
        (["check", "dual-user-peb", "--set", "controller.delay=100"], "--max-memory"),
        (["check", "dual-user-peb", "--set", "controller.delay=3"], "--max-time"),
        (["batch", "dual-user-peb", "--samples", "100000000"], "--max-memory"),
        (["sweep", "dual-user-peb", "--grid", "controller.delay=0:0.1:100000000"], "--max-memory"),
    ],
)
def test_jobs_over_their_estimate_are_refused_before_allocating(
    capsys: pytest.CaptureFixture[str], argv: list[str], limit: str
) -> None:
    line = one_line_error(capsys, argv)
    cause = {"check": "controller.delay", "run": "duration = 1e+06 s", "batch": "--samples"}
    cause["sweep"] = "--grid"
    assert line.startswith(cause[argv[0]]) and f"raise it with teleop {limit}" in line


def test_the_limits_can_be_raised_and_lowered(capsys: pytest.CaptureFixture[str]) -> None:
    from teleop.limits import DEFAULT_TIME, LIMITS

    try:
        line = one_line_error(capsys, ["--max-time", "1e-6", "check", "dual-user-peb"])
        assert line.startswith("controller.delay: the sampled loop") and "time limit of 1e-06 s" in line
        line = one_line_error(capsys, ["--max-memory", "0.0001", "run", "dual-user-peb", "--duration", "10"])
        assert line.startswith("duration = 10 s: 10000 steps")
        line = one_line_error(capsys, ["--max-memory", "-1", "list"])
        assert line == "--max-memory must be a finite number > 0"
        assert main(["list"]) == 0 and LIMITS.time == DEFAULT_TIME  # each command starts from the defaults
    finally:
        main(["list"])
        capsys.readouterr()


# ---------------------------------------------------------------------- output files
def test_outputs_are_checked_before_the_work(
    files: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("teleop.cli.batch.run_sweep", never)
    monkeypatch.setattr("teleop.cli.design.sweep", never)
    monkeypatch.setattr("teleop.cli.design.bisect", never)
    monkeypatch.setattr("teleop.pipeline.check", never)
    monkeypatch.setattr("teleop.reproduce._paper000", never)
    for argv in (
        ["batch", "dual-user-peb", "--samples", "128", "--json", "/proc/x.json"],
        ["sweep", "dual-user-peb", "--grid", "controller.Kp.1=1:2:3", "--json", "/proc/x.json"],
        ["design", "dual-user-peb", "--maximize", "controller.Kp.1", "--json", "/proc/x.json"],
        ["run", "dual-user-peb", "--record", "/proc/x.rrd"],
        ["run", "dual-user-peb", "--summary", str(files)],
        ["run", "dual-user-peb", "--summary", "/no-such-dir/s.json"],
        ["reproduce", "--out", "/proc/report"],
    ):
        line = one_line_error(capsys, argv)
        assert argv[-2] in line and argv[-1] in line


def test_run_never_replaces_what_is_not_a_regular_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    real, link = tmp_path / "real.json", tmp_path / "link.json"
    real.write_text("{}")
    link.symlink_to(real.name)
    opts = ["--duration", "0.2", "--no-progress"]
    assert stat.S_ISCHR(os.lstat("/dev/zero").st_mode)  # a device that takes writes (not /dev/null)
    assert main(["run", "dual-user-peb", *opts, "--summary", str(link), "--record", "/dev/zero"]) == 0
    assert stat.S_ISLNK(os.lstat(link).st_mode) and json.loads(real.read_text())["steps"] == 200
    assert stat.S_ISCHR(os.lstat("/dev/zero").st_mode)
    capsys.readouterr()
    line = one_line_error(capsys, ["run", "dual-user-peb", *opts, "--record", "/dev/full"])
    assert line == "--record /dev/full: cannot write: No space left on device"
    assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]


def test_json_to_stdout_replaces_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "dual-user-peb", "--duration", "0.2", "--no-progress", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 200
    assert main(["check", "dual-user-peb", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["gate"] == "pass-marginal"


# ---------------------------------------------------------------------- the error boundary
def test_an_unexpected_error_is_one_line_with_a_debug_hint(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken() -> list[tuple[str, str]]:
        raise RuntimeError("something\nunexpected")

    monkeypatch.setattr("teleop.cli.scenarios.list_scenarios", broken)
    assert main(["list"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "teleop: internal error: RuntimeError: something\\nunexpected (rerun with --debug for the traceback)"
    ]
    assert main(["--debug", "list"]) == 1
    err = capsys.readouterr().err
    assert "Traceback (most recent call last)" in err and 'raise RuntimeError("something' in err


def test_version_help_and_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.startswith("teleop 0.")
    text = build_parser().format_help()
    assert "exit status:" in text and "143" in text and "``" not in text and "--debug" in text


def test_every_positional_and_option_has_help() -> None:
    import argparse

    parser = build_parser()
    missing = []
    for name, p in [("teleop", parser), *subcommand_parsers().items()]:
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not a.help:
                missing.append(f"{name} {a.dest}")
    assert not missing, missing


def test_list_with_no_bundled_scenarios_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("teleop.catalog.SCENARIOS", tmp_path)
    assert "no bundled scenarios" in one_line_error(capsys, ["list"])


def test_analyze_gate_has_the_check_contract(capsys: pytest.CaptureFixture[str]) -> None:
    nets = ROOT / "assets" / "networks"
    assert main(["analyze", str(nets / "dual-user-peb-b.json")]) == 0  # a completed analysis
    assert main(["analyze", str(nets / "dual-user-peb-b.json"), "--gate"]) == 1  # unstable
    assert main(["analyze", str(nets / "dual-user-peb.json"), "--gate"]) == 0  # marginal
    capsys.readouterr()


# ---------------------------------------------------------------------- interruptions
def test_sigterm_is_like_ctrl_c_exit_143_files_marked_partial(tmp_path: Path) -> None:
    # long enough that the bar (shown after 2 s of wall time) appears on any machine: ~18 s at 170x
    rrd, js = tmp_path / "x.rrd", tmp_path / "s.json"
    argv = ["run", "dual-user-peb", "--duration", "3000", "--record", str(rrd), "--summary", str(js)]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from teleop.cli import main; sys.exit(main(sys.argv[1:]))",
            *argv,
            "--progress",
        ],
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    assert proc.stderr is not None
    deadline = time.monotonic() + 120
    seen = ""
    while "real time" not in seen and time.monotonic() < deadline:  # the bar: the loop is running
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGTERM)
    rest = proc.communicate(timeout=120)[1]
    assert proc.returncode == 143, seen + rest
    s = json.loads(js.read_text())
    assert s["status"] == "interrupted" and s["partial"] and 0 < s["steps"] < s["n_steps"]
    assert rrd.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json", "x.rrd"]  # no temporary left


def test_an_interrupted_batch_keeps_its_finished_chunks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import teleop.cli.batch as cb
    from teleop.pipeline import run_variants
    from teleop.study import run_sweep

    calls = []

    def second_chunk_interrupted(*args: object) -> list[dict[str, object]]:
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return run_variants(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(cb, "run_sweep", functools.partial(run_sweep, chunk_fn=second_chunk_interrupted))
    js = tmp_path / "b.json"
    argv = ["batch", "dual-user-peb", "--samples", "4", "--chunk", "2", "--set", "duration=0.2"]
    assert main([*argv, "--json", str(js), "--no-progress"]) == 130
    rep = json.loads(js.read_text())
    assert rep["partial"] and rep["samples_requested"] == 4
    assert [s["index"] for s in rep["samples"]] == [0, 1] and rep["aggregate"]["samples"] == 2
    assert "interrupted: 2 of 4 samples finished" in capsys.readouterr().err


def test_an_interrupted_reproduce_never_exits_0(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import teleop.reproduce as rp
    import teleop.signals as sg

    monkeypatch.setattr(rp, "QUICK_DURATION", 0.05)
    monkeypatch.setattr(rp, "FULL_DURATION", 0.05)
    monkeypatch.setattr(sg, "install", lambda: None)
    monkeypatch.setattr(sg, "_received", [signal.SIGINT])  # Ctrl-C, caught by a simulation loop
    assert main(["reproduce", "--quick", "--out", str(tmp_path / "r"), "--no-progress"]) == 130
    assert not (tmp_path / "r" / "report.md").exists() and not (tmp_path / "r" / "results.json").exists()
    assert capsys.readouterr().err.strip() == "teleop: interrupted"


def test_input_nested_too_deeply_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Python's parsers recurse: 100000 nested arrays raised RecursionError (an internal error, exit 1)
    deep = "[" * 100000 + "]" * 100000
    net, scn = tmp_path / "deep.json", tmp_path / "deep.toml"
    net.write_text('{"entries": ' + deep + "}")
    scn.write_text(f"x = {deep}\n")
    assert "deep.json: invalid JSON: arrays or objects nested too deeply" in one_line_error(
        capsys, ["analyze", str(net)]
    )
    assert "deep.toml: invalid TOML: arrays or tables nested too deeply" in one_line_error(
        capsys, ["check", str(scn)]
    )
    line = one_line_error(capsys, ["check", "dual-user-peb", "--set", f"duration={deep}"])
    assert line.endswith("cannot parse the value as TOML: nested too deeply")


@pytest.mark.parametrize("key", ["controller.Kv=[1e-200,10,10]", "controller.Kp=[6.2e-142,5,5]"])
def test_tiny_nonzero_numbers_are_outside_the_meaningful_range(capsys, key: str) -> None:
    # found by the 1000-example scenario fuzz: 1e-150 gains gave overflow warnings and an internal
    # LinAlgError (exit 1); zero is a value, 1e-30 the floor (as for network coefficients)
    line = one_line_error(capsys, ["check", "dual-user-peb", "--set", key])
    assert "is outside the numerically meaningful range (1e-30 <= |value| <= 1e+09, or 0)" in line
