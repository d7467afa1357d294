"""The bundled scenarios on the ``sampled`` basis: the verdict agrees with simulation, and every
refused scenario has a one-line fix that passes.

* sampled-stable (or marginal): 20 random passive mass/damper/spring terminations, each compiled into
  the scenario variant's own plan and linearized (a route independent of the n-port), stay inside the
  unit circle; two of them are simulated and stay bounded;
* sampled-unstable: the witness (mass/damper/spring terminations the simulator accepts) is verified on
  its own plan and a run grows at ``log(rho) / dt`` within 2 % (triple-user-ve-b grows by ``e`` in
  about 12000 s: its run starts on the growing mode and lasts until the mode has grown by 1 %, about
  120 s of simulated time; the rate fitted to the simulated amplitude is within 2 % of ``log(rho) / dt``);
* the nearby designs and their witnesses: tests/test_sampled_nearby.py;
* the fixes printed in the README and the reproduction report pass ``teleop check``.
"""

from __future__ import annotations

import numpy as np
import pytest

from teleop.catalog import SAMPLED_FIXES as FIXES
from teleop.pipeline import build, check, load
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.linear import LinearStep
from teleop.sim.plan import compile_plan
from teleop.sim.sampled import msd_sets, sampled_verdict, simulate_mode, simulate_witness

SAMPLED = {
    "dual-user-experiment": "unstable",
    "dual-user-peb": "marginal",
    "dual-user-peb-b": "unstable",
    "peg-in-hole": "stable",
    "triple-user-ve": "unstable",
    "triple-user-ve-b": "unstable",
    "two-handed-3dof": "unstable",
    "two-handed-3dof-b": "unstable",
    "two-handed-3dof-fixed": "stable",
}
SLOW = {"triple-user-ve-b"}  # e-fold time ~ 1.2e4 s


@pytest.mark.parametrize("name", sorted(SAMPLED))
def test_bundled_sampled_verdicts(bundled_gate, name: str) -> None:
    rep = bundled_gate(name)
    assert rep.sampled_verdict == SAMPLED[name]
    assert rep.passes == (SAMPLED[name] != "unstable")
    js = rep.to_json()["sampled"]
    for key in ("verdict", "passivity", "damping_margin", "theta_peak", "witness", "spectral_radius"):
        assert key in js
    assert 0.0 <= js["theta_peak"] <= np.pi


def _random_msd(rng: np.random.Generator, system) -> dict[str, tuple[list[float], list[float], list[float]]]:
    out = {}
    for name, m in zip(system.port_names, system.port_sizes, strict=True):
        vals = []
        for scale in (1.0, 30.0, 3e3):  # kg, N s/m, N/m
            v = scale * 10.0 ** rng.uniform(-4, 1, size=m)
            v[rng.random(m) < 0.3] = 0.0
            vals.append([float(f"{x:.6g}") for x in v])
        out[name] = tuple(vals)
    return out


@pytest.mark.parametrize("name", sorted(n for n, v in SAMPLED.items() if v != "unstable"))
def test_sampled_stable_stays_bounded_under_random_passive_terminations(name: str) -> None:
    scn = load_scenario(name)
    system = build(scn, [])
    rng = np.random.default_rng(12)
    lin: dict = {}
    radii = []
    for i in range(20):
        sets = msd_sets(system, _random_msd(rng, system))
        variant = build(scn, sets, lin)
        plan = compile_plan(variant)
        rho = float(np.max(np.abs(np.linalg.eigvals(LinearStep(plan).matrix()))))
        radii.append(rho)
        if i < 2:
            short = build(scn, sets + ["duration=2.0"], lin)
            res = Simulation(short).run()
            assert res.status == "completed"
    assert max(radii) <= 1 + 1e-9


@pytest.mark.parametrize("name", sorted(n for n, v in SAMPLED.items() if v == "unstable"))
def test_sampled_unstable_grows_under_its_witness_at_the_predicted_rate(bundled_gate, name: str) -> None:
    disc = bundled_gate(name).discrete
    w = disc.witness
    assert w is not None and w.verified and w.rho_plan > 1
    system = build(load_scenario(name), [])
    sim = simulate_mode(system, w) if name in SLOW else simulate_witness(system, w)
    assert sim["measured"] is not None and sim["measured"] > 0, sim["detail"]
    assert abs(sim["relative_error"]) <= 0.02, sim["detail"]
    if name in SLOW:  # a real run of the whole growth it was asked for, not a few steps
        assert sim["growth"] >= 1.0099 and sim["steps"] * system.scenario.dt >= 100.0


@pytest.mark.parametrize(("name", "sets"), sorted(FIXES.items()))
def test_each_refused_scenario_has_a_fix_that_passes(bundled_gate, name: str, sets: tuple[str, ...]) -> None:
    assert not bundled_gate(name).passes
    chk = check(load(name, list(sets)))
    assert chk.passes, chk.reason
    assert chk.gate.sampled_verdict in ("stable", "marginal")


def test_the_nearby_slower_rate_refuses_what_the_fix_passes() -> None:
    # dual-user-experiment at 2 kHz passes; halfway back to 1 kHz (1.6 ms ... ) the sampled test
    # finds the boundary between them: at 0.0007 s a force source on the yaw ports grows
    system = build(load_scenario("dual-user-experiment"), ["dt=0.0007"])
    v = sampled_verdict(system)
    assert v.verdict == "unstable" and v.witness is not None and v.witness.verified


@pytest.mark.parametrize(
    "sets",
    [
        ["duration=0.3"],  # a shorter run grows less: the 1 % tolerance passed it
        [  # damping inside the terminations hid the growth the own-loop check saw
            'ports.h1.termination={type="msd", b=1.0}',
            'ports.h2.termination={type="msd", b=1.0}',
            'ports.h3.termination={type="msd", b=1.0}',
        ],
    ],
)
def test_the_issues_false_passes_are_refused(sets: list[str]) -> None:
    chk = check(load("triple-user-ve", sets))
    assert not chk.passes
    w = chk.gate.discrete.witness
    assert w is not None and w.verified and w.rho_plan > 1
