"""The exact absolute-stability test against independently derived verdicts and margins.

References used here (each computed in the test with numpy only, never through the code under
test): the analytic damping margin of reciprocal RLC networks (``lambda_min(B)``), Llewellyn's
conditions for scalar two-ports on a dense grid, closed-loop roots of polynomial determinants
under sampled passive terminations, the analytic value of a narrow resonant violation, and
hand-derived boundaries.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from polyref import polynomial_det

from analysis.exact import absolute_stability
from analysis.frequency import frequency_grid
from analysis.network import NetworkError, NPort, RationalMatrix

# ---------------------------------------------------------------------------- independent helpers
_pdet = polynomial_det


def _eval_entries(entries: list[list[dict]], s: np.ndarray) -> np.ndarray:
    """Evaluate nested {num, den} entries with np.polyval (independent of the network classes)."""
    n = len(entries)
    out = np.empty((s.size, n, n), dtype=complex)
    for i in range(n):
        for j in range(n):
            e = entries[i][j]
            out[:, i, j] = np.polyval(e["num"], s) / np.polyval(e.get("den", [1.0]), s)
    return out


def _rlc(rng: np.random.Generator, n: int, lam_b: float) -> tuple[list[list[dict]], np.ndarray]:
    """Reciprocal ``M s + B + K/s + sum_i a_i c_i c_i^T / (s + p_i)`` with ``lambda_min(B) = lam_b``."""
    g, h, k = (rng.normal(size=(n, n)) for _ in range(3))
    m, kk = g @ g.T + 0.1 * np.eye(n), k @ k.T
    b = h @ h.T
    b = b - np.linalg.eigvalsh(b)[0] * np.eye(n) + lam_b * np.eye(n)
    p = rng.uniform(0.2, 5.0, size=2)
    a = rng.uniform(0.5, 3.0, size=2)
    c = rng.normal(size=(2, n))
    den = np.polymul([1.0, 0.0], np.poly(-p))
    entries = []
    for i in range(n):
        row = []
        for j in range(n):
            num = np.polymul([m[i, j], b[i, j], kk[i, j]], np.poly(-p))
            for t in range(2):
                other = np.poly(-np.delete(p, t))
                num = np.polyadd(num, a[t] * c[t, i] * c[t, j] * np.polymul([1.0, 0.0], other))
            row.append({"num": list(num), "den": list(den)})
        entries.append(row)
    return entries, b


def _common_denominator(
    rng: np.random.Generator, n: int, diag: float
) -> tuple[list[list[dict]], list, np.ndarray]:
    den = np.poly(-rng.uniform(0.3, 3.0, size=2))
    nums = [[rng.normal(size=3) for _ in range(n)] for _ in range(n)]
    for i in range(n):
        nums[i][i] = nums[i][i] + diag * den
    return [[{"num": list(nums[i][j]), "den": list(den)} for j in range(n)] for i in range(n)], nums, den


def _rhp_with_terminations(nums: list, den: np.ndarray, lrk: np.ndarray) -> float:
    """Largest real part of the roots of det(s N + d diag(L s^2 + R s + K)) (T_k = (L s^2 + R s + K)/s)."""
    n = len(nums)
    pm = [
        [
            np.polyadd(np.polymul([1.0, 0.0], nums[i][j]), np.polymul(den, lrk[i]) if i == j else 0.0)
            for j in range(n)
        ]
        for i in range(n)
    ]
    return float(np.max(np.roots(np.trim_zeros(_pdet(pm), "f")).real))


def _check_witness(entries: list[list[dict]], res) -> None:
    """The witness's terminations are positive real and close the loop with an RHP pole."""
    w = res.witness
    assert w is not None and w.verified
    assert w.pole.real > 0
    n = len(entries)
    blocks = [np.atleast_2d(_eval_entries(t, np.array([w.pole]))[0]) for t in w.terminations]
    t_full = np.zeros((n, n), dtype=complex)
    off = 0
    for blk in blocks:
        m = blk.shape[0]
        t_full[off : off + m, off : off + m] = blk
        off += m
    z = _eval_entries(entries, np.array([w.pole]))[0]
    sv = np.linalg.svd(z + t_full, compute_uv=False)
    assert sv[-1] <= 1e-7 * (np.linalg.norm(z) + np.linalg.norm(t_full))
    omega = np.concatenate([np.geomspace(1e-4, 1e5, 4000), [w.omega or 1.0]])
    for t in w.terminations:  # positive real: Hermitian part >= 0 on the axis, poles in Re s <= 0
        vals = _eval_entries(t, 1j * omega)
        herm = (vals + np.conj(np.swapaxes(vals, -1, -2))) / 2
        assert np.min(np.linalg.eigvalsh(herm)) >= -1e-9 * max(1.0, np.max(np.abs(vals)))
        for row in t:
            for e in row:
                assert np.all(np.roots(e["den"]).real <= 1e-9) if len(e["den"]) > 1 else True


