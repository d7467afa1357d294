"""Run-time guards (teleop.sim.guard) against independent references.

The 1-port virtual wall: master 1 of paper 001 (a 0.7 kg slide joint, no damping, MuJoCo's
semi-implicit step ``v' = v + dt (U + F) / m``, ``x' = x + dt v'``) under a wall law
``U = -K x - B v`` pushed by a 1 N step. Sampled, the wall is passive only for ``K < 2 B / T``
(Colgate and Schenkel): 2000 N/m with ``B = 1`` N s/m at 1 kHz; ``K = 20000`` is ten times beyond.
The reference is the same loop written out by hand here, with the guard's correction found by a
root search on the hand-written step (a geometric scan for the first sign change, then ``brentq``),
not by the closed form the guard uses.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial

import allocation
import numpy as np
import pytest
from scipy.optimize import brentq

from controllers.linear import LinearLaw, Term
from teleop.errors import UserError
from teleop.pipeline import run
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.system import build_system

K_WALL, B_WALL, M1, DT, PUSH = 2.0e4, 1.0, 0.7, 1e-3, 1.0
WALL_DURATION = 1.0
FREE = {"type": "force_source"}


def wall_system(guard: dict, duration: float = WALL_DURATION):
    """Paper 001's masses, every port a force source, a 1 N step on master 1 and a wall law on it."""
    scn = load_scenario(
        "dual-user-peb-b",
        [
            ("duration", duration),
            ("ports.h1.termination", FREE),
            ("ports.h1.input", {"type": "step", "amplitude": PUSH, "t0": 0.0}),
            ("ports.h2.termination", FREE),
            ("ports.e.termination", FREE),
            ("guard", guard),
        ],
    )
    system = build_system(scn)
    wall = Term.static((0,), (0,), kx=[[-K_WALL]], kv=[[-B_WALL]], name="wall")
    return replace(system, law=LinearLaw((1, 1, 1), (wall,)))


def _first_root(f, hi: float) -> float:
    """The smallest root of ``f`` on ``(0, hi]`` (``f(0) < 0``): geometric scan, then brentq; ``hi``
    when ``f`` stays below zero (an empty tank whose level rounded to -0: the whole force refused)."""
    grid = np.concatenate([[0.0], np.geomspace(1e-12, hi, 4000)])
    vals = np.array([f(g) for g in grid])
    i = int(np.argmax(vals >= 0.0))
    if vals[i] < 0.0:
        return hi
    return brentq(f, grid[i - 1], grid[i], xtol=1e-15, rtol=1e-15)


def _after(x: float, v: float, u: float) -> tuple[float, float]:
    """MuJoCo's semi-implicit step of master 1 under the law's force ``u`` and the push."""
    v1 = v + DT * (u + PUSH) / M1
    return v1, x + DT * v1


def _law_energy_after(level: float, x: float, v: float, u: float) -> float:
    """``level`` plus the energy that flows into the law in a step with force ``u``."""
    return level - u * (_after(x, v, u)[1] - x)


def hand_wall(kind: str, n: int):
    """The wall loop by hand; returns positions, the law's energy, the tank level and the sum of the
    TDPA's deficits."""
    x = v = 0.0
    E, H = 0.0, 0.0
    xs, Es, Hs, deficit = [0.0], [0.0], [0.0], 0.0
    for _ in range(n):
        U0 = -K_WALL * x - B_WALL * v
        v1n = _after(x, v, U0)[0]
        U = U0
        if kind == "tdpa" and _law_energy_after(E, x, v, U0) < 0.0:
            f = partial(
                lambda lam, E, x, v, U0, v1n: _law_energy_after(E, x, v, U0 - lam * v1n),
                E=E,
                x=x,
                v=v,
                U0=U0,
                v1n=v1n,
            )
            lam = _first_root(f, 4.0 * M1 / DT)  # v = 0 at M1 / DT: the root may lie at it
            U = U0 - lam * v1n
            deficit += -(E - U0 * (_after(x, v, U)[1] - x))  # the nominal force over the actual motion
        elif kind == "tank" and _law_energy_after(H, x, v, U0) < 0.0:
            g = partial(
                lambda lam, H, x, v, U0: _law_energy_after(H, x, v, (1.0 - lam) * U0), H=H, x=x, v=v, U0=U0
            )
            U = (1.0 - _first_root(g, 1.0)) * U0
        v, x1 = _after(x, v, U)
        w = -U * (x1 - x)
        E += w
        H = min(H + w, 1.0)
        x = x1
        xs.append(x)
        Es.append(E)
        Hs.append(H)
    return np.array(xs), np.array(Es), np.array(Hs), deficit


