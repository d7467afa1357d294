"""Terminations: analytic T(jw), passivity decisions, and the exact step-averaged discrete realization."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from teleop.errors import UserError
from teleop.terminations import Termination, termination_from_spec

W = np.logspace(-2, 3, 37)
KEY = "ports.h1.termination"


def build(spec: dict, dof: int = 1) -> Termination:
    return termination_from_spec(spec, dof, KEY)


# ---------------------------------------------------------------------- analytic T(jw)
@pytest.mark.parametrize(
    "spec, dof, expected",
    [
        ({"type": "force_source"}, 2, lambda s: np.zeros((s.size, 2, 2))),
        ({"type": "tf", "num": [1.0], "den": [1.0, 1.0]}, 1, lambda s: (1 / (s + 1))[:, None, None]),
        (
            {"type": "tf", "num": [2.0, 3.0], "den": [1.0, 3.0, 4.0]},
            2,
            lambda s: ((2 * s + 3) / (s**2 + 3 * s + 4))[:, None, None] * np.eye(2),
        ),
        (
            {"type": "msd", "m": 0.5, "b": 5.0, "k": 200.0},
            1,
            lambda s: (0.5 * s + 5 + 200 / s)[:, None, None],
        ),
        (
            {"type": "msd", "m": [0.5, 0.7], "b": [5.0, 6.0], "k": [200.0, 0.0]},
            2,
            lambda s: np.stack([np.diag([0.5 * x + 5 + 200 / x, 0.7 * x + 6]) for x in s]),
        ),
        (
            {
                "type": "rlk",
                "R": [[2.0, 1.0], [1.0, 3.0]],
                "L": [[1.0, 0.2], [0.2, 0.5]],
                "K": [[4.0, 1.0], [1.0, 2.0]],
            },
            2,
            lambda s: np.stack(
                [
                    np.array([[2, 1], [1, 3]])
                    + np.array([[1, 0.2], [0.2, 0.5]]) * x
                    + np.array([[4, 1], [1, 2]]) / x
                    for x in s
                ]
            ),
        ),
        ({"type": "spring_wall", "k": 1000.0, "b": 10.0}, 1, lambda s: (10 + 1000 / s)[:, None, None]),
        (
            {
                "type": "tf",
                "entries": [
                    [{"num": [1.0], "den": [1.0, 1.0]}, {"num": [0.5], "den": [1.0, 2.0]}],
                    [{"num": [0.5], "den": [1.0, 2.0]}, {"num": [1.0, 3.0], "den": [1.0, 1.0]}],
                ],
            },
            2,
            lambda s: np.stack(
                [[[1 / (x + 1), 0.5 / (x + 2)], [0.5 / (x + 2), (x + 3) / (x + 1)]] for x in s]
            ),
        ),
    ],
)
def test_nport_equals_the_analytic_impedance(spec: dict, dof: int, expected) -> None:
    term = build(spec, dof)
    net = term.nport("h1")
    assert net.form == "impedance" and net.ports == (dof,) and net.names == ("h1",)
    np.testing.assert_allclose(net.freqresp(W), expected(1j * W), rtol=1e-12, atol=1e-14)
    assert term.dof == dof


def test_improper_part_is_the_mass_like_term() -> None:
    np.testing.assert_array_equal(
        build({"type": "msd", "m": [0.5, 0.7], "b": 1.0}, 2).improper_part(), np.diag([0.5, 0.7])
    )
    l_mat = [[1.0, 0.2], [0.2, 0.5]]
    np.testing.assert_allclose(build({"type": "rlk", "L": l_mat, "R": 1.0}, 2).improper_part(), l_mat)
    # (s^2 + 2 s + 3)/(s + 1) = s + 1 + 2/(s + 1) by long division: L = 1
    np.testing.assert_allclose(
        build({"type": "tf", "num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]}).improper_part(), [[1.0]]
    )
    np.testing.assert_array_equal(build({"type": "spring_wall", "k": 5.0}).improper_part(), [[0.0]])


# ---------------------------------------------------------------------- passivity
@pytest.mark.parametrize(
    "spec, dof, why",
    [
        ({"type": "tf", "num": [1.0], "den": [1.0, -1.0]}, 1, "right half-plane"),
        ({"type": "tf", "num": [1.0], "den": [1.0, -1.0, 2.0]}, 1, "right half-plane"),
        ({"type": "tf", "num": [1.0, -1.0], "den": [1.0, 1.0]}, 1, "He T(jw)"),  # (s - 1)/(s + 1): T(0) = -1
        ({"type": "tf", "num": [1.0, 0.0, 0.0], "den": [1.0]}, 1, "order 2 at s=inf"),  # s^2
        ({"type": "tf", "num": [1.0], "den": [1.0, 0.0, 0.0]}, 1, "order 2 at s=0"),  # 1/s^2
        ({"type": "tf", "num": [1.0], "den": [1.0, 0.0, 1.0]}, 1, "residue"),  # residue -j/2 at s = j
        ({"type": "tf", "num": [-1.0, 0.0], "den": [1.0, 0.0, 1.0]}, 1, "residue"),  # -s/(s^2 + 1)
        ({"type": "tf", "num": [1.0], "den": [1.0, 0.0, 2.0, 0.0, 1.0]}, 1, "order 2 at s=j1"),  # 1/(s^2+1)^2
        ({"type": "msd", "k": -1.0}, 1, "residue"),
        ({"type": "msd", "m": -0.1}, 1, "residue matrix at s=inf is not positive"),
        ({"type": "msd", "b": -0.1}, 1, "He T(jw)"),
        ({"type": "rlk", "L": [[1.0, 0.5], [0.0, 1.0]]}, 2, "at s=inf is not Hermitian"),
        ({"type": "rlk", "R": [[1.0, 2.0], [2.0, 1.0]]}, 2, "He T(jw)"),  # eigenvalues 3, -1
        ({"type": "rlk", "K": [[1.0, 2.0], [2.0, 1.0]]}, 2, "residue"),
        ({"type": "spring_wall", "k": 100.0, "b": -1.0}, 1, "He T(jw)"),
    ],
)
def test_non_passive_terminations_are_one_line_errors_naming_the_port(spec: dict, dof: int, why: str) -> None:
    with pytest.raises(UserError) as e:
        build(spec, dof)
    msg = str(e.value)
    assert msg.startswith(f"{KEY}: termination is not passive") and why in msg and "\n" not in msg
    with pytest.raises(UserError) as again:  # the remembered verdict of the same table (a sweep's cells)
        build(spec, dof)
    assert str(again.value) == msg
    if spec["type"] == "msd":  # the same table with the sign flipped is passive: not confused with it
        near = {k: abs(v) if isinstance(v, float) else v for k, v in spec.items()}
        assert build(near, dof).passivity_violation() is None


@pytest.mark.parametrize(
    "spec, dof",
    [
        ({"type": "tf", "num": [1.0, 0.0], "den": [1.0, 0.0, 1.0]}, 1),  # s/(s^2+1): lossless, residue 1/2
        ({"type": "tf", "num": [1.0, 0.0, 1.0], "den": [1.0, 0.0, 4.0, 0.0]}, 1),  # Foster: residues 1/4, 3/8
        ({"type": "tf", "num": [1.0, 2.0], "den": [1.0, 1.0]}, 1),
        ({"type": "tf", "num": [1.0, 0.0], "den": [1.0, 1.0]}, 1),  # s/(s + 1): He = w^2/(1 + w^2) >= 0
        ({"type": "rlk", "R": [[1.0, 5.0], [-5.0, 1.0]]}, 2),  # gyrator plus resistors: He R = I
        ({"type": "msd", "m": 0.5, "b": 5.0, "k": 200.0}, 3),
        ({"type": "spring_wall", "k": 1e5}, 1),  # lossless spring
        ({"type": "rlk"}, 1),  # all zero: a force source
    ],
)
def test_passive_terminations_are_accepted(spec: dict, dof: int) -> None:
    assert build(spec, dof).passivity_violation() is None


@pytest.mark.parametrize("delta, passive", [(1e-6, False), (-1e-6, True)])
def test_passivity_boundary_of_a_resistive_matrix_flips_with_its_eigenvalue(
    delta: float, passive: bool
) -> None:
    # [[1, 1 + d], [1 + d, 1]] has eigenvalues 2 + d and -d
    r = [[1.0, 1.0 + delta], [1.0 + delta, 1.0]]
    term = Termination.from_rlk("rlk", np.array(r), np.zeros((2, 2)), np.zeros((2, 2)))
    assert (term.passivity_violation() is None) == passive


@pytest.mark.parametrize("a, passive", [(1e-6, True), (-1e-6, False)])
def test_passivity_boundary_of_a_lead_network(a: float, passive: bool) -> None:
    # (s + a)/(s + 1) has He T(jw) = (a + w^2)/(1 + w^2): passive iff a >= 0
    term = Termination.from_entries("tf", [[([1.0, a], [1.0, 1.0])]])
    assert (term.passivity_violation() is None) == passive


# ---------------------------------------------------------------------- discrete realization
def _drive(term: Termination, v: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Step the discrete termination over velocities ``v`` (N, m) with consistent positions; forces (N, m)."""
    disc = term.discrete(dt)
    x = np.vstack([np.zeros((1, v.shape[1])), np.cumsum(v, axis=0)[:-1] * dt])
    f = np.zeros_like(v)
    out = np.zeros(v.shape[1])
    for k in range(v.shape[0]):
        assert disc.step(x[k], v[k], out) is None
        f[k] = out
    return f, x


