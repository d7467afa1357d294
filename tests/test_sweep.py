"""Stability maps (teleop.design.maps): cell values, verdicts and margins against independent references.

References: the per-cell closed loop of ``controllers.port_impedance.close_loop`` (a second evaluation
path), the exact test ``analysis.exact.absolute_stability`` run cell by cell (its own grid,
refinement, limit extrapolation and pencil), and hand-derived margins of the symmetric PEB law on
the paper-001 masses: with equal gains and ``alpha = 1/2`` the law's coupling is
``W = [[0, .5, .5], [.5, 0, .5], [.5, .5, 0]]`` (symmetric), so

``He Z(jw) = diag(Bd) + Kv (I - W cos wT) + (Kp / w) W sin wT``

(the masses and the undelayed ``Kp / jw`` terms are skew-Hermitian). For a reciprocal network the
damping margin is ``min_w lambda_min(He Z)``; with equal ``Bd = b`` every term shares ``W``'s
eigenvectors (eigenvalues 1, -1/2, -1/2), which gives the scalar curves used below and, at low
frequency, ``b + 1.5 Kv - Kp T / 2``: stability is lost at ``T* = 2 (b + 1.5 Kv) / Kp``.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.descriptor import unit_damper_poles
from analysis.exact import absolute_stability
from controllers.four_channel import four_channel
from controllers.port_impedance import close_loop
from controllers.registry import build_law
from teleop.design.maps import CellStack, stability_map
from teleop.design.sweep import Axis, setting, sweep, sweep_laws, sweep_stack
from teleop.scenario import load_scenario
from teleop.sim import simulate
from teleop.system import build_system

W = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0]])
DELAYED = ["controller.Kp=[100.0,100.0,100.0]", "controller.Kv=[1.0,1.0,1.0]", "controller.Bd=[1.0,1.0,1.0]"]
T_STAR = 2.0 * (1.0 + 1.5 * 1.0) / 100.0  # 0.05 s


@pytest.fixture(scope="module")
def peb_system():
    return build_system(load_scenario("dual-user-peb"))


def _laws(system, tables):
    return [build_law({**system.scenario.controller, **t}, system.port_sizes) for t in tables]


def test_batched_cell_values_equal_close_loop(peb_system) -> None:
    laws = _laws(
        peb_system,
        [
            {"Kp": [5.0, 40.0, 5.0], "Kv": [10.0, 3.0, 10.0]},
            {"delay": 0.013, "Bd": [1.0, 2.0, 0.5]},
            {"velocity_cutoff": 30.0, "alpha": 0.2},
        ],
    )
    # a four-channel law with force channels (Z = (I + G)^-1 (Z_dev + C))
    laws.append(
        four_channel(
            0.3,
            Kp_m=[5, 6],
            Kv_m=[10, 9],
            Kp_s=5,
            Kv_s=10,
            Kp_1=5,
            Kv_1=10,
            Kp_4m=[-5, -6],
            Kv_4m=[-10, -9],
            C_3=0.4,
            C_5=0.2,
            C_6m=[0.1, 0.3],
            delay=0.004,
        )
    )
    stack = CellStack.of(laws)
    rng = np.random.default_rng(3)
    w = np.sort(10.0 ** rng.uniform(-2, 3, (len(laws), 7)), axis=1)
    zd = peb_system.device_impedance(1j * w.ravel()).reshape(w.shape + (3, 3))
    got = stack.closed_loop(zd, 1j * w)
    for i, law in enumerate(laws):
        ref = close_loop(peb_system.device_impedance, law).freqresp(w[i])
        np.testing.assert_allclose(got[i], ref, rtol=1e-11, atol=1e-11)


def test_map_agrees_with_the_exact_test_cell_by_cell(peb_system) -> None:
    kp1 = np.array([2.0, 5.0, 10.0, 30.0])
    kv1 = np.array([4.0, 10.0, 25.0])
    tables = [{"Kp": [5.0, a, 5.0], "Kv": [10.0, b, 10.0], "Bd": [1.0, 1.0, 1.0]} for a in kp1 for b in kv1]
    laws = _laws(peb_system, tables)
    res = stability_map(peb_system.device_impedance, laws, (4, 3))
    ref = [absolute_stability(close_loop(peb_system.device_impedance, law)) for law in laws]
    verdicts = np.array([r.verdict for r in ref]).reshape(4, 3)
    margins = np.array([r.damping_margin for r in ref]).reshape(4, 3)
    np.testing.assert_array_equal(res.verdict, verdicts)
    assert {"stable", "unstable"} <= set(res.verdict.ravel())  # the map crosses a boundary
    np.testing.assert_allclose(res.margin, margins, rtol=1e-6, atol=1e-8)


def test_symmetric_margin_is_the_hand_eigenvalue(peb_system) -> None:
    bds = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, 2.5], [0.3, 1.7, 0.9]]
    res = stability_map(peb_system.device_impedance, _laws(peb_system, [{"Bd": b} for b in bds]))
    hand = np.array([np.linalg.eigvalsh(np.diag(b) + 10.0 * (np.eye(3) - W))[0] for b in bds])
    assert hand[0] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(res.margin, hand, rtol=1e-7, atol=1e-9)
    assert list(res.verdict) == ["marginal", "stable", "stable", "stable"]


def _delay_margin(t: float) -> float:
    """min over w, lam of b + Kv (1 - lam cos wT) + (Kp / w) lam sin wT (b = Kv = 1, Kp = 100)."""
    w = np.logspace(-4, 5, 1_000_001)
    th = w * t
    return float(
        min(np.min(1.0 + (1.0 - lam * np.cos(th)) + (100.0 / w) * lam * np.sin(th)) for lam in (1.0, -0.5))
    )


def test_delay_sweep_loses_stability_at_the_hand_boundary(peb_system) -> None:
    scn = load_scenario("dual-user-peb", DELAYED)
    system = build_system(scn)
    delays = [0.0, 0.01, 0.03, 0.99 * T_STAR, 1.01 * T_STAR, 0.12]
    laws = [build_law({**scn.controller, "delay": t}, system.port_sizes) for t in delays]
    res = stability_map(system.device_impedance, laws)
    hand = np.array([_delay_margin(t) for t in delays])
    np.testing.assert_allclose(res.margin, hand, rtol=1e-6, atol=1e-8)
    assert hand[4] == pytest.approx(2.5 - 50.0 * 1.01 * T_STAR, rel=1e-9)
    assert list(res.verdict) == ["stable"] * 4 + ["unstable"] * 2
    # unit dampers add 1 N s/m to the low-frequency curve: 3.5 - 50 T, negative beyond 0.07 s only
    assert list(res.terminated_stable) == [True] * 5 + [False]


def test_simulation_beyond_the_delay_boundary_diverges() -> None:
    short = ["duration=14.0"]
    below = simulate(
        build_system(load_scenario("dual-user-peb", DELAYED + short + ["controller.delay=0.04"]))
    )
    beyond = simulate(
        build_system(load_scenario("dual-user-peb", DELAYED + short + ["controller.delay=0.2"]))
    )
    assert below.status == "completed"
    assert np.max(np.abs(below.position)) < 1.0
    assert beyond.status == "diverged"


def test_unit_damper_check_matches_the_pencil_of_the_closed_loop(peb_system) -> None:
    tables = [{"Kv": [-20.0, 10.0, 10.0]}, {"Kv": [-5.0, 10.0, 10.0]}, {"Kp": [5.0, 5.0, -30.0]}, {}]
    laws = _laws(peb_system, tables)
    res = stability_map(peb_system.device_impedance, laws)
    ref = []
    for law in laws:
        poles = unit_damper_poles(close_loop(peb_system.device_impedance, law))
        ref.append(bool(np.max(poles.real) <= 1e-9 * max(1.0, np.max(np.abs(poles)))))
    np.testing.assert_array_equal(res.terminated_stable, ref)
    assert not all(ref) and any(ref)
    assert all(v == "unstable" for v, ok in zip(res.verdict, ref, strict=True) if not ok)


def _hand_margin(kp: float, kv: float, b: float, t: float) -> float:
    """The symmetric PEB margin of the module docstring, minimized over a dense grid and polished."""
    from scipy.optimize import minimize_scalar

    def curve(w: np.ndarray, lam: float) -> np.ndarray:
        return b + kv * (1.0 - lam * np.cos(w * t)) + (kp / w) * lam * np.sin(w * t)

    w = np.concatenate([np.logspace(-4, 3, 200_001), np.linspace(1e3, 2e5, 2_000_001)])
    best = np.inf
    for lam in (1.0, -0.5):
        v = curve(w, lam)
        k = int(np.argmin(v))
        lo, hi = w[max(k - 1, 0)], w[min(k + 1, w.size - 1)]
        fun = lambda x, lam=lam: curve(np.array([x]), lam)[0]  # noqa: E731
        r = minimize_scalar(fun, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12})
        best = min(best, float(v[k]), float(r.fun))
    return best


def test_delay_dip_near_two_pi_over_t_is_found() -> None:
    # issue 11: Kp = 100, Kv = 1, Bd = 0.001: the dip sits just below 2 pi / T, where a log grid
    # alone sees a positive margin (+0.00095, +0.00094, +0.00080 before the grid knew the delays)
    sets = ["controller.Kp=[100,100,100]", "controller.Kv=[1,1,1]", "controller.Bd=[0.001,0.001,0.001]"]
    scn = load_scenario("dual-user-peb", sets)
    system = build_system(scn)
    delays = [0.003, 0.004, 0.005]
    laws = [build_law({**scn.controller, "delay": t}, system.port_sizes) for t in delays]
    res = stability_map(system.device_impedance, laws)
    hand = np.array([_hand_margin(100.0, 1.0, 0.001, t) for t in delays])
    np.testing.assert_allclose(hand, [-0.000157, -0.001067, -0.002244], atol=1e-6)  # the truth
    np.testing.assert_allclose(res.margin, hand, rtol=1e-5, atol=1e-9)
    assert list(res.verdict) == ["unstable"] * 3
    for law, h in zip(laws, hand, strict=True):
        one = absolute_stability(close_loop(system.device_impedance, law))
        assert one.verdict == "unstable"
        assert one.damping_margin == pytest.approx(h, rel=1e-5, abs=1e-9)


def test_sweep_and_check_agree_on_random_delayed_cells(peb_system) -> None:
    rng = np.random.default_rng(11)
    tables = []
    for _ in range(200):
        kp = 10.0 ** rng.uniform(1.0, 2.5, 3)
        kv = 10.0 ** rng.uniform(-0.5, 1.0, 3)
        bd = 10.0 ** rng.uniform(-3.0, 0.5, 3)
        delay = 1e-3 * int(rng.integers(1, 11))  # whole samples of the 1 ms loop
        tables.append({"Kp": list(kp), "Kv": list(kv), "Bd": list(bd), "delay": delay})
    laws = _laws(peb_system, tables)
    res = stability_map(peb_system.device_impedance, laws)
    ref = [absolute_stability(close_loop(peb_system.device_impedance, law)) for law in laws]
    verdicts = np.array([r.verdict for r in ref])
    margins = np.array([r.damping_margin for r in ref])
    assert {"stable", "unstable"} <= set(verdicts)
    np.testing.assert_array_equal(res.verdict, verdicts)
    finite = np.isfinite(margins)
    np.testing.assert_allclose(res.margin[finite], margins[finite], rtol=1e-4, atol=1e-8)


def test_command_map_matches_check_on_random_cells() -> None:
    """The README's gain map (master 2's Kp and Kv, coarser grid), as ``teleop sweep`` computes it
    (the swept gains substituted into one realization), against the exact verdict ``teleop check``
    reports for 50 random cells, each scenario built and analysed on its own."""
    axes = (
        Axis("controller.Kp.1", np.linspace(0.5, 100.0, 10)),
        Axis("controller.Kv.1", np.linspace(0.5, 40.0, 8)),
    )
    scn = load_scenario("dual-user-peb")
    stack = sweep_stack(scn, axes, build_system(scn).port_sizes)
    assert stack.laws is None  # assembled from the probes along the axes, not built per cell
    res = sweep("dual-user-peb", [], axes, basis="continuous").map
    rng = np.random.default_rng(17)
    cells = rng.choice(res.verdict.size, size=50, replace=False)
    for cell in cells:
        i, j = np.unravel_index(cell, res.verdict.shape)
        sets = [setting(a.key, float(a.values[k])) for a, k in zip(axes, (i, j), strict=True)]
        ref = absolute_stability(build_system(load_scenario("dual-user-peb", sets)).teleoperator)
        assert res.verdict[i, j] == ref.verdict, sets
        if ref.verdict != "marginal":
            assert res.margin[i, j] == pytest.approx(ref.damping_margin, rel=1e-6, abs=1e-8), sets


SAMPLED_OVER = ["controller.Bd=[1,1,1]"]


def _readme_axes(n1: int, n2: int) -> tuple[Axis, Axis]:
    return (
        Axis("controller.Kp.1", np.linspace(0.5, 100.0, n1)),
        Axis("controller.Kv.1", np.linspace(0.5, 40.0, n2)),
    )


@pytest.fixture(scope="module")
def readme_sampled_map():
    """The README's default (sampled) map at 25 x 25, as ``teleop sweep`` computes it."""
    axes = _readme_axes(25, 25)
    return axes, sweep("dual-user-peb", SAMPLED_OVER, axes).map


