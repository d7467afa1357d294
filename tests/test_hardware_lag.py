"""The hardware basis with the motors' electrical lag (analysis.hardware.MotorLag): the per-sample energy
against a brute-force optimization of the hand's intersample motion, the limit t_e -> 0, and the
condition's boundary against the fine-step simulation of the continuous device with the lagged torque."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.hardware import MotorLag, electrical_lag, hardware_passivity
from analysis.linearize import linearize
from controllers.linear import LinearLaw, Term
from teleop.pipeline import build
from teleop.sim.hardware_basis import DeviceBlock, hardware_check, hardware_condition, law_position_transfer

T = 1e-3


@pytest.fixture(scope="module")
def yaw():
    return linearize("assets/phantom/phantom_1dof.xml", ["yaw"])


def wall_law(K: float, B: float) -> LinearLaw:
    return LinearLaw((1,), (Term.static((0,), (0,), kx=[[-K]], kv=[[-B]], name="wall"),))


def test_harvest_is_the_hands_best_intersample_motion() -> None:
    """Over one sample, min over v(s) of int v^T D v - v^T u(s) ds with int v = dx, the torque
    u = u_c + w e^{-s / t_e} per DOF: solved as a quadratic program on 4000 piecewise-constant
    velocities (KKT system), against the closed form dx^T D dx / T - u_mean^T dx - w^T Q w / 4."""
    rng = np.random.default_rng(3)
    D = np.array([[2.0e-3, 4.0e-4], [4.0e-4, 1.0e-3]])
    tau = np.array([1e-4, 3e-4])
    lag = MotorLag(tau, T)
    m = 4000
    h = T / m
    edges = h * np.arange(m + 1)
    for _ in range(3):
        dx, uc, w = rng.normal(size=2) * 1e-4, rng.normal(size=2), rng.normal(size=2)
        # the exact mean of each DOF's torque over each piece (what a constant velocity there sees)
        decay = tau * -np.diff(np.exp(-edges[:, None] / tau), axis=0) / h  # (m, 2)
        u = uc + w * decay
        # minimize h sum_j (v_j^T D v_j - u_j^T v_j) s.t. h sum_j v_j = dx: v_j = D^-1 (u_j + lam) / 2
        dinv = np.linalg.inv(D)
        lam = 2 * D @ dx / T - u.mean(axis=0)
        v = 0.5 * (u + lam) @ dinv.T
        assert h * v.sum(axis=0) == pytest.approx(dx, rel=1e-12)
        brute = h * float(np.einsum("ji,ik,jk->", v, D, v) - np.sum(u * v))
        a, beta = lag.coefficients
        mean = uc + beta * w
        q = dinv * lag.gram()
        closed = float(dx @ D @ dx / T - mean @ dx - w @ q @ w / 4)
        assert brute == pytest.approx(closed, rel=1e-6)
    # the coefficients are those of the simulator's exact lag step
    for i in range(2):
        assert (a[i], beta[i]) == electrical_lag(float(tau[i]), T)


def test_no_lag_is_the_zero_order_hold_and_a_short_one_tends_to_it(yaw) -> None:
    b = float(yaw.port_B[0, 0])
    h, _, _ = law_position_transfer(wall_law(0.9, 1e-4), T)
    base = hardware_passivity(h, T, [[b]])
    same = hardware_passivity(h, T, [[b]], lag=0.0)
    assert same.margin == base.margin and same.verdict == base.verdict
    near = hardware_passivity(h, T, [[b]], lag=1e-9)
    # the mean torque differs from the held one by O(t_e / T) of Phi (0.9 T / 2 + 1e-4 at Nyquist)
    assert abs(near.margin - base.margin) <= 4 * (1e-9 / T) * (0.9 * T / 2 + 1e-4)
    assert near.margin != base.margin
    # the harvest vanishes as t_e -> 0 like t_e^2 / T: at 1e-9 s it is ~1e-15 of D
    assert MotorLag(np.array([1e-9]), T).gram()[0, 0] == pytest.approx(1e-9 / 2 - 1e-18 / T, rel=1e-6)


def _k_max(b: float, B: float, tau: float) -> float:
    """The largest wall stiffness the lagged condition calls passive (bisection on its margin)."""
    lo, hi = 0.0, 4 * b / T
    for _ in range(50):
        K = (lo + hi) / 2
        h, _, _ = law_position_transfer(wall_law(K, B), T)
        if hardware_passivity(h, T, [[b]], lag=tau).margin >= 0:
            lo = K
        else:
            hi = K
    return lo


@pytest.mark.parametrize(("B", "tau"), [(0.0, 1e-4), (2e-4, 3e-4)])
def test_lagged_boundary_against_the_fine_step_rig(yaw, B: float, tau: float) -> None:
    """3 % past the lagged boundary the rig (MuJoCo at dt / 50, the torque through the lag, the hand's
    best intersample motion) draws the predicted power within 2 %; 3 % inside, passive. The lag moves
    the boundary both ways: a spring loses (the transient is harvested at slow cycles), a damped wall
    gains (the lag filters the damper's Nyquist cost)."""
    b = float(yaw.port_B[0, 0])
    blocks = [DeviceBlock(yaw, np.array([0]))]
    kmax = _k_max(b, B, tau)
    colgate = 2 * (b - abs(B)) / T
    assert (kmax < colgate) if B == 0 else (kmax > colgate)
    inside = hardware_condition(wall_law(0.97 * kmax, B), T, blocks, lag=tau)
    assert inside.verdict == "passive" and inside.witness is None
    past = hardware_condition(wall_law(1.03 * kmax, B), T, blocks, lag=tau)
    assert past.verdict == "not_passive"
    w = past.witness
    assert w.verified and w.power < 0
    assert w.measured == pytest.approx(w.power, rel=0.02)
    # and the lag-free condition puts the boundary elsewhere
    free = hardware_condition(wall_law(1.03 * kmax, B), T, blocks)
    assert free.margin != pytest.approx(past.margin, rel=1e-3)


def test_the_gate_takes_the_lag_where_the_scenario_switches_it_on() -> None:
    off = hardware_check(build("dual-user-experiment"), verify=False)
    on_sys = build("dual-user-experiment", ["hardware.electrical=true"])
    on = hardware_check(on_sys, verify=False)
    assert on.margin != pytest.approx(off.margin, rel=1e-6)
    assert "electrical lag" in on.detail and "electrical lag" not in off.detail
    lag = on.to_json()["electrical_lag"]  # per port DOF: the Phantoms' 0.1 ms, the Rehab's 0.3 ms
    assert sorted(set(lag)) == [1e-4, 3e-4] and "electrical_lag" not in off.to_json()


def test_zwidth_through_the_lag_is_the_boundary_of_the_general_condition(yaw) -> None:
    """``teleop zwidth --electrical``: K_max(B) from the per-frequency quadratic equals the bisection of
    the n-port condition's margin (hardware_passivity with the lag), and at t_e = 0 Colgate & Schenkel."""
    from teleop.zwidth import zwidth

    b = float(yaw.port_B[0, 0])
    bs = np.array([0.0, 1e-4, 2e-4, 3e-4])
    res = zwidth(
        "assets/phantom/phantom_1dof.xml", "yaw", T, b_range=(0.0, 3e-4, 4), lin=yaw, electrical=1e-4
    )
    for B, k in zip(bs, res.K_max, strict=True):
        assert k == pytest.approx(_k_max(b, float(B), 1e-4), rel=1e-9, abs=1e-12)
    assert res.published == {} and res.options["electrical"] == 1e-4
    none = zwidth(
        "assets/phantom/phantom_1dof.xml", "yaw", T, b_range=(0.0, 3e-4, 4), lin=yaw, electrical=0.0
    )
    np.testing.assert_allclose(none.K_max, 2 * (b - bs) / T, rtol=1e-9)
