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
    "local_regions",
    "nearest_regions",
    "reaches",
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
#: Half the side of the window around the threat's image that
#: :func:`local_regions` searches, in threat radii (at least :data:`LOCAL_MIN_HALF` px).
LOCAL_WINDOW = 3.0
#: The smallest half side of that window [px].
LOCAL_MIN_HALF = 12.0
#: How near the threat's image [threat radii] an ellipse's rim must come to count
#: as reaching it (:func:`reaches`).
LOCAL_REACH = 2.0
#: Two ellipses closer than this in centre and semi-axes (summed) [px] are one.
SAME_ELLIPSE_PX = 0.5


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


def reaches(ellipses: list, pixel, radius_px: float) -> bool:
    """Whether the rim of one of ``ellipses`` comes within :data:`LOCAL_REACH` threat
    radii (``radius_px`` [px]) of the threat's ``pixel``, or holds it."""
    reach = LOCAL_REACH * radius_px
    px, py = float(pixel[0]), float(pixel[1])
    return any(math.hypot(e.xc - px, e.yc - py) - e.a <= reach for e in ellipses)


def local_regions(
    seen: NDArray[np.uint8], pixel, radius_px: float, found: list, threshold: float, min_area
) -> list:
    """Ellipses of the bright regions right around the threat's image that the
    frame's own do not give: the inscribed ellipses of the parts of regions in a
    window of :data:`LOCAL_WINDOW` threat radii around ``pixel`` (cut to the
    window, so each lies inside its region), those whose rim comes within
    :data:`LOCAL_REACH` radii of the pixel and that are not already in ``found``.

    A large region that is not an ellipse (a network of thin lines such as a
    brick wall's mortar) gets its one inscribed ellipse where it is largest,
    which may lie far across the frame from the threat: flying there costs
    seconds of transit against dark background, while the part of the region
    next to the threat is an ellipse a short move away.
    ``seen`` holds only what the camera saw: the frame with the pixels the fill
    wrote set dark (:func:`complete_threat`), so that no local ellipse rests on
    the fill's guess."""
    from conic_planner.detection import detect_ellipses

    H, W = seen.shape
    px, py = float(pixel[0]), float(pixel[1])
    half = max(LOCAL_WINDOW * radius_px, LOCAL_MIN_HALF)
    i0, i1 = max(0, math.floor(px - half)), min(W, math.ceil(px + half) + 1)
    j0, j1 = max(0, math.floor(py - half)), min(H, math.ceil(py + half) + 1)
    if i0 >= i1 or j0 >= j1:
        return []
    out = []
    for e in detect_ellipses(seen[j0:j1, i0:i1], threshold, min_area=min_area):
        e = e.shifted(i0, j0)
        if not reaches([e], pixel, radius_px):
            continue
        if not any(
            abs(e.xc - f.xc) + abs(e.yc - f.yc) + abs(e.a - f.a) + abs(e.b - f.b) < SAME_ELLIPSE_PX
            for f in found
        ):
            out.append(e)
    return out


def detect_regions(frame: NDArray[np.uint8], cfg, pixel=None, radius_px: float = 0.0) -> list:
    """The bright regions a loop plans on in ``frame``: the threat's disc (at its
    measured ``pixel``, of ``radius_px``) filled (:func:`complete_threat`, with
    ``cfg.mask_threat``), :func:`~conic_planner.detect_ellipses` at ``cfg``'s
    threshold and ``min_area``, less any ellipse more than
    :data:`MAX_FILLED_SHARE` of whose pixel centres the fill wrote (a guess of the
    hidden background, not a region seen); where none of those :func:`reaches`
    the threat's image, the ellipses of the regions' parts around it
    (:func:`local_regions`); and of them the
    :data:`~conic_planner.sim.config.MAX_REGIONS` nearest the threat's image
    (:func:`nearest_regions`). ``cfg`` is a validated
    :class:`~conic_planner.sim.SimConfig`.

    A frame ellipse at the threat's image is kept alone: parts of a large region
    next to it would lure nominal cones onto pieces a weaving threat then leaves
    (``cone/nominal`` on the skyline under weave, 1.00 → 0.91, seeds 1–5). The
    local regions are for a host that holds the plan's line of sight behind the
    latest estimate every step (``cfg.anchor = "estimate"``); one that flies each
    plan's own reference leaves a small piece next to the threat as the threat
    moves on (the closed-loop benchmark's 50 random scenarios with ``anchor =
    "plan"``: 0.98 (worst 0.80) without them, 0.96 (0.53) with them)."""
    from conic_planner.detection import detect_ellipses
    from conic_planner.detection.pixels import RoiStack

    seen, written = frame, None
    if cfg.mask_threat and pixel is not None:
        seen, written = complete_threat(frame, pixel, radius_px, cfg.threshold)
    found = detect_ellipses(seen, cfg.threshold, min_area=cfg.min_area)
    if written is not None:
        filled = RoiStack([written]).cover(found, [0] * len(found)).shares()
        found = [
            e for e, share in zip(found, filled.tolist(), strict=True) if share <= MAX_FILLED_SHARE
        ]
    local = cfg.anchor == "estimate" and pixel is not None and radius_px > 0.0
    if local and not reaches(found, pixel, radius_px):
        camera_seen = frame
        if written is not None:
            camera_seen = frame.copy()
            camera_seen[written] = 0
        found += local_regions(camera_seen, pixel, radius_px, found, cfg.threshold, cfg.min_area)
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
