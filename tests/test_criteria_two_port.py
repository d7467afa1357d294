"""Llewellyn (absolute stability) and Raisbeck (passivity) on two-ports whose answers are known."""

from __future__ import annotations

from decimal import Decimal, localcontext

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.criteria import llewellyn, llewellyn_eps, nport_passivity, raisbeck
from analysis.laurent import residue_matrix
from analysis.network import NPort

finite = st.floats(-10.0, 10.0, allow_nan=False)
coef = st.floats(-2.0, 2.0).map(lambda v: round(v, 4))  # no subnormal noise in the coefficients


def pd(mass, kv, kp) -> NPort:
    """``Z = M s + K_v + K_p / s`` from 2x2 matrices."""
    m, v, p = (np.asarray(x, float) for x in (mass, kv, kp))
    return NPort.from_rational(
        [[([m[i, j], v[i, j], p[i, j]], [1.0, 0.0]) for j in range(2)] for i in range(2)]
    )


def llewellyn_holds(m: np.ndarray, eps: Decimal) -> bool:
    """Llewellyn's frequency inequalities for ``m - eps I``, as printed, in 50-digit arithmetic."""
    r11, r22 = Decimal(m[0, 0].real) - eps, Decimal(m[1, 1].real) - eps
    p = m[0, 1] * m[1, 0]  # the product is formed in floating point: the reference starts from it
    re, im = Decimal(p.real), Decimal(p.imag)
    return r11 >= 0 and r22 >= 0 and 2 * r11 * r22 - re - (re * re + im * im).sqrt() >= 0


@settings(max_examples=60, deadline=None)
@given(st.lists(finite, min_size=8, max_size=8))
def test_eps_is_the_largest_damping_that_keeps_llewellyn(x):
    """eps(omega) = max{eps : Llewellyn holds for Z - eps I}, found here by bisection."""
    m = np.array([[x[0] + 1j * x[1], x[2] + 1j * x[3]], [x[4] + 1j * x[5], x[6] + 1j * x[7]]])
    with localcontext() as ctx:
        ctx.prec = 50
        lo, hi = Decimal(-100), Decimal(100)  # Llewellyn holds for eps = -100 and fails for eps = 100
        assert llewellyn_holds(m, lo) and not llewellyn_holds(m, hi)
        for _ in range(120):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if llewellyn_holds(m, mid) else (lo, mid)
        ref = float(lo)
    assert llewellyn_eps(m) == pytest.approx(ref, abs=1e-12 * (1 + np.abs(m).max()))


def test_reciprocal_rlc_tee_has_margin_min_resistance():
    # T-network: series R1 + L1 s and R2 + L2 s, shunt capacitor 1/(C s), C = 1/4
    net = NPort.from_rational(
        [[([1, 0.5, 4], [1, 0]), ([4], [1, 0])], [([4], [1, 0]), ([2, 0.8, 4], [1, 0])]]
    )
    for crit in (llewellyn, raisbeck, nport_passivity):
        r = crit(net)
        assert r.holds and r.margin == pytest.approx(0.5, rel=1e-9)
    assert llewellyn(net).verdict == "stable" and raisbeck(net).verdict == "passive"


def test_unilateral_amplifier_is_stable_but_not_passive():
    rin, rout, g = 2.0, 3.0, 50.0
    net = NPort.from_rational([[rin, 0.0], [g, rout]])
    r = llewellyn(net)
    assert r.verdict == "stable" and r.margin == pytest.approx(min(rin, rout))
    r = raisbeck(net)
    assert r.verdict == "not_passive" and r.failed.startswith("3") and "(7)" in r.failed
    # He Z = [[2, 25], [25, 3]]: smallest eigenvalue 2.5 - sqrt(0.25 + 625)
    assert r.margin == pytest.approx(2.5 - np.sqrt(0.25 + 625.0))


def test_shunt_capacitor_is_marginal_and_passive():
    """Z = [[1, 1], [1, 1]] / s: lossless, reciprocal, residue PSD and singular."""
    net = pd(np.zeros((2, 2)), np.zeros((2, 2)), np.ones((2, 2)))
    r = llewellyn(net)
    assert r.verdict == "marginal" and r.margin == 0.0
    assert raisbeck(net).verdict == "passive" and nport_passivity(net).verdict == "passive"
    # The residue form k11 k22 - Re(k12 k21) >= |k12 k21| sometimes quoted would reject it.
    k = residue_matrix(net.rational, 0)
    assert k[0, 0] * k[1, 1] - (k[0, 1] * k[1, 0]).real < abs(k[0, 1] * k[1, 0])


def _rhp_roots_with_inductors(k: np.ndarray, l1: float, l2: float) -> np.ndarray:
    """Roots of s^2 det(K/s + diag(L1, L2) s) = det(K + diag(L1, L2) s^2), independently of the criteria."""
    # (k11 + L1 s^2)(k22 + L2 s^2) - k12 k21 as a polynomial in s
    poly = np.polymul([l1, 0, k[0, 0]], [l2, 0, k[1, 1]])
    poly = np.polysub(poly, [k[0, 1] * k[1, 0]])
    r = np.roots(poly)
    return r[r.real > 1e-9]


