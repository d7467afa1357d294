"""Block-port absolute stability (paper 002 Theorem 9, corrected) on eq. (17) and hand-built networks."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from paper_cases import (
    M_MASTER_002,
    M_SLAVE_002,
    master_gains,
    pd_network,
    slave_gains,
    table002,
    two_handed_3dof,
)

from analysis.criteria import block_two_port, llewellyn
from analysis.network import NPort

SQRT2 = np.sqrt(2.0)


def symmetrized(g: dict[str, float], key_m: str, key_1: str, key_s: str) -> np.ndarray:
    """By hand, with C4 = 2 C1 and D = diag(I, sqrt(2) I): [[K_m, -sqrt2 K_1], [-sqrt2 K_1, K_s]]."""
    k1 = slave_gains(g, key_1)
    return np.block([[master_gains(g, key_m), -SQRT2 * k1], [-SQRT2 * k1, slave_gains(g, key_s)]])


def free_poles(g: dict[str, float], damping: float) -> np.ndarray:
    """Closed-loop poles with dampers ``damping I`` on every DOF: M q'' + (Kv + b I) q' + Kp q = 0."""
    m = np.block([[M_MASTER_002, np.zeros((3, 3))], [np.zeros((3, 3)), M_SLAVE_002]])
    kp = np.block(
        [[master_gains(g, "pm"), -master_gains(g, "p4")], [-slave_gains(g, "p1"), slave_gains(g, "ps")]]
    )
    kv = np.block(
        [[master_gains(g, "vm"), -master_gains(g, "v4")], [-slave_gains(g, "v1"), slave_gains(g, "vs")]]
    ) + damping * np.eye(6)
    a = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.linalg.solve(m, kp), -np.linalg.solve(m, kv)]])
    return np.linalg.eigvals(a)


def test_table1_is_symmetrizable_but_unstable():
    """ERRATA: D = diag(I, sqrt(2) I); the residue at 0 and Re Z' both have a negative eigenvalue."""
    g = table002()
    r = block_two_port(two_handed_3dof(g))
    assert r.applicable
    np.testing.assert_allclose(r.extra["scaling"], [1.0, SQRT2], rtol=1e-9)
    assert r.verdict == "unstable" and r.failed == "D" and r.omega == 0.0 and r.margin == -np.inf
    k_min = np.linalg.eigvalsh(symmetrized(g, "pm", "p1", "ps"))[0]
    v_min = np.linalg.eigvalsh(symmetrized(g, "vm", "v1", "vs"))[0]
    assert k_min < 0 and v_min < 0
    rec = next(x for x in r.extra["residues"] if x["s"] == "s=0")
    assert rec["min_eig"] == pytest.approx(k_min, rel=1e-9)
    assert r.extra["frequency_margin"] == pytest.approx(
        v_min, rel=1e-6
    )  # Re Z'(j w) = [[Kvm, ...]] for all w
    # and it diverges with no terminations, and with unit dampers
    assert free_poles(g, 0.0).real.max() > 1.0 and free_poles(g, 1.0).real.max() > 1.0


def test_without_slave_xz_coupling_it_is_marginal():
    g = table002(psxz=0.0, vsxz=0.0)
    r = block_two_port(two_handed_3dof(g))
    assert r.verdict == "marginal" and r.holds and r.margin == 0.0
    assert np.linalg.eigvalsh(symmetrized(g, "pm", "p1", "ps"))[0] == pytest.approx(0.0, abs=1e-10)
    assert np.linalg.eigvalsh(symmetrized(g, "vm", "v1", "vs"))[0] == pytest.approx(0.0, abs=1e-10)
    assert free_poles(g, 1.0).real.max() < 1e-6


@pytest.mark.parametrize("d", [0.5, 10.0])
def test_local_damping_gives_a_damping_margin_equal_to_it(d):
    """With k_psxz = k_vsxz = 0, Re Z' = V0 + d I with V0 PSD singular: the damping margin is d."""
    g = table002(psxz=0.0, vsxz=0.0)
    for key in ("vmxx", "vmyy", "vmzz", "vsxx", "vsyy", "vszz"):
        g[key] += d
    r = block_two_port(two_handed_3dof(g))
    assert r.verdict == "stable" and r.margin == pytest.approx(d, rel=1e-9)


