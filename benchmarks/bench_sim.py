"""Steps per second of the closed loop (``teleop run``) against a bare ``mj_step`` loop, with and without
the rerun recording. Run by hand: ``python benchmarks/bench_sim.py [--repeats N] [--duration S]``.

For each scenario, in one process and interleaved (best of ``--repeats``), timed in CPU seconds of this
process (``time.process_time``, all threads: rerun encodes and writes on its own threads), which is
steadier than wall time on a shared machine; ``--wall`` times wall-clock seconds instead:

* ``bare``: ``mj_step`` on every device's simulated model (the same models, timestep and
  armature as the run), no forces, in a plain Python loop;
* ``loop``: :meth:`teleop.sim.Simulation.run` (the per-step path plus the divergence checks);
* ``loop+rrd``: the same run followed by :func:`teleop.record.write_recording` to a temporary file.

Targets (issue 5): ``loop`` at least half the speed of ``bare``; recording adds less than 30 %.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import mujoco

from teleop.record import write_recording
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import build_system

SCENARIOS = ("dual-user-peb", "two-handed-3dof-fixed")


CLOCK = time.process_time


def bare(models: list[mujoco.MjModel], steps: int) -> float:
    """Seconds for ``steps`` steps of every model, no control."""
    datas = [mujoco.MjData(m) for m in models]
    pairs = list(zip(models, datas, strict=True))
    step = mujoco.mj_step
    t0 = CLOCK()
    for _ in range(steps):
        for m, d in pairs:
            step(m, d)
    return CLOCK() - t0


def measure(name: str, duration: float, repeats: int, out: Path) -> dict[str, float]:
    system = build_system(load_scenario(name, [f"duration={duration}"]))
    steps = system.scenario.n_steps
    models = list(Simulation(system).run().models)
    best = {"bare": float("inf"), "loop": float("inf"), "loop+rrd": float("inf")}
    for _ in range(repeats):
        best["bare"] = min(best["bare"], bare(models, steps))
        sim = Simulation(system)
        t0 = CLOCK()
        sim.run()
        best["loop"] = min(best["loop"], CLOCK() - t0)
        sim = Simulation(system)
        t0 = CLOCK()
        write_recording(out, sim.run())
        best["loop+rrd"] = min(best["loop+rrd"], CLOCK() - t0)
    return {k: steps / v for k, v in best.items()} | {"steps": steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--wall", action="store_true", help="time wall-clock seconds instead of CPU seconds")
    args = ap.parse_args()
    global CLOCK
    if args.wall:
        CLOCK = time.perf_counter
    print(f"{'scenario':<24}{'bare':>12}{'loop':>12}{'loop+rrd':>12}{'loop/bare':>11}{'rrd cost':>10}")
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENARIOS:
            r = measure(name, args.duration, args.repeats, Path(tmp) / "bench.rrd")
            print(
                f"{name:<24}{r['bare']:>12,.0f}{r['loop']:>12,.0f}{r['loop+rrd']:>12,.0f}"
                f"{r['loop'] / r['bare']:>11.2f}{r['loop'] / r['loop+rrd'] - 1:>10.0%}"
            )
    clock = "wall-clock" if args.wall else "CPU"
    print(f"steps per {clock} second, best of {args.repeats}; rrd cost = extra time of writing the recording")


if __name__ == "__main__":
    main()
