"""Control laws: one definition per law, with a sampled view for the loop and a transfer view for analysis.

- :mod:`controllers.linear` - the general linear multilateral law (:class:`LinearLaw`, :class:`Term`);
- :mod:`controllers.discrete` - its sampled form for the fixed-rate loop (:class:`DiscreteLaw`);
- :mod:`controllers.port_impedance` - the closed-loop port impedance with given devices (:func:`close_loop`);
- :mod:`controllers.four_channel`, :mod:`controllers.position_position`,
  :mod:`controllers.virtual_environment` - the architectures of the three papers.
"""

from controllers.discrete import DiscreteLaw
from controllers.errors import GainError
from controllers.four_channel import four_channel, peb
from controllers.linear import LinearLaw, Term
from controllers.port_impedance import close_loop
from controllers.position_position import position_position, position_position_named
from controllers.virtual_environment import virtual_environment

__all__ = [
    "close_loop",
    "DiscreteLaw",
    "GainError",
    "four_channel",
    "peb",
    "LinearLaw",
    "Term",
    "position_position",
    "position_position_named",
    "virtual_environment",
]
