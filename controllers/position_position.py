"""Position-position control of a 1-DOF and a 2-DOF master driving a 3-DOF slave, with matrix PD gains.

Paper 002 (Li, Tavakoli, Huang), eqs. (15)-(16). Robots in order: master 1 (DOF x), master 2 (DOFs y, z),
slave (DOFs x, y, z); ``V_h = [v_x(master 1); v_y, v_z (master 2)]``. Eq. (15):

``F_cm = -C_m V_h + C_4 V_e``,  ``F_cs = -C_s V_e + C_1 V_h``,

each ``C = (K_p + K_v s) / s`` with ``3 x 3`` gain matrices. Eq. (16) as corrected by the ERRATA:
``C_m[2,3] = (k_pmyz + k_vmyz s)/s`` and ``C_m[3,2] = (k_pmzy + k_vmzy s)/s``.
"""

from __future__ import annotations

import numpy as np

from controllers.errors import GainError
from controllers.gains import as_delays, as_matrix
from controllers.linear import LinearLaw

__all__ = ["position_position", "position_position_named", "ROBOTS", "PORTS", "TABLE1", "GAIN_NAMES"]

ROBOTS: tuple[str, str, str] = ("master1", "master2", "slave")
PORTS: tuple[int, int, int] = (1, 2, 3)

_AXES = {"x": 0, "y": 1, "z": 2}
# named scalars of eq. (16): (matrix, [entries]); a name "k_<p|v><block><ij>" fills entry (i, j) and,
# for the symmetric blocks, (j, i)
_SYMMETRIC = {"m": False, "4": True, "s": True, "1": True}
_ENTRIES = {
    "m": ("xx", "yy", "zz", "yz", "zy"),
    "4": ("xx", "yy", "zz", "yz"),
    "s": ("xx", "yy", "zz", "xy", "xz", "yz"),
    "1": ("xx", "yy", "zz", "xy", "xz", "yz"),
}
GAIN_NAMES: tuple[str, ...] = tuple(
    f"k_{kind}{blk}{ij}" for blk, ijs in _ENTRIES.items() for kind in ("p", "v") for ij in ijs
)
"""The named scalar gains of eq. (16) accepted by :func:`position_position_named`."""

TABLE1: dict[str, float] = {
    "k_pmxx": 400.0, "k_pmyy": 300.0, "k_pmzz": 250.0, "k_pmyz": 30.0,
    "k_vmxx": 80.0, "k_vmyy": 60.0, "k_vmzz": 50.0, "k_vmyz": 10.0,
    "k_p4xx": 400.0, "k_p4yy": 300.0, "k_p4zz": 250.0, "k_p4yz": 30.0,
    "k_v4xx": 80.0, "k_v4yy": 60.0, "k_v4zz": 50.0, "k_v4yz": 10.0,
    "k_psxx": 200.0, "k_psyy": 150.0, "k_pszz": 125.0, "k_psxy": 0.0, "k_psxz": 15.0, "k_psyz": 15.0,
    "k_vsxx": 40.0, "k_vsyy": 30.0, "k_vszz": 25.0, "k_vsxy": 0.0, "k_vsxz": 20.0, "k_vsyz": 5.0,
    "k_p1xx": 200.0, "k_p1yy": 150.0, "k_p1zz": 125.0, "k_p1xy": 0.0, "k_p1xz": 0.0, "k_p1yz": 15.0,
    "k_v1xx": 40.0, "k_v1yy": 30.0, "k_v1zz": 25.0, "k_v1xy": 0.0, "k_v1xz": 0.0, "k_v1yz": 5.0,
}  # fmt: skip
"""Paper 002, Table 1 (the ``k_pmyz = 30`` design; the table's alternative is ``k_pmyz = 300``).
``k_pmzy`` and ``k_vmzy`` are not listed: they default to ``k_pmyz`` and ``k_vmyz``."""


