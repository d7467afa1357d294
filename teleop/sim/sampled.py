"""The sampled-data teleoperator exactly as simulated: its discrete n-port, verdicts and witnesses.

The n-port
----------
:func:`sampled_nport` compiles the scenario's loop with every termination replaced by a force
source (the ports open to the outside), linearizes that plan's step
(:meth:`teleop.sim.linear.LinearStep.port_admittance`: the plan's fused map composed with MuJoCo's
``mjd_transitionFD``) and reads it as the discrete admittance ``Y_d(z)`` from the force held over
step ``k`` to ``v[k] = dx[k] / dt`` (the pairing whose product the energy observers sum). A
termination closes a port as ``F = F* - T_d(z) v`` with ``T_d`` its realization in the simulator
(:meth:`teleop.terminations.Termination.sampled_impedance`), so the terminated run is the feedback
loop of ``Y_d`` and the ``T_d`` (checked in the tests against the terminated plan), and
:func:`analysis.sampled.sampled_analysis` decides discrete passivity and absolute stability over
every discrete-passive termination. Every termination type the simulator accepts is discrete-passive
on a joint port (tests/test_sampled.py); on a site port the feedthrough acts on the previous step's
velocity (``d / z``, not discrete-passive) and the scenario's own loop is what covers it.

One caveat of the composition: a law with a force channel reads, in the terminated plan, the force
known before the step (``F* - c zeta - k0 x - d V_k``, without the mass-like ``L a``), not the held
port force; for such a law with mass-like or implicit feedthrough terminations the own-loop check
(:func:`own_loop_radius`) is the binding one for the scenario's terminations.

Witnesses
---------
An ``unstable`` sampled verdict comes with terminations the simulator accepts: per port DOF a
mass, a damper and a spring (``msd``, each ``>= 0``, a force source when all are zero), found by
maximizing the spectral radius of the closed loop of ``Y_d`` with their ``T_d`` (from force sources,
the scenario's own masses and from the exact test's critical frequency), then verified by a second
route: the scenario variant with those terminations (``--set`` lines) compiled into its own plan and
linearized (:class:`teleop.sim.linear.LinearStep`), and optionally simulated
(:func:`simulate_witness`: the growth rate of the run against ``log(rho) / dt``; a witness that
grows too slowly for that, by :func:`simulate_mode`: a run started on its growing mode).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import scipy.linalg

from analysis.exact import ExactResult
from analysis.results import jsonable
from analysis.sampled import DiscreteNPort, SampledAnalysis, sampled_analysis, sampled_exact
from analysis.witness import Witness
from teleop.errors import UserError
from teleop.scenario import with_overrides
from teleop.sim.linear import DeviceTransition, LinearStep
from teleop.sim.loop import Simulation
from teleop.sim.plan import StepPlan, block_matrix, compile_plan
from teleop.system import System, build_system
from teleop.terminations import Termination

__all__ = [
    "RHO_TOL",
    "HIDDEN_TOL",
    "SampledWitness",
    "SampledVerdict",
    "force_source_system",
    "sampled_nport",
    "closed_loop",
    "own_loop_radius",
    "find_witness",
    "verify_witness",
    "simulate_witness",
    "simulate_mode",
    "start_on_state",
    "growing_mode",
    "sampled_verdict",
    "msd_sets",
    "NPortVerdict",
    "nport_exact",
    "nport_verdict",
]

RHO_TOL = 1e-9
"""A closed-loop eigenvalue counts as outside the unit circle when ``|z| > 1 + RHO_TOL``."""

_HIDDEN_TOL = 1e-7
"""Modes the ports do not see count as growing only beyond this (their ``|z| = 1`` modes carry the
rounding of ``mjd_transitionFD``)."""

HIDDEN_TOL = _HIDDEN_TOL
"""The same, public: the gain map applies it as the gate does."""

_LOG_FLOOR = -7.0
"""Search parameters below this (log10 of the scale) are zero: the element is absent."""


def force_source_system(system: System) -> System:
    """``system`` with every port's termination a force source (the teleoperator alone)."""
    scn = system.scenario
    ports = {
        k: dataclasses.replace(p, termination=Termination.force_source(p.dof)) for k, p in scn.ports.items()
    }
    return dataclasses.replace(system, scenario=dataclasses.replace(scn, ports=ports))


