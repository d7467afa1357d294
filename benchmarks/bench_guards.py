"""The closed loop with each run-time guard against the loop without one: single run and batch.
Run by hand: ``python benchmarks/bench_guards.py [--duration S] [--samples N] [--repeats R]``.

For each scenario (``dual-user-peb`` stable: the guard watches and never acts; ``dual-user-peb-b``
non-passive: the guard acts in about 80 % of steps; ``two-handed-3dof-b`` unstable: active in about
80 %) and each guard (``none``, ``tdpa``, ``tank``, ``tank-port``: per-port tanks), the CPU seconds
of this process (best of ``--repeats``) of

* ``single``: :meth:`teleop.sim.Simulation.run` over ``--duration`` seconds (the build excluded;
  a fresh simulation each time: a second ``run`` of one would start its devices where the first
  ended), reported as steps per second and as a multiple of real time; ``array``: the same with
  the guard's array path (``Guard.fast = False``, the batch's arithmetic, which the single run's
  scalar path equals bit for bit);
* ``batch``: :meth:`teleop.sim.batch.BatchSimulation.run` of ``--samples`` copies of the design
  with the operator's input amplitude spread over 0.5 .. 1.5 (sample-steps per second).

Then the delayed PEB beyond its critical delay (``T = 0.08 s > T* = 0.05 s``) with ``none``, the
per-channel TDPA (``tdpa``), the network TDPA (``tdpa-net``), the per-port tanks and the wave
channels (``wave``): single run only (the batch refuses delayed laws).

A step in which the guard acts costs a second device step (the re-step of the correction) and the
guard's arithmetic; a step in which it only watches costs the observation.
"""

from __future__ import annotations

import argparse
import resource

import numpy as np

from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.system import build_system

SCENARIOS = ("dual-user-peb", "dual-user-peb-b", "two-handed-3dof-b")
GUARDS = {
    "none": {"type": "none"},
    "tdpa": {"type": "tdpa"},
    "tank": {"type": "tank"},
    "tank-port": {"type": "tank", "tanks": "port"},
}
DELAYED = [
    "controller.Kp=[100.0,100.0,100.0]",
    "controller.Kv=[1.0,1.0,1.0]",
    "controller.Bd=[1.0,1.0,1.0]",
    "controller.delay=0.08",
]
DELAYED_GUARDS = {
    "none": {"type": "none"},
    "tdpa": {"type": "tdpa"},
    "tdpa-net": {"type": "tdpa", "form": "network"},
    "tank-port": {"type": "tank", "tanks": "port"},
    "wave": {"type": "wave"},
}


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _best(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t = _cpu()
        fn()
        best = min(best, _cpu() - t)
    return best


def _single(system, repeats: int, fast: bool = True) -> float:
    """Best CPU seconds of a fresh :class:`Simulation`'s run (the build excluded)."""
    best = float("inf")
    for _ in range(repeats):
        sim = Simulation(system)
        if sim.guard is not None:
            sim.guard.fast = sim.guard.fast and fast
        t = _cpu()
        sim.run()
        best = min(best, _cpu() - t)
    return best


def _amplitude(name: str, a: float) -> tuple[str, object]:
    """The override that scales the operator's sine on the first port."""
    if name.startswith("dual"):
        return ("ports.h1.input.amplitude", float(a))
    return ("ports.m1.input.amplitude", [float(a)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--samples", type=int, default=256, help="batch size")
    ap.add_argument("--repeats", type=int, default=2, help="best of R runs")
    args = ap.parse_args()
    n = int(round(args.duration / 1e-3))
    print(
        f"{args.duration:g} s per run ({n} steps), batch of {args.samples}; "
        f"CPU seconds, best of {args.repeats}"
    )
    print(
        f"{'scenario':<20}{'guard':<10}{'active':>8}{'single steps/s':>16}{'x real time':>12}"
        f"{'array steps/s':>15}{'batch sample-steps/s':>22}{'batch vs none':>14}"
    )
    cache: dict = {}  # each device linearized once
    for name in SCENARIOS:
        base_batch = None
        for g, table in GUARDS.items():
            ov = [("duration", args.duration), ("guard", table)]
            system = build_system(load_scenario(name, ov), cache)
            res = Simulation(system).run()
            active = 0.0 if res.guard is None else float(res.guard.active.mean())
            single = _single(system, args.repeats)
            array = _single(system, args.repeats, fast=False)
            amps = np.linspace(0.5, 1.5, args.samples)
            systems = [build_system(load_scenario(name, [*ov, _amplitude(name, a)]), cache) for a in amps]
            batch = BatchSimulation(systems)
            tb = _best(batch.run, 1)
            rate = args.samples * n / tb
            base_batch = rate if g == "none" else base_batch
            print(
                f"{name:<20}{g:<10}{100 * active:>7.1f}%{n / single:>16.0f}{args.duration / single:>12.1f}"
                f"{n / array:>15.0f}{rate:>22.0f}{rate / base_batch:>14.2f}"
            )
    for g, table in DELAYED_GUARDS.items():
        ov = [*DELAYED, ("duration", args.duration), ("guard", table)]
        system = build_system(load_scenario("dual-user-peb", ov), cache)
        res = Simulation(system).run()
        active = 1.0 if g == "wave" else 0.0 if res.guard is None else float(res.guard.active.mean())
        single = _single(system, args.repeats)
        array = _single(system, args.repeats, fast=False)
        print(
            f"{'delayed-peb':<20}{g:<10}{100 * active:>7.1f}%{n / single:>16.0f}"
            f"{args.duration / single:>12.1f}{n / array:>15.0f}{'(not batched)':>22}"
        )


if __name__ == "__main__":
    main()
