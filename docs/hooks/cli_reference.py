"""MkDocs hook: the CLI reference, generated from the argparse parsers at build time.

``docs/cli.md`` holds the marker ``<!-- cli-reference -->``; this hook replaces it with
``conic-planner --help`` and each subcommand's ``--help``, so the page cannot go stale.
"""

from __future__ import annotations

import contextlib
import io

MARKER = "<!-- cli-reference -->"


def help_text(argv: list[str]) -> str:
    from conic_planner.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main([*argv, "--help"])
    return out.getvalue().rstrip()


def on_page_markdown(markdown: str, page, config, files) -> str:
    if MARKER not in markdown:
        return markdown
    from conic_planner.cli import COMMANDS

    parts = ["## conic-planner", "", "```text", help_text([]), "```", ""]
    for module in COMMANDS:
        name = module.__name__.rsplit(".", 1)[-1]
        parts += [f"## conic-planner {name}", "", "```text", help_text([name]), "```", ""]
    return markdown.replace(MARKER, "\n".join(parts))
