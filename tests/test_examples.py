"""Every script in ``examples/`` runs to completion (its own assertions included) and writes its figure.

Each runs in a fresh interpreter with ``TELEOP_FIGURES`` pointing at a temporary folder and the
non-interactive matplotlib backend; no timing is asserted (the limit below only stops a hang).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "examples").glob("*.py"))


def test_the_examples_are_there() -> None:
    names = {p.stem for p in EXAMPLES}
    assert {
        "analyze_by_hand",
        "check_and_simulate",
        "design_gain_margin",
        "stability_map",
        "own_device",
        "paper002_corrected",
    } <= names


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    text = script.read_text()
    assert text.count("# %%") >= 2, "an example is a sequence of # %% cells"
    env = {**os.environ, "TELEOP_FIGURES": str(tmp_path), "MPLBACKEND": "Agg"}
    out = subprocess.run(
        [sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-3000:]
    figures = list(tmp_path.glob("*.png"))
    assert figures and all(f.stat().st_size > 10_000 for f in figures)
