"""The hardware basis with lossless poles of the law on the unit circle: the residue condition.

The port's impedance in the pairing of ``Delta x / T`` is ``Z(z) = D + T H(z) / (z - 1)``; at a pole
``p = e^{j theta_p}`` of the law it must have a simple pole whose residue divided by ``p``,
``N = T Res_p H / ((p - 1) p)``, is Hermitian PSD (the Cayley image of the continuous residue test).

By hand:

* ``H(z) = k0 + r / (z - p) + conj(r) / (z - conj(p))`` with ``r = c p (p - 1) / T``: ``N = c``
  exactly. ``c = 1`` and ``c = 1e-6`` are passive (with enough device damping), ``c = -1e-6`` is not
  (the ``resonance`` witness: ``E(N) = c N^2 / (4 T)`` per unit amplitude squared, checked against a
  direct time-domain sum of the law's recursion), and a phase of ``1e-6`` on ``r`` (``N`` not real)
  is not passive either;
* a virtual mass ``m`` on a spring ``k`` to the port, the law's zero-order-hold discretization
  (``y`` driven by the held sample ``x[k]``, ``u = -k (x - y)``): ``G = [1, 0] (zI - A_d)^-1 B_d =
  ((z - c)(1 - c) + s^2) / ((z - p)(z - conj p))`` with ``c = cos(wT)``, ``s = sin(wT)``,
  ``w = sqrt(k / m)``, so ``Res_p H = -k (1 - c - j s) / 2 = k (p - 1) / 2`` and ``N = k T / (2 p)``:
  not Hermitian (phase ``-wT``). The held spring of a sampled virtual environment is not passive at
  the continuous port, and the project's virtual_environment law has that residue.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from analysis.hardware import circle_poles, hardware_passivity
from controllers.linear import LinearLaw, Term
from controllers.virtual_environment import virtual_environment
from teleop.pipeline import build
from teleop.scenario import load_scenario
from teleop.sim.hardware_basis import DeviceBlock, hardware_check, hardware_condition, law_position_transfer

T = 1e-3
THETA = 0.3
P = np.exp(1j * THETA)
K0 = 5000.0  # H(1) = K0 - 2 c cos(theta) / T > 0 (a positive static stiffness)


def resonant(c: complex):
    r = c * P * (P - 1) / T

    def h(z: np.ndarray) -> np.ndarray:
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        return (K0 + r / (z - P) + np.conj(r) / (z - np.conj(P)))[:, None, None]

    return h, r


def phi_by_hand(h, theta: np.ndarray) -> np.ndarray:
    """``T / (2 (1 - cos theta)) Re[(1 - e^{-j theta}) H(e^{j theta})]`` (Colgate & Schenkel's form)."""
    z = np.exp(1j * theta)
    return T / (2 * (1 - np.cos(theta))) * ((1 - 1 / z) * h(z)[:, 0, 0]).real


def damping_for(h) -> float:
    th = np.linspace(1e-4, np.pi, 200001)
    th = th[np.abs(th - THETA) > 1e-6]
    return 1.5 * float(np.max(phi_by_hand(h, th)))


@pytest.mark.parametrize("c", [1.0, 1e-6, -1e-6])
def test_the_residue_of_a_lossless_pole_by_hand(c: float) -> None:
    h, _ = resonant(c)
    (cp,) = circle_poles(h, T, np.array([P, np.conj(P)]))
    assert cp.simple and cp.hermitian
    assert cp.residue[0, 0] == pytest.approx(c, rel=1e-9, abs=1e-15)
    assert cp.ok == (c > 0)


def test_the_verdict_flips_with_the_residue_sign() -> None:
    D = damping_for(resonant(1.0)[0])
    verdicts = {}
    for c in (1.0, 1e-6, -1e-6):
        res = hardware_passivity(resonant(c)[0], T, np.array([[D]]), poles=np.array([P, np.conj(P)]))
        verdicts[c] = res.verdict
        assert res.extra["circle_poles"][0]["residue"]["real"][0][0] == pytest.approx(c, rel=1e-9)
    assert verdicts == {1.0: "passive", 1e-6: "passive", -1e-6: "not_passive"}


def test_a_residue_off_the_real_axis_by_1e_6_is_not_passive() -> None:
    D = damping_for(resonant(1.0)[0])
    for phase in (1e-6, -1e-6):
        res = hardware_passivity(
            resonant(np.exp(1j * phase))[0], T, np.array([[D]]), poles=np.array([P, np.conj(P)])
        )
        assert res.verdict == "not_passive" and res.margin == -np.inf
        assert res.witness is not None and res.witness.kind == "sinusoid" and res.witness.power < 0


def test_the_resonance_witness_draws_what_it_predicts() -> None:
    """A direct time-domain sum of the law's recursion (``y[k+1] = p y[k] + x[k]``, ``u = -(k0 x + 2
    Re(r y))``) under the witness's motion: the energy's quadratic coefficient within 2 %."""
    c = -1.0
    h, r = resonant(c)
    D = damping_for(resonant(1.0)[0])
    res = hardware_passivity(h, T, np.array([[D]]), poles=np.array([P, np.conj(P)]))
    w = res.witness
    assert res.verdict == "not_passive" and w is not None and w.kind == "resonance"
    assert w.power == pytest.approx(c / (4 * T), rel=1e-9)
    N = 4000
    dx = (w.direction[0] * np.exp(1j * w.theta * np.arange(N))).real
    x, y, energy = 0.0, 0j, np.zeros(N)
    e = 0.0
    for k in range(N):
        hx = K0 * x + 2 * (r * y).real
        e += D * dx[k] ** 2 / T + hx * dx[k]
        energy[k] = e
        y = P * y + x
        x += dx[k]
    coeff = 2 * (energy[-1] - 2 * energy[N // 2 - 1]) / N**2
    assert coeff == pytest.approx(w.power, rel=0.02)


def zoh_mass_spring(k: float, m: float):
    w = np.sqrt(k / m)
    c, s = np.cos(w * T), np.sin(w * T)
    p = c + 1j * s

    def h(z: np.ndarray) -> np.ndarray:
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        g = ((z - c) * (1 - c) + s * s) / ((z - p) * (z - np.conj(p)))
        return (k - k * g)[:, None, None]

    return h, p


def test_a_sampled_virtual_mass_on_a_spring_has_a_skewed_residue() -> None:
    k, m = 260.0, 0.4
    h, p = zoh_mass_spring(k, m)
    (cp,) = circle_poles(h, T, np.array([p, np.conj(p)]))
    assert cp.residue[0, 0] == pytest.approx(k * T / (2 * p), rel=1e-9)
    assert not cp.hermitian and cp.skew == pytest.approx(k * T * np.sin(np.angle(p)) / 2, rel=1e-9)
    # the project's law (one master, one node, no ground spring) has the same transfer and residue
    law = virtual_environment([k], [m], [0.0], np.zeros((1, 1)))
    hl, poles, _ = law_position_transfer(law, T)
    z = np.exp(1j * np.array([0.1, 0.7, 2.0]))
    np.testing.assert_allclose(hl(z), h(z), rtol=1e-9)
    (lp,) = circle_poles(hl, T, poles)
    assert lp.residue[0, 0] == pytest.approx(k * T / (2 * p), rel=1e-9)
    res = hardware_passivity(hl, T, np.array([[1.0]]), poles=poles)
    assert res.verdict == "not_passive" and res.margin == -np.inf


@pytest.mark.parametrize(("name", "km"), [("triple-user-ve", 260.0), ("triple-user-ve-b", 3.0)])
def test_the_lossless_virtual_environments_get_a_verdict(name: str, km: float) -> None:
    """Paper 000's virtual object at 1 kHz: every resonance's residue is skewed (not passive), and the
    witness is the Nyquist motion, where the held springs cost ``K_m T / 2`` on undamped masters and the
    node masses do not respond (``G(-1) = 0`` for the ZOH mass above): ``-max(K_m) T / 2 / T^2`` W per
    unit amplitude, confirmed by the fine-step rig (the devices at T/50, the law held)."""
    res = hardware_check(build(load_scenario(name), []), verify=True)
    assert res.verdict == "not_passive", res.detail
    poles = res.extra["circle_poles"]
    assert len(poles) >= 2 and not any(p["hermitian"] for p in poles)
    w = res.witness
    assert w is not None and w.kind == "sinusoid" and w.theta == pytest.approx(np.pi)
    assert w.power == pytest.approx(-km * T / 2 / T**2, rel=1e-9)
    assert w.verified


# ---------------------------------------------------------------------- the resonance witness on the rig
def test_a_negative_lossless_residue_is_confirmed_by_the_fine_step_rig() -> None:
    """A law with an internal undamped oscillator on master 1 of dual-user-peb's masses, its output
    chosen (from the ZOH discretization by hand: ``A_d = expm(a T)``, ``B_d = int expm(a s) ds b``
    and the eigen-decomposition of ``A_d``) so that ``N = -0.05`` N s/m exactly: not passive, the
    ``resonance`` witness ``E(N) = N_res N^2 / (4 T)``, and the fine-step rig (MuJoCo at T/50, the
    law held) measures that coefficient within 2 %."""
    w0, target = 300.0, -0.05
    a = np.array([[0.0, 1.0], [-(w0**2), 0.0]])
    b = np.array([[0.0, 0.0, 0.0], [w0**2, 0.0, 0.0]])
    ad = scipy.linalg.expm(a * T)
    bd = np.linalg.solve(a, (ad - np.eye(2))) @ b[:, 0]
    lam, V = np.linalg.eig(ad)
    i = int(np.argmax(lam.imag))
    p = complex(lam[i])
    g = V[:, i] * (np.linalg.inv(V)[i] @ bd)  # Res_p (zI - A_d)^-1 B_d = g g-row: c . g
    q = -target * (p - 1) * p / T  # Res_p H = -c . g must be T^-1 target (p - 1) p
    c = np.linalg.solve(np.vstack([g.real, g.imag]), np.array([q.real, q.imag]))
    h1 = float((c @ np.linalg.solve(np.eye(2) - ad, bd)).real)
    k0 = abs(h1) + 100.0  # H(1) = k0 - h1 > 0
    osc = Term.state_space([0], [0], a, b, c[None, :], np.zeros((1, 3)), name="oscillator")
    springs = LinearLaw.from_gains([1, 1, 1], kx=-k0 * np.eye(3))
    law = LinearLaw((1, 1, 1), springs.terms + (osc,))
    system = build(load_scenario("dual-user-peb"), [])
    (dev,) = system.devices
    blocks = [DeviceBlock(dev.lin, np.arange(3))]
    h, poles, _ = law_position_transfer(law, T)
    (cp,) = circle_poles(h, T, poles)
    assert cp.z == pytest.approx(p, abs=1e-12)
    assert cp.residue[0, 0] == pytest.approx(target, rel=1e-6) and cp.hermitian and not cp.ok
    res = hardware_condition(law, T, blocks, verify=True)
    assert res.verdict == "not_passive", res.detail
    w = res.witness
    assert w.kind == "resonance" and w.power == pytest.approx(target / (4 * T), rel=1e-6)
    assert w.verified, (w.measured, w.power)
