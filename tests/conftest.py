"""Shared, session-wide fixtures: computed once per test session, read by several modules."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import Any

import pytest

# One BLAS thread, as `teleop` itself runs (teleop.cli.main), set before numpy is first imported: every
# product here is small, and idle OpenBLAS workers spin ~0.1 s after each threaded call, which on a
# 2-core machine takes the CPU from the test itself (and from the subprocesses the CLI tests start).
assert "numpy" not in sys.modules, "tests/conftest.py must set the BLAS threads before numpy is imported"
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from teleop.gate import evaluate_gate  # noqa: E402
from teleop.scenario import load_scenario  # noqa: E402
from teleop.system import build_system  # noqa: E402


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


SHARED_FIXTURES = frozenset({"out", "unstable_runs", "resonant_runs", "wall_runs", "cmp"})
"""Module-scoped fixtures that take seconds (the reproduction, the guards' 20 s runs, the comparison):
under pytest-xdist (``--dist loadgroup``) every test that reads one is sent to the same worker, so each
is computed once per session as without xdist; every other test is distributed one by one."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the readers of each :data:`SHARED_FIXTURES` fixture (one xdist group per module and
    fixture; the mark is inert without ``--dist loadgroup``)."""
    for item in items:
        used = sorted(SHARED_FIXTURES.intersection(getattr(item, "fixturenames", ())))
        if used:
            item.add_marker(pytest.mark.xdist_group(f"{item.path.stem}:{used[0]}"))
