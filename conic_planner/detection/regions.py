"""Connected regions of the thresholded score map, each in its region of interest."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.ellipse import Ellipse

__all__ = [
    "Region",
    "label_regions",
    "pass_fraction",
    "pixel_stats",
    "region_intensity",
    "threshold_mask",
]


class Region:
    """One connected region that passes the threshold, in its region of interest.

    ``score`` (float32), ``mask`` (all passing pixels) and ``region`` (this
    region's pixels, 8-connected) cover the ROI: the region's bounding box grown
    by :attr:`PAD` pixels, clipped to the image; ``offset`` is the ROI's top-left
    pixel (x, y).
    """

    #: Margin of the ROI around the region's bounding box [pixels]. The moment fit's
    #: background ring lies 2–4 px outside the region (two 3 × 3 dilations, then two
    #: more), and one more pixel keeps that ring off the ROI's own edge.
    PAD = 5

    def __init__(self, score, mask8, bbox, first):
        H, W = score.shape
        x, y, w, h = (int(v) for v in bbox)
        self.touches_border = x == 0 or y == 0 or x + w == W or y + h == H
        i0, j0 = max(0, x - self.PAD), max(0, y - self.PAD)
        i1, j1 = min(W, x + w + self.PAD), min(H, y + h + self.PAD)
        self.offset = (i0, j0)
        self.image_shape = (H, W)
        self.score = np.asarray(score[j0:j1, i0:i1], dtype=np.float32)
        mask_roi = mask8[j0:j1, i0:i1]
        self.mask = mask_roi.view(bool)
        # Label the ROI alone: the region is the component through its first pixel.
        _, labels = cv2.connectedComponents(mask_roi, connectivity=8)
        self.region = labels == labels[first[1] - j0, first[0] - i0]
        self.area = int(np.count_nonzero(self.region))

    @property
    def free(self) -> NDArray[np.bool_]:
        """The ROI's pixels that do not pass the threshold."""
        return ~self.mask

    def to_image(self, e: Ellipse, intensity: float) -> Ellipse:
        """``e`` (ROI coordinates) in image coordinates, with ``intensity``."""
        return Ellipse(
            e.xc + self.offset[0], e.yc + self.offset[1], e.a, e.b, e.gamma_deg, intensity
        )


def threshold_mask(score: NDArray, threshold: float) -> NDArray[np.uint8]:
    """0/1 uint8 mask of ``score ≥ threshold`` (score uint8 or float32)."""
    if score.dtype == np.uint8:
        level = math.ceil(threshold)  # integer scores: s ≥ t ⇔ s ≥ ⌈t⌉
        if level > 255:
            return np.zeros(score.shape, np.uint8)
        return (score >= max(level, 0)).view(np.uint8)
    return cv2.compare(score, float(threshold), cv2.CMP_GE) // 255


def label_regions(
    score: NDArray,
    threshold: float,
    min_area: float,
    max_regions: int | None,
) -> list[Region]:
    """The regions whose pixels score ≥ ``threshold`` (8-connected), at least
    ``min_area`` pixels each, in raster order of their first pixel.

    With ``max_regions``, only the best that many are kept, by ``area × mean
    score`` (their order stays the raster order). The outer contours (OpenCV's
    ``findContours``, islands inside holes included) give each region's box and
    first pixel; each region is then labelled within its own ROI, so no pass
    over the whole frame is made beyond the threshold and the contours.
    """
    mask8 = threshold_mask(score, threshold)
    contours, _ = cv2.findContours(mask8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    candidates = []
    for c in contours:
        bbox = cv2.boundingRect(c)
        if bbox[2] * bbox[3] < min_area:
            continue  # the region lies inside its box: it is smaller still
        candidates.append((int(c[0, 0, 1]), int(c[0, 0, 0]), bbox))
    candidates.sort()  # raster order of the first pixel (findContours starts there)
    regions = []
    for y, x, bbox in candidates:
        reg = Region(score, mask8, bbox, (x, y))
        if reg.area >= max(min_area, 1):
            regions.append(reg)
    if max_regions is not None and len(regions) > max_regions:
        merit = [float(np.sum(r.score, where=r.region)) for r in regions]  # area × mean
        best = sorted(np.argsort(merit, kind="stable")[::-1][:max_regions])
        regions = [regions[k] for k in best]
    return regions


def pixel_stats(e: Ellipse, mask: NDArray[np.bool_], score=None, grow: float = 0.0):
    """``(n, n_pass, mean)``: how many pixel centres lie in ``e`` (semi-axes grown by
    ``grow``), how many of them pass (``mask``), and their mean ``score`` (NaN when
    no score is given or no centre lies inside)."""
    box, inside = e.pixels_inside(mask.shape, grow)
    n = np.count_nonzero(inside)
    n_pass = np.count_nonzero(mask[box] & inside)
    if n == 0 or score is None:
        return n, n_pass, float("nan")
    return n, n_pass, float(np.sum(score[box], where=inside) / n)


def pass_fraction(e: Ellipse, mask: NDArray[np.bool_]) -> float:
    """Share of the pixels whose centres lie in ``e`` that pass (``mask``)."""
    n, n_pass, _ = pixel_stats(e, mask)
    return n_pass / n if n else 0.0


def region_intensity(e: Ellipse, mask: NDArray[np.bool_], score) -> float:
    """The mean score of the passing pixels at least 1 px inside ``e`` (all its
    pixels for a small ellipse; the score at its centre pixel if it covers none)."""
    for grow in (-1.0, 0.0):
        if min(e.a, e.b) + grow > 0.0:
            box, inside = e.pixels_inside(mask.shape, grow)
            sel = inside & mask[box]
            if np.any(sel):
                return float(np.mean(score[box][sel]))
    H, W = mask.shape
    j = min(max(round(e.yc), 0), H - 1)
    i = min(max(round(e.xc), 0), W - 1)
    return float(score[j, i])
