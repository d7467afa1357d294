"""What a run measures and checks every :data:`CHECK_EVERY` steps, for the single run and the batch alike.

Over a chunk of history rows: the port positions, velocities and forces, the energies through every
port (:mod:`teleop.energy`), and the first offending sample: non-finite values, a port position,
velocity or force or an energy beyond the plan's bounds (one per quantity; positions with their
component along the loop's free, rigid-body modes removed: a marginal loop may drift along them at
bounded velocity and energy, which the velocity and energy bounds still hold), or a MuJoCo
reset (a bad acceleration makes MuJoCo put a device back at ``qpos0`` at rest; the last state before
that jump is kept). The run stops with ``diverged at t = ...`` and keeps everything up to that
sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from teleop.energy import accumulate, measured_force, step_work
from teleop.sim.plan import StepPlan

__all__ = ["CHECK_EVERY", "Chunk", "measure", "first_bad"]

CHECK_EVERY = 1000
"""Steps between divergence checks and progress reports."""


@dataclass(frozen=True)
class Chunk:
    """The port quantities of ``K`` steps of history.

    Attributes
    ----------
    position, velocity
        ``(K + 1, n)``, the first row the state the chunk starts from.
    force
        ``(K, n)`` port forces held over the steps.
    energy
        ``(K, P)`` energies after each step.
    total
        ``(K,)`` their sum over the ports (``energy.sum(axis=1)``), or ``None`` (computed where needed).
    """

    position: np.ndarray
    velocity: np.ndarray
    force: np.ndarray
    energy: np.ndarray
    total: np.ndarray | None = None


def measure(plan: StepPlan, rows: np.ndarray, x0: np.ndarray, v0: np.ndarray, e0: np.ndarray) -> Chunk:
    """Port positions, velocities, forces and energies of the history ``rows`` (the rows after the one
    at which the port state was ``x0, v0`` and the energies ``e0``)."""
    K = rows.shape[0]
    x = np.empty((K + 1, x0.size))
    v = np.empty_like(x)
    x[0], v[0] = x0, v0
    np.take(rows, plan.xcol, axis=1, out=x[1:])  # rows[:, xcol] + xoff, without the temporaries
    np.add(x[1:], plan.xoff, out=x[1:])
    np.take(rows, plan.vcol, axis=1, out=v[1:])
    f = measured_force(rows[:, plan.columns.force], v, plan.mass, plan.dt, plan.damping)
    e = accumulate(step_work(f, x, plan.ports), e0)
    return Chunk(x, v, f, e, e.sum(axis=1))


def _reset(plan: StepPlan, prev: np.ndarray, rows: np.ndarray) -> tuple[int, str] | None:
    """The row (0 = ``prev``) before the first jump of a device to ``qpos0`` at rest, and the device."""
    both = np.vstack([prev[None], rows])
    found = []
    for dv in plan.devices:
        rest = np.all(both[:, dv.qvel_cols] == 0.0, axis=1) & np.all(
            both[:, dv.qpos_cols] == dv.model.qpos0, axis=1
        )
        jump = np.flatnonzero(rest[1:] & ~rest[:-1])
        if jump.size:
            found.append((int(jump[0]), dv.name))
    return min(found) if found else None


def first_bad(
    plan: StepPlan,
    prev: np.ndarray,
    chunk: Chunk,
    rows: np.ndarray,
    base: int,
    warnings: list[str] | None = None,
) -> tuple[int, str] | None:
    """The first offending state index after ``base`` (and why), or ``None``.

    Parameters
    ----------
    plan
        The plan the rows follow (bounds, layout).
    prev, rows
        The history row at ``base`` and the rows after it.
    chunk
        :func:`measure` of ``rows``.
    base
        Step index of ``prev``.
    warnings
        MuJoCo warnings raised over the chunk, one line each, where the caller can read the counters
        (a warning that did not reset a device strikes at the chunk's end); ``None`` where it cannot
        (the batch): then a reset is reported as such.
    """
    found: list[tuple[int, str]] = []
    # every test counts first (one cheap pass: numpy's reductions cost ~5-10 us each, whatever the size)
    # and locates the sample only when something is found
    finite = np.isfinite(rows)
    if np.count_nonzero(finite) != finite.size:
        row_ok = finite.all(axis=1)
        found.append((base + int(np.argmin(row_ok)), "non-finite state"))  # keep up to the last finite
    x, e, max_x, max_e = chunk.position[1:], chunk.energy, plan.max_abs_position, plan.max_abs_energy
    drift = ""
    if plan.free is not None and plan.free.size:  # a drift along a free mode is not a divergence
        x = x - (x @ plan.free) @ plan.free.T
        drift = " (drift along the free mode excluded)"
    big_x = np.abs(x) > max_x
    if np.count_nonzero(big_x):
        j, c = np.argwhere(big_x)[0]
        found.append((base + 1 + int(j), f"|x| of {plan.labels[c]} beyond {max_x:g}{drift}"))
    # velocities at the states after the chunk's steps; force j is held over step base + j (kept)
    for name, values, bound in (
        ("velocity", chunk.velocity[1:], plan.max_abs_velocity),
        ("force", chunk.force, plan.max_abs_force),
    ):
        if bound == np.inf:  # nothing is beyond: |v| > inf is false for every value, NaN included
            continue
        big = np.abs(values) > bound
        if np.count_nonzero(big):
            j, c = np.argwhere(big)[0]
            found.append((base + 1 + int(j), f"|{name}| of {plan.labels[c]} beyond {bound:g}"))
    total = chunk.total if chunk.total is not None else e.sum(axis=1)
    big_e = np.abs(e) > max_e
    big_t = np.abs(total) > max_e
    if np.count_nonzero(big_e) or np.count_nonzero(big_t):
        found.append((base + 1 + int(np.argmax(big_e.any(axis=1) | big_t)), f"|energy| beyond {max_e:g} J"))
    if warnings is None or warnings:
        reset = _reset(plan, prev, rows)
        if warnings:
            found.append((base + (reset[0] if reset else rows.shape[0]), "; ".join(warnings)))
        elif reset:
            found.append((base + reset[0], f"{reset[1]}: MuJoCo reset the simulation (bad acceleration)"))
    return min(found) if found else None
