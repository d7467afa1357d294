"""The Python interface: python-control in and out, ``analysis.analyze``, ``teleop.load/check/simulate/
linearize``, the CLI printing what the API returns, errors of the project's own types, lazy imports."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import control
import numpy as np
import pytest

import analysis
import teleop
from analysis.netjson import load_network
from teleop.cli import main
from teleop.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
W = np.logspace(-2, 3, 37)


def _fresp(sys_: object, w: np.ndarray) -> np.ndarray:
    """python-control's own frequency response as ``(F, n, n)``."""
    r = control.frequency_response(sys_, w, squeeze=False)
    return np.moveaxis(np.asarray(r.complex), -1, 0)


def _close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-10) -> None:
    scale = np.max(np.abs(b), axis=(-1, -2), keepdims=True)
    assert np.all(np.abs(a - b) <= rtol * scale), np.max(np.abs(a - b) / scale)


# ------------------------------------------------------------------ python-control in and out
@pytest.mark.parametrize("name", ["dual-user-table2", "triple-user-ve", "two-handed-3dof"])
def test_to_control_matches_frequency_response(name: str) -> None:
    net = load_network(ROOT / "assets" / "networks" / f"{name}.json")
    g = net.to_control()
    assert isinstance(g, control.TransferFunction) and g.ninputs == g.noutputs == net.n
    _close(_fresp(g, W), net.freqresp(W))
    back = analysis.NPort.from_control(g, ports=net.ports)
    _close(back.freqresp(W), net.freqresp(W))


def test_statespace_in_and_out() -> None:
    rng = np.random.default_rng(3)
    a = -np.diag([1.0, 2.0, 5.0, 9.0]) + 0.1 * rng.standard_normal((4, 4))
    b, c, d = rng.standard_normal((4, 2)), rng.standard_normal((2, 4)), np.eye(2)
    sys_ = control.ss(a, b, c, d)
    net = analysis.NPort.from_control(sys_)
    _close(net.freqresp(W), _fresp(sys_, W))
    out = net.to_control()
    assert isinstance(out, control.StateSpace)
    _close(_fresp(out, W), _fresp(sys_, W))


def test_device_port_impedance_to_control() -> None:
    z = teleop.linearize(ROOT / "assets" / "phantom" / "phantom_1dof.xml", port="yaw")
    assert z.form == "impedance" and z.names == ("yaw",)
    g = z.to_control()
    _close(_fresp(g, W), z.freqresp(W))
    # the CLI's own linearization at the same port gives the same numbers
    buf = io.StringIO()
    argv = ["linearize", str(ROOT / "assets/phantom/phantom_1dof.xml"), "--port", "yaw", "--omega", "1", "10"]
    with contextlib.redirect_stdout(buf):
        main([*argv, "--json"])
    rep = json.loads(buf.getvalue())
    cli = np.asarray(rep["real"]) + 1j * np.asarray(rep["imag"])
    _close(z.freqresp(np.array([1.0, 10.0])), cli, 1e-12)


def test_scenario_teleoperator_to_control() -> None:
    z = teleop.linearize("two-handed-3dof-fixed")
    assert z.ports == (1, 2, 3)
    _close(_fresp(z.to_control(), W), z.freqresp(W))


def test_delays_are_an_error_unless_approximated() -> None:
    net = analysis.NPort.from_rational([[{"num": [1.0], "den": [1.0, 1.0], "delay": 0.1}]])
    with pytest.raises(analysis.NetworkError, match="pade"):
        net.to_control()
    g = net.to_control(pade=6)
    w = np.array([0.1, 1.0, 3.0])
    # a 6th-order Pade of exp(-0.1 s) is accurate far below 1/T = 10 rad/s
    assert np.max(np.abs(_fresp(g, w)[:, 0, 0] - net.freqresp(w)[:, 0, 0])) < 1e-9


