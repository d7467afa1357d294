"""``teleop batch``: the variants, the batched loop against the single simulation (bit for bit), the
gate per variant, the aggregate, the chunked sweep and its retries, the command line."""

from __future__ import annotations

import json
import shlex
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from teleop.cli import main
from teleop.errors import UserError
from teleop.gate import evaluate_gate
from teleop.pipeline import build, gate_variants, run_variants
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.sim.batch import BatchSimulation
from teleop.study import (
    HUMAN_ARM,
    ChunkFailure,
    Distribution,
    aggregate,
    disagreements,
    draw_overrides,
    parse_vary,
    rerun_command,
    run_sweep,
    worst_samples,
)
from teleop.summary import summarize
from teleop.system import build_system

SHORT = "duration=2.5"  # 2500 steps: two whole check chunks and a partial one


# ---------------------------------------------------------------------- variants
def test_parse_vary() -> None:
    assert parse_vary("controller.alpha=uniform:0.3:0.7") == (
        "controller.alpha",
        Distribution("uniform", (0.3, 0.7)),
    )
    assert parse_vary("a.b=choice:1,2.5,4")[1].args == (1.0, 2.5, 4.0)
    assert parse_vary("a=loguniform:0.1:10")[1].kind == "loguniform"
    for bad in (
        "alpha",
        "a=gauss:0:1",
        "a=uniform:1",
        "a=uniform:2:1",
        "a=loguniform:0:1",
        "a=normal:0:-1",
        "a=uniform:x:1",
        "a..b=const:1",
        "a=const:nan",
    ):
        with pytest.raises(UserError):
            parse_vary(bad)


def _msd(port: str, m: float, b: float, k: float) -> str:
    return f'ports.{port}.termination={{type = "msd", m = {m!r}, b = {b!r}, k = {k!r}}}'


def test_draws_follow_the_generator_in_order() -> None:
    scn = load_scenario("dual-user-peb")
    vary = [parse_vary("ports.e.termination.k=const:0"), parse_vary("controller.alpha=choice:0.25,0.75")]
    sets = draw_overrides(scn, vary, 3, seed=11)
    rng = np.random.default_rng(
        11
    )  # the same draws by hand: per sample h1 (m, b, k), h2 (m, b, k), e (m, b), alpha
    for sample in sets:
        expect = []
        for port, coeffs in (("h1", "mbk"), ("h2", "mbk"), ("e", "mb")):
            vals = {c: rng.uniform(*HUMAN_ARM[c].args) for c in coeffs}
            vals.setdefault("k", 0.0)
            expect.append(_msd(port, vals["m"], vals["b"], vals["k"]))
        expect.append(f"controller.alpha={[0.25, 0.75][int(rng.integers(2))]!r}")
        assert sample == expect


def test_default_variation_gives_passive_human_arms() -> None:
    scn = load_scenario("dual-user-peb")
    sets = draw_overrides(scn, [], 20, seed=3)
    for ov in sets:
        v = load_scenario("dual-user-peb", ov)
        for name in ("h1", "h2", "e"):
            term = v.ports[name].termination
            assert term.kind == "msd" and term.passivity_violation() is None
            t1, t2, tm1 = term(np.array([1.0, 2.0, -1.0]))[:, 0, 0].real  # T(s) = m s + b + k / s
            b = (t1 + tm1) / 2
            m_plus_k = (t1 - tm1) / 2
            m = (t2 - b - m_plus_k / 2) / 1.5  # T(2) = 2 m + b + k / 2
            k = m_plus_k - m
            assert 0.05 <= m <= 2.0 and 0.5 <= b <= 40.0 and -1e-9 <= k <= 1000.0
    same = draw_overrides(scn, [], 20, seed=3)
    assert same == sets and draw_overrides(scn, [], 20, seed=4) != sets


def test_unknown_port_and_layout_refusals() -> None:
    scn = load_scenario("dual-user-peb")
    with pytest.raises(UserError, match="no port"):
        draw_overrides(scn, [parse_vary("ports.h9.termination.m=const:1")], 1, 0)


