"""Packaging: the wheel lists every code package and carries assets/ as package data (teleop/assets), so
an installed teleop finds its bundled models, scenarios and networks (.ci/run installs the built wheel
into a fresh venv outside the checkout and runs the main job)."""

from __future__ import annotations

import tomllib
from pathlib import Path

from teleop.scenario import ASSETS, SCENARIOS, list_scenarios

ROOT = Path(__file__).resolve().parents[1]


def test_every_code_package_is_listed() -> None:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {
        ".".join(d.relative_to(ROOT).parts)
        for top in ("analysis", "controllers", "teleop")
        for d in [ROOT / top, *(ROOT / top).rglob("*")]
        if d.is_dir() and d.name != "__pycache__" and any(d.glob("*.py"))
    }
    assert set(conf["packages"]) == found | {"teleop.assets"}
    assert conf["package-dir"] == {"teleop.assets": "assets"}


def test_the_package_data_covers_every_asset() -> None:
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    suffixes = {p.split(".")[-1] for p in conf["package-data"]["teleop.assets"]}
    shipped = {p.suffix.lstrip(".") for p in (ROOT / "assets").rglob("*") if p.is_file()}
    assert shipped <= suffixes, shipped - suffixes


def test_the_assets_are_found_and_listed() -> None:
    assert ASSETS == ROOT / "assets" and SCENARIOS == ASSETS / "scenarios"
    names = [n for n, _ in list_scenarios()]
    assert names == [p.stem for p in sorted(SCENARIOS.glob("*.toml"))] and "dual-user-peb" in names


def test_ci_runs_the_readmes_test_command() -> None:
    """CI's last line is the README's test command (after its venv step), and so is the getting-started
    page's; the command runs pytest under pytest-xdist, which the test extras install (pinned)."""
    fence = "python3 -m venv .venv && . .venv/bin/activate && "
    readme = [ln for ln in (ROOT / "README.md").read_text().splitlines() if "'.[test]'" in ln]
    docs = [ln for ln in (ROOT / "docs" / "getting-started.md").read_text().splitlines() if "'.[test]'" in ln]
    assert len(readme) == 1 and readme == docs and readme[0].startswith(fence)
    ci = (ROOT / ".ci" / "run").read_text().strip().splitlines()[-1]
    assert ci == readme[0].removeprefix(fence)
    assert " -n auto " in f"{ci} " and "--dist loadgroup" in ci
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]["test"]
    assert any(e.startswith("pytest-xdist==") for e in extras)
