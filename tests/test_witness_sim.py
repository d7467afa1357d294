"""The analysis's witness, simulated: the passive terminations it names make the simulated run diverge
at the rate of the right-half-plane pole it reports (paper 002's designs, which the paper calls stable /
potentially unstable)."""

from __future__ import annotations

import json

import numpy as np
import pytest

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
def test_witness_terminations_make_the_simulation_diverge(bundled_gate, name: str) -> None:
    system = build_system(load_scenario(name))
    witness = bundled_gate(name).analysis.exact.witness
    assert witness is not None and witness.verified
    pole = witness.to_json()["pole"]["re"]
    assert pole > 0
    sets = [
        f"ports.{p}.termination={_toml(t)}"
        for p, t in zip(system.port_names, witness.to_json()["terminations"], strict=True)
    ]
    # tiny inputs keep the run in the linear regime while the unstable mode grows out of them
    sets += ["ports.m1.input.amplitude=[1e-6]", "ports.m2.input.amplitude=[1e-6, 1e-6]", "duration=15"]
    sets += ["bounds.max_abs_position=0.1"]
    res = Simulation(build_system(load_scenario(name, sets))).run()
    assert res.diverged
    x = np.abs(res.position[: res.steps]).max(axis=1)
    t = res.time[: res.steps]
    grown = (x > 1e-4) & (x < 1e-2)  # past the forced response, before the bound
    rate = np.polyfit(t[grown], np.log(x[grown]), 1)[0]
    assert rate == pytest.approx(pole, rel=0.01)