def _port_kinds(system: System) -> list[bool]:
    """Per scenario port: ``True`` when it is a joint port (its feedthrough is integrated implicitly)."""
    kinds: dict[str, bool] = {}
    for dev in system.devices:
        for name, port in zip(dev.port_names, dev.lin.ports, strict=True):
            kinds[name] = port.kind == "joint"
    return [kinds[p] for p in system.port_names]


def sampled_nport(
    system: System, *, minimal: bool = True, transitions: Sequence[DeviceTransition] | None = None
) -> DiscreteNPort:
    """The sampled teleoperator admittance ``Y_d(z)`` of ``system`` as simulated (module docstring).

    ``transitions``: the devices' linearized steps when the caller has them for the same devices,
    ``dt`` and terminations (:class:`teleop.sim.linear.LinearStep`; a sweep of controller gains)."""
    return _admittance(LinearStep(compile_plan(force_source_system(system)), transitions), system, minimal)


def _admittance(step: LinearStep, system: System, minimal: bool) -> DiscreteNPort:
    """:func:`sampled_nport` of the force-source plan's linear step ``step``."""
    a, b, c, d = step.port_admittance()
    return DiscreteNPort.from_statespace(
        a,
        b,
        c,
        d,
        system.scenario.dt,
        form="admittance",
        ports=system.port_sizes,
        names=system.port_names,
        minimal=minimal,
    )


def closed_loop(net: DiscreteNPort, terms: list[tuple[np.ndarray, ...]]) -> np.ndarray:
    """The step matrix of ``Y_d`` closed by discrete impedances ``terms`` (``(a, b, c, d)`` per port,
    block-diagonal): ``F = -T_d v``, state ``[x; xi]``."""
    at, bt, ct, dt_ = (block_matrix([t[i] for t in terms]) for i in range(4))  # the witness search's hot path
    a, b, c, d = net.a, net.b, net.c, net.d
    k = np.linalg.inv(np.eye(net.n) + d @ dt_)
    vx, vxi = k @ c, -k @ d @ ct  # v = vx x + vxi xi
    fx, fxi = -dt_ @ vx, -ct - dt_ @ vxi  # F = fx x + fxi xi
    top = np.hstack([a + b @ fx, b @ fxi])
    bottom = np.hstack([bt @ vx, at + bt @ vxi])
    return np.vstack([top, bottom])


def _rho(mat: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(mat)))) if mat.size else 0.0


def own_loop_radius(plan: StepPlan) -> float:
    """Spectral radius of the scenario's own terminated loop (its plan linearized)."""
    return _rho(LinearStep(plan).matrix())


# ---------------------------------------------------------------------- witnesses
def msd_sets(system: System, values: dict[str, tuple[list[float], list[float], list[float]]]) -> list[str]:
    """``--set`` lines giving each port in ``values`` an ``msd`` termination (``m``, ``b``, ``k`` per DOF)."""
    out = []
    for name, (m, b, k) in values.items():
        if not (any(m) or any(b) or any(k)):
            out.append(f'ports.{name}.termination={{type = "force_source"}}')
            continue
        out.append(
            f'ports.{name}.termination={{type = "msd", m = {json.dumps(list(m))}, '
            f"b = {json.dumps(list(b))}, k = {json.dumps(list(k))}}}"
        )
    return out


