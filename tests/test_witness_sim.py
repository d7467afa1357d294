"""The analysis's witness, simulated: the passive terminations it names make the simulated run diverge
at the rate of the right-half-plane pole it reports (paper 002's designs, which the paper calls stable /
potentially unstable)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleop.gate import evaluate_gate
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import build_system


def _toml(entries: list[list[dict]]) -> str:
    rows = ", ".join(
        "[" + ", ".join(f"{{num = {json.dumps(e['num'])}, den = {json.dumps(e['den'])}}}" for e in row) + "]"
        for row in entries
    )
    return f'{{type = "tf", entries = [{rows}]}}'


@pytest.mark.parametrize("name", ["two-handed-3dof", "two-handed-3dof-b"])
def test_witness_terminations_make_the_simulation_diverge(name: str) -> None:
    system = build_system(load_scenario(name))
    witness = evaluate_gate(system).analysis.exact.witness
    assert witness is not None and witness.verified
    pole = witness.to_json()["pole"]["re"]
    assert pole > 0
    sets = [
        f"ports.{p}.termination={_toml(t)}"
        for p, t in zip(system.port_names, witness.to_json()["terminations"], strict=True)
    ]
    scn = load_scenario(
        name, sets + ["duration=12", "bounds.max_abs_position=1e6", "bounds.max_abs_energy=1e12"]
    )
    res = Simulation(build_system(scn)).run()
    x = np.abs(res.position[: res.steps]).max(axis=1)
    assert res.diverged or x[-1] > 1e3 * max(x[: res.steps // 4].max(), 1e-12)
    # growth rate of the simulated amplitude over its last seconds = the witness pole's real part
    t = res.time[: res.steps]
    late = (t > t[-1] - 3.0) & (x > 0)
    rate = np.polyfit(t[late], np.log(x[late]), 1)[0]
    assert rate == pytest.approx(pole, rel=0.05)
