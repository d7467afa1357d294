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


@pytest.mark.parametrize("generic", [False, True])
def test_cut_certificate_certifies_a_kink_maximum_and_nothing_below_it(generic: bool) -> None:
    """A reciprocal ``Z = S + j B`` (``S``, ``B`` real symmetric) has ``He(D Z D^-1)`` even in the
    log-scalings, so its maximum is at ``x = 0``, ``lambda_min(S)``; with ``S``'s smallest eigenvalue
    double the maximum is a kink (Newton flags it). Eight supergradients on a ring certify it; at a
    point off the maximum the same construction cannot (its bound is at least the maximum)."""
    from analysis.mu import _cut_certificate, _Model, _Scalar3

    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    s = q @ np.diag([1.0, 1.0, 3.0]) @ q.T
    b = rng.normal(size=(3, 3))
    z = (s + 1j * (b + b.T))[None]
    model = _Model(z, (1, 1, 1), "eps") if generic else _Scalar3(z)
    slack = np.array([1e-12 * np.linalg.norm(z)])
    at = np.zeros((1, 2))
    f0 = eps_at_scaling(z, at, (1, 1, 1))
    assert f0[0] == pytest.approx(1.0, abs=1e-12)
    assert _cut_certificate(model, at, f0, np.array([0]), slack).all()
    off = np.array([[0.05, -0.02]])
    f1 = eps_at_scaling(z, off, (1, 1, 1))
    assert f1[0] < 1.0 - 1e-6
    assert not _cut_certificate(model, off, f1, np.array([0]), slack).any()
