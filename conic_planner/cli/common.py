"""What the subcommands share: reading images and depth, numbers from the command line,
the overlay, and one-line errors (exit 2)."""

from __future__ import annotations

import sys

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = [
    "OVERLAY_FORMATS",
    "check_overlay",
    "detect_in",
    "error",
    "numbers",
    "paper_scenes",
    "read_depth",
    "read_image",
    "write_overlay",
    "xyz",
]


def paper_scenes():
    from conic_planner.fixtures import paper

    return paper.SCENES


#: Image formats the overlay can be written in (OpenCV's encoders, by extension).
OVERLAY_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def read_image(path_text: str):
    """``(image, None)`` in OpenCV's BGR order, or ``(None, exit code)``."""
    from pathlib import Path

    import cv2

    path = Path(path_text)
    if not path.is_file():
        return None, error(f"cannot read {path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None, error(f"cannot decode {path} as an image (PNG or JPEG expected)")
    return image, None


def read_depth(path_text: str):
    """``(depth [m], None)`` from a ``.npy`` of metres or a 16-bit PNG/TIFF of
    millimetres (0: no depth, as depth cameras write it), or ``(None, exit code)``."""
    from pathlib import Path

    import numpy as np

    path = Path(path_text)
    if not path.is_file():
        return None, error(f"cannot read the depth image {path}: no such file")
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exn:
            return None, error(f"cannot read the depth image {path}: {exn}")
    else:
        import cv2

        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            return None, error(f"cannot decode the depth image {path} (.npy, PNG or TIFF)")
        if depth.dtype == np.uint16:
            depth = np.where(depth > 0, depth / 1000.0, np.nan)  # millimetres, 0 = none
    if depth.ndim != 2 or depth.dtype.kind not in "uif":
        return None, error(
            f"the depth image {path} must be one channel of numbers, got shape {depth.shape} "
            f"and dtype {depth.dtype}"
        )
    return depth.astype(float), None


def check_overlay(path_text: str | None) -> int | None:
    """None if the overlay can be written there, else the exit code (2)."""
    if path_text is None:
        return None
    from pathlib import Path

    path = Path(path_text)
    if path.suffix.lower() not in OVERLAY_FORMATS:
        return error(
            f"cannot write the overlay to {path}: unknown image extension "
            f"{path.suffix or '(none)'}; use one of {', '.join(OVERLAY_FORMATS)}"
        )
    if not path.parent.is_dir():
        return error(f"cannot write the overlay to {path}: no such directory {path.parent}")
    return None


def write_overlay(path_text: str, image, ellipses) -> int | None:
    import cv2

    from conic_planner.plotting.overlay import overlay_ellipses

    try:
        ok = cv2.imwrite(str(path_text), overlay_ellipses(image, ellipses))
    except cv2.error:
        ok = False
    if not ok:
        return error(f"cannot write the overlay to {path_text}: the file could not be written")
    return None


def detect_in(args, image) -> tuple[list, int | None]:
    from conic_planner.detection import detect_ellipses
    from conic_planner.detection.visibility import clutter_penalized_intensity
    from conic_planner.exceptions import InputError

    metric = clutter_penalized_intensity if args.metric == "clutter" else None
    try:
        found = detect_ellipses(
            image, args.threshold, metric, method=args.method, color_order="bgr"
        )
    except InputError as exn:
        return [], error(f"{args.image}: {exn}")
    return found, None


def numbers(text: str, counts: tuple[int, ...], name: str) -> list[float]:
    """``text`` ("1,2,3") as floats, one of ``counts`` of them, or InputError."""
    import math

    from conic_planner.exceptions import InputError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exn:
        raise InputError(f"--{name} must be comma-separated numbers, got {text!r}") from exn
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        want = " or ".join(str(c) for c in counts)
        raise InputError(f"--{name} must be {want} finite numbers, got {text!r}")
    return values


def xyz(x) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in x) + ")"
