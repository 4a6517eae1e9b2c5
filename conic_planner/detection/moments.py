"""The sub-pixel moment fit of a sharp-edged elliptic region.

Anti-aliased edge pixels hold the fraction of the pixel the region covers,
``c = (score − background) / (region level − background)``, with the region level
the mean score well inside the region and the background a plane fitted to a
ring just outside it. For a uniform elliptic region of shape matrix ``S``
(eq. (4)) the area-weighted covariance is ``S / 4``; the pixel-centre sums are
corrected by Sheppard's ``1/12`` pixel² term.

The fit holds only where the region's edge is a sharp step. Its residual, the
RMS difference between the observed coverage of the edge band and the coverage
the fitted ellipse predicts, says whether it is: a smooth edge (a blurred or
Gaussian blob) leaves a residual well above :data:`SHARP_EDGE_RESIDUAL`, and the
detector then falls back to the inscribed ellipse of the thresholded region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from conic_planner.detection.regions import Region
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse, ellipse_from_shape_values

__all__ = ["SHARP_EDGE_RESIDUAL", "MomentFit", "is_region_ellipse", "moment_fit"]

_KERNEL = np.ones((3, 3), np.uint8)

#: Largest RMS coverage residual of the edge band for a sharp-edged region. The
#: predicted coverage is a one-pixel linear ramp across the fitted boundary. On 30
#: random exact-coverage ellipses (semi-axes 4–50 px) the residual stays below
#: 0.03, and below 0.06 with σ = 6 noise; on 30 Gaussian blobs (σ 2–14 px) it is
#: 0.34 or more. 0.12 lies between, with room for dimmer, noisier regions.
SHARP_EDGE_RESIDUAL = 0.12

#: Contrast below which a region is not a fit candidate: the region's level must
#: exceed the background plane by this much everywhere in the ROI [score units].
MIN_CONTRAST = 1.0

#: Ring pixels needed to fit the background plane (three unknowns, with margin).
MIN_RING = 8


@dataclass(frozen=True)
class MomentFit:
    """A moment fit (ROI coordinates) with what the detector checks of it, all
    from one evaluation of eq. (4)'s quadratic form ℓ over the ROI.

    ``s ≈ (√ℓ − 1)/‖∇√ℓ‖`` is the signed distance of a pixel centre to the fitted
    boundary [pixels] (first order; exact in sign).

    Attributes:
        ellipse: The fit.
        residual: RMS of observed − predicted coverage over the edge band.
        core: ``(n, n_pass, mean score)`` of the pixel centres with ``s ≤ −1``
            (at least a pixel inside).
        grown_hold: Pixels of the region with ``s ≤ 1`` (within a pixel outside).
        inside: ``(n, n_pass)`` of the pixel centres with ``ℓ ≤ 1``.
    """

    ellipse: Ellipse
    residual: float
    core: tuple[int, int, float]
    grown_hold: int
    inside: tuple[int, int]

    @property
    def sharp(self) -> bool:
        """Whether the region's edge is the sharp step the fit assumes."""
        return self.residual <= SHARP_EDGE_RESIDUAL

    @property
    def pass_share(self) -> float:
        """Share of the pixel centres inside the fit that pass the threshold."""
        n, n_pass = self.inside
        return n_pass / n if n else 0.0


def _plane(ring: np.ndarray, S: np.ndarray):
    """Least-squares plane ``(b0, b1, b2)`` of ``S`` over ``ring`` (its normal
    equations from the ring's moments, solved by Cramer's rule), or None."""
    mr = cv2.moments(ring.view(np.uint8))  # 0/1 weights: the ring's own moments
    if mr["m00"] < MIN_RING:
        return None
    ms = cv2.moments(S * ring)
    a, b, c = mr["m00"], mr["m10"], mr["m01"]
    d, e, f = mr["m20"], mr["m11"], mr["m02"]  # G = [[a, b, c], [b, d, e], [c, e, f]]
    y0, y1, y2 = ms["m00"], ms["m10"], ms["m01"]
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    det = a * c00 + b * c01 + c * c02
    # The ring surrounds the region, so G is well conditioned unless the ring is
    # degenerate (collinear); refuse it then rather than extrapolate.
    if not abs(det) > 1e-12 * a * d * f:
        return None
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    return (
        (c00 * y0 + c01 * y1 + c02 * y2) / det,
        (c01 * y0 + c11 * y1 + c12 * y2) / det,
        (c02 * y0 + c12 * y1 + c22 * y2) / det,
    )