def _steady_ratio(term: Termination, w: float, dt: float, settle: float) -> complex:
    """Reaction -f over velocity v = cos(w t_k) in steady state, fitted as a complex gain."""
    n_settle = int(settle / dt)
    n_fit = int(round(4 * 2 * np.pi / w / dt))
    t = np.arange(n_settle + n_fit) * dt
    f, _ = _drive(term, np.cos(w * t)[:, None], dt)
    tt = t[-n_fit:]
    a = np.stack([np.ones_like(tt), np.cos(w * tt), np.sin(w * tt)], axis=1)
    c = np.linalg.lstsq(a, -f[-n_fit:, 0], rcond=None)[0]
    return complex(c[1], -c[2])


@pytest.mark.parametrize("w", [1.0, 10.0, 100.0, 1000.0])
def test_discrete_first_order_lag_matches_its_hand_derived_response_and_T(w: float) -> None:
    # T = 1/(s + 1), realized f' = -f + v. Held v_k over a step: f(t) = v + (f_k - v) e^{-t}, so
    # f_{k+1} = p f_k + (1 - p) v_k, p = e^{-dt}, and the step average is g f_k + (1 - g) v_k with
    # g = (1 - p)/dt. Hence T_d(z) = (1 - g) + g (1 - p)/(z - p).
    dt = 1e-3
    term = build({"type": "tf", "num": [1.0], "den": [1.0, 1.0]})
    p = np.exp(-dt)
    g = (1 - p) / dt
    z = np.exp(1j * w * dt)
    hand = (1 - g) + g * (1 - p) / (z - p)
    got = _steady_ratio(term, w, dt, settle=25.0)
    assert abs(got / hand - 1) < 1e-8
    np.testing.assert_allclose(term.discrete(dt).freqresp([w])[0, 0, 0], hand, rtol=1e-10)
    # against T(jw): the hold and the averaging scale it by about 1 - (w dt)^2/12, with no phase lag
    t = 1 / (1j * w + 1)
    assert abs(got / t - 1) < (w * dt) ** 2 / 12 * 1.05 + 1e-9