@dataclass
class SampledWitness:
    """Passive terminations the simulator accepts that destabilize the sampled loop.

    Attributes
    ----------
    terminations
        Per port: ``(m, b, k)`` lists, one value per DOF (kg or kg m^2, N s/m or N m s/rad, N/m or
        N m/rad); all zero is a force source.
    sets
        The same as ``--set`` lines (:func:`msd_sets`).
    rho
        Spectral radius of ``Y_d`` closed by them (the search's model).
    rho_plan
        The same from the scenario variant's own compiled plan (second route), once verified.
    z
        The dominant closed-loop eigenvalue (from the variant's plan).
    verified
        ``rho_plan > 1 + RHO_TOL`` and within ``1e-6`` (relative) of ``rho``.
    simulated
        :func:`simulate_witness`'s result when run, else ``None``.
    """

    terminations: dict[str, tuple[list[float], list[float], list[float]]]
    sets: list[str]
    rho: float
    rho_plan: float | None = None
    z: complex | None = None
    verified: bool = False
    simulated: dict[str, Any] | None = None

    @property
    def growth_per_step(self) -> float:
        """``log(rho)`` (1/sample)."""
        return math.log(self.rho_plan if self.rho_plan is not None else self.rho)

    def to_json(self) -> dict[str, Any]:
        z = self.z
        return jsonable(
            {
                "terminations": {
                    k: {"type": "msd", "m": m, "b": b, "k": kk} for k, (m, b, kk) in self.terminations.items()
                },
                "sets": self.sets,
                "rho": self.rho,
                "rho_plan": self.rho_plan,
                "z": None if z is None else [z.real, z.imag],
                "theta": None if z is None else abs(math.atan2(z.imag, z.real)),
                "verified": self.verified,
                "simulated": self.simulated,
            }
        )


class _Family:
    """``msd`` terminations on every port DOF from a parameter vector (log10 of multiples of scales)."""

    def __init__(self, system: System, net: DiscreteNPort) -> None:
        self.system, self.net = system, net
        self.dt = net.dt
        self.joint = _port_kinds(system)
        self.sizes = system.port_sizes
        n = net.n
        # the device's apparent port mass at the Nyquist rate: D = dt / M for a free mass
        diag = np.abs(np.diag(net.d))
        self.mass = np.where(diag > 0, self.dt / np.maximum(diag, 1e-300), 1.0)
        self.mass = np.where(np.isfinite(self.mass), self.mass, 1.0)
        self.n = n
        # a site port cannot carry a mass: its m parameters stay absent
        self.site = np.concatenate([[not j] * m for j, m in zip(self.joint, self.sizes, strict=True)])

    def values(self, p: np.ndarray) -> np.ndarray:
        """``(3, n)``: ``m, b, k`` per DOF."""
        p = np.asarray(p, float).reshape(3, self.n)
        scale = np.vstack([self.mass, self.mass / self.dt, self.mass / self.dt**2])
        v = np.where(p < _LOG_FLOOR, 0.0, scale * 10.0 ** np.clip(p, -12.0, 6.0))
        v[0, self.site] = 0.0
        return v

    def terms(self, v: np.ndarray) -> list[tuple[np.ndarray, ...]]:
        out = []
        off = 0
        for m, joint in zip(self.sizes, self.joint, strict=True):
            sl = slice(off, off + m)
            t = Termination.from_rlk("msd", np.diag(v[1, sl]), np.diag(v[0, sl]), np.diag(v[2, sl]))
            out.append(t.sampled_impedance(self.dt, implicit=joint))
            off += m
        return out

    def rho(self, p: np.ndarray) -> float:
        return _rho(closed_loop(self.net, self.terms(self.values(p))))

    def as_dict(self, v: np.ndarray) -> dict[str, tuple[list[float], list[float], list[float]]]:
        out = {}
        off = 0
        for name, m in zip(self.system.port_names, self.sizes, strict=True):
            sl = slice(off, off + m)
            out[name] = tuple([float(f"{x:.6g}") for x in v[i, sl]] for i in range(3))  # type: ignore[assignment]
            off += m
        return out


def _msd_of_entry(num: np.ndarray, den: np.ndarray, s0: complex) -> tuple[float, float, float]:
    """``(L, R, K)`` of ``T(s) = L s + R + K / s`` matching ``num / den`` at ``s0`` (its value and slope
    there: exact for an entry of that form), each clipped at 0."""
    f = lambda s: np.polyval(num, s) / np.polyval(den, s)  # noqa: E731
    h = 1e-6 * max(1.0, abs(s0))
    v, dv = f(s0), (f(s0 + h) - f(s0 - h)) / (2 * h)
    # T = L s + R + K/s: T' = L - K/s^2 and s T = L s^2 + R s + K
    rows = np.array([[s0, 1.0, 1.0 / s0], [1.0, 0.0, -1.0 / s0**2]], dtype=complex)
    rhs = np.array([v, dv])
    real = np.vstack([rows.real, rows.imag])
    lk = np.linalg.lstsq(real, np.concatenate([rhs.real, rhs.imag]), rcond=None)[0]
    return tuple(float(max(x, 0.0)) for x in lk)  # type: ignore[return-value]