def _gate_sampled(sets: list[str], *, full: bool = True):
    """The gate's sampled verdict of one cell, built and analysed on its own, its margin tolerance
    (the exact test's zero tolerance: 1e-9 of the image's smallest port) and where the margin is
    attained (rad/s). ``full``: :func:`teleop.sim.sampled.sampled_verdict`, the gate's own function
    (its verdict does not depend on the witness search, which only attaches a witness); else its
    parts, cheaper: ``nport_exact`` (the same margin and verdict class without the mu sweep and the
    witnesses; the gain map's per-cell route uses it too, but not the batch), the hidden modes' and
    the own loop's growth (``own_loop_radius`` of the cell's plan)."""
    from analysis.exact import port_scale
    from teleop.pipeline import build, load
    from teleop.sim.plan import compile_plan
    from teleop.sim.sampled import (
        HIDDEN_TOL,
        RHO_TOL,
        nport_exact,
        own_loop_radius,
        sampled_nport,
        sampled_verdict,
    )

    system = build(load("dual-user-peb", SAMPLED_OVER + sets))
    if full:
        disc = sampled_verdict(system, search=False)
        verdict, margin, theta = disc.verdict, disc.damping_margin, disc.analysis.theta_margin
        image = disc.analysis.network.cayley()
    else:
        ex, hidden, _ = nport_exact(system)
        verdict, margin = ex.verdict, ex.damping_margin
        theta = float(2.0 * np.arctan(ex.omega_margin))
        if hidden > 1 + HIDDEN_TOL or own_loop_radius(compile_plan(system)) > 1 + RHO_TOL:
            verdict = "unstable"
        image = sampled_nport(system).impedance().cayley()
    want = "unstable" if verdict == "inconclusive" else verdict
    return want, margin, 1e-9 * port_scale(image), theta / system.scenario.dt


