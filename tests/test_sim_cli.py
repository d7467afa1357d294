"""``teleop run``: exit statuses, the files it writes (complete, marked partial when the run stopped),
the summary's numbers and the progress bar."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from controllers.tracking import desired_position_map
from teleop.cli import main
from teleop.cli import run as cmd_run
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.summary import format_summary, summarize
from teleop.system import build_system


def files(tmp_path: Path) -> tuple[Path, Path, list[str]]:
    rrd, js = tmp_path / "out.rrd", tmp_path / "s.json"
    return rrd, js, ["--record", str(rrd), "--summary", str(js), "--no-progress"]


def test_passive_run_exits_0_with_both_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd, js, opts = files(tmp_path)
    assert main(["run", "dual-user-peb", "--duration", "4", *opts]) == 0
    s = json.loads(js.read_text())
    assert s["status"] == "completed" and not s["partial"] and not s["diverged"]
    assert s["steps"] == s["n_steps"] == 4000
    assert s["gate"]["decision"] == "pass-marginal" and s["gate"]["verdict"] == "marginal"
    assert s["energy"]["min"] >= -1e-9 and s["energy"]["peak"] > 0.01
    assert s["realtime_factor"] > 0 and s["wall_time"] > 0
    assert RrdReader(rrd).recordings()
    out = capsys.readouterr().out
    assert "dual-user-peb: completed" in out and "total" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.rrd", "s.json"]


def test_refused_gate_exits_1_and_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rrd, js, opts = files(tmp_path)
    assert main(["run", "dual-user-peb-b", *opts]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "gate refuses dual-user-peb-b" in err[0] and "unstable" in err[0]
    assert not rrd.exists() and not js.exists()


def test_allow_unstable_runs_and_shows_negative_energy(tmp_path: Path) -> None:
    _, js, opts = files(tmp_path)
    assert main(["run", "dual-user-peb-b", "--allow-unstable", *opts]) == 0
    s = json.loads(js.read_text())
    assert s["status"] == "completed" and s["gate"]["decision"] == "refuse"
    assert s["energy"]["min"] < -1.0 and s["energy"]["final"] < 0


def test_divergence_exits_3_and_still_writes_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rrd, js, opts = files(tmp_path)
    assert main(["run", "two-handed-3dof", "--allow-unstable", *opts]) == 3
    s = json.loads(js.read_text())
    assert s["diverged"] and s["partial"] and s["status"] == "diverged"
    assert 0 < s["stop_time"] < 20 and s["steps"] < s["n_steps"]
    assert s["message"].startswith(f"diverged at t = {s['stop_time']:.6g} s")
    assert RrdReader(rrd).recordings()
    assert "teleop: diverged at t = " in capsys.readouterr().err


def test_ctrl_c_writes_partial_files_and_exits_130(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    rrd, js, opts = files(tmp_path)
    calls = []

    def interrupt(self: cmd_run.Progress, done: int, total: int) -> None:
        calls.append(done)
        if len(calls) == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(cmd_run.Progress, "__call__", interrupt)
    assert main(["run", "dual-user-peb", *opts]) == 130
    s = json.loads(js.read_text())
    assert s["status"] == "interrupted" and s["partial"] and not s["diverged"]
    assert s["steps"] == calls[-1]
    assert RrdReader(rrd).recordings()


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["run", "no-such-scenario"], "unknown scenario"),
        (["run", "dual-user-peb", "--set", "controller.Kq=1"], "controller.Kq"),
        (["run", "dual-user-peb", "--duration", "-1"], "duration"),
        (["run", "dual-user-peb", "--summary", "/no/such/dir/s.json"], "does not exist"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]


def test_progress_bar_appears_after_a_few_seconds(monkeypatch: pytest.MonkeyPatch) -> None:
    out = io.StringIO()
    bar = cmd_run.Progress(out, 1e-3, enabled=True, width=10)
    bar(500, 1000)
    assert out.getvalue() == ""  # a short run shows nothing
    monkeypatch.setattr(cmd_run, "_PROGRESS_AFTER", 0.0)
    bar(500, 1000)
    bar(1000, 1000)
    bar.close()
    text = out.getvalue()
    assert text.startswith("\r[#####.....]  50.0%  t = 0.500 / 1.000 s")
    assert "\r[##########] 100.0%" in text and text.endswith("\n")
    quiet = io.StringIO()
    off = cmd_run.Progress(quiet, 1e-3, enabled=False)
    off(1, 2)
    off.close()
    assert quiet.getvalue() == ""


# ---------------------------------------------------------------------- the summary's numbers
def test_peb_desired_positions_are_the_weighted_others() -> None:
    """Paper 001, eq. (47): x_h1d = a x_e + (1 - a) x_h2, x_h2d = (1 - a) x_e + a x_h1,
    x_ed = a x_h1 + (1 - a) x_h2 (a = 0.3 here)."""
    law = build_system(load_scenario("dual-user-peb", ["controller.alpha=0.3"])).law
    d = desired_position_map(law, (1, 1, 1))
    a = 0.3
    np.testing.assert_allclose(d[0], [[1, -(1 - a), -a]], atol=1e-15)
    np.testing.assert_allclose(d[1], [[-a, 1, -(1 - a)]], atol=1e-15)
    np.testing.assert_allclose(d[2], [[-a, -(1 - a), 1]], atol=1e-15)


def test_position_position_desired_positions_follow_the_other_side() -> None:
    """two-handed-3dof-fixed: Kp_4 = Kp_m and Kp_1 = Kp_s, so the masters track the slave and back."""
    law = build_system(load_scenario("two-handed-3dof-fixed")).law
    d = desired_position_map(law, (1, 2, 3))
    eye = np.eye(3)
    np.testing.assert_allclose(d[0], np.hstack([eye[:1], -eye[:1]]), atol=1e-12)
    np.testing.assert_allclose(d[1], np.hstack([eye[1:], -eye[1:]]), atol=1e-12)
    np.testing.assert_allclose(d[2], np.hstack([-eye, eye]), atol=1e-12)


def test_summary_numbers_from_the_arrays() -> None:
    sys_ = build_system(load_scenario("dual-user-peb", ["duration=5"]))
    r = Simulation(sys_).run()
    s = summarize(r, sys_.law)
    x = r.position
    err_e = np.abs(x[:, 2] - 0.5 * (x[:, 0] + x[:, 1]))
    assert s["ports"]["e"]["max_position_error"] == pytest.approx(err_e.max(), rel=1e-12)
    assert s["ports"]["e"]["t_max_position_error"] == pytest.approx(r.time[np.argmax(err_e)])
    assert s["ports"]["h1"]["peak_force"] == pytest.approx(np.abs(r.force[:, 0]).max())
    assert s["ports"]["h2"]["peak_control"] == pytest.approx(np.abs(r.control[:, 1]).max())
    k = int(np.argmin(r.energy[:, 1]))
    assert s["ports"]["h2"]["energy_min"] == r.energy[k, 1] and s["ports"]["h2"]["t_energy_min"] == r.time[k]
    assert s["max_position_error"] == max(s["ports"][p]["max_position_error"] for p in r.port_names)
    assert s["gate"] is None and s["simulated_time"] == pytest.approx(5.0)
    table = format_summary(s)
    assert table.splitlines()[0].startswith("scenario  dual-user-peb: completed, 5000 of 5000 steps")
    assert len(table.splitlines()) == 3 + 3 + 1  # status, header, units; three ports; total
    assert " ".join(table.splitlines()[2].split()) == "J J s N or N m N or N m m or rad"


@pytest.mark.parametrize("k0", [1.0, 0.0])
def test_uncoupled_ports_have_no_tracking_error(k0: float) -> None:
    """Masters not tied to the virtual object (K_m = 0), and a free object (K_0 = 0: no static gain)."""
    free = ["controller.Km=[0,0,0]", f"controller.K0=[{k0},{k0},{k0}]", "duration=0.2"]
    sys_ = build_system(load_scenario("triple-user-ve", free))
    assert desired_position_map(sys_.law, (1, 1, 1)) == {}
    s = summarize(Simulation(sys_).run(), sys_.law)
    assert s["max_position_error"] is None
    assert all("max_position_error" not in p for p in s["ports"].values())
    coupled = build_system(load_scenario("triple-user-ve", ["duration=0.2"]))
    assert sorted(desired_position_map(coupled.law, (1, 1, 1))) == [0, 1, 2]
