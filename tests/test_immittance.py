"""Immittance conversions: round trips, closed forms written out by hand, and the NPort views."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis import immittance as imm
from analysis.network import NetworkError, NPort


def _rand(seed: int, n: int, batch: tuple[int, ...] = ()) -> np.ndarray:
    rng = np.random.default_rng(seed)
    m = rng.normal(size=batch + (n, n)) + 1j * rng.normal(size=batch + (n, n))
    return m + 3 * np.eye(n)  # keep principal blocks comfortably invertible


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 6), st.data())
def test_every_conversion_round_trips(seed: int, n: int, data: st.DataObject) -> None:
    z = _rand(seed, n, (4,))
    effort = data.draw(st.lists(st.integers(0, n - 1), unique=True))
    other = data.draw(st.lists(st.integers(0, n - 1), unique=True))
    r = data.draw(st.floats(0.1, 10.0))
    np.testing.assert_allclose(imm.y2z(imm.z2y(z)), z, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(imm.h2z(imm.z2h(z, effort), effort), z, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(imm.s2z(imm.z2s(z, r), r), z, rtol=1e-9, atol=1e-9)
    h1 = imm.z2h(z, effort)
    np.testing.assert_allclose(imm.h2h(h1, effort, other), imm.z2h(z, other), rtol=1e-8, atol=1e-8)


def test_pivot_on_everything_is_the_inverse_and_on_nothing_the_identity() -> None:
    z = _rand(1, 4)
    np.testing.assert_allclose(imm.pivot(z, range(4)), np.linalg.inv(z), rtol=1e-12)
    np.testing.assert_allclose(imm.pivot(z, []), z)


def test_hybrid_matches_paper_000_remark_1_formulas() -> None:
    # Paper 000 Remark 1: port 3 effort-driven, [V3; F1; F2] = H [F3; V1; V2] with
    # H11 = 1/Z33, H12 = -Z31/Z33, H21 = Z13/Z33, H22 = Z11 - Z13 Z31 / Z33, H23 = Z12 - Z13 Z32 / Z33.
    z = _rand(7, 3)
    h = imm.z2h(z, [2])  # in port order (1, 2, 3)
    z11, z12, z13 = z[0]
    z21, z22, z23 = z[1]
    z31, z32, z33 = z[2]
    assert np.isclose(h[2, 2], 1 / z33)
    assert np.isclose(h[2, 0], -z31 / z33)
    assert np.isclose(h[2, 1], -z32 / z33)
    assert np.isclose(h[0, 2], z13 / z33)
    assert np.isclose(h[0, 0], z11 - z13 * z31 / z33)
    assert np.isclose(h[0, 1], z12 - z13 * z32 / z33)
    assert np.isclose(h[1, 1], z22 - z23 * z32 / z33)


def test_scattering_of_a_matched_load_is_zero_and_of_a_mass_is_all_pass() -> None:
    assert np.allclose(imm.z2s(np.eye(2)[None] * 1.0), 0)
    w = np.array([0.1, 1.0, 10.0])
    z = (0.5j * w)[:, None, None] * np.ones((1, 1))
    s = imm.z2s(z)
    np.testing.assert_allclose(np.abs(s[:, 0, 0]), 1.0, rtol=1e-12)
    np.testing.assert_allclose(s[:, 0, 0], (0.5j * w - 1) / (0.5j * w + 1), rtol=1e-12)


def test_nport_views_agree_with_the_pure_functions() -> None:
    # z11 = (0.7 s^2 + 10 s + 5)/s, z12 = -(5 s + 2.5)/s, z21 = 1/(s+1), z22 = 3
    net = NPort.from_rational(
        [[{"num": [0.7, 10, 5], "den": [1, 0]}, {"num": [-5, -2.5], "den": [1, 0]}], [([1], [1, 1]), 3.0]]
    )
    w = np.array([0.3, 1.0, 7.0])
    s = 1j * w
    z = np.empty((3, 2, 2), complex)
    z[:, 0, 0] = (0.7 * s**2 + 10 * s + 5) / s
    z[:, 0, 1] = -(5 * s + 2.5) / s
    z[:, 1, 0] = 1 / (s + 1)
    z[:, 1, 1] = 3
    np.testing.assert_allclose(net.freqresp(w), z, rtol=1e-13)
    np.testing.assert_allclose(net.to("admittance").freqresp(w), np.linalg.inv(z), rtol=1e-12)
    np.testing.assert_allclose(net.to("hybrid", [1]).freqresp(w), imm.z2h(z, [1]), rtol=1e-12)
    np.testing.assert_allclose(net.to("scattering", reference=2.0).freqresp(w), imm.z2s(z, 2.0), rtol=1e-12)
    back = net.to("hybrid", [0]).to("scattering").to("admittance").to("impedance")
    np.testing.assert_allclose(back.freqresp(w), z, rtol=1e-10)
    assert set(np.round(net.poles(), 12)) == {0, -1}


def _same_roots(found: np.ndarray, expected: np.ndarray) -> None:
    assert found.size == expected.size
    for r in expected:
        assert np.min(np.abs(found - r)) <= 1e-9 * max(1.0, abs(r))


def test_converted_views_stay_rational_with_the_poles_derived_by_hand() -> None:
    # the network above: det Z = N(s) / (s (s + 1)), N = 3 (0.7 s^2 + 10 s + 5)(s + 1) + 5 s + 2.5, so
    # Y = adj Z / det Z has exactly the roots of N as poles; H (effort on DOF 1) exchanges z22 = 3 only
    # (poles 0 and -1 stay); S (R = 2) has the roots of det(Z + 2 I) s (s + 1) as poles
    net = NPort.from_rational(
        [[{"num": [0.7, 10, 5], "den": [1, 0]}, {"num": [-5, -2.5], "den": [1, 0]}], [([1], [1, 1]), 3.0]]
    )
    w = np.array([0.3, 1.0, 7.0])
    views = {
        "admittance": (net.to("admittance"), np.roots([2.1, 32.1, 50.0, 17.5])),
        "hybrid": (net.to("hybrid", [1]), np.array([0.0, -1.0])),
        "scattering": (net.to("scattering", reference=2.0), np.roots([3.5, 63.5, 90.0, 27.5])),
    }
    for form, (view, poles) in views.items():
        assert view.rational is not None, form
        _same_roots(view.poles(), poles)
        np.testing.assert_allclose(view.rational(1j * w), view.freqresp(w), rtol=1e-10)
    back = net.to("hybrid", [0]).to("scattering").to("admittance").to("impedance")
    _same_roots(back.poles(), np.array([0.0, -1.0]))
    np.testing.assert_allclose(back.rational(1j * w), net.freqresp(w), rtol=1e-9)
    delayed = NPort.from_rational([[{"num": [2.0], "den": [1.0, 1.0], "delay": 0.05}]])
    assert delayed.to("admittance").poles() is None  # exp(-s T) has no rational inverse


def test_delay_entries_multiply_by_exp_minus_s_t() -> None:
    net = NPort.from_rational([[{"num": [2.0], "den": [1.0, 1.0], "delay": 0.05}]])
    w = np.array([1.0, 20.0])
    np.testing.assert_allclose(net.freqresp(w)[:, 0, 0], 2 / (1j * w + 1) * np.exp(-0.05j * w), rtol=1e-13)


def test_block_sizes_and_forms_are_validated() -> None:
    one = [[1.0, 0.0], [0.0, 1.0]]
    with pytest.raises(NetworkError, match="sum to 3"):
        NPort.from_rational(one, ports=[1, 2])
    with pytest.raises(NetworkError, match="unknown form"):
        NPort.from_rational(one, form="chain")
    with pytest.raises(NetworkError, match="square"):
        NPort.from_rational([[1.0, 0.0], [1.0]])
    with pytest.raises(NetworkError, match="non-finite"):
        NPort.from_rational([[{"num": [float("nan")]}]])
    with pytest.raises(NetworkError, match="improper"):
        NPort.from_rational([[{"num": [1.0, 0.0]}]], form="scattering")
    with pytest.raises(NetworkError, match="effort port"):
        NPort.from_rational(one, form="hybrid", effort_ports=[2])