def test_rerun_command_round_trips_through_the_shell() -> None:
    ov = ['ports.h1.termination={type = "msd", m = 0.1, b = 2.0, k = 3.0}', "controller.alpha=0.4"]
    line = rerun_command("dual-user-peb", ov, allow_unstable=True)
    assert shlex.split(line) == [
        "teleop",
        "run",
        "dual-user-peb",
        "--set",
        ov[0],
        "--set",
        ov[1],
        "--allow-unstable",
    ]


# ---------------------------------------------------------------------- the batched loop
def _alone(scenario: str, ov: list[str]) -> dict:
    system = build_system(load_scenario(scenario, ov))
    return summarize(Simulation(system).run(), system.law)


def _batch(scenario: str, sets: list[list[str]]) -> list[dict]:
    return BatchSimulation([build(scenario, ov) for ov in sets]).run()


def test_each_sample_bit_identical_to_its_run_alone() -> None:
    scn = load_scenario("dual-user-peb")
    sets = [[SHORT, *ov] for ov in draw_overrides(scn, [], 4, seed=5)]
    sets[1].append("controller.alpha=0.35")  # a gain variant in the same batch
    sets[2].append("bounds.max_abs_energy=1e-6")  # diverges part-way (the energy bound), then is frozen
    batch = _batch("dual-user-peb", sets)
    for ov, b in zip(sets, batch, strict=True):
        s = _alone("dual-user-peb", ov)
        assert (b["status"], b["message"], b["steps"]) == (s["status"], s["message"], s["steps"])
        assert b["energy_min"] == s["energy"]["min"] and b["t_energy_min"] == s["energy"]["t_min"]
        assert b["energy_final"] == s["energy"]["final"] and b["energy_peak"] == s["energy"]["peak"]
        assert b["port_energy_min"] == [p["energy_min"] for p in s["ports"].values()]
        assert b["max_position_error"] == s["max_position_error"]
    assert batch[2]["status"] == "diverged" and 0 < batch[2]["steps"] < 2500
    assert [b["status"] for i, b in enumerate(batch) if i != 2] == ["completed"] * 3


def test_unstable_design_loses_energy_in_the_batch_as_alone() -> None:
    # dual-user-peb-b sample 200 of seed 0 (found by `teleop batch dual-user-peb-b --samples 256`)
    ov = [
        _msd("h1", 0.17181080378312724, 22.561289352635235, 18.365710526358157),
        _msd("h2", 0.885367817425013, 16.903915606417993, 85.44032693986425),
        _msd("e", 0.21003643633565355, 23.688251617806973, 4.119828194307895),
    ]
    (b,) = _batch("dual-user-peb-b", [ov])
    s = _alone("dual-user-peb-b", ov)
    assert b["energy_min"] == s["energy"]["min"] < -1e-4


# ---------------------------------------------------------------------- the analysis side
def test_gate_per_variant_equals_the_gate() -> None:
    cases = [
        ("dual-user-peb", [SHORT]),
        ("dual-user-peb", [SHORT, "controller.alpha=0.3"]),
        ("dual-user-peb", [SHORT, 'ports.h1.termination={type = "msd", m = 0.05, b = 40.0, k = 1000.0}']),
        ("dual-user-peb-b", [SHORT]),
    ]
    for scenario, ov in cases:
        system = build_system(load_scenario(scenario, ov))
        (g,) = gate_variants([system], [ov])
        rep = evaluate_gate(system)
        assert (g["decision"], g["verdict"]) == (rep.decision, rep.verdict)
        assert g["sampled_radius"] == rep.sampled.spectral_radius


def test_chunk_refuses_without_allow_unstable() -> None:
    recs = run_variants("dual-user-peb-b", [[SHORT], [SHORT]])
    assert [r["status"] for r in recs] == ["refused", "refused"] and recs[0]["verdict"] == "unstable"
    recs = run_variants("dual-user-peb-b", [[SHORT]], allow_unstable=True)
    assert recs[0]["status"] == "completed" and recs[0]["decision"] == "refuse"


