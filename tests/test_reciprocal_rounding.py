"""Networks reciprocal up to the rounding of their coefficients are analysed as reciprocal
(analysis.network.RationalMatrix.reciprocal_to_rounding): the lossless mesh of paper 000 written as
rational entries (as a user's network file gives it, 17 digits) has Z_ij and Z_ji a few ulps apart, which
its double poles at +-27.06j turned into a spurious loss (inconclusive, and before the one root finder an
``unstable`` verdict with a 9-17 kg witness); a genuinely nonreciprocal element is never snapped."""

from __future__ import annotations

import json

import numpy as np
import pytest

from analysis.criteria.passivity import nport_passivity
from analysis.exact import absolute_stability
from analysis.netjson import network_from_dict
from analysis.network import RECIPROCAL_RTOL, NPort, RationalMatrix
from teleop.pipeline import build


def _as_file(rm: RationalMatrix) -> dict:
    """The network as a ``teleop analyze`` file writes it: every coefficient through JSON (repr)."""
    n = rm.n
    entries = [
        [{"num": rm.num[i, j].tolist(), "den": rm.den[i, j].tolist()} for j in range(n)] for i in range(n)
    ]
    return json.loads(json.dumps({"form": "impedance", "entries": entries}))


@pytest.mark.parametrize("name", ["triple-user-ve", "triple-user-ve-b"])
def test_the_lossless_meshes_from_their_coefficients_are_marginal_and_passive(name: str) -> None:
    rm = build(name).teleoperator.rational
    _, asym = rm.reciprocal_to_rounding()
    assert asym <= RECIPROCAL_RTOL  # reciprocal to rounding: the model is a mesh of springs and masses
    net = network_from_dict(_as_file(rm))
    ex = absolute_stability(net)
    assert ex.verdict == "marginal" and ex.damping_margin == 0.0 and ex.witness is None
    assert nport_passivity(net).verdict == "passive"
    snapped = net.rational
    np.testing.assert_array_equal(snapped.num, np.swapaxes(snapped.num, 0, 1))


def test_the_snap_is_the_mean_and_keeps_the_values() -> None:
    rng = np.random.default_rng(5)
    num = rng.normal(size=(3, 3, 4))
    num = (num + np.swapaxes(num, 0, 1)) / 2
    den = np.broadcast_to(np.array([1.0, 3.0, 3.5, 1.5]), (3, 3, 4)).copy()
    ulps = 1.0 + 4 * np.finfo(float).eps * rng.choice([-1.0, 1.0], size=num.shape)
    rm = RationalMatrix(num * ulps, den, np.zeros((3, 3)))
    out, asym = rm.reciprocal_to_rounding()
    assert 0 < asym <= RECIPROCAL_RTOL
    np.testing.assert_array_equal(out.num, np.swapaxes(out.num, 0, 1))
    s = 1j * np.logspace(-1, 1, 7)
    np.testing.assert_allclose(out(s), rm(s), rtol=1e-14)
    np.testing.assert_array_equal(
        np.diagonal(out.num, axis1=0, axis2=1), np.diagonal(rm.num, axis1=0, axis2=1)
    )


def test_the_same_function_over_another_denominator_is_snapped() -> None:
    # Z12 = (s + 1) / (s^2 + 2 s + 3); Z21 the same written times 2, one coefficient an ulp off
    z12 = (np.array([1.0, 1.0]), np.array([1.0, 2.0, 3.0]))
    z21 = (np.array([2.0, 2.0 * (1 + 2.2e-16)]), np.array([2.0, 4.0, 6.0]))
    rm = RationalMatrix.from_entries([[(np.array([1.0]), np.array([1.0, 1.0])), z12], [z21, 2.0]])
    out, asym = rm.reciprocal_to_rounding()
    assert 0 < asym <= RECIPROCAL_RTOL
    s = 1j * np.array([0.3, 2.0])
    assert np.array_equal(out(s)[:, 0, 1], out(s)[:, 1, 0])


@pytest.mark.parametrize("gyration", [1e-12, 1e-6, 1.0])
def test_a_nonreciprocal_element_is_never_snapped(gyration: float) -> None:
    # a transmission line's coupling with a gyrator of relative size `gyration` on top
    rm = RationalMatrix.from_entries(
        [
            [([1.0, 0.0], [1.0]), ([1.0 + gyration], [1.0, 1.0])],
            [([1.0 - gyration], [1.0, 1.0]), ([2.0, 0.0], [1.0])],
        ]
    )
    out, asym = rm.reciprocal_to_rounding()
    assert out is rm and asym == pytest.approx(2 * gyration / (1 + gyration), rel=1e-6)
    net = NPort.from_rational(rm)
    assert net.rational is rm


def test_different_delays_are_not_one_function() -> None:
    rm = RationalMatrix.from_entries(
        [[1.0, {"num": [1.0], "delay": 0.1}], [{"num": [1.0], "delay": 0.2}, 1.0]]
    )
    out, asym = rm.reciprocal_to_rounding()
    assert out is rm and asym == float("inf")


def test_hybrid_forms_are_not_touched() -> None:
    # h21 = -h12 is the reciprocal hybrid: a symmetric snap would be wrong there, so none is made
    entries = [[([1.0, 0.0], [1.0]), 1.0], [-1.0 * (1 + 2.2e-16), ([1.0], [1.0, 0.0])]]
    net = NPort.from_rational(entries, form="hybrid", effort_ports=[0])
    assert net.rational.num[1, 0, -1] == -1.0 * (1 + 2.2e-16)
