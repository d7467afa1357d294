"""``teleop reproduce``: the files, every claim row, the disagreements, and numbers checked independently.

References: the gate re-evaluated here (:func:`teleop.gate.evaluate_gate`), paper 000's printed
eq. (26) typed in straight from the paper and solved per frequency with numpy, the physical model of
``tests/paper_cases.py`` (hand-derived), and the MuJoCo run against the exact LTI simulation.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from paper_cases import trilateral_mesh

from teleop.cli import main
from teleop.reproduce import TABLE000, mesh_network, mesh_port1_energy, mesh_port1_realization

ROWS = {
    ("000", "Table 1 (A)"),
    ("000", "Table 1 (B)"),
    ("000", "Fig. 4 (A)"),
    ("000", "Fig. 4 (B)"),
    ("001", "Table 1 (A)"),
    ("001", "Table 1 (B)"),
    ("001", "Fig. 7"),
    ("001", "Fig. 8"),
    ("001", "Table 2"),
    ("001", "Fig. 10"),
    ("001", "Fig. 11"),
    ("001", "Table 2, with hardware effects"),
    ("002", "Table 1, k_pmyz = 30"),
    ("002", "Table 1, k_pmyz = 300"),
    ("002", "Fig. 4, k_pmyz = 30"),
    ("002", "Fig. 4, k_pmyz = 300"),
    ("002", "corrected design (this project)"),
    ("peg", "Section 3: two hands vs one 3-DOF master"),
}


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--out", str(d), "--quick"]) == 0
    return d


@pytest.fixture(scope="module")
def results(out: Path) -> dict:
    return json.loads((out / "results.json").read_text())


def test_files_and_rows(out: Path, results: dict) -> None:
    assert (out / "report.md").is_file()
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert len(pngs) == 4 and all((out / p).stat().st_size > 10_000 for p in pngs)
    assert {(c["paper"], c["item"]) for c in results["claims"]} == ROWS
    report = (out / "report.md").read_text()
    for c in results["claims"]:
        assert f"| {c['paper']} | {c['item']} |" in report
        assert c["agree"] in ("agree", "disagree", "partly", "not yet measured")
    for p in pngs:
        assert f"]({p})" in report


def test_disagreements(results: dict) -> None:
    rows = {(c["paper"], c["item"]): c for c in results["claims"]}
    for key in (("000", "Table 1 (B)"), ("002", "Table 1, k_pmyz = 30"), ("002", "Fig. 4, k_pmyz = 30")):
        assert rows[key]["agree"] == "disagree"
        assert "ERRATA" in rows[key]["why"]
    assert rows[("000", "Fig. 4 (B)")]["agree"] == "disagree"
    assert rows[("001", "Table 1 (B)")]["agree"] == "agree"


@pytest.mark.parametrize(
    ("scenario", "path"),
    [
        ("triple-user-ve", ("paper000", "A", "scenario")),
        ("triple-user-ve-b", ("paper000", "B", "scenario")),
        ("dual-user-peb", ("paper001", "A")),
        ("dual-user-peb-b", ("paper001", "B")),
        ("dual-user-experiment", ("paper001", "experiment")),
        ("two-handed-3dof", ("paper002", "k30")),
        ("two-handed-3dof-b", ("paper002", "k300")),
        ("two-handed-3dof-fixed", ("paper002", "fixed")),
    ],
)
def test_json_matches_gate(results: dict, bundled_gate, scenario: str, path: tuple[str, ...]) -> None:
    node = results
    for k in path:
        node = node[k]
    g = node["gate"]
    rep = bundled_gate(scenario)  # the gate evaluated on its own (shared with tests/test_gate.py)
    ex = rep.analysis.exact
    assert g["verdict"] == ex.verdict and g["decision"] == rep.decision
    assert g["passive"] == rep.analysis.passive
    if np.isfinite(ex.damping_margin):
        assert g["damping_margin"] == pytest.approx(ex.damping_margin, abs=1e-9)
    else:
        assert g["damping_margin"] is None  # non-finite: null, and which one beside it
        assert g["damping_margin_nonfinite"] == str(ex.damping_margin)
    assert g["mu_peak"] == pytest.approx(ex.mu_peak, rel=1e-12)
    assert (g["witness"] is None) == (ex.witness is None)


def test_json_energies(results: dict) -> None:
    """The signs the rows rest on: the lossless mesh never returns energy, PEB (B) does."""
    for tab in "AB":
        run = results["paper000"][tab]["scenario"]["run"]
        assert run["status"] == "completed" and run["ports"]["h1"]["energy_min"] >= -1e-9
    assert results["paper001"]["B"]["run"]["total_energy_min"] < 0.0
    assert results["paper002"]["k30"]["run"]["status"] == "diverged"
    assert results["paper002"]["fixed"]["run"]["status"] == "completed"


def _printed_direct(table: str, s: np.ndarray, mm: float = 1.6) -> np.ndarray:
    """Eq. (26) exactly as printed (a_i, q_i, A, B), solved at each ``s``."""
    p = TABLE000[table]
    k12, k13, k23 = p["Kij"]
    kij = {(0, 1): k12, (0, 2): k13, (1, 2): k23}
    kk = lambda i, j: kij[(min(i, j), max(i, j))]  # noqa: E731
    km, m0, k0 = p["Km"], p["M0"], p["K0"]
    out = []
    for sk in s:
        a_i = [
            m0[i] * sk + (km[i] + sum(kk(i, j) for j in range(3) if j != i) + k0[i]) / sk for i in range(3)
        ]
        q = [(mm * sk**2 + km[i]) / km[i] for i in range(3)]
        a = np.array([[a_i[i] * sk if i == j else -kk(i, j) / km[j] for j in range(3)] for i in range(3)])
        b = np.array(
            [
                [(a_i[i] * q[i] * sk - km[i]) / sk if i == j else -q[j] * kk(i, j) / sk for j in range(3)]
                for i in range(3)
            ]
        )
        out.append(np.linalg.solve(a, b))
    return np.array(out)


@pytest.mark.parametrize("table", ["A", "B"])
def test_mesh_networks_against_independent_forms(table: str) -> None:
    w = np.array([0.3, 1.0, 4.45, 17.0])
    s = 1j * w
    printed = mesh_network(table, printed=True).freqresp(w)
    ref = _printed_direct(table, s)
    assert np.max(np.abs(printed - ref)) <= 1e-9 * np.max(np.abs(ref))
    phys = mesh_network(table, printed=False).freqresp(w)
    ref = trilateral_mesh(table).freqresp(w)
    assert np.max(np.abs(phys - ref)) <= 1e-9 * np.max(np.abs(ref))


@pytest.mark.parametrize(("table", "printed"), [("A", False), ("A", True), ("B", False), ("B", True)])
def test_port1_realization_is_the_terminated_admittance(table: str, printed: bool) -> None:
    """``V_1 / F_1`` of the state space equals ``1 / (Z11 - Z1r (Zrr + T)^-1 Zr1)`` with ``T = 1/(s+1)``."""
    w = np.array([0.2, 1.0, 3.0, 9.0])
    z = _printed_direct(table, 1j * w) if printed else trilateral_mesh(table).freqresp(w)
    t = 1.0 / (1j * w + 1.0)
    zc = z[:, 0, 0] - np.einsum(
        "fi,fij,fj->f", z[:, 0, 1:], np.linalg.inv(z[:, 1:, 1:] + t[:, None, None] * np.eye(2)), z[:, 1:, 0]
    )
    a, b, c = mesh_port1_realization(table, printed)
    g = (c @ np.linalg.solve(1j * w[:, None, None] * np.eye(a.shape[0]) - a, b))[:, 0, 0]
    np.testing.assert_allclose(g * zc, 1.0, atol=1e-9)


@pytest.mark.parametrize(("table", "rtol"), [("A", 0.05), ("B", 1e-3)])
def test_lti_energy_matches_mujoco(results: dict, table: str, rtol: float) -> None:
    """Second method for the physical port-1 energy: exact LTI vs the 1 kHz MuJoCo run (5 s)."""
    dur = results["duration"]
    t = np.arange(0.0, dur + 5e-4, 1e-3)
    _, e = mesh_port1_energy(table, False, t)
    mj = results["paper000"][table]["scenario"]["run"]["ports"]["h1"]["energy_final"]
    assert e[-1] == pytest.approx(mj, rel=rtol)
    assert e.min() >= -1e-12


def test_hardware_row_says_what_changed(results: dict) -> None:
    """The dual-user experiment again with the devices' hardware: gated, run, and compared."""
    rows = {(c["paper"], c["item"]): c for c in results["claims"]}
    row = rows[("001", "Table 2, with hardware effects")]
    hw, ideal = results["paper001"]["experiment_hardware"], results["paper001"]["experiment"]
    assert hw["overrides"] and not ideal["overrides"]
    # the gate decides on the sampled basis: at 1 kHz a force-source hand on a Phantom yaw grows
    # (docs/sampled.md), with the hardware effects as without; the report runs it anyway
    assert hw["run"]["status"] == "completed"
    assert hw["gate"]["decision"] == ideal["gate"]["decision"] == "refuse"
    assert hw["gate"]["sampled"]["verdict"] == "unstable" and hw["gate"]["sampled"]["witness"]["rho"] > 1
    assert any("linear guarantee" in w for w in hw["warnings"])
    assert set(hw["actuators"]) == {"m1.q1", "m2.q1", "s.q1"}
    ratio = hw["motion"]["max_abs_slave"] / ideal["motion"]["max_abs_slave"]
    assert f"slave excursion x{ratio:.2f}" in row["measured"] and "saturated: m1.q1" in row["measured"]
    if hw["run"]["total_energy_min"] < -1e-9:  # the observer went negative: the row says why
        assert row["agree"] == "disagree" and "encoder dither (Abbott & Okamura)" in row["why"]


