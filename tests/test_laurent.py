"""Poles, residues and Laurent expansions (analysis.laurent) against hand-derived values."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from analysis import laurent as L
from analysis.network import RationalMatrix


def entries(*rows):
    return RationalMatrix.from_entries([list(r) for r in rows])


def test_hand_residues_orders_and_cancellation():
    # f00 = (s + 2)/(s (s + 1)): residue 2 at 0;  f01 = 1/(s (s^2 + 1)): residue 1 at 0, -1/2 at j
    # f10 = (s^2 + 1)/(s^2 + 1)^2 = 1/(s^2 + 1): double pole cancelled to simple, residue -j/2 at j
    # f11 = (2 s^2 + 3 s + 1)/(s + 1) = 2 s + 1: the pole at -1 cancels completely
    rm = entries(
        [([1, 2], [1, 1, 0]), ([1], [1, 0, 1, 0])],
        [([1, 0, 1], [1, 0, 2, 0, 1]), ([2, 3, 1], [1, 1])],
    )
    np.testing.assert_allclose(L.imaginary_axis_poles(rm), [-1j, 0, 1j], atol=1e-12)
    np.testing.assert_allclose(L.residue_matrix(rm, 0), [[2, 1], [0, 0]], atol=1e-12)
    np.testing.assert_allclose(L.residue_matrix(rm, 1j), [[0, -0.5], [-0.5j, 0]], atol=1e-9)
    np.testing.assert_array_equal(L.pole_orders(rm, -1), [[1, 0], [0, 0]])
    np.testing.assert_array_equal(L.pole_orders(rm, 1j), [[0, 1], [1, 0]])
    k, higher = L.residue_at_infinity(rm)
    np.testing.assert_allclose(k, [[0, 0], [0, 2]], atol=1e-12)
    assert not higher
    red = L.reduce(rm)
    assert red.rhp_poles().size == 0
    assert np.all(red.entries[1][1].poles.size == 0)  # (s + 1) cancelled


def test_laurent_at_zero_matches_hand_series():
    # (s + 2)/(s (s + 1)) = 2/s - 1 + s - s^2 + ...;  1/(s (1 + s^2)) = 1/s - s + s^3 ...
    rm = entries(
        [([1, 2], [1, 1, 0]), ([1], [1, 0, 1, 0])], [([1, 0, 1], [1, 0, 2, 0, 1]), ([2, 3, 1], [1, 1])]
    )
    lowest, c = L.laurent_at_zero(rm, 2)
    assert lowest == -1
    np.testing.assert_allclose(c[:, 0, 0], [2, -1, 1, -1], atol=1e-12)
    np.testing.assert_allclose(c[:, 0, 1], [1, 0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(c[:, 1, 0], [0, 1, 0, -1], atol=1e-12)
    np.testing.assert_allclose(c[:, 1, 1], [0, 1, 2, 0], atol=1e-12)


def test_double_pole_is_flagged_and_improper_growth_reported():
    rm = entries([([1], [1, 0, 0]), 0], [0, ([1, 0, 0, 1], [1, 1])])
    assert L.pole_orders(rm, 0)[0, 0] == 2
    with pytest.raises(L.LaurentError, match="order 2"):
        L.residue_matrix(rm, 0)
    _, higher = L.residue_at_infinity(rm)
    assert higher  # s^3 / (s + 1) grows like s^2


def test_common_denominator_with_repeated_axis_roots():
    # (s + 1)(s^2 + 4) / (s (s^2 + 4)^2) = (s + 1)/(s (s^2 + 4)): residue at 2j is (1 + 2j)/(2j * 4j)
    num = P.polymul([1, 1], [4, 0, 1])
    den = P.polymul([0, 1], P.polymul([4, 0, 1], [4, 0, 1]))
    rm = entries([(num[::-1], den[::-1])])
    assert L.pole_orders(rm, 2j)[0, 0] == 1
    np.testing.assert_allclose(L.residue_matrix(rm, 2j)[0, 0], (1 + 2j) / (2j * 4j), rtol=1e-7)
    np.testing.assert_allclose(L.residue_matrix(rm, 0)[0, 0], 1 / 4, rtol=1e-9)


def test_small_genuine_zero_is_not_merged_with_a_pole_at_the_origin():
    """(7.5e-4 s^2 + 1.25 s + 7.5e-4)/s: zeros -6e-4 and -1666.7 (7 decades apart), pole at 0."""
    rm = entries([([7.5e-4, 1.25, 7.5e-4], [1.0, 0.0])])
    assert L.pole_orders(rm, 0)[0, 0] == 1
    np.testing.assert_allclose(L.residue_matrix(rm, 0)[0, 0], 7.5e-4, rtol=1e-12)
    s = 1j * np.array([1e-8, 1e-3, 1.0, 1e4])
    np.testing.assert_allclose(L.reduce(rm)(s), rm(s), rtol=1e-12)


def test_rounding_split_double_pole_at_the_origin_is_one_double_pole():
    # s^2 (s + 1)(s + 2) with rounding noise in the two lowest coefficients
    den = np.polymul([1.0, 0.0, 0.0], [1.0, 3.0, 2.0]) + np.array([0, 0, 0, 1e-16, 1e-17])
    rm = entries([([1.0, 5.0], den)])
    assert L.pole_orders(rm, 0)[0, 0] == 2
    assert L.imaginary_axis_poles(rm).size == 1


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(0.2, 20.0), min_size=1, max_size=3, unique=True),
    st.lists(st.floats(-5.0, 5.0).filter(lambda x: abs(x) > 0.1), min_size=4, max_size=4),
    st.one_of(st.just(0.0), st.floats(0.01, 3.0), st.floats(-3.0, -0.01)),
    st.floats(0.1, 5.0),
)
def test_partial_fractions_recovered(freqs, res, const, damping):
    """f(s) = c + r0/s + sum_k (a_k s + b_k)/(s^2 + w_k^2) + 1/(s + damping): residues by construction."""
    w = np.array(freqs)
    if np.min(np.diff(np.sort(w)), initial=1.0) < 1e-2:
        return
    r0 = res[0]
    num, den = np.array([const]), np.array([1.0])

    def add(n2, d2):
        nonlocal num, den
        num = P.polyadd(P.polymul(num, d2), P.polymul(n2, den))
        den = P.polymul(den, d2)

    add([r0], [0, 1])
    expected = {0j: r0}
    for k, wk in enumerate(w):
        a, b = res[(k + 1) % 4], res[(k + 2) % 4]
        add([b, a], [wk**2, 0, 1])
        expected[1j * wk] = (a * 1j * wk + b) / (2j * wk)  # residue of (a s + b)/(s^2 + w^2) at j w
    add([1.0], [damping, 1])
    rm = entries([(num[::-1], den[::-1])])
    poles = L.imaginary_axis_poles(rm)
    upper = poles[poles.imag >= 0]
    np.testing.assert_allclose(np.sort_complex(upper), np.sort_complex(np.array(list(expected))), atol=1e-6)
    for p, r in expected.items():
        np.testing.assert_allclose(L.residue_matrix(rm, p)[0, 0], r, rtol=1e-6)
    red = L.reduce(rm)
    s = np.array([0.3 + 0.7j, -0.2 + 3.1j, 2.0])
    np.testing.assert_allclose(red(s), rm(s), rtol=1e-8)


def test_laurent_series_agrees_with_evaluation_near_zero():
    rm = entries([([3, 1, 2], [2, 5, 0]), ([1, 0], [1, 3, 1])], [([1], [1, 1]), ([2, 0, 0, 7], [1, 2, 0])])
    lowest, c = L.laurent_at_zero(rm, 5)
    s = np.array([1e-3, 2e-3j])
    approx = sum(c[k] * s[:, None, None] ** (lowest + k) for k in range(c.shape[0]))
    np.testing.assert_allclose(approx, rm(s), rtol=1e-6)


def test_statespace_conversion_matches_direct_solve():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4)) - 3 * np.eye(4)
    b, c, d = rng.normal(size=(4, 2)), rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    rm = L.from_statespace(a, b, c, d)
    s = np.array([0.5j, 2.0 + 1j])
    direct = np.array([c @ np.linalg.solve(sk * np.eye(4) - a, b) + d for sk in s])
    np.testing.assert_allclose(rm(s), direct, rtol=1e-9)
    np.testing.assert_allclose(
        np.sort_complex(L.reduce(rm).poles()[0]), np.sort_complex(np.linalg.eigvals(a)), rtol=1e-7
    )


def test_batch_and_delay_are_refused_where_undefined():
    rm = entries([{"num": [1], "den": [1, 0], "delay": 0.1}])
    with pytest.raises(L.LaurentError, match="delay"):
        L.residue_at_infinity(rm)
    # the residue at s = 0 carries exp(-0 T) = 1
    np.testing.assert_allclose(L.residue_matrix(rm, 0)[0, 0], 1.0)
    batch = RationalMatrix(np.ones((2, 1, 1, 1)), np.ones((2, 1, 1, 1)), np.zeros((2, 1, 1)))
    with pytest.raises(L.LaurentError, match="one parameter set"):
        L.reduce(batch)


def test_high_degree_entry_evaluates_without_overflow() -> None:
    """``(s^200 - 2^200) / (s^200 + 1)`` (200 poles, as a sampled delay line has one per sample):
    far from its roots the zero-pole-gain products overflow; the value is the closed form's."""
    num = np.zeros(201)
    num[0], num[-1] = 1.0, -(2.0**200)
    den = np.zeros(201)
    den[0], den[-1] = 1.0, 1.0
    red = L.ReducedMatrix(RationalMatrix(num[None, None], den[None, None], np.zeros((1, 1))))
    s = np.array([1e3j, 1e6j, -1e4])
    with np.errstate(all="raise"):
        got = red(s)[:, 0, 0]
    # s^200 = |s|^200 here (j^200 = 1), over 1e600: the value is 1 to far below rounding
    want = [1.0, 1.0, 1.0]
    np.testing.assert_allclose(got, want, rtol=1e-9)
