"""The witness search's trial terminations: direct realizations, low-frequency entries, SI sizes."""

from __future__ import annotations

import numpy as np
import pytest

from analysis import descriptor as cl
from analysis.network import NPort, RationalMatrix
from analysis.witness import pr_descriptor, pr_realization, termination_sizes


def _closed_form(t0: np.ndarray, omega: float, delta: float, c: float, s: np.ndarray) -> np.ndarray:
    """``A + B+ s / w + B- w / s + skew(B) (s - w) / (s + w) + c (r(s) - 1) I`` term by term."""
    m = t0.shape[0]
    a, b = t0.real + delta * np.eye(m), t0.imag
    lam, vec = np.linalg.eigh(0.5 * (b + b.T))
    bp = (vec * np.maximum(lam, 0.0)) @ vec.T
    bm = (vec * np.maximum(-lam, 0.0)) @ vec.T
    bk = 0.5 * (b - b.T)
    out = []
    for x in s:
        r = x * omega / (x * x + x * omega + omega * omega)
        out.append(
            a + bp * x / omega + bm * omega / x + bk * (x - omega) / (x + omega) + c * (r - 1) * np.eye(m)
        )
    return np.array(out)


def _cases(count: int = 60):
    rng = np.random.default_rng(7)
    for k in range(count):
        m = int(rng.integers(1, 4))
        omega = float(10 ** rng.uniform(-4, 3))
        t0 = rng.normal(size=(m, m)) + 1j * rng.normal(size=(m, m))
        if k % 3 == 0:
            t0 = t0 + t0.T  # symmetric imaginary part: no skew term
        t0 = t0 + (abs(np.linalg.eigvalsh(0.5 * (t0 + t0.conj().T))[0]) + 0.1) * np.eye(m)
        delta = float(rng.uniform(-0.05, 0.05))
        c = 0.05 if k % 2 else 0.0
        s = omega * np.exp(1j * rng.uniform(0.0, np.pi, 7)) * 10 ** rng.uniform(-2, 2, 7)
        yield t0, omega, delta, c, s


def test_pr_descriptor_and_entries_equal_the_closed_form_down_to_low_frequencies() -> None:
    worst_d = worst_e = 0.0
    for t0, omega, delta, c, s in _cases():
        ref = _closed_form(t0, omega, delta, c, s)
        size = np.abs(ref).max(axis=(1, 2))
        d = pr_descriptor(t0, omega, delta, c)
        worst_d = max(worst_d, float(np.max(np.abs(d(s) - ref).max(axis=(1, 2)) / size)))
        entries = RationalMatrix.from_entries(pr_realization(t0, omega, delta, c))(s)
        worst_e = max(worst_e, float(np.max(np.abs(entries - ref).max(axis=(1, 2)) / size)))
        assert np.allclose(
            d(np.array([1j * omega]))[0], t0 + delta * np.eye(t0.shape[0]), rtol=1e-12, atol=1e-12
        )
    assert worst_d < 1e-12
    assert worst_e < 1e-12  # the entries kept their omega^k-sized coefficients (w = 1e-4 included)


def test_pr_descriptor_is_minimal() -> None:
    t0 = np.array([[2.0 + 3.0j, 0.5 + 1.0j], [0.5 - 1.0j, 1.0 - 2.0j]])  # sym(B) indefinite, skew(B) rank 2
    d = pr_descriptor(t0, 3.0, 0.0, 0.2)
    # B+ and B- of rank 1 each (2 + 1 states), skew(B) rank 2 (2), the band-pass pair per DOF (4)
    assert d.nx == 9
    # its finite poles: 0 (B- w / s), -w twice (skew), the band-pass roots twice
    poles = np.sort_complex(d.poles())
    bp = np.roots([1.0, 3.0, 9.0])
    want = np.sort_complex(np.array([0.0, -3.0, -3.0, *bp, *bp]))
    assert np.allclose(poles, want, atol=1e-9)


def test_closed_loop_poles_batch_equals_one_by_one() -> None:
    net = NPort.from_rational(
        RationalMatrix(
            np.array([[[1.0, 2.0, 1.0], [0.0, 0.5, 0.0]], [[0.0, 0.5, 0.0], [0.0, 1.0, 3.0]]]),
            np.array([[[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [[0.0, 0.0, 1.0], [0.0, 1.0, 1.0]]]),
            np.zeros((2, 2)),
        )
    )
    sets = [
        [pr_descriptor(np.array([[1.0 + k * 1j]]), 2.0, 0.1 * k), pr_descriptor(np.array([[2.0]]), 2.0)]
        for k in range(4)
    ]
    batch = cl.closed_loop_poles_batch(net, sets)
    for terms, got in zip(sets, batch, strict=True):
        one = cl.closed_loop_poles(net, terms)
        assert np.allclose(np.sort_complex(got), np.sort_complex(one), atol=1e-9)


@pytest.mark.parametrize("dt", [1e-3, 2e-4])
def test_termination_sizes_in_si_units_for_a_cayley_domain_termination(dt: float) -> None:
    """A mass M samples to ``T'(s') = 2 M s' / dt``, a spring K to ``K dt / (2 s')`` (``s' ~ s dt / 2``)."""
    mass, stiff, damp = 0.7, 300.0, 4.0
    entry = {"num": [2.0 * mass / dt, damp, stiff * dt / 2.0], "den": [1.0, 0.0]}
    sizes = termination_sizes([[entry]], frequency_unit=2.0 / dt)
    assert sizes["mass"] == pytest.approx(mass, rel=1e-12)
    assert sizes["stiffness"] == pytest.approx(stiff, rel=1e-12)
    assert sizes["damping"] == pytest.approx(damp, rel=1e-9)
    raw = termination_sizes([[entry]])  # read in the Cayley variable: 2 / dt times too heavy
    assert raw["mass"] == pytest.approx(2.0 * mass / dt, rel=1e-12)
