"""The margin optimizer's starting point on matrices whose zero couplings carry rounding noise."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.mu import damping_margin_batch, eps_at_scaling


def _similar_to_symmetric(ports: tuple[int, ...], logd: np.ndarray, zero: tuple[int, int], noise: float):
    """``Z = D^-1 S D`` (``S`` complex symmetric, ``He S > 0``) with the coupling of the block pair
    ``zero`` exactly zero in ``S`` and then ``noise ||Z||`` of unrelated entries put into it (what a
    linearization by differences leaves of a zero coupling). The optimal log-scaling is ``logd``
    (``D Z D^-1 = S``: symmetric, so ``lambda_min He S`` is the margin, attained there)."""
    rng = np.random.default_rng(3)
    n = sum(ports)
    b = np.repeat(np.arange(len(ports)), ports)
    a = rng.normal(size=(n, n)) + 1j * rng.normal(size=(n, n))
    s = a + a.T
    s[np.ix_(b == zero[0], b == zero[1])] = 0.0
    s[np.ix_(b == zero[1], b == zero[0])] = 0.0
    s = s + (abs(np.linalg.eigvalsh(0.5 * (s + s.conj().T))[0]) + 1.0) * np.eye(n)
    d = np.exp(np.concatenate([[0.0], logd])[b])
    z = s * d[None, :] / d[:, None]  # D^-1 S D
    size = np.linalg.norm(z)
    for i in np.flatnonzero(b == zero[0]):
        for j in np.flatnonzero(b == zero[1]):
            z[i, j] += noise * size * (rng.normal() + 1j * rng.normal())
            z[j, i] += noise * size * (rng.normal() + 1j * rng.normal())
    return z, float(np.linalg.eigvalsh(0.5 * (s + s.conj().T))[0])


@pytest.mark.parametrize("ports", [(1, 2, 3), (1, 1, 1)])
def test_noise_in_a_zero_coupling_leaves_the_symmetrizing_start(ports: tuple[int, ...]) -> None:
    """The balance start weighs each pair by its size: a pair at rounding level does not pull it
    off the exact symmetrizer (with equal weights it lands about 1 off here, and Newton needs tens of
    iterations along the ridge ``-|asym(D Z D^-1)|`` that the noise makes)."""
    from analysis.mu import _balance_start, _Scalar3

    logd = np.array([1.5, -2.0])
    z, want = _similar_to_symmetric(ports, logd, (0, 1), 1e-13)
    start = _Scalar3(z[None]).start() if ports == (1, 1, 1) else _balance_start(z[None], ports)
    assert np.allclose(start[0], logd, atol=1e-6)
    eps, x = damping_margin_batch(z[None], ports)
    assert np.allclose(x[0], logd, atol=1e-6)
    assert eps[0] == pytest.approx(want, abs=1e-10 * np.linalg.norm(z))
    # the value is attained at the returned scaling (a certified lower bound) and by the symmetrizer
    assert eps_at_scaling(z[None], x, ports)[0] == pytest.approx(eps[0], abs=1e-12 * np.linalg.norm(z))
    assert eps_at_scaling(z[None], logd[None], ports)[0] == pytest.approx(want, abs=1e-10 * np.linalg.norm(z))