def test_reciprocal_indefinite_residue_is_unstable():
    k = np.array([[1.0, 2.0], [2.0, 1.0]])
    net = pd(np.zeros((2, 2)), np.zeros((2, 2)), k)
    r = llewellyn(net)
    assert r.verdict == "unstable" and r.failed == "2" and r.omega == 0.0 and r.margin == -np.inf
    # the frequency inequalities alone hold (Re P + |P| = 0): only the residue condition catches it
    assert r.extra["frequency_margin"] == 0.0
    assert _rhp_roots_with_inductors(k, 1.0, 1.0).size  # passive inductors destabilize it
    assert raisbeck(net).failed == "2"


def test_gyrator_residue_is_unstable():
    k = np.array([[1.0, 2.0], [-2.0, 1.0]])
    net = pd(np.zeros((2, 2)), np.zeros((2, 2)), k)
    assert llewellyn(net).verdict == "unstable"
    assert _rhp_roots_with_inductors(k, 1.0, 1.0).size


def test_gyrator_with_resistors_is_passive():
    net = NPort.from_rational([[1.0, -5.0], [5.0, 2.0]])
    assert llewellyn(net).margin == pytest.approx(1.0) and raisbeck(net).margin == pytest.approx(1.0)


def test_llewellyn_boundary_flips_verdict():
    """Resistive two-port [[R1, a], [c, R2]], a c > 0: absolutely stable iff a c <= R1 R2."""
    r1, r2, c = 1.5, 0.8, 2.0
    a_star = r1 * r2 / c
    below = llewellyn(NPort.from_rational([[r1, a_star * (1 - 1e-6)], [c, r2]]))
    above = llewellyn(NPort.from_rational([[r1, a_star * (1 + 1e-6)], [c, r2]]))
    assert below.holds and not above.holds
    assert above.failed == "3: 2 Re p11 Re p22 - Re(p12 p21) - |p12 p21| >= 0"


def test_raisbeck_boundary_flips_verdict():
    """Z = [[1 + s + 4/s, a + 3/s], [0.5 + 3/s, 1 + 2 s + 4/s]]: 4 r11 r22 = (r12 + r21)^2 at a = 1.5."""

    def net(a: float) -> NPort:
        return pd(np.diag([1.0, 2.0]), [[1.0, a], [0.5, 1.0]], [[4.0, 3.0], [3.0, 4.0]])

    for crit in (raisbeck, nport_passivity):
        assert crit(net(1.5 * (1 - 1e-6))).holds
        assert not crit(net(1.5 * (1 + 1e-6))).holds


def _random_two_port(x: list[float], kind: int) -> NPort:
    rr = np.array(x[0:4]).reshape(2, 2)
    la = np.array(x[4:8]).reshape(2, 2)
    ka = np.array(x[8:12]).reshape(2, 2)
    if kind == 0:  # symmetric PSD mass and stiffness: C decides
        return pd(la @ la.T, rr, ka @ ka.T)
    if kind == 1:  # stiffness with a skew part: B decides
        return pd(la @ la.T, rr, ka @ ka.T + 0.5 * (ka - ka.T))
    lead = np.where(np.eye(2, dtype=bool), 1.0, 0.25 * la)
    proper = [
        [([lead[i, j], rr[i, j] + 3.0 * (i == j)], [1.0, abs(ka[i, j]) + 0.5]) for j in range(2)]
        for i in range(2)
    ]
    return NPort.from_rational(proper)


@settings(max_examples=40, deadline=None)
@given(st.lists(coef, min_size=12, max_size=12), st.integers(0, 2))
def test_raisbeck_agrees_with_nport_passivity(x, kind):
    net = _random_two_port(x, kind)
    a, b = raisbeck(net), nport_passivity(net)
    assert a.holds == b.holds
    assert (a.failed is None) == (b.failed is None)
    if a.failed == "2" or b.failed in ("A", "B"):
        assert a.failed == "2" and b.failed in ("A", "B")
    elif a.margin != 0.0 and b.margin != 0.0:
        assert a.margin == pytest.approx(b.margin, rel=1e-6, abs=1e-9)


@pytest.mark.parametrize(
    ("d", "mismatch", "expected"),
    [
        (np.diag([0.5, 1.0]), 0.0, True),
        (np.diag([0.5, 1.0]), 10.0, False),
        (np.diag([-0.2, 1.0]), 0.0, False),
    ],
)
def test_agrees_with_control_ispassive(d, mismatch, expected):
    """Z = B^T (sI - A)^-1 B + D with A = A^T < 0 is positive real when D >= 0; skewing C breaks it."""
    a = np.array([[-1.0, 0.3, 0.0], [0.3, -2.0, 0.5], [0.0, 0.5, -0.7]])
    b = np.array([[1.0, 0.0], [0.4, 1.0], [0.0, 0.6]])
    c = b.T + mismatch * np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    sys = control.ss(a, b, c, d)
    assert bool(control.ispassive(sys)) is expected
    net = NPort.from_control(sys)
    for crit in (raisbeck, nport_passivity):
        assert crit(net).holds is expected


def test_port_structure_checked():
    three = NPort.from_rational([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    block = NPort.from_rational([[1.0, 0.0], [0.0, 1.0]], ports=[2])
    for crit in (llewellyn, raisbeck):
        for net in (three, block):
            r = crit(net)
            assert not r.applicable and r.holds is None and r.verdict == "not_applicable"
