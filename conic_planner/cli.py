"""The ``conic-planner`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _reproduce(args: argparse.Namespace) -> int:
    from .reproduce import format_table, reproduce_table4

    rows = reproduce_table4()
    print("Table 4 of Marquis & Woolsey, from Table 3's ellipses (J normalised, eq. (13); X in m)")
    print(format_table(rows))
    differ = [r.example.name for r in rows if not r.selection_matches]
    if differ:
        names = ", ".join(f"Ex {n}" for n in differ)
        print(f"error: the selected cone differs from the paper's in {names}", file=sys.stderr)
        return 1
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="conic-planner",
        description="Plan host positions that put a dark threat in front of bright background.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Table 4 side by side; exit 1 if a selection differs",
    )
    rep.set_defaults(func=_reproduce)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
