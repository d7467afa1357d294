"""The bundled network files (``assets/networks/*.json``, inputs of ``teleop analyze``) are exactly the
papers' reference matrices of ``tests/paper_cases.py``; ``REGENERATE=1 pytest`` rewrites them."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from paper_cases import dual_user_peb, resistive_three_port, table002, trilateral_mesh, two_handed_3dof

from analysis.netjson import load_network
from analysis.network import NPort

DIR = Path(__file__).resolve().parents[1] / "assets" / "networks"

CASES = {
    "triple-user-ve": (
        "paper 000 Table 1 (A), physical model (ERRATA), masters 1.6 kg",
        lambda: trilateral_mesh("A"),
    ),
    "triple-user-ve-b": (
        "paper 000 Table 1 (B), physical model (ERRATA), masters 1.6 kg",
        lambda: trilateral_mesh("B"),
    ),
    "dual-user-peb": (
        "paper 001 eq. (50), Table 1 (A): Kp = 5, Kv = 10, alpha = 1/2",
        lambda: dual_user_peb(),
    ),
    "dual-user-peb-b": (
        "paper 001 eq. (50), Table 1 (B): Kpm2 = 100",
        lambda: dual_user_peb(kp=(5.0, 100.0, 5.0)),
    ),
    "dual-user-table2": (
        "paper 001 eq. (50), Table 2 gains (Kp = 6, Kv = 8) on the simulation masses",
        lambda: dual_user_peb(kp=(6.0, 6.0, 6.0), kv=(8.0, 8.0, 8.0)),
    ),
    "two-handed-3dof": ("paper 002 eq. (17), Table 1, k_pmyz = 30", lambda: two_handed_3dof()),
    "two-handed-3dof-b": (
        "paper 002 eq. (17), Table 1, k_pmyz = k_pmzy = 300",
        lambda: two_handed_3dof(table002(pmyz=300.0, pmzy=300.0)),
    ),
    "two-handed-3dof-decoupled": (
        "paper 002 eq. (17), Table 1 with k_psxz = k_vsxz = 0 (ERRATA)",
        lambda: two_handed_3dof(table002(psxz=0.0, vsxz=0.0)),
    ),
    "resistive-counterexample": (
        "ERRATA (paper 000, (16e)): static resistive 3-port, diagonal 1.2, couplings -1",
        lambda: resistive_three_port(),
    ),
}


def network_json(net: NPort, comment: str) -> dict:
    """The ``teleop analyze`` description of a rational impedance network."""
    rm = net.rational
    assert rm is not None

    def coeffs(c: np.ndarray) -> list[float]:
        nz = np.flatnonzero(c)
        return [float(x) for x in (c[nz[0] :] if nz.size else c[-1:])]

    entries = [
        [{"num": coeffs(rm.num[i, j]), "den": coeffs(rm.den[i, j])} for j in range(rm.n)] for i in range(rm.n)
    ]
    return {"comment": comment, "form": "impedance", "ports": list(net.ports), "entries": entries}


@pytest.mark.parametrize("name", sorted(CASES))
def test_bundled_network_file_is_the_reference_matrix(name: str) -> None:
    comment, build = CASES[name]
    net = build()
    path = DIR / f"{name}.json"
    if os.environ.get("REGENERATE"):
        path.write_text(json.dumps(network_json(net, comment), indent=1) + "\n")
    loaded = load_network(path)
    w = np.array([0.3, 1.0, 2.7, 11.0, 40.0])
    np.testing.assert_allclose(loaded.freqresp(w), net.freqresp(w), rtol=1e-12, atol=1e-12)
    assert loaded.ports == net.ports