@pytest.fixture(scope="module")
def wall_runs():
    n = int(round(WALL_DURATION / DT))
    return {g: Simulation(wall_system({"type": g})).run() for g in ("none", "tdpa", "tank")}, n


def test_wall_beyond_passive_stiffness_generates_energy_without_a_guard(wall_runs) -> None:
    runs, n = wall_runs
    res = runs["none"]
    xs, Es, _, _ = hand_wall("none", n)
    np.testing.assert_allclose(res.position[:, 0], xs, rtol=0, atol=1e-12 * np.abs(xs).max())
    # the sampled wall gives energy back: the law's energy (by hand) goes negative. (On this mass the
    # loop still settles: the semi-implicit step's own sum of m dv^2 / 2 absorbs what the wall makes.)
    assert Es.min() < -1e-4
    assert np.argmin(Es) > 0.5 * n  # and keeps doing so, not only in the first bounce


def test_tdpa_keeps_the_observed_energy_nonnegative_and_dissipates_the_deficit(wall_runs) -> None:
    runs, n = wall_runs
    res = runs["tdpa"]
    log = res.guard
    xs, Es, _, deficit = hand_wall("tdpa", n)
    assert res.status == "completed"
    np.testing.assert_allclose(res.position[:, 0], xs, rtol=0, atol=1e-9 * np.abs(xs).max())
    np.testing.assert_allclose(log.total_energy, Es, rtol=0, atol=1e-12)
    assert log.total_energy.min() >= -1e-15  # every step (rounding only)
    assert res.total_energy.min() >= -1e-12  # the physical port energy too
    assert deficit > 1e-5 and log.active.any()
    assert log.dissipated[-1].sum() == pytest.approx(deficit, rel=1e-9)
    # the wall is the only port that acts; its added damping is what removed the deficit
    assert log.dissipated[-1, 1:].sum() == 0.0 and log.damping[:, 0].max() > 0.0


def test_tank_never_below_zero_and_never_grants_force_without_energy(wall_runs) -> None:
    runs, n = wall_runs
    res = runs["tank"]
    log = res.guard
    xs, _, Hs, _ = hand_wall("tank", n)
    np.testing.assert_allclose(res.position[:, 0], xs, rtol=0, atol=1e-9 * np.abs(xs).max())
    np.testing.assert_allclose(log.level, Hs, rtol=0, atol=1e-12)
    assert log.level.min() >= -1e-15
    # the law's work in each step never exceeds what the tank held before it
    dx = np.diff(res.position, axis=0)
    given = (res.control * dx).sum(axis=1)  # energy the law put into the ports
    assert np.all(given <= log.level[:-1] + 1e-15)
    empty = log.level[:-1] <= 1e-15
    assert empty.sum() > 10 and np.all(given[empty] <= 1e-15)
    assert log.refused[:, 0].any()


def test_guarded_step_allocates_nothing() -> None:
    sim = Simulation(wall_system({"type": "tdpa"}, duration=0.5))
    sim.guard.reset()
    sim.advance(0, 100)
    # the warm-up: numpy's lazily created objects
    grown, _ = allocation.growth(lambda: sim.advance(100, 200), lambda: sim.advance(200, 400))
    assert sim.guard.active_steps[0] > 20  # the active path was exercised
    assert grown == 0


