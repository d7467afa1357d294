"""Characteristic frequencies of poles (analysis.frequency.pole_frequencies, one definition for the exact
test's grid and the batched sampled map): a real pole's rounding is not a frequency."""

from __future__ import annotations

import numpy as np

from analysis.frequency import IMAG_FLOOR, pole_frequencies
from teleop.api import check, load


def test_rounding_of_a_real_cluster_is_not_a_frequency() -> None:
    p = np.array([-0.038 + 1.87e-13j, -0.038 - 1.87e-13j, -0.038, -3.0 + 4.0j, -1e-3 + 10.0j])
    w = pole_frequencies(p)
    np.testing.assert_allclose(w[:5], [0.038, 0.038, 0.038, 5.0, np.hypot(1e-3, 10.0)])
    assert np.all(np.isnan(w[5:8])) and w[8] == 4.0 and w[9] == 10.0
    # the floor: damping ratio sqrt(1 - 1e-6) keeps its imaginary part, just below it does not
    edge = np.exp(1j * (np.pi - np.arcsin(IMAG_FLOOR * np.array([1.0001, 0.9999]))))
    assert np.isfinite(pole_frequencies(edge)[2]) and np.isnan(pole_frequencies(edge)[3])
    # batched along the last axis, as the sampled map uses it
    assert pole_frequencies(np.stack([p, p])).shape == (2, 10)


def test_a_filtered_design_is_not_marginal_from_its_filter_poles_rounding() -> None:
    """Three equal velocity-filter poles at 76 Hz came out of eigvals -0.038 +- 1.9e-13 j in the
    Cayley image; as frequencies they stretched the exact test's band to 1e-17, where the rounding
    allowance (growing as 1/w') swamped a margin that is 1 N s/m (the local damping Bd) everywhere."""
    rep = check(load("dual-user-peb", **{"controller.Bd": [1, 1, 1], "controller.velocity_cutoff": 76.0}))
    s = rep.to_json()["sampled"]
    assert s["verdict"] == "stable"
    assert abs(s["damping_margin"] - 1.0) < 1e-6
