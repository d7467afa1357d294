"""Long runs stream with bounded memory (issue 15): the sliding history window, the kept samples and the
summary's extremes reduced over every step, checked against the same run held whole."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from teleop.errors import UserError
from teleop.scenario import load_scenario
from teleop.sim import Simulation, compile_plan
from teleop.sim.stream import KEEP_BYTES, layout
from teleop.summary import summarize
from teleop.system import build_system

ROOT = Path(__file__).resolve().parents[1]
ARRAYS = ("time", "position", "velocity", "force", "control", "energy", "total_energy")


def plan_of(*sets: str, scenario: str = "dual-user-peb"):
    return compile_plan(build_system(load_scenario(scenario, list(sets))))


@pytest.fixture(scope="module")
def delayed():
    # delay lines of 40 steps cross every slide of the window; 3.5 s = 3.5 check chunks
    return plan_of("controller.delay=0.04", "duration=3.5")


@pytest.mark.parametrize(
    ("scenario", "sets"),
    [
        ("dual-user-peb", ("duration=3.5",)),
        ("dual-user-peb", ("controller.delay=0.04", "duration=3.5")),
        (
            "dual-user-peb",
            ("controller.delay=0.04", "duration=3.5", "bounds.max_abs_energy=0.02"),
        ),  # diverges
        ("two-handed-3dof-fixed", ("duration=2.5",)),  # two devices
    ],
)
def test_streamed_with_every_sample_is_the_run_held_whole(scenario: str, sets: tuple[str, ...]) -> None:
    plan = plan_of(*sets, scenario=scenario)
    whole = Simulation(plan).run()
    streamed_sim = Simulation(plan, stream=True, keep_bytes=1e12)
    assert streamed_sim.layout.stream and streamed_sim.layout.stride == 1
    assert streamed_sim.history.shape[0] == max((d.lag for d in plan.delays), default=0) + 1001
    streamed = streamed_sim.run()
    assert (streamed.status, streamed.message, streamed.steps) == (whole.status, whole.message, whole.steps)
    for name in ARRAYS:
        np.testing.assert_array_equal(getattr(streamed, name), getattr(whole, name), err_msg=name)
    for a, b in zip(streamed.qpos, whole.qpos, strict=True):
        np.testing.assert_array_equal(a, b)
    law = plan.system.law
    assert summarize(streamed, law) | {"wall_time": 0, "realtime_factor": 0} == summarize(whole, law) | {
        "wall_time": 0,
        "realtime_factor": 0,
    }


def test_a_strided_run_keeps_every_kth_sample_and_the_extremes_of_every_step(delayed) -> None:
    whole = Simulation(delayed).run()
    per_sample = 8 * (1 + 4 * delayed.n + 3 + 1 + 1)  # time, x, v, f, u, 3 energies, total, qpos
    sim = Simulation(delayed, stream=True, keep_bytes=per_sample * 700)
    s = sim.layout.stride
    assert s == int(np.ceil((delayed.n_steps + 1) / 700)) and s > 1
    run = sim.run()
    k = np.arange(0, whole.steps + 1, s)
    bounds = np.append(k, whole.steps) if k[-1] != whole.steps else k
    np.testing.assert_array_equal(run.time, whole.time[bounds])
    np.testing.assert_array_equal(run.position, whole.position[bounds])
    np.testing.assert_array_equal(run.energy, whole.energy[bounds])
    np.testing.assert_array_equal(run.force, whole.force[bounds[:-1]])
    np.testing.assert_array_equal(run.control, whole.control[bounds[:-1]])
    assert run.steps == whole.steps and run.stride == s
    law = delayed.system.law
    a, b = summarize(run, law), summarize(whole, law)
    assert a["ports"] == b["ports"] and a["energy"] == b["energy"]
    assert a["max_position_error"] == b["max_position_error"]
    assert np.abs(run.force[:, 0]).max() <= a["ports"]["h1"]["peak_force"]  # kept samples: a subset


def test_a_million_second_run_is_bounded_and_interruptible() -> None:
    plan = plan_of("duration=1e6")
    lay = layout(plan)
    assert lay.stream and lay.memory < KEEP_BYTES + 16 * 2**20
    assert lay.kept * lay.stride >= plan.n_steps + 1
    calls = []

    def progress(done: int, total: int) -> None:
        calls.append(done)
        if len(calls) == 3:
            raise KeyboardInterrupt

    tracemalloc.start()
    try:
        run = Simulation(plan).run(progress=progress)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < KEEP_BYTES + 64 * 2**20  # the whole run would need 1e9 rows (~200 GiB)
    assert calls == [1000, 2000, 3000] and run.status == "interrupted" and run.steps == 3000
    assert run.time[-1] == pytest.approx(3.0) and run.time[0] == 0.0


def test_a_scripted_operator_is_not_streamed() -> None:
    plan = plan_of("duration=1e6")

    class Hold:
        def reset(self) -> None: ...

        def step(self, t, x, v, out) -> None: ...

    with pytest.raises(UserError, match="scripted operator"):
        Simulation(plan).run(operator=Hold())


def test_the_command_line_streams_a_long_run_and_stops_on_sigint(tmp_path: Path) -> None:
    out = tmp_path / "long.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    main = "import sys; from teleop.cli import main; sys.exit(main(sys.argv[1:]))"
    cmd = [sys.executable, "-c", main, "run", "dual-user-peb", "--duration", "1e6", "--progress"]
    proc = subprocess.Popen([*cmd, "--summary", str(out)], env=env, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    # the interrupt once the loop runs (its bar, drawn after 2 s of the run's wall time), not after a
    # fixed sleep that a loaded machine can spend in start-up and the gate (no summary is written then)
    deadline, seen = time.monotonic() + 120, ""
    while "real time" not in seen and time.monotonic() < deadline:
        seen += proc.stderr.read(1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, seen + err
    s = json.loads(out.read_text())
    assert s["status"] == "interrupted" and s["partial"] and 0 < s["steps"] < s["n_steps"] == 10**9


def test_the_streamed_estimate_is_what_the_memory_limit_sees(capsys) -> None:
    from teleop.cli import main
    from teleop.limits import set_limits

    # `teleop run dual-user-peb --duration 1e6` is no longer refused (it streams); below its bounded
    # estimate (about 256 MiB) it is, naming the streaming
    try:
        argv = ["--max-memory", "0.1", "run", "dual-user-peb", "--duration", "1e6", "--no-progress"]
        assert main(argv) == 2
    finally:
        set_limits()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("teleop: error: duration = 1e+06 s: 1000000000 steps")
    assert "streamed, one sample in" in err[0] and "raise it with teleop --max-memory" in err[0]


def test_a_guarded_run_is_held_whole_and_counted() -> None:
    # the guard keeps per-step series for the whole run (its log): such a run never streams, and
    # its estimate counts them (a million seconds is then refused by the memory limit, as before)
    plain, guarded = plan_of("duration=1e6"), plan_of("duration=1e6", 'guard={type = "tdpa"}')
    assert layout(plain).stream and not layout(guarded).stream
    assert layout(guarded).memory > 8.0 * (guarded.n_steps + 1) * (guarded.columns.width + 3 * 3 + 3 + 2)
    with pytest.raises(UserError, match="held in memory"):
        Simulation(guarded)