def _witness_start(fam: _Family, witness: Witness, cayley: bool) -> np.ndarray | None:
    """Search parameters near a witness of the exact test (continuous-domain terminations read as a
    mass, damper and spring per DOF; a Cayley-domain one mapped by ``k = 2 K' / T``, ``m = T L' / 2``)."""
    vals = np.zeros((3, fam.n))
    s0 = complex(witness.pole)
    if s0 == 0:
        return None
    off = 0
    for block, m in zip(witness.terminations, fam.sizes, strict=True):
        for i in range(m):
            e = block[i][i]
            L, R, K = _msd_of_entry(np.asarray(e["num"], float), np.asarray(e["den"], float), s0)
            if cayley:
                L, K = fam.dt * L / 2.0, 2.0 * K / fam.dt
            vals[:, off + i] = (L, R, K)
        off += m
    scale = np.vstack([fam.mass, fam.mass / fam.dt, fam.mass / fam.dt**2])
    with np.errstate(divide="ignore"):
        p = np.where(vals > 0, np.log10(np.maximum(vals, 1e-300) / scale), _LOG_FLOOR - 1.0)
    return np.clip(p, _LOG_FLOOR - 1.0, 6.0).ravel()


def find_witness(
    system: System,
    net: DiscreteNPort,
    *,
    starts: int = 3,
    seed: int = 0,
    hints: Sequence[tuple[Witness, bool]] = (),
) -> SampledWitness | None:
    """The most destabilizing ``msd`` terminations found (module docstring), ``None`` when every
    start stays inside the unit circle. ``hints``: witnesses of the exact test to start from, each with
    whether it is in the Cayley domain. The candidates (force sources, light hands, the hints and
    ``4 * starts`` random points) are evaluated once; Nelder-Mead refines the ``starts`` best."""
    fam = _Family(system, net)
    n = net.n
    floor = np.full((3, n), _LOG_FLOOR - 1.0)
    cands = [floor.ravel()]  # force sources
    for w, cay in hints:
        if w is not None and w.verified:
            p0 = _witness_start(fam, w, cay)
            if p0 is not None:
                cands.append(p0)
    rng = np.random.default_rng(seed)
    for level in (-3.0, -1.0, 0.0):
        p = floor.copy()
        p[0] = level  # a light hand
        cands.append(p.ravel())
    for _ in range(starts * 4):
        cands.append(rng.uniform(-6.0, 1.0, size=3 * n))
    # every start evaluated once; the search refines the `starts` best (distinct) of them
    r_start = np.array([fam.rho(p0) for p0 in cands])
    order = np.argsort(-r_start, kind="stable")[:starts]
    import scipy.optimize  # here: scipy.optimize (and the scipy.sparse it loads) costs every command 0.2 s

    best_p, best = None, -np.inf
    for i in order:
        p0, r0 = cands[i], float(r_start[i])
        res = scipy.optimize.minimize(
            lambda p: -fam.rho(p),
            p0,
            method="Nelder-Mead",
            options={"maxfev": 150 * n, "xatol": 1e-3, "fatol": 1e-12},
        )
        p, r = (res.x, -res.fun) if -res.fun > r0 else (p0, r0)
        if r > best:
            best_p, best = p, r
    if best_p is None or best <= 1.0 + RHO_TOL:
        return None
    # simplest form: drop every element whose removal keeps 99 % of the growth
    p = np.asarray(best_p, float).copy()
    for i in np.argsort(p):
        if p[i] < _LOG_FLOOR:
            continue
        trial = p.copy()
        trial[i] = _LOG_FLOOR - 1.0
        r = fam.rho(trial)
        if r - 1.0 >= 0.99 * (best - 1.0):
            p = trial
    best_p = p
    vals = fam.values(best_p)
    # round to 6 significant digits (what the --set lines carry) and recompute
    d = fam.as_dict(vals)
    vals = np.hstack([np.array(d[k]) for k in system.port_names])
    rho = _rho(closed_loop(net, fam.terms(vals)))
    if rho <= 1.0 + RHO_TOL:
        return None
    return SampledWitness(d, msd_sets(system, d), rho)