def _assert_cell(res, axes, i: int, j: int, *, full: bool = True) -> None:
    sets = [setting(a.key, float(a.values[k])) for a, k in zip(axes, (i, j), strict=True)]
    want, margin, tol, omega = _gate_sampled(sets, full=full)
    assert res.verdict[i, j] == want, sets
    if np.isfinite(margin):
        assert abs(res.margin[i, j] - margin) <= tol, (sets, res.margin[i, j], margin)
        assert res.omega_margin[i, j] == pytest.approx(omega, rel=1e-6), sets
    else:
        assert res.margin[i, j] == margin, sets


def test_sampled_map_matches_the_gate_on_50_random_cells(readme_sampled_map) -> None:
    """The batched sampled map (steps substituted from cells built along the axes, the Cayley image in
    modal form, one batched margin search) gives on 50 random cells of the README's map the gate's
    sampled verdict (``inconclusive`` counted as ``unstable``; the own loop and the hidden modes
    included) and its damping margin within the exact test's zero tolerance."""
    axes, res = readme_sampled_map
    assert {"stable", "unstable"} <= set(res.verdict.ravel())  # both kinds of cell on this map
    assert res.extra["substituted"] and res.extra["built_cells"] <= 12  # not one plan per cell
    assert res.extra["gate_cells"] < res.verdict.size // 10  # decided in the batch, not cell by cell
    rng = np.random.default_rng(1712)
    for cell in rng.choice(res.verdict.size, size=50, replace=False):
        _assert_cell(res, axes, *np.unravel_index(int(cell), res.verdict.shape), full=False)


