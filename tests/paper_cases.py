"""Reference impedance matrices of the three papers, written out by hand as rational entries.

Each function returns :meth:`NPort.from_rational` of exact polynomial coefficients (highest power
first), derived here from the papers' equations (read with ``ERRATA.md``), independently of the
project's controller and linearization code:

* :func:`trilateral_mesh` -- paper 000, eqs. (24)-(25) with zero dampers: three masters on a
  virtual mass-spring mesh (Table 1 (A)/(B) in :data:`TABLE000`);
* :func:`dual_user_peb` -- paper 001, eq. (50): PEB dual-user shared control;
* :func:`two_handed_3dof` -- paper 002, eq. (17): 1-DOF + 2-DOF masters, 3-DOF slave, 6x6,
  ports ``[3, 3]`` (Table 1 gains in :func:`table002`);
* :func:`resistive_three_port` -- the static counterexample of ``ERRATA.md`` (paper 000).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.polynomial import polynomial as P

from analysis.network import NPort

__all__ = [
    "TABLE000",
    "trilateral_mesh",
    "trilateral_mesh_direct",
    "dual_user_peb",
    "table002",
    "two_handed_3dof",
    "pd_network",
    "master_gains",
    "slave_gains",
    "M_MASTER_002",
    "M_SLAVE_002",
    "resistive_three_port",
]

TABLE000 = {
    "A": {
        "M0": (0.4, 0.4, 0.4),
        "Km": (260.0, 260.0, 260.0),
        "K0": (15.0, 15.0, 15.0),
        "K12": 6.0,
        "K13": 6.0,
        "K23": 6.0,
    },
    "B": {
        "M0": (0.4, 0.4, 0.4),
        "Km": (2.0, 1.0, 3.0),
        "K0": (6.0, 6.0, 6.0),
        "K12": 3.0,
        "K13": 3.0,
        "K23": 3.0,
    },
}
"""Paper 000 Table 1: node masses, master springs, ground springs, mesh springs."""


def _mesh_stiffness(p: dict) -> np.ndarray:
    """Stiffness of the three nodes with the masters clamped: ``K_m + K_0`` plus the mesh Laplacian."""
    kc = np.array([[0.0, p["K12"], p["K13"]], [p["K12"], 0.0, p["K23"]], [p["K13"], p["K23"], 0.0]])
    return np.diag(np.asarray(p["Km"]) + np.asarray(p["K0"]) + kc.sum(axis=1)) - kc


def trilateral_mesh(table: str | dict = "A", masters: float | Sequence[float] = 1.6) -> NPort:
    """Paper 000 physical model (24)-(25), dampers zero: impedance from master velocities to user forces.

    Masters: ``M_mi s v_hi = f_hi + (K_mi / s)(v_0i - v_hi)``. Nodes:
    ``M_0i s v_0i = (K_mi / s)(v_hi - v_0i) + sum_j (K_ij / s)(v_0j - v_0i) - (K_0i / s) v_0i``.
    With ``A(s) = M_0 s^2 + K`` (``K`` from :func:`_mesh_stiffness``) the nodes give
    ``v_0 = s A^-1 (K_m / s) v_h``, hence

    ``Z = M_m s + K_m / s - K_m A(s)^-1 K_m / s``,
    ``Z_ij = [delta_ij (M_mi s^2 + K_mi) det A - K_mi K_mj adj(A)_ij] / (s det A)``.

    Parameters
    ----------
    table
        ``"A"``, ``"B"`` (paper 000 Table 1) or a dict with the same keys.
    masters
        Master masses ``M_mi`` (paper: 1.6 each).
    """
    p = TABLE000[table] if isinstance(table, str) else table
    mm = np.broadcast_to(np.asarray(masters, dtype=float), (3,))
    km = np.asarray(p["Km"], dtype=float)
    k = _mesh_stiffness(p)
    # A(s) as ascending polynomial entries
    a = [[np.array([k[i, j], 0.0, p["M0"][i] if i == j else 0.0]) for j in range(3)] for i in range(3)]

    def minor(r: int, c: int) -> np.ndarray:
        rows = [i for i in range(3) if i != r]
        cols = [j for j in range(3) if j != c]
        return P.polysub(
            P.polymul(a[rows[0]][cols[0]], a[rows[1]][cols[1]]),
            P.polymul(a[rows[0]][cols[1]], a[rows[1]][cols[0]]),
        )

    det = P.polyadd(
        P.polysub(P.polymul(a[0][0], minor(0, 0)), P.polymul(a[0][1], minor(0, 1))),
        P.polymul(a[0][2], minor(0, 2)),
    )
    adj = [[(-1) ** (i + j) * minor(j, i) for j in range(3)] for i in range(3)]
    den = P.polymul(det, [0.0, 1.0])
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            num = -km[i] * km[j] * adj[i][j]
            if i == j:
                num = P.polyadd(num, P.polymul([km[i], 0.0, mm[i]], det))
            row.append((num[::-1], den[::-1]))
        rows.append(row)
    return NPort.from_rational(rows)


def trilateral_mesh_direct(s: np.ndarray, table: str | dict = "A", masters: float = 1.6) -> np.ndarray:
    """Second method for :func:`trilateral_mesh`: solve the 6-DOF equations (24)-(25) at each ``s``.

    Unknowns ``x = [x_h; x_0]`` with ``(M s^2 + K6) x = [f_h; 0]``; the impedance maps ``v_h = s x_h``
    to ``f_h`` and is the Schur complement of ``(M s^2 + K6) / s`` on the master DOFs.
    """
    p = TABLE000[table] if isinstance(table, str) else table
    km = np.diag(np.asarray(p["Km"], dtype=float))
    k6 = np.block([[km, -km], [-km, _mesh_stiffness(p)]])
    m6 = np.diag(np.concatenate([np.full(3, float(masters)), np.asarray(p["M0"], dtype=float)]))
    out = np.empty((np.size(s), 3, 3), complex)
    for f, sk in enumerate(np.atleast_1d(s)):
        dyn = (m6 * sk**2 + k6) / sk
        out[f] = dyn[:3, :3] - dyn[:3, 3:] @ np.linalg.solve(dyn[3:, 3:], dyn[3:, :3])
    return out


def pd_network(mass: np.ndarray, kv: np.ndarray, kp: np.ndarray, ports: Sequence[int] | None = None) -> NPort:
    """Impedance ``Z(s) = M s + K_v + K_p / s`` with entries ``(M_ij s^2 + Kv_ij s + Kp_ij) / s``."""
    mass, kv, kp = (np.asarray(x, dtype=float) for x in (mass, kv, kp))
    n = mass.shape[0]
    rows = [[([mass[i, j], kv[i, j], kp[i, j]], [1.0, 0.0]) for j in range(n)] for i in range(n)]
    return NPort.from_rational(rows, ports=ports)


def dual_user_peb(
    kp: Sequence[float] = (5.0, 5.0, 5.0),
    kv: Sequence[float] = (10.0, 10.0, 10.0),
    alpha: float = 0.5,
    masses: Sequence[float] = (0.7, 0.9, 0.5),
) -> NPort:
    """Paper 001 eq. (50): ``z_ij = (delta_ij M_i s^2 + W_ij (K_v,i s + K_p,i)) / s``.

    ``W = [[1, -(1 - a), -a], [-a, 1, -(1 - a)], [-a, -(1 - a), 1]]`` (row ``i`` weights the
    desired velocity of robot ``i``, eq. (47)); ports ``[V_h1, V_h2, V_e]`` (ERRATA: eq. (49)).
    Table 1 (A): ``kp = kv/2 = 5``; (B): ``kp[1] = 100``; Table 2: ``kp = 6``, ``kv = 8``.
    """
    a = float(alpha)
    w = np.array([[1.0, -(1 - a), -a], [-a, 1.0, -(1 - a)], [-a, -(1 - a), 1.0]])
    kp_, kv_ = np.asarray(kp, dtype=float), np.asarray(kv, dtype=float)
    return pd_network(np.diag(masses), kv_[:, None] * w, kp_[:, None] * w)


def table002(**changes: float) -> dict[str, float]:
    """Paper 002 Table 1 gains (``k_vmzy = k_vmyz``, ``k_pmzy = k_pmyz`` unless changed)."""
    g = {
        "pmxx": 400.0, "pmyy": 300.0, "pmzz": 250.0, "pmyz": 30.0, "pmzy": 30.0,
        "vmxx": 80.0, "vmyy": 60.0, "vmzz": 50.0, "vmyz": 10.0, "vmzy": 10.0,
        "p4xx": 400.0, "p4yy": 300.0, "p4zz": 250.0, "p4yz": 30.0,
        "v4xx": 80.0, "v4yy": 60.0, "v4zz": 50.0, "v4yz": 10.0,
        "psxx": 200.0, "psyy": 150.0, "pszz": 125.0, "psxy": 0.0, "psxz": 15.0, "psyz": 15.0,
        "vsxx": 40.0, "vsyy": 30.0, "vszz": 25.0, "vsxy": 0.0, "vsxz": 20.0, "vsyz": 5.0,
        "p1xx": 200.0, "p1yy": 150.0, "p1zz": 125.0, "p1xy": 0.0, "p1xz": 0.0, "p1yz": 15.0,
        "v1xx": 40.0, "v1yy": 30.0, "v1zz": 25.0, "v1xy": 0.0, "v1xz": 0.0, "v1yz": 5.0,
    }  # fmt: skip
    unknown = set(changes) - set(g)
    if unknown:
        raise KeyError(f"unknown gain {sorted(unknown)[0]}")
    g.update(changes)
    return g


def slave_gains(g: dict[str, float], key: str) -> np.ndarray:
    """Symmetric 3x3 gain matrix ``key`` (``"ps"``, ``"vs"``, ``"p1"``, ``"v1"``) of the slave side."""
    return np.array(
        [
            [g[key + "xx"], g[key + "xy"], g[key + "xz"]],
            [g[key + "xy"], g[key + "yy"], g[key + "yz"]],
            [g[key + "xz"], g[key + "yz"], g[key + "zz"]],
        ]
    )


def master_gains(g: dict[str, float], key: str) -> np.ndarray:
    """Master-side gain matrix ``key`` (``"pm"``, ``"vm"``, ``"p4"``, ``"v4"``): x decoupled from y-z."""
    zy = g.get(key + "zy", g[key + "yz"])
    return np.array(
        [[g[key + "xx"], 0.0, 0.0], [0.0, g[key + "yy"], g[key + "yz"]], [0.0, zy, g[key + "zz"]]]
    )


M_MASTER_002 = np.array([[1.7, 0.0, 0.0], [0.0, 1.9, 0.3], [0.0, 0.3, 1.3]])
M_SLAVE_002 = np.array([[23.0, 5.0, 1.3], [5.0, 5.6, 0.5], [1.3, 0.5, 15.0]])  # ERRATA: M_sxz = 1.3


def two_handed_3dof(gains: dict[str, float] | None = None) -> NPort:
    """Paper 002 eq. (17): ``Z = [[C_m + M_m s, -C_4], [-C_1, C_s + M_s s]]``, ports ``[3, 3]``.

    Every ``C = (K_p + K_v s) / s`` (ERRATA: ``C_m`` (2,3) is ``(k_pmyz + k_vmyz s)/s`` and (3,2)
    ``(k_pmzy + k_vmzy s)/s``); masses (14) with the values of Section 5.2.
    """
    g = table002() if gains is None else gains
    mass = np.block([[M_MASTER_002, np.zeros((3, 3))], [np.zeros((3, 3)), M_SLAVE_002]])
    kp = np.block(
        [[master_gains(g, "pm"), -master_gains(g, "p4")], [-slave_gains(g, "p1"), slave_gains(g, "ps")]]
    )
    kv = np.block(
        [[master_gains(g, "vm"), -master_gains(g, "v4")], [-slave_gains(g, "v1"), slave_gains(g, "vs")]]
    )
    return pd_network(mass, kv, kp, ports=[3, 3])


def resistive_three_port(diagonal: float = 1.2, coupling: float = -1.0) -> NPort:
    """Static resistive three-port with equal diagonal and equal couplings (ERRATA counterexample)."""
    return NPort.from_rational([[diagonal if i == j else coupling for j in range(3)] for i in range(3)])