def test_peg_row_is_the_study_with_its_uncertainty(results: dict) -> None:
    """The peg row rests on the study's run records: the nominal cell's counts recounted from them, the
    paired time difference recomputed (numpy mean and the t_{0.975, n-1} interval from scipy's table
    value), and the row says ``agree`` only when that interval excludes 0 or the Wilson intervals of the
    success rates are disjoint."""
    from scipy import stats

    study = results["peg"]["study"]
    nom = study["nominal"]
    runs = [r for r in study["runs"] if r["point"] == nom]
    assert {r["mode"] for r in runs} == {"two-handed", "single"}
    cell = study["cells"]["crosstalk"][repr(nom["crosstalk"])]
    for mode in ("two-handed", "single"):
        mine = [r for r in runs if r["mode"] == mode]
        assert cell[mode]["runs"] == len(mine) == len(study["seeds"])
        assert cell[mode]["successes"] == sum(r["success"] for r in mine)
    two = {r["seed"]: r for r in runs if r["mode"] == "two-handed"}
    d = np.array(
        [
            r["time_to_bottom"] - two[r["seed"]]["time_to_bottom"]
            for r in runs
            if r["mode"] == "single" and r["success"] and two[r["seed"]]["success"]
        ]
    )
    diff = study["paired"]["crosstalk"][repr(nom["crosstalk"])]
    if d.size > 1:
        half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / np.sqrt(d.size)
        assert diff["mean"] == pytest.approx(d.mean(), abs=1e-12)
        assert diff["hi"] - diff["mean"] == pytest.approx(half, rel=1e-9)
    row = next(c for c in results["claims"] if c["paper"] == "peg")
    beyond = d.size > 1 and diff["lo"] > 0
    disjoint = cell["two-handed"]["success_ci"][0] > cell["single"]["success_ci"][1]
    assert (row["agree"] == "agree") == bool(beyond or disjoint)
    assert "95 %" in row["measured"] and "[" in row["measured"]