def verify_witness(system: System, w: SampledWitness) -> SampledWitness:
    """Second route: the scenario variant with ``w``'s terminations compiled and linearized on its own."""
    variant = build_system(with_overrides(system.scenario, w.sets))
    mat = LinearStep(compile_plan(variant)).matrix()
    ev = np.linalg.eigvals(mat)
    i = int(np.argmax(np.abs(ev)))
    rho_plan = float(abs(ev[i]))
    ok = rho_plan > 1.0 + RHO_TOL and abs(rho_plan - w.rho) <= 1e-6 * w.rho
    return dataclasses.replace(w, rho_plan=rho_plan, z=complex(ev[i]), verified=bool(ok))


def simulate_witness(
    system: System, w: SampledWitness, *, amplitude: float = 1e-6, max_steps: int = 500_000
) -> dict[str, Any]:
    """Run the scenario variant with ``w``'s terminations and fit the growth of ``max |v|`` per step
    against ``log(rho)``.

    Every port is driven by a tiny two-tone force (``amplitude`` at 1 rad/s and at ``0.37 pi / dt``),
    which excites every mode and keeps the free (rigid-body) modes' velocities bounded; the run lasts
    until the growing mode has risen by ``1e6`` (at most ``max_steps``); the rate is fitted to the
    envelope (running maximum over a period of the mode) over the last 60 % of the decades it rose.

    Returns
    -------
    dict
        ``predicted`` and ``measured`` (1/s), ``relative_error``, ``steps``, ``status``, ``detail``.
    """
    rate = w.growth_per_step  # per step
    steps = int(min(max_steps, math.ceil(math.log(1e6) / rate) + 400))
    dt = system.scenario.dt
    sets = list(w.sets)
    for name, m in zip(system.port_names, system.port_sizes, strict=True):
        amps = json.dumps([[amplitude] * m, [amplitude] * m])
        omegas = json.dumps([1.0, 0.37 * math.pi / dt])
        sets.append(f'ports.{name}.input={{type = "multisine", amplitudes = {amps}, omegas = {omegas}}}')
    sets += [f"duration={steps * dt!r}", "bounds.max_abs_position=1e9", "bounds.max_abs_energy=1e30"]
    res = Simulation(build_system(with_overrides(system.scenario, sets))).run()
    x = np.abs(res.velocity[: res.steps + 1]).max(axis=1)
    k = np.arange(x.size)
    theta = abs(math.atan2(w.z.imag, w.z.real)) if w.z is not None else 0.0
    win = int(min(5000, max(2, math.ceil(2 * math.pi / theta) + 1))) if theta > 1e-9 else 2
    env = np.maximum.accumulate(x) if win >= x.size else _running_max(x, win)
    logs = np.log(np.maximum(env, 1e-300))
    start = min(2 * win, x.size - 1)
    lo = logs[-1] - 0.6 * (logs[-1] - logs[start])
    use = (logs >= lo) & (k >= start)
    out: dict[str, Any] = {"predicted": rate / dt, "steps": int(res.steps), "status": res.status}
    if np.count_nonzero(use) < 10 or logs[-1] - logs[start] < math.log(1e3):
        return out | {"measured": None, "relative_error": None, "detail": "the run did not grow by 1e3"}
    measured = float(np.polyfit(k[use], logs[use], 1)[0])
    err = measured / rate - 1.0
    return out | {
        "measured": measured / dt,
        "relative_error": err,
        "detail": (
            f"simulated {res.steps} steps with the witness terminations: growth {measured / dt:.5g} 1/s, "
            f"predicted log(rho)/dt = {rate / dt:.5g} 1/s ({100 * err:+.2f} %)"
        ),
    }


