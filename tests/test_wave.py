"""Wave variables (controllers.wave) on a delayed two-port: the exact energy balance of the channel and
its passivity, against a hand-written two-mass loop.

The loop: a master mass ``m1`` pushed by an operator force (a two-tone signal) through the channel
to a slave mass ``m2`` whose local PD controller tracks the channel's commanded velocity and pushes
on a spring-damper environment; masses stepped by semi-implicit Euler at ``dt``. The balance
``sent - received - stored`` is a sum of exact algebraic identities, so it must vanish to rounding;
the stored energy is recomputed here from the waves the test itself keeps (a second route).
"""

from __future__ import annotations

import tracemalloc

import allocation
import numpy as np
import pytest

from controllers.errors import GainError
from controllers.wave import WaveChannel

DT, M1, M2, B_WAVE, KP, KV, KE, BE = 1e-3, 0.7, 0.5, 5.0, 400.0, 20.0, 200.0, 1.0


def loop(lag: int, steps: int, wave: bool = True, samples: int = 1):
    """The two-mass loop; returns the channel and the series of what the test observes itself."""
    ch = WaveChannel(B_WAVE, lag, DT, dof=1, samples=samples)
    x1 = v1 = x2 = v2 = np.zeros((samples, 1))
    xd = np.zeros((samples, 1))
    fm, vsd = np.zeros((samples, 1)), np.zeros((samples, 1))
    amp = np.linspace(1.0, 2.0, samples)[:, None]
    sent_u, sent_v = [], []
    fs = np.zeros((samples, 1))
    hist_v1, hist_fs = [np.zeros((samples, 1))] * lag, [np.zeros((samples, 1))] * lag
    for k in range(steps):
        t = k * DT
        fh = amp * (np.sin(3.0 * t) + 0.5 * np.sin(17.0 * t))
        if wave:
            ch.master(v1, fm)
            sent_u.append((B_WAVE * v1 + fm) / np.sqrt(2 * B_WAVE))
        else:  # the same velocity-force channel without waves: v1 forward, the slave's force back
            vsd = hist_v1[-lag]
            fm = hist_fs[-lag]
        if wave:  # fs = KP (xd - x2) + KV (vsd - v2) with vsd = (sqrt(2b) u_s - fs) / b: solved for fs
            r = np.sqrt(2 * B_WAVE)
            fs = (KP * (xd - x2) + KV * (r * ch.at_slave / B_WAVE - v2)) / (1.0 + KV / B_WAVE)
        else:
            fs = KP * (xd - x2) + KV * (vsd - v2)  # the slave controller's force on the slave
        if wave:
            ch.slave(fs, vsd)
            sent_v.append((B_WAVE * vsd - fs) / np.sqrt(2 * B_WAVE))
        hist_v1, hist_fs = hist_v1 + [v1], hist_fs + [fs]
        xd = xd + DT * vsd
        v1 = v1 + DT * (fh - fm) / M1
        x1 = x1 + DT * v1
        v2 = v2 + DT * (fs - KE * x2 - BE * v2) / M2
        x2 = x2 + DT * v2
    return ch, np.array(sent_u[-lag:]) if wave else None, np.array(sent_v[-lag:]) if wave else None, x2


@pytest.mark.parametrize("lag", [1, 50, 400])
def test_channel_energy_balance_is_exact(lag: int) -> None:
    ch, u, v, _ = loop(lag, 3000)
    stored = ch.stored()
    # second route: the waves in transit as the test saw them leave
    mine = 0.5 * DT * ((u**2).sum(axis=(0, 2)) + (v**2).sum(axis=(0, 2)))
    np.testing.assert_allclose(stored, mine, rtol=1e-12, atol=0)
    assert np.abs(ch.sent).max() > 1e-3  # energy did flow
    np.testing.assert_allclose(ch.sent - ch.received - stored, 0.0, atol=1e-12)


def test_waves_stay_bounded_where_the_plain_delayed_channel_does_not() -> None:
    lag = 200  # 0.2 s each way
    _, _, _, x_wave = loop(lag, 8000, wave=True)
    _, _, _, x_plain = loop(lag, 8000, wave=False)
    assert np.abs(x_wave).max() < 1.0
    assert not np.all(np.isfinite(x_plain)) or np.abs(x_plain).max() > 1e3
    _, _, _, x_short = loop(1, 8000, wave=False)  # the same channel with 1 ms is fine: the delay did it
    assert np.abs(x_short).max() < 1.0


def test_batched_channel_and_allocation() -> None:
    ch, _, _, _ = loop(20, 500, samples=4)
    assert ch.sent.shape == (4,)
    np.testing.assert_allclose(ch.sent - ch.received - ch.stored(), 0.0, atol=1e-12)
    f, v = np.zeros((4, 1)), np.zeros((4, 1))
    xm, fs = np.ones((4, 1)), np.ones((4, 1))
    ch.master(xm, f)
    ch.slave(fs, v)
    allocation.start()
    try:
        before = allocation.traced()
        for _ in range(100):
            ch.master(xm, f)
            ch.slave(fs, v)
        after = allocation.traced()
    finally:
        tracemalloc.stop()
    assert after - before == 0


def test_bad_parameters() -> None:
    for kw in ({"b": 0.0, "lag": 1}, {"b": 1.0, "lag": 0}, {"b": 1.0, "lag": 1.5}):
        with pytest.raises(GainError):
            WaveChannel(dt=DT, **kw)
