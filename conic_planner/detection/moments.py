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

:func:`moment_fits` fits all the regions of a frame together, their ROIs side by
side on strips.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from conic_planner.detection.regions import Region
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse, ellipse_from_shape_values

__all__ = [
    "GAP",
    "SHARP_EDGE_RESIDUAL",
    "STRIP_FILL",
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


#: Columns left empty between two regions' ROIs on a strip (:func:`moment_fits`):
#: more than the 4 px the ring's dilations reach.
GAP = 5

#: A strip of ROIs (:func:`moment_fits`) takes ROIs, tallest first, while its
#: area stays within this many times theirs.
STRIP_FILL = 2.0


def moment_fit(reg: Region) -> MomentFit | None:
    """Coverage-weighted moment ellipse of ``reg`` (ROI coordinates), or None when
    the model cannot apply (a region cut by the image border, no contrast, a
    degenerate background ring or singular moments): :func:`moment_fits` of one."""
    return moment_fits([reg])[0]


def moment_fits(regs: Sequence[Region]) -> list[MomentFit | None]:
    """:func:`moment_fit` of every region of a frame, their ROIs side by side on a
    few strips, so that the morphology and the per-pixel arithmetic are one pass
    per strip and only the moments, means and norms are taken per region (on
    views of the strip). The ROIs are :data:`GAP` columns apart, so that each
    ROI's results are those it gives alone, bit for bit."""
    out: list[MomentFit | None] = [None] * len(regs)
    todo = sorted(
        (k for k, r in enumerate(regs) if not r.touches_border),
        key=lambda k: -regs[k].score.shape[0],
    )
    while todo:
        H = regs[todo[0]].score.shape[0]
        strip, width, area = [], -GAP, 0
        for k in todo:
            h, w = regs[k].score.shape
            if strip and H * (width + GAP + w) > STRIP_FILL * (area + h * w):
                break
            strip.append(k)
            width, area = width + GAP + w, area + h * w
        todo = todo[len(strip) :]
        for k, fit in zip(strip, _fit_strip([regs[k] for k in strip]), strict=True):
            out[k] = fit
    return out


class _Strip:
    """ROIs side by side (``x0`` their first columns), with the canvases the fit
    reads: the region's pixels ``region`` (0 outside the ROIs) and their erosion
    ``inner``, the passing pixels ``mask``, the scores ``score`` and the ROIs'
    own pixels ``valid``."""

    def __init__(self, regs: Sequence[Region]) -> None:
        shapes = [r.score.shape for r in regs]
        self.heights = [h for h, _ in shapes]
        self.x0 = np.cumsum([0] + [w + GAP for _, w in shapes[:-1]]).tolist()
        self.widths = [w for _, w in shapes]
        H, W = max(self.heights), self.x0[-1] + self.widths[-1]
        self.region = np.zeros((H, W), np.uint8)
        self.mask = np.zeros((H, W), bool)
        self.score = np.zeros((H, W), np.float32)
        self.valid = np.zeros((H, W), bool)
        for r, x0, (h, w) in zip(regs, self.x0, shapes, strict=True):
            roi = (slice(0, h), slice(x0, x0 + w))
            self.region[roi] = r.region
            self.mask[roi] = r.mask
            self.score[roi] = r.score
            self.valid[roi] = True
        # (No region reaches its ROI's edge: that edge is the image's only where
        # the ROI is cut by it, and a region there touches the border and is not
        # fitted. So the erosion reads no border, and the dilations, 4 px, no other
        # ROI.)
        self.inner = cv2.erode(self.region, _KERNEL, iterations=2)
        # Each column's ROI (len(regs) in the gaps), for values spread per ROI.
        self.columns = np.full(W, len(regs))
        for k, (x0, w) in enumerate(zip(self.x0, self.widths, strict=True)):
            self.columns[x0 : x0 + w] = k

    def view(self, canvas: np.ndarray, k: int) -> np.ndarray:
        """ROI k's part of ``canvas``, contiguous (OpenCV's reductions then see the
        array an ROI alone gives them)."""
        return np.ascontiguousarray(
            canvas[: self.heights[k], self.x0[k] : self.x0[k] + self.widths[k]]
        )

    def per_column(self, values: Sequence[float], fill: float) -> np.ndarray:
        """One float32 value per ROI spread over its columns (``fill`` where a
        value is None and in the gaps)."""
        v = np.array([fill if x is None else x for x in values] + [fill], np.float32)
        return v[self.columns]

    def counts(self, canvases) -> np.ndarray:
        """How many pixels of each ROI are set in each of the bool ``canvases``
        (len(canvases) × ROIs)."""
        stacked = np.stack(canvases)
        stacked &= self.valid
        return np.add.reduceat(stacked.sum(axis=1), self.x0, axis=1)

    def local_x(self) -> np.ndarray:
        """Each column's x within its ROI (float32)."""
        x = np.arange(self.region.shape[1], dtype=np.float32)
        return x - self.per_column([float(x0) for x0 in self.x0], 0.0)


def _fit_strip(regs: Sequence[Region]) -> list[MomentFit | None]:
    """:func:`moment_fits` of the regions of one strip."""
    st = _Strip(regs)
    grown2 = cv2.dilate(st.region, _KERNEL, iterations=2)
    grown4 = cv2.dilate(grown2, _KERNEL, iterations=2)
    ring = np.greater(grown4, grown2)
    ring &= ~st.mask
    band = np.greater(grown2, st.inner)  # within 2 px of the edge, either side,
    band &= st.mask <= st.region.view(bool)  # not another region's passing pixels
    weighted = st.score * ring
    planes: list = [None] * len(regs)
    for k in range(len(regs)):
        plane = _plane(st.view(ring, k), st.view(weighted, k))
        if plane is None:
            continue
        inner = st.view(st.inner, k)
        # The region's level: its mean score at least 2 px inside.
        level = cv2.mean(regs[k].score, mask=inner if inner.any() else st.view(st.region, k))
        b0, b1, b2 = plane
        h, w = st.heights[k], st.widths[k]
        corner = b0 + max(0.0, b1 * (w - 1)) + max(0.0, b2 * (h - 1))  # the plane's highest
        if level[0] - corner >= MIN_CONTRAST:  # brighter than its surroundings everywhere
            planes[k] = (b0, b1, b2, level[0])
    live = [k for k, p in enumerate(planes) if p is not None]
    if not live:
        return [None] * len(regs)
    cover = _coverage(st, planes, band)
    ellipses: list = [None] * len(regs)
    for k in live:
        ellipses[k] = _moment_ellipse(cv2.moments(st.view(cover, k)))
    if not any(e is not None for e in ellipses):
        return [None] * len(regs)
    return _evaluate(st, regs, ellipses, cover, band)


def _coverage(st: _Strip, planes, band) -> np.ndarray:
    """The coverage of each ROI's pixels by its region against its background plane
    and level (``planes``: ``(b0, b1, b2, level)`` or None), clipped to
    [−¼, 1¼], on the band, 1 inside (:func:`moment_fit`'s, per pixel)."""
    col = [(None,) * 4 if p is None else p for p in planes]
    b0, b1, b2, level = (st.per_column([c[i] for c in col], f) for i, f in enumerate((0, 0, 0, 1)))
    H = st.region.shape[0]
    bg = (b0 + b1 * st.local_x())[None, :] + b2[None, :] * np.arange(H, dtype=np.float32)[:, None]
    cover = st.score - bg
    np.subtract(level[None, :], bg, out=bg)
    bg[~st.valid] = 1.0  # (below the shorter ROIs: no plane there)
    cover /= bg
    np.clip(cover, -0.25, 1.25, out=cover)
    cover *= band  # 0 outside the band, 1 inside it (band and inner are disjoint)
    cover += st.inner
    return cover


def _moment_ellipse(m) -> Ellipse | None:
    """The ellipse of coverage moments ``m`` (4 Σ, Sheppard's 1/12 pixel²), or None
    (no mass, singular: a line or a point, or past the pixel limit)."""
    if not m["m00"] > 0.0:
        return None
    cxx = m["mu20"] / m["m00"] + 1.0 / 12.0
    cyy = m["mu02"] / m["m00"] + 1.0 / 12.0
    cxy = m["mu11"] / m["m00"]
    if not (cxx > 0.0 and cxx * cyy - cxy * cxy > 1e-6 * cxx * cyy):
        return None
    try:
        return ellipse_from_shape_values(
            m["m10"] / m["m00"], m["m01"] / m["m00"], 4.0 * cxx, 4.0 * cxy, 4.0 * cyy, 0.0
        )
    except EllipseError:
        return None


def _evaluate(st: _Strip, regs, ellipses, cover, band) -> list[MomentFit | None]:
    """ℓ and s over each ROI once, and every check of :class:`MomentFit` from them.

    The predicted coverage of the band is a one-pixel ramp ``clip(½ − s, 0, 1)``.
    """
    forms = [None if e is None else (*e.quadratic_form(), e.xc, e.yc) for e in ellipses]
    p, q, r, xc, yc = (
        st.per_column([None if f is None else f[i] for f in forms], 1.0 if i < 3 else 0.0)
        for i in range(5)
    )
    H = st.region.shape[0]
    dx = st.local_x() - xc
    dy = np.arange(H, dtype=np.float32)[:, None] - yc[None, :]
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
    core = s <= np.float32(-1.0)
    grown = s <= np.float32(1.0)
    grown &= st.region.view(bool)
    inside = level <= np.float32(1.0)
    n = st.counts([band, core, core & st.mask, grown, inside, inside & st.mask]).tolist()
    out: list[MomentFit | None] = [None] * len(ellipses)
    for k, e in enumerate(ellipses):
        if e is None:
            continue
        n_band, n_core, n_core_pass, n_grown, n_inside, n_inside_pass = (c[k] for c in n)
        miss_k = st.view(miss, k)
        residual = cv2.norm(miss_k, cv2.NORM_L2) / math.sqrt(n_band) if n_band else math.inf
        core_k = st.view(core, k).view(np.uint8)
        core_mean = cv2.mean(regs[k].score, mask=core_k)[0] if n_core else math.nan
        out[k] = MomentFit(
            e, residual, (n_core, n_core_pass, core_mean), n_grown, (n_inside, n_inside_pass)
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