@pytest.mark.parametrize("w", [1.0, 10.0, 100.0, 1000.0])
def test_discrete_spring_damper_is_the_bilinear_map(w: float) -> None:
    # R + K/s with the spring on the sampled position x_k and the half-step feedthrough K dt/2:
    # X = dt V/(z - 1), so T_d = R + K dt/2 (z + 1)/(z - 1) = R + K/(j (2/dt) tan(w dt/2)).
    dt, r, k = 1e-3, 2.0, 50.0
    term = build({"type": "rlk", "R": r, "K": k})
    hand = r + k / (1j * (2 / dt) * np.tan(w * dt / 2))
    got = _steady_ratio(term, w, dt, settle=0.0)
    assert abs(got / hand - 1) < 1e-9
    t = r + k / (1j * w)
    warp = abs(np.tan(w * dt / 2) / (w * dt / 2) - 1)
    assert abs(got / t - 1) <= warp * 1.01 + 1e-12


def test_discrete_output_is_the_step_average_of_the_continuous_response() -> None:
    # second method: the continuous 2x2 termination under the same staircase velocity, integrated by
    # scipy on a fine grid (input constant on every sub-interval), averaged over each step
    dt, sub, n = 1e-2, 200, 60
    entries = [[([1.0], [1.0, 1.0]), ([0.5], [1.0, 2.0])], [([0.5], [1.0, 2.0]), ([1.0, 3.0], [1.0, 1.0])]]
    term = Termination.from_entries("tf", entries)
    rng = np.random.default_rng(3)
    v = rng.normal(size=(n, 2))
    f, _ = _drive(term, v, dt)
    tf = np.arange(n * sub + 1) * (dt / sub)
    vf = np.repeat(v, sub, axis=0)
    vf = np.vstack([vf, vf[-1:]])
    # the continuous parts, strictly proper by hand ((s + 3)/(s + 1) = 1 + 2/(s + 1)): continuous in time
    strict = [[([1.0], [1.0, 1.0]), ([0.5], [1.0, 2.0])], [([0.5], [1.0, 2.0]), ([2.0], [1.0, 1.0])]]
    react = np.zeros((tf.size, 2))
    for i in range(2):
        for j in range(2):
            _, y, _ = scipy.signal.lsim(scipy.signal.lti(*strict[i][j]), vf[:, j], tf, interp=False)
            react[:, i] += y
    # trapezoid average over every step, plus the feedthrough 1 of entry (1, 1) on the held velocity
    avg = np.array(
        [np.trapezoid(react[k * sub : (k + 1) * sub + 1], dx=dt / sub, axis=0) / dt for k in range(n)]
    )
    avg[:, 1] += v[:, 1]
    np.testing.assert_allclose(-f, avg, rtol=1e-6, atol=1e-8)


