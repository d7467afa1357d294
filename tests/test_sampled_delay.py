"""The sampled n-port test of a delayed PEB (one state per sample of delay, tens of them).

Its exact entries have one pole per sample of delay; their zero-pole-gain products overflowed far
from the roots, the Hermitian part became NaN and ``eigvalsh`` raised ``LinAlgError`` out of the gate
(``teleop check`` of the compare's ``delayed-peb``: exit 1). The margins are checked against the
continuous PEB's ``Bd + 1.5 Kv - Kp T / 2`` (zero at its critical delay ``T* = 2 (Bd + 1.5 Kv) / Kp``),
with the loop as simulated delayed by 1.5 samples more (one of computation, half of the hold).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from teleop.scenario import load_scenario
from teleop.sim.sampled import nport_verdict
from teleop.system import build_system

KV, BD = 1.0, 1.0


def _verdict(kp: float, delay: float):
    gains = [f"controller.Kp=[{kp},{kp},{kp}]", f"controller.Kv=[{KV},{KV},{KV}]"]
    ov = [*gains, f"controller.Bd=[{BD},{BD},{BD}]", f"controller.delay={delay}", "duration=1"]
    system = build_system(load_scenario("dual-user-peb", ov))
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow, no NaN on the way
        return nport_verdict(system).analysis, system.scenario.dt


@pytest.mark.parametrize(
    ("kp", "delay", "verdict"),
    [
        (100.0, 0.01, "stable"),  # T* = 0.05 s: inside (raised LinAlgError before)
        (400.0, 0.02, "unstable"),  # T* = 0.0125 s: beyond it
    ],
)
def test_delayed_peb_sampled_margin(kp: float, delay: float, verdict: str) -> None:
    ana, dt = _verdict(kp, delay)
    expected = BD + 1.5 * KV - kp * (delay + 1.5 * dt) / 2
    assert ana.verdict == verdict
    assert np.isfinite(ana.damping_margin)
    assert ana.damping_margin == pytest.approx(expected, abs=0.02 * abs(expected))
