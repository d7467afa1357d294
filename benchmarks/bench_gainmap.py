"""Benchmark: the README's gain map as ``teleop sweep`` computes it, against its peers.

``teleop sweep dual-user-peb --grid controller.Kp.1=0.5:100:N --grid controller.Kv.1=0.5:40:N``
varies master 2's position and velocity gains of paper 001's dual-user PEB system.

``--basis continuous``: every cell gets the exact absolute-stability verdict and damping margin of the
continuous teleoperator (the batched map of :func:`teleop.design.maps.stability_map`). Timed,
interleaved, ``--rounds`` times:

1. **command**: the whole process (interpreter start, imports, scenario, linearization, map),
   run as a subprocess exactly as a user types it; wall time and CPU time (user + sys of the child);
2. **passivity**: the frequency-sampled passivity margin ``min_w lambda_min He Z(jw)`` of every cell
   in process, on the command's own cells (:func:`teleop.design.sweep.sweep_stack`, the swept gains
   substituted into one realization) and the union grid of their characteristic frequencies;
3. **ispassive**: the peer, a plain loop of ``control.ispassive`` (an LMI per cell, cvxopt) over
   *every* cell of the same grid, on the admittance ``V = Y F`` of the same system (paper 001
   eq. (50) with the model's masses 0.7, 0.9, 0.5 kg).

``--basis sampled`` (the command's default basis, what the gate decides on; the README's map, with
``--set 'controller.Bd=[1,1,1]'`` unless other ``--set`` are given): every cell gets the gate's
sampled verdict and margin (:func:`teleop.design.sampled_map.sampled_map`). Timed, interleaved:

1. **command**: the whole process, as above (``teleop sweep ... --basis sampled``);
2. **in-process**: :func:`teleop.design.sweep.sweep` with ``basis="sampled"``, the very function the
   command calls (scenario loading, linearization, the batched map), in this process;
3. **per-cell** (``--per-cell``): the gate's own route cell by cell over *every* cell
   (:func:`teleop.design.sampled_map.per_cell_map`: each cell's scenario built, its plans compiled,
   :func:`teleop.sim.sampled.nport_exact` and the own loop), the route the map replaced; the
   agreement of the two maps' verdicts is printed.

Printed: medians of each, and the ratios (both with wall and CPU time).

Run by hand: ``python benchmarks/bench_gainmap.py [--size 50] [--rounds 3] [--no-peer]
[--basis continuous|sampled] [--per-cell] [--set KEY=VALUE ...] [--baseline CHECKOUT]``.
``--baseline`` times the same command with another checkout's code in the same rounds
(before/after ratio). The machine is shared: compare the CPU-time ratios of one run.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the command runs (teleop.cli.main), before numpy

import argparse  # noqa: E402
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import control
import numpy as np

from analysis.criteria.passivity import hermitian_min_eig
from teleop.design.maps import CELLS_PER_BLOCK, union_grid
from teleop.design.sweep import Axis, sweep_stack
from teleop.scenario import load_scenario
from teleop.system import build_system

ROOT = Path(__file__).resolve().parents[1]
MASSES = np.array([0.7, 0.9, 0.5])
ALPHA = 0.5


def command(size: int, basis: str = "continuous", sets: Sequence[str] = ()) -> list[str]:
    """The README's command line (argv after ``teleop``), with ``--set`` for each of ``sets``."""
    return [
        "sweep",
        "dual-user-peb",
        *[a for x in sets for a in ("--set", x)],
        "--grid",
        f"controller.Kp.1=0.5:100:{size}",
        "--grid",
        f"controller.Kv.1=0.5:40:{size}",
        "--basis",
        basis,
        "--no-progress",
    ]


def axes(size: int) -> tuple[Axis, Axis]:
    return Axis("controller.Kp.1", np.linspace(0.5, 100.0, size)), Axis(
        "controller.Kv.1", np.linspace(0.5, 40.0, size)
    )


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def run_command(
    size: int, basis: str = "continuous", sets: Sequence[str] = (), root: Path = ROOT
) -> tuple[float, float, str]:
    """Wall and CPU seconds of the whole ``teleop sweep`` process, and its first output line;
    ``root``: the checkout whose code runs (another one times a baseline in the same run)."""
    code = "import sys; from teleop.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "PYTHONPATH": str(root)}
    c0, t0 = _children_cpu(), time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code, *command(size, basis, sets)],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
    )
    wall, cpu = time.perf_counter() - t0, _children_cpu() - c0
    if out.returncode != 0:
        raise SystemExit(f"teleop sweep failed: {out.stderr.strip()}")
    return wall, cpu, out.stdout.splitlines()[0]


def passivity_margins(size: int) -> np.ndarray:
    """``min_w lambda_min He Z(jw)`` of every cell, from the command's own cells and grid."""
    scn = load_scenario("dual-user-peb")
    system = build_system(scn)
    stack = sweep_stack(scn, axes(size), system.port_sizes)
    z_dev = system.device_impedance
    grid = union_grid(np.concatenate([z_dev.characteristic_frequencies(), *stack.chars]))
    zd = z_dev(1j * grid)[None]
    out = np.empty(stack.size)
    for i in range(0, stack.size, CELLS_PER_BLOCK):  # a block of cells at a time, as the map
        cells = slice(i, i + CELLS_PER_BLOCK)
        s = np.broadcast_to(1j * grid, (stack.a[cells].shape[0], grid.size))
        out[cells] = hermitian_min_eig(stack.take(cells).closed_loop(zd, s)).min(axis=-1)
    return out


