"""Passivity observers: the energy that flows into the teleoperator through each port.

Sign convention (docs/conventions.md): ``F_k`` is the force the outside applies *to* the teleoperator at port
``k``, so ``F_k . V_k > 0`` is power flowing in; a passive teleoperator started at rest has
``E(t) = sum_k E_k(t) >= 0``.

Discretization. The loop holds every force constant over a step (zero-order hold) and MuJoCo moves
the port by ``x_k(t + dt) - x_k(t)`` during that step, so the work the outside does on the robot in
the step is exactly

``dE_k = F_k . (x_k(t + dt) - x_k(t))``,

and ``E_k(t_j) = sum_{i < j} dE_k``. With MuJoCo's semi-implicit Euler (``Euler``, ``implicit``,
``implicitfast``) the displacement of a joint port is ``dt v_{k+1}`` (the *new* velocity). That is the
rule under which the simulated robot itself is passive: for a mass ``m`` pushed by a held force,
``F dt v_{k+1} = m (v_{k+1} - v_k) v_{k+1} = dT + m (v_{k+1} - v_k)^2 / 2 >= dT`` (``T`` the kinetic
energy), whereas the left-point rule ``F dt v_k`` would credit the integrator with ``-m dv^2 / 2`` of
spurious generation every step and show a passive device as active. Negative ``E`` therefore points
at the controller or the terminations, not at the integrator.

The port force includes the parts of the termination that the simulated device carries (see
:mod:`teleop.sim`): the mass-like ``L`` and the implicit feedthrough ``d``,
``F = F* - (c zeta + k0 x) - d v_{k+1} - L a`` with ``a = (v_{k+1} - v_k) / dt`` the port acceleration
of the step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["port_matrix", "measured_force", "step_work", "accumulate"]


def port_matrix(sizes: Sequence[int]) -> np.ndarray:
    """The ``(P, n)`` 0/1 matrix that sums the DOFs of each port (``n = sum(sizes)``)."""
    off = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
    out = np.zeros((len(sizes), int(off[-1])))
    for p in range(len(sizes)):
        out[p, off[p] : off[p + 1]] = 1.0
    return out


def measured_force(
    f_held: np.ndarray, velocity: np.ndarray, mass: np.ndarray, dt: float, damping: np.ndarray
) -> np.ndarray:
    """Port forces ``F_k = f_k - d V_{k+1} - L a_k`` of ``K`` steps.

    Parameters
    ----------
    f_held
        ``(K, n)``: the part of the force known before the step (input, termination state and spring,
        explicit feedthrough).
    velocity
        ``(K + 1, n)``: port velocities at the step boundaries.
    mass
        ``(n, n)``: block-diagonal mass-like termination part ``L`` (simulated as armature).
    dt
        Time step (s).
    damping
        ``(n, n)``: the termination feedthrough that MuJoCo integrates implicitly (joint damping),
        acting on the velocity at the end of the step.
    """
    out = f_held.copy()
    if np.count_nonzero(damping):  # np.any, at a tenth of its cost on small matrices
        out -= velocity[1:] @ damping.T
    if np.count_nonzero(mass):
        out -= (np.diff(velocity, axis=0) / dt) @ mass.T
    return out


def step_work(force: np.ndarray, position: np.ndarray, ports: np.ndarray) -> np.ndarray:
    """Work done on each port in each step, ``F_k . (x_{k+1} - x_k)``: ``(K, P)``.

    Parameters
    ----------
    force
        ``(K, n)`` forces held over the steps.
    position
        ``(K + 1, n)`` port positions at the step boundaries.
    ports
        ``(P, n)`` from :func:`port_matrix`.
    """
    return (force * np.diff(position, axis=0)) @ ports.T


def accumulate(work: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Energies after each step, ``start + cumsum(work)`` along the steps: ``(K, P)``."""
    return start + np.cumsum(work, axis=0)