# ---------------------------------------------------------------------------- reciprocal networks
@settings(max_examples=20, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([(1, 1), (1, 1, 1), (2, 1), (3,)]),
    st.sampled_from([-0.6, -0.1, 0.0, 0.05, 0.4, 1.5]),
)
def test_reciprocal_networks_are_absolutely_stable_iff_passive(seed: int, ports, lam_b: float) -> None:
    rng = np.random.default_rng(seed)
    entries, b = _rlc(rng, sum(ports), lam_b)
    res = absolute_stability(NPort.from_rational(entries, ports=ports))
    lam = np.linalg.eigvalsh(b)[0]  # He Z(jw) = B + PSD terms vanishing as w -> infinity
    assert res.exact
    if lam_b > 0:
        assert res.verdict == "stable"
        assert res.damping_margin == pytest.approx(lam, rel=1e-6, abs=1e-9)
    elif lam_b == 0:
        assert res.verdict == "marginal"
        assert res.damping_margin == 0.0
    else:
        assert res.verdict == "unstable"
        assert res.damping_margin == pytest.approx(lam, rel=1e-6)
        _check_witness(entries, res)
    assert res.mu_peak_lower == pytest.approx(res.mu_peak, rel=1e-6)


# ---------------------------------------------------------------------------- passive networks
@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([(1, 1), (1, 1, 1), (2, 1), (1, 1, 1, 1)]), st.booleans())
def test_passive_nonreciprocal_networks_are_never_unstable(seed: int, ports, strict: bool) -> None:
    rng = np.random.default_rng(seed)
    n, nx = sum(ports), 4
    j = rng.normal(size=(nx, nx))
    r = rng.normal(size=(nx, nx))
    a = (j - j.T) - (r @ r.T + 0.2 * np.eye(nx))  # port-Hamiltonian J - R
    g = rng.normal(size=(nx, n))
    dk = rng.normal(size=(n, n))
    ds = rng.normal(size=(n, n))
    ds = ds @ ds.T + (0.3 if strict else 0.0) * np.eye(n)
    d = ds + (dk - dk.T)
    if not strict:
        ds = ds - np.linalg.eigvalsh(ds)[0] * np.eye(n)  # singular He D: margin may be zero
        d = ds + (dk - dk.T)
    res = absolute_stability(NPort.from_control(control.ss(a, g, g.T, d), ports=ports))
    assert res.verdict in ("stable", "marginal", "inconclusive" if len(ports) > 3 else "marginal")
    assert res.verdict != "unstable"
    assert res.terminated_stable and not res.terminated_stable_assumed
    # He Z = G^T (jw - A)^-1 2R (jw - A)^-H G + He D >= He D, and eps(w) <= lambda_min(He Z_kk)
    assert res.damping_margin >= np.linalg.eigvalsh((d + d.T) / 2)[0] - 1e-9
    omega = np.geomspace(1e-3, 1e3, 400)
    zv = (
        g.T @ np.linalg.solve(1j * omega[:, None, None] * np.eye(nx) - a, np.broadcast_to(g, (400, nx, n)))
        + d
    )
    offs = np.concatenate([[0], np.cumsum(ports)])
    for lo, hi in zip(offs[:-1], offs[1:], strict=True):
        blk = zv[:, lo:hi, lo:hi]
        ceiling = np.min(np.linalg.eigvalsh((blk + np.conj(np.swapaxes(blk, -1, -2))) / 2)[:, 0])
        assert res.damping_margin <= ceiling + 1e-9


