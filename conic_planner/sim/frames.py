"""The loop's view of its frames: the gimbal's camera, the threat's disc filled
before detection, the regions detected for the planner, and the time a step
spends reading its frame."""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.camera import Camera
from conic_planner.sim.config import FOCAL_PX, IMAGE_SIZE, MAX_REGIONS

__all__ = [
    "FILL_MARGIN",
    "FILL_REACH",
    "MAX_FILLED_SHARE",
    "camera_at",
    "complete_threat",
    "detect_regions",
    "fill_threat",
    "frames_of",
    "gimbal",
    "nearest_regions",
    "reading_ms",
]


#: The fill's margin beyond the threat's disc [px]: 3σ of the measured pixel's noise
#: (0.5 px), so that the disc covers the silhouette and its anti-aliased rim.
FILL_MARGIN = 1.5
#: The inpainting's neighbourhood [px] (``cv2.inpaint``'s radius).
FILL_REACH = 3
#: The largest share of an ellipse's pixel centres that may be the fill's own
#: pixels (:func:`complete_threat`): at least half of a region the loop plans on
#: is seen. On a texture finer than the threat's disc (grass, gravel) the
#: inpainting turns the disc into a bright blob of its own size, which detection
#: would take for a region right behind the threat, about half of it dark in
#: truth. A region 2.5 times the threat's apparent radius, completed through the
#: disc, has about a quarter of its pixels in it and is kept; one under about 1.6
#: times, centred on the threat, is left out like one the threat hides whole (the
#: cone policy holds its plan while its point is behind the threat,
#: :func:`~conic_planner.sim.view.occluded`).
MAX_FILLED_SHARE = 0.5


def fill_threat(
    frame: NDArray[np.uint8],
    pixel,
    radius_px: float,
    threshold: float = 128.0,
    margin: float = FILL_MARGIN,
) -> NDArray[np.uint8]:
    """``frame`` with the threat's pixels completed from what surrounds them, for
    detection: the first part of :func:`complete_threat`."""
    return complete_threat(frame, pixel, radius_px, threshold, margin)[0]


def complete_threat(
    frame: NDArray[np.uint8],
    pixel,
    radius_px: float,
    threshold: float = 128.0,
    margin: float = FILL_MARGIN,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_] | None]:
    """``(filled, written)``: ``frame`` with the threat's pixels completed from
    what surrounds them, for detection, and the mask of the pixels the fill wrote
    (None where it wrote none).

    The threat is an occluder: the pixels it covers are unknown background, and a
    bright region with the threat's dark hole in it is not an ellipse (detection
    would fall back to an inscribed ellipse beside the threat, and the next plan
    would move the threat off the region it is in front of). The pipeline knows
    where the threat is (its measured pixel) and how large (``radius_px = f·r/ρ``
    from its measured range ρ). Where the ring 1–4 px outside the disc of
    ``radius_px + margin`` is mostly bright (its median ≥ ``threshold``: the threat
    inside a region larger than itself, or on its rim), the disc is filled with
    that median. Otherwise the disc's pixels darker than ``threshold`` (the
    threat, and any dark background beside it) are inpainted from their
    neighbours (OpenCV's Navier–Stokes inpainting, :data:`FILL_REACH` px), which
    continues a region the threat is in front of through it down to regions about
    twice the disc's radius (the visible rim of a smaller one is within the
    measurement's noise), and leaves dark background dark. The written pixels are
    a guess: :func:`detect_regions` keeps no ellipse that rests mostly on them
    (:data:`MAX_FILLED_SHARE`). ``filled`` is a new array (``frame`` is unchanged)
    or ``frame`` itself where nothing is written.
    """
    import cv2

    H, W = frame.shape
    cx, cy = float(pixel[0]), float(pixel[1])
    inner = radius_px + margin
    outer = inner + 4.0
    pad = max(outer, inner + 2 * FILL_REACH) + 1
    i0, i1 = max(0, math.floor(cx - pad)), min(W, math.ceil(cx + pad) + 1)
    j0, j1 = max(0, math.floor(cy - pad)), min(H, math.ceil(cy + pad) + 1)
    if i0 >= i1 or j0 >= j1:
        return frame, None
    patch = frame[j0:j1, i0:i1]
    jj, ii = np.ogrid[j0:j1, i0:i1]
    r2 = (ii - cx) ** 2 + (jj - cy) ** 2
    disc = r2 <= inner * inner
    ring = (r2 > (inner + 1.0) ** 2) & (r2 <= outer * outer)
    if not disc.any():
        return frame, None
    out = frame.copy()
    written = np.zeros(frame.shape, bool)
    if ring.any():
        level = float(np.median(patch[ring]))
        if level >= threshold:  # the threat inside a bright region: fill it bright
            out[j0:j1, i0:i1][disc] = np.uint8(level)
            written[j0:j1, i0:i1] = disc
            return out, written
    mask = disc & (patch < threshold)
    if not mask.any():
        return frame, None
    out[j0:j1, i0:i1] = cv2.inpaint(
        np.ascontiguousarray(patch), mask.astype(np.uint8), FILL_REACH, cv2.INPAINT_NS
    )
    written[j0:j1, i0:i1] = mask
    return out, written


