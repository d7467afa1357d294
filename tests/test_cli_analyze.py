"""`teleop analyze`: the ERRATA verdicts on the bundled paper networks, the JSON schema, and one-line
errors with exit status 2 for every kind of malformed network file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from teleop.cli import main

NETWORKS = Path(__file__).resolve().parents[1] / "assets" / "networks"

# ERRATA.md, written out: (absolute stability, passivity)
EXPECTED = {
    "triple-user-ve": ("marginal", "passive"),
    "triple-user-ve-b": ("marginal", "passive"),
    "dual-user-peb": ("marginal", "passive"),
    "dual-user-peb-b": ("unstable", "not_passive"),
    "dual-user-table2": ("marginal", "passive"),
    "two-handed-3dof": ("unstable", "not_passive"),
    "two-handed-3dof-b": ("unstable", "not_passive"),
    "two-handed-3dof-decoupled": ("marginal", "not_passive"),
    "resistive-counterexample": ("unstable", "not_passive"),
}


def _analyze(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main(["analyze", *args])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_paper_networks_get_the_errata_verdicts(capsys: pytest.CaptureFixture[str], name: str) -> None:
    rc, out, _ = _analyze(capsys, str(NETWORKS / f"{name}.json"), "--json")
    assert rc == 0
    rep = json.loads(out)
    stab, pas = EXPECTED[name]
    a = rep["absolute_stability"]
    assert a["verdict"] == stab
    assert rep["passivity"]["verdict"] == pas
    for key in ("mu_peak", "omega_peak", "damping_margin", "terminated_stable", "witness"):
        assert key in a
    for crit in ("llewellyn", "raisbeck", "three_port", "nport_passivity", "block_two_port"):
        assert set(rep["criteria"][crit]) >= {"applicable", "holds", "detail"}
    if stab == "unstable":
        w = a["witness"]
        assert w is not None and w["verified"] is True
        assert w["pole"]["re"] > 0


def test_paper_002_witness_terminations_really_give_a_rhp_pole(capsys: pytest.CaptureFixture[str]) -> None:
    """Rebuild the witness terminations from the JSON and find the closed-loop pole independently:
    det(Z(s) + T(s)) = 0 at the reported pole, by direct evaluation of the paper's matrix."""
    from paper_cases import two_handed_3dof

    rc, out, _ = _analyze(capsys, str(NETWORKS / "two-handed-3dof.json"), "--json")
    w = json.loads(out)["absolute_stability"]["witness"]
    pole = complex(w["pole"]["re"], w["pole"]["im"])
    z = two_handed_3dof()(np.array([pole]))[0]
    blocks = []
    for term in w["terminations"]:
        blocks.append(
            np.array([[np.polyval(e["num"], pole) / np.polyval(e["den"], pole) for e in row] for row in term])
        )
    t = np.zeros_like(z)
    off = 0
    for b in blocks:
        m = b.shape[0]
        t[off : off + m, off : off + m] = b
        off += m
    sv = np.linalg.svd(z + t, compute_uv=False)
    assert pole.real > 0
    assert sv[-1] / sv[0] < 1e-8


def _write(tmp_path: Path, obj: object) -> str:
    p = tmp_path / "net.json"
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return str(p)


ONE = {"num": [1.0], "den": [1.0]}
MALFORMED = {
    "non-square": {"form": "impedance", "entries": [[ONE, ONE], [ONE]]},
    "wrong block sizes": {"form": "impedance", "ports": [1, 2], "entries": [[ONE, ONE], [ONE, ONE]]},
    "non-finite": {"entries": [[{"num": [1.0, float("nan")], "den": [1.0]}]]},
    "improper": {"entries": [[{"num": [1.0, 0.0, 0.0], "den": [1.0]}]]},
    "improper scattering": {"form": "scattering", "entries": [[{"num": [1.0, 0.0], "den": [1.0]}]]},
    "unknown form": {"form": "chain", "entries": [[ONE]]},
    "unknown key": {"entries": [[ONE]], "color": "red"},
    "zero denominator": {"entries": [[{"num": [1.0], "den": [0.0]}]]},
    "negative delay": {"entries": [[{"num": [1.0], "den": [1.0], "delay": -1.0}]]},
    "effort ports outside hybrid": {"form": "impedance", "effort_ports": [0], "entries": [[ONE]]},
    "sampled shape mismatch": {"omega": [1.0, 2.0], "real": [[[1.0]]], "imag": [[[0.0]]]},
    "invalid json": "{not json",
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_input_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, case: str
) -> None:
    rc, out, err = _analyze(capsys, _write(tmp_path, MALFORMED[case]))
    assert rc == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("teleop: error:") and "Traceback" not in err


def test_missing_file_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, _, err = _analyze(capsys, str(tmp_path / "absent.json"))
    assert rc == 2 and len(err.strip().splitlines()) == 1


def test_human_readable_report_names_the_verdicts(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = _analyze(capsys, str(NETWORKS / "dual-user-peb-b.json"))
    assert rc == 0
    assert (
        "absolute stability UNSTABLE" in out and "passivity          NOT PASSIVE" in out and "witness" in out
    )
