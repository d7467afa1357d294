"""The closed-loop simulation.

:mod:`teleop.sim.plan` compiles a scenario's loop once into a frozen :class:`StepPlan` (edited models,
row layout, fused step matrix, selections, bounds); the single run (:mod:`teleop.sim.loop`), the
batch (:mod:`teleop.sim.batch`) and the gate's sampled model (:mod:`teleop.sim.linear`) all read it,
and share one measurement and divergence check (:mod:`teleop.sim.checks`).
"""

from teleop.sim.checks import CHECK_EVERY
from teleop.sim.loop import Operator, Simulation, simulate
from teleop.sim.plan import DEFAULT_MAX_ABS_ENERGY, DEFAULT_MAX_ABS_POSITION, StepPlan, compile_plan
from teleop.sim.result import SimResult

__all__ = [
    "CHECK_EVERY",
    "DEFAULT_MAX_ABS_POSITION",
    "DEFAULT_MAX_ABS_ENERGY",
    "Operator",
    "SimResult",
    "Simulation",
    "StepPlan",
    "compile_plan",
    "simulate",
]
