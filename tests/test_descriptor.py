"""Descriptor realizations, closed-loop poles and the winding count, against independent routes.

References: polynomial determinants of polynomial matrices (numpy only), the state-space closed
loop ``A - B (I + D)^-1 C``, the same network in another immittance form, McMillan degrees known
by construction, and the textbook delay-independent / delay-dependent stability of
``s + a + b exp(-s T)``.
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from polyref import polynomial_det

from analysis import descriptor as cl
from analysis.network import NetworkError, NPort

_pdet = polynomial_det


def _match(a: np.ndarray, b: np.ndarray, rtol: float = 1e-6) -> bool:
    """Every element of ``b`` has a distinct partner in ``a`` (relative to the largest magnitude)."""
    a = list(np.asarray(a, dtype=complex))
    scale = max(1.0, float(np.max(np.abs(b), initial=1.0)))
    for z in np.asarray(b, dtype=complex):
        if not a:
            return False
        k = int(np.argmin([abs(z - y) for y in a]))
        if abs(z - a[k]) > rtol * scale:
            return False
        a.pop(k)
    return True


def _common_denominator_network(
    rng: np.random.Generator, n: int, deg: int = 2
) -> tuple[NPort, list, np.ndarray]:
    den = np.poly(-rng.uniform(0.3, 3.0, size=deg))  # stable, real poles
    nums = [[rng.normal(size=deg + 1) for _ in range(n)] for _ in range(n)]
    for i in range(n):
        nums[i][i] = nums[i][i] + 2.0 * den  # proper with a positive feedthrough on the diagonal
    net = NPort.from_rational([[{"num": nums[i][j], "den": den} for j in range(n)] for i in range(n)])
    return net, nums, den


def test_descriptor_reproduces_the_transfer_matrix() -> None:
    entries = [
        [{"num": [2.0, 1.0, 3.0], "den": [1.0, 0.0]}, {"num": [1.0, 2.0], "den": [1.0, 3.0, 2.0]}],
        [{"num": [1.0, 1.0], "den": [1.0, 3.0, 2.0]}, {"num": [0.5, 0.0, 0.0, 4.0], "den": [1.0, 1.0]}],
    ]
    net = NPort.from_rational(entries)
    sys = cl.descriptor_of(net)
    s = np.array([0.3 + 1.0j, -2.5 + 0.4j, 7.0j, 10.0 + 3.0j])
    ref = np.empty((s.size, 2, 2), dtype=complex)
    for i in range(2):
        for j in range(2):
            ref[:, i, j] = np.polyval(entries[i][j]["num"], s) / np.polyval(entries[i][j]["den"], s)
    np.testing.assert_allclose(sys(s), ref, rtol=1e-10)


def test_minimal_realization_removes_shared_and_cancelled_modes() -> None:
    # every entry has the pole -1 (McMillan degree 1: rank-one residue), one entry has a cancelling factor
    entries = [
        [{"num": [2.0], "den": [1.0, 1.0]}, {"num": [1.0, 2.0], "den": [1.0, 3.0, 2.0]}],
        [{"num": [4.0], "den": [1.0, 1.0]}, {"num": [2.0], "den": [1.0, 1.0]}],
    ]
    net = NPort.from_rational(entries)
    sys = cl.descriptor_of(net)
    assert sys.nx == 1
    np.testing.assert_allclose(np.sort_complex(sys.poles()), [-1.0], atol=1e-10)
    # a 2x2 mass matrix of rank one: one chain of two states; K/s of rank two: two states
    m = np.array([[1.0, 2.0], [2.0, 4.0]])
    k = np.array([[3.0, 1.0], [1.0, 2.0]])
    e2 = [[{"num": [m[i, j], 0.0, k[i, j]], "den": [1.0, 0.0]} for j in range(2)] for i in range(2)]
    sys2 = cl.descriptor_of(NPort.from_rational(e2))
    assert sys2.nx == 2 + 2
    assert np.linalg.matrix_rank(sys2.e) == 2 + 1


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 3))
def test_poles_with_mass_spring_damper_terminations_match_polynomial_determinant(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    net, nums, den = _common_denominator_network(rng, n)
    lrk = rng.uniform(0.1, 2.0, size=(n, 3))
    terms = [{"num": list(lrk[k]), "den": [1.0, 0.0]} for k in range(n)]
    poles = cl.closed_loop_poles(net, terms)
    # Z + T = P / (s d) with P_ij = s n_ij + delta_ij d (L s^2 + R s + K)
    pmat = [
        [
            np.polyadd(np.polymul([1.0, 0.0], nums[i][j]), np.polymul(den, lrk[i]) if i == j else 0.0)
            for j in range(n)
        ]
        for i in range(n)
    ]
    ref = np.roots(np.trim_zeros(_pdet(pmat), "f"))
    assert poles.size == ref.size
    assert _match(poles, ref, rtol=1e-6)


def test_state_space_unit_dampers_are_the_textbook_closed_loop() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(5, 5)) - 2 * np.eye(5)
    b = rng.normal(size=(5, 3))
    c = rng.normal(size=(3, 5))
    d = np.diag([0.5, 1.0, 2.0]) + 0.1 * rng.normal(size=(3, 3))
    net = NPort.from_control(control.ss(a, b, c, d))
    ref = np.linalg.eigvals(a - b @ np.linalg.solve(np.eye(3) + d, c))
    assert _match(cl.unit_damper_poles(net), ref, rtol=1e-9)


def test_admittance_and_hybrid_forms_give_the_same_poles() -> None:
    # Z = [[s + 2, 1], [0.5, s + 3]]; Y = Z^-1 and H (effort at port 1) written out by hand
    z = [[{"num": [1.0, 2.0]}, {"num": [1.0]}], [{"num": [0.5]}, {"num": [1.0, 3.0]}]]
    det = np.polysub(np.polymul([1.0, 2.0], [1.0, 3.0]), [0.5])
    y = [[{"num": [1.0, 3.0], "den": det}, {"num": [-1.0], "den": det}],
         [{"num": [-0.5], "den": det}, {"num": [1.0, 2.0], "den": det}]]  # fmt: skip
    h = [[{"num": det, "den": [1.0, 3.0]}, {"num": [1.0], "den": [1.0, 3.0]}],
         [{"num": [-0.5], "den": [1.0, 3.0]}, {"num": [1.0], "den": [1.0, 3.0]}]]  # fmt: skip
    terms = [{"num": [0.7, 1.3, 2.0], "den": [1.0, 0.0]}, {"num": [0.2, 0.5], "den": [1.0, 4.0]}]
    pz = cl.closed_loop_poles(NPort.from_rational(z), terms)
    py = cl.closed_loop_poles(NPort.from_rational(y, form="admittance"), terms)
    ph = cl.closed_loop_poles(NPort.from_rational(h, form="hybrid", effort_ports=[1]), terms)
    # independent: det(Z + T) numerator, T1 = (0.7 s^2 + 1.3 s + 2)/s, T2 = (0.2 s + 0.5)/(s + 4)
    # Z + T = [[p11 / s, 1], [0.5, p22 / (s + 4)]], det = (p11 p22 - 0.5 s (s + 4)) / (s (s + 4))
    p11 = np.polyadd([1.0, 2.0, 0.0], [0.7, 1.3, 2.0])
    p22 = np.polyadd(np.polymul([1.0, 3.0], [1.0, 4.0]), [0.2, 0.5])
    ref = np.roots(np.polysub(np.polymul(p11, p22), 0.5 * np.polymul([1.0, 0.0], [1.0, 4.0])))
    assert ref.size == 4
    for p in (pz, py, ph):
        assert p.size == 4
        assert _match(p, ref, rtol=1e-8)


def test_terminations_as_nports_and_scattering_networks() -> None:
    net = NPort.from_rational([[{"num": [2.0, 0.0, 8.0], "den": [1.0, 0.0]}]])  # 2 s + 8 / s
    mass = NPort.from_rational([[{"num": [3.0, 0.0]}]])  # a 3 kg mass termination
    damper_adm = NPort.from_rational([[{"num": [0.25]}]], form="admittance")  # a 4 N s/m damper
    ref_mass = np.roots([5.0, 0.0, 8.0])
    assert _match(cl.closed_loop_poles(net, [mass]), ref_mass, rtol=1e-9)
    assert _match(cl.closed_loop_poles(net, [damper_adm]), np.roots([2.0, 4.0, 8.0]), rtol=1e-9)
    # the same one-port in scattering form with reference 2: S = (Z - 2)/(Z + 2)
    s_entries = [[{"num": [2.0, -2.0, 8.0], "den": [2.0, 2.0, 8.0]}]]
    net_s = NPort.from_rational(s_entries, form="scattering", reference=2.0)
    assert _match(cl.closed_loop_poles(net_s, [1.0]), np.roots([2.0, 1.0, 8.0]), rtol=1e-9)
    with pytest.raises(NetworkError):
        cl.closed_loop_poles(net, [1.0, 1.0])
    with pytest.raises(NetworkError):
        cl.closed_loop_poles(NPort.from_callable(lambda s: s[:, None, None] + 0j, 1), [1.0])


def test_shared_integrators_are_fixed_modes_at_zero() -> None:
    # spring network and spring termination: the difference of the two integrators is conserved
    net = NPort.from_rational([[{"num": [1.0, 1.0, 4.0], "den": [1.0, 0.0]}]])
    poles = cl.closed_loop_poles(net, [{"num": [1.0, 0.0, 2.0], "den": [1.0, 0.0]}])
    ref = np.roots([2.0, 1.0, 6.0])
    assert _match(poles, ref, rtol=1e-9)
    extra = [p for p in poles if min(abs(p - r) for r in ref) > 1e-6]
    assert len(extra) == 1 and abs(extra[0]) < 1e-9


@pytest.mark.parametrize(
    ("b", "delay", "expected"), [(0.8, 3.0, 0), (2.0, 1.0, 0), (2.0, 1.5, 2), (2.0, 4.0, 2)]
)
def test_winding_count_of_a_delay_system(b: float, delay: float, expected: int) -> None:
    # s + 1 + b exp(-s T): |b| < 1 stable for every T; b = 2 stable iff T < acos(-1/2)/sqrt(3) = 1.209
    def g(s: np.ndarray) -> np.ndarray:
        return s + 1.0 + b * np.exp(-s * delay)

    w = np.concatenate([np.geomspace(1e-4, 1.0, 200), np.linspace(1.0, 2e3, 40000)])
    zeros, defect = cl.rhp_zeros_by_winding(g, w)
    assert zeros == expected
    assert defect < 0.05


def test_unit_dampers_on_a_delay_network_by_return_difference() -> None:
    # Z = 4 exp(-s T) / (s + 1); unit damper: s + 1 + 4 exp(-s T) (T* = acos(-1/4)/sqrt(15) = 0.4708)
    for delay, stable in ((0.4, True), (0.55, False)):
        net = NPort.from_rational([[{"num": [4.0], "den": [1.0, 1.0], "delay": delay}]])
        w = np.concatenate([np.geomspace(1e-4, 1.0, 100), np.linspace(1.0, 1e3, 30000)])
        zeros, _ = cl.rhp_zeros_by_winding(lambda s, net=net: cl.return_difference(net, s), w, sigma=1e-9)
        assert (zeros == 0) == stable
    with pytest.raises(NetworkError):
        cl.descriptor_of(net)
