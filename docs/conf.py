"""Sphinx configuration of the teleop documentation (``python -m sphinx -W -b html docs docs/_build/html``).

Everything the pages show comes from the repository: the device pages include ``assets/*/README.md``
and a drawing of each model made from its compiled MJCF at build time (``_ext/devicepics.py``), the
command-line reference is rendered from the argparse parser (``_ext/cliref.py``), the API reference
from the docstrings. No page loads anything from the network (no MathJax: formulas are plain text).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

project = "teleop"
author = "the teleop developers"
copyright = "the teleop developers"  # noqa: A001 - the Sphinx setting's name

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "myst_parser",
    "cliref",
    "devicepics",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "_generated/*.md"]
myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]  # the device READMEs start at "#" and skip levels in places

napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_use_ivar = True  # "Attributes" as fields: dataclass fields are not documented twice
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False}

html_theme = "alabaster"
html_title = "teleop"
html_static_path: list[str] = []
html_show_sphinx = False