def moment_fit(reg: Region) -> MomentFit | None:
    """Coverage-weighted moment ellipse of ``reg`` (ROI coordinates), or None when
    the model cannot apply (a region cut by the image border, no contrast, a
    degenerate background ring or singular moments)."""
    if reg.touches_border:
        return None  # cut by the image border: not a whole region
    S = reg.score
    region = reg.region.view(np.uint8)
    free = reg.free
    inner = cv2.erode(region, _KERNEL, iterations=2)
    grown2 = cv2.dilate(region, _KERNEL, iterations=2)
    grown4 = cv2.dilate(grown2, _KERNEL, iterations=2)
    ring = np.greater(grown4, grown2)
    ring &= free
    band = np.greater(grown2, inner)  # within 2 px of the edge, either side,
    band &= reg.mask <= reg.region  # not another region's passing pixels
    plane = _plane(ring, S)
    if plane is None:
        return None
    b0, b1, b2 = plane
    # The region's level: its mean score at least 2 px inside.
    level = cv2.mean(S, mask=inner if inner.any() else region)[0]
    h, w = S.shape
    corner = b0 + max(0.0, b1 * (w - 1)) + max(0.0, b2 * (h - 1))  # the plane's highest
    if level - corner < MIN_CONTRAST:
        return None  # the region is not brighter than its surroundings everywhere
    bg = (b0 + b1 * np.arange(w, dtype=np.float32))[None, :] + (
        b2 * np.arange(h, dtype=np.float32)
    )[:, None]
    cover = S - bg
    np.subtract(np.float32(level), bg, out=bg)
    cover /= bg
    np.clip(cover, -0.25, 1.25, out=cover)
    cover *= band  # 0 outside the band, 1 inside it (band and inner are disjoint)
    cover += inner
    m = cv2.moments(cover)
    if not m["m00"] > 0.0:
        return None
    # Central moments, with Sheppard's 1/12 pixel² for the pixels' own extent.
    cxx = m["mu20"] / m["m00"] + 1.0 / 12.0
    cyy = m["mu02"] / m["m00"] + 1.0 / 12.0
    cxy = m["mu11"] / m["m00"]
    if not (cxx > 0.0 and cxx * cyy - cxy * cxy > 1e-6 * cxx * cyy):
        return None  # singular: a line or a point
    try:
        e = ellipse_from_shape_values(
            m["m10"] / m["m00"], m["m01"] / m["m00"], 4.0 * cxx, 4.0 * cxy, 4.0 * cyy, 0.0
        )
    except EllipseError:
        return None  # past the pixel limit
    if e is None:
        return None
    return _evaluate(e, reg, cover, band)


def _evaluate(e: Ellipse, reg: Region, cover: np.ndarray, band: np.ndarray) -> MomentFit:
    """ℓ and s over the ROI once, and every check of :class:`MomentFit` from them.

    The predicted coverage of the band is a one-pixel ramp ``clip(½ − s, 0, 1)``.
    """
    h, w = cover.shape
    p, q, r = e.quadratic_form()
    dx = np.arange(w, dtype=np.float32) - np.float32(e.xc)
    dy = (np.arange(h, dtype=np.float32) - np.float32(e.yc))[:, None]
    gx = np.float32(p) * dx + np.float32(q) * dy  # ½ ∇ℓ
    gy = np.float32(q) * dx + np.float32(r) * dy
    level = gx * dx
    level += gy * dy
    gx *= gx
    gy *= gy
    gx += gy
    grad = np.sqrt(gx, out=gx)
    np.maximum(grad, np.float32(1e-12), out=grad)
    root = np.sqrt(np.maximum(level, np.float32(1e-12)))
    s = root - np.float32(1.0)
    s *= root
    s /= grad  # the signed distance to the boundary, to first order [pixels]
    predicted = np.subtract(np.float32(0.5), s, out=root)
    np.clip(predicted, 0.0, 1.0, out=predicted)
    miss = np.clip(cover, 0.0, 1.0, out=grad)
    miss -= predicted
    miss *= band  # observed − predicted coverage, on the band only
    n_band = int(np.count_nonzero(band))
    residual = cv2.norm(miss, cv2.NORM_L2) / math.sqrt(n_band) if n_band else math.inf
    mask = reg.mask
    core = s <= np.float32(-1.0)
    n_core = int(np.count_nonzero(core))
    core_mean = cv2.mean(reg.score, mask=core.view(np.uint8))[0] if n_core else math.nan
    core &= mask
    n_core_pass = int(np.count_nonzero(core))
    grown = s <= np.float32(1.0)
    grown &= reg.region
    inside = level <= np.float32(1.0)
    n_inside = int(np.count_nonzero(inside))
    inside &= mask
    return MomentFit(
        e,
        residual,
        (n_core, n_core_pass, core_mean),
        int(np.count_nonzero(grown)),
        (n_inside, int(np.count_nonzero(inside))),
    )


def is_region_ellipse(fit: MomentFit, reg: Region, fraction: float) -> float | None:
    """If the region is the moment ellipse to within a pixel, its intensity.

    Sub-pixel fitting puts the ellipse's boundary through partly covered pixels,
    some of which fall below the threshold; so the test allows one pixel each
    way: the pixel centres at least 1 px inside the ellipse must pass
    (``fraction`` of them), and the ellipse's 1 px neighbourhood must hold
    ``fraction`` of the region's pixels. A region that is not an ellipse
    (corners, a skyline, a hole, a spike) fails one of them.

    Returns the mean score of the pixels at least 1 px inside when the test
    passes, else None.
    """
    e = fit.ellipse
    if min(e.a, e.b) <= 1.5 or not _in_image(e, reg.image_shape, reg.offset):
        return None
    n, n_pass, core_mean = fit.core
    if n == 0 or n_pass < fraction * n:
        return None
    if fit.grown_hold < fraction * reg.area:
        return None
    return core_mean


def _in_image(e: Ellipse, shape: tuple[int, int], offset=(0, 0)) -> bool:
    """Whether ``e`` (shifted by ``offset`` pixels) lies inside an image of ``shape``."""
    H, W = shape
    ex, ey = e.extents()
    x, y = e.xc + offset[0], e.yc + offset[1]
    return x - ex >= -0.5 and x + ex <= W - 0.5 and y - ey >= -0.5 and y + ey <= H - 0.5