def test_batch_guard_equals_the_single_run() -> None:
    scn = [
        build_system(
            load_scenario(
                "dual-user-peb-b",
                [("duration", 1.0), ("guard", {"type": g}), f"ports.h1.input.amplitude={a}"],
            )
        )
        for g in ("tdpa",)
        for a in (1.0, 2.0)
    ]
    out = BatchSimulation(scn).run()
    for system, rec in zip(scn, out, strict=True):
        one = Simulation(system).run()
        g = rec["guard"]
        assert rec["energy_min"] == float(one.total_energy.min())
        assert g["dissipated"] == float(one.guard.dissipated[-1].sum())
        assert g["observed_energy_min"] == float(one.guard.total_energy.min())
        assert g["active_fraction"] == float(one.guard.active.mean())


# ------------------------------------------------------------------ the bundled designs
DELAYED = [
    "controller.Kp=[100.0,100.0,100.0]",
    "controller.Kv=[1.0,1.0,1.0]",
    "controller.Bd=[1.0,1.0,1.0]",
    "controller.delay=0.08",
]
"""PEB with T = 0.08 s beyond T* = 2 (Bd + 1.5 Kv) / Kp = 0.05 s (tests/test_sweep.py)."""

UNSTABLE = {
    "dual-user-peb-b": [],
    "two-handed-3dof": [],
    "two-handed-3dof-b": [],
    "dual-user-peb": DELAYED,
}


GUARDS = {
    "tdpa": {"type": "tdpa"},  # on the delayed PEB: the per-channel form (auto)
    "tank": {"type": "tank"},
    "tank-port": {"type": "tank", "tanks": "port"},
    "wave": {"type": "wave"},
}
DELAYED_ONLY = ("tank-port", "wave")


@pytest.fixture(scope="module")
def unstable_runs():
    """Each design over its scenario's whole duration (20 s), without the gate (it refuses them all);
    the per-port tanks and the wave channels on the delayed design."""
    out = {}
    for name, ov in UNSTABLE.items():
        for g in ("none", *GUARDS):
            if g in DELAYED_ONLY and name != "dual-user-peb":
                continue
            scn = load_scenario(name, [*ov, ("guard", GUARDS.get(g, {"type": "none"}))])
            out[name, g] = Simulation(build_system(scn)).run()
    return out


@pytest.mark.parametrize("name", list(UNSTABLE))
def test_unstable_designs_diverge_or_go_negative_without_a_guard(unstable_runs, name) -> None:
    res = unstable_runs[name, "none"]
    assert res.diverged or res.total_energy.min() < -1e-3


TANK_DRIFTS = {"two-handed-3dof-b"}
"""Where the tank keeps the energy but not the positions (see the test below)."""


@pytest.mark.parametrize(
    "name, guard",
    [
        (name, guard)
        for name in UNSTABLE
        for guard in GUARDS
        if name == "dual-user-peb" or guard not in DELAYED_ONLY  # per-port tanks, wave: the delayed design
    ],
)
def test_a_guard_keeps_unstable_designs_bounded_and_passive(unstable_runs, name, guard) -> None:
    if guard == "tank" and name in TANK_DRIFTS:
        pytest.skip("the tank runs dry and lets the masters drift: test_tank_hides_an_instability")
    res = unstable_runs[name, guard]
    assert res.status == "completed" and res.steps == res.n_steps  # the whole duration
    observed = res.guard.total_energy if res.guard is not None else _law_energy(res)
    assert observed.min() >= -1e-9  # the guard's observer (the wave: -sum U . dx by hand)
    assert res.total_energy.min() >= -1e-9  # the physical port energy
    assert np.abs(res.position).max() < 5.0
    if name == "dual-user-peb" and guard == "tdpa":
        assert res.guard.form == "channel"  # a delayed law: the time-delay variant


