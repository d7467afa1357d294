"""The sampled law (1 kHz loop) against its transfer matrices, hand recurrences and allocation."""

from __future__ import annotations

import tracemalloc

import allocation
import numpy as np
import pytest

from controllers.errors import GainError
from controllers.linear import LinearLaw, Term

DT = 1e-3


def mixed_law() -> LinearLaw:
    """Two robots (1 + 2 DOFs): local PD + force gain, a delayed remote PD, a delayed dynamic block."""
    rng = np.random.default_rng(11)
    a = np.array([[-20.0, 5.0], [-5.0, -30.0]])
    terms = (
        Term.static((0,), (0,), [[-30.0]], [[-4.0]], [[0.3]], name="local 0"),
        Term.static((1,), (1,), -np.diag([50.0, 20.0]), -np.diag([3.0, 2.0]), name="local 1"),
        Term.static((1,), (0,), [[10.0], [2.0]], [[1.5], [0.1]], delay=0.02, name="remote 1<-0"),
        Term.state_space((0,), (1,), a, rng.normal(size=(2, 6)), rng.normal(size=(1, 2)),
                         rng.normal(size=(1, 6)), delay=0.005, name="dynamic 0<-1"),
    )  # fmt: skip
    return LinearLaw((1, 2), terms, velocity_cutoff=200.0)


def sampled_response(dl, w: float, vamp: np.ndarray, famp: np.ndarray, steps: int) -> np.ndarray:
    """Drive the sampled law with x = Re(V/(jw) e^{jwt}), v = Re(V e^{jwt}), f = Re(F e^{jwt}) at the sample
    instants and fit the complex amplitude of U over the last 1000 samples (transients decayed)."""
    n = vamp.size
    t = np.arange(steps) * DT
    ph = np.exp(1j * w * t)[:, None]
    x = np.real(vamp / (1j * w) * ph)
    v = np.real(vamp * ph)
    f = np.real(famp * ph)
    u = np.zeros((steps, n))
    out = np.zeros(n)
    for k in range(steps):
        dl.step(x[k], v[k], f[k], out)
        u[k] = out
    tail = slice(steps - 1000, steps)
    basis = np.stack([np.cos(w * t[tail]), -np.sin(w * t[tail])], axis=1)
    coef, *_ = np.linalg.lstsq(basis, u[tail], rcond=None)
    return coef[0] + 1j * coef[1]


@pytest.mark.parametrize("w", [0.7, 7.0, 70.0, 700.0])
def test_steady_state_matches_discrete_transfer(w: float) -> None:
    law = mixed_law()
    dl = law.discretize(DT)
    rng = np.random.default_rng(int(w * 10))
    vamp = rng.normal(size=3) + 1j * rng.normal(size=3)
    famp = rng.normal(size=3) + 1j * rng.normal(size=3)
    got = sampled_response(dl, w, vamp, famp, 3000)
    c, g = law.discrete_transfer(np.exp(1j * w * DT), DT)
    expected = -c[0] @ vamp + g[0] @ famp
    assert np.linalg.norm(got - expected) <= 1e-9 * np.linalg.norm(expected)


@pytest.mark.parametrize("w", [0.5, 2.0])
def test_discrete_close_to_continuous_at_low_frequency(w: float) -> None:
    """Zero-order hold and whole-sample delays differ from the continuous law by O(w dt)."""
    law = mixed_law()
    rng = np.random.default_rng(2)
    vamp = rng.normal(size=3) + 1j * rng.normal(size=3)
    famp = rng.normal(size=3) + 1j * rng.normal(size=3)
    got = sampled_response(law.discretize(DT), w, vamp, famp, 3000)
    c, g = law.transfer(np.array([1j * w]))
    expected = -c[0] @ vamp + g[0] @ famp
    rel = np.linalg.norm(got - expected) / np.linalg.norm(expected)
    assert rel <= 0.5 * w * DT
    # and it is not trivially equal: the sampled law really is a different (discrete) system
    assert rel > 1e-9


def test_delay_is_an_exact_phase_lag() -> None:
    """A pure remote velocity term delayed by T lags by exactly w T, sampled and continuous."""
    t_delay = 0.05
    kv = np.array([[2.5]])
    law = LinearLaw((1, 1), (Term.static((1,), (0,), kv=kv, delay=t_delay),))
    w = 3.0
    vamp = np.array([1.0 + 0.5j, 0.0])
    got = sampled_response(law.discretize(DT), w, vamp, np.zeros(2), 2000)
    lag = -np.angle(got[1] / (2.5 * vamp[0]))
    assert abs(lag - w * t_delay) <= 1e-9
    assert abs(abs(got[1]) - 2.5 * abs(vamp[0])) <= 1e-9
    c, _ = law.transfer(np.array([1j * w]))
    np.testing.assert_allclose(c[0, 1, 0], -2.5 * np.exp(-1j * w * t_delay), rtol=1e-14)
    cd, _ = law.discrete_transfer(np.exp(1j * np.array([w]) * DT), DT)
    np.testing.assert_allclose(cd[0, 1, 0], -2.5 * np.exp(-1j * w * t_delay), rtol=1e-12)


