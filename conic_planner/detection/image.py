"""Image preparation: validate a camera frame and compute its score map (§III.A)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.detection.visibility import intensity
from conic_planner.exceptions import ImageError, InputError

__all__ = ["Metric", "detection_score", "prepare_image", "score_map"]

Metric = Callable[[NDArray[np.float32]], ArrayLike]


def prepare_image(image: ArrayLike, color_order: str = "rgb") -> NDArray[np.float32]:
    """Validate an image and return it as float32 in 0–255, channels in RGB order.

    Accepted: uint8 (0–255) or float (0–1, scaled by 255) arrays of shape
    ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)`` (alpha is kept but
    ignored by the shipped metrics), of any size from 1 × 1. ``color_order="bgr"``
    marks OpenCV-ordered colour images (as ``cv2.imread`` returns them); they are
    reordered to RGB.

    Raises:
        ImageError: for an empty image, an unsupported dtype or shape, NaN or
            infinite values, or floats outside [0, 1].
    """
    if not isinstance(color_order, str) or color_order not in ("rgb", "bgr"):
        raise ImageError(f"color_order must be 'rgb' or 'bgr', got {color_order!r}")
    if image is None or isinstance(image, str | bytes):
        raise ImageError(f"the image must be a NumPy array (uint8 or float), got {image!r}")
    try:
        arr = np.asarray(image)
    except (TypeError, ValueError) as exn:
        raise ImageError(f"the image must be a NumPy array, got {type(image).__name__}") from exn
    if arr.size == 0:
        raise ImageError(f"the image is empty (shape {arr.shape})")
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (1, 3, 4)):
        raise ImageError(
            f"the image must have shape (H, W), (H, W, 1), (H, W, 3) or (H, W, 4), got {arr.shape}"
        )
    if arr.dtype == np.uint8:
        out = arr.astype(np.float32)
    elif arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise ImageError("the float image contains NaN or infinite values")
        lo, hi = float(arr.min()), float(arr.max())
        if lo < 0.0 or hi > 1.0:
            raise ImageError(
                f"a float image must lie in [0, 1] (it is scaled by 255), got values in "
                f"[{lo:g}, {hi:g}]; pass uint8 for 0–255 data"
            )
        out = arr.astype(np.float32) * np.float32(255.0)
    else:
        raise ImageError(
            f"unsupported image dtype {arr.dtype}: expected uint8 (0–255) or float in [0, 1]"
        )
    if out.ndim == 3 and out.shape[2] >= 3 and color_order == "bgr":
        out = out[:, :, [2, 1, 0, *range(3, out.shape[2])]]
    return out


def score_map(
    image: ArrayLike, metric: Metric | None = None, color_order: str = "rgb"
) -> NDArray[np.float32]:
    """The per-pixel visibility score of ``image`` (§III.A), shape ``(H, W)``.

    Args:
        image: See :func:`prepare_image`.
        metric: ``metric(image_0_255) -> (H, W) scores``; by default
            :func:`conic_planner.detection.visibility.intensity` (grayscale, 0–255).
        color_order: ``"rgb"`` or ``"bgr"`` for colour images.
    """
    fn = intensity if metric is None else metric
    if not callable(fn):
        raise InputError(f"metric must be a callable image -> score map, got {fn!r}")
    img = prepare_image(image, color_order)
    try:
        score = np.asarray(fn(img), dtype=np.float32)
    except (TypeError, ValueError) as exn:
        raise ImageError(f"the metric did not return a numeric score map: {exn}") from exn
    if score.shape != img.shape[:2]:
        raise ImageError(
            f"the metric must return a score map of shape {img.shape[:2]}, got {score.shape}"
        )
    if not np.all(np.isfinite(score)):
        raise ImageError("the metric returned NaN or infinite scores")
    return np.ascontiguousarray(score)


def detection_score(
    image: ArrayLike, metric: Metric | None = None, color_order: str = "rgb"
) -> NDArray:
    """:func:`score_map`, except that a uint8 gray image under the default metric is
    returned as it is (its intensity *is* its score): detection then converts only
    the regions of interest to float, not the whole frame."""
    if metric is None and isinstance(image, np.ndarray) and image.dtype == np.uint8:
        gray = image[:, :, 0] if image.ndim == 3 and image.shape[2] == 1 else image
        if gray.ndim == 2 and gray.size > 0:
            return np.ascontiguousarray(gray)
    return score_map(image, metric, color_order)