def growing_mode(lin: LinearStep, amplitude: float = 1e-6) -> tuple[complex, np.ndarray, np.ndarray]:
    """``(z, l, s0)``: the dominant eigenvalue of ``lin``'s step, its left eigenvector and a real start
    on its right eigenvector (phase-aligned real part, largest entry ``amplitude``; delay registers
    zero, as a run starts them)."""
    lam, left, right = scipy.linalg.eig(lin.matrix(), left=True, right=True)
    i = int(np.argmax(np.abs(lam)))
    r = right[:, i] * np.exp(-1j * np.angle(right[np.argmax(np.abs(right[:, i])), i]))
    s0 = amplitude * r.real / np.abs(r.real).max()
    for reg in lin.registers:
        s0[reg] = 0.0
    return complex(lam[i]), left[:, i], s0


def start_on_state(sim: Simulation, lin: LinearStep, s0: np.ndarray) -> None:
    """Start ``sim`` at the deviation ``s0`` from rest in the coordinates of ``lin``
    (:class:`teleop.sim.linear.LinearStep` of ``sim.plan``): its law, termination and ring states
    into the first row, each device's ``dq, qvel, act`` into its MuJoCo state (``mj_integratePos``
    from the operating point) and the row's positions and velocities; the exogenous input zero. Delay
    registers (older rows) start at zero, as every run does."""
    plan, W = sim.plan, sim.history
    s0 = np.asarray(s0, dtype=float)
    if s0.shape != (lin.dim,):
        raise UserError(f"start_on_state: a state of {lin.dim} entries is needed, got {s0.shape}")
    datas = []
    for dv, sl in zip(plan.devices, lin.devices, strict=True):
        model, data = sim.device_data(dv.name)
        nv = model.nv
        q = np.array(dv.qpos, dtype=float)
        mujoco.mj_integratePos(model, q, s0[sl.start : sl.start + nv], 1.0)
        data.qpos[:], data.qvel[:] = q, s0[sl.start + nv : sl.start + 2 * nv]
        if model.na:
            data.act[:] = np.asarray(dv.act, dtype=float) + s0[sl.start + 2 * nv : sl.stop]
        mujoco.mj_forward(model, data)
        datas.append(data)
    W[0] = plan.initial_row(datas)
    W[0, : plan.columns.R] = s0[: plan.columns.R]
    W[:, plan.columns.input] = 0.0


def simulate_mode(
    system: System,
    w: SampledWitness,
    *,
    growth: float = 0.01,
    amplitude: float = 1e-6,
    min_steps: int = 200,
    max_steps: int = 200_000,
    samples: int = 201,
) -> dict[str, Any]:
    """Run the scenario variant with ``w``'s terminations started on its growing mode and fit the rate.

    For a witness too slow to grow by ``1e3`` in an affordable run (:func:`simulate_witness`): the
    variant's plan is linearized (:class:`teleop.sim.linear.LinearStep`); its dominant eigenvector
    ``r`` (phase-aligned, real part, scaled to ``amplitude`` in its largest entry) is written into the
    run's first row and the devices' MuJoCo state (delay registers, which a run starts at zero, are
    left at zero), the exogenous input is zero, and MuJoCo steps the plan for as many steps as the
    mode needs to grow by ``growth`` (``min_steps`` .. ``max_steps``). The amplitude of the mode in the
    simulated state is read through the left eigenvector ``l`` (``|l^H s[k]|``, which the other modes
    and the complex conjugate do not enter) at ``samples`` steps, and its logarithm fitted by a line.
    In the linear regime the run follows the linear step to about ``1e-12`` of the amplitude, so a 1 %
    growth measures the rate to far below 1 %.

    Returns
    -------
    dict
        ``predicted`` and ``measured`` (1/s), ``relative_error``, ``steps``, ``growth`` (the mode's
        amplitude ratio over the run, simulated), ``fit_residual`` (largest deviation of
        ``log |l^H s|`` from the line), ``detail``.
    """
    dt = system.scenario.dt
    rate = w.growth_per_step
    if not rate > 0:
        raise UserError("simulate_mode: the witness does not grow (spectral radius <= 1)")
    steps = int(min(max_steps, max(min_steps, math.ceil(math.log1p(growth) / rate))))
    variant = build_system(with_overrides(system.scenario, [*w.sets, f"duration={steps * dt!r}"]))
    sim = Simulation(variant, stream=False)
    plan, W = sim.plan, sim.history
    lin = LinearStep(plan)
    z, left, s0 = growing_mode(lin, amplitude)
    start_on_state(sim, lin, s0)
    done = sim.advance(0, steps)
    ks = np.unique(np.linspace(0, done, samples).astype(int))
    amp = np.array([abs(np.conj(left) @ lin.state(W, int(k))) for k in ks])
    logs = np.log(np.maximum(amp, 1e-300))
    fit = np.polyfit(ks, logs, 1)
    measured = float(fit[0])
    resid = float(np.abs(logs - np.polyval(fit, ks)).max())
    err = measured / rate - 1.0
    return {
        "predicted": rate / dt,
        "measured": measured / dt,
        "relative_error": err,
        "steps": int(done),
        "growth": float(amp[-1] / amp[0]),
        "fit_residual": resid,
        "detail": (
            f"simulated {done} steps started on the growing mode (|z| = {abs(z):.12g}) with the witness "
            f"terminations: its amplitude grew by {amp[-1] / amp[0]:.9g}, rate {measured / dt:.6g} 1/s, "
            f"predicted log(rho)/dt = {rate / dt:.6g} 1/s ({100 * err:+.4f} %)"
        ),
    }