def nearest_regions(ellipses: list, pixel, count: int) -> list:
    """The ``count`` ellipses of a frame whose rims lie nearest the threat's pixel
    (``‖c − pixel‖ − a`` [px], 0 for one the pixel is inside), nearest first; all
    of them when ``pixel`` is None or there are no more than ``count``. A region near the
    threat's image is one the host reaches with a short move, where one across the
    frame costs a transit of the line of sight across the background."""
    if pixel is None or len(ellipses) <= count:
        return list(ellipses)
    px, py = float(pixel[0]), float(pixel[1])

    def gap(e) -> float:
        return max(0.0, math.hypot(e.xc - px, e.yc - py) - e.a)

    return sorted(ellipses, key=gap)[:count]


def detect_regions(frame: NDArray[np.uint8], cfg, pixel=None, radius_px: float = 0.0) -> list:
    """The bright regions a loop plans on in ``frame``: the threat's disc (at its
    measured ``pixel``, of ``radius_px``) filled (:func:`fill_threat`, with
    ``cfg.mask_threat``), :func:`~conic_planner.detect_ellipses` at ``cfg``'s
    threshold and ``min_area``, and the :data:`~conic_planner.sim.config.MAX_REGIONS`
    nearest the threat's image (:func:`nearest_regions`), less any ellipse more
    than :data:`MAX_FILLED_SHARE` of whose pixel centres the fill wrote (a guess
    of the hidden background, not a region seen). ``cfg`` is a validated
    :class:`~conic_planner.sim.SimConfig`."""
    from conic_planner.detection import detect_ellipses
    from conic_planner.detection.regions import pass_fraction

    seen, written = frame, None
    if cfg.mask_threat and pixel is not None:
        seen, written = complete_threat(frame, pixel, radius_px, cfg.threshold)
    found = detect_ellipses(seen, cfg.threshold, min_area=cfg.min_area)
    if written is not None:
        found = [e for e in found if pass_fraction(e, written) <= MAX_FILLED_SHARE]
    return nearest_regions(found, pixel, MAX_REGIONS)


def reading_ms(clock: dict) -> float:
    """The step's time so far in reading its frame [ms]: detection, the wait for the
    frame and its finish (charged to those, not to the policy that read it)."""
    return clock["detect_ms"] + clock["wait_ms"] + clock["finish_ms"]


def frames_of(job, clock: dict) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """``(clean, noisy)`` of a :class:`~conic_planner.sim.render.RenderJob`, the first
    call's wait and finish added to ``clock`` (``wait_ms``, ``finish_ms``)."""
    first = not job.finished
    frames = job.result()
    if first:
        clock["wait_ms"] += 1e3 * job.wait_s
        clock["finish_ms"] += 1e3 * job.finish_s
        clock["thread_ms"] += 1e3 * job.thread_s
    return frames


@functools.cache
def gimbal():
    """The loop's camera (intrinsics; its pose is set per frame)."""
    return Camera(1.0, FOCAL_PX, FOCAL_PX, (IMAGE_SIZE[0] - 1) / 2, (IMAGE_SIZE[1] - 1) / 2)


def camera_at(position, target):
    return gimbal().looking_at(target, position=position)
