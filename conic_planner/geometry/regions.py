"""Per-region background depth (§V, non-constant depth): each region's λ_i from a
list or a depth image, and each region's cones built on its own background plane."""

from __future__ import annotations

import math

import numpy as np

from conic_planner.exceptions import GeometryError, InputError
from conic_planner.geometry.cone import ConeBatch
from conic_planner.validation import MAX_RANGE, MIN_RANGE, as_in_range, is_numeric

__all__ = ["region_batches", "region_ranges"]


def region_ranges(ellipses, background_ranges) -> list[float | None]:
    """λ_i per ellipse [m] from ``background_ranges``: a sequence of one λ_i per
    ellipse, or a depth image (metres) from which λ_i is the median of the finite
    positive depths whose pixel centres lie inside ellipse i (the depth at its
    centre pixel when none does). None where a region has no valid depth."""

    if not is_numeric(background_ranges):
        raise InputError(
            "background_ranges must be a sequence of λ_i [m] or a depth image (metres), "
            f"got {type(background_ranges).__name__}"
        )
    arr = np.asarray(background_ranges, dtype=float)
    if arr.ndim == 1:
        if arr.shape != (len(ellipses),):
            raise InputError(
                f"background_ranges must hold one λ_i per ellipse ({len(ellipses)}), "
                f"got {arr.shape[0]}"
            )
        return [
            as_in_range(f"background_ranges[{i}]", v, MIN_RANGE, MAX_RANGE, InputError, " m")
            for i, v in enumerate(arr.tolist())
        ]
    if arr.ndim != 2 or arr.size == 0:
        raise InputError(
            f"a depth image must be a non-empty (H, W) array of metres, got shape {arr.shape}"
        )
    H, W = arr.shape
    out: list[float | None] = []
    for i, e in enumerate(ellipses):
        if not (-0.5 <= e.xc <= W - 0.5 and -0.5 <= e.yc <= H - 0.5):
            raise InputError(
                f"ellipse {i}'s centre ({e.xc:g}, {e.yc:g}) lies outside the depth image of "
                f"shape {arr.shape}; pass the depth image of the frame the ellipses came from"
            )
        box, inside = e.pixels_inside(arr.shape)
        if inside.any():
            values = arr[box][inside]
        else:
            j = min(max(math.floor(e.yc + 0.5), 0), H - 1)
            values = arr[j, min(max(math.floor(e.xc + 0.5), 0), W - 1)][None]
        good = values[np.isfinite(values) & (values > 0.0)]
        if good.size == 0:
            out.append(None)
            continue
        lam = float(np.median(good))
        out.append(lam if MIN_RANGE <= lam <= MAX_RANGE else None)
    return out


def region_batches(camera, ellipses, ranges, apexes, apex_names) -> list:
    """Per region, its one-cone batches on its own background plane λ_i (one per
    apex, :meth:`ConeBatch.build_many <conic_planner.ConeBatch.build_many>`), or
    ``(status, message)`` when it has none: ``"no_background_range"`` for a region
    without a valid depth (``ranges[i]`` None), ``"infeasible"`` for one whose plane
    is not beyond an apex."""

    out: list = []
    for i, (e, lam) in enumerate(zip(ellipses, ranges, strict=True)):
        if lam is None:
            message = f"region {i} has no finite positive depth inside its ellipse"
            out.append(("no_background_range", message))
            continue
        try:
            batches = ConeBatch.build_many(camera, [e], lam, apexes, apex_names)
        except GeometryError as exn:
            message = f"region {i}'s background (λ = {lam:g} m) is not beyond the threat: {exn}"
            out.append(("infeasible", message))
            continue
        out.append(batches)
    return out
