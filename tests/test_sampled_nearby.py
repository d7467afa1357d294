"""The witness family of nearby designs: every bundled sampled-stable (or marginal) scenario against
designs a small gain change away that the sampled test calls unstable.

For each nearby design (a ``--set`` change of the scenario's gains, chosen by hand, whose verdict the
test computes):

* the sampled verdict is ``unstable`` with a witness (mass/damper/spring terminations the simulator
  accepts) verified on the variant's own plan, and a MuJoCo run of that variant started on its
  growing mode grows at ``log(rho) / dt`` within 2 % (:func:`teleop.sim.sampled.simulate_mode`);
* the scenario's own design under those terminations (the terminations that break its neighbour)
  stays bounded: its own plan with them is inside the unit circle (``|z| <= 1 + RHO_TOL``), and the
  same MuJoCo run (same terminations, same start, same length) does not grow: the largest port velocity
  of the run's last tenth is within 10 % of the first tenth's, where the neighbour's growing mode (its
  component of the simulated state, read through the left eigenvector) rises by more than 25 % (by
  half, predicted, over the run).

And the other direction: each refused scenario is a nearby unstable design of its fix
(``teleop.catalog.SAMPLED_FIXES``); the fix under the refused design's witness has its plan inside the
unit circle, and the same contrast run holds where the refused design's mode grows by half in at most
200k steps (all but triple-user-ve-b, whose rate tests/test_sampled_scenarios.py confirms by a run).

The peg's hardware effects (dry friction, encoder counts, saturation, gravity compensated only in the
model) are outside the linear guarantee (docs/hardware.md) and hold a 1e-6 perturbation
still: they are off here, as in tests/test_sim_linear.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from teleop.catalog import SAMPLED_FIXES as FIXES
from teleop.pipeline import build
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.linear import LinearStep
from teleop.sim.plan import compile_plan
from teleop.sim.sampled import RHO_TOL, growing_mode, sampled_verdict, simulate_mode, start_on_state

OFF = {
    "peg-in-hole": [
        "hardware.gravity=false",
        "hardware.saturation=false",
        "hardware.quantization=false",
        "hardware.friction=false",
    ]
}

# (scenario, what changes, --set lines): each a few per cent to a few tens of per cent of one gain
NEARBY = [
    (
        "two-handed-3dof-fixed",
        "local damping 10 -> -1 N s/m on the diagonals of Kv_m and Kv_s",
        (
            "controller.Kv_m=[[79.0,0.0,0.0],[0.0,59.0,10.0],[0.0,10.0,49.0]]",
            "controller.Kv_s=[[39.0,0.0,0.0],[0.0,29.0,5.0],[0.0,5.0,24.0]]",
        ),
    ),
    (
        "two-handed-3dof-fixed",
        "a fifth of paper 002's slave x-z coupling back (k_psxz = 3, k_vsxz = 4)",
        (
            "controller.Kp_s=[[200.0,0.0,3.0],[0.0,150.0,15.0],[3.0,15.0,125.0]]",
            "controller.Kv_s=[[50.0,0.0,4.0],[0.0,40.0,5.0],[4.0,5.0,35.0]]",
        ),
    ),
    (
        "peg-in-hole",
        "local damping on phi 0.064 -> -0.064 N m s/rad (Kv_m, Kv_s)",
        (
            "controller.Kv_m=[[0.448,0.0,0.0],[0.0,70.0,10.0],[0.0,10.0,60.0]]",
            "controller.Kv_s=[[0.192,0.0,0.0],[0.0,40.0,5.0],[0.0,5.0,35.0]]",
        ),
    ),
    ("dual-user-peb", "master 2's position gain 5 -> 5.5 N/m", ("controller.Kp=[5.0,5.5,5.0]",)),
]
GROWTH = 1.5  # the neighbour's run lasts until its mode has grown by this factor (at most 200k steps)


@pytest.fixture(scope="module", params=NEARBY, ids=[f"{n}:{i}" for i, (n, _, _) in enumerate(NEARBY)])
def nearby(request: pytest.FixtureRequest):
    name, _, sets = request.param
    base = load_scenario(name, OFF.get(name, []))
    neighbour = build(base, list(sets))
    return name, base, neighbour, sampled_verdict(neighbour, starts=1)


def _run(
    system, sets: list[str], s0: np.ndarray, steps: int, left: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """A run of ``system`` with ``sets``, started at the deviation ``s0``, no input: ``max |V|`` over
    the port DOFs at every step, and (with ``left``, a left eigenvector of the plan's step) how much the
    simulated state's component along that mode, ``|l^H s|``, grew from the first step to the last."""
    variant = build(system.scenario, [*sets, f"duration={steps * system.scenario.dt!r}"])
    sim = Simulation(variant, stream=False)
    lin = LinearStep(sim.plan)
    start_on_state(sim, lin, s0)
    assert sim.advance(0, steps) == steps
    growth = float("nan")
    if left is not None:
        a0, a1 = (abs(np.conj(left) @ lin.state(sim.history, k)) for k in (0, steps))
        growth = float(a1 / a0)
    return np.abs(sim.history[: steps + 1, sim.plan.vcol]).max(axis=1), growth


def test_the_nearby_design_is_sampled_unstable_and_grows_at_the_predicted_rate(nearby) -> None:
    name, _, neighbour, v = nearby
    assert v.verdict == "unstable", v.detail
    w = v.witness
    assert w is not None and w.verified and w.rho_plan > 1 + RHO_TOL
    sim = simulate_mode(neighbour, w, growth=GROWTH - 1.0)
    assert sim["growth"] > 1.0, sim["detail"]
    assert abs(sim["relative_error"]) <= 0.02, sim["detail"]


def test_the_design_stays_bounded_under_its_neighbours_witness(nearby) -> None:
    name, base, neighbour, v = nearby
    w = v.witness
    assert w is not None and w.verified
    own = build(base, list(w.sets))
    rho = float(np.max(np.abs(np.linalg.eigvals(LinearStep(compile_plan(own)).matrix()))))
    assert rho <= 1 + RHO_TOL, (name, w.sets, rho)
    # the same run for both: the neighbour's witness terminations, started on the neighbour's growing
    # mode, as long as that mode needs to grow by GROWTH (the two plans have the same state layout)
    lin_n = LinearStep(compile_plan(build(neighbour.scenario, list(w.sets))))
    _, left, s0 = growing_mode(lin_n)
    steps = int(min(200_000, max(2000, np.ceil(np.log(GROWTH) / w.growth_per_step))))
    _, grown = _run(neighbour, list(w.sets), s0, steps, left)
    vs, _ = _run(build(base, []), list(w.sets), s0, steps)
    tenth = steps // 10
    assert grown > 1.25, f"the neighbour's mode grew by {grown} only"
    assert vs[-tenth:].max() <= 1.1 * vs[:tenth].max(), (name, vs[:tenth].max(), vs[-tenth:].max())


# ---------------------------------------------------------------------- the refused scenarios' fixes
@pytest.mark.parametrize(("name", "sets"), sorted(FIXES.items()))
def test_each_fix_stays_bounded_under_the_refused_designs_witness(bundled_gate, name: str, sets) -> None:
    """The other direction: each refused scenario is a nearby unstable design of its fix
    (teleop.catalog.SAMPLED_FIXES), and the fix under the refused design's witness terminations has
    its plan inside the unit circle; where the refused design's mode grows by half within 200k steps,
    the same run from its growing mode stays bounded for the fix and grows for the refused design."""
    w = bundled_gate(name).discrete.witness
    assert w is not None and w.verified
    refused = build(load_scenario(name), [])
    fixed = build(load_scenario(name, list(sets)), [])
    rho = float(
        np.max(np.abs(np.linalg.eigvals(LinearStep(compile_plan(build(fixed, list(w.sets)))).matrix())))
    )
    assert rho <= 1 + RHO_TOL, (name, w.sets, rho)
    steps = int(max(20, np.ceil(np.log(GROWTH) / w.growth_per_step)))  # dual-user-experiment: x2.19 a step
    if steps > 200_000:  # triple-user-ve-b: e in 1.2e4 s; its rate is confirmed by simulate_mode
        return
    _, left, s0 = growing_mode(LinearStep(compile_plan(build(refused, list(w.sets)))))
    _, grown = _run(refused, list(w.sets), s0, steps, left)
    vs, _ = _run(fixed, list(w.sets), s0, steps)
    tenth = max(2, steps // 10)
    assert grown > 1.25, f"the refused design's mode grew by {grown} only"
    assert vs[-tenth:].max() <= 1.1 * vs[:tenth].max(), (name, vs[:tenth].max(), vs[-tenth:].max())