def test_kpmyz_300_is_not_absolutely_stable():
    g = table002(pmyz=300.0, pmzy=300.0)
    r = block_two_port(two_handed_3dof(g))
    assert r.verdict == "unstable" and r.failed == "D"
    assert 300.0 * 250.0 - 300.0**2 < 0  # the master's y-z stiffness block is indefinite
    assert free_poles(g, 1.0).real.max() > 0


def test_asymmetric_master_block_is_not_applicable():
    r = block_two_port(two_handed_3dof(table002(pmyz=300.0)))
    assert not r.applicable and r.verdict == "not_applicable" and r.failed == "B"


def test_boundary_in_the_slave_damping_flips_verdict():
    """With k_psxz = k_vsxz = 0, the x pivot of Re Z' is k_vsxx - 2 k_v1xx^2 / k_vmxx = k_vsxx - 40."""
    up = block_two_port(two_handed_3dof(table002(psxz=0.0, vsxz=0.0, vsxx=40.0 * (1 + 1e-6))))
    down = block_two_port(two_handed_3dof(table002(psxz=0.0, vsxz=0.0, vsxx=40.0 * (1 - 1e-6))))
    assert up.holds and not down.holds and down.failed == "E"


def _blocks(d_dof: np.ndarray, ports: list[int], rr: np.ndarray) -> NPort:
    """``D (I s + R + I / s) D^-1`` with the DOF scalings ``d_dof``."""
    n = d_dof.size
    sim = d_dof[:, None] / d_dof[None, :]
    return pd_network(sim * np.eye(n), sim * rr, sim * np.eye(n), ports=ports)


def test_three_blocks_and_the_scalar_similarity_requirement():
    rr = np.array([[2.0, 0.5, 0.2, 0.1], [0.5, 1.5, 0.0, 0.4], [0.2, 0.0, 1.0, 0.2], [0.1, 0.4, 0.2, 1.2]])
    lam = np.linalg.eigvalsh(rr)[0]
    scalar = _blocks(np.array([1.0, -2.0, -2.0, 0.5]), [1, 2, 1], rr)
    r = block_two_port(scalar)
    assert r.applicable and r.verdict == "stable" and r.margin == pytest.approx(lam, rel=1e-9)
    # a diagonal similarity that is not scalar on the 2-DOF block (which stays symmetric, being
    # diagonal): symmetrizable DOF by DOF, but not by a block-scalar similarity (condition A)
    per_dof = _blocks(np.array([1.0, -2.0, 3.0, 0.5]), [1, 2, 1], rr)
    r = block_two_port(per_dof)
    assert not r.applicable and r.failed == "A"
    r = block_two_port(NPort.from_rational(per_dof.rational, ports=[1, 1, 1, 1]))
    assert r.applicable and r.margin == pytest.approx(lam, rel=1e-9)
    # a similarity mixing the DOFs of a block breaks the block's symmetry (condition B)
    mixed = _blocks(
        np.array([1.0, -2.0, 3.0, 0.5]),
        [1, 2, 1],
        rr + np.array([[0, 0, 0, 0], [0, 0, 0.3, 0], [0, 0.3, 0, 0], [0, 0, 0, 0]]),
    )
    assert block_two_port(mixed).failed == "B"


def test_one_sided_block_coupling_decouples():
    """Z = [[Z11, 0], [Z21, Z22]]: det(Z + T) = det(Z11 + T1) det(Z22 + T2); margin from the diagonal."""
    z11 = np.array([[2.0, 0.5], [0.5, 1.0]])
    z22 = np.array([[3.0, -1.0], [-1.0, 0.7]])
    rr = np.block([[z11, np.zeros((2, 2))], [np.array([[5.0, 1.0], [-2.0, 4.0]]), z22]])
    net = pd_network(np.eye(4), rr, np.eye(4), ports=[2, 2])
    r = block_two_port(net)
    expected = min(np.linalg.eigvalsh(z11)[0], np.linalg.eigvalsh(z22)[0])
    assert r.verdict == "stable" and r.margin == pytest.approx(expected, rel=1e-9)
    assert r.extra["components"] == [1, 0] or r.extra["components"] == [0, 1]


