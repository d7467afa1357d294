"""``teleop linearize``: JSON equals the API, text output, and one-line errors with exit status 2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import teleop.cli as cli
from analysis.linearize import linearize

MODELS = Path(__file__).parent / "models"
ARM = str(MODELS / "planar_arm.xml")


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        rc = cli.main(["linearize", *args])
    except SystemExit as exc:  # argparse usage errors
        rc = int(exc.code)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_matches_the_api(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, ARM, "--port", "tip", "--omega", "0.5", "3", "40", "--qpos", "bent", "--json")
    assert rc == 0
    rep = json.loads(out)
    assert {"ports", "omega", "real", "imag"} <= set(rep)
    assert rep["ports"] == ["tip"] and rep["omega"] == [0.5, 3.0, 40.0]
    z = linearize(ARM, ["tip"], qpos="bent").impedance(np.array([0.5, 3.0, 40.0]))
    np.testing.assert_array_equal(np.array(rep["real"]), z.real)
    np.testing.assert_array_equal(np.array(rep["imag"]), z.imag)
    assert np.array(rep["real"]).shape == (3, 2, 2)
    assert rep["form"] == "rigid" and np.array(rep["M"]).shape == (2, 2)


@pytest.mark.parametrize(
    "qpos",
    [["bent"], ["j1=0.3", "j2=0.9"], ["0.3", "0.9"]],
)
def test_operating_point_forms(capsys: pytest.CaptureFixture[str], qpos: list[str]) -> None:
    rc, out, _ = _run(capsys, ARM, "--port", "joints", "--omega", "2", "--qpos", *qpos, "--json")
    assert rc == 0
    rep = json.loads(out)
    np.testing.assert_allclose(rep["qpos"], [0.3, 0.9], rtol=0, atol=0)
    want = linearize(ARM, ["joints"], qpos=[0.3, 0.9]).port_M
    np.testing.assert_array_equal(np.array(rep["M"]), want)


def test_lock_and_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(
        capsys, ARM, "--port", "tipx", "--omega", "1", "--lock", "j1", "--qpos", "j1=0.5", "j2=0.2"
    )
    assert rc == 0
    assert "locked  j1 (removed)" in out
    assert "omega = 1 rad/s" in out and "Re Z" in out and "Im Z" in out
    assert "M (inertia) at the ports" in out
    m = linearize(ARM, ["tipx"], qpos={"j1": 0.5, "j2": 0.2}, lock=["j1"]).port_M[0, 0]
    assert f"{m:.6g}" in out


def test_state_space_form_prints_no_rigid_matrices(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _run(capsys, str(MODELS / "two_mass.xml"), "--port", "hand", "--omega", "1", "--json")
    assert rc == 0
    rep = json.loads(out)
    assert rep["form"] == "statespace" and rep["M"] is None


@pytest.mark.parametrize(
    "args",
    [
        ["missing.xml", "--port", "tip", "--omega", "1"],
        [ARM, "--port", "nope", "--omega", "1"],
        [ARM, "--port", "tip", "--omega", "0"],
        [ARM, "--port", "tip", "--omega", "-3"],
        [ARM, "--port", "tip", "--omega", "fast"],
        [ARM, "--port", "tip", "--omega", "inf"],
        [ARM, "--port", "tip", "--omega", "1", "--lock", "nope"],
        [ARM, "--port", "tip", "--omega", "1", "--qpos", "0.1"],
        [ARM, "--port", "tip", "--omega", "1", "--qpos", "j1=0.1", "0.2"],
        [ARM, "--port", "tip", "--omega", "1", "--qpos", "nokey"],
        [ARM, "--port", "tip", "j1", "--omega", "1"],
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], args: list[str]) -> None:
    rc, out, err = _run(capsys, *args)
    assert rc == 2
    assert out == ""
    assert err.startswith("teleop: error: ") and len(err.strip().splitlines()) == 1


def test_missing_option_is_a_usage_error(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = _run(capsys, ARM, "--omega", "1")
    assert rc == 2 and out == "" and "Traceback" not in err
    assert err.strip().splitlines() == ["teleop: error: --port is required for a model file"]


def test_compile_error_is_reported(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body><joint name='a' type='hinge'/></body></worldbody></mujoco>")
    rc, _, err = _run(capsys, str(bad), "--port", "a", "--omega", "1")
    assert rc == 2 and err.startswith("teleop: error: ") and len(err.strip().splitlines()) == 1
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body><joint foo='1'/></body></worldbody>")
    rc, _, err = _run(capsys, str(broken), "--port", "a", "--omega", "1")
    assert rc == 2 and err.startswith("teleop: error: ") and len(err.strip().splitlines()) == 1