def test_discrete_excludes_the_mass_term_and_keeps_the_rest() -> None:
    # (s^2 + 2 s + 3)/(s + 1) = s + 1 + 2/(s + 1): the discrete part is 1 + 2/(s + 1)
    dt = 1e-3
    full = build({"type": "tf", "num": [1.0, 2.0, 3.0], "den": [1.0, 1.0]})
    rest = build({"type": "tf", "num": [1.0, 3.0], "den": [1.0, 1.0]})
    w = np.array([0.3, 3.0, 30.0])
    np.testing.assert_allclose(full.discrete(dt).freqresp(w), rest.discrete(dt).freqresp(w), rtol=1e-10)


def _absorbed(term: Termination, v: np.ndarray, dt: float) -> float:
    f, _ = _drive(term, v, dt)
    return float(-np.sum(f * v) * dt)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 20.0), st.floats(0.0, 500.0), st.sampled_from([1e-3, 1e-2]))
def test_spring_damper_absorbs_exactly_its_continuous_energy(
    seed: int, r: float, k: float, dt: float
) -> None:
    # R + K/s under piecewise-constant v: absorbed = R sum v^2 dt + K x_N^2 / 2 (x_N = sum v dt), by hand
    v = np.random.default_rng(seed).normal(size=(400, 1))
    e = _absorbed(build({"type": "rlk", "R": r, "K": k}), v, dt)
    x_n = float(np.sum(v) * dt)
    expected = r * float(np.sum(v**2)) * dt + k * x_n**2 / 2
    assert e >= -1e-12
    assert e == pytest.approx(expected, rel=1e-9, abs=1e-12)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from(["lag", "msd", "matrix", "foster"]))
