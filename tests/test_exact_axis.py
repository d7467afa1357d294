"""The damping margin beside an imaginary-axis pole of ``Z``: the Laurent term decides it.

Reference (by hand): a scalar two-port ``Z(s) = d I + A s / (s^2 + w0^2)`` with a real ``A`` has the
residue ``R = A / 2`` at ``j w0``. Llewellyn's margin of the constant matrix ``-+j R`` (both blocks
scalar: ``eps = (Re r11 + Re r22) / 2 - hypot((Re r11 - Re r22) / 2, Re sqrt(r12 r21))``) is
``-sqrt(|a12 a21|) / 2`` on both sides when ``a12 a21 < 0`` (``(-+j)^2 r12 r21 = |r12 r21|``), so
``eps(w) ~ -sqrt(|a12 a21|) / (2 |w - w0|)`` diverges and the margin is ``-inf``; it is ``0`` when
``a12 a21 > 0`` (a diagonal scaling makes ``R`` symmetric), where the margin stays finite.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.exact import absolute_stability, axis_poles
from analysis.network import NPort

W0, D = 3.0, 5.0


def _two_port(a: np.ndarray) -> NPort:
    """``d I + A s / (s^2 + w0^2)`` as rational entries."""
    den = [1.0, 0.0, W0**2]
    num = [[[D, a[i, j], D * W0**2] if i == j else [a[i, j], 0.0] for j in range(2)] for i in range(2)]
    return NPort.from_rational(
        [[{"num": num[i][j], "den": den} for j in range(2)] for i in range(2)], ports=(1, 1)
    )


def test_a_skew_residue_diverges_on_the_axis_and_the_margin_is_minus_infinity() -> None:
    a = np.array([[1.0, 2.0], [-0.5, 1.0]])
    net = _two_port(a)
    z = net(np.array([2j]))[0]  # the entries as built: d I + A s / (s^2 + w0^2) at s = 2j
    assert np.allclose(z, D * np.eye(2) + a * 2j / (W0**2 - 4.0))
    found = axis_poles(net, net.rational.poles())
    assert len(found) == 1
    # ratio = eps(-j R) / ||R||_F with R = A / 2: (-sqrt(|a12 a21|) / 2) / (||A||_F / 2)
    assert found[0].omega == pytest.approx(W0, rel=1e-12)
    assert found[0].ratio == pytest.approx(-np.sqrt(1.0) / np.linalg.norm(a), rel=1e-6)
    res = absolute_stability(net)
    assert res.damping_margin == -np.inf
    assert res.omega_margin == pytest.approx(W0, rel=1e-12)
    assert res.verdict in ("unstable", "inconclusive")
    # the samples beside the pole go like eps(-j R) / (w - w0): the divergence is real
    for dw in (1e-4, 1e-6):
        zs = net(np.array([1j * (W0 + dw)]))[0]
        llewellyn = (zs[0, 0].real + zs[1, 1].real) / 2 - np.hypot(
            (zs[0, 0].real - zs[1, 1].real) / 2, np.sqrt(zs[0, 1] * zs[1, 0]).real
        )
        assert llewellyn == pytest.approx(-np.sqrt(abs(a[0, 1] * a[1, 0])) / 2 / dw, rel=1e-2)


def test_a_residue_a_scaling_makes_symmetric_keeps_the_sampled_margin() -> None:
    a = np.array([[1.0, 2.0], [0.5, 1.0]])  # d = 2: D R D^-1 symmetric
    net = _two_port(a)
    assert axis_poles(net, net.rational.poles()) == []
    res = absolute_stability(net)
    assert np.isfinite(res.damping_margin)
    assert res.extra["eps_axis_poles"] == []


def test_the_lossless_virtual_environment_mesh_at_1_khz_has_a_minus_infinite_sampled_margin() -> None:
    from teleop.pipeline import build
    from teleop.sim.sampled import nport_exact

    result, _, _ = nport_exact(build("triple-user-ve", []))  # margin only: no witness searched
    assert result.verdict == "inconclusive"
    assert result.damping_margin == -np.inf
    poles = result.extra["eps_axis_poles"]
    assert poles and all(p["ratio"] < -1e-3 for p in poles)  # a skew residue of a few percent