# ---------------------------------------------------------------------------- nonreciprocal networks
@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([2, 3]), st.sampled_from([0.3, 1.0, 2.5]))
def test_verdict_agrees_with_sampled_passive_terminations(seed: int, n: int, diag: float) -> None:
    rng = np.random.default_rng(seed)
    entries, nums, den = _common_denominator(rng, n, diag)
    res = absolute_stability(NPort.from_rational(entries))
    unit = _rhp_with_terminations(nums, den, np.tile([0.0, 1.0, 0.0], (n, 1)))
    assert res.terminated_stable == (unit <= 1e-9)
    found = unit > 1e-9
    for _ in range(25):
        lrk = 10.0 ** rng.uniform(-2, 2, size=(n, 3)) * (rng.uniform(size=(n, 3)) < 0.8)
        found |= _rhp_with_terminations(nums, den, lrk) > 1e-7
    if found:
        assert res.verdict == "unstable"
    if res.verdict == "unstable":
        _check_witness(entries, res)
        assert res.mu_peak > 1.0 or not res.terminated_stable
    else:
        assert res.mu_peak <= 1.0 + 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.2, 3.0))
def test_llewellyn_agrees_on_scalar_two_ports(seed: int, diag: float) -> None:
    rng = np.random.default_rng(seed)
    entries, _, _ = _common_denominator(rng, 2, diag)
    omega = np.concatenate([[1e-6], np.geomspace(1e-3, 1e3, 20000), [1e6]])
    z = _eval_entries(entries, 1j * omega)
    r11, r22 = z[:, 0, 0].real, z[:, 1, 1].real
    p = z[:, 0, 1] * z[:, 1, 0]
    third = 2 * r11 * r22 - p.real - np.abs(p)
    size = np.max(np.abs(z))
    llew = min(r11.min(), r22.min(), third.min() / size)
    assume(abs(llew) > 1e-3 * size)  # stay off the boundary (grid resolution)
    res = absolute_stability(NPort.from_rational(entries))
    assert (res.verdict == "unstable") == (llew < 0)
    # the margin is the minimum of Llewellyn's bound written as a margin
    closed = (r11 + r22) / 2 - np.sqrt(((r11 - r22) / 2) ** 2 + (np.abs(p) + p.real) / 2)
    assert res.damping_margin <= closed.min() + 1e-9
    assert res.damping_margin >= closed.min() - 1e-4 * size


# ---------------------------------------------------------------------------- narrow bands, limits
def test_narrow_resonant_violation_band_is_found() -> None:
    # z11 = 1 - 1.003 (2 zeta w0 s) / (s^2 + 2 zeta w0 s + w0^2): Re z11 < 0 only for |w/w0 - 1| < 5.5e-5
    zeta, w0 = 1e-3, 37.0
    q = [1.0, 2 * zeta * w0, w0**2]
    z11 = {"num": list(np.polysub(q, [0.0, 1.003 * 2 * zeta * w0, 0.0])), "den": q}
    entries = [[z11, {"num": [0.05]}], [{"num": [0.02]}, {"num": [1.5]}]]
    res = absolute_stability(NPort.from_rational(entries))
    local = w0 * (1 + np.linspace(-2e-4, 2e-4, 40001))
    z = _eval_entries(entries, 1j * local)
    r11, r22 = z[:, 0, 0].real, z[:, 1, 1].real
    p = z[:, 0, 1] * z[:, 1, 0]
    closed = (r11 + r22) / 2 - np.sqrt(((r11 - r22) / 2) ** 2 + (np.abs(p) + p.real) / 2)
    band = local[closed < 0]
    assert (band.max() - band.min()) / w0 < 2e-4  # the violation really is narrow
    assert res.verdict == "unstable"
    assert band.min() <= res.omega_margin <= band.max()
    assert res.damping_margin == pytest.approx(closed.min(), abs=1e-8)
    _check_witness(entries, res)