def test_tank_hides_an_instability(unstable_runs) -> None:
    """On two-handed-3dof-b the tank is empty in most steps: it withholds the coupling, the energy
    stays >= 0, and the masters, force sources driven by sines, drift away (a free mass under
    sin t from rest moves at the mean speed 1 / m): passive, not bounded."""
    res = unstable_runs["two-handed-3dof-b", "tank"]
    assert res.diverged and "beyond" in res.message
    assert res.guard.total_energy.min() >= -1e-9 and res.total_energy.min() >= -1e-9
    assert res.guard.active.mean() > 0.5


def test_energy_guards_do_not_see_the_sampled_instability_of_triple_user_ve() -> None:
    """The gate refuses triple-user-ve at 1 kHz (|z| = 1.00003: a mode growing x1.9 in 20 s), but the
    law never shows an energy deficit in the scripted run: the guard stays inactive (honest limit)."""
    r = run("triple-user-ve", ['guard={type="tdpa"}'], allow_unstable=True)
    assert r.check.decision == "refuse"
    assert r.result.guard.active.sum() == 0 and r.result.guard.total_energy.min() >= 0.0


@pytest.mark.parametrize("name", ["dual-user-peb", "two-handed-3dof-fixed"])
def test_guards_are_inactive_on_stable_designs(name) -> None:
    """Every guard that applies to an undelayed design, the per-port forms included (forced: the
    per-channel TDPA and per-port tanks); the wave channels need a delay (refused here). The design is
    gated once (``run``: the gate passes it); a guard does not change the law the gate analyses, so
    the guarded variants are simulated without gating the same law again."""
    from teleop.summary import summarize

    base = run(name, ["duration=10.0"]).summary()
    for g in (
        {"type": "tdpa"},
        {"type": "tank"},
        {"type": "tdpa", "form": "channel"},
        {"type": "tank", "tanks": "port"},
    ):
        system = build_system(load_scenario(name, ["duration=10.0", ("guard", g)]))
        s = summarize(Simulation(system).run(), system.law)
        assert s["guard"]["active_fraction"] < 0.01
        err, ref = s["max_position_error"], base["max_position_error"]
        assert abs(err - ref) <= 0.01 * ref


def test_guard_table_is_validated() -> None:
    for bad, msg in [
        ({"type": "wave?"}, "guard.type: must be one of"),
        ({"rule": "output"}, "guard.type: missing"),
        ({"type": "tdpa", "rule": "biggest"}, "guard.rule: must be one of"),
        ({"type": "tank", "rule": "output"}, "guard.rule: unknown key"),
        ({"type": "tank", "capacity": -1.0}, "guard.capacity: must be >= 0"),
        ({"type": "tank", "initial": 2.0, "capacity": 1.0}, "guard.initial: exceeds the capacity"),
        ({"type": "tdpa", "form": "delayed"}, "guard.form: must be one of auto, network, channel"),
        ({"type": "tank", "tanks": "each"}, "guard.tanks: must be one of shared, port"),
        ({"type": "tank", "forward": -1.0}, "guard.forward: must be >= 0"),
        ({"type": "wave", "impedance": 0.0}, "guard.impedance: must be > 0"),
        ({"type": "wave", "rule": "output"}, "guard.rule: unknown key"),
    ]:
        with pytest.raises(UserError, match=msg):
            load_scenario("dual-user-peb", [("guard", bad)])


def test_cli_exit_status_with_and_without_a_guard(capsys) -> None:
    """two-handed-3dof-b diverges at 2.4 s (exit 3); with --guard tdpa the run completes (exit 0)."""
    from teleop.cli import main

    common = ["run", "two-handed-3dof-b", "--allow-unstable", "--duration", "4", "--no-progress"]
    assert main(common) == 3
    assert main([*common, "--guard", "tdpa"]) == 0
    out = capsys.readouterr().out
    assert "guard     tdpa: active in" in out


# ------------------------------------------------------------------ saturation
SATURATED = [
    "duration=3.0",
    "hardware.saturation=true",
    "controller.Kv=[80.0,80.0,80.0]",  # Kv dt / J > 2 on the Phantom yaws: the law generates energy
    "ports.m1.yaw.input.amplitude=3.0",  # and a push that drives both masters' motors to their limits
]


