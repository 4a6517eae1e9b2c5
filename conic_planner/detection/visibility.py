"""Visibility score maps: per pixel, how well a black threat would stand out there.

§III.A leaves the metric open: the planner accepts any scalar metric computed per
pixel. A metric here is any callable ``metric(image) -> score`` that takes the
image as float32 in 0–255 (shape ``(H, W)`` or ``(H, W, C)``, channels in RGB
order) and returns a finite ``(H, W)`` score map. Regions whose score reaches the
detection threshold are candidate backgrounds, and a region's mean score is its
``Ellipse.intensity`` (``J_visibility = −intensity``).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import ImageError, InputError
from conic_planner.validation import as_in_range, as_int

__all__ = ["clutter_penalized_intensity", "grayscale", "intensity"]

#: ITU-R BT.601 luma weights, as OpenCV's ``cvtColor(..., COLOR_RGB2GRAY)``.
LUMA_RGB = np.array([0.299, 0.587, 0.114], dtype=np.float32)


def grayscale(image: NDArray) -> NDArray[np.float32]:
    """Gray levels of an RGB(A) or gray float image, BT.601 luma (alpha ignored)."""
    image = _check_image(image)
    if image.ndim == 2:
        return image
    if image.shape[2] == 1:
        return image[:, :, 0]
    return image[:, :, :3] @ LUMA_RGB


def _check_image(image) -> NDArray[np.float32]:
    """A finite numeric image of shape (H, W) or (H, W, 1|3|4) as float32, or
    :class:`ImageError`."""
    if image is None or isinstance(image, str | bytes):
        raise ImageError(f"the image must be a numeric array, got {image!r}")
    arr = np.asarray(image)
    if arr.dtype.kind not in "uif" or arr.size == 0:
        raise ImageError(f"the image must be a non-empty numeric array, got dtype {arr.dtype}")
    if arr.ndim not in (2, 3) or (arr.ndim == 3 and arr.shape[2] not in (1, 3, 4)):
        raise ImageError(f"the image must have shape (H, W) or (H, W, 1|3|4), got {arr.shape}")
    arr = arr.astype(np.float32, copy=False)
    if not np.all(np.isfinite(arr)):
        raise ImageError("the image contains NaN or infinite values")
    return arr


def intensity(image: NDArray) -> NDArray[np.float32]:
    """The paper's metric (§III.A): grayscale intensity, 0–255.

    A black threat has the most contrast against the brightest background.
    """
    return grayscale(image)


def clutter_penalized_intensity(
    image: NDArray, window: int = 9, weight: float = 1.0
) -> NDArray[np.float32]:
    """Brightness minus local clutter: ``I − weight · σ_local(I)``, 0–255 scale.

    What it measures: a black sphere is easiest to see against background that is
    both bright (high contrast with black) and plain. Texture, edges and small
    dark features near the line of sight raise false detections and hide the
    threat's edge. ``σ_local`` is the standard deviation of gray levels in a
    ``window × window`` box around each pixel [pixels], so uniform bright sky
    keeps its full intensity while bright but busy regions (foliage, buildings)
    and the rims of regions are penalised.

    Args:
        image: Float image in 0–255, gray or RGB.
        window: Side of the box [pixels], odd, ≥ 3.
        weight: Penalty per gray level of local standard deviation, ≥ 0.
    """
    window = as_int("window", window, 3)
    if window % 2 == 0:
        raise InputError(f"window must be an odd whole number of pixels ≥ 3, got {window}")
    weight = as_in_range("weight", weight, 0.0, np.inf)
    gray = grayscale(image)
    k = (int(window), int(window))
    mean = cv2.blur(gray, k, borderType=cv2.BORDER_REFLECT)
    mean_sq = cv2.blur(gray * gray, k, borderType=cv2.BORDER_REFLECT)
    sigma = np.sqrt(np.maximum(mean_sq - mean * mean, 0.0))
    return (gray - np.float32(weight) * sigma).astype(np.float32)
