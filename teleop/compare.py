"""``teleop compare``: the run-time guards beside the gate's corrected design, on the same unstable designs.

For every case (an unstable design and the corrected design the gate passes) each variant is
simulated over the same duration: the design without a guard, with each guard
(:mod:`teleop.sim.guard`), and the corrected design without a guard, which is also the *ideal*
reference of the transparency cost. Reported per variant:

* ``bounded``: the run completed (no divergence bound crossed);
* ``law_energy_min``: the minimum of the energy observed flowing into the control law (the
  guard's observer; computed the same way, ``-sum U . dx``, for the unguarded variants) and
  ``port_energy_min``, the physical port energy of :mod:`teleop.energy`;
* ``dissipated``: what the guard dissipated (J);
* the transparency cost against the ideal run: the position tracking error between coupled ports
  (:func:`controllers.tracking.desired_position_map`; RMS and peak) and the deviation of the port
  positions and port forces from the ideal run's (RMS and peak, over the steps completed);
* the guard's activity: the fraction of steps in which it acted and its peak added damping (TDPA,
  N s/m) or refused fraction of the force (tank);
* ``assessment``: one sentence that says what the numbers mean, including where a guard only
  hides an instability (it keeps the energy non-negative while the design stays unstable and the
  guard acts in most steps, or while positions drift away).

The gate's decision on each design is reported beside it (:func:`teleop.pipeline.check`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from analysis.results import jsonable
from controllers.tracking import desired_position_map
from teleop.energy import step_work
from teleop.errors import UserError
from teleop.scenario import load_scenario
from teleop.sim import SimResult, Simulation
from teleop.system import build_system

__all__ = ["Case", "CASES", "compare", "format_compare"]

DELAYED_PEB = (
    "controller.Kp=[100.0,100.0,100.0]",
    "controller.Kv=[1.0,1.0,1.0]",
    "controller.Bd=[1.0,1.0,1.0]",
    "controller.delay=0.08",
)
"""PEB on paper 001's masses with a 0.08 s delay, beyond ``T* = 2 (Bd + 1.5 Kv) / Kp = 0.05`` s."""


@dataclass(frozen=True)
class Case:
    """An unstable design and the corrected one.

    Attributes
    ----------
    name
        The case's name (``teleop compare NAME``).
    scenario, overrides
        The unstable design.
    fixed, fixed_overrides
        The corrected design (the gate passes it) and what changes.
    why
        Why the corrected design is corrected, one sentence.
    """

    name: str
    scenario: str
    overrides: tuple[str, ...]
    fixed: str
    fixed_overrides: tuple[str, ...]
    why: str


CASES: tuple[Case, ...] = (
    Case(
        "dual-user-peb-b",
        "dual-user-peb-b",
        (),
        "dual-user-peb",
        (),
        "Table 1 (A): K_pm2 = 5 instead of 100 (passive)",
    ),
    Case(
        "two-handed-3dof",
        "two-handed-3dof",
        (),
        "two-handed-3dof-fixed",
        (),
        "k_psxz = k_vsxz = 0 and 10 N s/m of local damping (damping margin 10 N s/m)",
    ),
    Case(
        "two-handed-3dof-b",
        "two-handed-3dof-b",
        (),
        "two-handed-3dof-fixed",
        (),
        "the corrected design of paper 002 (k_pmyz = 30)",
    ),
    Case(
        "triple-user-ve",
        "triple-user-ve",
        (),
        "triple-user-ve",
        ("controller.bm=[1.0,1.0,1.0]",),
        "1 N s/m of damping in each master's coupling (the gate asks for at least 0.57 at every port)",
    ),
    Case(
        "triple-user-ve-resonant",
        "triple-user-ve",
        ("ports.h1.input.omega=27.06",),
        "triple-user-ve",
        ("controller.bm=[1.0,1.0,1.0]", "ports.h1.input.omega=27.06"),
        "the same damping; user 1's sine at 27.06 rad/s, where the gate finds the sampled damping margin "
        "negative",
    ),
    Case(
        "delayed-peb",
        "dual-user-peb",
        DELAYED_PEB,
        "dual-user-peb",
        (*DELAYED_PEB[:2], "controller.Bd=[3.0,3.0,3.0]", DELAYED_PEB[3]),
        "Bd = 3 N s/m: T* = 2 (Bd + 1.5 Kv) / Kp = 0.09 s > 0.08 s",
    ),
)
"""The bundled comparison: paper 001's non-passive PEB, paper 002's two unstable designs, paper
000's sampled-unstable virtual object at 1 kHz (as scripted, and driven at the frequency where the gate
finds it unstable), and a PEB delayed beyond its critical delay."""

