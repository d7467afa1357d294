"""The general law's transfer matrices and the closed loop, against hand formulas and a second route."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.network import NPort, RationalMatrix
from controllers.errors import GainError
from controllers.linear import LinearLaw, Term
from controllers.port_impedance import close_loop

S = 1j * np.array([0.3, 1.0, 4.0, 25.0, 300.0])


def random_law(seed: int, *, force: bool = True, filt: bool | None = None) -> LinearLaw:
    rng = np.random.default_rng(seed)
    ports = tuple(int(k) for k in rng.integers(1, 3, size=int(rng.integers(2, 4))))
    terms = []
    for k in range(int(rng.integers(1, 5))):
        dst = tuple(
            int(r) for r in rng.choice(len(ports), size=int(rng.integers(1, len(ports) + 1)), replace=False)
        )
        src = tuple(
            int(r) for r in rng.choice(len(ports), size=int(rng.integers(1, len(ports) + 1)), replace=False)
        )
        p, m = sum(ports[r] for r in dst), sum(ports[r] for r in src)
        delay = float(rng.choice([0.0, 0.002, 0.01]))
        d = rng.normal(size=(p, 3 * m))
        if not force:
            d[:, 2 * m :] = 0
        ns = int(rng.integers(0, 4))
        if ns:
            a = rng.normal(size=(ns, ns)) - 3 * np.eye(ns)
            b = rng.normal(size=(ns, 3 * m))
            if not force:
                b[:, 2 * m :] = 0
            terms.append(
                Term.state_space(dst, src, a, b, rng.normal(size=(p, ns)), d, delay=delay, name=f"t{k}")
            )
        else:
            terms.append(
                Term.static(dst, src, d[:, :m], d[:, m : 2 * m], d[:, 2 * m :], delay=delay, name=f"t{k}")
            )
    use_filter = bool(rng.integers(0, 2)) if filt is None else filt
    return LinearLaw(ports, tuple(terms), velocity_cutoff=80.0 if use_filter else None)


def test_static_terms_by_hand() -> None:
    """Local PD with a velocity filter and a delayed remote PD: C by hand from U = -C V (x = V / s)."""
    kp, kd, kr, kvr, wc, t = 40.0, 6.0, 15.0, 2.0, 120.0, 0.01
    law = LinearLaw(
        (1, 1),
        (
            Term.static((0,), (0,), kx=[[-kp]], kv=[[-kd]]),
            Term.static((0,), (1,), kx=[[kr]], kv=[[kvr]], kf=[[0.25]], delay=t),
        ),
        velocity_cutoff=wc,
    )
    c, g = law.transfer(S)
    lp = wc / (S + wc)
    np.testing.assert_allclose(c[:, 0, 0], kp / S + kd * lp, rtol=1e-14)
    np.testing.assert_allclose(c[:, 0, 1], -(kr / S + kvr * lp) * np.exp(-S * t), rtol=1e-14)
    np.testing.assert_array_equal(c[:, 1], 0)
    np.testing.assert_allclose(g[:, 0, 1], 0.25 * np.exp(-S * t), rtol=1e-14)
    assert np.count_nonzero(g) == S.size
    assert law.has_force_channel


def test_dynamic_term_by_hand() -> None:
    """U_0 = (c b / (s + a)) x_1 + d v_1 on robot 0 from robot 1."""
    a, b, cc, d = 7.0, 2.0, -3.0, 0.5
    term = Term.state_space((0,), (1,), [[-a]], [[b, 0, 0]], [[cc]], [[0, d, 0]])
    law = LinearLaw((1, 1), (term,))
    c, _ = law.transfer(S)
    np.testing.assert_allclose(c[:, 0, 1], -(cc * b / (S + a) / S + d), rtol=1e-13)
    assert not law.has_force_channel
    np.testing.assert_allclose(law.characteristic_frequencies(), [a])


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_realization_equals_term_sum(seed: int) -> None:
    """One state-space realization of the whole law (filter and delay groups) = the sum of its terms."""
    law = random_law(seed)
    h_terms = law.channel_transfer(S)
    h_real = law.realization().transfer(S)
    assert np.abs(h_real - h_terms).max() <= 1e-10 * max(1.0, np.abs(h_terms).max())


def mass_spring_devices(ports: tuple[int, ...], rng: np.random.Generator) -> tuple[NPort, np.ndarray]:
    """Block-diagonal M s + B + K / s with random symmetric positive blocks; returns (network, M, B, K)."""
    n = sum(ports)
    mats = np.zeros((3, n, n))
    off = np.concatenate([[0], np.cumsum(ports)])
    for r, m in enumerate(ports):
        for k in range(3):
            q = rng.normal(size=(m, m))
            mats[k, off[r] : off[r + 1], off[r] : off[r + 1]] = q @ q.T + 0.1 * np.eye(m)
    entries = [
        [([mats[0, i, j], mats[1, i, j], mats[2, i, j]], [1.0, 0.0]) for j in range(n)] for i in range(n)
    ]
    return NPort.from_rational(entries, ports=ports), mats


def test_rational_closed_loop_equals_pointwise_definition() -> None:
    rational = 0
    for seed in range(25):
        law = random_law(seed, force=False)
        rng = np.random.default_rng(seed + 1000)
        zdev, mats = mass_spring_devices(law.ports, rng)
        zc = close_loop(zdev, law)
        s = S[:, None, None]
        direct = mats[0] * s + mats[1] + mats[2] / s + law.transfer(S)[0]
        if zc.rational is None:  # an entry mixes delays (the devices' own entries have none)
            assert any(t.delay > 0 for t in law.terms)
        rational += zc.rational is not None
        got = zc(S)
        scale = np.linalg.norm(direct, axis=(-2, -1))
        assert np.all(np.linalg.norm(got - direct, axis=(-2, -1)) <= 1e-9 * scale), seed
        assert zc.ports == law.ports
    assert 5 <= rational <= 20  # both routes were exercised


def test_pd_on_mass_spring_damper_keeps_one_pole_at_zero() -> None:
    """(M s^2 + B s + K)/s + (K_p + K_v s)/s = ((M s^2 + (B + K_v) s + K + K_p)) / s: den exactly s."""
    zdev = NPort.from_rational([[([2.0, 3.0, 5.0], [1.0, 0.0])]])
    law = LinearLaw((1,), (Term.static((0,), (0,), kx=[[-7.0]], kv=[[-11.0]]),))
    r = close_loop(zdev, law).rational
    np.testing.assert_array_equal(np.trim_zeros(r.den[0, 0], "f"), [1.0, 0.0])
    np.testing.assert_array_equal(np.trim_zeros(r.num[0, 0], "f"), [2.0, 14.0, 12.0])
    # pure damper law on a pure mass: no pole at s = 0 at all
    zm = NPort.from_rational([[([2.0, 0.0], [1.0])]])
    r2 = close_loop(zm, LinearLaw((1,), (Term.static((0,), (0,), kv=[[-4.0]]),))).rational
    np.testing.assert_array_equal(np.trim_zeros(r2.den[0, 0], "f"), [1.0])
    np.testing.assert_array_equal(np.trim_zeros(r2.num[0, 0], "f"), [2.0, 4.0])


def test_mixed_delays_fall_back_with_hints() -> None:
    """A local PD plus a delayed local term on the same entry: pointwise network with the hints kept."""
    law = LinearLaw(
        (1,),
        (
            Term.static((0,), (0,), kx=[[-10.0]], kv=[[-1.0]]),
            Term.static((0,), (0,), kv=[[0.5]], delay=0.004),
        ),
        velocity_cutoff=300.0,
    )
    zdev = NPort.from_rational([[([1.5, 0.0, 9.0], [1.0, 0.0])]])  # 1.5 s + 9 / s: resonance at sqrt(6)
    zc = close_loop(zdev, law)
    assert zc.rational is None
    hints = zc.characteristic_frequencies()
    for w in (np.sqrt(6.0), np.pi / 0.004, 300.0):
        assert np.any(np.isclose(hints, w, rtol=1e-12))
    lp = 300.0 / (S + 300.0)
    expected = 1.5 * S + 9.0 / S + 10.0 / S + lp - 0.5 * lp * np.exp(-S * 0.004)
    np.testing.assert_allclose(zc(S)[:, 0, 0], expected, rtol=1e-13)


def test_batched_devices() -> None:
    """Device coefficients with a batch axis of parameter sets: each set matches its own closed loop."""
    masses = np.array([0.5, 1.0, 2.0])
    num = np.zeros((3, 2, 2, 2))
    num[:, 0, 0, 0] = masses
    num[:, 1, 1, 0] = 2 * masses
    den = np.zeros((3, 2, 2, 2))
    den[..., 1] = 1.0
    zdev = NPort.from_rational(RationalMatrix(num, den, np.zeros((3, 2, 2))))
    law = LinearLaw.from_gains((1, 1), kx=[[-5, 5], [5, -5]], kv=[[-1, 1], [1, -1]], delay=0.01)
    zc = close_loop(zdev, law)
    assert zc.rational is not None and zc.batch_shape == (3,)
    got = zc(S)
    assert got.shape == (3, S.size, 2, 2)
    c = (5 + S) / S
    for k, m in enumerate(masses):
        np.testing.assert_allclose(got[k, :, 0, 0], m * S + c, rtol=1e-13)
        np.testing.assert_allclose(got[k, :, 1, 1], 2 * m * S + c, rtol=1e-13)
        np.testing.assert_allclose(got[k, :, 0, 1], -c * np.exp(-0.01 * S), rtol=1e-13)


def test_force_channel_closes_with_inverse() -> None:
    """U = G F on one robot with device M s: M s V = F + G F  =>  Z = M s / (1 + G)."""
    law = LinearLaw((1,), (Term.static((0,), (0,), kf=[[0.6]]),))
    zdev = NPort.from_rational([[([3.0, 0.0], [1.0])]])
    zc = close_loop(zdev, law)
    assert zc.rational is None
    np.testing.assert_allclose(zc(S)[:, 0, 0], 3.0 * S / 1.6, rtol=1e-14)


def test_dynamic_force_input_counts_as_force_channel() -> None:
    term = Term.state_space((0,), (0,), [[-1.0]], [[0.0, 0.0, 1.0]], [[1.0]], [[0.0, 0.0, 0.0]])
    assert LinearLaw((1,), (term,)).has_force_channel


def test_per_channel_delays_put_each_channel_behind_its_own_exp_minus_s_t() -> None:
    """A 3x3 delay matrix: block (r, q) of C(s) is the undelayed block times exp(-s T[r][q]), by hand."""
    from controllers.four_channel import peb

    t = [[0.0, 0.01, 0.02], [0.03, 0.0, 0.04], [0.05, 0.06, 0.0]]
    s = 1j * np.array([0.7, 3.0, 20.0])
    c0, _ = peb((5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3).transfer(s)
    c, _ = peb((5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3, delay=t).transfer(s)
    np.testing.assert_allclose(c, c0 * np.exp(-s[:, None, None] * np.asarray(t)[None]), rtol=1e-13)
    scalar, _ = peb((5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3, delay=0.02).transfer(s)
    equal, _ = peb(
        (5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3, delay=np.full((3, 3), 0.02) * (1 - np.eye(3))
    ).transfer(s)
    np.testing.assert_allclose(scalar, equal, rtol=0)
    with pytest.raises(GainError, match="zero diagonal"):
        peb((5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3, delay=np.eye(3) * 0.01)
    with pytest.raises(GainError, match="3x3"):
        peb((5.0, 7.0, 9.0), (10.0, 11.0, 12.0), 0.3, delay=[0.1, 0.2])
