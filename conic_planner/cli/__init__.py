"""The ``conic-planner`` command line: one module per subcommand, each with its
``add_parser`` and ``run``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from conic_planner.cli import detect, plan, reproduce, simulate, sweep

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``conic-planner`` parser, with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="conic-planner",
        description="Plan host positions that put a dark threat in front of bright background.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (reproduce, detect, plan, simulate, sweep):
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``conic-planner``: 0 on success, 1 when there is no result (a selection
    that differs, no usable cone), 2 on bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
