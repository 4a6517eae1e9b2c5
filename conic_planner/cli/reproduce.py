"""The ``reproduce`` subcommand: the paper's Table 4 side by side."""

from __future__ import annotations

import argparse
import sys

from conic_planner.cli.common import paper_scenes

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Table 4 side by side; exit 1 if a selection differs",
    )
    parser.add_argument(
        "--from-images",
        action="store_true",
        help="render Scenes A-C, detect their ellipses, and plan from those",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from conic_planner.exceptions import InputError
    from conic_planner.fixtures.reproduce import (
        detected_scene_ellipses,
        format_table,
        reproduce_table4,
    )

    if args.from_images:
        try:
            detected = {s: detected_scene_ellipses(s) for s in ("A", "B", "C")}
        except InputError as exn:
            print(f"error: {exn}", file=sys.stderr)
            return 1
        print("Ellipses detected in the rendered scenes (pixels, degrees), next to Table 3:")
        for scene, ellipses in detected.items():
            for i, (found, ref) in enumerate(zip(ellipses, paper_scenes()[scene], strict=True)):
                print(
                    f"  {scene}{i + 1}: detected ({found.xc:7.2f}, {found.yc:7.2f}, "
                    f"{found.a:6.2f}, {found.b:6.2f}, {found.gamma_deg:7.2f}°, "
                    f"I={found.intensity:6.1f})  Table 3 "
                    f"({ref.xc:g}, {ref.yc:g}, {ref.a:g}, {ref.b:g}, {ref.gamma_deg:g}°, "
                    f"I={ref.intensity:g})"
                )
        rows = reproduce_table4(lambda ex: detected[ex.scene])
        source = "from the rendered scene images (image → detection → plan)"
    else:
        rows = reproduce_table4()
        source = "from Table 3's ellipses"
    print(f"Table 4 of Marquis & Woolsey, {source} (J normalised, eq. (13); X in m)")
    print(format_table(rows))
    differ = [r.example.name for r in rows if not r.selection_matches]
    if differ:
        names = ", ".join(f"Ex {n}" for n in differ)
        print(f"error: the selected cone differs from the paper's in {names}", file=sys.stderr)
        return 1
    return 0
