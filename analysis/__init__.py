"""n-port networks, their absolute stability and passivity, and the linearization of MuJoCo models.

The public names, imported on first use (``import analysis`` itself loads nothing heavy):

* :class:`NPort` -- a linear n-port in one immittance form (impedance, admittance, hybrid,
  scattering), from rational entries, python-control systems, callables or sampled data;
  :meth:`NPort.to_control` gives a python-control system back;
* :func:`analyze` -- every verdict about a network (:class:`Analysis`: the exact absolute-stability
  test with its damping margin, mu peak and witness, passivity, the papers' criteria corrected);
* :func:`absolute_stability` -- the exact test alone (:class:`ExactResult`);
* :func:`margin_response` -- the damping margin and mu over frequency (:class:`MarginResponse`);
* :func:`load_network` / :func:`network_from_dict` -- networks from JSON (``teleop analyze``'s files);
* :class:`Linearization` -- a MuJoCo model's port impedance at an operating point (made by
  ``analysis.linearize.linearize``, or ``teleop.linearize(MODEL.xml, port=...)``);
* :class:`TeleopError` (root of every error the project raises on purpose), :class:`UserError`
  (bad input), :class:`NetworkError` (a malformed network).

Units are SI: forces in N (N m), velocities in m/s (rad/s), impedances in N s/m (N m s/rad),
frequencies in rad/s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from analysis.lazy import lazy_exports as _lazy_exports

__all__ = [
    "Analysis",
    "ExactResult",
    "Linearization",
    "MarginResponse",
    "NPort",
    "NetworkError",
    "TeleopError",
    "UserError",
    "absolute_stability",
    "analyze",
    "load_network",
    "margin_response",
    "network_from_dict",
]

# public name -> the module that defines it
_WHERE = {
    "Analysis": "analysis.verdicts",
    "analyze": "analysis.verdicts",
    "ExactResult": "analysis.exact",
    "absolute_stability": "analysis.exact",
    "MarginResponse": "analysis.response",
    "margin_response": "analysis.response",
    "NPort": "analysis.network",
    "NetworkError": "analysis.network",
    "load_network": "analysis.netjson",
    "network_from_dict": "analysis.netjson",
    "Linearization": "analysis.linearize",
    "TeleopError": "analysis.errors",
    "UserError": "analysis.errors",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from analysis.errors import TeleopError, UserError
    from analysis.exact import ExactResult, absolute_stability
    from analysis.linearize import Linearization
    from analysis.netjson import load_network, network_from_dict
    from analysis.network import NetworkError, NPort
    from analysis.response import MarginResponse, margin_response
    from analysis.verdicts import Analysis, analyze


__getattr__, __dir__ = _lazy_exports(__name__, _WHERE)
