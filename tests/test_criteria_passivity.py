"""n-port passivity (paper 001 Theorem 1, corrected) on eq. (50) and on networks known by hand."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_cases import dual_user_peb

from analysis.criteria import hermitian_min_eig, nport_passivity
from analysis.laurent import from_statespace, residue_matrix
from analysis.network import NetworkError, NPort, RationalMatrix

ALPHA_W = np.array([[1.0, -0.5, -0.5], [-0.5, 1.0, -0.5], [-0.5, -0.5, 1.0]])  # W of eq. (50), alpha = 1/2


def test_table1_a_is_passive_with_zero_margin():
    net = dual_user_peb()
    r = nport_passivity(net)
    assert r.verdict == "passive" and r.holds and r.extra["marginal"]
    assert r.margin == 0.0 and r.extra["min_eig"] == 0.0
    # by hand: He Z(j w) = Kv W (W symmetric here), singular (common mode) at every frequency
    he = 0.5 * (
        net.freqresp(np.array([0.1, 3.0, 40.0])) + np.conj(np.swapaxes(net.freqresp([0.1, 3.0, 40.0]), 1, 2))
    )
    np.testing.assert_allclose(he, np.broadcast_to(10.0 * ALPHA_W, he.shape), atol=1e-12)
    assert np.linalg.eigvalsh(10.0 * ALPHA_W)[0] == pytest.approx(0.0, abs=1e-12)


def test_table1_b_fails_the_residue_condition():
    r = nport_passivity(dual_user_peb(kp=(5.0, 100.0, 5.0)))
    assert r.verdict == "not_passive" and r.failed == "B" and r.omega == 0.0 and r.margin == -np.inf
    assert r.extra["min_eig"] < 0  # He Z also fails at low frequency (skew residue / (j w))
    # by hand: the residue at s = 0 is diag(Kp) W, with k12 = -2.5 and k21 = -50: not Hermitian
    k = np.diag([5.0, 100.0, 5.0]) @ ALPHA_W
    assert k[0, 1] != k[1, 0]


def test_table2_is_passive():
    r = nport_passivity(dual_user_peb(kp=(6.0, 6.0, 6.0), kv=(8.0, 8.0, 8.0)))
    assert r.verdict == "passive" and r.margin == 0.0


@settings(max_examples=30, deadline=None)
@given(st.floats(0.05, 0.95), st.floats(0.5, 50.0), st.floats(0.5, 50.0))
def test_erratum_56_pivot_of_the_residue(alpha, kpm1, kpm2):
    """(56) after dividing by k11 is (1 - a + a^2) K_pm2 (the paper prints (1 - a + a^2) K_pm1 K_pm2)."""
    k = residue_matrix(dual_user_peb(kp=(kpm1, kpm2, 3.0), alpha=alpha).rational, 0).real
    pivot = (k[0, 0] * k[1, 1] - k[0, 1] * k[1, 0]) / k[0, 0]
    assert pivot == pytest.approx((1 - alpha + alpha**2) * kpm2, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(
    st.floats(0.05, 0.95),
    st.lists(st.floats(0.5, 50.0), min_size=4, max_size=4),
    st.floats(0.05, 20.0),
)
def test_erratum_61_second_pivot_of_he_z(alpha, g, w):
    """Corrected (61): 4 Kvm1 x (second pivot of He Z) equals

    4 Kvm1 Kvm2 - (Kvm1 - a Kvm1 + a Kvm2)^2 - (Kpm1 - a Kpm1 - a Kpm2)^2 / w^2.
    """
    kpm1, kpm2, kvm1, kvm2 = g
    z = dual_user_peb(kp=(kpm1, kpm2, 2.0), kv=(kvm1, kvm2, 3.0), alpha=alpha).freqresp(np.array([w]))[0]
    he = 0.5 * (z + z.conj().T)
    pivot = he[1, 1] - abs(he[0, 1]) ** 2 / he[0, 0]
    a = alpha
    expected = 4 * kvm1 * kvm2 - (kvm1 - a * kvm1 + a * kvm2) ** 2 - (kpm1 - a * kpm1 - a * kpm2) ** 2 / w**2
    assert (4 * kvm1 * pivot).real == pytest.approx(expected, rel=1e-9, abs=1e-9 * 4 * kvm1 * kvm2)


gain = st.integers(1, 12).map(float)


@settings(max_examples=40, deadline=None)
@given(
    st.sampled_from([0.5, 0.25, 0.4, 0.7]),
    st.lists(gain, min_size=3, max_size=3),
    st.lists(gain, min_size=3, max_size=3),
    st.booleans(),
)
def test_condition_65_is_necessary_and_sufficient(alpha, kp, kv, force_65):
    """PEB dual-user system: passive iff Kpm1 = Kpm2 = Kps, Kvm1 = Kvm2 = Kvs, alpha = 1/2."""
    if force_65:
        alpha, kp, kv = 0.5, [kp[0]] * 3, [kv[0]] * 3
    holds_65 = alpha == 0.5 and len(set(kp)) == 1 and len(set(kv)) == 1
    r = nport_passivity(dual_user_peb(kp=kp, kv=kv, alpha=alpha))
    assert r.holds == holds_65
    if not holds_65:
        # why, by hand: the residue diag(Kp) W(alpha) is not symmetric, or sym(diag(Kv) W) is indefinite
        a = alpha
        w = np.array([[1.0, -(1 - a), -a], [-a, 1.0, -(1 - a)], [-a, -(1 - a), 1.0]])
        k, v = np.diag(kp) @ w, np.diag(kv) @ w
        assert not np.allclose(k, k.T) or np.linalg.eigvalsh(0.5 * (v + v.T))[0] < -1e-9


@pytest.mark.parametrize("which", [1, 2])
def test_boundary_65_flips_verdict(which):
    """Moving one position gain 1e-6 (relative) off (65) makes the residue non-Hermitian."""
    assert nport_passivity(dual_user_peb()).holds
    for f in (1 - 1e-6, 1 + 1e-6):
        kp = [5.0, 5.0, 5.0]
        kp[which] *= f
        r = nport_passivity(dual_user_peb(kp=kp))
        assert not r.holds and r.failed == "B"


def test_without_pole_information_only_c_is_checked():
    exact = dual_user_peb(kp=(5.0, 100.0, 5.0))
    call = NPort.from_callable(exact, 3)
    r = nport_passivity(call)
    assert r.failed == "C" and "only condition C" in r.detail and r.extra["checked"] == ["C"]
    w = np.logspace(-2, 2, 60)
    samples = NPort.from_samples(w, dual_user_peb().freqresp(w))
    r = nport_passivity(samples)
    assert r.verdict == "passive" and r.margin == 0.0 and "only condition C" in r.detail
    assert np.all(np.isin(r.omega, w))


def test_scattering_input_is_converted():
    bad = dual_user_peb(kp=(5.0, 100.0, 5.0)).to("scattering")
    assert nport_passivity(bad).verdict == "not_passive"
    good = NPort.from_rational([[([1.0, 2.0], [1.0, 1.0]), 0.5], [0.5, ([2.0, 1.0], [1.0, 3.0])]])
    margin = nport_passivity(good).margin
    assert margin > 0
    assert nport_passivity(good.to("scattering")).margin == pytest.approx(margin, rel=1e-6)


def test_delays():
    """Z = [[1, c e^(-sT)], [c e^(-sT), 1]]: He Z has eigenvalues 1 +- c |cos(w T)|, margin 1 - c."""
    for c, passive in ((0.5, True), (1.2, False)):
        e = {"num": [c], "den": [1.0], "delay": 0.3}
        r = nport_passivity(NPort.from_rational([[1.0, e], [e, 1.0]]))
        assert r.holds is passive
        assert r.margin == pytest.approx(1 - c, rel=1e-6)


def test_hand_pole_failures():
    r = nport_passivity(NPort.from_rational([[([1.0], [1.0, -1.0])]]))
    assert r.failed == "A" and "right half-plane" in r.detail
    r = nport_passivity(NPort.from_rational([[([1.0], [1.0, 0.0, 0.0])]]))
    assert r.failed == "B" and "order 2" in r.detail
    r = nport_passivity(NPort.from_rational([[([1.0, 0.0, 0.0], [1.0])]]))
    assert r.failed == "B" and "s=inf" in r.detail
    r = nport_passivity(
        NPort.from_rational([[([2.0, 0.0], [1.0, 0.0, 4.0])]])
    )  # 2s/(s^2+4): residues 1 at +-2j
    assert r.verdict == "passive" and r.margin == 0.0


def test_hermitian_min_eig_batched():
    rng = np.random.default_rng(0)
    m = rng.normal(size=(4, 5, 2, 2)) + 1j * rng.normal(size=(4, 5, 2, 2))
    got = hermitian_min_eig(m)
    r, x = m.real, m.imag
    off = ((r[..., 0, 1] + r[..., 1, 0]) ** 2 + (x[..., 0, 1] - x[..., 1, 0]) ** 2) / 4
    closed = (r[..., 0, 0] + r[..., 1, 1]) / 2 - np.sqrt((r[..., 0, 0] - r[..., 1, 1]) ** 2 / 4 + off)
    np.testing.assert_allclose(got, closed, rtol=1e-12, atol=1e-12)


def test_batched_network_is_refused():
    rm = RationalMatrix(np.ones((2, 1, 1, 1)), np.ones((2, 1, 1, 1)), np.zeros((2, 1, 1)))
    with pytest.raises(NetworkError, match="one parameter set"):
        nport_passivity(NPort.from_rational(rm))


def _two_masses(damper: float, rotate: bool):
    """Two masses (0.7, 1.3 kg), a spring (40 N/m) and a damper between them; forces in, velocities out."""
    import control

    m1, m2, k = 0.7, 1.3, 40.0
    a = np.array(
        [
            [0, 0, 1, 0],
            [0, 0, 0, 1],
            [-k / m1, k / m1, -damper / m1, damper / m1],
            [k / m2, -k / m2, damper / m2, -damper / m2],
        ]
    )
    b = np.array([[0, 0], [0, 0], [1 / m1, 0], [0, 1 / m2]])
    c = np.array([[0, 0, 1, 0], [0, 0, 0, 1]])
    if rotate:
        t = np.linalg.qr(np.random.default_rng(1).normal(size=(4, 4)))[0]
        a, b, c = t.T @ a @ t, t.T @ b, c @ t
    return control.ss(a, b, c, np.zeros((2, 2)))


@pytest.mark.parametrize("rotate", [False, True])
def test_state_space_admittance_with_rigid_body_mode(rotate):
    """Lossless (passive, zero margin); a negative damper makes the relative mode unstable (A).

    The free common mode is a double zero eigenvalue of A (split by rounding in a rotated
    realization) whose position part is unobservable: the admittance has a simple pole at 0 with
    residue [[1, 1], [1, 1]] / (m1 + m2) (the whole mass moving together).
    """
    sys = _two_masses(0.0, rotate)
    r = nport_passivity(NPort.from_control(sys, form="admittance"))
    assert r.verdict == "passive" and r.margin == 0.0
    k0 = residue_matrix(from_statespace(sys.A, sys.B, sys.C, sys.D), 0)
    np.testing.assert_allclose(k0, np.ones((2, 2)) / 2.0, rtol=1e-6)
    r = nport_passivity(NPort.from_control(_two_masses(-0.5, rotate), form="admittance"))
    assert r.failed == "A"