def test_lossless_and_limit_marginal_networks() -> None:
    m = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.2], [0.0, 0.2, 1.5]])
    k = np.array([[30.0, -10.0, -5.0], [-10.0, 20.0, -3.0], [-5.0, -3.0, 12.0]])
    ms = NPort.from_rational(
        [[{"num": [m[i, j], 0.0, k[i, j]], "den": [1.0, 0.0]} for j in range(3)] for i in range(3)]
    )
    res = absolute_stability(ms)
    assert res.verdict == "marginal" and res.damping_margin == 0.0
    assert res.mu_peak == pytest.approx(1.0, abs=1e-9)
    assert res.terminated_stable and res.witness is None
    rc = absolute_stability(
        NPort.from_rational([[{"num": [1.0], "den": [1.0, 1.0]}]])
    )  # Re = 1/(1 + w^2) -> 0
    assert rc.verdict == "marginal" and rc.omega_margin == np.inf
    damper = absolute_stability(NPort.from_rational([[{"num": [2.0, 3.0]}]]))  # 2 s + 3: margin 3 everywhere
    assert damper.verdict == "stable" and damper.damping_margin == pytest.approx(3.0, abs=1e-12)


def test_explicit_default_grid_gives_the_same_decision() -> None:
    # heavy and stiff: at the default grid's far end points |Z| ~ 5e14, rounding there (1e-13 |Z|)
    # exceeds the margin of 9.8 N s/m, which must not make it "marginal"
    m, kv = np.diag([10.0, 20.0, 15.0]), np.full((3, 3), -1.0) + np.diag([13.0, 12.0, 14.0])
    kp = 1e8 * np.eye(3)
    net = NPort.from_rational([[{"num": [m[i, j], kv[i, j], kp[i, j]], "den": [1.0, 0.0]} for j in range(3)]
                               for i in range(3)])  # fmt: skip
    lam = np.linalg.eigvalsh(kv)[0]  # reciprocal: the margin is lambda_min(K_v) = 9.79
    for grid in (None, frequency_grid(net.characteristic_frequencies())):
        res = absolute_stability(net, grid=grid)
        assert res.verdict == "stable"
        assert res.damping_margin == pytest.approx(lam, abs=1e-9)


def test_unilateral_coupling_is_scaled_away() -> None:
    entries = [
        [{"num": [1.0, 2.0]}, {"num": [0.0]}],
        [{"num": [5.0], "den": [1.0, 1.0]}, {"num": [1.0, 3.0]}],
    ]
    res = absolute_stability(NPort.from_rational(entries))
    assert res.verdict == "stable"
    assert res.damping_margin == pytest.approx(2.0, abs=1e-9)  # min(Re z11, Re z22)


def test_boundary_flips_the_verdict() -> None:
    # static [[1, a], [1, 1]], a > 0: eps = 1 - sqrt(a), boundary a = 1. By hand,
    # S = (Z - I)(Z + I)^-1 = [[-a, 2a], [2, -a]] / (4 - a); balancing the couplings to 2 sqrt(a)
    # makes it symmetric, so mu = (a + 2 sqrt(a)) / (4 - a) = sqrt(a) / (2 - sqrt(a)).
    for a, verdict in ((1 - 2e-6, "stable"), (1 + 2e-6, "unstable")):
        res = absolute_stability(NPort.from_rational([[1.0, a], [1.0, 1.0]]))
        assert res.verdict == verdict
        assert res.damping_margin == pytest.approx(1 - np.sqrt(a), abs=1e-12)
        assert res.mu_peak == pytest.approx(np.sqrt(a) / (2 - np.sqrt(a)), rel=1e-12)
        assert res.mu_peak_lower == pytest.approx(res.mu_peak, rel=1e-9)