def test_passive_discrete_terminations_never_return_energy(seed: int, which: str) -> None:
    specs = {
        "lag": ({"type": "tf", "num": [1.0], "den": [1.0, 1.0]}, 1),
        "msd": ({"type": "msd", "m": [0.5, 0.5], "b": [5.0, 0.5], "k": [200.0, 1000.0]}, 2),
        "matrix": ({"type": "rlk", "R": [[2.0, 1.0], [-1.0, 0.1]], "K": [[40.0, 10.0], [10.0, 5.0]]}, 2),
        "foster": ({"type": "tf", "num": [1.0, 0.0, 1.0], "den": [1.0, 0.0, 4.0, 0.0]}, 1),
    }
    spec, dof = specs[which]
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(1500, dof)) * rng.uniform(0.1, 10.0)
    # every prefix: the energy absorbed so far is never negative
    f, _ = _drive(build(spec, dof), v, 1e-3)
    running = -np.cumsum(np.sum(f * v, axis=1)) * 1e-3
    assert running.min() >= -1e-12


def test_lag_energy_is_dissipation_plus_storage() -> None:
    # 1/(s + 1) is a unit spring in series with a unit damper: the damper carries the force f, so
    # absorbed = int f^2 dt + f(T)^2 / 2 (continuous, exact under the held velocity); second method:
    # the continuous force from scipy on a fine grid
    dt, sub, n = 1e-2, 400, 100
    v = np.random.default_rng(7).normal(size=(n, 1))
    e = _absorbed(build({"type": "tf", "num": [1.0], "den": [1.0, 1.0]}), v, dt)
    tf = np.arange(n * sub + 1) * (dt / sub)
    vf = np.append(np.repeat(v[:, 0], sub), v[-1, 0])
    _, y, _ = scipy.signal.lsim(scipy.signal.lti([1.0], [1.0, 1.0]), vf, tf, interp=False)
    expected = np.trapezoid(y**2, tf) + y[-1] ** 2 / 2
    assert e == pytest.approx(expected, rel=1e-5)


def test_force_source_discrete_is_zero_and_reset_restarts() -> None:
    d = build({"type": "force_source"}, 2).discrete(1e-3)
    out = np.ones(2)
    d.step(np.ones(2), np.ones(2), out)
    np.testing.assert_array_equal(out, 0.0)
    spring = build({"type": "spring_wall", "k": 100.0}).discrete(1e-3)
    spring.step(np.array([0.3]), np.array([0.0]), out[:1])
    assert out[0] == 0.0  # the rest position is the first position seen
    spring.step(np.array([0.4]), np.array([0.0]), out[:1])
    assert out[0] == pytest.approx(-10.0)
    spring.reset(np.array([0.0]))
    spring.step(np.array([0.4]), np.array([0.0]), out[:1])
    assert out[0] == pytest.approx(-40.0)


# ---------------------------------------------------------------------- malformed tables
@pytest.mark.parametrize(
    "spec, dof, key",
    [
        ({"num": [1.0], "den": [1.0]}, 1, f"{KEY}.type: missing"),
        ({"type": "wire"}, 1, f"{KEY}.type: unknown termination type"),
        ({"type": "tf", "num": [1.0], "den": [1.0], "colour": 1}, 1, f"{KEY}.colour: unknown key"),
        ({"type": "tf", "num": [1.0], "den": []}, 1, f"{KEY}.den: must be a non-empty list of numbers"),
        ({"type": "tf", "num": [1.0], "den": ["a"]}, 1, f"{KEY}.den: must be a non-empty list of numbers"),
        ({"type": "tf", "num": [1.0], "den": [0.0, 0.0]}, 1, f"{KEY}.den: must not be all zero"),
        ({"type": "tf", "num": [float("nan")], "den": [1.0]}, 1, f"{KEY}.num: must contain finite"),
        ({"type": "tf", "den": [1.0]}, 1, f"{KEY}.num: missing"),
        (
            {"type": "tf", "num": [1.0], "den": [1.0], "entries": [[{"num": [1.0], "den": [1.0]}]]},
            1,
            f"{KEY}.num",
        ),
        ({"type": "tf", "entries": [[{"num": [1.0], "den": [1.0]}]]}, 2, f"{KEY}.entries: must be a 2 x 2"),
        ({"type": "tf", "entries": [[{"num": [1.0]}]]}, 1, f"{KEY}.entries.0.0.den: missing"),
        ({"type": "rlk", "R": [1.0, 2.0, 3.0]}, 2, f"{KEY}.R: must be a number, a list of 2 numbers"),
        ({"type": "rlk", "R": [[1.0, 2.0]]}, 2, f"{KEY}.R: must be a 2 x 2 matrix"),
        ({"type": "msd", "m": True}, 1, f"{KEY}.m: must be"),
        ({"type": "msd", "k": float("inf")}, 1, f"{KEY}.k: must be"),
        ({"type": "spring_wall", "b": 1.0}, 1, f"{KEY}.k: missing"),
        ("tf", 1, f"{KEY}: must be a table"),
    ],
)
def test_malformed_termination_tables_name_their_key(spec: object, dof: int, key: str) -> None:
    with pytest.raises(UserError, match="^" + key.replace(".", r"\.").replace("(", r"\(")):
        termination_from_spec(spec, dof, KEY)


