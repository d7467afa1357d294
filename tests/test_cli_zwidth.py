"""``teleop zwidth``: the published Z-width boundaries reproduced (within 1 %) at chosen b, T, B, Delta,
f_c; the JSON, the plot and the errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop.cli import main

YAW = "assets/phantom/phantom_1dof.xml"  # b = 5e-4 N m s/rad, J = 3.76448e-3 kg m^2
BASE = "assets/rehab/rehab_1dof.xml"  # b = 0.1 N m s/rad, J = 0.1375 kg m^2


def zw(capsys, *argv: str) -> dict:
    assert main(["zwidth", *argv, "--json", "-"]) == 0
    return json.loads(capsys.readouterr().out)


def kmax(doc: dict) -> np.ndarray:
    return np.array([np.nan if k is None else k for k in doc["K_max"]], dtype=float)


@pytest.mark.parametrize(("model", "port", "b", "dt"), [(YAW, "yaw", 5e-4, 1e-3), (BASE, "base", 0.1, 5e-4)])
def test_colgate_schenkel(capsys, model: str, port: str, b: float, dt: float) -> None:
    doc = zw(
        capsys, model, "--port", port, "--dt", str(dt), f"--B={-1.5 * b}:{1.5 * b}:12"
    )  # no point at |B| = b
    assert doc["port"] == port and doc["dt"] == dt and doc["basis"] == "hardware"
    assert doc["device_damping"] == pytest.approx(b, rel=1e-9)
    B = np.array(doc["B"])
    ref = 2 * (b - np.abs(B)) / dt  # b > K T / 2 + |B|
    got = kmax(doc)
    inside = ref > 0
    np.testing.assert_allclose(got[inside], ref[inside], rtol=1e-2)
    assert np.all(np.isnan(got[ref < 0]))
    assert [k is None for k in doc["K_max"]] == list(ref < 0)


@pytest.mark.parametrize(("fc", "delta"), [(0.004, 1e-4), (0.02, 1e-4), (0.001, 2e-5)])
def test_abbott_okamura(capsys, fc: float, delta: float) -> None:
    dt = 1e-3
    doc = zw(
        capsys, BASE, "--port", "base", "--dt", str(dt), "--B", "0:0.05:3",
        "--quantization", str(delta), "--coulomb", str(fc),
    )  # fmt: skip
    ref = min(2 * 0.1 / dt, 2 * fc / delta)  # K <= 2 b / T and K <= 2 f_c / Delta
    assert kmax(doc)[0] == pytest.approx(ref, rel=1e-2)
    assert doc["published"]["abbott_okamura"][0] == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize(("hz", "B"), [(20.0, 0.05), (50.0, 0.08), (200.0, 0.02)])
def test_brown_colgate_backward_filter(capsys, hz: float, B: float) -> None:
    dt, b = 1e-3, 0.1
    doc = zw(
        capsys, BASE, "--port", "base", "--dt", str(dt), "--filter", str(hz),
        "--filter-form", "backward", "--B", f"{B}:{B}:1",
    )  # fmt: skip
    tau = 1 / (2 * np.pi * hz)
    ref = 2 * (b - B * dt / (dt + 2 * tau)) / dt  # b > K T / 2 + B T / (T + 2 tau)
    assert kmax(doc)[0] == pytest.approx(ref, rel=1e-2)


def test_zoh_filter_derived_bound(capsys) -> None:
    dt, b, hz, B = 1e-3, 0.1, 50.0, 0.06
    doc = zw(capsys, BASE, "--port", "base", "--dt", str(dt), "--filter", str(hz), "--B", f"{B}:{B}:1")
    a = np.exp(-2 * np.pi * hz * dt)
    c = np.linspace(-1, 1, 200001)
    g = -(1 - a) * (2 * c * c - 1 - a * c) / (1 + a * a - 2 * a * c)  # the filtered damper, one sample behind
    ref = 2 * (b - B * g.max()) / dt
    assert kmax(doc)[0] == pytest.approx(ref, rel=1e-6)


def test_sampled_basis_of_a_damped_mass(capsys) -> None:
    # MuJoCo's implicit damping Euler: Re Z_dev = b + m (1 - cos theta) / T, so
    # K_max = 2 / T min(b + B, b + 2 m / T - B)
    dt, b, m = 1e-3, 5e-4, 3.76448e-3
    doc = zw(capsys, YAW, "--port", "yaw", "--dt", str(dt), "--basis", "sampled", "--B=-0.0004:0.002:7")
    B = np.array(doc["B"])
    ref = 2 / dt * np.minimum(b + B, b + 2 * m / dt - B)
    np.testing.assert_allclose(kmax(doc), ref, rtol=1e-4)
    # far more than the hardware allows: the integrator's own dissipation
    hw = zw(capsys, YAW, "--port", "yaw", "--dt", str(dt), "--B", "0.0004:0.0004:1")
    assert kmax(doc)[3] > 10 * kmax(hw)[0]


def test_delay_halves_and_more(capsys) -> None:
    # a spring N samples late: Phi = K T sin((2N + 1) theta / 2) / (2 sin(theta / 2)),
    # largest at theta -> 0: (2N + 1) K T / 2
    for n in (1, 2, 4):
        doc = zw(capsys, YAW, "--port", "yaw", "--dt", "0.001", "--delay", str(n), "--B", "0:0:1")
        assert kmax(doc)[0] == pytest.approx(2 * 5e-4 / ((2 * n + 1) * 1e-3), rel=1e-6)


def test_png_and_table(capsys, tmp_path: Path) -> None:
    out = tmp_path / "z.png"
    assert main(["zwidth", YAW, "--port", "yaw", "--dt", "0.001", "--png", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Z-width" in text and "colgate_schenkel" in text
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv",
    [
        ["--port", "yaw", "--dt", "0"],
        ["--port", "yaw", "--dt", "0.001", "--B", "1:2"],
        ["--port", "yaw", "--dt", "0.001", "--B", "2:1:3"],
        ["--port", "yaw", "--dt", "0.001", "--B", "0:1:0"],
        ["--port", "yaw", "--dt", "0.001", "--quantization", "1e-4"],
        ["--port", "yaw", "--dt", "0.001", "--delay", "-1"],
        ["--port", "yaw", "--dt", "0.001", "--filter", "-3"],
        ["--port", "nope", "--dt", "0.001"],
        ["--port", "yaw", "--dt", "0.001", "--electrical=-1e-4"],
        ["--port", "yaw", "--dt", "0.001", "--electrical", "nan"],
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv: list[str]) -> None:
    assert main(["zwidth", YAW, *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("teleop: error:") and err.count("\n") == 1


def test_the_electrical_lag_needs_a_joint_port(capsys) -> None:
    assert (
        main(["zwidth", "assets/phantom/model.xml", "--port", "tip", "--dt", "0.001", "--electrical", "1e-4"])
        == 2
    )
    err = capsys.readouterr().err
    assert "site port" in err and err.count("\n") == 1
