"""The guard's scalar path of the single run against its array path, bit for bit.

:meth:`teleop.sim.guard.Guard.step` of a single run (``S = 1``) takes a scalar path
(:meth:`Guard._step1` and its helpers: Python floats through memoryviews) where the array path
(the batch's, written on ``(S, n)`` arrays) is the reference: the same guard, the same scenario and
a fresh :class:`teleop.sim.Simulation` each, once with ``guard.fast`` on and once off, in the same
test run. Both must give the same history (every column: trajectories, law forces, the corrected
``qfrc``), the same MuJoCo state and the same guard log and statistics, compared as bytes (signed
zeros included). The cases cover every guard type and rule the scalar path takes: the network
TDPA with both rules and the shared tank on the bundled unstable designs and on the delayed PEB
observed as one network; the per-port budgets (per-channel TDPA, with and without forwarding, and
the per-port tanks) on the delayed PEB; each run until the guard has acted; and, with the residual
threshold made positive, the refinements and the withheld force (``zeroed``) that the bundled
masses never reach.
"""

from __future__ import annotations

import allocation
import numpy as np
import pytest

import teleop.sim.guard as guard_module
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.system import build_system

DELAYED = [
    "controller.Kp=[100.0,100.0,100.0]",
    "controller.Kv=[1.0,1.0,1.0]",
    "controller.Bd=[1.0,1.0,1.0]",
    "controller.delay=0.08",
]
GUARDS = {
    "tdpa": {"type": "tdpa"},
    "tdpa-equal": {"type": "tdpa", "rule": "equal"},
    "tank": {"type": "tank"},
}
CASES = [  # (scenario, overrides, seconds, TDPA form): long enough for the guard to act
    ("dual-user-peb-b", [], 0.6, "auto"),
    ("two-handed-3dof-b", [], 1.5, "auto"),
    ("dual-user-peb", DELAYED, 10.0, "network"),  # the delayed law observed as one network
]
LOG = ("energy", "dissipated", "damping", "level", "refused", "active", "levels")


def _bytes(a) -> bytes:
    return np.ascontiguousarray(a).tobytes()


def _flatten(stats: dict, at: str = "") -> dict:
    """The guard's statistics, nested channel tables flattened to ``"channels/a -> b/sent"``."""
    out = {}
    for key, value in stats.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f"{at}{key}/"))
        else:
            out[at + key] = value
    return out


def _run(system, fast: bool):
    sim = Simulation(system)
    assert sim.guard is not None
    if not fast:
        sim.guard.fast = False
    res = sim.run()
    return sim, res


def assert_same(system) -> None:
    fast_sim, a = _run(system, True)
    ref_sim, b = _run(system, False)
    assert fast_sim.guard.fast and not ref_sim.guard.fast  # the scalar path was taken (and not)
    assert a.steps_done == b.steps_done and a.status == b.status
    assert _bytes(fast_sim.history) == _bytes(ref_sim.history)
    for f in ("position", "velocity", "force", "control", "energy"):
        assert _bytes(getattr(a, f)) == _bytes(getattr(b, f)), f
    for d0, d1 in zip(fast_sim._datas, ref_sim._datas, strict=True):
        assert _bytes(d0.qpos) == _bytes(d1.qpos) and _bytes(d0.qvel) == _bytes(d1.qvel)
    for f in LOG:
        x, y = getattr(a.guard, f), getattr(b.guard, f)
        assert (x is None) == (y is None), f
        if x is not None:
            assert x.dtype == y.dtype and _bytes(x) == _bytes(y), f
    assert a.guard.zeroed == b.guard.zeroed
    s0, s1 = fast_sim.guard.stats(0), ref_sim.guard.stats(0)
    assert s0.keys() == s1.keys()
    flat0, flat1 = _flatten(s0), _flatten(s1)
    assert flat0.keys() == flat1.keys()
    for key in flat0:  # numbers compared as bytes
        assert _bytes(np.array(flat0[key])) == _bytes(np.array(flat1[key])), key
    assert a.guard.active.sum() > 10  # the correction was exercised