def test_callable_has_no_control_form() -> None:
    net = analysis.NPort.from_callable(lambda s: s[:, None, None] + 1.0, 1)
    with pytest.raises(analysis.NetworkError, match="no finite description"):
        net.to_control()


def test_from_control_refuses_discrete_time() -> None:
    with pytest.raises(analysis.UserError, match="discrete"):
        analysis.NPort.from_control(control.tf([1], [1, 0.5], 0.001))


# ------------------------------------------------------------------ analysis.analyze
def test_analyze_snippet_by_hand() -> None:
    # Z = s/(s+2): Re Z(jw) = w^2/(w^2+4) >= 0, -> 0 as w -> 0: passive, marginal, no margin
    a = analysis.analyze(analysis.NPort.from_control(control.tf([[[1, 0]]], [[[1, 2]]])))
    assert a.absolute_stability.verdict == "marginal" and a.verdict == "marginal"
    assert a.passivity.verdict == "passive" and a.passive
    assert a.damping_margin == 0.0
    assert abs(a.mu_peak - 1.0) < 1e-9  # |S(0)| = |(0 - 1)/(0 + 1)| = 1
    assert set(a.criteria) == {"llewellyn", "raisbeck", "three_port", "nport_passivity", "block_two_port"}
    assert "marginal" in repr(a)


def test_analyze_margin_and_mu_against_a_dense_scalar_sweep() -> None:
    # Z = 0.5 + s/(s+2) (a scalar port: mu = |S|, eps(w) = Re Z): margin 0.5 at w -> 0
    net = analysis.NPort.from_rational([[{"num": [1.5, 1.0], "den": [1.0, 2.0]}]])
    a = analysis.analyze(net)
    w = np.logspace(-6, 6, 20001)
    z = (1.5j * w + 1.0) / (1j * w + 2.0)
    assert a.verdict == "stable"
    assert abs(a.damping_margin - np.min(z.real)) < 1e-6
    assert abs(a.mu_peak - np.max(np.abs((z - 1) / (z + 1)))) < 1e-6
    resp = a.response(np.array([0.5, 2.0, 8.0]))
    zz = (1.5j * resp.omega + 1.0) / (1j * resp.omega + 2.0)
    np.testing.assert_allclose(resp.damping, zz.real, rtol=1e-12)
    np.testing.assert_allclose(resp.mu, np.abs((zz - 1) / (zz + 1)), rtol=1e-9)


def test_analysis_plot_draws_both_curves(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    a = analysis.analyze(load_network(ROOT / "assets" / "networks" / "dual-user-peb-b.json"))
    fig = a.plot()
    ax_mu, ax_eps = fig.axes[:2]
    assert ax_mu.lines[0].get_ydata().size > 10
    assert np.nanmin(ax_eps.lines[0].get_ydata()) < 0  # unstable: the margin curve dips below zero
    fig.savefig(tmp_path / "a.png")


def test_analyze_json_is_what_the_cli_prints() -> None:
    path = ROOT / "assets" / "networks" / "triple-user-ve-b.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["analyze", str(path), "--json"]) == 0
    api = analysis.analyze(load_network(path)).to_json()
    assert json.loads(buf.getvalue()) == json.loads(json.dumps(api))


# ------------------------------------------------------------------ teleop.load/check/simulate
def test_load_overrides_follow_set_rules() -> None:
    sc = teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5], "controller.Kv.1": 3.0})
    ref = load_scenario("dual-user-peb", ["controller.Kp=[5,100,5]", "controller.Kv.1=3.0"])
    assert sc.controller == ref.controller
    assert sc.controller["Kp"] == [5, 100, 5] and sc.controller["Kv"][1] == 3.0
    assert "dual-user-peb" in repr(sc)


def test_check_is_what_the_cli_prints() -> None:
    rep = teleop.check(teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5]}))
    assert rep.decision == "refuse" and rep.verdict == "unstable" and not rep.passive
    assert rep.damping_margin < 0 and rep.witness is not None and rep.witness.verified
    assert rep.witness.pole.real > 0
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["check", "dual-user-peb", "--set", "controller.Kp=[5,100,5]", "--json"]) == 1
    assert json.loads(buf.getvalue()) == json.loads(json.dumps(rep.to_json()))