def test_unit_damper_instability_and_its_witness() -> None:
    res = absolute_stability(NPort.from_rational([[{"num": [2.0, -3.0]}]]))  # 2 s - 3; with 1: 2 s - 2
    assert res.verdict == "unstable" and not res.terminated_stable
    assert res.terminated_poles_max_real == pytest.approx(1.0, abs=1e-9)
    assert res.witness.kind == "unit_dampers" and res.witness.pole == pytest.approx(1.0, abs=1e-9)
    assert res.damping_margin == pytest.approx(-3.0, abs=1e-12)  # Z + 4 I = 2 s + 1 is stable


# ---------------------------------------------------------------------------- forms and network kinds
def _two_port_forms() -> dict[str, NPort]:
    z = [[{"num": [1.0, 2.0]}, {"num": [1.0]}], [{"num": [0.5]}, {"num": [1.0, 3.0]}]]
    det = list(np.polysub(np.polymul([1.0, 2.0], [1.0, 3.0]), [0.5]))
    y = [[{"num": [1.0, 3.0], "den": det}, {"num": [-1.0], "den": det}],
         [{"num": [-0.5], "den": det}, {"num": [1.0, 2.0], "den": det}]]  # fmt: skip
    h = [[{"num": det, "den": [1.0, 3.0]}, {"num": [1.0], "den": [1.0, 3.0]}],
         [{"num": [-0.5], "den": [1.0, 3.0]}, {"num": [1.0], "den": [1.0, 3.0]}]]  # fmt: skip
    netz = NPort.from_rational(z)
    return {
        "impedance": netz,
        "admittance": NPort.from_rational(y, form="admittance"),
        "hybrid": NPort.from_rational(h, form="hybrid", effort_ports=[1]),
        "scattering": NPort.from_rational(RationalMatrix.from_entries(z), form="impedance").to("scattering"),
    }


def test_every_form_gives_the_same_verdict_and_margin() -> None:
    # He Z = [[2, 0.75], [0.75, 3]] with balanced coupling: eps = 2.5 - sqrt(0.25 + 0.5) for every w
    expected = 2.5 - np.sqrt(0.75)
    for form, net in _two_port_forms().items():
        res = absolute_stability(net)
        assert res.verdict == "stable", form
        # Z recovered from S = (Z - I)(Z + I)^-1 loses ~u |Z|^2 where |Z| is large (I - S -> 0); with its
        # poles known the scattering view is swept up to ~4e5 rad/s, where that costs ~2e-6 N s/m
        assert res.damping_margin == pytest.approx(expected, abs=1e-5 if form == "scattering" else 1e-9), form
        assert not res.terminated_stable_assumed  # every form keeps its rational model (.to() too)


def test_every_form_finds_a_witness_that_destabilizes_the_impedance() -> None:
    # Z = [[s + 2, 3], [2.5, s + 2]]: unit-damper loop det (s + 3)^2 - 7.5 is stable; Llewellyn
    # 2 r11 r22 - Re(z12 z21) - |z12 z21| = 8 - 15 < 0 at every frequency
    z = [[{"num": [1.0, 2.0]}, {"num": [3.0]}], [{"num": [2.5]}, {"num": [1.0, 2.0]}]]
    det = list(np.polysub(np.polymul([1.0, 2.0], [1.0, 2.0]), [7.5]))
    y = [[{"num": [1.0, 2.0], "den": det}, {"num": [-3.0], "den": det}],
         [{"num": [-2.5], "den": det}, {"num": [1.0, 2.0], "den": det}]]  # fmt: skip
    h = [[{"num": det, "den": [1.0, 2.0]}, {"num": [3.0], "den": [1.0, 2.0]}],
         [{"num": [-2.5], "den": [1.0, 2.0]}, {"num": [1.0], "den": [1.0, 2.0]}]]  # fmt: skip
    nets = {
        "impedance": NPort.from_rational(z),
        "admittance": NPort.from_rational(y, form="admittance"),
        "hybrid": NPort.from_rational(h, form="hybrid", effort_ports=[1]),
    }
    for form, net in nets.items():
        res = absolute_stability(net)
        assert res.verdict == "unstable" and res.terminated_stable, form
        assert res.damping_margin == pytest.approx(2.0 - np.sqrt(7.5), abs=1e-9), form
        _check_witness(z, res)  # checked against the impedance entries