def _rec(decision: str, status: str, emin: float, peak: float = 1.0, err: float | None = 0.1) -> dict:
    steps = 10 if status == "completed" else 4
    return {
        "sampled_radius": 1.0 if decision != "refuse" else 1.5,
        "decision": decision,
        "status": status,
        "energy_min": emin,
        "energy_peak": peak,
        "energy_final": 0.5,
        "steps": steps,
        "max_position_error": err,
    }


def test_aggregate_disagreements_and_worst() -> None:
    recs = [
        _rec("pass", "completed", 0.0),
        _rec("pass-marginal", "completed", -1e-3),  # disagreement: energy negative
        _rec("pass", "diverged", 0.0),  # disagreement: diverged
        _rec("refuse", "completed", -2e-3),  # not a disagreement: the gate refused it
        _rec("refuse", "refused", 0.0),
        _rec("pass", "completed", -1e-12, err=0.3),  # within the tolerance: not negative
    ]
    a = aggregate(recs)
    assert (a["samples"], a["simulated"], a["refused"], a["completed"], a["diverged"]) == (6, 5, 1, 4, 1)
    assert a["negative_energy"] == 2 and a["negative_energy_fraction"] == 2 / 5
    assert a["decisions"] == {"pass": 3, "pass-marginal": 1, "refuse": 2}
    assert a["sampled_bounded"] == 4 and a["sampled_bounded_but_diverged"] == 1
    assert a["energy_min"]["min"] == -2e-3 and a["energy_min"]["max"] == 0.0
    assert disagreements(recs) == [1, 2]
    assert worst_samples(recs, 3) == [2, 3, 1]


# ---------------------------------------------------------------------- chunks and retries
def test_chunked_sweep_equals_one_chunk_and_retries_are_reported() -> None:
    scn = load_scenario("dual-user-peb")
    sets = [["duration=1.0", *ov] for ov in draw_overrides(scn, [], 5, seed=2)]
    whole, retried = run_sweep("dual-user-peb", sets, chunk=5)
    assert retried == []
    calls: list[int] = []

    def flaky(scenario: str, part: list[list[str]], allow: bool, nthread: int) -> list[dict]:
        calls.append(len(part))
        if len(calls) == 2:
            raise RuntimeError("worker lost")
        return run_variants(scenario, part, allow, nthread)

    chunked, retried = run_sweep("dual-user-peb", sets, chunk=2, chunk_fn=flaky)
    assert chunked == whole and calls == [2, 2, 2, 1]
    assert len(retried) == 1 and "chunk 1 failed (RuntimeError: worker lost); retry 1 of 2" in retried[0]

    def broken(scenario: str, part: list[list[str]], allow: bool, nthread: int) -> list[dict]:
        raise RuntimeError("always")

    with pytest.raises(ChunkFailure) as err:
        run_sweep("dual-user-peb", sets, chunk=3, retries=1, chunk_fn=broken)
    assert set(err.value.failed) == {0, 1} and len(err.value.retried) == 2


