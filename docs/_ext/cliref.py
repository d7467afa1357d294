"""``.. cli-reference::``: the help of ``teleop`` and of every subcommand, rendered from the parser.

The text is what ``teleop --help`` and ``teleop SUBCOMMAND --help`` print (argparse formats it), so
the reference can never drift from the command line.
"""

from __future__ import annotations

from docutils import nodes
from sphinx.application import Sphinx
from sphinx.util.docutils import SphinxDirective


class CliReference(SphinxDirective):
    """One section per subcommand with its usage and options."""

    def run(self) -> list[nodes.Node]:
        import os

        from teleop.cli import build_parser, subcommand_parsers

        os.environ["COLUMNS"] = "100"  # a fixed width: the same text on every machine
        parser = build_parser()
        out: list[nodes.Node] = [nodes.literal_block(text=parser.format_help())]
        for name, sub in sorted(subcommand_parsers().items()):
            sec = nodes.section(ids=[f"teleop-{name}"])
            sec += nodes.title(text=f"teleop {name}")
            sec += nodes.literal_block(text=sub.format_help())
            out.append(sec)
        return out


def setup(app: Sphinx) -> dict[str, object]:
    app.add_directive("cli-reference", CliReference)
    return {"parallel_read_safe": True}
