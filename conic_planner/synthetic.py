"""Synthetic images with exact per-pixel area coverage (for tests and the paper's scenes).

A pixel (column i, row j) is the unit square centred at ``(i, j)``. Its value is the
background blended with each ellipse's intensity by the exact fraction of the
square the ellipse covers (eq. (4)), computed in closed form: the pixel square is
mapped to the ellipse's unit-disc coordinates, where the disc–polygon intersection
area is a sum of triangle and circular-sector areas.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import as_int
from .cone import check_ellipses
from .ellipse import Ellipse
from .exceptions import InputError

__all__ = ["ellipse_coverage", "render_ellipses"]

# Corners of the unit pixel square, counter-clockwise in (x, y).
_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


def _disc_polygon_area(px: NDArray, py: NDArray) -> NDArray:
    """Area of the unit disc ∩ each polygon (rows of vertices ``px``, ``py``)."""
    bx, by = np.roll(px, -1, axis=1), np.roll(py, -1, axis=1)
    dx, dy = bx - px, by - py
    qa = dx * dx + dy * dy
    qb = 2.0 * (px * dx + py * dy)
    qc = px * px + py * py - 1.0
    disc = qb * qb - 4.0 * qa * qc
    root = np.sqrt(np.maximum(disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = np.where(disc > 0, (-qb - root) / (2.0 * qa), 1.0)
        t2 = np.where(disc > 0, (-qb + root) / (2.0 * qa), 1.0)
    t1 = np.clip(np.nan_to_num(t1, nan=1.0), 0.0, 1.0)
    t2 = np.clip(np.nan_to_num(t2, nan=1.0), 0.0, 1.0)
    p1x, p1y = px + t1 * dx, py + t1 * dy
    p2x, p2y = px + t2 * dx, py + t2 * dy

    def sector(x0, y0, x1, y1):
        return 0.5 * np.arctan2(x0 * y1 - y0 * x1, x0 * x1 + y0 * y1)

    area = (
        sector(px, py, p1x, p1y)  # outside the disc before it: a sector
        + 0.5 * (p1x * p2y - p1y * p2x)  # the chord inside: a triangle
        + sector(p2x, p2y, bx, by)  # outside after it: a sector
    )
    return area.sum(axis=1)


def ellipse_coverage(shape: tuple[int, int], ellipse: Ellipse) -> NDArray[np.float64]:
    """Exact fraction of each pixel covered by ``ellipse``, shape ``(H, W)``, in [0, 1]."""
    if not isinstance(ellipse, Ellipse):
        raise InputError(f"ellipse must be a conic_planner.Ellipse, got {type(ellipse).__name__}")
    H, W = _shape(shape)
    e = ellipse
    T = np.diag([1.0 / e.a, 1.0 / e.b]) @ e.rotation  # pixel offset → unit disc
    half_diag = np.linalg.norm(T, 2) * np.sqrt(0.5)
    cover = np.zeros((H, W))
    # Only the ellipse's bounding box, grown by a pixel, can be covered.
    ex, ey = e.extents()
    i0, i1 = max(0, int(np.floor(e.xc - ex - 1))), min(W, int(np.ceil(e.xc + ex + 1)) + 1)
    j0, j1 = max(0, int(np.floor(e.yc - ey - 1))), min(H, int(np.ceil(e.yc + ey + 1)) + 1)
    if i0 >= i1 or j0 >= j1:
        return cover
    jj, ii = np.mgrid[j0:j1, i0:i1]
    dx, dy = ii - e.xc, jj - e.yc
    p, q, rr = e.quadratic_form()
    r = np.sqrt(p * dx * dx + 2.0 * q * dx * dy + rr * dy * dy)  # √ of eq. (4)'s level
    box = cover[j0:j1, i0:i1]
    box[r + half_diag <= 1.0] = 1.0
    edge = (r - half_diag < 1.0) & (r + half_diag > 1.0)
    X = dx[edge][:, None] + _CORNERS[None, :, 0]
    Y = dy[edge][:, None] + _CORNERS[None, :, 1]
    U = T[0, 0] * X + T[0, 1] * Y
    V = T[1, 0] * X + T[1, 1] * Y
    # T has det 1/(ab) > 0, so the square stays counter-clockwise.
    box[edge] = np.clip(_disc_polygon_area(U, V) * e.a * e.b, 0.0, 1.0)
    return cover


def render_ellipses(
    shape: tuple[int, int],
    ellipses: Sequence[Ellipse],
    background: ArrayLike = 0.0,
) -> NDArray[np.float64]:
    """Render ellipses, each at its ``intensity``, over ``background`` (0–255 floats).

    Args:
        shape: ``(H, W)`` [pixels].
        ellipses: Drawn in order; each pixel becomes
            ``(1 − c)·value + c·intensity`` with ``c`` its exact area coverage. For
            ellipses that do not overlap this is the exact area-weighted image.
        background: A scalar or an ``(H, W)`` array.

    Returns:
        A float64 image of shape ``(H, W)``; round and cast it for a uint8 image.
    """
    H, W = _shape(shape)
    ellipses = check_ellipses(ellipses)
    try:
        bg = np.asarray(background)
        if bg.dtype.kind not in "uif":
            raise TypeError("not numeric")
        image = np.broadcast_to(bg.astype(float), (H, W)).copy()
    except (TypeError, ValueError) as exn:
        raise InputError(
            f"background must be a number or an array of shape {(H, W)}, got {background!r}"
        ) from exn
    if not np.all(np.isfinite(image)):
        raise InputError("background must be finite")
    for e in ellipses:
        c = ellipse_coverage((H, W), e)
        image += c * (e.intensity - image)
    return image


def _shape(shape) -> tuple[int, int]:
    try:
        H, W = shape
    except (TypeError, ValueError) as exn:
        raise InputError(f"shape must be two positive sizes (H, W), got {shape!r}") from exn
    H, W = as_int("shape H", H, 1), as_int("shape W", W, 1)
    return H, W
