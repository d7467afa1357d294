"""The plan's linear step (what the gate analyses) against the simulation that runs the same plan: on
every bundled scenario and the peg in contact, the simulated deviations from rest follow the linear
step to 1e-9 over 100 steps, and the growth of a run is the step's spectral radius."""

from __future__ import annotations

import copy
import dataclasses

import mujoco
import numpy as np
import pytest
import scipy.linalg

from teleop.peg import contact_scenario
from teleop.scenario import ASSETS, load_scenario
from teleop.sim import Simulation, StepPlan, compile_plan
from teleop.sim.linear import LinearStep
from teleop.system import build_system

BUNDLED = sorted(p.stem for p in (ASSETS / "scenarios").glob("*.toml"))
CASES = [*BUNDLED, "peg-in-hole:contact", "dual-user-peb:delay"]


# The hardware effects outside the linear guarantee (docs: hardware effects) are switched off where a
# scenario's devices have them (the peg slave). So is its gravity: compensated, it leaves the step the
# gravity-free one (the plan's step matrix is the same), but this test writes its perturbed state into
# the first row after the simulation is built, and the compensation of that first step is of the
# unperturbed pose (a one-step, linear error of 3e-3 here); a run started at its operating point has none.
NONLINEAR_OFF = {
    "peg-in-hole": [
        "hardware.gravity=false",
        "hardware.saturation=false",
        "hardware.quantization=false",
        "hardware.friction=false",
    ]
}


def plan_of(case: str) -> StepPlan:
    name, _, kind = case.partition(":")
    off = NONLINEAR_OFF.get(name, [])
    if kind == "contact":
        # The environment estimate closes the slave's port in place of the touching contact: MuJoCo's
        # own contact (one-sided, at zero distance) is switched off in the simulated models.
        plan = compile_plan(build_system(contact_scenario(load_scenario(name, off))))
        devices = []
        for dv in plan.devices:
            model = copy.copy(dv.model)
            model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
            devices.append(dataclasses.replace(dv, model=model))
        return dataclasses.replace(plan, devices=tuple(devices))
    extra = ["controller.delay=0.003", 'ports.e.termination={type="tf", num=[1.0, 2.0], den=[1.0, 1.0]}']
    return compile_plan(build_system(load_scenario(name, [*off, *(extra if kind == "delay" else [])])))


@pytest.fixture(scope="module", params=CASES)
def case(request: pytest.FixtureRequest) -> tuple[str, StepPlan, LinearStep]:
    plan = plan_of(request.param)
    return request.param, plan, LinearStep(plan)


def deviation(
    plan: StepPlan, lin: LinearStep, steps: int, scale: float, seed: int, *, motors: bool = False
) -> np.ndarray:
    """``(steps + 1, dim)``: the simulated state minus rest, as the half difference of two runs started
    at ``+delta`` and ``-delta`` (random law, termination and ring states, device positions and
    velocities; no input), which leaves the linear response and cancels the quadratic one.
    ``motors``: with the lagged motors' states read from the run's hardware stage (``(steps, dim)``,
    as its current log holds them)."""
    rng = np.random.default_rng(seed)
    r0 = rng.normal(size=plan.columns.R) * scale
    dev0 = [rng.normal(size=2 * dv.model.nv) * scale for dv in plan.devices]
    runs = []
    for sign in (1.0, -1.0):
        sim = Simulation(plan)
        W = sim.history
        W[:, plan.columns.input] = 0.0
        W[0, : plan.columns.R] = sign * r0
        for dv, d0 in zip(plan.devices, dev0, strict=True):
            model, data = sim.device_data(dv.name)
            q = np.array(dv.qpos)
            mujoco.mj_integratePos(model, q, sign * d0[: model.nv], 1.0)
            data.qpos[:], data.qvel[:] = q, sign * d0[model.nv :]
            mujoco.mj_forward(model, data)
            W[0, dv.qpos_cols], W[0, dv.qvel_cols] = data.qpos, data.qvel
        assert sim.advance(0, steps) == steps
        if motors:
            cur = sim.hardware.current_log
            runs.append(np.array([lin.state(W, k, cur) for k in range(steps)]))
        else:
            runs.append(np.array([lin.state(W, k) for k in range(steps + 1)]))
    return (runs[0] - runs[1]) / 2


def test_the_linear_step_reproduces_the_simulation(case: tuple[str, StepPlan, LinearStep]) -> None:
    name, plan, lin = case
    A = lin.matrix()
    sim = deviation(plan, lin, 100, 1e-5, seed=1)
    pred = [sim[0]]
    for _ in range(100):
        pred.append(A @ pred[-1])
    pred = np.array(pred)
    assert np.abs(pred[-1]).max() > 1e-3 * np.abs(pred[0]).max()  # the state did not just vanish
    assert np.abs(sim - pred).max() <= 1e-9 * np.abs(pred).max(), name


def test_a_run_grows_at_the_spectral_radius(case: tuple[str, StepPlan, LinearStep]) -> None:
    """The simulated amplitude of the dominant mode (its left eigenvector's component) changes per
    step by exactly the largest eigenvalue magnitude over 1000 steps."""
    name, plan, lin = case
    A = lin.matrix()
    lam, left = scipy.linalg.eig(A, left=True, right=False)
    i = int(np.argmax(np.abs(lam)))
    rho, w = float(np.abs(lam[i])), left[:, i]
    K = 1000
    sim = deviation(plan, lin, K, 1e-7, seed=2)
    measured = (abs(np.conj(w) @ sim[K]) / abs(np.conj(w) @ sim[0])) ** (1 / K)
    assert measured == pytest.approx(rho, abs=1e-10), name


@pytest.mark.parametrize("name", ["two-handed-3dof", "two-handed-3dof-b"])
def test_the_state_of_an_unstable_sampled_loop_grows_at_its_spectral_radius(name: str) -> None:
    """Paper 002's designs: the sampled loop is unstable, and the whole simulated state (no modal
    projection) grows per step at the spectral radius once the dominant mode has taken over."""
    plan = compile_plan(build_system(load_scenario(name)))
    lin = LinearStep(plan)
    rho = float(np.max(np.abs(np.linalg.eigvals(lin.matrix()))))
    assert rho > 1.001
    K = 3000
    norm = np.linalg.norm(deviation(plan, lin, K, 1e-8, seed=3), axis=1)
    k = np.arange(K - 1000, K + 1)
    rate = np.polyfit(k, np.log(norm[k]), 1)[0]
    assert np.exp(rate) == pytest.approx(rho, abs=2e-6)
