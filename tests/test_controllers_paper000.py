"""Paper 000: three masters coupled through a virtual mass-spring mesh, eqs. (24)-(25).

The reference eliminates the node states by solving the equations of (24)-(25), written out term
by term, as a 6x6 linear system (node positions and port forces) at each frequency.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.network import NPort
from controllers.port_impedance import close_loop
from controllers.virtual_environment import TABLE1, mesh, virtual_environment

M_MASTER = 1.6
OMEGA = np.array([0.5, 1.0, 2.0, 5.0])


def devices(m: float = M_MASTER) -> NPort:
    return NPort.from_rational([[([m, 0.0], [1.0]) if i == j else 0 for j in range(3)] for i in range(3)])


def reference(s: np.ndarray, p: dict, bm=(0, 0, 0), b0=(0, 0, 0), bc=None) -> np.ndarray:
    km, m0, k0, kc = np.asarray(p["Km"]), np.asarray(p["M0"]), np.asarray(p["K0"]), np.asarray(p["Kc"])
    bc = np.zeros((3, 3)) if bc is None else np.asarray(bc)
    out = np.empty((s.size, 3, 3), complex)
    for f, sk in enumerate(s):
        for col in range(3):
            v = np.zeros(3)
            v[col] = 1.0
            xh = v / sk
            # unknowns y = [x01, x02, x03, f1, f2, f3]
            a = np.zeros((6, 6), complex)
            r = np.zeros(6, complex)
            for i in range(3):
                cm = km[i] + bm[i] * sk
                # (24): M_mi s^2 x_hi = f_hi + (K_mi + b_mi s)(x_0i - x_hi)
                a[3 + i, 3 + i] = 1.0
                a[3 + i, i] = cm
                r[3 + i] = M_MASTER * sk**2 * xh[i] + cm * xh[i]
                # (25): M_0i s^2 x_0i = cm (x_hi - x_0i) + sum_j (K_ij + b_ij s)(x_0j - x_0i)
                #                       - (K_0i + b_0i s) x_0i
                a[i, i] += m0[i] * sk**2 + cm + k0[i] + b0[i] * sk
                for j in range(3):
                    if j != i:
                        cij = kc[i, j] + bc[i, j] * sk
                        a[i, i] += cij
                        a[i, j] -= cij
                r[i] = cm * xh[i]
            y = np.linalg.solve(a, r)
            out[f, :, col] = y[3:]
    return out


def assert_rel(actual: np.ndarray, expected: np.ndarray, rtol: float = 1e-9) -> None:
    err = np.linalg.norm(actual - expected, axis=(-2, -1)) / np.linalg.norm(expected, axis=(-2, -1))
    assert np.all(err <= rtol), err


@pytest.mark.parametrize("case", ["A", "B"])
def test_table1_physical_impedance(case: str) -> None:
    p = TABLE1[case]
    zc = close_loop(devices(), virtual_environment(**p))
    assert zc.rational is not None
    z = zc.freqresp(OMEGA)
    assert_rel(z, reference(1j * OMEGA, p))
    # zero dampers: a lossless reciprocal network (ERRATA): Re Z(jw) = 0 and Z symmetric
    assert np.all(z.real == 0)
    np.testing.assert_allclose(z, np.swapaxes(z, -1, -2), rtol=1e-12, atol=1e-12 * np.abs(z).max())


def test_table_a_poles_are_the_clamped_node_modes() -> None:
    """With the masters held, the symmetric mesh of Table 1 (A) has the common mode (K_m + K_0) / M_0 and
    a double mode (K_m + K_0 + 3 K_ij) / M_0. Every entry carries the one denominator s det(sI - A_mesh)
    (so that entries share their poles exactly), and after cancellation every entry sees each mode once
    (simple poles)."""
    from analysis.laurent import pole_orders

    zc = close_loop(devices(), virtual_environment(**TABLE1["A"]))
    w1, w2 = (260 + 15) / 0.4, (260 + 15 + 3 * 6) / 0.4
    expected = np.polymul([1, 0], np.polymul([1, 0, w1], np.polymul([1, 0, w2], [1, 0, w2])))
    dens = zc.rational.den.reshape(-1, zc.rational.den.shape[-1])
    for den in dens:
        den = np.trim_zeros(den, "f")
        np.testing.assert_allclose(den, expected, rtol=1e-12)
        # exact structure: the odd coefficients of the lossless mesh are exactly zero
        assert np.all(den[1::2] == 0)
    for pole in (1j * np.sqrt(w1), 1j * np.sqrt(w2), 0.0):
        assert np.max(pole_orders(zc.rational, pole)) == 1


def test_damped_mesh_and_masses() -> None:
    rng = np.random.default_rng(5)
    for _ in range(4):
        p = {
            "Km": rng.uniform(1, 300, 3),
            "M0": rng.uniform(0.1, 2, 3),
            "K0": rng.uniform(0, 30, 3),
            "Kc": mesh(
                3, {(0, 1): rng.uniform(0, 10), (1, 2): rng.uniform(0, 10), (0, 2): rng.uniform(0, 10)}
            ),
        }
        bm, b0 = rng.uniform(0, 5, 3), rng.uniform(0, 2, 3)
        bc = mesh(3, {(0, 1): rng.uniform(0, 1), (1, 2): rng.uniform(0, 1)})
        zc = close_loop(devices(), virtual_environment(**p, bm=bm, b0=b0, bc=bc))
        assert zc.rational is not None
        assert_rel(zc.freqresp(OMEGA), reference(1j * OMEGA, p, bm, b0, bc))
