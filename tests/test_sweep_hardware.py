"""``teleop sweep`` and ``teleop design`` on the ``hardware`` basis: the verdict of every cell is the
one ``teleop check`` reports as ``hardware`` (one definition: teleop.sim.hardware_basis.hardware_check),
and a map over ``dt`` puts Colgate & Schenkel's boundary where the hand derivation does.

The case, by hand: dual-user-peb (PEB, alpha = 1/2, equal gains ``Kp``, ``Kv`` on three masses) with
viscous damping ``b`` on each mass. The law is ``H(z) = (Kp + Kv (1 - z^-1) / T) P`` with ``P`` the
PEB coupling matrix (eigenvalues 0, 3/2, 3/2), so the sampling term is ``Phi(theta) = (Kp T / 2 -
Kv cos theta) P`` and the damping to spare is ``b - (3/2)(Kp T / 2 + Kv)`` at ``theta = pi``
(Colgate & Schenkel's ``b > K T / 2 + B`` for the coupling's modes). With ``b = 3 N s/m``,
``Kp = 1000 N/m``, ``Kv = 1 N s/m``: margin ``1.5 - 750 T`` N s/m, passive iff ``T <= 2 ms``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from teleop.catalog import ASSETS
from teleop.cli import main
from teleop.design.sweep import Axis, sweep

B_DEV, KP, KV = 3.0, 1000.0, 1.0
T_STAR = 2 * (B_DEV / 1.5 - KV) / KP  # 0.002 s


def margin_by_hand(T: np.ndarray) -> np.ndarray:
    return B_DEV - 1.5 * (KP * np.asarray(T) / 2 + KV)


@pytest.fixture(scope="module")
def sets(tmp_path_factory: pytest.TempPathFactory) -> list[str]:
    src = (ASSETS / "masses001" / "masses001.xml").read_text()
    assert src.count('damping="0"') == 1
    model = tmp_path_factory.mktemp("damped") / "masses_damped.xml"
    model.write_text(src.replace('damping="0"', f'damping="{B_DEV}"'))
    return [
        f"devices.0.model={json.dumps(str(model))}",
        f"controller.Kp=[{KP},{KP},{KP}]",
        f"controller.Kv=[{KV},{KV},{KV}]",
    ]


@pytest.fixture(scope="module")
def dt_map(sets: list[str]):
    return sweep("dual-user-peb", sets, [Axis("dt", np.linspace(0.00025, 0.00375, 8))], basis="hardware")


def test_a_map_over_dt_puts_colgates_boundary_where_the_hand_derivation_does(dt_map) -> None:
    T = dt_map.axes[0].values
    assert dt_map.basis == "hardware" and dt_map.verdicts == ("passive", "inconclusive", "not_passive")
    assert list(dt_map.map.verdict) == ["passive" if t < T_STAR else "not_passive" for t in T]
    np.testing.assert_allclose(dt_map.map.margin, margin_by_hand(T), rtol=0, atol=1e-9)
    np.testing.assert_allclose(dt_map.map.omega_margin, np.pi / T, rtol=1e-9)
    assert dt_map.counts() == {"passive": 4, "inconclusive": 0, "not_passive": 4}
    doc = dt_map.to_json()
    assert doc["basis"] == "hardware" and doc["summary"][0] == "hardware: passive"


def test_the_boundary_flips_within_1e_6(sets: list[str]) -> None:
    lo, hi = T_STAR * (1 - 1e-6), T_STAR * (1 + 1e-6)
    res = sweep("dual-user-peb", sets, [Axis("dt", np.array([lo, hi]))], basis="hardware")
    assert list(res.map.verdict) == ["passive", "not_passive"]
    np.testing.assert_allclose(res.map.margin, margin_by_hand([lo, hi]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("seed", [1, 2])
def test_a_cell_is_what_teleop_check_reports_as_hardware(
    dt_map, sets: list[str], seed: int, tmp_path
) -> None:
    i = int(np.random.default_rng(seed).integers(0, dt_map.axes[0].values.size))
    dt = float(dt_map.axes[0].values[i])
    out = tmp_path / "check.json"
    main(
        [
            "check",
            "dual-user-peb",
            *[a for s in sets for a in ("--set", s)],
            "--set",
            f"dt={dt!r}",
            "--json",
            str(out),
        ]
    )
    hw = json.loads(out.read_text())["hardware"]
    cell = dt_map.to_json()
    assert hw["verdict"] == cell["verdict"][i] and hw["summary"] == cell["summary"][i]
    assert hw["margin"] == cell["margin"][i] and hw["omega_peak"] == cell["omega_margin"][i]
    assert hw["sufficient_only"] == cell["sufficient_only"][i]


@pytest.mark.parametrize(("required", "expected"), [(0.0, T_STAR), (0.3, (1.5 - 0.3) / 750)])
def test_design_finds_the_largest_passive_dt(
    sets: list[str], required: float, expected: float, tmp_path
) -> None:
    out = tmp_path / "design.json"
    argv = ["design", "dual-user-peb", *[a for s in sets for a in ("--set", s)], "--maximize", "dt"]
    argv += ["--basis", "hardware", "--json", str(out)]
    if required:
        argv += ["--subject-to", f"margin>={required}"]
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["basis"] == "hardware" and doc["hardware"]["verdict"] == "passive"
    assert doc["value"] <= expected + 1e-12 and expected - doc["value"] <= 1e-6
    assert doc["infeasible"] > expected
    assert doc["hardware"]["margin"] == pytest.approx(margin_by_hand(doc["value"]), abs=1e-9)
