"""What the subcommands share: reading images and depth, numbers from the command line,
the overlay, and one-line errors (exit 2)."""

from __future__ import annotations

import argparse
import re
import sys

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = [
    "OVERLAY_FORMATS",
    "PROGRESS_EVERY",
    "VECTOR_OPTIONS",
    "HelpFormatter",
    "Parser",
    "Progress",
    "add_detection_options",
    "check_output",
    "check_overlay",
    "detect_in",
    "error",
    "join_vectors",
    "load_image",
    "numbers",
    "paper_scenes",
    "read_depth",
    "read_image",
    "vector",
    "write_overlay",
    "xyz",
]


#: The options that take comma-separated numbers (filled by :func:`vector`).
VECTOR_OPTIONS: set[str] = set()

#: A value that starts like a negative number: ``-5,0,50``, ``-.5``, ``-1e3,2``.
NEGATIVE = re.compile(r"^-(\d|\.\d)")


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """argparse's help with every option's default (none shown for flags and
    options without one), descriptions and epilogues as written."""

    def _get_help_string(self, action):
        if action.default in (None, False) or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr and exit 2."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        print(f"error: {message}; see {self.prog} --help", file=sys.stderr)
        raise SystemExit(2)


def vector(parser, flag: str, **kwargs) -> None:
    """Add ``flag``, an option of comma-separated numbers (``--threat X,Y,Z``), which
    may start with a minus (``--threat -5,0,50``)."""
    VECTOR_OPTIONS.add(flag)
    parser.add_argument(flag, **kwargs)


def join_vectors(argv: list[str]) -> list[str]:
    """``argv`` with each vector option and a following negative value joined
    (``--threat -5,0,50`` → ``--threat=-5,0,50``), which argparse would take for an
    option."""
    out: list[str] = []
    k = 0
    while k < len(argv):
        token = argv[k]
        if token in VECTOR_OPTIONS and k + 1 < len(argv) and NEGATIVE.match(argv[k + 1]):
            out.append(f"{token}={argv[k + 1]}")
            k += 2
            continue
        out.append(token)
        k += 1
    return out


def check_output(path_text: str | None, what: str, force: bool = True) -> str | None:
    """None if a file can be written at ``path_text`` (its directory exists and is
    writable; an existing file only with ``force``), else why not."""
    if path_text is None:
        return None
    import os
    from pathlib import Path

    path = Path(path_text)
    parent = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        return f"cannot write {what} to {path}: it is a directory"
    if not parent.is_dir():
        return f"cannot write {what} to {path}: no such directory {parent}"
    if not os.access(parent, os.W_OK):
        return f"cannot write {what} to {path}: the directory {parent} is not writable"
    if path.exists() and not force:
        return f"{path} exists: pass --force to overwrite it"
    return None


#: Seconds between progress lines when stderr is not a terminal.
PROGRESS_EVERY = 5.0


class Progress:
    """Progress of a long run on stderr: tqdm's bar on a terminal, otherwise one
    line every :data:`PROGRESS_EVERY` seconds (``simulate cone: 120/300 steps,
    12 s``); nothing when ``quiet``. Use as a context manager; call :meth:`step`
    once a step."""

    def __init__(self, total: int, label: str, quiet: bool = False, unit: str = "steps") -> None:
        self.total, self.label, self.quiet, self.unit = int(total), label, bool(quiet), unit
        self.done = 0
        self.bar = None

    def __enter__(self) -> Progress:
        import time

        self.start = self.last = time.monotonic()
        if not self.quiet and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, desc=self.label, file=sys.stderr)
        return self

    def step(self, *_) -> None:
        """One step done."""
        import time

        self.done += 1
        if self.bar is not None:
            self.bar.update(1)
            return
        now = time.monotonic()
        if not self.quiet and now - self.last >= PROGRESS_EVERY:
            self.last = now
            print(
                f"{self.label}: {self.done}/{self.total} {self.unit}, {now - self.start:.0f} s",
                file=sys.stderr,
                flush=True,
            )

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.close()


def paper_scenes():
    from conic_planner.fixtures import paper

    return paper.SCENES


#: Image formats the overlay can be written in (OpenCV's encoders, by extension).
OVERLAY_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def error(message: str, code: int = 2) -> int:
    """Print ``message`` as one line on stderr; return ``code`` (default 2, the exit
    code of bad input)."""
    print(f"error: {' '.join(str(message).split())}", file=sys.stderr)
    return code


def add_limit_options(parser, defaults, where: str = "") -> None:
    """``--max-speed`` and ``--max-accel``, the host's per-axis limits, with the
    defaults of ``defaults`` (a :class:`~conic_planner.sim.SimConfig`); ``where``
    ends their help."""
    parser.add_argument(
        "--max-speed",
        type=float,
        default=defaults.max_speed,
        help=f"host speed limit per axis{where} [m/s]",
    )
    parser.add_argument(
        "--max-accel",
        type=float,
        default=defaults.max_accel,
        help=f"host acceleration limit per axis{where} [m/s²]",
    )


def load_image(path_text: str):
    """The image at ``path_text`` in OpenCV's BGR order, 8 bits a channel, or
    ImageError. A 16-bit image is scaled to 8 bits (``round(v / 257)``: 65535 → 255)."""
    from pathlib import Path

    import cv2
    import numpy as np

    from conic_planner.exceptions import ImageError

    path = Path(path_text)
    if path.is_dir():
        raise ImageError(f"cannot read {path}: it is a directory, not an image file")
    if not path.is_file():
        raise ImageError(f"cannot read {path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ImageError(f"cannot decode {path} as an image (PNG or JPEG expected)")
    if image.dtype == np.uint16:
        image = np.rint(image / 257.0).astype(np.uint8)
    return image


def read_image(path_text: str):
    """``(image, None)`` (:func:`load_image`), or ``(None, exit code)`` with the error
    printed."""
    from conic_planner.exceptions import ImageError

    try:
        return load_image(path_text), None
    except ImageError as exn:
        return None, error(str(exn))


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
    """None if the overlay can be written there (an image extension, and
    :func:`check_output`), else the exit code (2)."""
    if path_text is None:
        return None
    from pathlib import Path

    path = Path(path_text)
    if path.suffix.lower() not in OVERLAY_FORMATS:
        return error(
            f"cannot write the overlay to {path}: unknown image extension "
            f"{path.suffix or '(none)'}; use one of {', '.join(OVERLAY_FORMATS)}"
        )
    problem = check_output(path_text, "the overlay")
    return None if problem is None else error(problem)


def add_detection_options(parser) -> None:
    """``--threshold``, ``--method`` and ``--metric``: the options :func:`detect_in`
    reads (``detect`` and ``plan``)."""
    parser.add_argument(
        "--threshold", type=float, default=128.0, help="score a pixel needs to be bright (0-255)"
    )
    parser.add_argument(
        "--method",
        choices=("moments", "canny"),
        default="moments",
        help="sub-pixel moments of the largest inscribed ellipse, or the paper's Canny + fit",
    )
    parser.add_argument(
        "--metric",
        choices=("intensity", "clutter"),
        default="intensity",
        help="grayscale intensity (the paper's) or clutter-penalised intensity",
    )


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
    if not 0.0 <= args.threshold <= 255.0:  # NaN fails too
        return [], error(f"--threshold must lie in [0, 255], got {args.threshold:g}")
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
