"""Z-width: the stiffest virtual wall a device renders passively at a port, over a range of virtual damping.

The wall is the project's own law (:class:`controllers.linear.LinearLaw`): ``U = -(K x + B v)`` on
every DOF of the port (isotropic), sampled at ``dt`` with the velocity a backward difference of the
sampled positions, optionally filtered (the law's first-order filter, ZOH-exact and one sample behind;
or ``filter_form="backward"``: Brown & Colgate's ``B s / (tau s + 1)`` mapped by the backward difference,
realized as a law term whose zero-order-hold discretization is exactly that map) and delayed by whole
samples. Two bases:

* ``hardware`` -- the continuous device (damping ``D`` from :func:`analysis.linearize.linearize`) around
  the sampled wall: :func:`analysis.hardware.zwidth_kmax` with ``d = lambda_min(D_s)``;
* ``sampled`` -- the device as MuJoCo's integrator steps it (implicit damping, semi-implicit position:
  MuJoCo's own ``mjd_transitionFD`` of the model at ``dt``, :func:`teleop.sim.linear.device_transition`),
  in the simulator's port pairing (force held over a step times the step's displacement):
  ``d(theta) = lambda_min He Z_dev(e^{j theta})``.

Encoder resolution and Coulomb friction add Abbott & Okamura's dither condition. A motor's electrical
time constant (``electrical``, joint ports) puts the wall's torque through the winding's lag: on the
hardware basis the condition of :class:`analysis.hardware.MotorLag` (the lagged torque's mean and the
intersample transient a hand can take), as simulated the mean alone (the simulator applies it held over
the step). The published closed forms are returned beside the map where they apply
(:attr:`ZWidthResult.published`; none with the lag).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from analysis.hardware import (
    MotorLag,
    abbott_okamura_kmax,
    brown_colgate_damping,
    colgate_schenkel_kmax,
    effective_damping,
    sampled_device_term,
    zoh_filter_damping,
    zwidth_kmax,
)
from analysis.linearize import Linearization
from analysis.results import jsonable
from controllers.linear import LinearLaw, Term
from teleop.errors import UserError
from teleop.impedance import linearize_model
from teleop.sim.hardware_basis import law_position_transfer
from teleop.sim.linear import device_transition
from teleop.sim.plan import DevicePlan, SitePlan

__all__ = ["BASES", "FILTER_FORMS", "ZWidthResult", "wall_law", "zwidth", "zwidth_plot"]

BASES = ("hardware", "sampled")
FILTER_FORMS = ("zoh", "backward")
MAX_POINTS = 2000
"""Most values of ``B`` in one map."""


@dataclass(frozen=True)
class ZWidthResult:
    """A Z-width map.

    Attributes
    ----------
    model, port, dt, basis
        What was mapped.
    device_damping
        ``lambda_min`` of the device's symmetric damping at the port (N s/m or N m s/rad).
    device_mass
        ``lambda_max`` of the port inertia (kg or kg m^2), ``None`` where the port does not cover the
        device.
    B, K_max
        The virtual dampings and the largest passive stiffness at each (``NaN``: none is passive).
    sufficient_only
        Hardware basis at a port that does not cover the device: ``K_max`` is a lower bound.
    options
        ``delay`` (samples), ``filter_hz``, ``filter_form``, ``quantization``, ``coulomb``,
        ``electrical`` (s);
        ``device_stiffness_bound`` (hardware: ``K >= -lambda_min(K_d)`` where the device's own stiffness
        at the operating point is negative) and ``device_floor`` (sampled: ``{value, theta}``, the
        smallest ``lambda_min He Z_dev`` over frequency; negative where the simulated device alone is
        not discrete-passive).
    published
        Closed forms over the same ``B`` (``NaN`` where a form gives no passive ``K``), by name, where
        they apply: ``colgate_schenkel``, ``abbott_okamura`` (at ``B = 0``), ``brown_colgate``
        (backward-difference filter), ``zoh_filter`` (the project's filter, derived), ``implicit_euler``
        (the sampled basis of a 1-DOF damped mass, derived).
    """

    model: str
    port: str
    dt: float
    basis: str
    device_damping: float
    device_mass: float | None
    B: np.ndarray
    K_max: np.ndarray
    sufficient_only: bool
    options: dict[str, Any] = field(default_factory=dict)
    published: dict[str, np.ndarray] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """``{"port", "dt", "basis", "device_damping", "B", "K_max", ...}`` (``K_max`` ``null`` where no
        ``K`` is passive)."""
        kmax = [None if not np.isfinite(k) else float(k) for k in self.K_max]
        inf = [i for i, k in enumerate(self.K_max) if np.isinf(k)]  # no K bound at all: project convention
        pub = {k: [None if not np.isfinite(x) else float(x) for x in v] for k, v in self.published.items()}
        return {
            "model": self.model,
            "port": self.port,
            "dt": self.dt,
            "basis": self.basis,
            "device_damping": self.device_damping,
            "device_mass": self.device_mass,
            "B": [float(b) for b in self.B],
            "K_max": kmax,
            **({"K_max_nonfinite": {"inf": inf}} if inf else {}),
            "sufficient_only": self.sufficient_only,
            **jsonable(self.options),
            "published": pub,
        }


def _backward_filter_term(dt: float, tau: float, m: int, b_gain: float) -> Term:
    """``-B s / (tau s + 1)`` on the velocity with ``s -> (1 - z^-1) / T`` (Brown & Colgate), written as a
    law term whose ZOH discretization is exactly ``(1 - a) / (1 - a z^-1)``, ``a = tau / (T + tau)``,
    on the sampled velocity: ``A_d = a`` (``A = ln a / T``), ``B_d = 1``, ``C = -B (1 - a) a``,
    ``D = -B (1 - a)``."""
    a = tau / (dt + tau)
    ac = np.log(a) / dt
    bc = ac / (a - 1.0)  # B_d = (e^{A T} - 1) / A * B_c = 1
    eye = np.eye(m)
    zeros = np.zeros((m, m))
    bmat = np.hstack([zeros, bc * eye, zeros])
    dmat = np.hstack([zeros, -b_gain * (1 - a) * eye, zeros])
    return Term.state_space(
        (0,), (0,), ac * eye, bmat, -b_gain * (1 - a) * a * eye, dmat, name="filtered damper"
    )


def wall_law(
    m: int,
    K: float,
    B: float,
    dt: float,
    *,
    delay: int = 0,
    filter_hz: float | None = None,
    filter_form: str = "zoh",
) -> LinearLaw:
    """The isotropic virtual wall ``U = -(K x + B v) I`` on an ``m``-DOF port, as a project law."""
    eye = np.eye(m)
    if filter_hz is None or filter_form == "zoh":
        cutoff = None if filter_hz is None else 2 * np.pi * float(filter_hz)
        term = Term.static((0,), (0,), kx=-K * eye, kv=-B * eye, delay=delay * dt, name="wall")
        return LinearLaw((m,), (term,), velocity_cutoff=cutoff)
    tau = 1.0 / (2 * np.pi * float(filter_hz))
    spring = Term.static((0,), (0,), kx=-K * eye, delay=delay * dt, name="spring")
    damper = _with_delay(_backward_filter_term(dt, tau, m, B), delay * dt)
    return LinearLaw((m,), (spring, damper))


def _with_delay(t: Term, delay: float) -> Term:
    """``t`` with another delay (s)."""
    return Term(t.dst, t.src, t.a, t.b, t.c, t.d, delay, t.name)


def _parse_checks(dt: float, delay: int, filter_hz: float | None, quantization, coulomb, basis, form) -> None:
    if not (np.isfinite(dt) and dt > 0):
        raise UserError(f"--dt must be a positive number of seconds, got {dt:g}")
    if delay < 0:
        raise UserError(f"--delay must be a whole number of samples >= 0, got {delay}")
    if filter_hz is not None and not (np.isfinite(filter_hz) and filter_hz > 0):
        raise UserError(f"--filter must be a positive cutoff in Hz, got {filter_hz:g}")
    if (quantization is None) != (coulomb is None):
        raise UserError("--quantization and --coulomb go together (Abbott & Okamura's dither condition)")
    if quantization is not None and not (np.isfinite(quantization) and quantization > 0):
        raise UserError(f"--quantization must be a positive resolution, got {quantization:g}")
    if coulomb is not None and not (np.isfinite(coulomb) and coulomb >= 0):
        raise UserError(f"--coulomb must be a friction force >= 0, got {coulomb:g}")
    if basis not in BASES:
        raise UserError(f"--basis must be one of {', '.join(BASES)}, got {basis!r}")
    if form not in FILTER_FORMS:
        raise UserError(f"--filter-form must be one of {', '.join(FILTER_FORMS)}, got {form!r}")


def _sampled_device(lin: Linearization, dt: float):
    """``theta -> lambda_min He Z_dev(e^{j theta})`` of the device as MuJoCo steps it at ``dt``."""
    model = copy.copy(lin.model)
    model.opt.timestep = dt
    nv = model.nv
    sites = []
    jp = np.zeros((lin.ports[0].size, nv))
    data = mujoco.MjData(model)
    data.qpos[:] = lin.qpos
    mujoco.mj_forward(model, data)
    port = lin.ports[0]
    if port.kind == "joint":
        for i, j in enumerate(port.targets):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
            jp[i, int(model.jnt_dofadr[jid])] = 1.0
    else:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, port.targets[0])
        sites.append(SitePlan(sid, tuple(port.axes), slice(0, 0), slice(0, 0), slice(0, 0), slice(0, 0)))
        jac = np.zeros((3, nv))
        mujoco.mj_jacSite(model, data, jac, None, sid)
        jp = jac[list(port.axes)]
    plan = DevicePlan(
        "device",
        model,
        np.asarray(lin.qpos, dtype=float),
        np.asarray(lin.ctrl, dtype=float),
        np.asarray(lin.act, dtype=float),
        slice(0, 0),
        slice(0, 0),
        slice(0, 0),
        tuple(sites),
    )
    tr = device_transition(plan)
    nx = tr.A.shape[0]
    P = np.zeros((jp.shape[0], nx))
    P[:, :nv] = jp
    bport = tr.B @ jp.T

    def device(theta: np.ndarray) -> np.ndarray:
        he = sampled_device_term(tr.A, bport, P, dt, np.maximum(theta, 1e-6))
        return np.linalg.eigvalsh(he)[:, 0]

    return device


def zwidth(
    model: str,
    port: str,
    dt: float,
    *,
    b_range: tuple[float, float, int] | None = None,
    delay: int = 0,
    filter_hz: float | None = None,
    filter_form: str = "zoh",
    quantization: float | None = None,
    coulomb: float | None = None,
    basis: str = "hardware",
    qpos: Any = None,
    lin: Linearization | None = None,
    electrical: float | None = None,
) -> ZWidthResult:
    """The Z-width map of ``model`` at ``port`` (see the module docstring).

    Parameters
    ----------
    model, port
        MJCF file and one declared port (or joint).
    dt
        Sample period (s).
    b_range
        ``(lo, hi, n)`` of the virtual damping (default ``0 .. 2 b`` with 21 points, ``b`` the device's).
    delay, filter_hz, filter_form, quantization, coulomb, basis
        The wall and the device (see the module docstring).
    qpos
        Operating point (as :func:`analysis.linearize.linearize`).
    lin
        A linearization already made (skips loading).
    electrical
        The motor's electrical time constant ``L / R`` at a joint port (s), or ``None``.

    Raises
    ------
    UserError
        Bad options, a model that does not load, more than one port.
    """
    dt = float(dt)
    _parse_checks(dt, int(delay), filter_hz, quantization, coulomb, basis, filter_form)
    lin = lin if lin is not None else linearize_model(model, [port], qpos=qpos)
    if len(lin.ports) != 1:
        raise UserError("zwidth maps one port at a time")
    lag = 0.0 if electrical is None else float(electrical)
    if not (np.isfinite(lag) and lag >= 0):
        raise UserError(f"--electrical must be a time constant >= 0 s, got {lag:g}")
    if lag > 0 and lin.ports[0].kind != "joint":
        raise UserError(
            f"--electrical: port {lin.ports[0].name!r} is a site port; the lag acts on motor joints, "
            "map a joint port"
        )
    m = lin.ports[0].size
    exact = lin.form == "rigid"
    k_min = 0.0
    if exact:
        dmat, mass = lin.port_B, float(np.linalg.eigvalsh((lin.port_M + lin.port_M.T) / 2)[-1])
        k_min = max(0.0, -float(np.linalg.eigvalsh((lin.port_K + lin.port_K.T) / 2)[0]))
    else:
        dmat, mass = effective_damping(lin.B, lin.jacobian), None
    b = float(np.linalg.eigvalsh((dmat + dmat.T) / 2)[0])
    if b_range is None:
        hi = 2 * b if b > 0 else 1.0
        b_range = (0.0, hi, 21)
    lo, hi, n = b_range
    if not (np.isfinite(lo) and np.isfinite(hi) and hi >= lo):
        raise UserError(f"--B {lo:g}:{hi:g}:{n}: need finite lo <= hi")
    if not 1 <= int(n) <= MAX_POINTS:
        raise UserError(f"--B: the number of points must be 1..{MAX_POINTS}, got {n}")
    bs = np.linspace(lo, hi, int(n)) if int(n) > 1 else np.array([float(lo)])
    hk, _, delays = law_position_transfer(
        wall_law(1, 1.0, 0.0, dt, delay=delay, filter_hz=filter_hz, filter_form=filter_form), dt
    )
    hb, _, _ = law_position_transfer(
        wall_law(1, 0.0, 1.0, dt, delay=delay, filter_hz=filter_hz, filter_form=filter_form), dt
    )
    motor = MotorLag.of(lag, dt, 1)
    if motor is not None and basis == "sampled":  # the simulator holds the lagged torque's mean
        hk, hb = motor.mean(hk), motor.mean(hb)
    if basis == "hardware":

        def device(theta: np.ndarray) -> np.ndarray:
            return np.full(np.shape(theta), b)

    else:
        device = _sampled_device(lin, dt)
    dither = None if quantization is None else (float(coulomb), float(quantization))
    floor = None
    if basis == "hardware":
        kmax = zwidth_kmax(device, hk, hb, dt, bs, dither=dither, max_delay=delays, k_min=k_min, lag=lag)
    else:  # the device's own spring is in Z_dev here (explicit: -K_d T / 2 at low frequency)
        kmax = zwidth_kmax(device, hk, hb, dt, bs, dither=dither, max_delay=delays)
        th = np.pi * np.logspace(-5, 0, 200)
        dv = device(th)
        floor = (float(dv.min()), float(th[np.argmin(dv)]))
    published: dict[str, np.ndarray] = {}
    plain = delay == 0 and filter_hz is None and motor is None
    if basis == "hardware" and plain:
        published["colgate_schenkel"] = colgate_schenkel_kmax(b, bs, dt)
        if dither is not None:
            ao = np.where(bs == 0.0, abbott_okamura_kmax(b, dt, float(coulomb), float(quantization)), np.nan)
            published["abbott_okamura"] = ao
    if basis == "hardware" and delay == 0 and filter_hz is not None and motor is None:
        if filter_form == "backward":
            tau = 1.0 / (2 * np.pi * filter_hz)
            need = np.array([brown_colgate_damping(0.0, x, dt, tau) for x in bs])
            published["brown_colgate"] = np.where(b >= need, 2 * (b - need) / dt, np.nan)
        else:
            wc = 2 * np.pi * filter_hz
            need = np.array([zoh_filter_damping(0.0, x, dt, wc) for x in bs])
            published["zoh_filter"] = np.where(b >= need, 2 * (b - need) / dt, np.nan)
    if basis == "sampled" and plain and m == 1 and exact:
        mm = float(lin.port_M[0, 0])
        k = 2 / dt * np.minimum(b + bs, b + 2 * mm / dt - bs)
        published["implicit_euler"] = np.where(k >= 0, k, np.nan)
    options = {
        "device_stiffness_bound": k_min if basis == "hardware" else None,
        "device_floor": None if floor is None else {"value": floor[0], "theta": floor[1]},
        "delay": int(delay),
        "filter_hz": filter_hz,
        "filter_form": filter_form if filter_hz is not None else None,
        "quantization": quantization,
        "coulomb": coulomb,
        "electrical": electrical,
    }
    return ZWidthResult(
        str(model),
        lin.ports[0].name,
        dt,
        basis,
        b,
        mass,
        bs,
        kmax,
        basis == "hardware" and not exact,
        options,
        published,
    )


_LABELS = {
    "colgate_schenkel": "Colgate & Schenkel: 2 (b - |B|) / T",
    "abbott_okamura": "Abbott & Okamura: min(2b/T, 2 f_c / Delta)",
    "brown_colgate": "Brown & Colgate (backward-difference filter)",
    "zoh_filter": "ZOH filter of the law (derived)",
    "implicit_euler": "implicit Euler mass (derived)",
}


def zwidth_plot(result: ZWidthResult, path: str | Path, fmt: str = "png") -> None:
    """Draw ``K_max(B)`` with the closed forms that apply into an image file, off screen."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(result.B, result.K_max, "o-", ms=3, label=f"{result.basis} basis (exact sweep)")
    for key, vals in result.published.items():
        style = "s" if key == "abbott_okamura" else "--"
        ax.plot(result.B, vals, style, label=_LABELS.get(key, key))
    ax.set_xlabel("virtual damping B")
    ax.set_ylabel("largest passive stiffness K_max")
    ax.set_title(f"Z-width of {Path(result.model).name} at port {result.port}, T = {result.dt:g} s")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def format_table(result: ZWidthResult) -> str:
    """The map as text."""
    lines = [
        f"Z-width of {result.model} at port {result.port}: dt = {result.dt:g} s, basis {result.basis}",
        f"  device damping {result.device_damping:.6g}"
        + (f", inertia {result.device_mass:.6g}" if result.device_mass is not None else "")
        + (" (ports do not cover the device: K_max is a lower bound)" if result.sufficient_only else ""),
        *(
            [f"  through the motor's electrical lag t_e = {result.options['electrical']:g} s"]
            if result.options.get("electrical")
            else []
        ),
        f"  {'B':>12}  {'K_max':>12}" + "".join(f"  {k:>16}" for k in result.published),
    ]
    for i, bv in enumerate(result.B):
        row = [result.K_max[i]] + [v[i] for v in result.published.values()]
        cells = "".join(f"  {('-' if not np.isfinite(x) else f'{x:.6g}'):>16}" for x in row[1:])
        k = row[0]
        lines.append(f"  {bv:>12.6g}  {('-' if not np.isfinite(k) else f'{k:.6g}'):>12}" + cells)
    return "\n".join(lines)
