"""Structured singular value bounds and the D-scaled damping margin against independent references.

References: a brute-force dense grid over the log-scalings (evaluated here with numpy only), the
closed form of a scalar two-port (Llewellyn's bound), the Cayley transform (sign agreement with
mu), and the defining property of the mu lower bound's perturbation (``det(I - S Delta) = 0``).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from analysis.mu import (
    LOG_D_BOUND,
    damping_margin_batch,
    eps_at_scaling,
    lambda_min_herm3,
    mu_at_scaling,
    mu_lower_batch,
    mu_upper_batch,
    two_port_margin,
)


def _scale(m: np.ndarray, x: np.ndarray, ports: tuple[int, ...]) -> np.ndarray:
    """``D M D^-1`` written out independently: block k is multiplied by exp(x_k) (x_0 = 0).

    ``x`` may carry leading grid axes (``(..., q)``); the result then has shape ``(..., n, n)``.
    """
    x = np.asarray(x, dtype=float)
    zero = np.zeros(x.shape[:-1] + (1,))
    d = np.repeat(np.exp(np.concatenate([zero, x], axis=-1)), ports, axis=-1)
    return m * d[..., :, None] / d[..., None, :]


def _brute(m: np.ndarray, ports: tuple[int, ...], kind: str, half: float, points: int, centre=None) -> float:
    """Best value over a dense grid of log-scalings (every grid point evaluated, batched)."""
    q = len(ports) - 1
    c = np.zeros(q) if centre is None else centre
    axes = [np.linspace(ci - half, ci + half, points) for ci in c]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, q)
    ms = _scale(m, grid, ports)
    if kind == "eps":
        return float(np.max(np.linalg.eigvalsh((ms + np.conj(np.swapaxes(ms, -1, -2))) / 2)[:, 0]))
    return float(np.min(np.linalg.svd(ms, compute_uv=False)[:, 0]))


def _random(rng: np.random.Generator, n: int, count: int, shift: float = 2.0) -> np.ndarray:
    a = rng.normal(size=(count, n, n)) + 1j * rng.normal(size=(count, n, n))
    return a * rng.uniform(0.2, 2.0, size=(count, n, n)) + shift * np.eye(n)


def _cayley(z: np.ndarray) -> np.ndarray:
    n = z.shape[-1]
    return (z - np.eye(n)) @ np.linalg.inv(z + np.eye(n))


PORTS = [(1, 1), (2, 1), (1, 1, 1), (1, 2, 1), (2, 2)]


@pytest.mark.parametrize("ports", PORTS)
def test_margin_beats_dense_grid_and_is_locally_optimal(ports: tuple[int, ...]) -> None:
    rng = np.random.default_rng(sum(ports) * 7 + len(ports))
    z = _random(rng, sum(ports), 12)
    eps, x = damping_margin_batch(z, ports)
    q = len(ports) - 1
    pts = 1201 if q == 1 else 61
    for k in range(z.shape[0]):
        coarse = _brute(z[k], ports, "eps", 6.0, pts)
        local = _brute(z[k], ports, "eps", 1e-3, 11 if q == 2 else 41, centre=x[k])
        assert eps[k] >= coarse - 1e-12
        assert eps[k] >= local - 1e-10
        # the reported optimizer really attains the value (a certified lower bound)
        ms = _scale(z[k], x[k], ports)
        assert np.linalg.eigvalsh((ms + ms.conj().T) / 2)[0] == pytest.approx(eps[k], abs=1e-12)


@pytest.mark.parametrize("ports", PORTS)
def test_mu_upper_beats_dense_grid(ports: tuple[int, ...]) -> None:
    rng = np.random.default_rng(100 + sum(ports))
    s = _cayley(_random(rng, sum(ports), 10, shift=1.0))
    mu = mu_upper_batch(s, ports)
    q = len(ports) - 1
    for k in range(s.shape[0]):
        assert mu[k] <= _brute(s[k], ports, "mu", 6.0, 1201 if q == 1 else 61) + 1e-12


def test_two_port_closed_form_matches_one_dimensional_search() -> None:
    rng = np.random.default_rng(3)
    z = _random(rng, 2, 40, shift=0.5)
    closed, x = two_port_margin(z)
    for k in range(z.shape[0]):
        ref = _brute(z[k], (1, 1), "eps", 8.0, 8001)
        assert closed[k] >= ref - 1e-12
        assert closed[k] <= ref + 1e-5  # the grid spacing limits the reference
        ms = _scale(z[k], x[k], (1, 1))
        assert np.linalg.eigvalsh((ms + ms.conj().T) / 2)[0] == pytest.approx(closed[k], abs=1e-12)


def test_two_port_closed_form_by_hand() -> None:
    # r11 = 3, r22 = 1, z12 z21 = 2 (real positive): eps = 2 - sqrt(1 + 2) ; optimum e^{2x} = |z12|/|z21|
    z = np.array([[[3.0, 4.0], [0.5, 1.0]]], dtype=complex)
    eps, x = damping_margin_batch(z, (1, 1))
    assert eps[0] == pytest.approx(2.0 - np.sqrt(3.0), abs=1e-14)
    assert np.exp(2 * x[0, 0]) == pytest.approx(4.0 / 0.5)
    # a lossless gyrator (z12 = -z21, purely real): zero margin, coupling invisible
    g = np.array([[[0.0, -2.0], [2.0, 0.0]]], dtype=complex)
    assert damping_margin_batch(g, (1, 1))[0][0] == pytest.approx(0.0, abs=1e-15)


def test_two_port_closed_form_of_uncoupled_ports_warns_of_nothing() -> None:
    # no coupling either way: eps = (1 + 2) / 2 - hypot(1 / 2, 0) = 1 = min(r11, r22), scaling 0
    z = np.array([[[1.0, 0.0], [0.0, 2.0 + 5.0j]]], dtype=complex)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        eps, x = damping_margin_batch(z, (1, 1))
    assert eps[0] == 1.0 and x[0, 0] == 0.0


@pytest.mark.parametrize("ports", PORTS)
def test_sign_of_margin_is_sign_of_one_minus_mu(ports: tuple[int, ...]) -> None:
    rng = np.random.default_rng(11 * len(ports) + sum(ports))
    z = _random(rng, sum(ports), 200, shift=1.2)
    eps, _ = damping_margin_batch(z, ports)
    mu = mu_upper_batch(_cayley(z), ports)
    clear = np.abs(eps) > 1e-8
    assert clear.sum() > 150
    assert np.all(np.sign(eps[clear]) == np.sign(1.0 - mu[clear]))


@pytest.mark.parametrize("ports", PORTS + [(1, 1, 1, 1)])
def test_mu_lower_bound_perturbation(ports: tuple[int, ...]) -> None:
    rng = np.random.default_rng(5 + sum(ports))
    s = _cayley(_random(rng, sum(ports), 30, shift=1.0))
    upper = mu_upper_batch(s, ports)
    lower, delta = mu_lower_batch(s, ports)
    n = sum(ports)
    assert np.all(lower <= upper + 1e-10)
    if len(ports) <= 3:  # the D-scaled bound is exact
        np.testing.assert_allclose(lower, upper, rtol=1e-7)
    offs = np.concatenate([[0], np.cumsum(ports)])
    for k in range(s.shape[0]):
        assert abs(np.linalg.det(np.eye(n) - s[k] @ delta[k])) < 1e-9
        assert np.linalg.norm(delta[k], 2) == pytest.approx(1.0 / lower[k], rel=1e-9)
        mask = np.zeros((n, n), dtype=bool)
        for a, b in zip(offs[:-1], offs[1:], strict=True):
            mask[a:b, a:b] = True
        assert np.all(delta[k][~mask] == 0)


def test_one_block_is_the_unstructured_margin() -> None:
    # 2x2 Hermitian part: lambda_min = (a + d)/2 - sqrt(((a - d)/2)^2 + |b|^2)
    rng = np.random.default_rng(8)
    z = _random(rng, 2, 50)
    h = (z + np.conj(np.swapaxes(z, -1, -2))) / 2
    a, d, b = h[:, 0, 0].real, h[:, 1, 1].real, h[:, 0, 1]
    ref = (a + d) / 2 - np.sqrt(((a - d) / 2) ** 2 + np.abs(b) ** 2)
    eps, x = damping_margin_batch(z, (2,))
    np.testing.assert_allclose(eps, ref, atol=1e-13)
    assert x.shape == (50, 0)
    np.testing.assert_allclose(mu_upper_batch(z, (2,)), np.linalg.svd(z, compute_uv=False)[:, 0])


def test_unilateral_coupling_supremum_in_the_limit() -> None:
    # strictly triangular coupling is scaled away completely: eps = min of the diagonal parts
    c = np.array([[0, 5.0 + 2j, -3.0], [0, 0, 7.0j], [0, 0, 0]])
    z = (np.diag([1.0, 2.0, 1.5]) + c)[None].astype(complex)
    eps, x = damping_margin_batch(z, (1, 1, 1))
    assert eps[0] == pytest.approx(1.0, abs=1e-11)
    assert np.max(np.abs(x)) > 10  # attained only as the scalings diverge
    assert np.max(np.abs(x)) <= LOG_D_BOUND
    # lossless and unilateral: the margin is zero (not negative)
    eps0, _ = damping_margin_batch(c[None].astype(complex), (1, 1, 1))
    assert abs(eps0[0]) < 1e-10 * np.linalg.norm(c)


def test_lossless_symmetrizable_is_exactly_zero() -> None:
    rng = np.random.default_rng(2)
    x = rng.normal(size=(40, 3, 3))
    x = x + np.swapaxes(x, -1, -2)
    d = np.array([1.0, 4.0, 0.1])
    z = 1j * x * d[:, None] / d[None, :]  # diagonally similar to a lossless reciprocal matrix
    eps, _ = damping_margin_batch(z, (1, 1, 1))
    assert np.max(np.abs(eps)) < 1e-12
    mu = mu_upper_batch(_cayley(z), (1, 1, 1))
    np.testing.assert_allclose(mu, 1.0, atol=1e-12)


def test_batch_axes_match_flat_evaluation() -> None:
    rng = np.random.default_rng(4)
    z = _random(rng, 3, 4 * 6).reshape(4, 6, 3, 3)
    eps, x = damping_margin_batch(z, (1, 2))
    assert eps.shape == (4, 6) and x.shape == (4, 6, 1)
    flat, _ = damping_margin_batch(z.reshape(-1, 3, 3), (1, 2))
    np.testing.assert_allclose(eps.ravel(), flat, atol=1e-13)
    np.testing.assert_allclose(eps_at_scaling(z, x, (1, 2)), eps, atol=1e-12)
    s = _cayley(z)
    mu = mu_upper_batch(s, (1, 2))
    assert mu.shape == (4, 6)
    lo, de = mu_lower_batch(s, (1, 2))
    assert lo.shape == (4, 6) and de.shape == (4, 6, 3, 3)


def test_scaling_helpers_are_certified_bounds() -> None:
    rng = np.random.default_rng(9)
    z = _random(rng, 3, 20)
    s = _cayley(z)
    eps, _ = damping_margin_batch(z, (1, 1, 1))
    mu = mu_upper_batch(s, (1, 1, 1))
    for x in rng.normal(size=(5, 20, 2)) * 2:
        assert np.all(eps_at_scaling(z, x, (1, 1, 1)) <= eps + 1e-12)
        assert np.all(mu_at_scaling(s, x, (1, 1, 1)) >= mu - 1e-12)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**31 - 1),
    st.sampled_from([(1, 1, 1), (2, 1), (1, 1)]),
    st.floats(0.0, 3.0),
)
def test_property_margin_at_least_unstructured_and_at_most_diagonal(seed: int, ports, shift: float) -> None:
    rng = np.random.default_rng(seed)
    z = _random(rng, sum(ports), 8, shift=shift)
    eps, _ = damping_margin_batch(z, ports)
    herm = (z + np.conj(np.swapaxes(z, -1, -2))) / 2
    assert np.all(eps >= np.linalg.eigvalsh(herm)[:, 0] - 1e-12)  # D = I is one scaling
    offs = np.concatenate([[0], np.cumsum(ports)])
    for a, b in zip(offs[:-1], offs[1:], strict=True):  # diagonal blocks do not change under D
        assert np.all(eps <= np.linalg.eigvalsh(herm[:, a:b, a:b])[:, 0] + 1e-12)


def test_closed_form_smallest_eigenvalue_of_hermitian_3x3() -> None:
    # against LAPACK (eigvalsh) on random matrices and on spectra placed by hand: within 1e-14 ||H||
    # wherever the closed form claims accuracy, and it refuses where the two smallest coalesce
    rng = np.random.default_rng(17)
    n = 4000
    u, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)) + 1j * rng.normal(size=(n, 3, 3)))
    spectra = {
        "random": None,
        "top pair close": [1.0, 3.0, 3.0 + 1e-7],
        "shifted": [1e6, 1e6 + 1.0, 1e6 + 3.0],
        "clustered": [1.0, 1.0 + 1e-3, 1.0 + 2e-3],
        "indefinite": [-5.0, -1e-9, 1e-9],
        "bottom pair close": [1.0, 1.0 + 1e-6, 3.0],
        "wide": [-1e-8, 1.0, 1e8],
    }
    for name, lam in spectra.items():
        if lam is None:
            m = rng.normal(size=(n, 3, 3)) + 1j * rng.normal(size=(n, 3, 3))
            h = (m + np.conj(np.swapaxes(m, -1, -2))) / 2
        else:
            scale = rng.uniform(0.5, 2.0, size=(n, 1))
            h = (u * (np.array(lam) * scale)[:, None, :]) @ np.conj(np.swapaxes(u, -1, -2))
        ref = np.linalg.eigvalsh(h)[:, 0]
        got, ok = lambda_min_herm3(h)
        norm = np.linalg.norm(h, 2, axis=(-1, -2))
        assert np.all(np.abs(got[ok] - ref[ok]) <= 1e-14 * norm[ok]), name
        if name.startswith("bottom") or name == "wide":
            assert not ok.any(), name  # lambda_1 ~ lambda_2 relative to the spread: eigvalsh decides
        else:
            assert ok.mean() > 0.99, name
    # a diagonal matrix by hand, and the triple eigenvalue (no spread: refused, not NaN)
    got, ok = lambda_min_herm3(np.diag([2.0, -1.0, 5.0]).astype(complex)[None])
    assert ok[0] and got[0] == pytest.approx(-1.0, abs=1e-14)
    _, ok = lambda_min_herm3(2.0 * np.eye(3, dtype=complex)[None])
    assert not ok[0]


def _nearly_coalescing(rng: np.random.Generator, count: int) -> np.ndarray:
    """Three-ports whose Hermitian part has (nearly) double smallest eigenvalues, others reciprocal."""
    q, _ = np.linalg.qr(rng.normal(size=(count, 3, 3)) + 1j * rng.normal(size=(count, 3, 3)))
    lam = np.stack([np.ones(count), 1.0 + 10.0 ** rng.uniform(-16, -1, count), 3.0 * np.ones(count)], 1)
    h = q @ (lam[:, :, None] * np.conj(np.swapaxes(q, 1, 2)))
    k = rng.normal(size=(count, 3, 3)) + 1j * rng.normal(size=(count, 3, 3))
    return h + 0.5 * (k - np.conj(np.swapaxes(k, 1, 2)))  # Hermitian part h, any skew part


def test_closed_form_three_scalar_port_model_equals_the_lapack_model() -> None:
    """The closed-form objective of three scalar ports (analysis.mu._Scalar3: trigonometric
    eigenvalue, adjugate eigenvector, Cayley-Hamilton resolvent) against the same quantities from
    numpy.linalg.eigh (analysis.mu._Model), at random scalings: values, gradients, Hessians and the
    eigenvalue gap, on random, reciprocal, unilateral and nearly coalescing three-ports."""
    from analysis.mu import _balance_start, _Model, _Scalar3

    rng = np.random.default_rng(41)
    z = _random(rng, 3, 3000)
    sym = 0.5 * (z[:500] + np.swapaxes(z[:500], 1, 2))
    uni = z[500:1000].copy()
    uni[:, 0, 1] = 0.0
    mats = np.concatenate([z, sym, uni, _nearly_coalescing(rng, 1000)])
    fast, ref = _Scalar3(mats), _Model(mats, (1, 1, 1), "eps")
    idx = np.arange(mats.shape[0])
    np.testing.assert_allclose(fast.start(), _balance_start(mats, (1, 1, 1)), rtol=0, atol=1e-12)
    x = fast.start() + rng.normal(scale=0.5, size=(mats.shape[0], 2))
    size = np.linalg.norm(mats, axis=(1, 2))
    np.testing.assert_allclose(fast.value(x, idx) / size, ref.value(x, idx) / size, rtol=0, atol=1e-14)
    lam_f, g_f = fast.supergradient(x, idx)
    lam_r, g_r = ref.supergradient(x, idx)
    np.testing.assert_allclose(lam_f / size, lam_r / size, rtol=0, atol=1e-14)
    sub = idx[::3]  # derivatives on a subset (the model's entries gathered)
    got, want = fast.derivatives(x[sub], sub), ref.derivatives(x[sub], sub)
    simple = want[3] > 1e-6 * size[sub]  # gradient and Hessian exist: a simple smallest eigenvalue
    np.testing.assert_allclose((got[0] - want[0]) / size[sub], 0, atol=1e-14)
    np.testing.assert_allclose((got[1] - want[1])[simple] / size[sub][simple, None], 0, atol=1e-12)
    np.testing.assert_allclose((got[2] - want[2])[simple] / size[sub][simple, None, None], 0, atol=1e-9)
    np.testing.assert_allclose((got[3] - want[3])[simple] / size[sub][simple], 0, atol=1e-12)
    np.testing.assert_allclose(g_f[sub][simple], got[1][simple], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose((g_f - g_r)[::3][simple] / size[sub][simple, None], 0, atol=1e-12)
    np.testing.assert_array_equal(fast.ceiling(idx), np.min(mats.real[:, [0, 1, 2], [0, 1, 2]], axis=1))


def test_three_scalar_port_margin_beats_dense_grid_near_coalescence() -> None:
    """Margins of nearly coalescing three-ports (the closed forms hand over to LAPACK there) at
    least the best of a dense grid of scalings and never above the diagonal ceiling."""
    rng = np.random.default_rng(43)
    mats = _nearly_coalescing(rng, 6)
    eps, _ = damping_margin_batch(mats, (1, 1, 1))
    for m, e in zip(mats, eps, strict=True):
        assert e >= _brute(m, (1, 1, 1), "eps", 3.0, 121) - 1e-12
        assert e <= np.min(m.real.diagonal()) + 1e-12


def _reciprocal_kink(rng: np.random.Generator, count: int) -> np.ndarray:
    """Complex symmetric three-ports with ``Re Z`` of eigenvalues ``(1, 1, 3)``: the margin is
    ``1`` exactly, at ``x = 0`` (``f(-x) = f(x)`` for reciprocal ``Z``, and ``f`` is concave), where
    the two smallest eigenvalues of ``He(D Z D^-1)`` coincide (a kink: Newton hands over)."""
    q, _ = np.linalg.qr(rng.normal(size=(count, 3, 3)))
    re = q @ (np.array([1.0, 1.0, 3.0])[None, :, None] * np.swapaxes(q, 1, 2))
    im = rng.normal(size=(count, 3, 3))
    return re + 0.5j * (im + np.swapaxes(im, 1, 2))


def test_ellipsoid_from_a_small_ball_is_certified_only_around_the_maximizer() -> None:
    """The fallback's first ellipsoid around the Newton point (analysis.mu._ellipsoid with a
    radius): from points near the known maximizer ``x = 0`` it certifies and reaches the known
    margin ``1`` as the run over the whole box does; from points whose ball misses ``x = 0`` it
    refuses to certify (the whole-box run then decides)."""
    from analysis.mu import _ellipsoid, _Scalar3

    rng = np.random.default_rng(47)
    mats = _reciprocal_kink(rng, 8)
    model, idx = _Scalar3(mats), np.arange(8)
    near = rng.uniform(-3e-5, 3e-5, size=(8, 2))
    x, f = near.copy(), model.value(near, idx)
    certified = _ellipsoid(model, x, f, idx, radius=1e-4)
    assert certified.all()
    np.testing.assert_allclose(f, 1.0, rtol=0, atol=1e-10)
    xb, fb = near.copy(), model.value(near, idx)
    _ellipsoid(model, xb, fb, idx)  # the whole box
    np.testing.assert_allclose(f, fb, rtol=0, atol=1e-10)
    far = near + np.array([0.5, -0.3])
    x, f = far.copy(), model.value(far, idx)
    assert not _ellipsoid(model, x, f, idx, radius=1e-4).any()
    assert np.all(f < 1.0 - 1e-6)  # the ball's best is short of the margin: it must not certify
    eps, _ = damping_margin_batch(mats, (1, 1, 1))  # the optimizer as a whole, kinks included
    np.testing.assert_allclose(eps, 1.0, rtol=0, atol=1e-10)
