"""From a camera frame to candidate ellipses (§III.A, §IV).

:func:`detect_ellipses` turns an image into the pixel ellipses of eq. (4) that the
planner takes. The default ``method="moments"``:

1. computes a per-pixel score map (:mod:`conic_planner.detection.visibility`; grayscale
   intensity by default) and thresholds it (:mod:`.image`);
2. labels the connected regions that pass (8-connectivity), dropping those
   smaller than ``min_area`` and keeping the best ``max_regions`` (:mod:`.regions`);
3. fits each region to sub-pixel accuracy from coverage-weighted moments
   (:mod:`.moments`), and keeps the fit when the region's edge is a sharp step
   (the coverage residual says so) and the region *is* that ellipse to within a
   pixel;
4. otherwise — a skyline, a gradient, a smooth-edged blob, a blob with a hole, a
   region cut by the image border — takes the largest inscribed ellipse of the
   thresholded region (:mod:`.inscribed`), in bounded time;
5. drops regions that cannot hold an ellipse of semi-minor axis ``min_axis``
   (lines, specks, thin rings), and never returns an ellipse fewer than
   :data:`MIN_PASS_FRACTION` of whose pixel centres pass the threshold.

``method="canny"`` is the paper's route (:mod:`.canny`).

Coordinates: pixel (column i, row j) is centred at ``(x, y) = (i, j)``; angles γ
are in degrees in eq. (4)'s convention (see :class:`~conic_planner.Ellipse`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from conic_planner.detection.canny import detect_canny
from conic_planner.detection.image import Metric, detection_score, prepare_image, score_map
from conic_planner.detection.inscribed import region_distances
from conic_planner.detection.moments import is_region_ellipse, moment_fits
from conic_planner.detection.pixels import RoiStack, intensities, shrink_all
from conic_planner.detection.regions import MIN_PASS_FRACTION, label_regions, may_be_ellipses
from conic_planner.detection.search import inscribed_ellipses
from conic_planner.exceptions import InputError
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.validation import as_bool, as_choice, as_in_range, as_int, as_positive, as_scalar

__all__ = ["MIN_PASS_FRACTION", "detect_ellipses", "prepare_image", "score_map"]

_METHODS = ("moments", "canny")


def detect_ellipses(
    image: ArrayLike,
    threshold: float = 128.0,
    metric: Metric | None = None,
    *,
    method: str = "moments",
    min_area: float = 25.0,
    min_axis: float = 1.0,
    max_regions: int | None = None,
    color_order: str = "rgb",
    inscribed_fraction: float = 0.99,
    strict_inscribed: bool = False,
    canny_low: float = 50.0,
    canny_high: float = 150.0,
) -> list[Ellipse]:
    """Detect bright background regions as pixel ellipses (eq. (4)).

    Never raises on a valid image, whatever its content: regions that yield no
    ellipse are left out.

    Args:
        image: A camera frame: uint8 (0–255) or float (0–1), gray, RGB or RGBA,
            any size from 1 × 1 (see :func:`prepare_image`; colour images become
            gray by BT.601 luma under the default metric).
        threshold: Score a pixel needs to count as good background (0–255 scale
            for the shipped metrics). Default 128, mid-gray.
        metric: Per-pixel score map (see :mod:`conic_planner.detection.visibility`); default
            grayscale intensity, the paper's metric.
        method: ``"moments"`` (sub-pixel, inscribed; default) or ``"canny"`` (the
            paper's edges + ellipse fit).
        min_area: Regions (and ellipses) smaller than this are dropped [pixels²].
        min_axis: Smallest semi-minor axis of a returned ellipse [pixels], > 0;
            default 1 px. Regions that cannot hold one are dropped.
        max_regions: Keep only the best this many regions, by ``area × mean
            score`` (None: all). A cluttered frame then costs what its best
            regions cost.
        color_order: ``"rgb"`` or ``"bgr"`` (OpenCV's ``imread`` order).
        inscribed_fraction: Share of pixels that must pass the threshold: in the
            moment fit shrunk by 1 px (to keep it), and in the inscribed ellipse
            of a region that is not a sharp-edged ellipse (moments method).
        strict_inscribed: Also shrink the sub-pixel fit of an elliptic region
            until ``inscribed_fraction`` of its pixels pass (by default it is
            shrunk only below :data:`MIN_PASS_FRACTION`): a few tenths of a
            pixel of semi-axis for the guarantee.
        canny_low: Canny's lower hysteresis threshold, ≥ 0 (canny method).
        canny_high: Canny's upper hysteresis threshold, ≥ ``canny_low``.

    Returns:
        One :class:`Ellipse` per region, in raster order of the regions' first
        pixel; ``intensity`` is the region's mean score (for a moment fit, over
        its pixels at least 1 px inside the boundary).

    Raises:
        ImageError: for an unusable image or score map; InputError for bad
            options.
    """
    method = as_choice("method", method, _METHODS)
    threshold = as_scalar("threshold", threshold)
    min_area = as_in_range("min_area", min_area, 0.0, np.inf, InputError, " pixels²")
    min_axis = as_positive("min_axis", min_axis)
    if max_regions is not None:
        max_regions = as_int("max_regions", max_regions, 1)
    fraction = as_in_range("inscribed_fraction", inscribed_fraction, 0.0, 1.0)
    if fraction == 0.0:
        raise InputError("inscribed_fraction must lie in (0, 1], got 0")
    strict = as_bool("strict_inscribed", strict_inscribed)
    canny_low = as_in_range("canny_low", canny_low, 0.0, np.inf)
    canny_high = as_in_range("canny_high", canny_high, 0.0, np.inf)
    if canny_high < canny_low:
        raise InputError(f"canny_high ({canny_high:g}) must be ≥ canny_low ({canny_low:g})")
    if not isinstance(color_order, str) or color_order not in ("rgb", "bgr"):
        prepare_image(image, color_order)  # raises the ImageError for color_order
    score = detection_score(image, metric, color_order)
    if method == "canny":
        return detect_canny(score, threshold, min_area, min_axis, canny_low, canny_high)
    return _detect_moments(score, threshold, min_area, min_axis, max_regions, fraction, strict)


def _detect_moments(score, threshold, min_area, min_axis, max_regions, fraction, strict):
    guarantee = min(MIN_PASS_FRACTION, fraction)
    need = fraction if strict else guarantee  # what a sharp fit must pass, else shrunk
    regions = label_regions(score, threshold, min_area, max_regions)
    fits: list = [None] * len(regions)
    shrink: list[int] = []
    # The moment fit only where the region may be an ellipse (a cheap test).
    maybe = [k for k, ok in enumerate(may_be_ellipses(regions)) if ok]
    for k, fit in zip(maybe, moment_fits([regions[k] for k in maybe]), strict=True):
        reg = regions[k]
        if fit is not None and fit.sharp:
            core = is_region_ellipse(fit, reg, fraction)
            if core is not None:
                fits[k] = (fit.ellipse, fit.pass_share, core)
                if fit.pass_share < need:
                    shrink.append(k)
    if shrink:
        stack = RoiStack([regions[k].mask for k in shrink])
        got = shrink_all(stack, [fits[k][0] for k in shrink], range(len(shrink)), need)
        for k, (e, passed) in zip(shrink, got, strict=True):
            fits[k] = (e, passed, fits[k][2])
    # Every other region's inscribed ellipse, searched together, on the distance
    # transform of the passing pixels (a region's pixel is nearest to a pixel
    # outside it at one that does not pass).
    rest = [k for k, f in enumerate(fits) if f is None]
    if rest:
        found = inscribed_ellipses(
            [regions[k].region for k in rest],
            fraction,
            min_axis,
            region_distances([regions[k] for k in rest]),
            [regions[k].moments for k in rest],
        )
        kept = [(k, got) for k, got in zip(rest, found, strict=True) if got is not None]
        stack = RoiStack([regions[k].mask for k, _ in kept], [regions[k].score for k, _ in kept])
        levels = intensities(stack, [got[0] for _, got in kept], range(len(kept)))
        for (k, (e, passed)), level in zip(kept, levels, strict=True):
            fits[k] = (e, passed, level)
    out = []
    for reg, fit in zip(regions, fits, strict=True):
        if fit is None:
            continue
        e, passed, level = fit
        if e.b < min_axis or e.area < min_area or passed < guarantee:
            continue
        out.append(reg.to_image(e, level))
    return out
