"""The ``detect`` subcommand: bright elliptic regions of an image."""

from __future__ import annotations

import argparse

from conic_planner.cli.common import (
    add_detection_options,
    check_overlay,
    detect_in,
    read_image,
    write_overlay,
)

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser("detect", help="detect bright elliptic regions in a PNG or JPEG image")
    parser.add_argument("image", help="path of the image (PNG or JPEG; 8-bit gray or colour)")
    parser.add_argument("--json", action="store_true", help="print the ellipses as JSON")
    parser.add_argument(
        "--overlay", metavar="OUT.png", help="write the image with the ellipses drawn and numbered"
    )
    add_detection_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    code = check_overlay(args.overlay)
    if code is not None:
        return code
    image, code = read_image(args.image)
    if code is not None:
        return code
    ellipses, code = detect_in(args, image)
    if code is not None:
        return code
    if args.json:
        print(json.dumps([dataclasses.asdict(e) for e in ellipses], indent=2))
    else:
        print(f"{len(ellipses)} ellipse(s) in {args.image} ({image.shape[1]}x{image.shape[0]} px)")
        print(f"{'#':>3} {'xc':>9} {'yc':>9} {'a':>8} {'b':>8} {'gamma°':>8} {'intensity':>9}")
        for i, e in enumerate(ellipses):
            print(
                f"{i + 1:>3} {e.xc:9.2f} {e.yc:9.2f} {e.a:8.2f} {e.b:8.2f} "
                f"{e.gamma_deg:8.2f} {e.intensity:9.1f}"
            )
    if args.overlay:
        return write_overlay(args.overlay, image, ellipses) or 0
    return 0
