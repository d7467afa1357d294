"""Result objects shared by every criterion."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["CriterionResult", "jsonable"]


@dataclass
class CriterionResult:
    """Outcome of one stability or passivity criterion.

    Attributes
    ----------
    name
        Criterion name (``"llewellyn"``, ``"raisbeck"``, ...).
    applicable
        Whether the criterion applies to this network (port count, symmetrization, ...).
    holds
        ``True`` / ``False`` when applicable, ``None`` when not.
    verdict
        Short word: ``"stable"``, ``"marginal"``, ``"unstable"``, ``"passive"``,
        ``"not_passive"``, ``"not_applicable"``, ``"inconclusive"``.
    failed
        The condition that failed (e.g. ``"(16e)"``, ``"residue at s=0 not PSD"``), or ``None``.
    omega
        Frequency (rad/s) where the condition fails, or where the margin is attained.
    margin
        Signed margin of the deciding condition (its minimum over frequency), or ``None``.
    detail
        One human-readable sentence.
    extra
        Criterion-specific numbers (JSON-able).
    """

    name: str
    applicable: bool
    holds: bool | None
    verdict: str
    failed: str | None = None
    omega: float | None = None
    margin: float | None = None
    detail: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        state = "n/a" if not self.applicable else ("holds" if self.holds else "fails")
        return f"<CriterionResult {self.name}: {self.verdict} ({state}) {self.detail}>"

    def to_json(self) -> dict[str, Any]:
        """JSON-able dict (numpy scalars and arrays converted)."""
        return jsonable(asdict(self))


def jsonable(x: Any) -> Any:
    """Recursively convert numpy types, complex numbers and infinities into JSON-able values."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (complex, np.complexfloating)):
        return {"re": jsonable(float(np.real(x))), "im": jsonable(float(np.imag(x)))}
    if isinstance(x, (float, np.floating)):
        xf = float(x)
        if np.isnan(xf):
            return None
        if np.isinf(xf):
            return "inf" if xf > 0 else "-inf"
        return xf
    return x
