"""Start-up of the commands users wait on, as whole processes, against the libraries they cannot avoid.
Run by hand: ``python benchmarks/bench_startup.py [--repeats N]``.

Each command runs in a fresh interpreter (``python -c "from teleop.cli import main; ..."``, what the
``teleop`` entry point runs), interleaved ``--repeats`` times with its peers; the wall-clock seconds
of the process and its CPU seconds (user + sys, ``getrusage`` of the child) are printed as medians:

* ``python``: the bare interpreter (``python -c pass``);
* ``floor``: ``import numpy, scipy.linalg, mujoco``, the libraries ``check`` and ``run`` need;
* ``list``, ``check dual-user-peb``, ``run dual-user-peb``: the commands, output discarded.

Targets (issue 17): ``list`` < 0.3 s, ``check dual-user-peb`` < 0.8 s, ``run dual-user-peb`` < 1.0 s
(wall, on a quiet machine; on a shared one the CPU column is the one to read). Python is told not
to write bytecode only if the environment says so (``PYTHONDONTWRITEBYTECODE``): then every run
also compiles the project's modules, which an installed copy does not.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAIN = "import sys; from teleop.cli import main; sys.exit(main(sys.argv[1:]))"
CASES: dict[str, list[str]] = {
    "python": ["-c", "pass"],
    "floor": ["-c", "import numpy, scipy.linalg, mujoco"],
    "list": ["-c", MAIN, "list"],
    "check dual-user-peb": ["-c", MAIN, "check", "dual-user-peb"],
    "run dual-user-peb": ["-c", MAIN, "run", "dual-user-peb"],
}
TARGETS = {"list": 0.3, "check dual-user-peb": 0.8, "run dual-user-peb": 1.0}


def once(args: list[str]) -> tuple[float, float]:
    """Wall and CPU (user + sys) seconds of one fresh interpreter running ``args``."""
    ru0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    out = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True)
    ru1, t1 = resource.getrusage(resource.RUSAGE_CHILDREN), time.perf_counter()
    if out.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(args)} failed: {out.stderr.strip()}")
    return t1 - t0, (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    rows: dict[str, list[tuple[float, float]]] = {k: [] for k in CASES}
    for _ in range(args.repeats):
        for name, argv in CASES.items():
            rows[name].append(once(argv))
    nobc = os.environ.get("PYTHONDONTWRITEBYTECODE")
    print(f"medians of {args.repeats}, interleaved; PYTHONDONTWRITEBYTECODE={nobc or '(unset)'}")
    print(f"{'':<22}{'wall s':>8}{'CPU s':>8}{'CPU - floor':>13}{'target':>8}")
    floor = statistics.median(c for _, c in rows["floor"])
    for name, v in rows.items():
        w, c = statistics.median(x for x, _ in v), statistics.median(x for _, x in v)
        target = f"< {TARGETS[name]:g}" if name in TARGETS else ""
        print(f"{name:<22}{w:>8.3f}{c:>8.3f}{c - floor:>13.3f}{target:>8}")


if __name__ == "__main__":
    main()
