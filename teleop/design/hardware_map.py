"""The ``hardware`` basis of a sweep: per cell, whether the continuous devices around the sampled law
are passive at their ports (:func:`teleop.sim.hardware_basis.hardware_check`, the verdict ``teleop
check`` reports as ``hardware``).

A cell's verdict is ``passive``, ``not_passive`` or ``inconclusive`` (a sufficient condition that
fails, or a law outside the model), its margin the damping to spare, ``min over theta of
lambda_min(D_s - Phi(theta))`` (N s/m or N m s/rad; negative: missing, ``-inf`` for a non-symmetric
static coupling, ``NaN`` where the law is outside the model), at ``omega_margin`` (rad/s). A ``dt``
axis maps where the rig stops being passive as the rate drops: Colgate & Schenkel's ``b > K T / 2 +
|B|`` for a wall (docs/hardware-basis.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from teleop.design.maps import MapResult
from teleop.pipeline import build
from teleop.scenario import Scenario, with_overrides

__all__ = ["HARDWARE_VERDICTS", "hardware_map"]

HARDWARE_VERDICTS: tuple[str, str, str] = ("passive", "inconclusive", "not_passive")
"""The verdicts of a ``hardware`` map, from best to worst (:class:`analysis.hardware.HardwareResult`)."""


def hardware_map(
    scn: Scenario,
    axes: Sequence[Any],
    progress: Callable[[int, int], None] | None = None,
) -> MapResult:
    """The ``hardware`` basis map over ``axes`` (:class:`teleop.design.sweep.Axis`): every cell's
    scenario built (devices linearized once) and decided by
    :func:`teleop.sim.hardware_basis.hardware_check` (no witness simulation: as the gate reports it).

    ``terminated_stable`` and ``network_rhp_pole`` do not apply (``False``); ``extra`` holds the
    per-cell ``summary`` lines and ``sufficient_only`` flags.
    """
    from teleop.design.sweep import setting
    from teleop.sim.hardware_basis import hardware_check

    shape = tuple(a.values.size for a in axes)
    cells = int(np.prod(shape))
    verdict = np.empty(shape, dtype=object)
    summary = np.empty(shape, dtype=object)
    margin, omega = np.zeros(shape), np.zeros(shape)
    sufficient = np.zeros(shape, dtype=bool)
    linearized: dict[tuple, Any] = {}
    for i, idx in enumerate(np.ndindex(shape)):
        sets = [setting(a.key, float(a.values[j])) for a, j in zip(axes, idx, strict=True)]
        cell = build(with_overrides(scn, sets), [], linearized)
        hw = hardware_check(cell, verify=False)
        verdict[idx], summary[idx] = hw.verdict, hw.summary()
        margin[idx], omega[idx] = hw.margin, hw.omega_peak
        sufficient[idx] = hw.sufficient_only
        if progress is not None:
            progress(i + 1, cells)
    none = np.zeros(shape, dtype=bool)
    extra = {"basis": "hardware", "summary": summary.astype(str), "sufficient_only": sufficient}
    return MapResult(verdict.astype(str), margin, omega, none, none.copy(), 0, extra)
