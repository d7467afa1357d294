"""Result objects shared by every criterion."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

__all__ = ["CriterionResult", "jsonable", "NONFINITE_SUFFIX"]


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


NONFINITE_SUFFIX = "_nonfinite"
"""Key suffix of the entry that says which non-finite numbers a JSON object holds (:func:`jsonable`)."""


def _nonfinite_word(x: float) -> str:
    return "nan" if np.isnan(x) else ("inf" if x > 0 else "-inf")


def _flat_nonfinite(x: Any, out: dict[str, list[int]], counter: list[int]) -> None:
    """Collect the row-major flat indices of non-finite floats in a nested list (by kind)."""
    if isinstance(x, (list, tuple)):
        for v in x:
            _flat_nonfinite(v, out, counter)
        return
    if isinstance(x, (float, np.floating)) and not np.isfinite(float(x)):
        out.setdefault(_nonfinite_word(float(x)), []).append(counter[0])
    if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_)):
        counter[0] += 1


def jsonable(x: Any) -> Any:
    """Recursively convert numpy types, complex numbers and non-finite numbers into JSON-able values.

    One representation of non-finite numbers everywhere: a NaN or infinity is written as ``null``,
    and the enclosing object gains ``"<key>_nonfinite"`` saying what it was: ``"inf"``, ``"-inf"``
    or ``"nan"`` for a number, and for an array ``{"inf": [...], "-inf": [...], "nan": [...]}``
    with the row-major flat indices of the entries (only the kinds present). A number that is
    ``null`` without such an entry is a value that is absent, not infinite.
    """
    if isinstance(x, dict):
        out: dict[str, Any] = {}
        for k, v in x.items():
            key = str(k)
            if isinstance(v, np.ndarray):
                v = v.tolist()
            out[key] = jsonable(v)
            if isinstance(v, (float, np.floating)) and not np.isfinite(float(v)):
                out[key + NONFINITE_SUFFIX] = _nonfinite_word(float(v))
            elif isinstance(v, (list, tuple)):
                where: dict[str, list[int]] = {}
                _flat_nonfinite(v, where, [0])
                if where:
                    out[key + NONFINITE_SUFFIX] = where
        return out
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (complex, np.complexfloating)):
        return jsonable({"re": float(np.real(x)), "im": float(np.imag(x))})
    if isinstance(x, (float, np.floating)):
        xf = float(x)
        return xf if np.isfinite(xf) else None
    return x
