"""Stability regression: for the bundled scenarios the gate's verdict and the simulated outcome agree,
and the simulated port impedance is the analysis's."""

from __future__ import annotations

import numpy as np
import pytest

from teleop.scenario import load_scenario
from teleop.sim import Simulation
from teleop.system import System, build_system

OMEGAS = (0.3, 1.0, 3.0, 10.0)  # rad/s
PASSIVE = {  # scenario: (driven port, input key prefix, duration s)
    "dual-user-peb": ("ports.h1.input", 10.0),
    "triple-user-ve": ("ports.h1.input", 10.0),
    "triple-user-ve-b": ("ports.h1.input", 10.0),
    "dual-user-experiment": ("ports.m1.yaw.input", 6.0),
    "two-handed-3dof-fixed": ("ports.m1.input", 10.0),
}


def system(name: str, *overrides: str) -> System:
    return build_system(load_scenario(name, list(overrides)))


@pytest.mark.parametrize("omega", OMEGAS)
@pytest.mark.parametrize("name", list(PASSIVE))
def test_passive_scenarios_never_show_negative_energy(name: str, omega: float) -> None:
    key, duration = PASSIVE[name]
    value = f"[{omega}]" if name.startswith("two-handed") else f"{omega}"
    r = Simulation(system(name, f"{key}.omega={value}", f"duration={duration}")).run()
    assert r.status == "completed"
    e = r.total_energy
    assert e.max() > 1e-6  # energy did flow in
    assert e.min() >= -1e-6 * e.max()


def test_two_handed_fixed_stays_bounded(bundled_gate) -> None:
    sys_ = system("two-handed-3dof-fixed")
    assert bundled_gate("two-handed-3dof-fixed").decision != "refuse"
    r = Simulation(sys_).run()
    assert r.status == "completed"
    assert np.abs(r.position).max() < 0.1  # m or rad, under unit forces for 20 s
    assert r.total_energy.min() >= -1e-6 * r.total_energy.max()


def test_dual_user_peb_b_is_refused_and_shows_negative_energy(bundled_gate) -> None:
    """Table 1 (B) of paper 001 under the paper's setup (every port on 1/(1+s), sine at master 1)."""
    sys_ = system("dual-user-peb-b")
    gate = bundled_gate("dual-user-peb-b")
    assert gate.decision == "refuse" and gate.verdict == "unstable"
    r = Simulation(sys_).run()
    assert r.status == "completed"
    assert r.total_energy.min() < -1.0  # J, against a peak inflow of about 0.2 J
    assert r.total_energy.min() < -5 * r.total_energy.max()


@pytest.mark.parametrize("name", ["two-handed-3dof", "two-handed-3dof-b"])
def test_unstable_two_handed_designs_diverge(bundled_gate, name: str) -> None:
    """The k_pmyz = 30 design the paper calls stable (ERRATA 002) and the k_pmyz = 300 one, under
    their scenarios' passive terminations (force sources and diag 1/(s+1))."""
    sys_ = system(name)
    gate = bundled_gate(name)
    assert gate.decision == "refuse" and gate.verdict == "unstable"
    r = Simulation(sys_).run()
    assert r.diverged and r.stop_time < sys_.scenario.duration
    assert np.abs(r.position[-1]).max() > 10.0


def fit(t: np.ndarray, y: np.ndarray, w: float) -> complex:
    """Complex amplitude ``A`` of ``y ~ Re(A e^{jwt})`` by least squares."""
    basis = np.stack([np.cos(w * t), -np.sin(w * t)], axis=1)
    coef, *_ = np.linalg.lstsq(basis, y, rcond=None)
    return complex(coef[0], coef[1])


def input_impedance(sys_: System, port: int, w: float) -> complex:
    """``Z_in(jw)`` at a 1-DOF port with every other port closed by its termination."""
    z = sys_.teleoperator.freqresp(np.array([w]))[0]
    off = np.concatenate([[0], np.cumsum(sys_.port_sizes)])
    t = np.zeros_like(z)
    for i, name in enumerate(sys_.port_names):
        if i != port:
            sl = slice(off[i], off[i + 1])
            t[sl, sl] = sys_.scenario.ports[name].termination.freqresp(np.array([w]))[0]
    k = int(off[port])
    o = np.setdiff1d(np.arange(off[-1]), [k])
    zt = z + t
    return complex(z[k, k] - z[k, o] @ np.linalg.solve(zt[np.ix_(o, o)], z[o, k]))


@pytest.mark.parametrize("w", [0.5, 2.0, 8.0])
@pytest.mark.parametrize(
    "name,port,extra",
    [("dual-user-peb", "h1", ()), ("two-handed-3dof-fixed", "m1", ('ports.m2.input={type="none"}',))],
)
def test_simulated_port_impedance_matches_the_analysis(name: str, port: str, extra: tuple, w: float) -> None:
    """A small sine force source on one port, the others on their terminations: F/V over the last
    periods equals Z_in(jw) from the teleoperator n-port within 1 % (hold and sampling: O(w dt))."""
    sys_ = system(
        name,
        f'ports.{port}.termination={{type="force_source"}}',
        f'ports.{port}.input={{type="sine", amplitude=0.05, omega={w}}}',
        "duration=30",
        *extra,
    )
    r = Simulation(sys_).run()
    k = sys_.port_names.index(port)
    col = r.port_slice(k).start
    periods = int(15 * w / (2 * np.pi)) or 1
    n0 = r.steps - int(round(periods * 2 * np.pi / w / r.dt))
    t = r.time[n0:-1]
    measured = fit(t, r.force[n0:, col], w) / fit(t, r.velocity[n0:-1, col], w)
    expected = input_impedance(sys_, k, w)
    assert abs(measured / expected - 1) < 0.01