@pytest.mark.parametrize("guard", list(GUARDS))
@pytest.mark.parametrize("name, overrides, seconds, form", CASES, ids=[c[0] for c in CASES])
def test_scalar_guard_path_equals_the_array_path(name, overrides, seconds, form, guard) -> None:
    table = dict(GUARDS[guard], **({"form": form} if guard.startswith("tdpa") else {}))
    ov = [*overrides, ("duration", seconds), ("guard", table)]
    assert_same(build_system(load_scenario(name, ov)))


PER_PORT = {
    "tdpa-channel": {"type": "tdpa"},  # a delayed law: the per-channel form (auto)
    "tdpa-channel-unforwarded": {"type": "tdpa", "forward": 0.0},
    "tank-port": {"type": "tank", "tanks": "port"},
}


@pytest.mark.parametrize("guard", list(PER_PORT))
def test_scalar_per_port_budgets_equal_the_array_path(guard) -> None:
    """The per-channel TDPA and the per-port tanks on the delayed PEB: budgets, shares, the 80-step
    channels' ring and the forwarding, bit for bit."""
    system = build_system(
        load_scenario("dual-user-peb", [*DELAYED, ("duration", 10.0), ("guard", PER_PORT[guard])])
    )
    assert_same(system)


@pytest.mark.parametrize("guard", [*GUARDS, "channel", "tank-port"])
def test_refinements_and_the_withheld_force_equal_the_array_path(monkeypatch, guard) -> None:
    """A positive residual threshold: every corrected step refines twice and then withholds the
    law's force, the branches a constant mass matrix never reaches."""
    table = {"channel": {"type": "tdpa", "form": "channel"}, "tank-port": PER_PORT["tank-port"]}.get(guard)
    table = GUARDS[guard] if table is None else table
    system = build_system(load_scenario("dual-user-peb-b", [("duration", 0.6), ("guard", table)]))
    monkeypatch.setattr(guard_module, "_NEG_RESIDUAL", 1e-3)
    assert_same(system)
    sim, res = _run(system, True)
    assert res.guard.zeroed > 10


@pytest.mark.parametrize("guard", ["tdpa-channel", "tank-port"])
def test_scalar_per_port_step_allocates_nothing(guard) -> None:
    """The per-port budgets' scalar path, over steps where the guard acts (from about 9.2 s on)."""
    system = build_system(
        load_scenario("dual-user-peb", [*DELAYED, ("duration", 10.5), ("guard", PER_PORT[guard])])
    )
    sim = Simulation(system)
    assert sim.guard.fast
    sim.guard.reset()
    sim.advance(0, 9700)
    # the warm-up: numpy's lazily created objects
    grown, _ = allocation.growth(lambda: sim.advance(9700, 9800), lambda: sim.advance(9800, 10400))
    assert sim.guard.active_steps[0] > 100  # the correction was exercised
    assert grown == 0


@pytest.mark.parametrize("guard", ["tdpa", "tank-port"])
def test_a_batch_of_one_sample_takes_the_scalar_path_with_the_same_summary(guard) -> None:
    """:class:`teleop.sim.batch.BatchSimulation` of one sample has ``S = 1`` too: its summaries (the
    guard's statistics included; ``repr`` of a float is exact) equal those of the array path."""
    table = {**GUARDS, **PER_PORT}[guard]
    system = build_system(load_scenario("dual-user-peb-b", [("duration", 0.6), ("guard", table)]))
    out = []
    for fast in (True, False):
        batch = BatchSimulation([system])
        assert batch.guard.fast
        batch.guard.fast = fast
        out.append(batch.run())
    assert out[0][0]["guard"]["active_fraction"] > 0.2  # the guard acted
    assert repr(out[0]) == repr(out[1])
