"""The ``conic-planner`` command line: one module per subcommand, each with its
``add_parser`` and ``run``.

Every bad value gives one line on stderr (``error: …``, with ``see
conic-planner plan --help`` for a bad argument) and exit 2, before any long work starts. Vector
options take a leading minus as typed (``--threat -5,0,50``) or in the ``=`` form
(``--threat=-5,0,50``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from conic_planner.cli import detect, fly, plan, reproduce, simulate, sweep
from conic_planner.cli.common import Parser, join_vectors

__all__ = ["COMMANDS", "build_parser", "main"]

#: The subcommands' modules, in the order ``--help`` lists them.
COMMANDS = (reproduce, detect, plan, simulate, sweep, fly)


def build_parser() -> Parser:
    """The ``conic-planner`` parser, with every subcommand."""
    parser = Parser(
        prog="conic-planner",
        description="Plan host positions that put a dark threat in front of bright background.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``conic-planner``: 0 on success, 1 when there is no result (a selection
    that differs, no usable cone), 2 on bad input."""
    parser = build_parser()
    try:
        args = parser.parse_args(join_vectors(sys.argv[1:] if argv is None else list(argv)))
    except SystemExit as exn:  # --help (0) or a bad argument (2), already printed
        return 0 if exn.code is None else int(exn.code)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
