"""Figures of a run: the energy through every port and the port positions over time.

Matplotlib is imported when a figure is drawn, never on ``import teleop``.
"""

from __future__ import annotations

from typing import Any

from teleop.sim import SimResult

__all__ = ["plot_refused", "plot_run"]


def _axes(axes: Any) -> tuple[Any, Any, Any]:
    import matplotlib.pyplot as plt  # lazy: plotting is optional

    if axes is None:
        fig, (a_e, a_x) = plt.subplots(1, 2, figsize=(11, 4), layout="constrained")
        return fig, a_e, a_x
    a_e, a_x = axes
    return a_e.figure, a_e, a_x


def plot_refused(scenario: str, reason: str, axes: Any = None) -> Any:
    """The axes of :func:`plot_run`, empty, titled with why the gate refused ``scenario``."""
    fig, a_e, a_x = _axes(axes)
    a_e.set_xlabel("time t (s)")
    a_e.set_ylabel("energy E(t) (J)")
    a_x.set_xlabel("time t (s)")
    a_x.set_ylabel("port position (m or rad)")
    fig.suptitle(f"{scenario}: not simulated, the gate refuses it", fontsize="medium")
    a_e.text(0.5, 0.5, reason, wrap=True, ha="center", va="center", transform=a_e.transAxes, fontsize=8)
    return fig


def plot_run(result: SimResult, axes: Any = None) -> Any:
    """Draw a run as ``teleop reproduce`` draws its passivity observers and positions.

    Parameters
    ----------
    result
        The run.
    axes
        Two matplotlib axes ``(ax_energy, ax_position)``; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
        Left: the energy ``E_k(t) = sum F_k . dx_k`` into the teleoperator through every port and
        their total (J), with ``E = 0`` marked (a passivity observer: a negative total means the
        teleoperator gave out energy). Right: every port DOF's position relative to the operating
        point (m or rad).
    """
    fig, a_e, a_x = _axes(axes)
    for i, name in enumerate(result.port_names):
        a_e.plot(result.time, result.energy[:, i], label=f"port {name}")
    a_e.plot(result.time, result.total_energy, "k", label="total")
    a_e.axhline(0.0, color="k", lw=0.8)
    a_e.set_xlabel("time t (s)")
    a_e.set_ylabel("energy E(t) (J)")
    a_e.set_title(f"{result.scenario}: energy into the teleoperator")
    for k, label in enumerate(result.labels):
        a_x.plot(result.time, result.position[:, k], label=label)
    a_x.set_xlabel("time t (s)")
    a_x.set_ylabel("port position (m or rad)")
    a_x.set_title(f"{result.scenario}: positions ({result.status})")
    for a in (a_e, a_x):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return fig