coef = st.floats(-2.0, 2.0).map(lambda v: round(v, 3))


@settings(max_examples=30, deadline=None)
@given(st.lists(coef, min_size=12, max_size=12))
def test_scalar_two_port_agrees_with_llewellyn(x):
    m = np.array(x[0:4]).reshape(2, 2)
    v = np.array(x[4:8]).reshape(2, 2) + np.eye(2)
    k = np.array(x[8:12]).reshape(2, 2)
    net = pd_network(m @ m.T, v, k @ k.T)
    a, b = llewellyn(net), block_two_port(net)
    assert b.applicable and a.holds == b.holds
    if a.margin not in (0.0, -np.inf):
        assert b.margin == pytest.approx(a.margin, rel=1e-6, abs=1e-9)


def test_single_block_is_not_applicable():
    r = block_two_port(NPort.from_rational([[1.0, 0.0], [0.0, 1.0]], ports=[2]))
    assert not r.applicable and r.verdict == "not_applicable"


def _spd(x: list[float], shift: float) -> np.ndarray:
    a = np.array(x).reshape(3, 3)
    return a @ a.T + shift * np.eye(3)


def _with_eigs(x: list[float], eigs: list[float]) -> np.ndarray:
    q, _ = np.linalg.qr(np.array(x).reshape(3, 3) + 3 * np.eye(3))
    return q @ np.diag(eigs) @ q.T


unit = st.floats(-1.0, 1.0).map(lambda v: round(v, 3))
eig = st.sampled_from([-0.7, 0.0, 0.4, 2.0])


@settings(max_examples=25, deadline=None)
@given(
    st.lists(unit, min_size=36, max_size=36),
    st.lists(eig, min_size=3, max_size=3),
    st.lists(eig, min_size=3, max_size=3),
    st.sampled_from([0.5, 2.0, 3.0]),
)
def test_erratum_002_schur_conditions(x, ep, ev, ratio):
    """ERRATA 002: with C4 = r C1 (all blocks symmetric), absolutely stable iff
    K_ps - r K_p1 K_pm^-1 K_p1 >= 0 and K_vs - r K_v1 K_vm^-1 K_v1 >= 0 (K_pm, K_vm > 0)."""
    kpm, kvm = _spd(x[0:9], 0.5), _spd(x[9:18], 0.5)
    kp1, kv1 = _with_eigs(x[18:27], [1.0, -0.5, 2.0]), _with_eigs(x[27:36], [0.8, 1.5, -0.3])
    e_p, e_v = _with_eigs(x[9:18], ep), _with_eigs(x[0:9], ev)
    kps = ratio * kp1 @ np.linalg.solve(kpm, kp1) + e_p
    kvs = ratio * kv1 @ np.linalg.solve(kvm, kv1) + e_v
    mass = np.block([[_spd(x[18:27], 1.0), np.zeros((3, 3))], [np.zeros((3, 3)), _spd(x[27:36], 1.0)]])
    kp = np.block([[kpm, -ratio * kp1], [-kp1, kps]])
    kv = np.block([[kvm, -ratio * kv1], [-kv1, kvs]])
    r = block_two_port(pd_network(mass, kv, kp, ports=[3, 3]))
    assert r.applicable
    np.testing.assert_allclose(r.extra["scaling"], [1.0, np.sqrt(ratio)], rtol=1e-8)
    if min(ep) < 0:
        assert r.verdict == "unstable" and r.failed == "D"
    elif min(ev) < 0:
        assert r.verdict == "unstable" and r.failed == "E"
    else:
        sym_v = np.block([[kvm, -np.sqrt(ratio) * kv1], [-np.sqrt(ratio) * kv1, kvs]])
        lam = np.linalg.eigvalsh(sym_v)[0]  # Re Z'(j w) for every w, by hand
        if min(ev) == 0:
            assert r.verdict == "marginal"
        else:
            assert r.verdict == "stable" and r.margin == pytest.approx(lam, rel=1e-6)