def test_sampled_map_matches_the_gate_on_every_cell_of_a_small_grid() -> None:
    """Every cell of a 5 x 4 map against the gate's own ``sampled_verdict``."""
    axes = _readme_axes(5, 4)
    res = sweep("dual-user-peb", SAMPLED_OVER, axes).map
    assert {"stable", "unstable"} <= set(res.verdict.ravel())
    for i, j in np.ndindex(res.verdict.shape):
        _assert_cell(res, axes, i, j)


def test_sampled_map_matches_teleop_check(readme_sampled_map) -> None:
    """``teleop check`` itself (the whole gate, witness search included) on two stable and two
    unstable cells of the README's map gives the map's verdict and margin."""
    from teleop.pipeline import check, load

    axes, res = readme_sampled_map
    cells = [
        int(c) for v in ("stable", "unstable") for c in np.flatnonzero(res.verdict.ravel() == v)[[0, -1]]
    ]
    for cell in cells:
        i, j = np.unravel_index(cell, res.verdict.shape)
        sets = [setting(a.key, float(a.values[k])) for a, k in zip(axes, (i, j), strict=True)]
        gate = check(load("dual-user-peb", SAMPLED_OVER + sets)).gate
        want = "unstable" if gate.sampled_verdict == "inconclusive" else gate.sampled_verdict
        assert res.verdict[i, j] == want, sets
        assert res.margin[i, j] == pytest.approx(gate.discrete.damping_margin, rel=1e-7, abs=1e-9), sets


