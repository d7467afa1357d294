"""Speed of the exact absolute-stability test and of the batched structured margin (run by hand).

``python benchmarks/bench_exact.py`` prints:

1. the full exact test (:func:`analysis.exact.absolute_stability`: margin and mu sweeps with
   refinement and limits, unit-damper poles, network poles, mu lower bound, witness) of the
   paper 001 (B)-like three-port (PEB dual-user shared control, 3 scalar ports) on a grid of
   about 1000 frequencies;
2. ``eps(w)`` (:func:`analysis.mu.damping_margin_batch`) over 2500 parameter sets x 200
   frequencies of the same network (a 50 x 50 sweep of ``K_pm2`` and ``K_vm2``).

Times are CPU seconds of this process (the machine is shared with other work).
"""

from __future__ import annotations

import time

import numpy as np

from analysis.exact import absolute_stability
from analysis.frequency import frequency_grid
from analysis.mu import damping_margin_batch
from analysis.network import NPort, RationalMatrix


def peb_coefficients(
    kp: np.ndarray, kv: np.ndarray, masses=(0.7, 0.9, 0.5), alpha: float = 0.5
) -> RationalMatrix:
    """Paper 001 eq. (50) ``(delta_ij M_i s^2 + W_ij (K_v,i s + K_p,i)) / s`` with batch axes.

    ``kp``, ``kv``: shape ``batch + (3,)``.
    """
    a = alpha
    w = np.array([[1.0, -(1 - a), -a], [-a, 1.0, -(1 - a)], [-a, -(1 - a), 1.0]])
    kp, kv = np.asarray(kp, dtype=float), np.asarray(kv, dtype=float)
    batch = kp.shape[:-1]
    num = np.zeros(batch + (3, 3, 3))
    num[..., 0] = np.diag(masses)
    num[..., 1] = kv[..., :, None] * w
    num[..., 2] = kp[..., :, None] * w
    den = np.zeros(batch + (3, 3, 3))
    den[..., 1] = 1.0
    return RationalMatrix(num, den, np.zeros(batch + (3, 3)))


def best_of(fn, repeat: int) -> tuple[float, float]:
    """Best and median CPU time of this process (user + sys: the machine is shared)."""
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times), float(np.median(times))


def main() -> None:
    net = NPort.from_rational(peb_coefficients(np.array([5.0, 100.0, 5.0]), np.array([10.0, 10.0, 10.0])))
    chars = net.characteristic_frequencies()
    points = 400
    grid = frequency_grid(chars, points=points)
    while grid.size < 1000:
        points += 1000 - grid.size
        grid = frequency_grid(chars, points=points)
    res = absolute_stability(net)  # warm-up (imports, first calls)
    lo, med = best_of(lambda: absolute_stability(net, grid=grid), 15)
    res = absolute_stability(net, grid=grid)
    timing = f"best {lo * 1e3:.1f} ms, median {med * 1e3:.1f} ms"
    print(f"exact test, paper 001 (B)-like 3-port, {grid.size} frequencies: {timing}")
    print(
        f"  verdict {res.verdict}, margin {res.damping_margin:.6g} N s/m at {res.omega_margin:.4g} rad/s, "
        f"mu peak {res.mu_peak:.6f} (lower {res.mu_peak_lower:.6f}) at {res.omega_peak:.4g} rad/s, "
        f"witness pole {res.witness.pole:.4g} verified={res.witness.verified}"
    )
    lo, med = best_of(lambda: absolute_stability(net), 15)
    timing = f"best {lo * 1e3:.1f} ms, median {med * 1e3:.1f} ms"
    print(f"exact test on the default grid ({frequency_grid(chars).size} frequencies): {timing}")

    kp2, kv2 = np.meshgrid(np.linspace(5.0, 100.0, 50), np.linspace(5.0, 50.0, 50), indexing="ij")
    kp = np.stack([np.full(kp2.shape, 5.0), kp2, np.full(kp2.shape, 5.0)], -1).reshape(-1, 3)
    kv = np.stack([np.full(kv2.shape, 10.0), kv2, np.full(kv2.shape, 10.0)], -1).reshape(-1, 3)
    sweep = NPort.from_rational(peb_coefficients(kp, kv))
    omega = np.geomspace(1e-2, 1e3, 200)
    t0 = time.perf_counter()
    values = sweep.freqresp(omega)
    t_eval = time.perf_counter() - t0
    lo, med = best_of(lambda: damping_margin_batch(values, (1, 1, 1)), 3)
    eps, _ = damping_margin_batch(values, (1, 1, 1))
    print(
        f"eps(w) over {values.shape[0]} parameter sets x {values.shape[1]} frequencies: best {lo:.2f} s, "
        f"median {med:.2f} s ({lo / values.shape[0] / values.shape[1] * 1e6:.2f} us per matrix); "
        f"evaluating Z took {t_eval:.2f} s"
    )
    worst = np.min(eps, axis=1)
    print(f"  min over frequency of eps: from {worst.min():.4g} to {worst.max():.4g} N s/m")


if __name__ == "__main__":
    main()