def _running_max(x: np.ndarray, win: int) -> np.ndarray:
    """``max(x[i - win + 1 : i + 1])`` for every ``i``."""
    from numpy.lib.stride_tricks import sliding_window_view

    pad = np.concatenate([np.full(win - 1, x[0]), x])
    return sliding_window_view(pad, win).max(axis=1)


# ---------------------------------------------------------------------- the verdict
@dataclass
class SampledVerdict:
    """The ``sampled`` basis verdict of a scenario as simulated at its ``dt``.

    Attributes
    ----------
    analysis
        Discrete passivity and absolute stability of ``Y_d`` (:class:`analysis.sampled.SampledAnalysis`).
    own_rho
        Spectral radius of the scenario's own terminated loop.
    hidden_rho
        Spectral radius of the modes of the force-source plan that the ports neither drive nor see
        (``0`` when there are none).
    witness
        For ``unstable``: simulator terminations with a verified growing mode.
    verdict
        ``stable``, ``marginal``, ``unstable`` or ``inconclusive``.
    detail
        One sentence.
    """

    analysis: SampledAnalysis
    own_rho: float
    hidden_rho: float
    witness: SampledWitness | None
    verdict: str
    detail: str
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return self.analysis.network.dt

    @property
    def damping_margin(self) -> float:
        return self.analysis.damping_margin

    @property
    def theta_peak(self) -> float:
        return self.analysis.theta_peak

    def to_json(self) -> dict[str, Any]:
        out = self.analysis.to_json()
        out.update(
            {
                "verdict": self.verdict,
                "detail": self.detail,
                "own_spectral_radius": self.own_rho,
                "hidden_spectral_radius": self.hidden_rho,
                "witness": None if self.witness is None else self.witness.to_json(),
                **self.extra,
            }
        )
        return jsonable(out)


@dataclass(frozen=True, eq=False)
class NPortVerdict:
    """The part of the sampled verdict that the terminations do not change (the n-port's).

    Attributes
    ----------
    net
        ``Y_d`` (minimal realization).
    analysis
        Its discrete verdicts (impedance form when it exists).
    hidden_rho
        Spectral radius of the modes the ports neither drive nor see when it exceeds the rest's
        (else 0).
    """

    net: DiscreteNPort
    analysis: SampledAnalysis
    hidden_rho: float


def _nport_forms(
    system: System, transitions: Sequence[DeviceTransition] | None = None
) -> tuple[DiscreteNPort, DiscreteNPort, float, tuple[DeviceTransition, ...]]:
    """``Y_d`` (minimal), the form it is analysed in (impedance when it exists), the hidden modes'
    spectral radius (:class:`NPortVerdict`) and the devices' linearized steps used."""
    step = LinearStep(compile_plan(force_source_system(system)), transitions)
    full = _admittance(step, system, False)
    net = DiscreteNPort.from_statespace(
        full.a, full.b, full.c, full.d, full.dt, ports=full.ports, names=full.names
    )
    try:
        form = net.impedance()
    except UserError:
        form = net
    rho_full, rho_min = _rho(full.a), _rho(net.a)
    return net, form, rho_full if rho_full > rho_min + _HIDDEN_TOL else 0.0, step.transitions


