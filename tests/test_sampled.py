"""The sampled-data n-port as simulated (teleop.sim.sampled) and its discrete criteria (analysis.sampled).

Every expected number is derived independently: by hand (a damped mass under MuJoCo's implicit
damping Euler step, the explicit-damper boundary ``Kv = b + 2 M / T``), by the bilinear map of
continuous positive-real functions, or by a second route (the terminated plan against the
composition of the n-port with the terminations' discrete impedances; a simulation against the
predicted growth rate).
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.sampled import DiscreteNPort, bilinear, omega_of, sampled_analysis, theta_of
from teleop.pipeline import build
from teleop.scenario import load_scenario
from teleop.sim.linear import LinearStep
from teleop.sim.plan import compile_plan
from teleop.sim.sampled import (
    sampled_nport,
    sampled_verdict,
    simulate_witness,
)
from teleop.terminations import Termination, termination_from_spec

T = 1e-3
THETA = np.linspace(1e-4, np.pi - 1e-4, 4001)


def _tf_ss(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    """Controller-form realization of a proper ``num / den`` in ``s``."""
    from scipy.signal import tf2ss

    return tuple(np.atleast_2d(x).astype(float) for x in tf2ss(num, den))


def _discrete_from_continuous(num: list[float], den: list[float]) -> DiscreteNPort:
    """``T_d(z) = T_c((z - 1) / (z + 1))`` as a discrete state space (the inverse Cayley map:
    ``A_d = (I + A)(I - A)^-1``, ``B_d = sqrt 2 (I - A)^-1 B``, ``C_d = sqrt 2 C (I - A)^-1``,
    ``D_d = D + C (I - A)^-1 B``)."""
    a, b, c, d = _tf_ss(num, den)
    n = a.shape[0]
    inv = np.linalg.inv(np.eye(n) - a)
    return DiscreteNPort.from_statespace(
        (np.eye(n) + a) @ inv,
        np.sqrt(2) * inv @ b,
        np.sqrt(2) * c @ inv,
        d + c @ inv @ b,
        T,
        form="impedance",
        minimal=False,
    )


# ---------------------------------------------------------------------- the Cayley map itself
def test_bilinear_preserves_values() -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(4, 4)) * 0.3
    b, c, d = rng.normal(size=(4, 2)), rng.normal(size=(2, 4)), rng.normal(size=(2, 2))
    net = DiscreteNPort.from_statespace(a, b, c, d, T, minimal=False)
    th = np.array([0.1, 1.0, 2.5])
    cont = bilinear(a, b, c, d)(1j * omega_of(th))
    np.testing.assert_allclose(cont, net.on_circle(th), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(theta_of(omega_of(th)), th)


@pytest.mark.parametrize(
    ("num", "den"),
    [
        ([1.0], [1.0, 1.0]),
        ([2.0, 3.0], [1.0, 5.0]),
        ([1.0, 0.6, 9.0], [1.0, 2.0, 4.0]),
        ([3.0, 0.0], [1.0, 2.0]),
    ],
)
def test_bilinear_mapped_pr_functions_are_discrete_pr(num: list[float], den: list[float]) -> None:
    net = _discrete_from_continuous(num, den)
    he = net.on_circle(THETA)[:, 0, 0].real
    # by hand: Re T_c(jw) >= 0 (positive real), and T_d(e^{j theta}) = T_c(j tan(theta / 2))
    w = np.tan(THETA / 2)
    ref = (np.polyval(num, 1j * w) / np.polyval(den, 1j * w)).real
    np.testing.assert_allclose(he, ref, rtol=1e-9, atol=1e-12)
    assert he.min() >= -1e-12
    assert sampled_analysis(net).passive


def test_not_pr_continuous_maps_to_not_discrete_pr() -> None:
    # (s - 1)/(s + 2): Re at w = 0 is -1/2 < 0, so at theta = 0 the discrete function is -1/2 too
    net = _discrete_from_continuous([1.0, -1.0], [1.0, 2.0])
    r = sampled_analysis(net)
    assert not r.passive
    assert net.on_circle(np.array([1e-9]))[0, 0, 0].real == pytest.approx(-0.5, rel=1e-6)


# ---------------------------------------------------------------------- hand-derived boundary
def _explicit_damper(M: float, b: float, kv: float) -> DiscreteNPort:
    """A mass ``M`` with implicit damping ``b`` and a damper ``kv`` on the previous velocity:
    ``Z_d = M (1 - 1/z) / T + b + kv / z`` (by hand; states: ``v[k - 1]``)."""
    # impedance in the pairing (v[k], F[k]): F = (M/T + b) v - (M/T - kv) v[k-1]
    return DiscreteNPort.from_statespace(
        [[0.0]], [[1.0]], [[-(M / T - kv)]], [[M / T + b]], T, form="impedance", minimal=False
    )


def test_explicit_damper_boundary_flips() -> None:
    M, b = 0.01, 0.3
    kv_star = b + 2 * M / T  # He Z_d(-1) = 2 M / T + b - kv: zero at the boundary (by hand)
    below = sampled_analysis(_explicit_damper(M, b, kv_star * (1 - 1e-6)))
    above = sampled_analysis(_explicit_damper(M, b, kv_star * (1 + 1e-6)))
    assert below.verdict == "stable" and below.passive
    assert above.verdict == "unstable" and not above.passive
    assert below.damping_margin == pytest.approx(kv_star * 1e-6, rel=1e-3)
    assert below.theta_margin == pytest.approx(np.pi, abs=1e-3)
    # the witness's pole: a force source gives z = (M/T - kv) / (M/T + b), beyond -1 (by hand)
    assert abs(above.witness_z) > 1


# ---------------------------------------------------------------------- terminations as simulated
TERMINATIONS = [
    {"type": "force_source"},
    {"type": "msd", "m": 0.3, "b": 2.0, "k": 40.0},
    {"type": "msd", "m": 2.0},
    {"type": "rlk", "R": 0.5, "L": 0.01, "K": 1e4},
    {"type": "spring_wall", "k": 5e5, "b": 0.1},
    {"type": "tf", "num": [1.0], "den": [1.0, 1.0]},
    {"type": "tf", "num": [1.0, 0.0], "den": [1.0, 1.0]},
    {"type": "tf", "num": [5.0, 4.0], "den": [1.0, 1.0, 0.0]},
    {"type": "tf", "num": [1e3, 0.0], "den": [1.0, 50.0, 1e6]},
    {"type": "msd", "m": [[0.5, 0.1], [0.1, 0.3]], "b": [[2.0, -1.0], [-1.0, 2.0]], "k": [100.0, 20.0]},
]


@pytest.mark.parametrize("spec", TERMINATIONS)
@pytest.mark.parametrize("dt", [1e-3, 1e-2])
def test_every_termination_is_discrete_passive(spec: dict, dt: float) -> None:
    dof = 2 if isinstance(spec.get("m"), list) else 1
    term = termination_from_spec(spec, dof, "t")
    a, b, c, d = term.sampled_impedance(dt)
    net = DiscreteNPort.from_statespace(a, b, c, d, dt, form="impedance", ports=(dof,), minimal=False)
    vals = net.on_circle(THETA)
    he = np.linalg.eigvalsh((vals + np.conj(np.swapaxes(vals, -1, -2))) / 2)[:, 0]
    scale = max(1.0, float(np.abs(vals).max()))
    assert he.min() >= -1e-10 * scale
    # analytic ends: theta = pi is a real matrix; near theta = 0 the spring's residue is Hermitian
    # (k0 dt (z + 1)/(2 (z - 1)) is imaginary on the circle), so He stays the damping part
    end = net(np.array([-1.0 + 0j]))[0]
    assert np.linalg.eigvalsh((end + end.T.conj()) / 2).min() >= -1e-10 * scale
    if not term.is_zero:
        assert sampled_analysis(net).passive


def test_site_damper_explicit_is_not_discrete_passive() -> None:
    # a site port integrates nothing implicitly: a damper b acts as b / z, Re = b cos(theta) < 0 past pi/2
    term = Termination.from_rlk("msd", np.eye(1) * 2.0, np.zeros((1, 1)), np.zeros((1, 1)))
    a, b, c, d = term.sampled_impedance(T, implicit=False)
    net = DiscreteNPort.from_statespace(a, b, c, d, T, form="impedance", minimal=False)
    assert net.on_circle(np.array([np.pi]))[0, 0, 0].real == pytest.approx(-2.0)


# ---------------------------------------------------------------------- the plan's n-port
ZERO_GAINS = ["controller.Kp=[0,0,0]", "controller.Kv=[0,0,0]"]


def test_damped_mass_under_implicit_euler_by_hand() -> None:
    """masses001 (0.7, 0.9, 0.5 kg, no law): the terminated plan's port admittance against
    ``Z = (M + m)(z - 1)/(T z) + b + k T (z + 1) / (2 (z - 1))`` (MuJoCo integrates the damping and
    the armature with the new velocity; the spring acts on the start position plus half a step)."""
    sets = ZERO_GAINS + [
        'ports.h1.termination={type="msd", b=2.0}',
        'ports.h2.termination={type="msd", m=0.2, b=1.0, k=30.0}',
        'ports.e.termination={type="force_source"}',
    ]
    system = build(load_scenario("dual-user-peb"), sets)
    a, b, c, d = LinearStep(compile_plan(system)).port_admittance()
    y = DiscreteNPort.from_statespace(a, b, c, d, T, minimal=False).on_circle(THETA[::40])
    z = np.exp(1j * THETA[::40])
    for i, (M, m, bb, k) in enumerate([(0.7, 0, 2.0, 0), (0.9, 0.2, 1.0, 30.0), (0.5, 0, 0, 0)]):
        zh = (M + m) * (z - 1) / (T * z) + bb + k * T / 2 * (z + 1) / (z - 1)
        np.testing.assert_allclose(y[:, i, i] * zh, 1.0, rtol=1e-9)


@pytest.fixture(scope="module")
def peb() -> object:
    return build(load_scenario("dual-user-peb"), [])


def test_terminated_plan_is_the_composition(peb: object) -> None:
    """The scenario's own loop (terminations in the plan) = Y_d closed by each T_d (sampled_impedance)."""
    yd = sampled_nport(peb, minimal=False).on_circle(THETA[::100])
    a, b, c, d = LinearStep(compile_plan(peb)).port_admittance()
    ycl = DiscreteNPort.from_statespace(a, b, c, d, T, minimal=False).on_circle(THETA[::100])
    td = np.zeros_like(yd)
    for i, p in enumerate(peb.scenario.ports.values()):
        net = DiscreteNPort.from_statespace(
            *p.termination.sampled_impedance(T), T, form="impedance", minimal=False
        )
        td[:, i, i] = net.on_circle(THETA[::100])[:, 0, 0]
    comp = np.linalg.solve(np.eye(3) + yd @ td, yd)
    np.testing.assert_allclose(comp, ycl, rtol=1e-9, atol=1e-12 * np.abs(ycl).max())