# ---------------------------------------------------------------------- the command line
def test_cli_sweep_and_rerun_of_the_worst(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "b.json"
    argv = ["batch", "dual-user-peb", "--samples", "3", "--set", "duration=1.5", "--seed", "7"]
    assert main([*argv, "--json", str(out), "--no-progress"]) == 0
    rep = json.loads(out.read_text())
    a = rep["aggregate"]
    assert (a["samples"], a["completed"], a["negative_energy"], rep["disagreements"]) == (3, 3, 0, [])
    assert "every one of the 3 samples the gate passes stayed bounded and passive" in capsys.readouterr().out
    worst = rep["worst"][0]
    cmd = shlex.split(worst["command"])
    assert cmd[:3] == ["teleop", "run", "dual-user-peb"]
    js = tmp_path / "s.json"
    assert main([*cmd[1:], "--summary", str(js), "--no-progress"]) == 0
    alone = json.loads(js.read_text())
    assert alone["energy"]["final"] == worst["energy_final"]
    assert alone["max_position_error"] == worst["max_position_error"]


def test_cli_refusal_and_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["batch", "dual-user-peb-b", "--samples", "2", "--set", "duration=0.5", "--no-progress"]) == 1
    assert "the gate refuses 2 of 2 variants" in capsys.readouterr().err
    assert main(["batch", "dual-user-peb", "--samples", "0"]) == 2
    assert main(["batch", "dual-user-peb", "--samples", "2", "--vary", "controller.alpha=beta:1:2"]) == 2
    assert main(["batch", "dual-user-peb", "--samples", "2", "--vary", "controller.nope=const:1"]) == 2


def test_variants_share_each_distinct_device_linearization() -> None:
    """Many variants of one scenario linearize each distinct device once, and variants with the same
    controller share one closed loop; the shared parts give the same teleoperator as building the
    variant alone."""
    from analysis.linearize import Linearization

    shared: dict = {}
    sets = [["controller.Kv_s.0.0=55.0"], ["duration=2.0"], []]
    systems = [build("two-handed-3dof-fixed", s, shared) for s in sets]
    assert len([v for v in shared.values() if isinstance(v, Linearization)]) == len(systems[0].devices) == 2
    assert all(
        a.lin is b.lin for s in systems[1:] for a, b in zip(systems[0].devices, s.devices, strict=True)
    )
    assert systems[1].teleoperator is systems[2].teleoperator and systems[1].law is systems[2].law
    assert systems[0].teleoperator is not systems[1].teleoperator  # another gain: its own loop
    w = np.array([0.3, 3.0, 30.0])
    for s, o in zip(systems, sets, strict=True):
        alone = build("two-handed-3dof-fixed", o)
        np.testing.assert_array_equal(s.teleoperator.freqresp(w), alone.teleoperator.freqresp(w))


def test_progress_moves_inside_a_chunk() -> None:
    # two chunks of 3 samples run here: between the chunk ends (3, 6) the bar hears the building,
    # the gating and every 1000 steps of the run, never going back
    sets = [[SHORT, *ov] for ov in draw_overrides(load_scenario("dual-user-peb"), [], 6, seed=2)]
    seen: list[float] = []
    samples, _ = run_sweep("dual-user-peb", sets, chunk=3, progress=seen.append)
    assert len(samples) == 6
    assert seen == sorted(seen) and seen[-1] == 6
    inside = [p for p in seen if 0 < p < 3]
    assert len(inside) >= 3 + 3 + 2  # built and gated per sample, then the run's chunks
    assert 3 in seen and any(3 < p < 6 for p in seen)


def test_inputs_are_made_chunk_by_chunk_per_sample() -> None:
    # one sample with its own input: its run is still the run alone, bit for bit; and the batch's
    # memory does not grow with the duration (no whole input series is made)
    sets = [[SHORT], [SHORT, 'ports.h1.input={type = "sine", amplitude = 2.5, omega = 3.0}']]
    batch = _batch("dual-user-peb", sets)
    for ov, b in zip(sets, batch, strict=True):
        s = _alone("dual-user-peb", ov)
        assert b["energy_final"] == s["energy"]["final"]
        assert b["max_position_error"] == s["max_position_error"]
    assert batch[0]["energy_final"] != batch[1]["energy_final"]

    class Enough(Exception):
        pass

    def stop_after_two(done: int, total: int) -> None:
        if done >= 2000:
            raise Enough

    sim = BatchSimulation([build("dual-user-peb", ["duration=1e6"]) for _ in range(2)])
    tracemalloc.start()
    try:
        with pytest.raises(Enough):
            sim.run(stop_after_two)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20  # a whole series of 1e9 steps would be 24 GB per sample
