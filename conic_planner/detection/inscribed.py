"""The largest inscribed ellipse of a thresholded region: its criterion and parts.

For a region that is not a sharp-edged ellipse (a skyline, a gradient, a blob
with a hole, a smooth-edged blob, a region cut by the image border) the detector
returns the largest-area ellipse whose pixel centres pass the threshold, so that
a line of sight through it lands on good background.

The criterion works on the region's *edge points*, halfway between each pixel
outside the region and each of its 8 neighbours inside. For a centre c, an
orientation θ and an aspect ``e^{2ρ}``, the largest admissible scale is
``t² = min_q (u² e^{−2ρ} + v² e^{2ρ})`` over the edge points q (u, v their
offsets from c along the axes), and the area is ``π t²``: the product of the
candidate's row (:func:`weight_rows`) with the points' :func:`features`. The
search (:mod:`conic_planner.detection.search`, all regions of a frame at once) is
bounded:

1. the distance transform gives the largest inscribed disc (radius r0, centre
   c0). An ellipse of semi-minor axis b holds a disc of radius b, so a region with
   ``r0 ≤ min_axis`` is dropped, and no ellipse with ``a/b ≤`` :data:`ASPECT_MAX`
   reaches farther than ``ASPECT_MAX · r0`` from its centre: only the edge points
   in that window around the candidate centres count, whatever the region's size;
2. a fixed grid of candidates (2 centres × 8 orientations × 4 aspects, from the
   region's own moments) is scored at once, about the largest disc and about up
   to four more starts on the region's other parts
   (:func:`~conic_planner.detection.search.other_starts`);
3. a pattern search refines the best, at most :data:`MAX_ITERATIONS` rounds of 8
   moves;
4. a bisection on a common shrink of both semi-axes
   (:func:`~conic_planner.detection.pixels.shrink_all`, at most 12 steps, each one
   pass over the bounding boxes of every ellipse of the frame still shrinking)
   makes sure that ``fraction`` of the pixel centres inside pass.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ASPECT_MAX",
    "CALL_PIXELS",
    "MAX_ITERATIONS",
    "RHO_MAX",
    "distance_to_outside",
    "edge_points",
    "features",
    "region_distances",
    "weight_rows",
]

#: Largest axis ratio a/b searched. It bounds the search window (see the module
#: docstring); a region longer than this relative to its width (a long horizon
#: band) gets an ellipse of this ratio.
ASPECT_MAX = 16.0
#: The largest |ρ| searched: ``½ ln ASPECT_MAX`` (the aspect is ``e^{2ρ}``).
RHO_MAX = 0.5 * math.log(ASPECT_MAX)

#: Rounds of the pattern search (each halves the steps when no move improves).
MAX_ITERATIONS = 40

#: The pattern search stops when its centre step falls below this [pixels]; the
#: final shrink makes the result safe whatever is left.
STEP_TOLERANCE = 0.05


def distance_to_outside(region: NDArray[np.bool_]) -> NDArray[np.float32]:
    """The exact Euclidean distance [pixels] from each pixel centre of ``region`` to
    the nearest pixel centre outside it (or outside the array), 0 outside; float32,
    of ``region``'s shape.

    OpenCV's ``distanceTransform(DIST_L2, DIST_MASK_PRECISE)``, run by OpenCV's own
    code: with Intel IPP enabled (the default of the PyPI wheels) that call goes to
    ``ippiTrueDistanceTransform``, whose values change from call to call by a few
    10⁻⁶ pixels (opencv/opencv#24082, open), enough to move the inscribed search's
    start between tied maxima, so that the same frame would not always give the
    same ellipse. ``cv2.ipp.setUseIPP`` is per thread; it is restored afterwards.
    """
    padded = cv2.copyMakeBorder(
        np.ascontiguousarray(region).view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0
    )
    ipp = cv2.ipp.useIPP()
    cv2.ipp.setUseIPP(False)
    try:
        dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    finally:
        cv2.ipp.setUseIPP(ipp)
    return dist[1:-1, 1:-1]


#: The cost of one distance transform call beyond its pixels, in pixels of the
#: transform (about 8 µs against 5 ns a pixel without IPP, measured on the
#: shipped photographs): :func:`region_distances` takes each region's own
#: transform while their pixels and calls cost less than the frame's.
CALL_PIXELS = 1600


def region_distances(regions) -> list[NDArray[np.float32]]:
    """:func:`distance_to_outside` of the passing pixels, cut to each region's ROI
    (:class:`~conic_planner.detection.regions.Region`: ``mask`` the ROI's passing
    pixels, ``frame_mask`` the frame's): of each ROI alone where that costs less
    than the whole frame's (:data:`CALL_PIXELS`), the same values either way.

    The ROI is the region's box grown by ``Region.PAD`` ≥ 1 pixels. From a pixel
    of the region, a digital straight line leaves the region first at a pixel
    8-adjacent to one of its own, which cannot pass (it would belong to the
    region), and that pixel lies inside the box's one-pixel ring, nearer than the
    ROI's edge: so the nearest pixel centre that does not pass is one of the ROI.
    """
    frame = regions[0].frame_mask.size
    if sum(r.mask.size + CALL_PIXELS for r in regions) >= frame:
        dist = distance_to_outside(regions[0].frame_mask)
        return [r.cut(dist) for r in regions]
    return [distance_to_outside(r.mask) for r in regions]


def edge_points(region: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Edge points (x, y) of ``region``: halfway between each pixel outside the
    region (or outside the array) and each of its 8 neighbours inside it, each
    point once.

    Each is the midpoint of a pair of neighbours one in and one out: of a row pair
    (x + ½, y), of a column pair (x, y + ½), or of either diagonal of a 2 × 2 block
    (its centre, which both diagonals share). So three comparisons of the framed
    array (OpenCV's ``compare`` and ``findNonZero``) find them all, each once:
    index k of a comparison is the pair of framed pixels k and k + 1, at x (or y)
    = k − ½. The points come as row pairs, column pairs, then blocks, each in
    raster order.
    """
    f = cv2.copyMakeBorder(
        np.ascontiguousarray(region).view(np.uint8), 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0
    )
    rows = cv2.findNonZero(cv2.compare(f[1:-1, :-1], f[1:-1, 1:], cv2.CMP_NE))
    cols = cv2.findNonZero(cv2.compare(f[:-1, 1:-1], f[1:, 1:-1], cv2.CMP_NE))
    diag = cv2.compare(f[:-1, :-1], f[1:, 1:], cv2.CMP_NE)
    anti = cv2.compare(f[:-1, 1:], f[1:, :-1], cv2.CMP_NE)
    blocks = cv2.findNonZero(cv2.bitwise_or(diag, anti))
    parts = [
        found.reshape(-1, 2) + shift
        for found, shift in ((rows, (-0.5, 0.0)), (cols, (0.0, -0.5)), (blocks, (-0.5, -0.5)))
        if found is not None
    ]
    return np.concatenate(parts) if parts else np.zeros((0, 2))


def features(dx: NDArray[np.float64], dy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The columns ``(x², 2xy, y², −2x, −2y, 1)`` of the points ``(dx, dy)`` (6 × N):
    the quadratic form of any ellipse at every point is then one matrix product
    with its row (:func:`weight_rows`)."""
    out = np.empty((6, len(dx)))
    np.multiply(dx, dx, out=out[0])
    np.multiply(2.0 * dx, dy, out=out[1])
    np.multiply(dy, dy, out=out[2])
    np.multiply(-2.0, dx, out=out[3])
    np.multiply(-2.0, dy, out=out[4])
    out[5] = 1.0
    return out


def weight_rows(params, x0, y0, out=None) -> NDArray[np.float64]:
    """The rows ``(..., 6)`` that give ``u² e^{−2ρ} + v² e^{2ρ}`` for the ellipses
    ``(cx, cy, ρ, θ)`` of ``params`` ``(..., 4)`` from :func:`features` of points
    taken about ``(x0, y0)`` (broadcast): the form ``P dx² + 2Q dx dy + R dy²`` of
    the rotated axes, expanded about each ellipse's centre. Written into ``out``
    (``(..., 6)``) when it is given."""
    cx, cy, rho, theta = params[..., 0], params[..., 1], params[..., 2], params[..., 3]
    c, s = np.cos(theta), np.sin(theta)
    alpha, beta = np.exp(-2.0 * rho), np.exp(2.0 * rho)
    P = alpha * c * c + beta * s * s
    Q = (beta - alpha) * c * s
    R = alpha * s * s + beta * c * c
    dx, dy = cx - x0, cy - y0
    gx, gy = P * dx + Q * dy, Q * dx + R * dy
    if out is None:
        return np.stack([P, Q, R, gx, gy, gx * dx + gy * dy], axis=-1)
    out[..., 0], out[..., 1], out[..., 2], out[..., 3], out[..., 4] = P, Q, R, gx, gy
    out[..., 5] = gx * dx + gy * dy
    return out
