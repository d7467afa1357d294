"""The summary of a run: energies, peak forces, tracking errors, the gate, timing; JSON and a table.

Tracking errors follow :func:`controllers.tracking.desired_position_map`. The extremes are those over
every step (:class:`teleop.sim.stream.RunStats`: reduced as a streamed run went, else from the arrays).

Files are written through :mod:`teleop.outputs`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from analysis.results import jsonable
from controllers.linear import LinearLaw
from teleop.sim import SimResult
from teleop.sim.guard import GuardLog
from teleop.sim.hardware import actuator_summary
from teleop.sim.stream import RunStats

__all__ = ["summarize", "guard_summary", "format_summary"]


def summarize(result: SimResult, law: LinearLaw, gate: Any = None) -> dict[str, Any]:
    """The summary of a run as a JSON-able dict.

    Parameters
    ----------
    result
        The run.
    law
        The scenario's control law (for the coupled ports' tracking errors).
    gate
        The gate's report (``decision``, ``verdict``, ``reason``), or ``None`` when it was not run.
    """
    st = result.stats
    if st is None:  # every step in the arrays
        st = RunStats.of(law, result.port_sizes, result.position, result.force, result.control, result.energy)
    dt = result.dt
    ports: dict[str, Any] = {}
    for i, name in enumerate(result.port_names):
        ports[name] = {
            "energy_final": float(st.energy_final[i]),
            "energy_min": float(st.energy_min[i]),
            "t_energy_min": float(int(st.k_energy_min[i]) * dt),
            "peak_force": float(st.peak_force[i]),
            "peak_control": float(st.peak_control[i]),
        }
    for i in st.maps:
        ports[result.port_names[i]].update(
            {"max_position_error": st.error_max[i], "t_max_position_error": float(st.k_error_max[i] * dt)}
        )
    errors = [p["max_position_error"] for p in ports.values() if "max_position_error" in p]
    out: dict[str, Any] = {
        "scenario": result.scenario,
        "status": result.status,
        "partial": result.partial,
        "diverged": result.diverged,
        "message": result.message,
        "stop_time": result.stop_time,
        "dt": result.dt,
        "steps": result.steps,
        "n_steps": result.n_steps,
        "simulated_time": result.steps * result.dt,
        "wall_time": result.wall_time,
        "realtime_factor": result.realtime_factor,
        "energy": {
            "final": st.total_final,
            "min": st.total_min,
            "t_min": float(st.k_total_min * dt),
            "peak": st.total_peak,
        },
        "ports": ports,
        "max_position_error": max(errors) if errors else None,
        "gate": None,
        "notes": list(result.notes),
    }
    if result.actuators:
        out["actuators"] = actuator_summary(
            result.actuators,
            result.dt,
            np.abs(result.actuator_demand).max(axis=0, initial=0.0),
            np.abs(result.actuator_torque).max(axis=0, initial=0.0),
            result.actuator_peak,
            result.actuator_continuous,
            result.saturated_steps,
        )
    if gate is not None:
        out["gate"] = {"decision": gate.decision, "verdict": gate.verdict, "reason": gate.reason}
    if result.guard is not None:
        out["guard"] = guard_summary(result.guard, result.port_names)
    if result.wave is not None:
        out["guard"] = wave_summary(result)
    return jsonable(out)


def wave_summary(result: SimResult) -> dict[str, Any]:
    """What the wave channels did (:class:`teleop.sim.wave.WaveLog`): per robot pair the channel
    energy (what the couplings put into the line), the energy stored in transit at the end and its
    minimum, the waves' sent and received energies and ``sent - received - stored``; and the law's
    observed energy ``-sum U . dx`` (the other guards' observer; the waves do not act on it)."""
    w = result.wave
    law = np.zeros(0)
    if result.stride == 1:  # every step kept (a streamed run keeps one sample in ``stride``)
        dx = np.diff(result.position, axis=0)
        law = np.concatenate([[0.0], np.cumsum(-(result.control * dx).sum(axis=1))])
    return {
        "type": "wave",
        "form": "wave",
        "impedance": w.impedance,
        "observed_energy_min": float(law.min()) if law.size else None,
        "observed_energy_final": float(law[-1]) if law.size else None,
        "dissipated": 0.0,
        "active_fraction": 1.0,
        "damping_peak": 0.0,
        "zeroed_steps": 0,
        "channels": {
            name: {
                "energy": float(w.energy[-1, c]),
                "stored": float(w.stored[-1, c]),
                "stored_min": float(w.stored[:, c].min()),
                "sent": float(w.sent[c]),
                "received": float(w.received[c]),
                "balance": float(w.balance[c]),
            }
            for c, name in enumerate(w.channels)
        },
    }


def guard_summary(log: GuardLog, port_names: Sequence[str]) -> dict[str, Any]:
    """What a run-time guard did (:class:`teleop.sim.guard.GuardLog`): the law's observed energy,
    the energy the guard dissipated, its activity and its largest added damping (TDPA) or refused
    fraction of the force (tank), per port and in total (the keys of
    :meth:`teleop.sim.guard.Guard.stats`, which the batch reports)."""
    tot = log.total_energy
    ports = {
        name: {
            "observed_energy_final": float(log.energy[-1, i]),
            "observed_energy_min": float(log.energy[:, i].min()),
            "dissipated": float(log.dissipated[-1, i]),
            "damping_peak": float(log.damping[:, i].max(initial=0.0)),
        }
        for i, name in enumerate(port_names)
    }
    if log.levels is not None:
        for i, name in enumerate(port_names):
            ports[name]["level_min"] = float(log.levels[:, i].min())
            ports[name]["level_final"] = float(log.levels[-1, i])
    out: dict[str, Any] = {
        "type": log.type,
        "form": log.form,
        "observed_energy_min": float(tot.min()),
        "observed_energy_final": float(tot[-1]),
        "dissipated": float(log.dissipated[-1].sum()),
        "active_fraction": float(log.active.mean()) if log.active.size else 0.0,
        "damping_peak": float(log.damping.max(initial=0.0)),
        "refused_peak": float(np.abs(log.refused).max(initial=0.0)),
        "zeroed_steps": log.zeroed,
        "ports": ports,
    }
    if log.level is not None:
        out["level_min"] = float(log.level.min())
        out["level_final"] = float(log.level[-1])
    if log.channel_names:
        out["channels"] = {
            name: {"sent": float(log.sent[c]), "received": float(log.received[c])}
            for c, name in enumerate(log.channel_names)
        }
    return out


def format_value(x: Any, fmt: str = ".4g") -> str:
    """``x`` formatted with ``fmt``, or ``-`` when it is missing."""
    return "-" if x is None else format(x, fmt)


def format_summary(s: dict[str, Any]) -> str:
    """A short table of a summary (from :func:`summarize`) for the terminal."""
    rtf = s["realtime_factor"]
    lines = [
        f"scenario  {s['scenario']}: {s['status']}, {s['steps']} of {s['n_steps']} steps "
        f"({s['simulated_time']:.6g} s simulated in {s['wall_time']:.3g} s, "
        f"{format_value(rtf, '.3g') if isinstance(rtf, float) else rtf}x real time)",
    ]
    if s["message"]:
        lines.append(f"          {s['message']}")
    if s["gate"]:
        g = s["gate"]
        lines.append(f"gate      {g['decision']} ({g['verdict']})")
    head = ("E final", "E min", "t(E min)", "|F| peak", "|U| peak", "err max")
    units = ("J", "J", "s", "N or N m", "N or N m", "m or rad")
    lines.append(f"{'port':<12}" + "".join(f"{h:>{10 if h == 't(E min)' else 12}}" for h in head))
    lines.append(f"{'':<12}" + "".join(f"{u:>{10 if i == 2 else 12}}" for i, u in enumerate(units)))
    for name, p in s["ports"].items():
        lines.append(
            f"{name:<12}{format_value(p['energy_final']):>12}{format_value(p['energy_min']):>12}{format_value(p['t_energy_min']):>10}"
            f"{format_value(p['peak_force']):>12}{format_value(p['peak_control']):>12}{format_value(p.get('max_position_error')):>12}"
        )
    e = s["energy"]
    lines.append(
        f"{'total':<12}{format_value(e['final']):>12}{format_value(e['min']):>12}{format_value(e['t_min']):>10}"
    )
    acts = s.get("actuators") or {}
    if acts:
        lines.append(f"{'actuator':<12}{'demand pk':>12}{'applied pk':>12}{'limit':>10}{'saturated':>12}")
        lines.append(f"{'':<12}{'N m or N':>12}{'N m or N':>12}{'':>10}{'s':>12}")
        for name, a in acts.items():
            lines.append(
                f"{name:<12}{format_value(a['peak_demand']):>12}{format_value(a['peak_torque']):>12}"
                f"{format_value(a['limit']):>10}{format_value(a['time_saturated']):>12}"
            )
    g = s.get("guard")
    if g and g["type"] == "wave":
        ch = g["channels"]
        lines.append(
            f"guard     wave (b = {format_value(g['impedance'])}): {len(ch)} channels, stored at the end "
            f"{format_value(sum(c['stored'] for c in ch.values()))} J, balance sent - received - stored "
            f"{format_value(max(abs(c['balance']) for c in ch.values()), '.2g')} J, law's observed energy "
            f"min {format_value(g['observed_energy_min'])} J"
        )
    elif g:
        what = "peak damping" if g["type"] == "tdpa" else "largest refused fraction"
        lines.append(
            f"guard     {g['type']}: active in {100 * g['active_fraction']:.3g} % of steps, "
            f"dissipated {format_value(g['dissipated'])} J, law's observed energy min "
            f"{format_value(g['observed_energy_min'])} J, {what} {format_value(g['damping_peak'])}"
            + (
                f", {'budget' if g['type'] == 'tdpa' else 'tank'} min {format_value(g['level_min'])} J"
                if "level_min" in g
                else ""
            )
            + (f"; {g['form']} form" if g.get("form") else "")
        )
    return "\n".join(lines)