def nport_verdict(system: System) -> NPortVerdict:
    """Discrete passivity and absolute stability of ``system``'s sampled n-port (module docstring)."""
    net, form, hidden, _ = _nport_forms(system)
    try:
        ana = sampled_analysis(form)
    except np.linalg.LinAlgError as exc:  # never an internal error for a user's design
        raise UserError(
            f"the sampled n-port test of this design ({net.a.shape[0]} states at dt = {net.dt:g} s) "
            f"failed numerically ({exc}); shorten the delay or raise dt to shrink the sampled model"
        ) from exc
    return NPortVerdict(net, ana, hidden)


def nport_exact(
    system: System, transitions: Sequence[DeviceTransition] | None = None
) -> tuple[ExactResult, float, tuple[DeviceTransition, ...]]:
    """The part of :func:`nport_verdict` a gain map shows, computed alone: the exact result of the
    sampled n-port (:func:`analysis.sampled.sampled_exact` with ``margin_only``: no witness search,
    so a negative margin is ``inconclusive``, never ``unstable``, and no mu peak; the same margin,
    ``omega_margin`` and terminated verdict) and the hidden modes' spectral radius. No passivity
    test, no published criterion. ``transitions``: as :func:`sampled_nport` (reused along a sweep
    of controller gains); returned third, the devices' linearized steps used."""
    _, form, hidden, used = _nport_forms(system, transitions)
    return sampled_exact(form, margin_only=True), hidden, used


def sampled_verdict(
    system: System,
    plan: StepPlan | None = None,
    *,
    nport: NPortVerdict | None = None,
    search: bool = True,
    continuous: Witness | None = None,
    starts: int = 3,
) -> SampledVerdict:
    """Discrete absolute stability of ``system`` as simulated, with a simulator witness when unstable.

    ``plan``: the scenario's own compiled plan, and ``nport``: :func:`nport_verdict` of ``system``,
    if the caller has them. The verdict is the exact test's on ``Y_d``
    (:func:`analysis.sampled.sampled_analysis`), made ``unstable`` also when the scenario's own loop
    or a mode the ports do not see grows; ``unstable`` comes with the most destabilizing ``msd``
    terminations found (``search``), verified on the variant's own plan, or with the scenario's
    own terminations when no such family is found. ``continuous``: the continuous basis witness, if
    any (a start of the search: at low frequency the sampled loop follows the continuous one).
    ``starts``: how many of the search's candidates are refined (:func:`find_witness`).
    """
    nport = nport if nport is not None else nport_verdict(system)
    ana, net, hidden = nport.analysis, nport.net, nport.hidden_rho
    own = own_loop_radius(plan if plan is not None else compile_plan(system))
    verdict, detail = ana.verdict, f"Cayley image s' = (z - 1)/(z + 1): {ana.exact.detail}"
    grows = own > 1 + RHO_TOL or hidden > 1 + _HIDDEN_TOL
    witness = None
    if search and (verdict in ("unstable", "inconclusive") or grows):
        hints = [(ana.witness, True)] + ([(continuous, False)] if continuous is not None else [])
        witness = find_witness(system, net, hints=hints, starts=starts)
        if witness is not None:
            witness = verify_witness(system, witness)
    extra: dict[str, Any] = {}
    if grows:
        verdict = "unstable"
        why = (
            f"the scenario's own terminated loop grows (max |z| = {own:.9g})"
            if own > 1 + RHO_TOL
            else f"a mode the ports do not see grows (max |z| = {hidden:.9g})"
        )
        detail = why if ana.verdict == "unstable" else f"{why}; the n-port test alone: {detail}"
    if verdict == "unstable" and (witness is None or not witness.verified):
        extra["witness_note"] = (
            "no mass/damper/spring termination family with a verified growing mode was found; the exact "
            "test's witness (Cayley domain) is reported"
            if ana.verdict == "unstable"
            else "the scenario's own terminations are the witness"
        )
    return SampledVerdict(ana, own, hidden, witness, verdict, detail, extra)