VARIANTS = ("none", "tdpa", "tank", "corrected")

ACTIVE_HIDES = 0.05
"""A guard active in more than this fraction of steps does the work of missing damping: the design
itself is still unstable (the assessment says so)."""


def _law_energy(res: SimResult) -> np.ndarray:
    """``(K + 1,)``: the energy observed flowing into the law, ``-sum U . dx`` (as the guards observe)."""
    ports = np.zeros((len(res.port_sizes), res.position.shape[1]))
    off = np.concatenate([[0], np.cumsum(res.port_sizes)]).astype(int)
    for p in range(len(res.port_sizes)):
        ports[p, off[p] : off[p + 1]] = 1.0
    work = step_work(-res.control, res.position, ports).sum(axis=1)
    return np.concatenate([[0.0], np.cumsum(work)])


def _tracking(res: SimResult, law: Any) -> np.ndarray:
    """``(K + 1,)``: the largest tracking error over the coupled ports at each step."""
    maps = desired_position_map(law, res.port_sizes)
    if not maps:
        return np.zeros(res.position.shape[0])
    return np.max([np.linalg.norm(res.position @ d.T, axis=1) for d in maps.values()], axis=0)


def _rms_peak(x: np.ndarray) -> dict[str, float]:
    x = np.abs(np.asarray(x, dtype=float))
    if not x.size:
        return {"rms": float("nan"), "peak": float("nan")}
    return {"rms": float(np.sqrt(np.mean(x**2))), "peak": float(x.max())}


def _simulate(scenario: str, overrides: Sequence[str], guard: str, duration: float) -> tuple[SimResult, Any]:
    scn = load_scenario(scenario, [*overrides, f'guard={{type="{guard}"}}', f"duration={duration!r}"])
    system = build_system(scn)
    return Simulation(system).run(), system.law


def _variant(res: SimResult, law: Any, ideal: SimResult | None) -> dict[str, Any]:
    track = _tracking(res, law)
    out: dict[str, Any] = {
        "status": res.status,
        "bounded": res.status == "completed",
        "message": res.message,
        "steps": res.steps,
        "law_energy_min": float(_law_energy(res).min()),
        "port_energy_min": float(res.total_energy.min()),
        "tracking_error": _rms_peak(track),
        "dissipated": 0.0,
        "active_fraction": 0.0,
        "damping_peak": 0.0,
        "zeroed_steps": 0,
    }
    if ideal is not None:
        K = min(res.steps, ideal.steps)
        out["position_deviation"] = _rms_peak(
            np.linalg.norm(res.position[: K + 1] - ideal.position[: K + 1], axis=1)
        )
        out["force_deviation"] = _rms_peak(np.linalg.norm(res.force[:K] - ideal.force[:K], axis=1))
    g = res.guard
    if g is not None:
        out.update(
            {
                "law_energy_min": float(g.total_energy.min()),
                "dissipated": float(g.dissipated[-1].sum()),
                "active_fraction": float(g.active.mean()) if g.active.size else 0.0,
                "damping_peak": float(g.damping.max(initial=0.0)),
                "zeroed_steps": g.zeroed,
            }
        )
        if g.level is not None:
            out["level_min"] = float(g.level.min())
    return out


def _assess(v: str, r: dict[str, Any]) -> str:
    if v == "corrected":
        return (
            "the gate's design: bounded without a guard" if r["bounded"] else "the corrected design diverged"
        )
    if v == "none":
        if not r["bounded"]:
            return "diverges"
        if r["law_energy_min"] < -1e-9 or r["port_energy_min"] < -1e-9:
            return "bounded over this run, but the energy goes negative: not passive"
        return "bounded and passive over this run: the instability does not show in it"
    if not r["bounded"]:
        return (
            "passive but not bounded: the guard withholds the coupling and positions drift away"
            if r["law_energy_min"] >= -1e-9
            else "diverges despite the guard"
        )
    if r["active_fraction"] == 0.0:
        return "never acts: nothing to guard in this run (an instability it cannot see stays)"
    if r["active_fraction"] > ACTIVE_HIDES:
        return (
            f"bounded and passive, but active in {100 * r['active_fraction']:.0f} % of steps: it hides the "
            "instability by acting as permanent damping; the design itself is unchanged"
        )
    return "bounded and passive, rarely active"


