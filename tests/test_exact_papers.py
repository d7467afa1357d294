"""The three papers' designs through the exact test, against the verdicts of ``ERRATA.md``.

The impedance matrices come from ``tests/paper_cases.py`` (written out by hand from the papers'
equations). Independent references: the ERRATA verdicts (derived symbolically by the lead), the
closed loop of ``M s^2 + (K_v + I) s + K_p`` by a companion linearization, and the static
three-port's eigenvalues by hand.
"""

from __future__ import annotations

import numpy as np
import paper_cases as pc
import pytest

from analysis.exact import absolute_stability


@pytest.mark.parametrize("table", ["A", "B"])
def test_paper000_mass_spring_mesh_is_lossless_marginal(table: str) -> None:
    res = absolute_stability(pc.trilateral_mesh(table))
    assert res.verdict == "marginal"  # passive and lossless: no damping margin (ERRATA 000)
    assert res.damping_margin == 0.0
    assert res.mu_peak == pytest.approx(1.0, abs=1e-9)
    assert res.terminated_stable


def test_paper000_static_resistive_counterexample() -> None:
    # Z = 2.2 I - J (diagonal 1.2, couplings -1), symmetric: eigenvalues 2.2, 2.2, -0.8
    res = absolute_stability(pc.resistive_three_port())
    assert res.verdict == "unstable"
    assert res.damping_margin == pytest.approx(-0.8, abs=1e-12)
    # S eigenvalues (z - 1)/(z + 1): 0.375 (twice) and -9; S is symmetric (normal): mu = 9
    assert res.mu_peak == pytest.approx(9.0, rel=1e-9)
    assert res.witness is not None and res.witness.verified


@pytest.mark.parametrize(
    ("kp", "kv", "verdict"),
    [
        ((5.0, 5.0, 5.0), (10.0, 10.0, 10.0), "marginal"),  # Table 1 (A): passive, free common mode
        ((6.0, 6.0, 6.0), (8.0, 8.0, 8.0), "marginal"),  # Table 2
        ((5.0, 100.0, 5.0), (10.0, 200.0, 10.0), "marginal"),  # K_v = tau K_p: absolutely stable, not passive
        ((5.0, 100.0, 5.0), (10.0, 10.0, 10.0), "unstable"),  # Table 1 (B)
    ],
)
def test_paper001_dual_user_peb(kp, kv, verdict: str) -> None:
    res = absolute_stability(pc.dual_user_peb(kp=kp, kv=kv))
    assert res.verdict == verdict
    assert res.terminated_stable
    if verdict == "unstable":
        assert res.damping_margin < 0 and res.mu_peak > 1
        assert res.witness.verified and res.witness.pole.real > 0
    else:
        assert res.damping_margin == 0.0 and res.mu_peak == pytest.approx(1.0, abs=1e-9)


def _unit_damper_poles_002(gains: dict) -> np.ndarray:
    """Roots of det(M s^2 + (K_v + I) s + K_p) by the companion linearization."""
    net = pc.two_handed_3dof(gains)
    num = net.rational.num  # (6, 6, 3): [M, K_v, K_p] per entry over the common denominator s
    m, kv, kp = num[..., 0], num[..., 1] + np.eye(6), num[..., 2]
    comp = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(m, kp), -np.linalg.solve(m, kv)]])
    return np.linalg.eigvals(comp)


@pytest.mark.parametrize(
    ("changes", "verdict"),
    [
        ({}, "unstable"),  # the design the paper calls stable diverges even with unit dampers
        ({"psxz": 0.0, "vsxz": 0.0}, "marginal"),  # without the slave's local x-z coupling
        ({"pmyz": 300.0, "pmzy": 300.0, "p4yz": 300.0}, "unstable"),  # k_pmyz = 300
    ],
)
def test_paper002_two_handed_3dof(changes: dict, verdict: str) -> None:
    gains = pc.table002(**changes)
    res = absolute_stability(pc.two_handed_3dof(gains))
    assert res.verdict == verdict
    ref = _unit_damper_poles_002(gains)
    assert res.terminated_stable == bool(np.max(ref.real) <= 1e-9)
    if not res.terminated_stable:
        assert res.witness.kind == "unit_dampers"
        assert min(abs(res.witness.pole - r) for r in ref) < 1e-7 * max(1.0, abs(res.witness.pole))
        assert res.terminated_poles_max_real == pytest.approx(np.max(ref.real), rel=1e-7)