def test_rlk_closed_form_is_the_general_construction_bit_for_bit() -> None:
    # Termination.from_rlk builds its entries and its split without polynomial arithmetic; the general
    # route (from_entries: cancel, then polydiv in the split) must give the very same arrays, including
    # zero, cancelled (K = 0), trimmed (1e-130) and off-diagonal entries
    rng = np.random.default_rng(0)
    values = np.array([0.0, 1e-130, 3.7, 1e-12, 2e5])
    for m in (1, 2, 3):
        for _ in range(100):
            r, ind, k = (
                rng.choice(values, size=(m, m)) * rng.uniform(0.5, 2.0, size=(m, m)) for _ in range(3)
            )
            fast = Termination.from_rlk("msd", r, ind, k)
            slow = Termination.from_entries(
                "msd", [[([ind[i, j], r[i, j], k[i, j]], [1.0, 0.0]) for j in range(m)] for i in range(m)]
            )
            assert np.array_equal(fast.rational.num, slow.rational.num)
            assert np.array_equal(fast.rational.den, slow.rational.den)
            assert np.array_equal(fast.improper_part(), slow.improper_part())
            for a, b in zip(fast.sampled_impedance(1e-3), slow.sampled_impedance(1e-3), strict=True):
                assert np.array_equal(a, b)
            for a, b in zip(
                fast.sampled_impedance(1e-3, implicit=False),
                slow.sampled_impedance(1e-3, implicit=False),
                strict=True,
            ):
                assert np.array_equal(a, b)


def _draw_matrix(rng: np.random.Generator, m: int, kind: int) -> np.ndarray:
    a = rng.normal(size=(m, m))
    if kind == 0:
        return np.diag(rng.choice([0.0, 0.3, 20.0], size=m))
    if kind == 1:
        return a @ a.T  # PSD, dense
    if kind == 2:
        return np.outer(a[0], a[0])  # singular PSD
    return a  # anything


def test_closed_form_passivity_agrees_with_the_general_test() -> None:
    # L s + R + K/s with L, K symmetric PSD and R + R^T PSD is passed in closed form, without the
    # general test: on every draw (diagonal, dense, singular, lossless, indefinite, non-symmetric) the
    # verdict must be the general test's (analysis.criteria.passivity.nport_passivity)
    from analysis.criteria.passivity import nport_passivity

    def psd(a: np.ndarray) -> bool:
        return bool(np.array_equal(a, a.T) and np.linalg.eigvalsh(a)[0] >= 0.0)

    rng = np.random.default_rng(5)
    closed = 0
    for m in (1, 2, 3):
        for trial in range(40):
            top = 4 if trial % 3 == 0 else 3
            r, ind, k = (_draw_matrix(rng, m, int(rng.integers(0, top))) for _ in range(3))
            t = Termination.from_rlk("rlk", r, ind, k)
            general = nport_passivity(t.nport()).verdict == "passive"
            assert (t.passivity_violation() is None) == general, (r, ind, k)
            closed += psd(ind) and psd(k) and psd(r + r.T)
    assert 30 < closed < 120  # both routes taken
