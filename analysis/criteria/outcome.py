"""From pole checks and a frequency sweep to one :class:`~analysis.results.CriterionResult`.

Verdict words (``docs/conventions.md``): absolute-stability criteria answer ``"stable"`` (positive damping
margin), ``"marginal"`` (holds with zero margin) or ``"unstable"``; passivity criteria answer
``"passive"`` (``extra["marginal"]`` tells whether the margin is zero) or ``"not_passive"``.

When a pole or residue condition fails, no amount of added damping repairs it (``Z - eps I``
has the same poles and residues), so the margin is ``-inf``; the swept frequency margin is
still reported in ``extra["frequency_margin"]``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from analysis.criteria.frequency_sweep import Sweep
from analysis.criteria.poles import AxisPole, Exact
from analysis.results import CriterionResult

__all__ = ["PoleCheck", "check_poles", "assemble", "not_applicable"]

ResidueTest = Callable[[AxisPole], tuple[bool, float, float, str]]


@dataclass
class PoleCheck:
    """Outcome of the pole conditions.

    Attributes
    ----------
    failed
        ``None``, ``"rhp"`` (right half-plane pole), ``"order"`` (non-simple imaginary-axis pole)
        or ``"residue"`` (residue condition).
    omega
        ``|Im p|`` of the offending pole.
    detail
        Sentence on the failure.
    records
        One dict per imaginary-axis pole tested: ``s``, ``min_eig``, ``hermitian_residual``.
    """

    failed: str | None = None
    omega: float | None = None
    detail: str = ""
    records: list[dict[str, Any]] = field(default_factory=list)


def check_poles(exact: Exact, residue_test: ResidueTest) -> PoleCheck:
    """Right half-plane poles, simplicity on the imaginary axis, and ``residue_test`` at each axis pole.

    Parameters
    ----------
    exact
        Pole information of the network.
    residue_test
        ``pole -> (ok, min_eig, hermitian_residual, reason)``.
    """
    if exact.rhp.size:
        p = complex(exact.rhp[np.argmax(exact.rhp.real)])
        return PoleCheck(
            "rhp", abs(p.imag), f"an entry has a pole in the open right half-plane at s = {p:.6g}"
        )
    for pole in exact.axis:
        bad = np.argwhere(pole.orders >= 2)
        if bad.size:
            i, j = (int(x) for x in bad[0])
            return PoleCheck(
                "order",
                pole.omega,
                f"entry [{i}][{j}] has a pole of order {int(pole.orders[i, j])} at {pole.label}",
            )
    out = PoleCheck()
    for pole in exact.axis:
        if not np.any(pole.orders == 1):
            continue
        ok, lam, herm, why = residue_test(pole)
        out.records.append({"s": pole.label, "min_eig": lam, "hermitian_residual": herm})
        if not ok and out.failed is None:
            out.failed, out.omega, out.detail = "residue", pole.omega, why
    return out


def not_applicable(
    name: str,
    detail: str,
    *,
    failed: str | None = None,
    omega: float | None = None,
    extra: dict[str, Any] | None = None,
) -> CriterionResult:
    """The result of a criterion that does not apply to the network."""
    return CriterionResult(name, False, None, "not_applicable", failed, omega, None, detail, extra or {})


def assemble(
    name: str,
    kind: str,
    labels: dict[str, str],
    poles: PoleCheck | None,
    sweep: Sweep,
    freq_label: str,
    notes: list[str],
    extra: dict[str, Any],
) -> CriterionResult:
    """Combine the pole conditions and the frequency sweep into a result.

    Parameters
    ----------
    name
        Criterion name.
    kind
        ``"stability"`` or ``"passivity"``.
    labels
        Condition names for ``"rhp"``, ``"order"`` and ``"residue"`` failures.
    poles
        Pole conditions (None: no pole information).
    sweep
        The frequency condition.
    freq_label
        Name of the frequency condition that failed (when it did).
    notes
        Sentences appended to the detail.
    extra
        Criterion-specific numbers; ``frequency_margin``, ``marginal``, ``residues`` are added.
    """
    good, bad = ("stable", "unstable") if kind == "stability" else ("passive", "not_passive")
    extra = dict(extra)
    extra["frequency_margin"] = sweep.margin
    extra["frequency_omega"] = sweep.omega
    if poles is not None:
        extra["residues"] = poles.records
    tail = (" " + " ".join(notes)) if notes else ""
    if poles is not None and poles.failed is not None:
        extra["marginal"] = False
        om = None if poles.omega is None else float(poles.omega)
        return CriterionResult(
            name, True, False, bad, labels[poles.failed], om, -np.inf, poles.detail + "." + tail, extra
        )
    if sweep.status == "fails":
        extra["marginal"] = False
        det = f"condition {freq_label} fails at omega = {sweep.omega:.6g} rad/s (value {sweep.margin:.6g})."
        return CriterionResult(
            name, True, False, bad, freq_label, sweep.omega, sweep.margin, det + tail, extra
        )
    marginal = sweep.status == "marginal"
    extra["marginal"] = marginal
    if marginal:
        verdict = "marginal" if kind == "stability" else good
        det = f"holds with zero margin (attained at omega = {sweep.omega:.6g} rad/s)."
        return CriterionResult(name, True, True, verdict, None, sweep.omega, 0.0, det + tail, extra)
    det = f"holds with margin {sweep.margin:.6g} at omega = {sweep.omega:.6g} rad/s."
    return CriterionResult(name, True, True, good, None, sweep.omega, sweep.margin, det + tail, extra)
