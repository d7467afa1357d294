"""Exogenous inputs: the analytic signals, shapes, and one-line errors naming the dotted key."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from teleop.errors import UserError
from teleop.inputs import Chirp, input_from_spec

KEY = "ports.h1.input"
T = np.array([0.0, 0.1, 0.25, 1.0, 2.5, 7.0])


def build(spec: object, dof: int = 1):
    return input_from_spec(spec, dof, KEY)


def test_none_and_missing_input_are_zero() -> None:
    for spec in (None, {"type": "none"}):
        sig = build(spec, 3).signal(T)
        assert sig.shape == (T.size, 3)
        assert not np.any(sig)


def test_sine_per_dof_values() -> None:
    spec = {"type": "sine", "amplitude": [2.0, 1.0], "omega": 3.0, "phase": [0.5, 0.0], "bias": 0.1}
    sig = build(spec, 2).signal(T)
    assert sig.shape == (T.size, 2)
    for i, t in enumerate(T):
        assert sig[i, 0] == pytest.approx(2.0 * math.sin(3.0 * t + 0.5) + 0.1, abs=1e-14)
        assert sig[i, 1] == pytest.approx(math.sin(3.0 * t) + 0.1, abs=1e-14)


def test_multisine_is_the_sum_of_its_components() -> None:
    spec = {"type": "multisine", "amplitudes": [1.0, [0.5, 2.0]], "omegas": [1.0, 7.0], "phases": [0.0, 1.0]}
    sig = build(spec, 2).signal(T)
    for i, t in enumerate(T):
        assert sig[i, 0] == pytest.approx(math.sin(t) + 0.5 * math.sin(7 * t + 1), abs=1e-14)
        assert sig[i, 1] == pytest.approx(math.sin(t) + 2.0 * math.sin(7 * t + 1), abs=1e-14)


def test_step_and_ramp() -> None:
    step = build({"type": "step", "amplitude": [3.0, -1.0], "t0": 1.0}, 2).signal(T)
    np.testing.assert_array_equal(step, [[0, 0], [0, 0], [0, 0], [3, -1], [3, -1], [3, -1]])
    ramp = build({"type": "ramp", "slope": 2.0, "t0": 0.25}).signal(T)
    np.testing.assert_allclose(ramp[:, 0], [0, 0, 0, 1.5, 4.5, 13.5], atol=1e-15)
    np.testing.assert_array_equal(
        build({"type": "step", "amplitude": 1.5}).signal(np.array([0.0]))[:, 0], [1.5]
    )


@pytest.mark.parametrize("sweep, method", [("linear", "linear"), ("log", "logarithmic")])
def test_chirp_matches_scipy_up_to_t1(sweep: str, method: str) -> None:
    # second method: scipy.signal.chirp (cosine, Hz, phase in degrees): sin(x) = cos(x - 90 deg)
    w0, w1, t1 = 2.0, 40.0, 5.0
    t = np.linspace(0, t1, 2001)
    sig = build(
        {"type": "chirp", "amplitude": 1.5, "omega0": w0, "omega1": w1, "t1": t1, "sweep": sweep}
    ).signal(t)
    ref = 1.5 * scipy.signal.chirp(t, w0 / (2 * np.pi), t1, w1 / (2 * np.pi), method=method, phi=-90)
    np.testing.assert_allclose(sig[:, 0], ref, atol=1e-9)


@pytest.mark.parametrize("sweep", ["linear", "log"])
def test_chirp_holds_omega1_after_t1_without_a_phase_jump(sweep: str) -> None:
    w0, w1, t1 = 2.0, 40.0, 5.0
    # phase at t1 by hand: linear (w0 + w1) t1 / 2; log w0 t1 (w1/w0 - 1) / ln(w1/w0)
    phi1 = (w0 + w1) * t1 / 2 if sweep == "linear" else w0 * t1 * (w1 / w0 - 1) / math.log(w1 / w0)
    chirp = build({"type": "chirp", "amplitude": 1.0, "omega0": w0, "omega1": w1, "t1": t1, "sweep": sweep})
    assert isinstance(chirp, Chirp)
    t = np.array([t1, t1 + 0.01, t1 + 1.0, t1 + 3.7])
    np.testing.assert_allclose(chirp.phase(t), phi1 + w1 * (t - t1), rtol=1e-12)


def test_signal_is_vectorized_over_long_time_series() -> None:
    t = np.arange(20_000) * 1e-3
    sig = build({"type": "sine", "amplitude": 1.0, "omega": 1.0}, 3).signal(t)
    assert sig.shape == (20_000, 3)
    np.testing.assert_allclose(sig[:, 2], np.sin(t), atol=1e-15)


@pytest.mark.parametrize(
    "spec, dof, key",
    [
        ({"amplitude": 1.0}, 1, f"{KEY}.type: missing"),
        ({"type": "square", "amplitude": 1.0}, 1, f"{KEY}.type: unknown input type"),
        ({"type": "sine", "amplitude": 1.0, "omega": 1.0, "colour": 1}, 1, f"{KEY}.colour: unknown key"),
        ({"type": "sine", "omega": 1.0}, 1, f"{KEY}.amplitude: missing"),
        (
            {"type": "sine", "amplitude": [1.0, 2.0, 3.0], "omega": 1.0},
            2,
            f"{KEY}.amplitude: must be a number or a list of 2",
        ),
        ({"type": "sine", "amplitude": "1", "omega": 1.0}, 1, f"{KEY}.amplitude: must be a number"),
        ({"type": "sine", "amplitude": float("inf"), "omega": 1.0}, 1, f"{KEY}.amplitude: must be finite"),
        ({"type": "sine", "amplitude": 1.0, "omega": -1.0}, 1, f"{KEY}.omega: must be >= 0"),
        ({"type": "step", "amplitude": 1.0, "t0": -1.0}, 1, f"{KEY}.t0: must be >= 0"),
        ({"type": "ramp"}, 1, f"{KEY}.slope: missing"),
        (
            {"type": "chirp", "amplitude": 1.0, "omega0": 0.0, "omega1": 5.0, "t1": 1.0, "sweep": "log"},
            1,
            f"{KEY}.omega0: must be > 0",
        ),
        (
            {"type": "chirp", "amplitude": 1.0, "omega0": 1.0, "omega1": 5.0, "t1": 0.0},
            1,
            f"{KEY}.t1: must be > 0",
        ),
        (
            {"type": "chirp", "amplitude": 1.0, "omega0": 1.0, "omega1": 5.0, "t1": 1.0, "sweep": "cubic"},
            1,
            f"{KEY}.sweep",
        ),
        (
            {"type": "multisine", "amplitudes": [1.0, 2.0], "omegas": [1.0]},
            1,
            f"{KEY}.omegas: must have one entry",
        ),
        (
            {"type": "multisine", "amplitudes": [], "omegas": []},
            1,
            f"{KEY}.amplitudes: must be a non-empty list",
        ),
        (
            {"type": "multisine", "amplitudes": [[1.0, 2.0]], "omegas": [1.0]},
            1,
            f"{KEY}.amplitudes.0: must be a number",
        ),
        ([1.0], 1, f"{KEY}: must be a table"),
    ],
)
def test_malformed_inputs_name_their_key(spec: object, dof: int, key: str) -> None:
    with pytest.raises(UserError) as e:
        build(spec, dof)
    assert str(e.value).startswith(key) and "\n" not in str(e.value)
