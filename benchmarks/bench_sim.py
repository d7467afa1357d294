"""Speed of the closed loop (``teleop run``) against a bare ``mj_step`` loop on every bundled scenario,
with and without the rerun recording. Run by hand:
``python benchmarks/bench_sim.py [--repeats N] [--duration S] [SCENARIO ...]``.

For each scenario, in one process and interleaved ``--repeats`` times, both wall-clock seconds and
CPU seconds of this process (``time.process_time``, all threads: idle OpenBLAS workers spinning,
rerun encoding on its own threads) are timed; medians are printed, per step the loop ran (a diverging
run is stepped to the end of the check interval where it diverged, and the bare loop runs as many):

* ``bare``: ``mj_step`` on every device's simulated model (the same models, timestep and
  armature as the run), no forces, in a plain Python loop;
* ``loop``: :meth:`teleop.sim.Simulation.run` (the per-step path plus the divergence checks);
* ``loop+rrd``: the same run followed by :func:`teleop.record.write_recording` to a temporary file.

A scenario with a ``[task]`` (peg-in-hole) has a second row, ``NAME +task``: the run as ``teleop run``
makes it, :func:`teleop.peg.run_task` (the scripted operator and the contact's stick-slip switch every
step; built outside the timing as the plain run), against the same bare loop.

OpenBLAS runs one thread unless ``OPENBLAS_NUM_THREADS`` says otherwise, as in ``teleop`` itself
(:func:`teleop.cli.main`). Targets: ``loop`` at least 0.6x the speed of ``bare`` in wall and CPU
time on every scenario; recording adds less than 30 %.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as teleop.cli.main, before numpy is imported

import argparse  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402

from teleop.catalog import list_scenarios  # noqa: E402
from teleop.outputs import check_output  # noqa: E402
from teleop.peg import PegTask  # noqa: E402
from teleop.record import write_recording  # noqa: E402
from teleop.scenario import load_scenario, scenario_digest  # noqa: E402
from teleop.sim import Simulation  # noqa: E402
from teleop.sim.checks import CHECK_EVERY  # noqa: E402
from teleop.system import build_system  # noqa: E402


def _clocks() -> tuple[float, float]:
    return time.perf_counter(), time.process_time()


def _since(t: tuple[float, float]) -> tuple[float, float]:
    w, c = _clocks()
    return w - t[0], c - t[1]


def bare(models: list[mujoco.MjModel], steps: int) -> tuple[float, float]:
    """Wall and CPU seconds for ``steps`` steps of every model, no control."""
    datas = [mujoco.MjData(m) for m in models]
    pairs = list(zip(models, datas, strict=True))
    step = mujoco.mj_step
    t0 = _clocks()
    for _ in range(steps):
        for m, d in pairs:
            step(m, d)
    return _since(t0)


def measure(
    name: str, duration: float, repeats: int, out: Path, task: bool = False
) -> dict[str, tuple[float, float]]:
    """Median (wall, CPU) seconds per step of ``bare``, ``loop`` and ``loop+rrd`` (``task``: the loop
    with the scenario's scripted task, as ``teleop run`` runs it)."""
    system = build_system(load_scenario(name, [f"duration={duration}"]))

    def prepared():  # noqa: ANN202 -- built outside the timing, as the bare loop's data
        sim = Simulation(system, stream=False if task else None)
        if not task:
            return sim.run
        op = PegTask.attach(system, sim).operator  # what teleop.peg.run_task does
        return lambda: sim.run(operator=op)

    first = prepared()()
    # a diverging run stops where it diverged, but the loop has stepped to the end of the check
    # interval holding that step (CHECK_EVERY): the bare loop runs the steps the loop ran
    steps = first.steps
    if first.status == "diverged":
        steps = min(((steps - 1) // CHECK_EVERY + 1) * CHECK_EVERY, first.n_steps)
    models = list(first.models)
    rows: dict[str, list[tuple[float, float]]] = {"bare": [], "loop": [], "loop+rrd": []}
    for _ in range(repeats):
        rows["bare"].append(bare(models, steps))
        run = prepared()
        t0 = _clocks()
        run()
        rows["loop"].append(_since(t0))
        run = prepared()
        t0 = _clocks()
        write_recording(check_output(out, "--record"), run(), scenario_digest(system.scenario))
        rows["loop+rrd"].append(_since(t0))
    return {
        k: (statistics.median(w for w, _ in v) / steps, statistics.median(c for _, c in v) / steps)
        for k, v in rows.items()
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", help="bundled scenario names (default: all)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    args = ap.parse_args()
    names = args.scenarios or [n for n, _ in list_scenarios()]
    blas = os.environ["OPENBLAS_NUM_THREADS"]
    print(f"OPENBLAS_NUM_THREADS={blas}; microseconds per step, median of {args.repeats}")
    head = f"{'scenario':<24}{'bare':>14}{'loop':>14}{'loop+rrd':>14}"
    print(f"{head}{'loop/bare wall':>16}{'CPU':>6}{'rrd cost':>10}")
    worst = [float("inf"), float("inf")]
    with tempfile.TemporaryDirectory() as tmp:
        cases = [(n, False) for n in names]
        cases += [(n, True) for n in names if load_scenario(n).task]
        for name, task in cases:
            r = measure(name, args.duration, args.repeats, Path(tmp) / "bench.rrd", task)
            name = f"{name} +task" if task else name
            ratio = [r["bare"][i] / r["loop"][i] for i in (0, 1)]
            worst = [min(a, b) for a, b in zip(worst, ratio, strict=True)]
            cell = {k: f"{1e6 * w:6.2f}/{1e6 * c:<6.2f}" for k, (w, c) in r.items()}
            print(
                f"{name:<24}{cell['bare']:>14}{cell['loop']:>14}{cell['loop+rrd']:>14}"
                f"{ratio[0]:>16.2f}{ratio[1]:>6.2f}{r['loop+rrd'][1] / r['loop'][1] - 1:>10.0%}"
            )
    print("columns: wall/CPU us per step; loop/bare = speed of the loop relative to bare mj_step")
    print(f"worst loop/bare: {worst[0]:.2f} wall, {worst[1]:.2f} CPU (target >= 0.6 both)")


if __name__ == "__main__":
    main()