@pytest.mark.parametrize(
    "guard", [{"type": "tdpa"}, {"type": "tdpa", "rule": "equal"}, {"type": "tank"}], ids=str
)
def test_a_guard_never_drives_a_motor_beyond_its_limit(guard) -> None:
    """dual-user-experiment with saturation: the guard's correction comes after the motors' clip, and
    the applied force (the step's generalized force minus the port's own, read from the history) stays
    within the limit in force at every step. The damper of rule ``equal`` also loads ports whose force
    already sits at its limit against the motion: unclipped it went 4.2 N m beyond 1.716 N m. The
    observer books what was applied: its energy equals -sum U . dx recomputed here from the history."""
    from teleop.sim.hardware import actuators

    sim = Simulation(build_system(load_scenario("dual-user-experiment", [*SATURATED, ("guard", guard)])))
    res = sim.run()
    assert res.status == "completed"
    K, W, cols = res.steps, sim.history, sim.plan.columns
    log = res.guard
    assert log.active.mean() > 0.1 and res.saturated_steps.sum() > 100
    worst = 0.0
    for i, a in enumerate(actuators(sim.plan)):
        applied = W[1 : K + 1, a.column] - W[1 : K + 1, cols.force.start + a.port_dof]
        worst = max(worst, float((np.abs(applied) - res.actuator_limit[:K, i]).max()))
    assert worst <= 1e-12
    U = W[1 : K + 1, cols.force.start + np.arange(sim.n)]
    U = np.stack([W[1 : K + 1, a.column] for a in actuators(sim.plan)], axis=1) - U
    dx = np.diff(res.position, axis=0)
    mine = np.concatenate([[0.0], np.cumsum(-(U * dx).sum(axis=1))])
    np.testing.assert_allclose(log.total_energy, mine, rtol=0, atol=1e-12)
    assert log.total_energy.min() >= -1e-9 and res.total_energy.min() >= -1e-9


def test_the_saturated_variant_goes_negative_without_a_guard() -> None:
    """The same saturated run without a guard: the motors clip into a limit cycle instead of diverging,
    and the physical port energy goes negative (-0.41 J when written): the design the guards above
    keep passive is not passive by itself."""
    res = Simulation(build_system(load_scenario("dual-user-experiment", SATURATED))).run()
    assert res.status == "completed" and res.saturated_steps.sum() > 100
    assert res.total_energy.min() < -0.1


# ------------------------------------------------------------------ causality
def test_every_accepted_termination_is_impedance_causal_and_any_other_port_is_refused(monkeypatch) -> None:
    """Every termination the scenario schema accepts is an impedance ``T(s)``: its discrete form gives
    the force from the velocity (a force source is T = 0), so the guard's series damper is the right
    form at every port. A port of another causality has no damper here and is refused in one line."""
    import teleop.sim.guard as guard_mod
    from teleop.sim.plan import compile_plan
    from teleop.terminations import TERMINATION_TYPES

    assert set(guard_mod.CAUSALITY) == set(TERMINATION_TYPES)
    assert set(guard_mod.CAUSALITY.values()) == {"impedance"}
    kinds = {
        "force_source": FREE,
        "tf": {"type": "tf", "num": [1.0], "den": [1.0, 1.0]},
        "rlk": {"type": "rlk", "R": 2.0, "K": 3.0},
        "msd": {"type": "msd", "m": 0.1, "b": 2.0, "k": 3.0},
        "spring_wall": {"type": "spring_wall", "k": 3.0, "b": 2.0},
    }
    assert set(kinds) == set(TERMINATION_TYPES)
    for kind, spec in kinds.items():
        scn = load_scenario("dual-user-peb", [("ports.e.termination", spec), ("guard", {"type": "tdpa"})])
        plan = compile_plan(build_system(scn))
        assert plan.system.scenario.ports["e"].termination.kind == kind
        assert guard_mod.port_causality(plan) == ("impedance",) * 3
        # an impedance: a finite force for a finite velocity at every frequency (a velocity source is not)
        T = plan.system.scenario.ports["e"].termination.freqresp(np.array([0.1, 1.0, 10.0, 1e3]))
        assert np.all(np.isfinite(T))
    monkeypatch.setitem(guard_mod.CAUSALITY, "msd", "admittance")
    scn = load_scenario("dual-user-peb", [("ports.e.termination", kinds["msd"]), ("guard", {"type": "tdpa"})])
    with pytest.raises(UserError, match="port 'e' \\(termination 'msd'\\) is not impedance-causal"):
        Simulation(build_system(scn))


