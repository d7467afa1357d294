"""Four-channel multilateral shared control of two masters and one slave, and its PEB special case.

Paper 001 (Mendez, Tavakoli, Li), after Khademian and Hashtrudi-Zaad, eqs. (45)-(48). Robots in order
master 1, master 2, slave (``dof`` DOFs each). Controller outputs, eq. (46):

``F_cm1 = -C_m1 V_h1 - C_4m1 V_h1d + C_6m1 F_h1 - C_2m1 F_h1d``
``F_cm2 = -C_m2 V_h2 - C_4m2 V_h2d + C_6m2 F_h2 - C_2m2 F_h2d``
``F_cs  = -C_s V_e + C_1 V_ed + C_5 F_e + C_3 F_ed``

with the desired velocities and forces of eq. (47) (authority ``alpha``):

``V_h1d = alpha V_e + (1 - alpha) V_h2``,  ``V_h2d = (1 - alpha) V_e + alpha V_h1``,
``V_ed = alpha V_h1 + (1 - alpha) V_h2``, and the same weights for ``F_h1d, F_h2d, F_ed``.

Position blocks are PD, ``C = (K_p + K_v s) / s`` (``K_p x + K_v v`` in the time domain); force blocks
are constant gains. An optional communication delay acts on every signal exchanged between robots.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from controllers.gains import as_alpha, as_delays, per_robot
from controllers.linear import LinearLaw

__all__ = ["four_channel", "peb", "ROBOTS", "PEB_TABLE1"]

ROBOTS: tuple[str, str, str] = ("master1", "master2", "slave")

PEB_TABLE1: dict[str, dict[str, tuple[float, float, float]]] = {
    "A": {"Kp": (5.0, 5.0, 5.0), "Kv": (10.0, 10.0, 10.0)},
    "B": {"Kp": (5.0, 100.0, 5.0), "Kv": (10.0, 10.0, 10.0)},
}
"""Paper 001, Table 1: gains ``(master 1, master 2, slave)`` of the passive (A) and non-passive (B)
PEB systems (used with ``alpha = 1/2``)."""


def four_channel(
    alpha: float,
    *,
    Kp_m: Sequence[object],
    Kv_m: Sequence[object],
    Kp_s: object,
    Kv_s: object,
    Kp_1: object,
    Kv_1: object,
    Kp_4m: Sequence[object],
    Kv_4m: Sequence[object],
    C_2m: Sequence[object] = (0.0, 0.0),
    C_3: object = 0.0,
    C_5: object = 0.0,
    C_6m: Sequence[object] = (0.0, 0.0),
    dof: int = 1,
    delay: object = 0.0,
    velocity_cutoff: float | None = None,
) -> LinearLaw:
    """The four-channel dual-master / single-slave law of paper 001, eqs. (46)-(47).

    Parameters
    ----------
    alpha
        Authority of master 1 over the slave, in ``[0, 1]``.
    Kp_m, Kv_m
        ``(master 1, master 2)`` gains of the local position controllers ``C_mi``.
    Kp_s, Kv_s
        Slave local position controller ``C_s``.
    Kp_1, Kv_1
        Slave position compensator ``C_1``.
    Kp_4m, Kv_4m
        ``(master 1, master 2)`` position compensators ``C_4mi``.
    C_2m, C_3
        Feed-forward force gains of the masters and of the slave.
    C_5, C_6m
        Local force gains of the slave and of the masters.
    dof
        DOFs per robot; every gain is a number (times the identity) or a ``dof x dof`` matrix.
    delay
        Communication delay (s) of every signal that travels between robots, or a 3 x 3 matrix of
        per-channel delays ([r][q]: from robot q to robot r; robots master1, master2, slave).
    velocity_cutoff
        Velocity filter cutoff (rad/s) or ``None``.

    Returns
    -------
    LinearLaw
        Robots ``master1, master2, slave``.
    """
    a = as_alpha(alpha)
    delay = as_delays(delay, "delay", 3)
    m2 = ("_m1", "_m2")
    kpm, kvm = per_robot(Kp_m, "Kp", m2, dof), per_robot(Kv_m, "Kv", m2, dof)
    kp4, kv4 = per_robot(Kp_4m, "Kp_4", m2, dof), per_robot(Kv_4m, "Kv_4", m2, dof)
    c2, c6 = per_robot(C_2m, "C_2", m2, dof), per_robot(C_6m, "C_6", m2, dof)
    kps, kvs, kp1, kv1, c3, c5 = per_robot(
        (Kp_s, Kv_s, Kp_1, Kv_1, C_3, C_5), "", ("Kp_s", "Kv_s", "Kp_1", "Kv_1", "C_3", "C_5"), dof
    )
    # weights w[r][q]: how much robot q's signal counts in robot r's desired signal, eq. (47)
    w = np.array([[0.0, 1.0 - a, a], [a, 0.0, 1.0 - a], [a, 1.0 - a, 0.0]])
    kx = np.zeros((3, 3, dof, dof))
    kv = np.zeros((3, 3, dof, dof))
    kf = np.zeros((3, 3, dof, dof))
    for i in range(2):  # masters: -C_mi V_hi - C_4mi V_hid + C_6mi F_hi - C_2mi F_hid
        kx[i, i], kv[i, i], kf[i, i] = -kpm[i], -kvm[i], c6[i]
        for q in range(3):
            if q != i:
                kx[i, q], kv[i, q], kf[i, q] = -w[i, q] * kp4[i], -w[i, q] * kv4[i], -w[i, q] * c2[i]
    kx[2, 2], kv[2, 2], kf[2, 2] = -kps, -kvs, c5  # slave: -C_s V_e + C_1 V_ed + C_5 F_e + C_3 F_ed
    for q in range(2):
        kx[2, q], kv[2, q], kf[2, q] = w[2, q] * kp1, w[2, q] * kv1, w[2, q] * c3

    def full(k: np.ndarray) -> np.ndarray:
        return k.transpose(0, 2, 1, 3).reshape(3 * dof, 3 * dof)

    return LinearLaw.from_gains(
        (dof,) * 3, full(kx), full(kv), full(kf), delay=delay, velocity_cutoff=velocity_cutoff, names=ROBOTS
    )


def peb(
    Kp: Sequence[object],
    Kv: Sequence[object],
    alpha: float,
    *,
    Bd: Sequence[object] = (0.0, 0.0, 0.0),
    dof: int = 1,
    delay: object = 0.0,
    velocity_cutoff: float | None = None,
) -> LinearLaw:
    """Position-error-based dual-user control: the four-channel law with ``C_3 = C_5 = C_2mi = C_6mi = 0``,
    ``C_1 = C_s`` and ``C_4mi = -C_mi`` (paper 001, Section 4.1), plus optional local damping.

    Parameters
    ----------
    Kp, Kv
        ``(master 1, master 2, slave)`` position and velocity gains of eq. (48).
    alpha
        Authority in ``[0, 1]``.
    Bd
        ``(master 1, master 2, slave)`` local damping (N s/m): extra force ``-Bd_i V_i`` injected on
        each robot's own velocity (added to ``C_mi`` and ``C_s`` only, not to the compensators).
    dof, delay, velocity_cutoff
        See :func:`four_channel`.

    Notes
    -----
    With ``Z_dev = diag(M_m1, M_m2, M_s) s`` the closed loop is eq. (50) with the velocity vector
    ``[V_h1, V_h2, V_e]`` (eq. (49) as printed repeats ``V_h1``; see ERRATA).
    """
    labels = ("_m1", "_m2", "_s")
    kp = per_robot(Kp, "Kp", labels, dof)
    kv = per_robot(Kv, "Kv", labels, dof)
    bd = per_robot(Bd, "Bd", labels, dof)
    return four_channel(
        alpha,
        Kp_m=kp[:2],
        Kv_m=[kv[0] + bd[0], kv[1] + bd[1]],
        Kp_s=kp[2],
        Kv_s=kv[2] + bd[2],
        Kp_1=kp[2],
        Kv_1=kv[2],
        Kp_4m=[-k for k in kp[:2]],
        Kv_4m=[-k for k in kv[:2]],
        dof=dof,
        delay=delay,
        velocity_cutoff=velocity_cutoff,
    )