def _weights(a: float) -> np.ndarray:
    return np.array([[1.0, -(1 - a), -a], [-a, 1.0, -(1 - a)], [-a, -(1 - a), 1.0]])


def ispassive_cell(kp2: float, kv2: float) -> bool:
    """Passivity of the admittance V = Y F (proper) of the same system, by python-control's LMI."""
    w = _weights(ALPHA)
    kp = np.array([5.0, kp2, 5.0])[:, None] * w
    kv = np.array([10.0, kv2, 10.0])[:, None] * w
    minv = np.diag(1 / MASSES)
    a = np.block([[np.zeros((3, 3)), np.eye(3)], [-minv @ kp, -minv @ kv]])
    b = np.vstack([np.zeros((3, 3)), minv])
    c = np.hstack([np.zeros((3, 3)), np.eye(3)])
    return bool(control.ispassive(control.ss(a, b, c, np.zeros((3, 3)))))


def sampled_in_process(size: int, sets: Sequence[str]) -> np.ndarray:
    """The command's own function, in this process: the sampled map's verdicts."""
    from teleop.design.sweep import sweep

    return sweep("dual-user-peb", list(sets), axes(size), basis="sampled").map.verdict


def sampled_per_cell(size: int, sets: Sequence[str]) -> np.ndarray:
    """The gate's own route cell by cell over every cell: the per-cell map's verdicts."""
    from teleop.design.sampled_map import per_cell_map
    from teleop.pipeline import load

    ax = axes(size)
    scn = load("dual-user-peb", list(sets))
    return per_cell_map(scn, [a.key for a in ax], [a.values for a in ax]).verdict


def ispassive_loop(size: int) -> list[bool]:
    kp, kv = (a.values for a in axes(size))
    return [ispassive_cell(x, y) for x in kp for y in kv]


def _timed(fn, *args):  # noqa: ANN001, ANN202
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - t0, time.process_time() - c0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=50, help="cells per axis (default 50)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved repetitions (default 3)")
    ap.add_argument("--no-peer", action="store_true", help="skip the control.ispassive loop")
    ap.add_argument(
        "--basis", choices=("continuous", "sampled"), default="continuous", help="the command's basis"
    )
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an override for the command (the README's sampled map: --set 'controller.Bd=[1,1,1]')",
    )
    ap.add_argument(
        "--baseline",
        type=Path,
        default=None,
        metavar="CHECKOUT",
        help="also time the same command with another checkout's code (e.g. main), interleaved",
    )
    ap.add_argument(
        "--per-cell",
        action="store_true",
        help="with --basis sampled: also time the gate's per-cell route over every cell",
    )
    args = ap.parse_args()
    sampled = args.basis == "sampled"
    if sampled and not args.set:
        args.set = ["controller.Bd=[1,1,1]"]  # the README's sampled map
    names = ["command", "in-process", "per-cell"] if sampled else ["command", "passivity", "ispassive"]
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in names}
    if args.baseline is not None:
        rows = {"baseline": [], **rows}
    passive = verdicts = fast = slow = None
    for r in range(args.rounds):
        if args.baseline is not None:
            wall, cpu, base_line = run_command(args.size, args.basis, args.set, args.baseline.resolve())
            rows["baseline"].append((wall, cpu))
        wall, cpu, line = run_command(args.size, args.basis, args.set)
        rows["command"].append((wall, cpu))
        if sampled:
            wall, cpu, fast = _timed(sampled_in_process, args.size, args.set)
            rows["in-process"].append((wall, cpu))
            if args.per_cell:
                wall, cpu, slow = _timed(sampled_per_cell, args.size, args.set)
                rows["per-cell"].append((wall, cpu))
        else:
            wall, cpu, pas = _timed(passivity_margins, args.size)
            rows["passivity"].append((wall, cpu))
            passive = pas >= -1e-9 * 100.0  # N s/m: the gains are O(1..100)
            if not args.no_peer:
                wall, cpu, verdicts = _timed(ispassive_loop, args.size)
                rows["ispassive"].append((wall, cpu))
        print(
            f"round {r + 1}: "
            + ", ".join(f"{k} {v[-1][0]:.2f} s ({v[-1][1]:.2f} s CPU)" for k, v in rows.items() if v)
        )
    print(f"{line}")
    med = {
        k: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for k, v in rows.items()
        if v
    }
    for k, (w, c) in med.items():
        print(f"  {k:<10} median {w:7.2f} s wall, {c:7.2f} s CPU over {len(rows[k])} rounds")
    if args.baseline is not None:
        print(f"  baseline: {base_line}")
        print(
            f"  baseline / command: {med['baseline'][0] / med['command'][0]:7.1f}x wall, "
            f"{med['baseline'][1] / med['command'][1]:7.1f}x CPU"
        )
    if "per-cell" in med:
        for k in ("command", "in-process"):
            print(
                f"  per-cell / {k}: {med['per-cell'][0] / med[k][0]:7.1f}x wall, "
                f"{med['per-cell'][1] / med[k][1]:7.1f}x CPU"
            )
        agree = int(np.sum(fast == slow))
        print(f"  sampled verdicts agree on {agree} / {fast.size} cells")
    if "ispassive" in med:
        for k in ("command", "passivity"):
            print(
                f"  ispassive / {k}: {med['ispassive'][0] / med[k][0]:7.1f}x wall, "
                f"{med['ispassive'][1] / med[k][1]:7.1f}x CPU"
            )
        agree = int(np.sum(np.asarray(verdicts) == passive))
        print(f"  passivity verdicts agree on {agree} / {passive.size} cells ({int(passive.sum())} passive)")


if __name__ == "__main__":
    main()
