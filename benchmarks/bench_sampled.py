"""Cost of the sampled exact test against the continuous one, per bundled scenario (run by hand).

``python benchmarks/bench_sampled.py`` prints, per scenario, the median of ``REPEAT`` runs (after
``WARMUP`` untimed runs; the two exact tests called in turn) of:

* ``continuous``: :func:`analysis.exact.absolute_stability` of the continuous teleoperator n-port;
* ``sampled exact``: the same test on the Cayley image of the sampled n-port, as
  :func:`analysis.sampled.sampled_exact` runs it (``frequency_unit = 2 / dt``: witnesses judged in SI
  units), from a ``Y_d`` already derived and its image formed;
* ``derive``: deriving ``Y_d`` from the plan (compile with force-source ports, ``mjd_transitionFD``,
  minimal realization, impedance form);
* ``witness``: for a sampled-unstable scenario, the mass/damper/spring witness search and its
  verification on the variant's own plan.

The ratio column is ``sampled exact / continuous``; the sampled verdict's margin and mu peak are
printed beside it. ``--no-witness`` skips the witness column. Times are CPU seconds of this process
(user + sys: the machine is shared, and wall time counts other processes); pass ``--wall`` for
wall time. Scenario names given as arguments restrict the table to them.

Both exact columns are the whole test: an ``unstable`` verdict needs a verified witness, so its
search is part of that side's time (only that side's, when the other side's verdict is not
``unstable``).
"""

from __future__ import annotations

import statistics
import sys
import time

from analysis.exact import absolute_stability
from analysis.sampled import DiscreteNPort
from teleop.catalog import list_scenarios
from teleop.pipeline import build
from teleop.sim.sampled import find_witness, sampled_nport, verify_witness

REPEAT = 9
WARMUP = 5


CLOCK = time.perf_counter if "--wall" in sys.argv else time.process_time


def _timed(fn) -> tuple[float, object]:
    t0 = CLOCK()
    out = fn()
    return CLOCK() - t0, out


def _medians(*fns) -> list[tuple[float, object]]:
    """Per function, the median of ``REPEAT`` timed calls after ``WARMUP`` untimed ones, the
    functions called in turn (so that both sides of a ratio see the same machine: on a shared one
    its speed changes by up to 2x within seconds). The first calls of a process also pay NumPy's and
    LAPACK's first use and the allocator's growth (glibc's mmap threshold adapts to the test's large
    temporaries over a few calls; measured: the sampled test of triple-user-ve 63 ms for three
    calls, 30 ms from the fourth), a cost of the process that ``bench_startup.py`` times, not of the
    test."""
    for _ in range(WARMUP):
        for fn in fns:
            fn()
    runs = [[_timed(fn) for fn in fns] for _ in range(REPEAT)]
    return [(statistics.median(r[i][0] for r in runs), runs[-1][i][1]) for i in range(len(fns))]


def _derive(system):
    full = sampled_nport(system, minimal=False)
    net = DiscreteNPort.from_statespace(full.a, full.b, full.c, full.d, full.dt, ports=full.ports)
    try:
        return net, net.impedance()
    except Exception:
        return net, net


def main() -> None:
    head = f"{'scenario':<24}{'continuous':>12}{'sampled exact':>15}{'ratio':>8}{'derive':>9}{'witness':>9}"
    print(head + "  verdicts")
    names = [a for a in sys.argv[1:] if not a.startswith("--")] or [name for name, _ in list_scenarios()]
    for name in names:
        system = build(name, [])
        ((t_der, (net, form)),) = _medians(lambda system=system: _derive(system))
        cay = form.cayley()
        unit = 2.0 / form.dt
        (t_cont, cont), (t_samp, samp) = _medians(
            lambda system=system: absolute_stability(system.teleoperator),
            lambda cay=cay, unit=unit: absolute_stability(cay, frequency_unit=unit),
        )
        t_wit = float("nan")
        if samp.verdict != "stable" and samp.verdict != "marginal" and "--no-witness" not in sys.argv:
            t0 = CLOCK()
            w = find_witness(system, net)
            if w is not None:
                verify_witness(system, w)
            t_wit = CLOCK() - t0
        print(
            f"{name:<24}{t_cont:>11.3f}s{t_samp:>14.3f}s{t_samp / t_cont:>8.2f}{t_der:>8.3f}s{t_wit:>8.2f}s"
            f"  {cont.verdict} / {samp.verdict}  (sampled margin {samp.damping_margin:.9g}, "
            f"mu peak {samp.mu_peak:.9g})"
        )


if __name__ == "__main__":
    main()