def test_simulate_by_port(tmp_path: Path) -> None:
    res = teleop.simulate("two-handed-3dof-fixed", duration=0.2, record=tmp_path / "run.rrd")
    assert (tmp_path / "run.rrd").stat().st_size > 1000
    assert res.status == "completed" and not res.diverged and not res.refused
    assert res.t.shape == (201,) and abs(res.t[-1] - 0.2) < 1e-12
    sizes = {"m1": 1, "m2": 2, "slave": 3}
    assert set(res.position) == set(sizes)
    for name, m in sizes.items():
        assert res.position[name].shape == (201, m) and res.force[name].shape == (200, m)
    # the energy through a port is the sum of F . dx over the steps (DESIGN's sampled definition)
    for name in sizes:
        work = np.sum(res.force[name] * np.diff(res.position[name], axis=0), axis=1)
        e = np.concatenate([[0.0], np.cumsum(work)])
        np.testing.assert_allclose(res.energy[name], e, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.energy["total"], sum(res.energy[n] for n in sizes), atol=1e-12)
    assert res.summary["status"] == "completed" and res.summary["gate"]["decision"] == "pass"
    # the same run through the CLI writes the same summary (timing aside)
    out = tmp_path / "s.json"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["run", "two-handed-3dof-fixed", "--duration", "0.2", "--summary", str(out)]) == 0
    cli = json.loads(out.read_text())
    for d in (cli, res.summary):
        for k in ("wall_time", "realtime_factor"):
            d.pop(k, None)
    assert cli == json.loads(json.dumps(res.summary))


def test_simulate_refused_and_allowed() -> None:
    with pytest.warns(UserWarning, match="refuses"):
        res = teleop.simulate("dual-user-peb-b", duration=0.05)
    assert res.refused and res.status == "refused" and res.t.shape == (1,)
    assert res.summary["gate"]["decision"] == "refuse"
    ran = teleop.simulate("dual-user-peb-b", duration=0.05, allow_unstable=True)
    assert ran.status == "completed" and ran.t.shape == (51,)


def test_errors_are_the_projects_own() -> None:
    assert teleop.TeleopError is analysis.TeleopError and issubclass(teleop.UserError, teleop.TeleopError)
    with pytest.raises(teleop.UserError, match="unknown scenario"):
        teleop.load("no-such-scenario")
    with pytest.raises(teleop.UserError, match="alpha"):
        teleop.check(teleop.load("dual-user-peb", **{"controller.alpha": 2.0}))
    with pytest.raises(teleop.UserError, match="duration"):
        teleop.simulate("dual-user-peb", duration=-1.0)
    with pytest.raises(teleop.UserError, match="port"):
        teleop.linearize(ROOT / "assets" / "phantom" / "phantom_1dof.xml")
    with pytest.raises(teleop.TeleopError):
        teleop.linearize(ROOT / "assets" / "phantom" / "phantom_1dof.xml", port="no_such_joint")
    with pytest.raises(teleop.TeleopError):
        analysis.NPort.from_control("not a system")


@pytest.mark.parametrize("mod", [teleop, analysis])
def test_all_is_exact(mod: object) -> None:
    names = mod.__all__  # type: ignore[attr-defined]
    assert sorted(names) == sorted(set(names))
    for n in names:
        assert getattr(mod, n) is not None
    with pytest.raises(AttributeError):
        mod.no_such_name  # type: ignore[attr-defined]  # noqa: B018


@pytest.mark.parametrize("mod", ["teleop", "analysis"])
def test_import_is_lazy(mod: str) -> None:
    heavy = ("mujoco", "scipy", "matplotlib", "dask", "distributed", "rerun", "control")
    code = f"import sys, {mod}; print(' '.join(m for m in {heavy!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == ""
