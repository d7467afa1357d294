"""Three-port absolute stability (paper 000 Theorem 1, corrected and as printed)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from paper_cases import (
    dual_user_peb,
    pd_network,
    resistive_three_port,
    trilateral_mesh,
    trilateral_mesh_direct,
)

from analysis import immittance as imm
from analysis.criteria import block_two_port, nport_passivity, three_port, three_port_printed
from analysis.criteria.frequency_sweep import NOISE_EXACT, RTOL, default_grid
from analysis.network import NPort, RationalMatrix


@pytest.mark.parametrize("table", ["A", "B"])
def test_paper000_model_matches_the_6dof_equations(table):
    net = trilateral_mesh(table)
    w = np.array([0.05, 1.0, 7.3, 26.0, 27.5, 90.0])
    z = net.freqresp(w)
    np.testing.assert_allclose(z, trilateral_mesh_direct(1j * w, table), rtol=1e-9)
    np.testing.assert_allclose(z, np.swapaxes(z, 1, 2), rtol=1e-12)  # reciprocal
    assert np.abs(z.real).max() <= 1e-9 * np.abs(z).max()  # lossless


@pytest.mark.parametrize("table", ["A", "B"])
def test_paper000_tables_are_marginally_stable(table):
    """ERRATA: the physical model is symmetric and lossless, so (A) and (B) are equally marginal."""
    net = trilateral_mesh(table)
    r = three_port(net)
    assert r.applicable and r.holds and r.verdict == "marginal" and r.margin == 0.0
    assert all(rec["min_eig"] >= -1e-7 for rec in r.extra["residues"])
    assert {rec["s"] for rec in r.extra["residues"]} >= {"s=0", "s=inf"}
    p = nport_passivity(net)
    assert p.verdict == "passive" and p.extra["min_eig"] == 0.0
    assert three_port_printed(net).holds


def test_erratum_counterexample_printed_form_is_wrong():
    net = resistive_three_port(1.2, -1.0)
    printed = three_port_printed(net)
    assert printed.verdict == "stable"  # (16a)-(16e) all positive with principal square roots
    # by hand: (16e) = 1.2^3 - 3 * 1.2 * 1 + 2 * 1 * 1 * 1 = 0.128 > 0, reported divided by T^2 with
    # T^2 = ||[[1.2, 1, 1], [1, 1.2, 1], [1, 1, 1.2]]||_F^2 = 3 * 1.44 + 6
    assert printed.extra["conditions"]["(16e)"] * (3 * 1.44 + 6) == pytest.approx(0.128)
    r = three_port(net)
    assert r.verdict == "unstable" and r.failed == "(16e)"
    assert r.margin == pytest.approx(1.2 - 2.0)  # eigenvalue of Z along (1, 1, 1)
    # independent witnesses: resistors 0.8 on every port make Z + T singular (a static equilibrium
    # with non-zero velocities); resistor + inductor terminations 0.5 + L s on every port give a
    # closed-loop pole s = -eig(Z + 0.5 I) / L in the right half-plane
    z = net.freqresp([1.0])[0].real
    assert np.linalg.det(z + 0.8 * np.eye(3)) == pytest.approx(0.0, abs=1e-12)
    poles = np.linalg.eigvals(-(z + 0.5 * np.eye(3))) / 0.2
    assert poles.real.max() == pytest.approx(0.3 / 0.2)


def test_boundary_of_the_resistive_three_port_flips_verdict():
    """Diagonal d, couplings -1: eigenvalues d - 2 and d + 1; the boundary is d = 2."""
    assert three_port(resistive_three_port(2.0 * (1 + 1e-6))).verdict == "stable"
    assert three_port(resistive_three_port(2.0 * (1 - 1e-6))).verdict == "unstable"


def test_hybrid_form_remark_1():
    """The same test on the hybrid matrix (port 1 effort-driven) gives the same verdict."""
    z = resistive_three_port().freqresp([1.0])[0].real
    h = imm.z2h(z, [0]).real
    hyb = NPort.from_rational(h.tolist(), form="hybrid", effort_ports=[0])
    r = three_port(hyb)
    assert r.applicable and r.verdict == "unstable"
    stable = resistive_three_port(2.5)
    hs = NPort.from_rational(
        imm.z2h(stable.freqresp([1.0])[0].real, [0]).real.tolist(), form="hybrid", effort_ports=[0]
    )
    assert three_port(hs).verdict == "stable" and three_port(stable).verdict == "stable"
    lossless = trilateral_mesh("B").to("hybrid", effort_ports=[0])
    assert three_port(lossless).verdict == "marginal"


def test_absolutely_stable_but_not_passive_peb():
    """ERRATA 001: alpha = 1/2, Kv = tau Kp: absolutely stable (marginal) for any Kp, not passive."""
    kp, tau = np.array([3.0, 7.0, 12.0]), 0.4
    net = dual_user_peb(kp=kp, kv=tau * kp)
    r = three_port(net)
    assert r.applicable and r.holds and r.verdict == "marginal"
    assert block_two_port(NPort.from_rational(net.rational, ports=[1, 1, 1])).verdict == "marginal"
    assert nport_passivity(net).verdict == "not_passive"
    # by hand: Z_eq = diag(M) s + (1 + tau s)/s * P with P = diag(sqrt Kp) W diag(sqrt Kp) >= 0, singular
    w = np.array([[1.0, -0.5, -0.5], [-0.5, 1.0, -0.5], [-0.5, -0.5, 1.0]])
    pm = np.sqrt(kp)[:, None] * w * np.sqrt(kp)[None, :]
    assert np.linalg.eigvalsh(pm)[0] == pytest.approx(0.0, abs=1e-12)
    # and unit dampers on every port keep it stable: M q'' + (Kv W + I) q' + Kp W q = 0
    m = np.diag([0.7, 0.9, 0.5])
    a = np.block(
        [
            [np.zeros((3, 3)), np.eye(3)],
            [-np.linalg.solve(m, kp[:, None] * w), -np.linalg.solve(m, tau * kp[:, None] * w + np.eye(3))],
        ]
    )
    assert np.linalg.eigvals(a).real.max() <= 1e-9


def test_symmetrization_condition_fails_for_unequal_authority():
    """alpha = 0.3: Z13 Z21 Z32 = -a^2 (1-a) C1 C2 Cs and Z12 Z23 Z31 = -a (1-a)^2 C1 C2 Cs.

    The relative residual of (15) is |a - (1 - a)| / (a + 1 - a) = |2a - 1| = 0.4.
    """
    r = three_port(dual_user_peb(alpha=0.3))
    assert not r.applicable and r.holds is None and r.verdict == "not_applicable" and r.failed == "(15)"
    assert r.extra["symmetrization_residual"] == pytest.approx(0.4, rel=1e-6)


def test_zero_couplings():
    # Ku's chain (Z13 = Z31 = 0): Z_eq couples 1-2 by sqrt(a b) and 2-3 by sqrt(c d)
    chain = NPort.from_rational([[2.0, 1.0, 0.0], [4.0, 3.0, 2.0], [0.0, 0.5, 1.5]])
    ref = np.array([[2.0, 2.0, 0.0], [2.0, 3.0, 1.0], [0.0, 1.0, 1.5]])
    assert three_port(chain).margin == pytest.approx(np.linalg.eigvalsh(ref)[0])
    # Z12 = 0 and Z32 = 0: both cycle products vanish, p12 = p23 = 0, p13 = 1
    one_sided = NPort.from_rational([[2.0, 0.0, 1.0], [5.0, 3.0, 0.5], [1.0, 0.0, 2.0]])
    r = three_port(one_sided)
    assert r.verdict == "stable" and r.margin == pytest.approx(1.0)
    # principal minors of Z and of Z_eq = [[2, 0, 1], [0, 3, 0], [1, 0, 2]] agree (det(Z + T) = det(Z_eq + T))
    z = one_sided.freqresp([1.0])[0].real
    zeq = np.array([[2.0, 0.0, 1.0], [0.0, 3.0, 0.0], [1.0, 0.0, 2.0]])
    for idx in ([0, 1], [0, 2], [1, 2], [0, 1, 2]):
        assert np.linalg.det(z[np.ix_(idx, idx)]) == pytest.approx(np.linalg.det(zeq[np.ix_(idx, idx)]))


def _sym(x: list[float]) -> np.ndarray:
    a = np.array(x).reshape(3, 3)
    return 0.5 * (a + a.T)


coef = st.floats(-2.0, 2.0).map(lambda v: round(v, 3))


@settings(max_examples=30, deadline=None)
@example(
    r=[0.5, 0.779, 0.316, -1.824, 0, 1.145, 1, -0.078, 0],
    lk=[0, 0, 0, 0, 0, 1, 0.008, 0, 0],
    d=[1, 1, 1],
    signs=[False, False, False],
)  # lambda_min(R) = 8.5e-5 inside the band set by a 6.4e-5 mass next to a 1 kg one (was flaky)
@given(
    st.lists(coef, min_size=9, max_size=9),
    st.lists(coef, min_size=9, max_size=9),
    st.lists(st.floats(0.2, 3.0).map(lambda v: round(v, 3)), min_size=3, max_size=3),
    st.lists(st.booleans(), min_size=3, max_size=3),
)
def test_diagonally_similar_networks(r, lk, d, signs):
    """Z = D S D^-1, S = L L^T s + R + (L L^T + I) / s symmetric: margin lambda_min(R), whatever D."""
    dd = np.array(d) * np.where(signs, -1.0, 1.0)
    rr = _sym(r) + np.eye(3)
    lm = np.array(lk).reshape(3, 3)
    mass = lm @ lm.T
    sim = dd[:, None] / dd[None, :]
    net = pd_network(sim * mass, sim * rr, sim * (mass + np.eye(3)))
    res = three_port(net)
    expected = np.linalg.eigvalsh(rr)[0]
    assert res.applicable
    # The documented zero band (frequency_sweep.tolerance): RTOL of the tested real part plus the
    # rounding floor NOISE_EXACT of |Z| -- which grows like the largest mass times the grid's top
    # frequency. Inside it a positive lambda_min(R) reads as marginal, never as a failure.
    grid = default_grid(net)
    zmax = float(np.max(np.linalg.norm(net.freqresp(grid[-1:]), axis=(-2, -1))))
    band = max(1e-6, 2.0 * (NOISE_EXACT * zmax + RTOL * np.linalg.norm(rr)))
    blk = block_two_port(NPort.from_rational(net.rational, ports=[1, 1, 1]))
    assert blk.verdict == res.verdict
    if abs(expected) > band:
        assert res.holds == (expected > 0)
        assert res.margin == pytest.approx(expected, rel=1e-6)
        assert blk.margin == pytest.approx(expected, rel=1e-6)
    elif expected > 0:
        assert res.verdict in ("stable", "marginal") and res.margin >= 0.0


def test_residue_of_z_eq_must_be_psd():
    """Z = D (K/s) D^-1 with K symmetric indefinite: Re Z_eq = 0 but the residue fails."""
    k = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.5], [0.0, 0.5, 1.0]])
    dd = np.array([1.0, -2.0, 0.5])
    net = pd_network(np.eye(3), np.zeros((3, 3)), dd[:, None] * k / dd[None, :])
    r = three_port(net)
    assert r.verdict == "unstable" and r.failed == "residue" and r.omega == 0.0
    assert r.extra["residues"][0]["min_eig"] == pytest.approx(np.linalg.eigvalsh(k)[0])


def test_not_applicable_for_other_port_counts():
    net = NPort.from_rational(RationalMatrix.from_entries([[1.0, 0.0], [0.0, 1.0]]))
    for crit in (three_port, three_port_printed):
        r = crit(net)
        assert not r.applicable and r.verdict == "not_applicable"
