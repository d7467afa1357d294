"""The zero decision of the damping margin next to a lossless pole: the rounding allowance grows with
the pole condition ``kappa(w) = |p| / |jw - p|`` (analysis.network.NPort.pole_condition), so that
paper 000's lossless mesh (ERRATA: marginal) is marginal wherever the grid meets its poles, while a
genuine loss of a few times the zero tolerance is still found."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.criteria.passivity import nport_passivity
from analysis.exact import absolute_stability, analysis_grid
from analysis.network import NPort, RationalMatrix
from teleop.scenario import load_scenario
from teleop.system import build_system


@pytest.fixture(scope="module")
def mesh() -> NPort:
    """The triple-user-ve teleoperator as the gate builds it (values from the law's realization)."""
    return build_system(load_scenario("triple-user-ve")).teleoperator


def test_pole_condition_is_the_inverse_relative_distance_to_the_nearest_pole() -> None:
    # 1 / (s^2 + 25): poles +-5j; at w = 5 (1 + d) the near pole gives 1 / d, the far one 5 / |5 (2 + d)|
    net = NPort.from_rational([[([1.0], [1.0, 0.0, 25.0])]])
    d = np.array([1e-8, 1e-5, 1e-2])
    np.testing.assert_allclose(net.pole_condition(5.0 * (1 + d)), 1 / d, rtol=1e-7)
    np.testing.assert_allclose(net.pole_condition(np.array([0.5, 500.0])), [5 / 4.5, 1.0])


def test_lossless_mesh_stays_marginal_wherever_the_grid_meets_its_double_pole(mesh: NPort) -> None:
    """Paper 000's lossless mesh (errata: marginal), as the gate builds it. Its impedance has simple
    poles at +-27.0647j (a double root of the entries' common denominator); the default grid has
    points at relative distance 1e-6 decade (2.3e-6) from them, where |Z| = 2.6e6 (4000 times its
    typical size) and the Hermitian part of the computed Z is rounding of up to 7e-7 N s/m (~0.01
    eps |Z| / 2.3e-6), above the zero tolerance 1e-9 * 608 = 6.1e-7 N s/m. Which rounding a grid
    point meets decided the verdict (marginal or inconclusive) before the allowance grew with the
    pole condition; here 16 more points, a few ulps apart at relative distances 1e-6 and 2.3e-6 on
    either side, sample that rounding (few enough to leave the median size of Z as it was)."""
    net = mesh
    assert absolute_stability(net, margin_only=True).verdict == "marginal"
    w0 = 27.0647372054491
    ulps = 1 + np.arange(4) * 2.0**-48
    near = np.concatenate([w0 * (1 + d) * ulps for d in (-2.3e-6, -1e-6, 1e-6, 2.3e-6)])
    grid = np.unique(np.concatenate([analysis_grid(net), near]))
    res = absolute_stability(net, grid=grid, margin_only=True)
    assert res.verdict == "marginal" and res.damping_margin == 0.0


def test_pole_condition_does_not_hide_a_small_genuine_loss(mesh: NPort) -> None:
    """The same mesh with 3e-6 N s/m of negative damping at every DOF (values: the gate's own minus
    3e-6 I; entries: num - 3e-6 den): the margin is -3e-6 at every frequency, 5 times the zero
    tolerance, and the allowance next to the poles (up to 2.5e-4 N s/m there) must not take it for
    rounding: the decision rests on the samples away from them."""
    delta = 3e-6
    net = mesh
    rm = net.rational
    lossy = NPort(
        form="impedance",
        ports=net.ports,
        evaluator=lambda s: net(s) - delta * np.eye(3),
        rational=RationalMatrix(rm.num - delta * np.eye(3)[:, :, None] * rm.den, rm.den, rm.delay),
    )
    res = absolute_stability(lossy, margin_only=True)
    assert res.verdict == "inconclusive"  # margin_only: a negative margin without the witness search
    np.testing.assert_allclose(res.damping_margin, -delta, rtol=0.05)


def test_passivity_of_the_lossless_mesh_does_not_depend_on_where_the_grid_meets_its_poles(
    mesh: NPort,
) -> None:
    """Condition C of the passivity test (He Z >= 0 over frequency) on the same points: its noise floor
    1e-12 ||Z|| was exceeded next to the poles (-1.8e-5 N s/m at 4.8e-7 relative from j27.0647, where
    ||Z|| = 1.2e7: the tolerance was 1.25e-5), so the errata's 'passive' hung on the grid too. A
    loss of 3e-6 N s/m at every DOF is still found."""
    w0 = 27.0647372054491
    ulps = 1 + np.arange(4) * 2.0**-48
    near = np.concatenate([w0 * (1 + d) * ulps for d in (-2.3e-6, -4.8e-7, 4.8e-7, 2.3e-6)])
    grid = np.unique(np.concatenate([analysis_grid(mesh), near]))
    res = nport_passivity(mesh, grid=grid)
    assert res.verdict == "passive" and res.margin == 0.0
    delta = 3e-6
    lossy = NPort(
        form="impedance",
        ports=mesh.ports,
        evaluator=lambda s: mesh(s) - delta * np.eye(3),
        rational=RationalMatrix(
            mesh.rational.num - delta * np.eye(3)[:, :, None] * mesh.rational.den,
            mesh.rational.den,
            mesh.rational.delay,
        ),
    )
    res = nport_passivity(lossy, grid=analysis_grid(lossy))
    assert res.verdict == "not_passive" and res.failed == "C"
    assert res.margin <= -0.9 * delta


@pytest.mark.parametrize("name", ["triple-user-ve", "triple-user-ve-b"])
def test_the_gate_calls_both_lossless_meshes_marginal_and_passive(bundled_gate, name: str) -> None:
    """ERRATA (paper 000): the physical system is lossless for every positive parameter set, hence
    passive and marginally (absolutely) stable; Table 1 (A) and (B) alike."""
    rep = bundled_gate(name)
    assert rep.verdict == "marginal" and rep.damping_margin == 0.0
    assert rep.passive and rep.analysis.passivity.verdict == "passive"
