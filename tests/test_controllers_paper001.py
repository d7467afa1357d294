"""Paper 001: the four-channel dual-user law and PEB closed with pure-mass devices.

References are written from the paper's equations by hand: eq. (50) entry by entry for PEB, and
eqs. (45)-(47) solved as linear equations at each frequency for the general four-channel law.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.network import NPort
from controllers.four_channel import PEB_TABLE1, ROBOTS, four_channel, peb
from controllers.port_impedance import close_loop

MASSES = (0.7, 0.9, 0.5)  # paper 001, Section 4.3
OMEGA = np.array([0.5, 1.0, 2.0, 5.0])


def mass_devices(masses: tuple[float, ...]) -> NPort:
    n = len(masses)
    return NPort.from_rational(
        [[([masses[i], 0.0], [1.0]) if i == j else 0 for j in range(n)] for i in range(n)]
    )


def eq50(s: np.ndarray, m: tuple[float, float, float], kp, kv, alpha: float) -> np.ndarray:
    """Eq. (50) as printed, velocity vector [V_h1, V_h2, V_e]."""
    mm1, mm2, ms = m
    kpm1, kpm2, kps = kp
    kvm1, kvm2, kvs = kv
    a = alpha
    z = np.empty((s.size, 3, 3), dtype=complex)
    z[:, 0, 0] = (mm1 * s**2 + kvm1 * s + kpm1) / s
    z[:, 0, 1] = (-kvm1 * s + kpm1 * a + kvm1 * s * a - kpm1) / s
    z[:, 0, 2] = (-kvm1 * s * a - kpm1 * a) / s
    z[:, 1, 0] = (-kvm2 * s * a - kpm2 * a) / s
    z[:, 1, 1] = (mm2 * s**2 + kvm2 * s + kpm2) / s
    z[:, 1, 2] = (-kvm2 * s + kpm2 * a + kvm2 * s * a - kpm2) / s
    z[:, 2, 0] = -(kvs * s * a + kps * a) / s
    z[:, 2, 1] = (-kvs * s + kps * a + kvs * s * a - kps) / s
    z[:, 2, 2] = (ms * s**2 + kvs * s + kps) / s
    return z


def assert_rel(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-9) -> None:
    err = np.linalg.norm(actual - expected, axis=(-2, -1)) / np.linalg.norm(expected, axis=(-2, -1))
    assert np.all(err <= rtol), err


@pytest.mark.parametrize("case", ["A", "B"])
def test_peb_table1_matches_eq50(case: str) -> None:
    g = PEB_TABLE1[case]
    law = peb(g["Kp"], g["Kv"], 0.5)
    zc = close_loop(mass_devices(MASSES), law)
    assert zc.rational is not None and not zc.has_delay
    assert zc.ports == (1, 1, 1) and zc.names == ROBOTS
    assert_rel(zc.freqresp(OMEGA), eq50(1j * OMEGA, MASSES, g["Kp"], g["Kv"], 0.5))
    # every entry of (50) is a polynomial over s: one simple pole at s = 0
    den = zc.rational.den
    assert np.all(den[..., -1] == 0) and np.all(den[..., -2] == 1) and np.all(den[..., :-2] == 0)


def test_peb_random_gains_and_alpha() -> None:
    rng = np.random.default_rng(1)
    for _ in range(8):
        kp = tuple(rng.uniform(0.5, 200.0, 3))
        kv = tuple(rng.uniform(0.1, 50.0, 3))
        alpha = float(rng.uniform(0.0, 1.0))
        m = tuple(rng.uniform(0.1, 3.0, 3))
        zc = close_loop(mass_devices(m), peb(kp, kv, alpha))
        assert zc.rational is not None
        assert_rel(zc.freqresp(OMEGA), eq50(1j * OMEGA, m, kp, kv, alpha))


def four_channel_reference(s: np.ndarray, m, g: dict, alpha: float) -> np.ndarray:
    """Solve (45)-(47) for F given each unit V: (F + F_c(F)) = Z_dev V - F_c(V) rearranged."""
    a = alpha
    out = np.empty((s.size, 3, 3), dtype=complex)
    for k, sk in enumerate(s):
        cm1 = (g["Kp_m"][0] + g["Kv_m"][0] * sk) / sk
        cm2 = (g["Kp_m"][1] + g["Kv_m"][1] * sk) / sk
        cs = (g["Kp_s"] + g["Kv_s"] * sk) / sk
        c1 = (g["Kp_1"] + g["Kv_1"] * sk) / sk
        c41 = (g["Kp_4m"][0] + g["Kv_4m"][0] * sk) / sk
        c42 = (g["Kp_4m"][1] + g["Kv_4m"][1] * sk) / sk
        c21, c22 = g["C_2m"]
        c61, c62 = g["C_6m"]
        c3, c5 = g["C_3"], g["C_5"]
        # unknowns F = [F_h1, F_h2, F_e]; Z V = F + F_c with F_c from (46), desired signals from (47)
        # F_h1 (1 + C6m1) - C2m1 (alpha F_e + (1 - alpha) F_h2) = Z_m1 V_h1 + C_m1 V_h1 + C_4m1 V_h1d
        # F_h2 (1 + C6m2) - C2m2 ((1 - alpha) F_e + alpha F_h1) = Z_m2 V_h2 + C_m2 V_h2 + C_4m2 V_h2d
        # F_e (1 + C5) + C3 (alpha F_h1 + (1 - alpha) F_h2)     = Z_s V_e + C_s V_e - C_1 V_ed
        e = np.array(
            [
                [1 + c61, -c21 * (1 - a), -c21 * a],
                [-c22 * a, 1 + c62, -c22 * (1 - a)],
                [c3 * a, c3 * (1 - a), 1 + c5],
            ],
            dtype=complex,
        )
        r = np.array(
            [
                [m[0] * sk + cm1, c41 * (1 - a), c41 * a],
                [c42 * a, m[1] * sk + cm2, c42 * (1 - a)],
                [-c1 * a, -c1 * (1 - a), m[2] * sk + cs],
            ],
            dtype=complex,
        )
        out[k] = np.linalg.solve(e, r)
    return out


def test_four_channel_with_force_channels() -> None:
    rng = np.random.default_rng(7)
    for _ in range(5):
        g = {
            "Kp_m": tuple(rng.uniform(1, 50, 2)),
            "Kv_m": tuple(rng.uniform(0.5, 10, 2)),
            "Kp_s": rng.uniform(1, 50),
            "Kv_s": rng.uniform(0.5, 10),
            "Kp_1": rng.uniform(1, 50),
            "Kv_1": rng.uniform(0.5, 10),
            "Kp_4m": tuple(rng.uniform(-50, 50, 2)),
            "Kv_4m": tuple(rng.uniform(-10, 10, 2)),
            "C_2m": tuple(rng.uniform(-0.8, 0.8, 2)),
            "C_3": rng.uniform(-0.8, 0.8),
            "C_5": rng.uniform(-0.5, 0.5),
            "C_6m": tuple(rng.uniform(-0.5, 0.5, 2)),
        }
        alpha = float(rng.uniform(0, 1))
        law = four_channel(alpha, **g)
        assert law.has_force_channel
        zc = close_loop(mass_devices(MASSES), law)
        assert zc.rational is None  # force channels: evaluated pointwise
        assert_rel(zc.freqresp(OMEGA), four_channel_reference(1j * OMEGA, MASSES, g, alpha))


def test_four_channel_without_force_terms_is_rational_and_matches() -> None:
    g = {
        "Kp_m": (3.0, 7.0), "Kv_m": (2.0, 1.0), "Kp_s": 11.0, "Kv_s": 4.0, "Kp_1": 9.0, "Kv_1": 3.5,
        "Kp_4m": (-2.0, 5.0), "Kv_4m": (1.5, -0.5), "C_2m": (0.0, 0.0), "C_3": 0.0, "C_5": 0.0,
        "C_6m": (0.0, 0.0),
    }  # fmt: skip
    law = four_channel(0.3, **g)
    assert not law.has_force_channel
    zc = close_loop(mass_devices(MASSES), law)
    assert zc.rational is not None
    assert_rel(zc.freqresp(OMEGA), four_channel_reference(1j * OMEGA, MASSES, g, 0.3))


def test_peb_delay_on_remote_channels_only() -> None:
    """With a communication delay T every off-diagonal entry of (50) is multiplied by exp(-s T)."""
    g = PEB_TABLE1["A"]
    t = 0.02
    zc = close_loop(mass_devices(MASSES), peb(g["Kp"], g["Kv"], 0.5, delay=t))
    assert zc.rational is not None
    np.testing.assert_array_equal(zc.rational.delay, t * (1 - np.eye(3)))
    s = 1j * OMEGA
    ref = eq50(s, MASSES, g["Kp"], g["Kv"], 0.5) * np.where(
        np.eye(3, dtype=bool), 1.0, np.exp(-s * t)[:, None, None]
    )
    assert_rel(zc.freqresp(OMEGA), ref)


def test_peb_multi_dof_is_kronecker() -> None:
    """Two DOFs per robot with diagonal gains: each DOF is an independent copy of (50)."""
    kp = (np.diag([5.0, 8.0]), np.diag([5.0, 3.0]), np.diag([5.0, 1.0]))
    kv = (np.diag([10.0, 2.0]), np.diag([10.0, 4.0]), np.diag([10.0, 6.0]))
    law = peb(kp, kv, 0.4, dof=2)
    masses = np.repeat(MASSES, 2)
    zc = close_loop(mass_devices(tuple(masses)), law)
    z = zc.freqresp(OMEGA)
    for axis in range(2):
        idx = np.array([0, 2, 4]) + axis
        ref = eq50(1j * OMEGA, MASSES, [k[axis, axis] for k in kp], [k[axis, axis] for k in kv], 0.4)
        assert_rel(z[:, idx[:, None], idx[None, :]], ref)
        other = idx + (1 - 2 * axis)
        assert np.all(z[:, idx[:, None], other[None, :]] == 0)
