"""The loop's view of its frames: the gimbal's camera, the threat's disc filled
before detection, and the time a step spends reading its frame."""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import NDArray

from conic_planner.geometry.camera import Camera
from conic_planner.sim.config import FOCAL_PX, IMAGE_SIZE

__all__ = ["camera_at", "fill_threat", "frames_of", "gimbal", "reading_ms"]


def fill_threat(frame: NDArray[np.uint8], pixel, radius_px: float, margin: float = 2.0):
    """``frame`` with the threat's disc filled from its surroundings, for detection.

    The threat in front of a bright region carves a dark hole in it, and a region
    with a hole is not an ellipse: detection would fall back to an inscribed
    ellipse beside the threat, and the next plan would move the threat off the
    region it is in front of. The pipeline knows where the threat is (its measured
    pixel) and how large (``radius_px = f·r/ρ`` from its measured range ρ), so the
    disc of ``radius_px + margin`` pixels about ``pixel`` is set to the median of
    the ring 1–3 pixels outside it: bright when the threat is in front of a bright
    region, dark when it is not. Returns a new array (``frame`` is unchanged)."""
    H, W = frame.shape
    cx, cy = float(pixel[0]), float(pixel[1])
    inner = radius_px + margin
    outer = inner + 3.0
    i0, i1 = max(0, math.floor(cx - outer)), min(W, math.ceil(cx + outer) + 1)
    j0, j1 = max(0, math.floor(cy - outer)), min(H, math.ceil(cy + outer) + 1)
    if i0 >= i1 or j0 >= j1:
        return frame
    jj, ii = np.ogrid[j0:j1, i0:i1]
    r2 = (ii - cx) ** 2 + (jj - cy) ** 2
    disc = r2 <= inner * inner
    ring = (r2 > (inner + 1.0) ** 2) & (r2 <= outer * outer)
    if not ring.any() or not disc.any():
        return frame
    out = frame.copy()
    patch = out[j0:j1, i0:i1]
    patch[disc] = np.uint8(np.median(patch[ring]))
    return out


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
