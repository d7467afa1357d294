"""The documentation refers only to files inside the repository.

Every page a user reads (``README.md``, ``docs/*.md``, the device READMEs the device pages include,
``assets/SOURCES.md``) and every docstring of the public API is searched for pointers to the
developers' shared notes, and every repository path it names in backquotes must exist.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import analysis
import teleop

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted(
    [ROOT / "README.md", ROOT / "assets" / "SOURCES.md"]
    + list((ROOT / "docs").rglob("*.md"))
    + list((ROOT / "assets").glob("*/README.md"))
)
OUTSIDE = re.compile(r"DESIGN\.md|ERRATA\.md|shared folder|shared/|reference/devices|papers/")
PATH = re.compile(r"`((?:assets|docs|examples|tests|analysis|controllers|teleop)/[\w./-]+\.\w+)`")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_page_points_inside_the_repository(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    assert not OUTSIDE.search(text), OUTSIDE.search(text)
    for rel in PATH.findall(text):
        assert (ROOT / rel).exists(), f"{page.name} names {rel}, which is not in the repository"


def test_public_docstrings_point_inside_the_repository() -> None:
    for mod in (teleop, analysis):
        for name in mod.__all__:
            doc = getattr(mod, name).__doc__ or ""
            assert not OUTSIDE.search(doc), f"{mod.__name__}.{name}"


def test_every_device_has_a_page() -> None:
    devices = {p.parent.name for p in (ROOT / "assets").glob("*/README.md")}
    pages = {p.stem for p in (ROOT / "docs" / "devices").glob("*.md")}
    assert devices <= pages
