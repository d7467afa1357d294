"""Shared, session-wide fixtures: computed once per test session, read by several modules."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from teleop.gate import evaluate_gate
from teleop.scenario import load_scenario
from teleop.system import build_system


@pytest.fixture(scope="session")
def bundled_gate() -> Callable[[str], Any]:
    """``bundled_gate(name)``: the gate report of a bundled scenario as shipped (no overrides).

    Evaluated once per session (:func:`teleop.gate.evaluate_gate` on a freshly built system) and
    shared by the modules that compare against it; a test that simulates builds its own system.
    """
    cache: dict[str, Any] = {}

    def get(name: str) -> Any:
        if name not in cache:
            cache[name] = evaluate_gate(build_system(load_scenario(name)))
        return cache[name]

    return get
