"""The ``conic-planner`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _reproduce(args: argparse.Namespace) -> int:
    from .exceptions import InputError
    from .reproduce import detected_scene_ellipses, format_table, reproduce_table4

    if args.from_images:
        try:
            detected = {s: detected_scene_ellipses(s) for s in ("A", "B", "C")}
        except InputError as exn:
            print(f"error: {exn}", file=sys.stderr)
            return 1
        print("Ellipses detected in the rendered scenes (pixels, degrees), next to Table 3:")
        for scene, ellipses in detected.items():
            for i, (ours, ref) in enumerate(zip(ellipses, paper_scenes()[scene], strict=True)):
                print(
                    f"  {scene}{i + 1}: detected ({ours.xc:7.2f}, {ours.yc:7.2f}, {ours.a:6.2f}, "
                    f"{ours.b:6.2f}, {ours.gamma_deg:7.2f}°, I={ours.intensity:6.1f})  Table 3 "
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


def paper_scenes():
    from . import paper

    return paper.SCENES


def _detect(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    from pathlib import Path

    import cv2

    from .detection import detect_ellipses
    from .exceptions import InputError
    from .visibility import clutter_penalized_intensity

    path = Path(args.image)
    if not path.is_file():
        print(f"error: cannot read {path}: no such file", file=sys.stderr)
        return 2
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        print(f"error: cannot decode {path} as an image (PNG or JPEG expected)", file=sys.stderr)
        return 2
    metric = clutter_penalized_intensity if args.metric == "clutter" else None
    try:
        ellipses = detect_ellipses(
            image, args.threshold, metric, method=args.method, color_order="bgr"
        )
    except InputError as exn:
        print(f"error: {path}: {exn}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([dataclasses.asdict(e) for e in ellipses], indent=2))
    else:
        print(f"{len(ellipses)} ellipse(s) in {path} ({image.shape[1]}x{image.shape[0]} px)")
        print(f"{'#':>3} {'xc':>9} {'yc':>9} {'a':>8} {'b':>8} {'gamma°':>8} {'intensity':>9}")
        for i, e in enumerate(ellipses):
            print(
                f"{i + 1:>3} {e.xc:9.2f} {e.yc:9.2f} {e.a:8.2f} {e.b:8.2f} "
                f"{e.gamma_deg:8.2f} {e.intensity:9.1f}"
            )
    if args.overlay:
        from .plotting import overlay_ellipses

        if not cv2.imwrite(str(args.overlay), overlay_ellipses(image, ellipses)):
            print(f"error: cannot write the overlay to {args.overlay}", file=sys.stderr)
            return 2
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
    rep.add_argument(
        "--from-images",
        action="store_true",
        help="render Scenes A-C, detect their ellipses, and plan from those",
    )
    rep.set_defaults(func=_reproduce)
    det = sub.add_parser("detect", help="detect bright elliptic regions in a PNG or JPEG image")
    det.add_argument("image", help="path of the image (PNG or JPEG; 8-bit gray or colour)")
    det.add_argument(
        "--threshold", type=float, default=128.0, help="score a pixel needs (0-255; default 128)"
    )
    det.add_argument("--json", action="store_true", help="print the ellipses as JSON")
    det.add_argument("--overlay", metavar="OUT.png", help="write the image with the ellipses drawn")
    det.add_argument("--method", choices=("moments", "canny"), default="moments")
    det.add_argument(
        "--metric",
        choices=("intensity", "clutter"),
        default="intensity",
        help="grayscale intensity (the paper's) or clutter-penalised intensity",
    )
    det.set_defaults(func=_detect)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
