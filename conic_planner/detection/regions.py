"""Connected regions of the thresholded score map, each in its region of interest."""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.ellipse import Ellipse

__all__ = [
    "ELLIPSE_SCREEN",
    "MIN_PASS_FRACTION",
    "Region",
    "label_regions",
    "may_be_ellipses",
    "threshold_mask",
]


#: Every ellipse the moments method returns has at least this share of the pixel
#: centres inside it passing the threshold (or ``inscribed_fraction``, if lower).
#: The sub-pixel fit of a sharp-edged ellipse runs through partly covered
#: boundary pixels, some of which fall below the threshold; it is shrunk (both
#: semi-axes by the same amount) where fewer than this pass.
MIN_PASS_FRACTION = 0.95


#: The moment fit is tried only on regions whose outer contour lies within this
#: many pixels of their moment ellipse's boundary (:func:`may_be_ellipses`);
#: the fit itself then allows one pixel each way.
ELLIPSE_SCREEN = 3.0


class Region:
    """One connected region that passes the threshold, in its region of interest.

    ``score`` (float32), ``mask`` (all passing pixels) and ``region`` (this
    region's pixels, 8-connected) cover the ROI: the region's bounding box grown
    by :attr:`PAD` pixels, clipped to the image; ``offset`` is the ROI's top-left
    pixel (x, y); ``contour`` holds the points (x, y) of its outer contour, in ROI
    coordinates.
    """

    #: Margin of the ROI around the region's bounding box [pixels]. The moment fit's
    #: background ring lies 2–4 px outside the region (two 3 × 3 dilations, then two
    #: more), and one more pixel keeps that ring off the ROI's own edge.
    PAD = 5

    def __init__(self, score, mask8, labels, label: int, bbox, contour):
        H, W = score.shape
        x, y, w, h = bbox
        self.touches_border = x == 0 or y == 0 or x + w == W or y + h == H
        i0, j0 = max(0, x - self.PAD), max(0, y - self.PAD)
        i1, j1 = min(W, x + w + self.PAD), min(H, y + h + self.PAD)
        self.offset = (i0, j0)
        self.image_shape = (H, W)
        self.score = np.asarray(score[j0:j1, i0:i1], dtype=np.float32)
        self.mask = mask8[j0:j1, i0:i1].view(bool)
        self.frame_mask = mask8.view(bool)  # the whole frame's, shared
        self.box = (slice(j0, j1), slice(i0, i1))
        self.region = labels[self.box] == label
        self.area = int(np.count_nonzero(self.region))
        # The region's first pixel in raster order (x, y): in its top row, the first.
        self.first = (x + int(np.argmax(self.region[y - j0, x - i0 : x - i0 + w])), y)
        self.contour = contour.reshape(-1, 2) - (i0, j0)
        self.moments = None  # the region's cv2.moments, once computed

    def cut(self, frame: NDArray) -> NDArray:
        """``frame`` (an array of the image's size) cut to this region's ROI."""
        return frame[self.box]

    def to_image(self, e: Ellipse, intensity: float) -> Ellipse:
        """``e`` (ROI coordinates) in image coordinates, with ``intensity``."""
        return Ellipse(
            e.xc + self.offset[0], e.yc + self.offset[1], e.a, e.b, e.gamma_deg, intensity
        )