def test_energy_pairing_matches_the_simulation(peb: object) -> None:
    """sum F . dx from the run's energy observer = T sum F* . v of the linear model, force sources."""
    from teleop.sim import Simulation
    from teleop.sim.sampled import force_source_system

    fs = force_source_system(peb)
    res = Simulation(fs).run()
    net = sampled_nport(peb, minimal=False)
    f = fs.scenario.input_series()
    x = np.zeros(net.a.shape[0])
    e = 0.0
    for k in range(f.shape[0]):
        v = net.c @ x + net.d @ f[k]
        e += T * f[k] @ v
        x = net.a @ x + net.b @ f[k]
    assert res.total_energy[-1] == pytest.approx(e, rel=1e-7)


# ---------------------------------------------------------------------- the reproducers
@pytest.mark.parametrize(
    ("name", "sets"),
    [
        ("dual-user-experiment", []),
        (
            "dual-user-peb",
            [
                "controller.Kv=[1000,1000,1000]",
                "controller.Bd=[1,1,1]",
                'ports.h1.termination={type="msd", m=1.0}',
                'ports.h2.termination={type="msd", m=1.0}',
                'ports.e.termination={type="msd", m=1.0}',
            ],
        ),
    ],
)
def test_reproducers_unstable_with_a_witness_that_grows_as_predicted(name: str, sets: list[str]) -> None:
    system = build(load_scenario(name), sets)
    v = sampled_verdict(system)
    assert v.verdict == "unstable"
    w = v.witness
    assert w is not None and w.verified
    assert w.rho_plan == pytest.approx(w.rho, rel=1e-9)
    sim = simulate_witness(system, w)
    assert abs(sim["relative_error"]) <= 0.02


def test_block_matrix_is_scipy_block_diag() -> None:
    # the closed loop of the witness search assembles its terminations with teleop.sim.plan.block_matrix:
    # the same matrix as scipy.linalg.block_diag, bit for bit, on square, rectangular and empty blocks
    import scipy.linalg

    from teleop.sim.plan import block_matrix

    rng = np.random.default_rng(4)
    for _ in range(20):
        shapes = [tuple(int(v) for v in rng.integers(0, 4, size=2)) for _ in range(int(rng.integers(1, 5)))]
        mats = [rng.normal(size=s) for s in shapes]
        assert np.array_equal(block_matrix(mats), scipy.linalg.block_diag(*mats))