def compare(
    cases: Sequence[str] | None = None,
    duration: float = 20.0,
    progress: Callable[[int, int, str], None] | None = None,
    gate: bool = True,
) -> dict[str, Any]:
    """Run the comparison (see the module docstring).

    Parameters
    ----------
    cases
        Names from :data:`CASES` (default: all).
    duration
        Simulated time of every run (s).
    progress
        Called ``progress(done, total, what)`` before each run.
    gate
        Also report the gate's decision on each design (the exact analysis: slower).

    Raises
    ------
    UserError
        An unknown case or a non-positive duration.
    """
    known = {c.name: c for c in CASES}
    names = list(cases) if cases else list(known)
    for n in names:
        if n not in known:
            raise UserError(f"compare: unknown case {n!r} (one of {', '.join(known)})")
    if not duration > 0:
        raise UserError("compare: --duration must be > 0")
    tell = progress or (lambda done, total, what: None)
    total, done = len(names) * len(VARIANTS), 0
    out: dict[str, Any] = {"duration": duration, "cases": {}}
    for n in names:
        c = known[n]
        tell(done, total, f"{n}: corrected")
        ideal, ideal_law = _simulate(c.fixed, c.fixed_overrides, "none", duration)
        done += 1
        rows: dict[str, Any] = {}
        for v in VARIANTS:
            if v == "corrected":
                res, law = ideal, ideal_law
            else:
                tell(done, total, f"{n}: {v}")
                res, law = _simulate(c.scenario, c.overrides, v, duration)
                done += 1
            row = _variant(res, law, ideal)
            row["assessment"] = _assess(v, row)
            rows[v] = row
        entry: dict[str, Any] = {
            "scenario": c.scenario,
            "overrides": list(c.overrides),
            "corrected": {"scenario": c.fixed, "overrides": list(c.fixed_overrides), "why": c.why},
            "variants": rows,
        }
        if gate:
            from teleop.pipeline import check

            entry["gate"] = {}
            for key, scn, ov in (
                ("design", c.scenario, c.overrides),
                ("corrected", c.fixed, c.fixed_overrides),
            ):
                chk = check(load_scenario(scn, list(ov)))
                entry["gate"][key] = {"decision": chk.decision, "reason": chk.reason}
        out["cases"][n] = entry
    tell(total, total, "done")
    return jsonable(out)


def _f(x: Any, fmt: str = ".3g") -> str:
    return "-" if x is None else format(x, fmt)


def format_compare(result: dict[str, Any], level: int = 1) -> str:
    """The comparison as Markdown, a table per case (what ``teleop compare`` prints; ``level`` the
    heading level of the title, the cases one below)."""
    h = "#" * level
    lines = [
        f"{h} Run-time guards beside the gate's corrected design ({result['duration']:g} s per run, 1 kHz)"
    ]
    head = (
        "| variant | bounded | law E min (J) | port E min (J) | dissipated (J) | tracking RMS / peak | "
        "position dev. RMS / peak | force dev. RMS / peak (N) | active | peak damping | assessment |"
    )
    for name, c in result["cases"].items():
        lines += ["", f"{h}# {name}: {c['scenario']} {' '.join(c['overrides'])}".rstrip()]
        fix = c["corrected"]
        lines.append(f"corrected: {fix['scenario']} {' '.join(fix['overrides'])} ({fix['why']})")
        if "gate" in c:
            g = c["gate"]
            lines.append(f"gate: design {g['design']['decision']}, corrected {g['corrected']['decision']}")
        lines += ["", head, "|" + "---|" * 11]
        for v, r in c["variants"].items():
            tr, pd, fd = r["tracking_error"], r.get("position_deviation", {}), r.get("force_deviation", {})
            lines.append(
                f"| {v} | {'yes' if r['bounded'] else 'no'} | {_f(r['law_energy_min'])} | "
                f"{_f(r['port_energy_min'])} | {_f(r['dissipated'])} | {_f(tr['rms'])} / {_f(tr['peak'])} | "
                f"{_f(pd.get('rms'))} / {_f(pd.get('peak'))} | {_f(fd.get('rms'))} / {_f(fd.get('peak'))} | "
                f"{100 * r['active_fraction']:.1f} % | {_f(r['damping_peak'])} | {r['assessment']} |"
            )
    return "\n".join(lines)