def test_callable_sampled_batch_and_json() -> None:
    netz = _two_port_forms()["impedance"]
    cal = absolute_stability(NPort.from_callable(lambda s: netz(s), 2))
    assert cal.terminated_stable_assumed and cal.verdict == "stable"
    w = np.geomspace(1e-2, 1e3, 300)
    smp = absolute_stability(NPort.from_samples(w, netz.freqresp(w)))
    assert smp.verdict == "stable" and smp.damping_margin == pytest.approx(2.5 - np.sqrt(0.75), abs=1e-9)
    batch = RationalMatrix(
        np.stack([netz.rational.num] * 2), np.stack([netz.rational.den] * 2), np.zeros((2, 2, 2))
    )
    with pytest.raises(NetworkError):
        absolute_stability(NPort.from_rational(batch))
    res = absolute_stability(NPort.from_rational([[{"num": [2.0, -0.5]}]]))
    text = json.dumps(res.to_json())
    back = json.loads(text)
    assert back["verdict"] == "unstable" and back["witness"]["verified"] is True


def test_delay_network_terminated_stability_is_numerical() -> None:
    # symmetric [[s + 2, c], [c, s + 2]], c = 0.5 exp(-s T)/(s + 1): margin min_w 2 - |Re c(jw)|
    delay = 0.3
    c = {"num": [0.5], "den": [1.0, 1.0], "delay": delay}
    net = NPort.from_rational([[{"num": [1.0, 2.0]}, c], [c, {"num": [1.0, 2.0]}]])
    res = absolute_stability(net)
    assert res.verdict == "stable" and res.terminated_stable
    assert "numerical" in res.extra["terminated_method"]
    w = np.geomspace(1e-3, 1e3, 200001)
    ref = np.min(2.0 - np.abs((0.5 * np.exp(-1j * w * delay) / (1j * w + 1)).real))
    assert ref - 1e-6 <= res.damping_margin <= ref + 1e-9
    # Z = 1.5 + 0.4 exp(-s T)/(s + 1) (a callable: no model): Re Z >= 1.1
    delayed = NPort.from_rational([[(np.array([0.4]), np.array([1.0, 1.0]), 0.3)]])
    plus = absolute_stability(NPort.from_callable(lambda s: delayed(s) + 1.5, 1))
    assert plus.verdict == "stable" and plus.terminated_stable_assumed
    # 4 exp(-s T)/(s + 1) with T = 0.55 > T* = 0.4708: the unit-damper loop has an RHP pair
    unst = NPort.from_rational([[{"num": [4.0], "den": [1.0, 1.0], "delay": 0.55}]])
    res = absolute_stability(unst)
    assert res.verdict == "unstable" and not res.terminated_stable
    pole = res.witness.pole
    assert res.witness.verified and pole.real > 0
    assert abs(pole + 1 + 4 * np.exp(-0.55 * pole)) < 1e-9 * abs(pole)


def test_four_ports_are_not_exact_but_bounded() -> None:
    rng = np.random.default_rng(12)
    z = np.eye(4) * 2 + 0.3 * rng.normal(size=(4, 4))
    res = absolute_stability(NPort.from_rational(z.tolist()))
    assert not res.exact
    assert res.verdict == "stable" and res.mu_peak < 1
    assert res.mu_peak_lower <= res.mu_peak + 1e-12
    bad = np.eye(4) + 3 * rng.normal(size=(4, 4))
    res_bad = absolute_stability(NPort.from_rational(bad.tolist()))
    assert res_bad.verdict in ("unstable", "inconclusive")
    if res_bad.verdict == "unstable":
        _check_witness([[{"num": [bad[i, j]]} for j in range(4)] for i in range(4)], res_bad)