def may_be_ellipses(regions: list[Region]) -> list[bool]:
    """For each region, False when it surely is not an ellipse to within a pixel:
    a point of its outer contour lies more than :data:`ELLIPSE_SCREEN` pixels from
    the boundary of the region's own moment ellipse. A cheap test before the
    moment fit (False for a region cut by the image border, which the moment fit
    does not take). Each region's
    ``cv2.moments`` are kept in its ``moments``.

    ``√ℓ`` of the moment ellipse's form ℓ changes by at most 1/b per pixel (b its
    semi-minor axis), so a point with ``b·|√ℓ − 1| > d`` is more than d pixels
    from the boundary. The contours of all the regions are taken together.
    """
    out = [False] * len(regions)
    tested, forms = [], []
    for k, reg in enumerate(regions):
        if reg.touches_border:
            continue
        m = reg.moments = cv2.moments(reg.region.view(np.uint8), binaryImage=True)
        n = m["m00"]
        if n <= 0:
            continue
        # The shape matrix S = 4 Σ (Sheppard's 1/12 pixel² in Σ) and S⁻¹.
        sxx = 4.0 * (m["mu20"] / n + 1.0 / 12.0)
        syy = 4.0 * (m["mu02"] / n + 1.0 / 12.0)
        sxy = 4.0 * m["mu11"] / n
        det = sxx * syy - sxy * sxy
        if not det > 0.0:
            continue
        half = 0.5 * (sxx + syy)
        b = math.sqrt(max(half - math.sqrt(max(half * half - det, 0.0)), 0.0))
        tested.append(k)
        forms.append((m["m10"] / n, m["m01"] / n, sxx, syy, sxy, det, b))
    if not tested:
        return out
    counts = [len(regions[k].contour) for k in tested]
    cx, cy, sxx, syy, sxy, det, b = (np.repeat(v, counts) for v in zip(*forms, strict=True))
    points = np.concatenate([regions[k].contour for k in tested])
    dx, dy = points[:, 0] - cx, points[:, 1] - cy
    level = (syy * dx * dx - 2.0 * sxy * dx * dy + sxx * dy * dy) / det
    # b·|√ℓ − 1| at each point, its largest over each region's contour
    worst = np.maximum.reduceat(b * np.abs(np.sqrt(level) - 1.0), np.cumsum([0, *counts[:-1]]))
    for k, w in zip(tested, worst.tolist(), strict=True):
        out[k] = w <= ELLIPSE_SCREEN
    return out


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
    score`` (their order stays the raster order). Per frame: the threshold, the
    outer contours (OpenCV's ``findContours``: each region's box, and its contour
    for the moment fit's screen, :func:`may_be_ellipses`) and one labelling
    (``connectedComponents``). Where the labels outnumber the contours (islands in
    other regions' holes, which have no outer contour of the frame), the outer
    contours of the regions left without one are taken the same way, from their
    pixels alone, until every region has its own: a lookup of the labels and a
    ``findContours`` of a sparse frame, which cost less than labelling the frame
    with its statistics (``connectedComponentsWithStats``: 0.48 against 0.16 ms
    on the astronaut at 256², 2.1 against 0.6 ms at 512²). Per region: its ROI's
    compare with its label.
    """
    mask8 = threshold_mask(score, threshold)
    contours, _ = cv2.findContours(mask8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    count, labels = cv2.connectedComponents(mask8, connectivity=8, ltype=cv2.CV_32S)
    outer = {int(labels[c[0, 0, 1], c[0, 0, 0]]): c for c in contours}
    while count - 1 > len(outer):  # islands in the holes of others: no outer contour yet
        # Their pixels alone: a non-empty frame, so each pass adds a contour or more.
        left = np.ones(count, np.uint8)  # the regions without a contour so far
        left[0] = 0
        left[list(outer)] = 0
        more, _ = cv2.findContours(left[labels], cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        outer.update({int(labels[c[0, 0, 1], c[0, 0, 0]]): c for c in more})
    found = {k: (cv2.boundingRect(c), c) for k, c in outer.items()}
    regions = []
    for k, (bbox, contour) in found.items():
        if bbox[2] * bbox[3] < min_area:
            continue  # the region lies inside its box: it is smaller still
        reg = Region(score, mask8, labels, k, tuple(int(v) for v in bbox), contour)
        if reg.area >= max(min_area, 1):
            regions.append(reg)
    regions.sort(key=lambda r: (r.first[1], r.first[0]))  # raster order of the first pixel
    if max_regions is not None and len(regions) > max_regions:
        merit = [float(np.sum(r.score, where=r.region)) for r in regions]  # area × mean
        best = sorted(np.argsort(merit, kind="stable")[::-1][:max_regions])
        regions = [regions[k] for k in best]
    return regions
