"""Minimal realizations and rational conversion (analysis/minreal.py) against hand-built systems."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.minreal import char_poly, invert_admittance, minimal_realization, rational_matrix, siso_tf


def _companion(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical form of a strictly proper ``num/den`` (``den`` monic)."""
    n = den.size - 1
    a = np.zeros((n, n))
    a[:-1, 1:] = np.eye(n - 1)
    a[-1] = -den[1:][::-1]
    b = np.zeros((n, 1))
    b[-1, 0] = 1.0
    c = np.zeros((1, n))
    c[0, :] = np.concatenate([np.zeros(n - num.size), num])[::-1]
    return a, b, c


def test_char_poly_keeps_integrators_exact() -> None:
    chain = np.diag(np.full(3, 2.5), 1)  # nilpotent 4 x 4: four integrators in series
    assert np.array_equal(char_poly(chain), [1.0, 0.0, 0.0, 0.0, 0.0])
    q, _ = np.linalg.qr(np.random.default_rng(0).normal(size=(4, 4)))
    a = q @ np.diag([0.0, 0.0, -1.0, -3.0]) @ q.T  # rotated: two zero eigenvalues, not triangular
    p = char_poly(a)
    assert p[-1] == 0.0 and p[-2] == 0.0
    np.testing.assert_allclose(p[:3], [1.0, 4.0, 3.0], rtol=1e-12)


def test_siso_tf_drops_hidden_modes() -> None:
    # (s + 3) / ((s + 1)(s + 2)) with an uncontrollable mode at -7 and an unobservable mode at -5.
    a0, b0, c0 = _companion(np.array([1.0, 3.0]), np.array([1.0, 3.0, 2.0]))
    a = np.zeros((4, 4))
    a[:2, :2] = a0
    a[2, 2] = -7.0  # not driven by b
    a[3, 3] = -5.0  # driven, not seen by c
    a[0, 2] = 0.4  # the uncontrollable mode feeds a visible state, yet never moves from rest
    b = np.concatenate([b0[:, 0], [0.0, 1.0]])
    c = np.concatenate([c0[0], [0.6, 0.0]])
    t = np.random.default_rng(1).normal(size=(4, 4)) + 4 * np.eye(4)
    num, den = siso_tf(np.linalg.solve(t, a @ t), np.linalg.solve(t, b), c @ t)
    np.testing.assert_allclose(den, [1.0, 3.0, 2.0], rtol=1e-10)
    np.testing.assert_allclose(num, [1.0, 3.0], rtol=1e-10)


def test_minimal_realization_of_a_decoupled_pair() -> None:
    a = np.diag([-1.0, -2.0, -4.0])
    b = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
    c = np.array([[1.0, 1.0, 1.0]])
    am, bm, cm = minimal_realization(a, b, c)
    assert am.shape == (2, 2)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(am).real), [-2.0, -1.0], rtol=1e-12)
    s = 1.7j
    full = c @ np.linalg.solve(s * np.eye(3) - a, b)
    red = cm @ np.linalg.solve(s * np.eye(2) - am, bm)
    np.testing.assert_allclose(red, full, rtol=1e-12)


def test_inverting_a_mass_spring_damper_admittance() -> None:
    m, b, k = 0.8, 1.3, 45.0
    a = np.array([[0.0, 1.0], [-k / m, -b / m]])
    bb = np.array([[0.0], [1.0 / m]])
    cc = np.array([[0.0, 1.0]])
    mass, direct, az, bz, cz = invert_admittance(a, bb, cc)
    rm = rational_matrix(mass, direct, az, bz, cz)
    num = np.trim_zeros(rm.num[0, 0], "f")
    den = np.trim_zeros(rm.den[0, 0], "f")
    np.testing.assert_allclose(num, [m, b, k], rtol=1e-12)
    np.testing.assert_allclose(den, [1.0, 0.0], atol=0)


@settings(max_examples=25, deadline=None)
@given(
    poles=st.lists(st.floats(0.1, 50.0), min_size=1, max_size=4, unique=True),
    residues=st.lists(st.floats(0.2, 5.0), min_size=4, max_size=4),
    hidden=st.integers(0, 2),
    seed=st.integers(0, 2**16),
)
def test_siso_tf_recovers_random_transfer_functions(
    poles: list[float], residues: list[float], hidden: int, seed: int
) -> None:
    """sum r_i / (s + p_i) in a rotated modal realization, plus ``hidden`` unobservable modes."""
    p = np.asarray(poles)
    if np.min(np.diff(np.sort(p)), initial=np.inf) < 1e-2:
        return  # nearly repeated poles: the modal sum is ill-posed as a test reference
    r = np.asarray(residues[: p.size])
    n = p.size + hidden
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    lam = np.concatenate([-p, -np.arange(1.0, hidden + 1.0)])
    a = q @ np.diag(lam) @ q.T
    b = q @ np.ones(n)
    c = np.concatenate([r, np.zeros(hidden)]) @ q.T
    num, den = siso_tf(a, b, c)
    assert den.size == p.size + 1
    w = np.logspace(-1, 2, 7)
    want = (r[None, :] / (1j * w[:, None] + p[None, :])).sum(axis=1)
    have = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    np.testing.assert_allclose(have, want, rtol=1e-9)