def test_report_has_the_peg_study_table(out: Path, results: dict) -> None:
    """One table row per factor, level and mode of the study, with the counts of its cells."""
    report = (out / "report.md").read_text()
    assert "## Peg-in-hole study" in report
    study = results["peg"]["study"]
    for factor, levels in study["cells"].items():
        for level, cell in levels.items():
            for mode in ("two-handed", "single"):
                c = cell[mode]
                assert f"| {factor} | {level} | {mode} | {c['successes']}/{c['runs']} [" in report


def test_guards_section(out: Path, results: dict) -> None:
    """The run-time guards beside the corrected designs (teleop.compare) are in the report: every case,
    every variant; a guarded run that completed kept the law's observed energy >= -1e-9 J."""
    g = results["guards"]
    assert set(g["cases"]) == {
        "dual-user-peb-b",
        "two-handed-3dof",
        "two-handed-3dof-b",
        "triple-user-ve",
        "triple-user-ve-resonant",
        "delayed-peb",
    }
    for case in g["cases"].values():
        assert set(case["variants"]) == {"none", "tdpa", "tank", "corrected"}
        assert case["variants"]["corrected"]["bounded"]
        for v in ("tdpa", "tank"):
            assert case["variants"][v]["law_energy_min"] >= -1e-9
    assert "Run-time guards beside the gate's corrected design" in (out / "report.md").read_text()
