"""The paper's detection route: Canny edges, then a least-squares ellipse fit to each
edge chain (OpenCV's ``fitEllipse``). Kept for comparison: it is accurate to about a
pixel and does not guarantee inscribed ellipses."""

from __future__ import annotations

import cv2
import numpy as np

from conic_planner.detection.pixels import RoiStack, intensities
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse

__all__ = ["MIN_CHAIN", "detect_canny"]

#: Edge pixels an edge chain needs before an ellipse is fitted to it: fewer give
#: fits dominated by the pixel grid.
MIN_CHAIN = 20


def detect_canny(score, threshold, min_area, min_axis, canny_low, canny_high) -> list[Ellipse]:
    """Ellipses fitted to the Canny edge chains of ``score`` that bound bright regions."""
    img8 = score if score.dtype == np.uint8 else np.clip(np.rint(score), 0, 255).astype(np.uint8)
    edges = cv2.Canny(img8, canny_low, canny_high, L2gradient=True)
    _, labels = cv2.connectedComponents(edges, connectivity=8)
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    stack = RoiStack([score >= threshold], [score])
    out: list[Ellipse] = []
    for idx in np.split(order, splits):
        if idx.size < MIN_CHAIN:
            continue
        pts = np.column_stack([cols[idx], rows[idx]]).astype(np.float32)
        (cx, cy), (width, height), angle = cv2.fitEllipse(pts)
        if not (np.isfinite([cx, cy, width, height, angle]).all() and width > 0 and height > 0):
            continue
        if np.pi * width * height / 4 < min_area:
            continue
        t = np.deg2rad(angle)
        uw = np.array([np.cos(t), np.sin(t)])  # OpenCV: the width axis, y down
        uh = np.array([-np.sin(t), np.cos(t)])
        shape = (width / 2) ** 2 * np.outer(uw, uw) + (height / 2) ** 2 * np.outer(uh, uh)
        try:
            e = Ellipse.from_shape((cx, cy), shape)
        except EllipseError:
            continue  # a degenerate (straight) chain
        if e.b < min_axis or stack.cover([e], [0]).shares()[0] < 0.5:
            continue  # too thin, or the edge of a dark region rather than a bright one
        if any(np.hypot(e.xc - o.xc, e.yc - o.yc) < 2.0 and abs(e.a - o.a) < 3.0 for o in out):
            continue  # the same region's edge chain seen twice
        out.append(e)
    levels = intensities(stack, out, [0] * len(out))
    return [e.with_intensity(v) for e, v in zip(out, levels, strict=True)]
