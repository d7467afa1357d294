"""The published stability and passivity criteria, in their corrected forms.

Each criterion is ``name(net, *, grid=None) -> CriterionResult`` and works on the network's own
immittance form (impedance, admittance or hybrid; scattering input is converted to impedance):

* :func:`llewellyn` -- absolute stability of a two-port (two scalar ports);
* :func:`raisbeck` -- passivity of a two-port;
* :func:`three_port` -- absolute stability of a three-port meeting the symmetrization condition
  (paper 000, Theorem 1 corrected); :func:`three_port_printed` is the theorem as printed;
* :func:`nport_passivity` -- passivity of an n-port (paper 001, Theorem 1 corrected);
* :func:`block_two_port` -- absolute stability with multi-DOF port blocks (paper 002, Theorem 9
  corrected: block-scalar similarity).

Batched helpers for sweeps: :func:`hermitian_min_eig`, :func:`llewellyn_eps`.
"""

from analysis.criteria.block_two_port import block_two_port
from analysis.criteria.llewellyn import llewellyn, llewellyn_eps
from analysis.criteria.passivity import hermitian_min_eig, nport_passivity
from analysis.criteria.raisbeck import raisbeck
from analysis.criteria.three_port import three_port, three_port_printed

__all__ = [
    "block_two_port",
    "hermitian_min_eig",
    "llewellyn",
    "llewellyn_eps",
    "nport_passivity",
    "raisbeck",
    "three_port",
    "three_port_printed",
]
