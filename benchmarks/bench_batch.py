"""Sample-steps per second of ``teleop batch`` against open-loop ``mujoco.batch`` stepping and against
separate ``teleop run`` loops. Run by hand: ``python benchmarks/bench_batch.py [--duration S] [--sizes ...]``.

For ``dual-user-peb`` and each batch size ``N`` (default 1, 64, 256), the ``N`` default variants of
seed 0 (:func:`teleop.study.draw_overrides`), timed in CPU seconds of this process (best of
``--repeats``; ``--wall`` for wall-clock seconds):

* ``open``: a ``mujoco.batch.Batch`` of the same model with the samples' armature and damping
  (expanded per simulation, as the batch loop does), one ``qfrc_applied`` write and one
  ``step()`` per tick: the physical limit of per-tick stepping;
* ``batch``: :meth:`teleop.sim.batch.BatchSimulation.run` (the batched law, terminations, energies,
  checks), the build excluded;
* ``alone``: :meth:`teleop.sim.Simulation.run` of each sample in turn (the ``teleop run`` loop; at
  most 16 samples, its rate does not depend on ``N``);
* ``command``: the whole ``teleop batch dual-user-peb --samples N --set duration=S`` process
  (interpreter, imports, loading, building, gating and simulating the same ``N`` variants), as a
  subprocess; its CPU time is the child's (user + sys), its wall time the process's.

Targets: ``batch`` at least 60 % of ``open`` at ``N = 256`` and at least 20x ``alone`` (issue 7);
the whole ``command`` at least 70 % of ``open`` at ``N = 256`` (issue 17).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import mujoco.batch
import numpy as np

from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.study import draw_overrides
from teleop.system import build_system

SCENARIO = "dual-user-peb"
ROOT = Path(__file__).resolve().parents[1]


def command(n: int, duration: float, wall: bool) -> float:
    """Seconds of the whole ``teleop batch`` process for ``n`` samples (CPU of the child, or wall)."""
    code = "import sys; from teleop.cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["batch", SCENARIO, "--samples", str(n), "--set", f"duration={duration!r}"]
    ru0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *argv], cwd=ROOT, capture_output=True, text=True)
    ru1, t1 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    if out.returncode not in (0, 1):
        raise SystemExit(f"teleop batch failed: {out.stderr.strip()}")
    if wall:
        return t1 - t0
    return (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)


def open_loop(sims: list[Simulation], steps: int, nthread: int, clock) -> float:
    """Seconds for ``steps`` ticks of a batch of the samples' models, constant forces."""
    models = [s.plan.devices[0].model for s in sims]
    b = mujoco.batch.Batch(models[0], len(models), nthread)
    for f in ("dof_armature", "dof_damping"):
        b.expand(f)[:] = np.stack([getattr(m, f) for m in models])
    b.set_const()
    qf = b.bind("qfrc_applied")
    force = np.full(qf.shape, 0.01)
    t = clock()
    for _ in range(steps):
        qf[:] = force
        b.step()
    return clock() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="simulated seconds per sample (default 2)")
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 256])
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="MuJoCo batch threads (default 1)")
    ap.add_argument("--wall", action="store_true", help="wall-clock instead of CPU seconds")
    args = ap.parse_args()
    clock = time.perf_counter if args.wall else time.process_time
    base = load_scenario(SCENARIO)
    print(
        f"{SCENARIO}, {args.duration:g} s per sample, {'wall' if args.wall else 'CPU'} time, "
        f"best of {args.repeats}"
    )
    print(
        f"{'N':>5} {'open':>12} {'batch':>12} {'alone':>12} {'command':>12} {'batch/open':>11}"
        f" {'batch/alone':>12} {'command/open':>13}  (sample-steps/s)"
    )
    for n in args.sizes:
        sets = [[f"duration={args.duration!r}", *o] for o in draw_overrides(base, [], n, seed=0)]
        systems = [build_system(load_scenario(SCENARIO, o)) for o in sets]
        steps = systems[0].scenario.n_steps
        best = {"open": np.inf, "batch": np.inf, "alone": np.inf, "command": np.inf}
        k = min(n, 16)
        for _ in range(args.repeats):
            sims = [Simulation(s) for s in systems]
            best["open"] = min(best["open"], open_loop(sims, steps, args.threads, clock))
            bs = BatchSimulation(systems, args.threads)
            t = clock()
            bs.run()
            best["batch"] = min(best["batch"], clock() - t)
            t = clock()
            for s in sims[:k]:
                s.run()
            best["alone"] = min(best["alone"], (clock() - t) * n / k)
            best["command"] = min(best["command"], command(n, args.duration, args.wall))
        rate = {key: n * steps / v for key, v in best.items()}
        print(
            f"{n:>5} {rate['open']:>12.4g} {rate['batch']:>12.4g} {rate['alone']:>12.4g} "
            f"{rate['command']:>12.4g} {rate['batch'] / rate['open']:>11.2f} "
            f"{rate['batch'] / rate['alone']:>12.2f} {rate['command'] / rate['open']:>13.2f}"
        )


if __name__ == "__main__":
    main()