def test_delay_line_shifts_by_whole_samples() -> None:
    """A position impulse at k = 0 reaches the other robot exactly T / dt = 3 samples later."""
    law = LinearLaw((1, 1), (Term.static((1,), (0,), kx=[[4.0]], delay=0.003),))
    dl = law.discretize(DT)
    assert list(dl.lags) == [3]
    out = np.zeros(2)
    seen = []
    for k in range(6):
        dl.step(np.array([1.0 if k == 0 else 0.0, 0.0]), np.zeros(2), np.zeros(2), out)
        seen.append(out.copy())
    np.testing.assert_array_equal(np.array(seen)[:, 1], [0, 0, 0, 4.0, 0, 0])
    np.testing.assert_array_equal(np.array(seen)[:, 0], 0)


def test_velocity_filter_is_the_zoh_recurrence() -> None:
    """U = K_v * lowpass(v): vf[k+1] = e^{-wc dt} vf[k] + (1 - e^{-wc dt}) v[k], U[k] = K_v vf[k]."""
    wc, kv = 150.0, -7.0
    law = LinearLaw((1,), (Term.static((0,), (0,), kv=[[kv]]),), velocity_cutoff=wc)
    dl = law.discretize(DT)
    rng = np.random.default_rng(0)
    v = rng.normal(size=200)
    e = np.exp(-wc * DT)
    vf, out = 0.0, np.zeros(1)
    for k in range(v.size):
        dl.step(np.zeros(1), v[k : k + 1], np.zeros(1), out)
        assert abs(out[0] - kv * vf) <= 1e-12 * max(1.0, abs(kv * vf))
        vf = e * vf + (1 - e) * v[k]


def test_dynamic_term_is_the_zoh_recurrence() -> None:
    """dz/dt = -a z + b x (position input), U = c z + d v.

    Hand recurrence: z[k+1] = e^{-a dt} z[k] + b (1 - e^{-a dt}) / a x[k].
    """
    a, b, c, d = 40.0, 3.0, 2.0, -0.5
    term = Term.state_space((0,), (0,), [[-a]], [[b, 0.0, 0.0]], [[c]], [[0.0, d, 0.0]])
    dl = LinearLaw((1,), (term,)).discretize(DT)
    rng = np.random.default_rng(4)
    x, v = rng.normal(size=300), rng.normal(size=300)
    e = np.exp(-a * DT)
    z, out = 0.0, np.zeros(1)
    for k in range(x.size):
        dl.step(x[k : k + 1], v[k : k + 1], np.zeros(1), out)
        assert abs(out[0] - (c * z + d * v[k])) <= 1e-12
        z = e * z + b * (1 - e) / a * x[k]


def test_delay_must_be_whole_samples() -> None:
    law = LinearLaw((1, 1), (Term.static((1,), (0,), kx=[[1.0]], delay=0.0015),))
    with pytest.raises(GainError, match="not a whole number of samples") as info:
        law.discretize(DT)
    assert "\n" not in str(info.value)
    assert list(law.discretize(0.5e-3).lags) == [3]


def test_reset_restores_rest() -> None:
    law = mixed_law()
    dl = law.discretize(DT)
    rng = np.random.default_rng(9)
    drive = rng.normal(size=(50, 3, 3))
    out = np.zeros(3)

    def run() -> np.ndarray:
        got = []
        for x, v, f in drive:
            dl.step(x, v, f, out)
            got.append(out.copy())
        return np.array(got)

    first = run()
    dl.reset()
    np.testing.assert_array_equal(run(), first)


def test_step_does_not_allocate() -> None:
    base = mixed_law()
    # plus a 300-sample delay line: ring indices above 256 must not create new int objects either
    long = Term.static((0,), (1,), kv=[[0.1, 0.2]], delay=0.3, name="long")
    dl = LinearLaw(base.ports, base.terms + (long,), velocity_cutoff=base.velocity_cutoff).discretize(DT)
    assert 300 in dl.lags
    x, v, f = np.ones(3), np.full(3, 0.5), np.full(3, -0.2)
    out = np.zeros(3)

    def run(m: int) -> None:
        for _ in range(m):
            dl.step(x, v, f, out)

    def leak(m: int, keep: list) -> None:
        for _ in range(m):
            keep.append(np.zeros(3))

    run(400)  # go round every delay line once
    allocation.start()
    try:
        # the measurement sees numpy data: a loop that keeps small arrays does grow
        keep: list = []
        before = allocation.traced()
        leak(10, keep)
        assert allocation.traced() - before >= 10 * 3 * 8
        keep.clear()
        before = allocation.traced()
        run(1000)
        after = allocation.traced()
    finally:
        tracemalloc.stop()
    assert after - before == 0
