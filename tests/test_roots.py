"""Roots of high-degree polynomials (analysis.polymatrix.roots, the one root finder of the analysis) and
what rests on them: entry poles and zeros, the reduced zero-pole-gain values, cancellation, and the
poles of paper 000's lossless mesh. References are built from roots known in closed form (``s^n - a^n``:
``a`` times the n-th roots of unity) or by hand, never from a second numerical root finder."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import laurent as L
from analysis import polymatrix
from analysis.network import RationalMatrix
from teleop.scenario import load_scenario
from teleop.system import build_system


def binomial(n: int, a: float, sign: float = -1.0) -> np.ndarray:
    """Coefficients of ``s^n + sign a^n`` (highest power first): exact in floating point for a = 2, 3."""
    c = np.zeros(n + 1)
    c[0], c[-1] = 1.0, sign * a**n
    return c


def binomial_roots(n: int, a: float, sign: float = -1.0) -> np.ndarray:
    """The roots of ``s^n + sign a^n`` in closed form: ``a exp(j (2k + (sign > 0)) pi / n)``."""
    k = np.arange(n)
    return a * np.exp(1j * np.pi * (2 * k + (sign > 0)) / n)


def matched_error(found: np.ndarray, want: np.ndarray) -> float:
    """Largest distance from a root to the nearest of the others, both ways (multisets of simple roots)."""
    d = np.abs(found[:, None] - want[None, :])
    assert found.size == want.size
    return float(max(d.min(axis=0).max(), d.min(axis=1).max()))


@pytest.mark.parametrize("n", [20, 64, 100, 200])
def test_roots_of_a_high_degree_binomial_lie_on_their_circle(n: int) -> None:
    c = binomial(n, 2.0)
    assert matched_error(polymatrix.roots(c), binomial_roots(n, 2.0)) < 1e-13
    if n >= 64:  # the defect this guards against: the companion matrix of c as given
        assert matched_error(np.roots(c).astype(complex), binomial_roots(n, 2.0)) > 1e-3


def test_exact_zero_roots_and_split_multiple_roots() -> None:
    # s^3 (s^2 + 4)^2 (s + 1): a triple root at 0 (trailing zeros: exact), a double pair on the axis
    c = np.polymul(np.polymul([1, 0, 0, 0], np.polymul([1, 0, 4], [1, 0, 4])), [1, 1])
    r = polymatrix.roots(c)
    assert np.count_nonzero(r == 0) == 3
    axis = r[np.abs(r.imag) > 1]
    # a double root's pieces from the companion matrix split off the axis by ~sqrt(eps); the mean does not
    np.testing.assert_allclose(np.sort_complex(axis), [-2j, -2j, 2j, 2j], atol=1e-14)
    assert np.max(np.abs(axis.real)) < 1e-14
    np.testing.assert_allclose(r[np.abs(r + 1) < 0.5], [-1.0], atol=1e-15)
    assert polymatrix.roots(np.array([0.0, 0.0, 3.0])).size == 0
    np.testing.assert_array_equal(polymatrix.roots(np.array([0.0, 2.0, 0.0])), [0j])


def test_small_roots_spread_over_sixteen_decades_keep_their_relative_accuracy() -> None:
    # the companion eigenvalues err by ~eps * 1e8 absolute: 4e-12 relative on the root 1e-8
    want = np.array([1e-8, 1e-4, 1.0, 1e4, 1e8])
    c = np.poly(want)
    r = np.sort(polymatrix.roots(c).real)
    np.testing.assert_allclose(r, want, rtol=1e-14)
    assert np.max(np.abs(np.sort(np.roots(c).real) - want) / want) > 1e-13  # what the polish removes


@pytest.fixture(scope="module")
def degree100() -> tuple[RationalMatrix, np.ndarray, np.ndarray]:
    """``f = (s^100 - 2^100) / (s^100 + 3^100)``, its zeros and its poles in closed form."""
    n = 100
    rm = RationalMatrix.from_entries([[(binomial(n, 2.0), binomial(n, 3.0, +1.0))]])
    return rm, binomial_roots(n, 2.0), binomial_roots(n, 3.0, +1.0)


def product_form(s: np.ndarray, zeros: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """``prod(s - z) / prod(s - p)`` with the closed-form roots (monic entries: gain 1)."""
    return np.prod(s[:, None] - zeros[None, :], axis=1) / np.prod(s[:, None] - poles[None, :], axis=1)


def test_reduced_values_of_a_degree_100_entry_next_to_its_roots(degree100) -> None:
    rm, zeros, poles = degree100
    red = L.reduce(rm)
    assert matched_error(red.zeros(), zeros) < 1e-13
    p, orders = red.poles()
    assert matched_error(p, poles) < 1e-13 and np.all(orders == 1)
    # points at relative distance 1e-4 from every 10th zero and pole, and on the imaginary axis
    near = np.concatenate(
        [zeros[::10] * (1 + 1e-4j), poles[::10] * (1 - 1e-4), 1j * np.array([0.5, 2.5, 3.5])]
    )
    want = product_form(near, zeros, poles)
    got = red(near)[:, 0, 0]
    assert np.max(np.abs(got - want) / np.abs(want)) < 1e-10


def test_entry_poles_and_zeros_of_a_degree_100_network(degree100) -> None:
    rm, zeros, poles = degree100
    assert matched_error(rm.poles(), poles) < 1e-13
    assert matched_error(rm.zeros(), zeros) < 1e-13
    np.testing.assert_allclose(np.abs(rm.poles()), 3.0, rtol=1e-14)


def test_cancel_finds_a_common_root_of_a_degree_64_denominator() -> None:
    # (s - 2)(s + 7) / (s^64 - 2^64) = (s + 7) / (s^63 + 2 s^62 + ... + 2^63)
    num, den = polymatrix.cancel(np.polymul([1.0, -2.0], [1.0, 7.0]), binomial(64, 2.0))
    np.testing.assert_allclose(num / den[0], [1.0, 7.0], rtol=1e-12)
    np.testing.assert_allclose(den / den[0], 2.0 ** np.arange(64), rtol=1e-12)


def test_the_lossless_mesh_double_pole_is_one_pole_on_the_axis() -> None:
    """triple-user-ve (paper 000, lossless): the entries' common denominator is
    s (s^2 + w1^2)^2 (s^2 + w2^2) with w1 = 27.0647..., whose double pair the companion matrix splits
    into s = +-5.4e-7 + j(w1 -+ 4.8e-10) (two poles in the open right half-plane to 1e-9 relative).
    The entries' numerators have the simple root j w1 (one of the pair cancels); the pole sits there."""
    rm = build_system(load_scenario("triple-user-ve")).teleoperator.rational
    w1 = polymatrix.roots(rm.num[0, 1])  # the off-diagonal numerator: a constant times s^2 + w1^2
    assert w1.size == 2 and np.all(w1.real == 0)
    w1 = float(np.max(w1.imag))
    p = rm.poles()
    assert p.size == 5  # 0, +-j w1, +-j w2: one value each
    assert np.max(np.abs(p.real)) <= 1e-14 * np.max(np.abs(p))
    np.testing.assert_allclose(np.sort(p.imag[p.imag > 27]), [w1], rtol=1e-13)
    assert np.count_nonzero(np.abs(polymatrix.roots(rm.den[0, 0]) - 1j * w1) < 1e-9) == 2
