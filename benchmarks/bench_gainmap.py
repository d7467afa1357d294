"""Benchmark: a 50 x 50 gain map of paper 001's dual-user PEB system (eq. (50)).

Master 2's position and velocity gains vary over the grid; every cell gets the passivity margin
(min over frequency of lambda_min He Z) and the structured damping margin (exact for three scalar
ports), all cells and frequencies in one batched pass. The passivity part is compared with a loop
over ``control.ispassive`` (an LMI per cell, cvxopt) on a subset of cells, extrapolated.

Run by hand: ``python benchmarks/bench_gainmap.py``.
"""

from __future__ import annotations

import time

import control
import numpy as np

from analysis.criteria.passivity import hermitian_min_eig
from analysis.frequency import frequency_grid
from analysis.mu import damping_margin_batch
from analysis.network import RationalMatrix

MASSES = np.array([0.7, 0.9, 0.5])
ALPHA = 0.5


def _weights(a: float) -> np.ndarray:
    return np.array([[1.0, -(1 - a), -a], [-a, 1.0, -(1 - a)], [-a, -(1 - a), 1.0]])


def gain_map_network(kp2: np.ndarray, kv2: np.ndarray) -> RationalMatrix:
    """Eq. (50) for every (Kpm2, Kvm2) pair: coefficients with batch axes ``kp2.shape``."""
    shape = kp2.shape
    kp = np.broadcast_to(np.array([5.0, 0.0, 5.0]), shape + (3,)).copy()
    kv = np.broadcast_to(np.array([10.0, 0.0, 10.0]), shape + (3,)).copy()
    kp[..., 1], kv[..., 1] = kp2, kv2
    w = _weights(ALPHA)
    num = np.zeros(shape + (3, 3, 3))
    num[..., 0] = np.diag(MASSES)
    num[..., 1] = kv[..., :, None] * w
    num[..., 2] = kp[..., :, None] * w
    den = np.zeros_like(num)
    den[..., 1] = 1.0
    return RationalMatrix(num, den, np.zeros(shape + (3, 3)))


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


def main() -> None:
    kp2, kv2 = np.meshgrid(np.linspace(0.5, 100.0, 50), np.linspace(0.5, 40.0, 50), indexing="ij")
    rm = gain_map_network(kp2, kv2)
    grid = frequency_grid(np.array([0.1, 1.0, 10.0]), points=120)
    t0 = time.perf_counter()
    z = rm(1j * grid)  # (50, 50, F, 3, 3)
    t1 = time.perf_counter()
    pas = hermitian_min_eig(z).min(axis=-1)
    t2 = time.perf_counter()
    eps, _ = damping_margin_batch(z, [1, 1, 1])
    margin = eps.min(axis=-1)
    t3 = time.perf_counter()
    print(f"grid 50 x 50 cells x {grid.size} frequencies = {z.shape[0] * z.shape[1] * grid.size} matrices")
    print(f"  evaluate Z(jw)          {1e3 * (t1 - t0):8.1f} ms")
    print(f"  passivity (min eig He)  {1e3 * (t2 - t1):8.1f} ms")
    print(f"  exact damping margin    {1e3 * (t3 - t2):8.1f} ms")
    print(f"  total                   {t3 - t0:8.2f} s")
    tol = 1e-9 * 100.0  # N s/m: the gains are O(1..100)
    n_pas, n_abs = int((pas >= -tol).sum()), int((margin >= -tol).sum())
    print(f"  passive cells: {n_pas} / {pas.size}; cells with margin >= 0: {n_abs}")
    sub = [(kp2.flat[i], kv2.flat[i]) for i in range(0, kp2.size, 250)]
    t4 = time.perf_counter()
    lmi = [ispassive_cell(a, b) for a, b in sub]
    t5 = time.perf_counter()
    per = (t5 - t4) / len(sub)
    print(f"control.ispassive: {1e3 * per:.1f} ms per cell -> {per * kp2.size:.1f} s for the 2500 cells")
    ours = [bool(pas.flat[i] >= -tol) for i in range(0, kp2.size, 250)]
    print(
        f"  agreement on the {len(sub)} sampled cells: {sum(a == b for a, b in zip(lmi, ours, strict=True))}"
    )


if __name__ == "__main__":
    main()