# ------------------------------------------------------------------ triple-user-ve, read honestly
RESONANT = "ports.h1.input.omega=27.06"
"""User 1's sine at the frequency where the gate finds the sampled loop's damping margin negative
(theta = 0.02706 rad/sample at dt = 1 ms: 27.06 rad/s; ``teleop check triple-user-ve``)."""


@pytest.fixture(scope="module")
def resonant_runs():
    out = {}
    for g in ("none", "tdpa", "tank"):
        scn = load_scenario("triple-user-ve", [RESONANT, ("guard", {"type": g})])
        out[g] = Simulation(build_system(scn)).run()
    return out


def _law_energy(res) -> np.ndarray:
    """``-sum U . dx`` over the steps, by hand from the run's series (the guard's observer, unguarded)."""
    return np.concatenate([[0.0], np.cumsum(-(res.control * np.diff(res.position, axis=0)).sum(axis=1))])


def test_triple_user_ve_goes_negative_without_a_guard_only_when_driven_at_its_unstable_mode(
    resonant_runs,
) -> None:
    """As scripted (user 1's sine at 1 rad/s) the sampled-unstable triple-user-ve neither diverges nor
    shows a negative observed energy within its 20 s (the mode grows x1.9; the observer's energy first
    dips below zero at t = 207 s, see docs/guards.md). Driven at the frequency the gate names, the law's
    observed energy goes negative within the scenario's duration: the acceptance item holds there."""
    scripted = Simulation(build_system(load_scenario("triple-user-ve", []))).run()
    assert scripted.status == "completed" and _law_energy(scripted).min() >= 0.0
    res = resonant_runs["none"]
    E = _law_energy(res)
    assert res.status == "completed" and E.min() < -1e-3
    assert 5.0 < np.argmax(E < -1e-9) * DT < 10.0  # first negative at 6.8 s


@pytest.mark.parametrize("guard", ["tdpa", "tank"])
def test_a_guard_keeps_the_resonant_triple_user_ve_passive(resonant_runs, guard) -> None:
    res = resonant_runs[guard]
    assert res.status == "completed" and res.steps == res.n_steps
    assert res.guard.active.any()
    assert res.guard.total_energy.min() >= -1e-9 and res.total_energy.min() >= -1e-9
    np.testing.assert_allclose(res.guard.total_energy, _law_energy(res), rtol=0, atol=1e-9)


# ------------------------------------------------------------------ the per-channel TDPA, by hand
def test_channel_shares_of_the_delayed_peb_by_hand() -> None:
    """PEB, alpha = 1/2: port h1's force reads h1 with [-Kp, -(Kv + Bd)] = [-100, -2], and h2's and
    e's forces read h1 with alpha [Kp, Kv] = [50, 0.5]; so h1 keeps 100.02 / 200.03 of its input and
    sends 50.0025 / 200.03 to each (the same for every port by symmetry). Lags: 0.08 s = 80 steps."""
    from teleop.sim.guard import channels
    from teleop.sim.plan import compile_plan

    ch = channels(compile_plan(build_system(load_scenario("dual-user-peb", DELAYED))))
    own, other = np.hypot(100.0, 2.0), 0.5 * np.hypot(100.0, 1.0)
    tot = own + 2 * other
    expect = np.full((3, 3), other / tot)
    np.fill_diagonal(expect, own / tot)
    np.testing.assert_allclose(ch.share, expect, rtol=1e-12)
    assert set(ch.names) == {"h1 -> h2", "h1 -> e", "h2 -> h1", "h2 -> e", "e -> h1", "e -> h2"}
    assert set(ch.lag.tolist()) == {80}


