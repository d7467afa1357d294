"""Figures of the design tools: stability maps (computing is in :mod:`teleop.design.maps`).

Matplotlib is imported when a figure is drawn.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from teleop.design.maps import VERDICTS, MapResult

__all__ = ["draw_map", "unit_of"]

_UNITS = {"Kp": "N/m", "Kv": "N s/m", "Bd": "N s/m", "alpha": "-", "delay": "s", "velocity_cutoff": "rad/s"}


def unit_of(key: str) -> str:
    """The unit of a key, from its name (``controller.Kp.1`` -> ``N/m``); ``SI`` when unknown."""
    for part in reversed(key.split(".")):
        if part in _UNITS:
            return _UNITS[part]
    return "SI"


def draw_map(
    name: str,
    axes: Sequence[tuple[str, np.ndarray]],
    res: MapResult,
    nominal: Sequence[float | None],
    ax: Any = None,
) -> Any:
    """Draw a stability map: the damping margin over one or two swept keys, verdict regions outlined.

    Parameters
    ----------
    name
        Scenario name (the title).
    axes
        ``(dotted key, values)`` per swept axis (one or two).
    res
        The map (:func:`teleop.design.maps.stability_map`).
    nominal
        The scenario's own value of each key (marked), or ``None``.
    ax
        A matplotlib axes to draw into; by default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm

    code = np.vectorize({v: i for i, v in enumerate(VERDICTS)}.get)(res.verdict).astype(float)
    margin = np.where(np.isfinite(res.margin), res.margin, np.nan)
    finite = margin[np.isfinite(margin)]
    low = float(min(np.min(finite, initial=0.0), 0.0))
    high = float(max(np.max(finite, initial=0.0), 0.0))
    # each side of zero scaled on its own, so that small positive margins still read as green
    norm = TwoSlopeNorm(vcenter=0.0, vmin=low if low < 0 else -1e-12, vmax=high if high > 0 else 1e-12)
    if ax is None:
        fig, ax = plt.subplots(figsize=(7.5, 5.8), layout="constrained")
    else:
        fig = ax.figure
    x = np.asarray(axes[0][1])
    ax.set_xlabel(f"{axes[0][0]} ({unit_of(axes[0][0])})")
    if len(axes) == 2:
        y = np.asarray(axes[1][1])
        im = ax.pcolormesh(x, y, margin.T, cmap="RdYlGn", norm=norm, shading="nearest")
        for i in range(len(VERDICTS) - 1):  # the boundary of each region (once where two regions meet)
            mask = (code <= i).astype(float)
            if 0 < mask.sum() < mask.size and (i == 0 or np.any(code == i)):
                ax.contour(x, y, mask.T, levels=[0.5], colors="k", linewidths=1.2)
        for i, v in enumerate(VERDICTS):
            ii, jj = np.nonzero(code == i)
            if ii.size:
                k = np.argmin((ii - ii.mean()) ** 2 + (jj - jj.mean()) ** 2)
                ax.text(
                    x[ii[k]],
                    y[jj[k]],
                    v,
                    ha="center",
                    va="center",
                    fontsize=12,
                    weight="bold",
                    bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none"},
                )
        ax.set_ylabel(f"{axes[1][0]} ({unit_of(axes[1][0])})")
        if nominal[0] is not None and nominal[1] is not None:
            ax.plot(
                [nominal[0]], [nominal[1]], marker="*", ms=16, mfc="white", mec="k", ls="", label="nominal"
            )
            ax.legend(loc="upper right")
        bar = fig.colorbar(im, ax=ax, label="damping margin (N s/m)")
        bar.set_ticks(np.unique(np.concatenate([np.linspace(low, 0.0, 5), np.linspace(0.0, high, 3)])))
    else:
        colors = {"stable": "tab:green", "marginal": "tab:olive", "unstable": "tab:red"}
        ax.plot(x, margin, "k-", lw=1.5, label="damping margin")
        ax.axhline(0.0, color="0.3", lw=0.8)
        for i, v in enumerate(VERDICTS):
            sel = code == i
            if sel.any():
                ax.scatter(x[sel], margin[sel], color=colors[v], s=18, zorder=3, label=v)
        if nominal[0] is not None:
            ax.axvline(nominal[0], color="k", ls="--", lw=1, label="nominal")
        ax.set_ylabel("damping margin (N s/m)")
        ax.legend()
    ax.set_title(f"{name}: exact absolute stability ({res.grid_points} frequencies per cell)")
    return fig
