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
from numpy.typing import NDArray

from conic_planner.detection.regions import Region
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse, ellipse_from_shape_values

__all__ = [
    "CANVAS_GAP",
    "CANVAS_ROI_PIXELS",
    "SHARP_EDGE_RESIDUAL",
    "Canvas",
    "MomentFit",
    "is_region_ellipse",
    "moment_fit",
    "moment_fits",
]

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


def _plane(ring: np.ndarray, weighted: np.ndarray):
    """Least-squares plane ``(b0, b1, b2)`` of the scores over ``ring`` (bool), from
    ``weighted`` (the scores times ``ring``): its normal equations from the ring's
    moments, solved by Cramer's rule; or None."""
    mr = cv2.moments(ring.view(np.uint8))  # 0/1 weights: the ring's own moments
    if mr["m00"] < MIN_RING:
        return None
    ms = cv2.moments(weighted)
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


#: Empty pixels between two regions' ROIs on the canvas of :func:`moment_fits`: the
#: morphology reaches at most 4 px (two 3 × 3 dilations, then two more), so no ROI's
#: dilation reaches another's.
CANVAS_GAP = 4

#: ROIs of at most this many pixels share one canvas; a larger one is fitted on its
#: own. On the canvas each pixel also costs its ROI's parameters gathered into maps,
#: about as much as 20 NumPy calls save for a ROI of this size.
CANVAS_ROI_PIXELS = 2000


class Canvas:
    """The ROIs of some regions laid out on one image, :data:`CANVAS_GAP` px apart,
    in rows (the tallest first, left to right): the moment fit's per-pixel work is
    then one call on the canvas, whatever the number of regions.

    ``score`` (float32), ``region`` (uint8 0/1) and ``mask`` (bool) hold each ROI's
    arrays, :attr:`rects` their slices; ``x`` and ``y`` (float32) are each pixel's
    coordinates in its own ROI, and :meth:`per_pixel` spreads one value per ROI over
    its pixels. A canvas of one region (:meth:`single`) is its ROI itself, with
    ``x`` a row, ``y`` a column and each value a scalar, so that the same formulas
    broadcast."""

    def __init__(self, regions: list[Region]) -> None:
        shapes = [r.score.shape for r in regions]
        width = max(
            max(w for _, w in shapes),
            math.isqrt(sum((h + CANVAS_GAP) * (w + CANVAS_GAP) for h, w in shapes)) + 1,
        )
        corners: list[tuple[int, int]] = [(0, 0)] * len(regions)
        x = y = row = 0
        for k in sorted(range(len(shapes)), key=lambda k: -shapes[k][0]):
            h, w = shapes[k]
            if x > 0 and x + w > width:
                x, y, row = 0, y + row + CANVAS_GAP, 0
            corners[k] = (y, x)
            x, row = x + w + CANVAS_GAP, max(row, h)
        H, W = y + row, width
        self.rects = [
            (slice(j, j + h), slice(i, i + w))
            for (j, i), (h, w) in zip(corners, shapes, strict=True)
        ]
        self.score = np.zeros((H, W), np.float32)
        self.region = np.zeros((H, W), np.uint8)
        self.mask = np.zeros((H, W), bool)
        self.ids = np.full((H, W), -1, np.intp)
        x0 = np.zeros(len(regions) + 1, np.float32)  # the last for the gaps (id −1)
        y0 = np.zeros(len(regions) + 1, np.float32)
        for k, (reg, rect, (j, i)) in enumerate(zip(regions, self.rects, corners, strict=True)):
            self.score[rect] = reg.score
            self.region[rect] = reg.region
            self.mask[rect] = reg.mask
            self.ids[rect] = k
            x0[k], y0[k] = i, j
        self.x = np.arange(W, dtype=np.float32)[None, :] - x0[self.ids]
        self.y = np.arange(H, dtype=np.float32)[:, None] - y0[self.ids]

    @classmethod
    def single(cls, reg: Region) -> Canvas:
        """The canvas of one region: its ROI's own arrays."""
        c = cls.__new__(cls)
        h, w = reg.score.shape
        c.rects = [(slice(0, h), slice(0, w))]
        c.score, c.region, c.mask = reg.score, reg.region.view(np.uint8), reg.mask
        c.ids = None
        c.x = np.arange(w, dtype=np.float32)[None, :]
        c.y = np.arange(h, dtype=np.float32)[:, None]
        return c

    def per_pixel(self, values, gap: float = 0.0):
        """``values`` (one per ROI, as float32) at each pixel of its ROI, ``gap`` in
        the gaps; the value itself on a canvas of one region."""
        if self.ids is None:
            return np.float32(values[0])
        table = np.full(len(self.rects) + 1, gap, np.float32)
        table[:-1] = values
        return table[self.ids]

    def counts(self, where: NDArray[np.bool_]) -> list[int]:
        """How many pixels of ``where`` each ROI holds."""
        if self.ids is None:
            return [int(np.count_nonzero(where))]
        return np.bincount(self.ids[where] + 1, minlength=len(self.rects) + 1)[1:].tolist()


def moment_fit(reg: Region) -> MomentFit | None:
    """:func:`moment_fits` of one region."""
    return moment_fits([reg])[0]


