"""Passive mass-spring-damper meshes of three ports are never called unstable (issue 11, section 1).

Each port is a master mass tied by a spring and a damper to a node of a three-node virtual mesh
(nodes grounded and coupled pairwise, as the virtual-environment law builds it). The port
impedance is the Schur complement ``Z = D_pp - D_pi D_ii^-1 D_ip`` of the nodal impedance
``D(s) = M s + B + K / s``, written here by polynomial arithmetic over the common denominator
``s det(P_ii)`` (``P = s D``), independently of the project's classes. Parameters span masses
1e-3 .. 1e3 kg and stiffnesses to 1e6 N/m; dampers are absent (lossless), light or strong.
A passive network is absolutely stable: the verdict must be ``stable`` or ``marginal`` (exactly
``marginal`` when lossless), the passivity test must say passive, and an ``unstable`` verdict
(were one given) must carry a verified witness.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from hypothesis import example, given, settings
from hypothesis import strategies as st

from analysis.network import NPort
from analysis.verdicts import analyze

Poly = list[Fraction]
"""A polynomial as exact rational coefficients, highest power first."""


def _mul(a: Poly, b: Poly) -> Poly:
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _add(a: Poly, b: Poly) -> Poly:
    n = max(len(a), len(b))
    a = [Fraction(0)] * (n - len(a)) + a
    b = [Fraction(0)] * (n - len(b)) + b
    return [x + y for x, y in zip(a, b, strict=True)]


def _neg(a: Poly) -> Poly:
    return [-x for x in a]


def _poly(*coefficients: float) -> Poly:
    return [Fraction(float(c)) for c in coefficients]


def _adj3(p: list[list[Poly]]) -> list[list[Poly]]:
    """Adjugate of a 3 x 3 polynomial matrix."""

    def minor(r: int, c: int) -> Poly:
        rows = [i for i in range(3) if i != r]
        cols = [j for j in range(3) if j != c]
        a, b = rows
        x, y = cols
        return _add(_mul(p[a][x], p[b][y]), _neg(_mul(p[a][y], p[b][x])))

    return [[minor(j, i) if (i + j) % 2 == 0 else _neg(minor(j, i)) for j in range(3)] for i in range(3)]


def mesh_entries(rng: np.random.Generator, regime: str) -> list[list[dict]]:
    """Impedance entries of a random three-port mesh (see the module docstring).

    The physical parameters are floats; the polynomial algebra is exact (rationals) and each
    coefficient is rounded once, at the end. The entries are then the correctly rounded
    coefficients of a passive network, which is what the criteria's rounding allowance assumes
    of data: float arithmetic here made coefficients cancel (seed 3050, lossless: a residue
    eigenvalue of -7.7e-11 against 6.4e-5, confirmed for the rounded data at 60 digits).
    """
    logu = lambda lo, hi, size=3: 10.0 ** rng.uniform(lo, hi, size)  # noqa: E731
    mp, m0 = logu(-3, 3), logu(-3, 3)  # master and node masses (kg)
    km, k0, kc = logu(-1, 6), logu(-1, 6), logu(-1, 6)  # couplings, grounds, mesh springs [12, 13, 23]
    zeta = {"lossless": 0.0, "light": 1e-3, "strong": 2.0}[regime]
    crit = lambda k, m: 2.0 * np.sqrt(k * m)  # noqa: E731
    bm, b0 = zeta * crit(km, m0), zeta * crit(k0, m0)
    bc = zeta * crit(kc, np.array([m0[[0, 1]].min(), m0[[0, 2]].min(), m0[[1, 2]].min()]))
    pairs = {(0, 1): 0, (0, 2): 1, (1, 2): 2}
    # P_ii = s D_ii: node masses, their links to the masters, to ground and to each other
    pii: list[list[Poly]] = [[_poly(0.0) for _ in range(3)] for _ in range(3)]
    for i in range(3):
        diag = _add(_poly(m0[i], 0.0, 0.0), _add(_poly(bm[i], km[i]), _poly(b0[i], k0[i])))
        for (a, b), k in pairs.items():
            if i in (a, b):
                diag = _add(diag, _poly(bc[k], kc[k]))
                other = b if i == a else a
                pii[i][other] = _neg(_poly(bc[k], kc[k]))
        pii[i][i] = diag
    adj = _adj3(pii)
    det = _poly(0.0)
    for k in range(3):
        det = _add(det, _mul(pii[0][k], adj[k][0]))
    den = _mul(_poly(1.0, 0.0), det)
    entries: list[list[dict]] = [[{}] * 3 for _ in range(3)]
    for i in range(3):
        for j in range(i, 3):  # reciprocal: one coefficient array for (i, j) and (j, i)
            num = _neg(_mul(_mul(_poly(bm[i], km[i]), _poly(bm[j], km[j])), adj[i][j]))
            if i == j:
                num = _add(num, _mul(_poly(mp[i], bm[i], km[i]), det))
            entries[i][j] = entries[j][i] = {"num": [float(v) for v in num], "den": [float(v) for v in den]}
    return entries


@settings(max_examples=36, deadline=None)
# a lossless mesh whose reduced realization had a spurious RHP eigenvalue (0.1006 1/s at 1.92 rad/s)
# that a residue circle a few ulps wide "confirmed"; its 12-state mass-spring model with unit
# dampers on the masters has every pole in the open LHP (largest real part -3.8e-7 1/s)
@example(seed=2742808, regime="lossless")
# float polynomial algebra made this one non-passive by rounding (see mesh_entries)
@example(seed=3050, regime="lossless")
@given(st.integers(0, 2**31 - 1), st.sampled_from(["lossless", "light", "strong"]))
def test_passive_meshes_are_never_unstable(seed: int, regime: str) -> None:
    entries = mesh_entries(np.random.default_rng(seed), regime)
    an = analyze(NPort.from_rational(entries, ports=(1, 1, 1)))
    ex = an.exact
    assert ex.verdict in ("stable", "marginal"), ex.detail
    if regime == "lossless":
        assert ex.verdict == "marginal", ex.detail
    assert ex.damping_margin >= 0.0
    assert ex.terminated_stable
    assert an.passive, an.to_json()["passivity"]["detail"]
    if ex.verdict == "unstable":  # never reached for these networks; the rule itself
        assert ex.witness is not None and ex.witness.verified
