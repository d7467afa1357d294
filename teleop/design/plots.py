"""Pictures of the design computations (matplotlib, drawn to files; the computing is elsewhere).

:func:`sweep_plot` draws a :class:`teleop.design.sweep.SweepResult` (python-control's
``*_response`` / ``*_plot`` split: :func:`teleop.design.sweep.sweep` computes, this draws).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from teleop.design.sweep import SweepResult, unit_of

__all__ = ["sweep_figure", "sweep_plot", "round_ticks"]


def round_ticks(low: float, high: float) -> np.ndarray:
    """Colour-bar ticks at round values (1, 2, 2.5, 5 times a power of ten) on each side of zero."""
    from matplotlib.ticker import MaxNLocator

    ticks = [0.0]
    for end, count in ((low, 4), (high, 3)):
        if end != 0:
            lo, hi = min(end, 0.0), max(end, 0.0)
            side = MaxNLocator(nbins=count, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
            ticks += [t for t in side if lo <= t <= hi]
    return np.unique(np.round(ticks, 12))


def sweep_plot(result: SweepResult, path: str | Path, fmt: str = "png") -> None:
    """Draw a stability map (:func:`sweep_figure`) into an image file, off screen.

    Parameters
    ----------
    result
        The map (:func:`teleop.design.sweep.sweep`), one or two axes.
    path
        The file to write.
    fmt
        Its image format (``png``, ``pdf``, ``svg``, ...).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = sweep_figure(result)
    fig.savefig(path, dpi=110, format=fmt)
    plt.close(fig)


def sweep_figure(result: SweepResult) -> Any:
    """A stability map as a figure: the damping margin over one or two keys, the verdicts' regions and
    their boundaries, and the scenario's nominal point.

    Parameters
    ----------
    result
        The map (:func:`teleop.design.sweep.sweep`), one or two axes.

    Returns
    -------
    matplotlib.figure.Figure
    """
    name, axes, res, nominal = result.scenario, result.axes, result.map, result.nominal
    verdicts = result.verdicts  # the basis's verdicts, best first
    label = "damping to spare (N s/m)" if result.basis == "hardware" else "damping margin (N s/m)"
    if not 1 <= len(axes) <= 2:
        raise ValueError("a map of one or two axes can be drawn")
    import matplotlib.pyplot as plt
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.ticker import FormatStrFormatter

    code = np.vectorize({v: i for i, v in enumerate(verdicts)}.get)(res.verdict).astype(float)
    margin = np.where(np.isfinite(res.margin), res.margin, np.nan)
    finite = margin[np.isfinite(margin)]
    low = float(min(np.min(finite, initial=0.0), 0.0))
    high = float(max(np.max(finite, initial=0.0), 0.0))
    # each side of zero scaled on its own, so that small positive margins still read as green
    norm = TwoSlopeNorm(vcenter=0.0, vmin=low if low < 0 else -1e-12, vmax=high if high > 0 else 1e-12)
    fig, ax = plt.subplots(figsize=(7.5, 5.8))
    x = axes[0].values
    ax.set_xlabel(f"{axes[0].key} ({unit_of(axes[0].key)})")
    if len(axes) == 2:
        y = axes[1].values
        im = ax.pcolormesh(x, y, margin.T, cmap="RdYlGn", norm=norm, shading="nearest")
        for i in range(len(verdicts) - 1):  # the boundary of each region (once where two regions meet)
            mask = (code <= i).astype(float)
            if 0 < mask.sum() < mask.size and (i == 0 or np.any(code == i)):
                ax.contour(x, y, mask.T, levels=[0.5], colors="k", linewidths=1.2)
        for i, v in enumerate(verdicts):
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
        ax.set_ylabel(f"{axes[1].key} ({unit_of(axes[1].key)})")
        if nominal[0] is not None and nominal[1] is not None:
            ax.plot(
                [nominal[0]], [nominal[1]], marker="*", ms=16, mfc="white", mec="k", ls="", label="nominal"
            )
            ax.legend(loc="upper right")
        bar = fig.colorbar(im, ax=ax, label=label)
        bar.set_ticks(round_ticks(low, high))
        bar.ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
    else:
        colors = dict(zip(verdicts, ("tab:green", "tab:olive", "tab:red"), strict=True))
        ax.plot(x, margin, "k-", lw=1.5, label=label.split(" (")[0])
        ax.axhline(0.0, color="0.3", lw=0.8)
        for i, v in enumerate(verdicts):
            sel = code == i
            if sel.any():
                ax.scatter(x[sel], margin[sel], color=colors[v], s=18, zorder=3, label=v)
        if nominal[0] is not None:
            ax.axvline(nominal[0], color="k", ls="--", lw=1, label="nominal")
        ax.set_ylabel(label)
        ax.legend()
    if result.basis == "hardware":
        ax.set_title(f"{name}: hardware-basis passivity")
    elif result.basis == "sampled":
        where = f", up to {res.grid_points} frequencies per cell" if res.grid_points else ""
        ax.set_title(f"{name}: exact absolute stability as sampled{where}")
    else:
        ax.set_title(f"{name}: exact absolute stability ({res.grid_points} frequencies per cell)")
    fig.tight_layout()
    return fig
