"""Witness construction: positive-real realizations and destabilizing terminations, checked directly.

Every check evaluates the produced coefficient lists with ``np.polyval`` and numpy linear algebra
(independently of the network classes and the descriptor pencil).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis import descriptor as cl
from analysis import witness as wit
from analysis.mu import damping_margin_batch, mu_lower_batch
from analysis.network import NPort


def _eval(entries: list[list[dict]], s: np.ndarray) -> np.ndarray:
    n = len(entries)
    out = np.empty((s.size, n, n), dtype=complex)
    for i in range(n):
        for j in range(n):
            out[:, i, j] = np.polyval(entries[i][j]["num"], s) / np.polyval(entries[i][j]["den"], s)
    return out


def _positive_real(entries: list[list[dict]], delta: float = 0.0) -> float:
    """Smallest eigenvalue of He T(jw) on a dense grid (and poles in the closed left half-plane)."""
    for row in entries:
        for e in row:
            if len(e["den"]) > 1:
                assert np.all(np.roots(e["den"]).real <= 1e-12)
    w = np.concatenate([np.geomspace(1e-5, 1e6, 6000), np.linspace(0.1, 20, 4000)])
    t = _eval(entries, 1j * w)
    return float(np.min(np.linalg.eigvalsh((t + np.conj(np.swapaxes(t, -1, -2))) / 2))) + delta


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 3), st.floats(0.05, 50.0))
def test_pr_realization_interpolates_and_is_positive_real(seed: int, m: int, omega: float) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(m, m)) + 1j * rng.normal(size=(m, m))
    herm = (x + x.conj().T) / 2
    t0 = x - np.linalg.eigvalsh(herm)[0] * np.eye(m) + rng.uniform(0.05, 1.0) * np.eye(m)  # He t0 > 0
    lam0 = np.linalg.eigvalsh((t0 + t0.conj().T) / 2)[0]
    for delta, resonant in ((0.0, 0.0), (-0.3 * lam0, 0.0), (0.2, 0.0), (-0.3 * lam0, 0.5 * lam0)):
        entries = wit.pr_realization(t0, omega, delta, resonant)
        np.testing.assert_allclose(
            _eval(entries, np.array([1j * omega]))[0], t0 + delta * np.eye(m), atol=1e-9
        )
        # He T(jw) >= lambda_min(He t0) + delta - resonant on the whole axis
        assert _positive_real(entries) >= lam0 + delta - resonant - 1e-9


def test_blocks_from_the_optimal_scaling_make_the_loop_singular() -> None:
    rng = np.random.default_rng(4)
    for ports in ((1, 1), (1, 1, 1), (2, 1)):
        n = sum(ports)
        found = 0
        for _ in range(30):
            z = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n)) + 0.5 * np.eye(n)
            eps, x = damping_margin_batch(z[None], ports)
            if eps[0] >= -1e-3:
                continue
            blocks = wit.blocks_from_eigvec(z, x[0], ports)
            assert blocks is not None
            t = np.zeros((n, n), dtype=complex)
            off = np.concatenate([[0], np.cumsum(ports)])
            for k, blk in enumerate(blocks):
                assert np.linalg.eigvalsh((blk + blk.conj().T) / 2)[0] > 0
                t[off[k] : off[k + 1], off[k] : off[k + 1]] = blk
            sv = np.linalg.svd(z + t, compute_uv=False)
            assert sv[-1] < 1e-10 * sv[0]
            found += 1
        assert found >= 5


def test_blocks_from_delta_in_the_networks_own_form() -> None:
    rng = np.random.default_rng(5)
    z = rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3))
    y = np.linalg.inv(z)
    s_y = (y - np.eye(3)) @ np.linalg.inv(y + np.eye(3))
    low, delta = mu_lower_batch(s_y[None], (1, 1, 1))
    assert low[0] > 1
    # admittance roles: T0 = (I + Delta)(I - Delta)^-1 is the termination's admittance, inverted here
    blocks = wit.blocks_from_delta(delta[0], (1, 1, 1), np.ones(3, dtype=int))
    t = np.diag([b[0, 0] for b in blocks])
    assert np.all(np.diag(t).real > 0)
    assert np.linalg.svd(z + t, compute_uv=False)[-1] < 1e-10 * np.linalg.norm(z)


def test_frequency_witness_for_a_static_network_needs_its_own_dynamics() -> None:
    # [[1, a], [1, 1]] with a > 1: at every frequency T0 = c I (real) with det(Z + T0) = 0
    net = NPort.from_rational([[1.0, 1.2], [1.0, 1.0]])
    z = net.freqresp(np.array([2.0]))
    eps, x = damping_margin_batch(z, (1, 1))
    blocks = wit.blocks_from_eigvec(z[0], x[0], (1, 1))
    w = wit.frequency_witness(net, 2.0, blocks, cl.descriptor_of(net))
    assert w.verified and w.pole.real > 0 and w.extra["resonant"] > 0
    t = np.diag([_eval(tk, np.array([w.pole]))[0][0, 0] for tk in w.terminations])
    zz = np.array([[1.0, 1.2], [1.0, 1.0]])
    assert abs(np.linalg.det(zz + t)) < 1e-9 * np.linalg.norm(t) ** 2
    for tk in w.terminations:
        assert _positive_real(tk) >= 0


def test_large_dampers_expose_an_rhp_pole_of_the_network() -> None:
    # Z = 1 + 2/(s - 1): Z + R = (R + 1)(s - 1 + 2/(R + 1))/(s - 1): RHP root 1 - 2/(R + 1) for R > 1
    net = NPort.from_rational([[{"num": [1.0, 1.0], "den": [1.0, -1.0]}]])
    w = wit.large_damper_witness(net, 1.0, cl.descriptor_of(net))
    assert w is not None and w.verified
    r = w.terminations[0][0][0]["num"][0]
    assert w.pole.real == pytest.approx(1 - 2 / (r + 1), rel=1e-9)


def test_unit_damper_witness_reports_the_pole() -> None:
    net = NPort.from_rational([[{"num": [1.0, -2.0, 3.0], "den": [1.0, 1.0]}]])  # (s^2 - 2 s + 3)/(s + 1)
    poles = cl.unit_damper_poles(net)
    w = wit.unit_damper_witness(net, poles, cl.descriptor_of(net))
    ref = np.roots(np.polyadd([1.0, -2.0, 3.0], [1.0, 1.0]))  # s^2 - s + 4
    assert w.verified and w.kind == "unit_dampers"
    assert min(abs(w.pole - r) for r in ref) < 1e-9