def test_substituted_steps_are_the_cells_own_steps() -> None:
    """The force-source admittance and the own loop's step of every cell, substituted from the cells
    built along the axes, equal those of every cell built and compiled on its own (to rounding)."""
    from teleop.design.sampled_map import cell_steps
    from teleop.pipeline import load

    scn = load("dual-user-peb", SAMPLED_OVER)
    keys, values = (
        ["controller.Kp.1", "controller.Kv.0"],
        [np.array([0.5, 7.0, 30.0, 90.0]), np.array([3.0, 12.5, 40.0])],
    )
    fast = cell_steps(scn, keys, values)
    slow = cell_steps(scn, keys, values, substitute=False)
    assert fast.substituted and not slow.substituted and fast.built < slow.built
    for x, y in zip(
        (fast.a, fast.b, fast.c, fast.d, fast.own), (slow.a, slow.b, slow.c, slow.d, slow.own), strict=True
    ):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-12 * max(1.0, np.abs(y).max()))
    assert np.ptp(slow.own, axis=0).max() > 1.0  # the gains do change the steps


def test_sampled_map_with_a_delay_axis_goes_cell_by_cell() -> None:
    """A delay changes the sampled loop's size: every cell is the gate's own per-cell route."""
    from teleop.design.sampled_map import sampled_map
    from teleop.pipeline import load

    scn = load("dual-user-peb", SAMPLED_OVER)
    res = sampled_map(scn, ["controller.delay"], [np.array([0.0, 0.002])])
    assert res.extra["gate_cells"] == 2
    for k, t in enumerate((0.0, 0.002)):
        want, margin, tol, _ = _gate_sampled([f"controller.delay={t!r}"])
        assert res.verdict[k] == want
        assert res.margin[k] == margin  # the same route: bitwise


def test_assembled_stack_is_the_stack_of_the_cells_laws() -> None:
    """Substituting the swept gains gives bitwise the realization of every cell's own law; a swept
    delay falls back to building each cell's law."""
    scn = load_scenario("dual-user-peb")
    sizes = build_system(scn).port_sizes
    axes = (
        Axis("controller.Kp.1", np.array([0.5, 7.0, 30.0])),
        Axis("controller.Kv.0", np.array([3.0, 12.5])),
    )
    fast, slow = sweep_stack(scn, axes, sizes), CellStack.of(sweep_laws(scn, axes, sizes))
    assert fast.laws is None and slow.laws is not None
    for x, y in zip(
        (fast.a, fast.b, fast.c, fast.d, fast.delays),
        (slow.a, slow.b, slow.c, slow.d, slow.delays),
        strict=True,
    ):
        np.testing.assert_array_equal(x, y)
    assert all(np.array_equal(x, y) for x, y in zip(fast.chars, slow.chars, strict=True))
    delayed = (Axis("controller.delay", np.array([0.0, 0.01])), Axis("controller.Kv.1", np.array([1.0, 2.0])))
    assert sweep_stack(scn, delayed, sizes).laws is not None