def _budgets_by_hand(works: np.ndarray, share: np.ndarray, lag: int, forward: float) -> np.ndarray:
    """The per-port budgets from the per-step port works, written out as plain loops: a port draws
    its output from its budget, a fraction ``forward`` of its budget and its input are shared by
    ``share`` (its own part kept), and what it sends to ``r`` arrives there ``lag`` steps later."""
    K, P = works.shape
    H = np.zeros(P)
    transit = [np.zeros((P, P)) for _ in range(lag)]  # [q, r] sent from q to r, newest first
    out = [H.copy()]
    for k in range(K):
        w = works[k]
        H = H + np.minimum(w, 0.0)
        give = np.maximum(w, 0.0) + forward * np.maximum(H, 0.0)
        H = H - forward * np.maximum(H, 0.0)
        H = H + give * np.diag(share)
        sent = give[:, None] * share
        np.fill_diagonal(sent, 0.0)
        transit.insert(0, sent)
        arrived = transit.pop()  # sent lag steps ago (this step's when lag = 0)
        H = H + arrived.sum(axis=0)
        out.append(H.copy())
    return np.array(out)


@pytest.mark.parametrize("guard", ["tdpa", "tank-port"])
def test_per_port_budgets_follow_the_channels_by_hand(unstable_runs, guard) -> None:
    """The delayed PEB under the per-channel TDPA and the per-port tanks: the budgets the guard kept
    equal the ones recomputed by hand from its per-port works (shares, 80-step channels, forwarding);
    no budget ever goes below zero (a port emits only what it kept or received); the law's observed
    energy is the budgets plus the energy in transit (and, for tanks, the overflow dissipated)."""
    res = unstable_runs["dual-user-peb", guard]
    log = res.guard
    assert log.form == ("channel" if guard == "tdpa" else "port") and log.active.mean() > 0.05
    works = np.diff(log.energy, axis=0)
    own, other = np.hypot(100.0, 2.0), 0.5 * np.hypot(100.0, 1.0)
    share = np.full((3, 3), other) / (own + 2 * other)
    np.fill_diagonal(share, own / (own + 2 * other))
    hand = _budgets_by_hand(works, share, 80, DT / 0.02)
    if guard == "tank-port":  # the tanks cap at 1 J (not reached here: nothing overflowed)
        assert log.dissipated[-1].sum() == 0.0
    else:  # the TDPA's dampers dissipated the deficits at the receiving ports
        assert log.dissipated[-1].sum() > 0.1
    np.testing.assert_allclose(log.levels, hand, rtol=0, atol=1e-9)
    assert log.levels.min() >= -1e-12
    transit = log.sent - log.received
    assert transit.min() >= 0.0 and transit.sum() > 0.0
    lhs = log.total_energy[-1]
    rhs = log.levels[-1].sum() + transit.sum() + (log.dissipated[-1].sum() if guard == "tank-port" else 0.0)
    assert lhs == pytest.approx(rhs, abs=1e-9)


def test_channel_and_network_tdpa_on_the_delayed_peb(unstable_runs) -> None:
    """The network observer sums every port's energy at once, which a delayed rig cannot know; the
    per-channel form uses only what has arrived, so it is the more conservative (more active)."""
    net = Simulation(
        build_system(
            load_scenario("dual-user-peb", [*DELAYED, ("guard", {"type": "tdpa", "form": "network"})])
        )
    ).run()
    ch = unstable_runs["dual-user-peb", "tdpa"]
    assert net.guard.form == "network" and net.status == "completed"
    assert net.guard.total_energy.min() >= -1e-9
    assert ch.guard.active.mean() > net.guard.active.mean()