def moment_fits(regions: list[Region]) -> list[MomentFit | None]:
    """Coverage-weighted moment ellipse of each region (ROI coordinates), or None
    when the model cannot apply (a region cut by the image border, no contrast, a
    degenerate background ring or singular moments). The ROIs of at most
    :data:`CANVAS_ROI_PIXELS` pixels, where there are several, share one
    :class:`Canvas`, whose per-pixel work is one pass; each ROI keeps its own
    moments and means."""
    out: list[MomentFit | None] = [None] * len(regions)
    todo = [k for k, reg in enumerate(regions) if not reg.touches_border]
    small = [k for k in todo if regions[k].score.size <= CANVAS_ROI_PIXELS]
    if len(small) > 1:
        for k, got in zip(small, _fit(Canvas([regions[k] for k in small])), strict=True):
            out[k] = got
    for k in todo:
        if len(small) <= 1 or regions[k].score.size > CANVAS_ROI_PIXELS:
            out[k] = _fit(Canvas.single(regions[k]))[0]
    return out


def _fit(c: Canvas) -> list[MomentFit | None]:
    """The moment fit of every ROI of ``c``."""
    S, region, mask = c.score, c.region, c.mask
    # (No region of the fit touches the image border, so each ROI's edge pixels are
    # not its region's, and what lies past them changes no erosion or dilation.)
    inner = cv2.erode(region, _KERNEL, iterations=2)
    grown2 = cv2.dilate(region, _KERNEL, iterations=2)
    grown4 = cv2.dilate(grown2, _KERNEL, iterations=2)
    ring = np.greater(grown4, grown2)
    ring &= ~mask
    band = np.greater(grown2, inner)  # within 2 px of the edge, either side,
    band &= mask <= region.view(bool)  # not another region's passing pixels
    weighted = S * ring
    params = [_background(c, rect, ring, weighted, inner, region) for rect in c.rects]
    if not any(params):
        return [None] * len(params)
    # Where a ROI has no fit the plane is 0 and the level 1: no pixel divides by 0.
    b0, b1, b2, level = zip(*[v or (0.0, 0.0, 0.0, 1.0) for v in params], strict=True)
    bg = (c.per_pixel(b0) + c.per_pixel(b1) * c.x) + c.per_pixel(b2) * c.y
    cover = S - bg
    np.subtract(c.per_pixel(level, gap=1.0), bg, out=bg)
    cover /= bg
    np.clip(cover, -0.25, 1.25, out=cover)
    cover *= band  # 0 outside the band, 1 inside it (band and inner are disjoint)
    cover += inner
    ellipses = [
        _moment_ellipse(cover[c.rects[k]]) if params[k] else None for k in range(len(params))
    ]
    return _evaluate(c, ellipses, cover, band)


def _background(c: Canvas, rect, ring, weighted, inner, region):
    """The background plane ``(b0, b1, b2)`` of the ROI ``rect`` and the region's
    level, its mean score at least 2 px inside; None where the plane is degenerate
    or the region is not brighter than it everywhere in the ROI."""
    plane = _plane(ring[rect], weighted[rect])
    if plane is None:
        return None
    b0, b1, b2 = plane
    S = c.score[rect]
    inner_roi = inner[rect]
    level = cv2.mean(S, mask=inner_roi if inner_roi.any() else region[rect])[0]
    h, w = S.shape
    corner = b0 + max(0.0, b1 * (w - 1)) + max(0.0, b2 * (h - 1))  # the plane's highest
    if level - corner < MIN_CONTRAST:
        return None  # the region is not brighter than its surroundings everywhere
    return b0, b1, b2, level


def _moment_ellipse(cover) -> Ellipse | None:
    """The ellipse of the coverage moments of one ROI, or None (singular, or past
    the pixel limit)."""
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
        return ellipse_from_shape_values(
            m["m10"] / m["m00"], m["m01"] / m["m00"], 4.0 * cxx, 4.0 * cxy, 4.0 * cyy, 0.0
        )
    except EllipseError:
        return None  # past the pixel limit


def _evaluate(c: Canvas, ellipses, cover, band) -> list[MomentFit | None]:
    """ℓ and s over the canvas once, and every check of :class:`MomentFit` from
    them, for each ROI with an ellipse.

    The predicted coverage of the band is a one-pixel ramp ``clip(½ − s, 0, 1)``.
    """
    n = len(ellipses)
    forms = [
        (e.xc, e.yc, *e.quadratic_form()) if e is not None else (0.0, 0.0, 1.0, 0.0, 1.0)
        for e in ellipses
    ]
    xc, yc, p, q, r = (c.per_pixel(v) for v in zip(*forms, strict=True))
    dx = c.x - xc
    dy = c.y - yc
    gx = p * dx + q * dy  # ½ ∇ℓ
    gy = q * dx + r * dy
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
    n_band = c.counts(band)
    core = s <= np.float32(-1.0)
    n_core = c.counts(core)
    core_pass = c.counts(core & c.mask)
    grown = c.counts((s <= np.float32(1.0)) & c.region.view(bool))
    inside = level <= np.float32(1.0)
    n_inside = c.counts(inside)
    inside_pass = c.counts(inside & c.mask)
    out: list[MomentFit | None] = [None] * n
    for k, e in enumerate(ellipses):
        if e is None:
            continue
        rect = c.rects[k]
        residual = (
            cv2.norm(miss[rect], cv2.NORM_L2) / math.sqrt(n_band[k]) if n_band[k] else math.inf
        )
        core_mean = (
            cv2.mean(c.score[rect], mask=core[rect].view(np.uint8))[0] if n_core[k] else math.nan
        )
        out[k] = MomentFit(
            e,
            residual,
            (n_core[k], core_pass[k], core_mean),
            grown[k],
            (n_inside[k], inside_pass[k]),
        )
    return out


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