def position_position(
    Kp_m: object,
    Kv_m: object,
    Kp_s: object,
    Kv_s: object,
    Kp_1: object,
    Kv_1: object,
    Kp_4: object,
    Kv_4: object,
    *,
    delay: object = 0.0,
    velocity_cutoff: float | None = None,
) -> LinearLaw:
    """Position-position law of eq. (15) from ``3 x 3`` PD gain matrices.

    Parameters
    ----------
    Kp_m, Kv_m
        Masters' local gains (rows and columns ``x | y, z``; an entry coupling master 1 with
        master 2 becomes an inter-master channel).
    Kp_s, Kv_s
        Slave local gains.
    Kp_1, Kv_1
        Slave's gains on the masters' motion (``C_1``).
    Kp_4, Kv_4
        Masters' gains on the slave's motion (``C_4``).
    delay
        Communication delay (s) of every signal between robots, or a 3 x 3 matrix of per-channel
        delays ([r][q]: from robot q to robot r; robots master1, master2, slave).
    velocity_cutoff
        Velocity filter cutoff (rad/s) or ``None``.

    Returns
    -------
    LinearLaw
        Robots ``master1`` (1 DOF), ``master2`` (2 DOFs), ``slave`` (3 DOFs).
    """
    g = {
        k: as_matrix(v, k, 3)
        for k, v in (
            ("Kp_m", Kp_m), ("Kv_m", Kv_m), ("Kp_s", Kp_s), ("Kv_s", Kv_s),
            ("Kp_1", Kp_1), ("Kv_1", Kv_1), ("Kp_4", Kp_4), ("Kv_4", Kv_4),
        )
    }  # fmt: skip
    delay = as_delays(delay, "delay", 3)
    kx = np.block([[-g["Kp_m"], g["Kp_4"]], [g["Kp_1"], -g["Kp_s"]]])
    kv = np.block([[-g["Kv_m"], g["Kv_4"]], [g["Kv_1"], -g["Kv_s"]]])
    return LinearLaw.from_gains(PORTS, kx, kv, delay=delay, velocity_cutoff=velocity_cutoff, names=ROBOTS)


def position_position_named(
    *, delay: object = 0.0, velocity_cutoff: float | None = None, **gains: float
) -> LinearLaw:
    """Position-position law from the paper's named scalars (eq. (16), ERRATA reading).

    Parameters
    ----------
    delay, velocity_cutoff
        See :func:`position_position`.
    **gains
        Any of :data:`GAIN_NAMES` (missing ones are zero; ``k_pmzy`` / ``k_vmzy`` default to
        ``k_pmyz`` / ``k_vmyz``). ``C_4``, ``C_s`` and ``C_1`` are symmetric by construction, ``C_m``
        has no x-y or x-z entries.

    Examples
    --------
    >>> law = position_position_named(**TABLE1)
    >>> law_300 = position_position_named(**{**TABLE1, "k_pmyz": 300.0})
    """
    unknown = sorted(set(gains) - set(GAIN_NAMES))
    if unknown:
        raise GainError(f"unknown gain {unknown[0]!r} (expected k_<p|v><m|4|s|1><axes>, e.g. k_pmxx)")
    vals = {k: as_matrix(v, k, 1)[0, 0] for k, v in gains.items()}
    for kind in ("p", "v"):
        vals.setdefault(f"k_{kind}mzy", vals.get(f"k_{kind}myz", 0.0))
    mats = {}
    for blk, ijs in _ENTRIES.items():
        for kind in ("p", "v"):
            m = np.zeros((3, 3))
            for ij in ijs:
                i, j = _AXES[ij[0]], _AXES[ij[1]]
                m[i, j] = vals.get(f"k_{kind}{blk}{ij}", 0.0)
                if _SYMMETRIC[blk]:
                    m[j, i] = m[i, j]
            mats[f"K{kind}_{blk}"] = m
    return position_position(
        mats["Kp_m"], mats["Kv_m"], mats["Kp_s"], mats["Kv_s"],
        mats["Kp_1"], mats["Kv_1"], mats["Kp_4"], mats["Kv_4"],
        delay=delay, velocity_cutoff=velocity_cutoff,
    )  # fmt: skip