def test_batch_per_port_tanks_equal_the_single_run() -> None:
    scn = [
        build_system(
            load_scenario(
                "dual-user-peb-b",
                [
                    ("duration", 1.0),
                    ("guard", {"type": "tank", "tanks": "port"}),
                    f"ports.h1.input.amplitude={a}",
                ],
            )
        )
        for a in (1.0, 2.0)
    ]
    out = BatchSimulation(scn).run()
    for system, rec in zip(scn, out, strict=True):
        one = Simulation(system).run()
        g = rec["guard"]
        assert g["form"] == "port" and one.guard.form == "port"
        assert g["observed_energy_min"] == float(one.guard.total_energy.min())
        assert g["level_min"] == float(one.guard.level.min())
        assert g["active_fraction"] == float(one.guard.active.mean()) and g["active_fraction"] > 0.0
        for c, name in enumerate(one.guard.channel_names):
            assert g["channels"][name]["sent"] == float(one.guard.sent[c])


# ------------------------------------------------------------------ wave variables
def test_wave_channels_keep_the_delayed_peb_bounded_and_lossless(unstable_runs) -> None:
    """The delayed PEB (T = 0.08 s > T* = 0.05 s) diverges in energy without a guard; with its three
    delayed robot pairs carried by wave channels it stays bounded and passive, and every channel's
    balance is exact: sent - received - stored = 0, and the energy the couplings put in (computed
    from the ends' forces and velocities, F . v) equals sent - received, to 1e-12 J."""
    res = unstable_runs["dual-user-peb", "wave"]
    w = res.wave
    assert res.guard is None and w is not None
    assert set(w.channels) == {"h1 <-> h2", "h1 <-> e", "h2 <-> e"}
    assert np.abs(w.balance).max() <= 1e-12
    np.testing.assert_allclose(w.energy[-1], w.sent - w.received, rtol=0, atol=1e-12)
    np.testing.assert_allclose(w.energy, w.stored, rtol=0, atol=1e-12)  # lossless at every step
    assert w.stored.min() >= 0.0 and w.stored.max() > 1e-4
    assert _law_energy(unstable_runs["dual-user-peb", "none"]).min() < -1e3
    from teleop.summary import format_summary, summarize

    s = summarize(res, build_system(load_scenario("dual-user-peb", DELAYED)).law)
    assert s["guard"]["type"] == "wave" and s["guard"]["observed_energy_min"] >= -1e-9
    assert abs(s["guard"]["channels"]["h1 <-> e"]["balance"]) <= 1e-12
    assert "guard     wave (b = 1): 3 channels" in format_summary(s)


def test_wave_needs_delayed_passive_pairs() -> None:
    with pytest.raises(UserError, match="wave variables need a law with delayed channels"):
        Simulation(build_system(load_scenario("dual-user-peb", [("guard", {"type": "wave"})])))
    scn = load_scenario("two-handed-3dof", ["controller.delay=0.01", ("guard", {"type": "wave"})])
    with pytest.raises(UserError, match="joins ports of different sizes"):
        Simulation(build_system(scn))


def test_batch_refuses_the_wave_guard() -> None:
    """The batch runs undelayed laws only, so a wave request there is refused, not run unguarded."""
    systems = [build_system(load_scenario("dual-user-peb", ["duration=0.1", ("guard", {"type": "wave"})]))]
    with pytest.raises(UserError, match="batch: the wave guard needs delayed channels \\(not batched\\)"):
        BatchSimulation(systems)


def test_wave_step_allocates_nothing() -> None:
    sim = Simulation(
        build_system(load_scenario("dual-user-peb", [*DELAYED, "duration=0.5", ("guard", {"type": "wave"})]))
    )
    sim.wave.reset(sim.history[0:1])
    sim.advance(0, 100)
    grown, _ = allocation.growth(lambda: sim.advance(100, 200), lambda: sim.advance(200, 400))
    assert grown == 0
