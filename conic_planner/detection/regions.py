"""Connected regions of the thresholded score map, each in its region of interest."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from ..ellipse import Ellipse

__all__ = ["Region", "label_regions", "pass_fraction", "pixel_stats"]


class Region:
    """One connected region that passes the threshold, in its region of interest.

    ``score``, ``mask`` (all passing pixels) and ``region`` (this region's pixels)
    are views or masks of the ROI: the region's bounding box grown by :attr:`PAD`
    pixels, clipped to the image; ``offset`` is the ROI's top-left pixel (x, y).
    """

    #: Margin of the ROI around the region's bounding box [pixels]. The moment fit's
    #: background ring lies 2–4 px outside the region (two 3 × 3 dilations, then two
    #: more), and one more pixel keeps that ring off the ROI's own edge.
    PAD = 5

    def __init__(self, score, mask8, labels, label: int, bbox, area: int):
        H, W = score.shape
        x, y, w, h = (int(v) for v in bbox)
        self.touches_border = x == 0 or y == 0 or x + w == W or y + h == H
        i0, j0 = max(0, x - self.PAD), max(0, y - self.PAD)
        i1, j1 = min(W, x + w + self.PAD), min(H, y + h + self.PAD)
        self.offset = (i0, j0)
        self.image_shape = (H, W)
        self.score = score[j0:j1, i0:i1]
        self.mask = mask8[j0:j1, i0:i1].view(bool)
        self.labels = labels[j0:j1, i0:i1]
        self.label = label
        self.region = self.labels == label
        self.area = int(area)

    def to_image(self, e: Ellipse, intensity: float) -> Ellipse:
        """``e`` (ROI coordinates) in image coordinates, with ``intensity``."""
        return Ellipse(
            e.xc + self.offset[0], e.yc + self.offset[1], e.a, e.b, e.gamma_deg, intensity
        )


def label_regions(
    score: NDArray[np.float32],
    threshold: float,
    min_area: float,
    max_regions: int | None,
) -> list[Region]:
    """The regions whose pixels score ≥ ``threshold`` (8-connected), at least
    ``min_area`` pixels each, in raster order of their first pixel.

    With ``max_regions``, only the best that many are kept, by ``area × mean
    score`` (their order stays the raster order).
    """
    mask8 = cv2.compare(score, float(threshold), cv2.CMP_GE) // 255  # 0/1 uint8
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask8, connectivity=8)
    if count <= 1:
        return []
    areas = stats[1:, cv2.CC_STAT_AREA]
    keep = np.flatnonzero(areas >= max(min_area, 1.0)) + 1
    if max_regions is not None and len(keep) > max_regions:
        sums = np.bincount(labels.ravel(), weights=score.ravel(), minlength=count)
        merit = sums[keep]  # area × mean score = the region's score sum
        keep = keep[np.argsort(-merit, kind="stable")[:max_regions]]
    # Raster order of each region's first pixel: its top row, then the first
    # column of that row that carries its label.
    tops = stats[keep, cv2.CC_STAT_TOP]
    firsts = []
    for k, top in zip(keep, tops, strict=True):
        left, width = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_WIDTH]
        row = labels[top, left : left + width]
        firsts.append(left + int(np.argmax(row == k)))
    order = np.lexsort((np.asarray(firsts), tops))
    return [
        Region(score, mask8, labels, int(keep[n]), stats[keep[n], :4], stats[keep[n], 4])
        for n in order
    ]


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
