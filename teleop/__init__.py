"""teleop: multilateral haptic teleoperation simulated in MuJoCo, gated by an exact n-port analysis.

The Python interface (the command line ``teleop`` does the same and prints it)::

    import teleop
    sc = teleop.load("dual-user-peb", **{"controller.Kp": [5, 100, 5]})  # bundled name or TOML path
    rep = teleop.check(sc)        # the gate: .decision, .verdict, .damping_margin (N s/m), .passive
    res = teleop.simulate(sc, duration=2.0)   # .t (s), .position/.velocity/.force/.energy by port
    z = teleop.linearize(sc)      # the closed-loop teleoperator, an analysis.NPort (impedance)

Names are imported on first use: ``import teleop`` loads neither MuJoCo nor SciPy nor matplotlib.
Every error the project raises on purpose is a :class:`TeleopError`; bad input is a
:class:`UserError`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from analysis.lazy import lazy_exports as _lazy_exports

__all__ = [
    "Check",
    "SweepResult",
    "RunResult",
    "Scenario",
    "TeleopError",
    "UserError",
    "check",
    "linearize",
    "load",
    "scenarios",
    "simulate",
    "stability_map",
]

_WHERE = {
    "RunResult": "teleop.api",
    "check": "teleop.api",
    "linearize": "teleop.api",
    "load": "teleop.api",
    "scenarios": "teleop.api",
    "simulate": "teleop.api",
    "stability_map": "teleop.api",
    "Check": "teleop.pipeline",
    "SweepResult": "teleop.design.sweep",
    "Scenario": "teleop.scenario",
    "TeleopError": "analysis.errors",
    "UserError": "analysis.errors",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from analysis.errors import TeleopError, UserError
    from teleop.api import RunResult, check, linearize, load, scenarios, simulate, stability_map
    from teleop.design.sweep import SweepResult
    from teleop.pipeline import Check
    from teleop.scenario import Scenario


__getattr__, __dir__ = _lazy_exports(__name__, _WHERE)
