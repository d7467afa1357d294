"""Paper 002: position-position control of 1-DOF + 2-DOF masters and a 3-DOF slave, eq. (17).

The reference writes eq. (16) (ERRATA reading) entry by entry from the paper's named gains and
assembles eq. (17) by hand.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.network import NPort
from controllers.errors import GainError
from controllers.port_impedance import close_loop
from controllers.position_position import PORTS, TABLE1, position_position, position_position_named

# masses of eq. (14) with Table 1 values; M_sxz = 1.3 (ERRATA: the table's "M_syx")
M_M = np.array([[1.7, 0.0, 0.0], [0.0, 1.9, 0.3], [0.0, 0.3, 1.3]])
M_S = np.array([[23.0, 5.0, 1.3], [5.0, 5.6, 0.5], [1.3, 0.5, 15.0]])
OMEGA = np.array([0.5, 1.0, 2.0, 5.0])


def devices() -> NPort:
    m = np.zeros((6, 6))
    m[:3, :3], m[3:, 3:] = M_M, M_S
    return NPort.from_rational([[([m[i, j], 0.0], [1.0]) for j in range(6)] for i in range(6)], ports=PORTS)


def pd(kp: float, kv: float, s: np.ndarray) -> np.ndarray:
    return (kp + kv * s) / s


def eq16(k: dict[str, float], s: np.ndarray) -> dict[str, np.ndarray]:
    """C_m, C_s, C_4, C_1 of eq. (16) at s, shape (F, 3, 3); C_m per the ERRATA."""
    g = lambda name: k.get(name, 0.0)  # noqa: E731
    f = s.size
    cm = np.zeros((f, 3, 3), complex)
    cm[:, 0, 0] = pd(g("k_pmxx"), g("k_vmxx"), s)
    cm[:, 1, 1] = pd(g("k_pmyy"), g("k_vmyy"), s)
    cm[:, 1, 2] = pd(g("k_pmyz"), g("k_vmyz"), s)
    cm[:, 2, 1] = pd(g("k_pmzy"), g("k_vmzy"), s)
    cm[:, 2, 2] = pd(g("k_pmzz"), g("k_vmzz"), s)
    c4 = np.zeros((f, 3, 3), complex)
    c4[:, 0, 0] = pd(g("k_p4xx"), g("k_v4xx"), s)
    c4[:, 1, 1] = pd(g("k_p4yy"), g("k_v4yy"), s)
    c4[:, 1, 2] = c4[:, 2, 1] = pd(g("k_p4yz"), g("k_v4yz"), s)
    c4[:, 2, 2] = pd(g("k_p4zz"), g("k_v4zz"), s)
    out = {"C_m": cm, "C_4": c4}
    for blk in ("s", "1"):
        c = np.zeros((f, 3, 3), complex)
        for a, i in zip("xyz", range(3), strict=True):
            for b, j in zip("xyz", range(3), strict=True):
                ij = a + b if i <= j else b + a
                c[:, i, j] = pd(g(f"k_p{blk}{ij}"), g(f"k_v{blk}{ij}"), s)
        out[f"C_{blk}"] = c
    return out


def eq17(k: dict[str, float], s: np.ndarray) -> np.ndarray:
    c = eq16(k, s)
    z = np.zeros((s.size, 6, 6), complex)
    z[:, :3, :3] = c["C_m"] + M_M * s[:, None, None]
    z[:, :3, 3:] = -c["C_4"]
    z[:, 3:, :3] = -c["C_1"]
    z[:, 3:, 3:] = c["C_s"] + M_S * s[:, None, None]
    return z


def assert_rel(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-9) -> None:
    err = np.linalg.norm(actual - expected, axis=(-2, -1)) / np.linalg.norm(expected, axis=(-2, -1))
    assert np.all(err <= rtol), err


@pytest.mark.parametrize("k_pmyz", [30.0, 300.0])
def test_table1_matches_eq17(k_pmyz: float) -> None:
    gains = {**TABLE1, "k_pmyz": k_pmyz}
    law = position_position_named(**gains)
    assert law.ports == (1, 2, 3)
    zc = close_loop(devices(), law)
    assert zc.rational is not None and zc.ports == (1, 2, 3)
    ref_gains = {**gains, "k_pmzy": k_pmyz, "k_vmzy": TABLE1["k_vmyz"]}
    assert_rel(zc.freqresp(OMEGA), eq17(ref_gains, 1j * OMEGA))


def test_random_named_gains_match_eq17() -> None:
    from controllers.position_position import GAIN_NAMES

    rng = np.random.default_rng(3)
    for _ in range(5):
        gains = {name: float(rng.uniform(-20, 300)) for name in GAIN_NAMES}
        zc = close_loop(devices(), position_position_named(**gains))
        assert_rel(zc.freqresp(OMEGA), eq17(gains, 1j * OMEGA))


def test_matrix_constructor_agrees_with_named() -> None:
    """The 3x3 matrix form with the Table 1 matrices written out by hand gives the same network."""
    kp_m = [[400, 0, 0], [0, 300, 30], [0, 30, 250]]
    kv_m = [[80, 0, 0], [0, 60, 10], [0, 10, 50]]
    kp_4 = [[400, 0, 0], [0, 300, 30], [0, 30, 250]]
    kv_4 = [[80, 0, 0], [0, 60, 10], [0, 10, 50]]
    kp_s = [[200, 0, 15], [0, 150, 15], [15, 15, 125]]
    kv_s = [[40, 0, 20], [0, 30, 5], [20, 5, 25]]
    kp_1 = [[200, 0, 0], [0, 150, 15], [0, 15, 125]]
    kv_1 = [[40, 0, 0], [0, 30, 5], [0, 5, 25]]
    law = position_position(kp_m, kv_m, kp_s, kv_s, kp_1, kv_1, kp_4, kv_4)
    z = close_loop(devices(), law).freqresp(OMEGA)
    assert_rel(z, eq17({**TABLE1, "k_pmzy": 30.0, "k_vmzy": 10.0}, 1j * OMEGA))
    # master 1 (x) and master 2 (y, z) are separate robots: no law term couples them here
    assert {(t.dst, t.src) for t in law.terms} == {
        ((0,), (0,)),
        ((1,), (1,)),
        ((2,), (2,)),
        ((0,), (2,)),
        ((1,), (2,)),
        ((2,), (0,)),
        ((2,), (1,)),
    }


def test_unknown_named_gain_is_rejected() -> None:
    with pytest.raises(GainError, match="k_pmxy"):
        position_position_named(k_pmxy=1.0)
