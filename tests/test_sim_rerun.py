"""A Simulation run twice gives the same run twice: its devices, row 0, inputs, hardware, guard and
operator all start again from rest (before, MjData was not reset: the second run of dual-user-peb-b
started where the first ended, up to 0.37 m away in 1 s)."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.peg import PegTask
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import build_system


def _same(a, b) -> None:
    assert a.steps == b.steps and a.status == b.status
    for name in ("x", "v", "f", "energy"):
        if hasattr(a, name):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize(
    ("name", "sets"),
    [
        ("dual-user-peb-b", ["duration=1.0"]),
        ("dual-user-peb-b", ["duration=1.0", 'guard={type = "tdpa"}']),
        ("two-handed-3dof", ["duration=0.5"]),
        ("dual-user-experiment", ["duration=0.5", "hardware.electrical=true", "dt=0.0005"]),
    ],
)
def test_a_second_run_is_the_first(name: str, sets: list[str]) -> None:
    sim = Simulation(build_system(load_scenario(name, sets)))
    first = sim.run()
    h1 = sim.history.copy()
    second = sim.run()
    _same(first, second)
    np.testing.assert_array_equal(sim.history, h1)
    fresh = Simulation(build_system(load_scenario(name, sets))).run()
    _same(first, fresh)


def test_a_second_scripted_task_is_the_first() -> None:
    system = build_system(load_scenario("peg-in-hole", ["duration=1.5"]))
    sim = Simulation(system, stream=False)
    op = PegTask.attach(system, sim).operator
    first = sim.run(operator=op)
    h1 = sim.history[: first.steps + 1].copy()
    second = sim.run(operator=op)
    assert first.steps == second.steps
    np.testing.assert_array_equal(sim.history[: second.steps + 1], h1)


def test_a_second_streamed_run_is_the_first() -> None:
    system = build_system(load_scenario("dual-user-peb", ["duration=3.0"]))
    sim = Simulation(system, stream=True, keep_bytes=2e5)
    assert sim.layout.stream
    first, second = sim.run(), sim.run()
    _same(first, second)


def test_a_second_batch_run_is_the_first() -> None:
    """The batch too: its MuJoCo batches back at the samples' initial states and the law of the sample
    that diverged (zeroed during a run) restored. Master 1's Kv dt / M exceeds 2 with the 10 g hand only."""
    from teleop.sim.batch import BatchSimulation

    def system(m: float):
        hand = f'ports.h1.termination={{type = "msd", m = {m}, b = 0.0, k = 0.0}}'
        return build_system(
            load_scenario("dual-user-peb", ["duration=1.0", "controller.Kv=[1500,10,10]", hand])
        )

    systems = [system(m) for m in (0.01, 1.0, 2.0)]
    sim = BatchSimulation(systems)
    first, second = sim.run(), sim.run()
    assert [r["status"] for r in first] == ["diverged", "completed", "completed"]
    assert first == second
    assert first == BatchSimulation(systems).run()
