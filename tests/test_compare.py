"""``teleop compare``: the guards beside the corrected design; numbers checked by a second route.

The law's observed energy of a guarded run is the guard's running observer; the comparison's
``-sum U . dx`` from the recorded forces and positions must give the same series. The corrected
design is the ideal reference, so its deviations are zero, and its tracking error equals the
summary's (:func:`teleop.summary.summarize`, the run's own figure).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop.cli import main
from teleop.compare import _law_energy, compare
from teleop.pipeline import run
from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import build_system


@pytest.fixture(scope="module")
def cmp() -> dict:
    return compare(["dual-user-peb-b", "two-handed-3dof-b"], duration=3.0, gate=False)


def test_guarded_variants_bounded_and_passive(cmp) -> None:
    for name, c in cmp["cases"].items():
        for g in ("tdpa", "tank"):
            r = c["variants"][g]
            assert r["bounded"], (name, g)
            assert r["law_energy_min"] >= -1e-9 and r["port_energy_min"] >= -1e-9
            assert r["active_fraction"] > 0.05 and "hides the instability" in r["assessment"]
        assert c["variants"]["corrected"]["position_deviation"] == {"rms": 0.0, "peak": 0.0}
    none = cmp["cases"]["two-handed-3dof-b"]["variants"]["none"]
    assert not none["bounded"] and none["assessment"] == "diverges"
    peb = cmp["cases"]["dual-user-peb-b"]["variants"]["none"]
    assert peb["law_energy_min"] < -0.1 and "not passive" in peb["assessment"]


def test_corrected_tracking_is_the_runs_own(cmp) -> None:
    s = run("dual-user-peb", ["duration=3.0"]).summary()
    peak = cmp["cases"]["dual-user-peb-b"]["variants"]["corrected"]["tracking_error"]["peak"]
    assert peak == pytest.approx(s["max_position_error"], rel=1e-12)


def test_law_energy_two_routes() -> None:
    res = Simulation(
        build_system(load_scenario("two-handed-3dof", ["duration=2.0", 'guard={type="tdpa"}']))
    ).run()
    np.testing.assert_allclose(_law_energy(res), res.guard.total_energy, rtol=0, atol=1e-9)


def test_cli(tmp_path: Path, capsys) -> None:
    out = tmp_path / "c.json"
    assert main(["compare", "dual-user-peb-b", "--duration", "0.5", "--no-gate", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data["cases"]["dual-user-peb-b"]["variants"]) == {"none", "tdpa", "tank", "corrected"}
    assert "| tdpa |" in capsys.readouterr().out
    assert main(["compare", "nosuch", "--no-gate"]) == 2
    assert "unknown case 'nosuch'" in capsys.readouterr().err


def test_delayed_case_has_the_per_port_tanks_and_the_wave_channels() -> None:
    """The delayed PEB: the per-channel TDPA (auto), the per-port tanks and the wave channels, each
    bounded and passive over the run; the wave's channel balance is exact; the undelayed cases do
    not get the wave variant (it needs a delay)."""
    c = compare(["delayed-peb"], duration=3.0, gate=False)["cases"]["delayed-peb"]["variants"]
    assert set(c) == {"none", "tdpa", "tank", "tank-port", "wave", "corrected"}
    for v in ("tdpa", "tank-port", "wave"):
        assert c[v]["bounded"] and c[v]["law_energy_min"] >= -1e-9 and c[v]["port_energy_min"] >= -1e-9
    assert c["wave"]["wave"]["balance"] <= 1e-12 and "lossless" in c["wave"]["assessment"]
    # (unguarded, its law's energy first goes negative at 9.3 s: tests/test_guards.py runs the 20 s)
