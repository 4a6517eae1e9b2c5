"""From a camera frame to candidate ellipses (§III.A, §IV).

:func:`detect_ellipses` turns an image into the pixel ellipses of eq. (4) that the
planner takes. The default ``method="moments"``:

1. computes a per-pixel score map (:mod:`conic_planner.metrics`; grayscale
   intensity by default) and thresholds it;
2. labels the connected regions that pass (8-connectivity), dropping those
   smaller than ``min_area``;
3. fits each region to sub-pixel accuracy from *coverage-weighted* moments.
   Anti-aliased edge pixels hold the fraction of the pixel the region covers,
   ``c = (score − background) / (region level − background)``, with the region
   level the mean score well inside the region and the background a plane fitted
   to a ring just outside it. For a uniform elliptic region of shape matrix
   ``S`` (eq. (4)) the area-weighted covariance is ``S / 4``; the pixel-centre
   sums are corrected by Sheppard's ``1/12`` pixel² term;
4. keeps the fit when the region *is* that ellipse to within a pixel: the ellipse
   shrunk by 1 px has at least ``inscribed_fraction`` (99 %) of its pixels
   passing the threshold, the ellipse grown by 1 px holds 99 % of the region,
   and the ellipse lies in the image. (Its own boundary runs through partly
   covered pixels, some of which fall below the threshold.) Otherwise — a
   skyline, a gradient, a blob with a hole, a region cut by the image border —
   it searches for the largest-area ellipse whose pixels all pass (at least
   99 % by construction), so that the line of sight lands on good background.

``method="canny"`` is the paper's route: Canny edges, then a least-squares ellipse
fit to each edge chain (OpenCV's ``fitEllipse``). It is kept for comparison; it
is accurate to about a pixel and does not guarantee inscribed ellipses.

Coordinates: pixel (column i, row j) is centred at ``(x, y) = (i, j)``; angles γ
are in degrees in eq. (4)'s convention (see :class:`~conic_planner.Ellipse`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize

from .ellipse import Ellipse
from .exceptions import ImageError, InputError
from .metrics import intensity

__all__ = ["detect_ellipses", "ellipse_from_shape", "prepare_image", "score_map"]

Metric = Callable[[NDArray[np.float32]], ArrayLike]

_KERNEL = np.ones((3, 3), np.uint8)
_METHODS = ("moments", "canny")


# -- input ------------------------------------------------------------------------


def prepare_image(image: ArrayLike, color_order: str = "rgb") -> NDArray[np.float32]:
    """Validate an image and return it as float32 in 0–255, channels in RGB order.

    Accepted: uint8 (0–255) or float (0–1, scaled by 255) arrays of shape
    ``(H, W)``, ``(H, W, 1)``, ``(H, W, 3)`` or ``(H, W, 4)`` (alpha is kept but
    ignored by the shipped metrics). ``color_order="bgr"`` marks OpenCV-ordered
    colour images (as ``cv2.imread`` returns them); they are reordered to RGB.

    Raises:
        ImageError: for an empty image, an unsupported dtype or shape, NaN or
            infinite values, or floats outside [0, 1].
    """
    if color_order not in ("rgb", "bgr"):
        raise ImageError(f"color_order must be 'rgb' or 'bgr', got {color_order!r}")
    arr = np.asarray(image)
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
            :func:`conic_planner.metrics.intensity` (grayscale, 0–255).
        color_order: ``"rgb"`` or ``"bgr"`` for colour images.
    """
    img = prepare_image(image, color_order)
    fn = intensity if metric is None else metric
    if not callable(fn):
        raise InputError(f"metric must be a callable image -> score map, got {fn!r}")
    score = np.asarray(fn(img), dtype=np.float32)
    if score.shape != img.shape[:2]:
        raise ImageError(
            f"the metric must return a score map of shape {img.shape[:2]}, got {score.shape}"
        )
    if not np.all(np.isfinite(score)):
        raise ImageError("the metric returned NaN or infinite scores")
    return score


# -- geometry helpers -------------------------------------------------------------


def ellipse_from_shape(center: ArrayLike, shape: ArrayLike, intensity: float = 0.0) -> Ellipse:
    """The :class:`Ellipse` with centre ``center`` and shape matrix ``shape`` (eq. (4)).

    ``shape`` is ``S = R(γ)ᵀ diag(a², b²) R(γ)`` [pixels²]; the result has
    ``a ≥ b`` and ``γ ∈ (−90°, 90°]``.
    """
    (p, q), (_, r) = np.asarray(shape, dtype=float)
    # Eigen-decomposition of the symmetric 2x2 S in closed form: the a axis is
    # at angle φ = ½ atan2(2q, p − r) in pixel coordinates, and γ = −φ.
    mid, half = 0.5 * (p + r), math.hypot(0.5 * (p - r), q)
    lo = mid - half
    if not lo > 0.0:
        raise InputError(f"the shape matrix must be positive definite, got {[[p, q], [q, r]]}")
    gamma = -math.degrees(0.5 * math.atan2(2.0 * q, p - r))
    if gamma <= -90.0:
        gamma += 180.0
    c = np.asarray(center, dtype=float)
    return Ellipse(float(c[0]), float(c[1]), math.sqrt(mid + half), math.sqrt(lo), gamma, intensity)


def _inside_box(e: Ellipse, shape: tuple[int, int], grow: float = 0.0):
    """``(box, inside)``: the slices of the bounding box of ``e`` (semi-axes grown
    by ``grow`` pixels) in an array of ``shape``, and the boolean mask of the pixel
    centres in that box that lie inside the ellipse (eq. (4))."""
    H, W = shape
    a, b = e.a + grow, e.b + grow
    c, s, ex, ey = _extents(e, grow)
    # S⁻¹ for S = R(γ)ᵀ diag(a², b²) R(γ), written out.
    p = c * c / (a * a) + s * s / (b * b)
    q = c * s * (1.0 / (b * b) - 1.0 / (a * a))
    r = s * s / (a * a) + c * c / (b * b)
    i0, i1 = max(0, math.ceil(e.xc - ex)), min(W - 1, math.floor(e.xc + ex))
    j0, j1 = max(0, math.ceil(e.yc - ey)), min(H - 1, math.floor(e.yc + ey))
    i1, j1 = max(i1, i0 - 1), max(j1, j0 - 1)
    dx = np.arange(i0, i1 + 1) - e.xc
    dy = (np.arange(j0, j1 + 1) - e.yc)[:, None]
    level = (p * dx) * dx + (2.0 * q * dx) * dy + r * dy * dy
    return (slice(j0, j1 + 1), slice(i0, i1 + 1)), level <= 1.0


def _extents(e: Ellipse, grow: float = 0.0) -> tuple[float, float, float, float]:
    """``(cos γ, sin γ, ex, ey)``: the half-widths of ``e``'s bounding box (semi-axes
    grown by ``grow``), ``√S_xx`` and ``√S_yy`` for ``S = R(γ)ᵀ diag(a², b²) R(γ)``."""
    a, b = e.a + grow, e.b + grow
    g = math.radians(e.gamma_deg)
    c, s = math.cos(g), math.sin(g)
    return c, s, math.sqrt(c * c * a * a + s * s * b * b), math.sqrt(s * s * a * a + c * c * b * b)


def _in_image(e: Ellipse, shape: tuple[int, int], offset=(0, 0)) -> bool:
    """Whether ``e`` (shifted by ``offset`` pixels) lies inside an image of ``shape``."""
    H, W = shape
    _, _, ex, ey = _extents(e)
    x, y = e.xc + offset[0], e.yc + offset[1]
    return x - ex >= -0.5 and x + ex <= W - 0.5 and y - ey >= -0.5 and y + ey <= H - 0.5


def _pixel_stats(e: Ellipse, mask: NDArray[np.bool_], score=None, grow: float = 0.0):
    """``(n, n_pass, mean)``: how many pixel centres lie in ``e`` (semi-axes grown by
    ``grow``), how many of them pass (``mask``), and their mean ``score`` (NaN when
    no score is given or no centre lies inside)."""
    box, inside = _inside_box(e, mask.shape, grow)
    n = np.count_nonzero(inside)
    n_pass = np.count_nonzero(mask[box] & inside)
    if n == 0 or score is None:
        return n, n_pass, float("nan")
    return n, n_pass, float(np.sum(score[box], where=inside) / n)


def _pass_fraction(e: Ellipse, mask: NDArray[np.bool_]) -> float:
    """Share of the pixels whose centres lie in ``e`` that pass (``mask``)."""
    n, n_pass, _ = _pixel_stats(e, mask)
    return n_pass / n if n else 0.0


# -- the moments method -----------------------------------------------------------


class _Region:
    """One connected region that passes the threshold, in its region of interest.

    ``score``, ``mask`` and ``labels`` are views of the ROI: the region's bounding
    box grown by ``PAD`` pixels, clipped to the image; ``offset`` is the ROI's
    top-left pixel (x, y). :meth:`select` picks the region by one of its pixels.
    """

    PAD = 5

    def __init__(self, score, mask8, labels, bbox):
        H, W = score.shape
        x, y, w, h = bbox
        self.touches_border = x == 0 or y == 0 or x + w == W or y + h == H
        i0, j0 = max(0, x - self.PAD), max(0, y - self.PAD)
        i1, j1 = min(W, x + w + self.PAD), min(H, y + h + self.PAD)
        self.offset = (i0, j0)
        self.image_shape = (H, W)
        self.score = score[j0:j1, i0:i1]
        self.mask = mask8[j0:j1, i0:i1].view(bool)
        self.labels = labels[j0:j1, i0:i1]

    def select(self, point) -> bool:
        """Pick the region through ``point`` (x, y in image pixels)."""
        self.k = int(self.labels[point[1] - self.offset[1], point[0] - self.offset[0]])
        self.region = self.labels == self.k
        self.area = int(np.count_nonzero(self.region))
        return self.k > 0

    def to_image(self, e: Ellipse, intensity: float) -> Ellipse:
        """``e`` (ROI coordinates) in image coordinates, with ``intensity``."""
        return Ellipse(
            e.xc + self.offset[0], e.yc + self.offset[1], e.a, e.b, e.gamma_deg, intensity
        )


def _solve3(r0, r1, r2, rhs):
    """Solve the symmetric 3x3 system with rows r0, r1, r2 by Cramer's rule (floats)."""

    def det(a, b, c):
        return (
            a[0] * (b[1] * c[2] - b[2] * c[1])
            - a[1] * (b[0] * c[2] - b[2] * c[0])
            + a[2] * (b[0] * c[1] - b[1] * c[0])
        )

    d = det(r0, r1, r2)
    if not abs(d) > 1e-12 * abs(r0[0] * r1[1] * r2[2]):
        return None
    cols = list(zip(r0, r1, r2, strict=True))  # columns of the (symmetric) matrix
    out = []
    for k in range(3):
        m = [list(c) for c in cols]
        m[k] = list(rhs)
        out.append(det(*zip(*m, strict=True)) / d)
    return out


def _moment_fit(reg: _Region) -> Ellipse | None:
    """Coverage-weighted moment ellipse (ROI coordinates), or None when it cannot apply."""
    if reg.touches_border:
        return None  # cut by the image border: not a whole region
    S = reg.score
    region = reg.region.view(np.uint8)
    free = reg.labels == 0
    inner = cv2.erode(region, _KERNEL, iterations=2)
    grown2 = cv2.dilate(region, _KERNEL, iterations=2)
    grown4 = cv2.dilate(grown2, _KERNEL, iterations=2)
    ring = (grown4 > grown2) & free
    band = (grown2 > inner) & (free | reg.region)
    # The background: a plane b0 + b1 x + b2 y fitted to the ring by least
    # squares, from the ring's moments (normal equations).
    mr = cv2.moments(ring.view(np.uint8), binaryImage=True)
    if mr["m00"] < 8:
        return None
    ms = cv2.moments(S * ring)
    plane = _solve3(
        (mr["m00"], mr["m10"], mr["m01"]),
        (mr["m10"], mr["m20"], mr["m11"]),
        (mr["m01"], mr["m11"], mr["m02"]),
        (ms["m00"], ms["m10"], ms["m01"]),
    )
    if plane is None:
        return None  # a degenerate (collinear) ring
    b0, b1, b2 = plane
    # The region's level: its mean score at least 2 px inside.
    level = cv2.mean(S, mask=inner if inner.any() else region)[0]
    h, w = S.shape
    corners = b0 + b1 * np.array([0, w - 1, 0, w - 1]) + b2 * np.array([0, 0, h - 1, h - 1])
    if level - corners.max() < 1.0:
        return None  # the region is not brighter than its surroundings everywhere
    bg = (b0 + b1 * np.arange(w, dtype=np.float32))[None, :] + (
        b2 * np.arange(h, dtype=np.float32)
    )[:, None]
    cover = S - bg
    cover /= level - bg
    np.clip(cover, -0.25, 1.25, out=cover)
    cover[~band] = 0.0
    cover[inner.view(bool)] = 1.0
    m = cv2.moments(cover)
    if m["m00"] <= 0.0:
        return None
    # Central moments, with Sheppard's 1/12 pixel² for the pixels' own extent.
    cxx = m["mu20"] / m["m00"] + 1.0 / 12.0
    cyy = m["mu02"] / m["m00"] + 1.0 / 12.0
    cxy = m["mu11"] / m["m00"]
    if not (cxx > 0.0 and cxx * cyy - cxy * cxy > 0.0):
        return None
    center = (m["m10"] / m["m00"], m["m01"] / m["m00"])
    return ellipse_from_shape(center, [[4.0 * cxx, 4.0 * cxy], [4.0 * cxy, 4.0 * cyy]])


def _is_region_ellipse(fit: Ellipse, reg: _Region, fraction: float) -> float | None:
    """If the region is the moment ellipse ``fit`` to within a pixel, its intensity.

    Sub-pixel fitting puts the ellipse's boundary through partly covered pixels,
    some of which fall below the threshold; so the test allows one pixel each
    way: the ellipse shrunk by 1 px must pass (``fraction`` of its pixels), and the
    ellipse grown by 1 px must hold ``fraction`` of the region's pixels. A region
    that is not an ellipse (corners, a skyline, a hole, a spike) fails one of them.

    Returns the mean score of the shrunk ellipse's pixels (those fully inside the
    region) when the test passes, else None.
    """
    if min(fit.a, fit.b) <= 1.5 or not _in_image(fit, reg.image_shape, reg.offset):
        return None
    n, n_pass, core_mean = _pixel_stats(fit, reg.mask, reg.score, grow=-1.0)
    if n_pass < fraction * n:
        return None
    box, inside = _inside_box(fit, reg.region.shape, grow=1.0)
    if np.count_nonzero(reg.region[box] & inside) < fraction * reg.area:
        return None
    return core_mean


def _edge_points(region: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Points of the region's edge (x, y): halfway between each pixel outside the
    region (or outside the ROI) and each of its 8 neighbours inside it."""
    framed = np.pad(region, 1)
    points = []
    for dj, di in ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)):
        neighbour_in = np.roll(framed, (-dj, -di), axis=(0, 1))
        oj, oi = np.nonzero(neighbour_in & ~framed)
        points.append(np.column_stack([oi - 1.0 + 0.5 * di, oj - 1.0 + 0.5 * dj]))
    return np.unique(np.vstack(points), axis=0)


def _inscribed(region: NDArray[np.bool_], starts) -> Ellipse | None:
    """Largest-area ellipse inside the region's edge (ROI coordinates).

    For a centre c and a unit-determinant shape S₁ the largest admissible scale
    is ``t² = min_q (q − c)ᵀ S₁⁻¹ (q − c)`` over the edge points q
    (:func:`_edge_points`), and the area is ``π t²``; Nelder–Mead maximises it
    over (c, aspect, angle) from each start.
    """
    edge = _edge_points(region)
    ox, oy = edge[:, 0].copy(), edge[:, 1].copy()

    def t2(p):
        cx, cy, rho, theta = p
        c, s = np.cos(theta), np.sin(theta)
        dx, dy = ox - cx, oy - cy
        # S₁⁻¹ = R(θ)ᵀ diag(e^{-2ρ}, e^{2ρ}) R(θ), R(θ) rotating d into the axes.
        u = c * dx - s * dy
        v = s * dx + c * dy
        return float(np.min(u * u * np.exp(-2 * rho) + v * v * np.exp(2 * rho)))

    best = None
    for p0, step in starts:
        res = minimize(
            lambda p: -t2(p),
            p0,
            method="Nelder-Mead",
            options={
                "initial_simplex": np.vstack([p0, p0 + np.diag(step)]),
                "xatol": 1e-2,  # pixels (and radians): far below a pixel
                "fatol": 1e-3,  # pixels²
                "maxiter": 800,
            },
        )
        if best is None or -res.fun > best[1]:
            best = (res.x, -res.fun)
    (cx, cy, rho, theta), tt = best
    if tt <= 0.25:
        return None
    t = np.sqrt(tt) * (1.0 - 1e-9)
    a, b = t * np.exp(rho), t * np.exp(-rho)
    R = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    return ellipse_from_shape((cx, cy), R.T @ np.diag([a * a, b * b]) @ R)


def _inscribed_for_region(reg: _Region, fraction: float) -> Ellipse | None:
    """The inscribed ellipse of a non-elliptical region (ROI coordinates)."""
    region = reg.region
    dist = cv2.distanceTransform(
        np.pad(region.astype(np.uint8), 1), cv2.DIST_L2, cv2.DIST_MASK_PRECISE
    )[1:-1, 1:-1]
    j, i = np.unravel_index(int(np.argmax(dist)), dist.shape)
    r0 = max(float(dist[j, i]), 1.0)
    step = np.array([r0 / 2, r0 / 2, 0.3, 0.5])
    starts = [(np.array([i, j, 0.0, 0.0]), step)]
    # The region's own (binary) moments suggest an aspect and an orientation.
    m = cv2.moments(region.astype(np.uint8), binaryImage=True)
    cov = np.array([[m["mu20"], m["mu11"]], [m["mu11"], m["mu02"]]]) / max(m["m00"], 1.0)
    if np.linalg.eigvalsh(cov)[0] > 0:
        shape = ellipse_from_shape((0, 0), cov)
        rho, g = 0.5 * np.log(shape.a / shape.b), np.deg2rad(shape.gamma_deg)
        starts.append((np.array([i, j, rho, g]), step))
        fx, fy = m["m10"] / m["m00"], m["m01"] / m["m00"]
        if region[round(fy), round(fx)]:
            starts.append((np.array([fx, fy, rho, g]), step))
    e = _inscribed(region, starts)
    # Edge points bound the ellipse to within a pixel's leak; make sure.
    return None if e is None else _shrink_to_pass(e, region, fraction)


def _shrink_to_pass(e: Ellipse, mask: NDArray[np.bool_], fraction: float) -> Ellipse:
    """``e`` with both semi-axes reduced by the same δ, in steps of 0.05 px, until
    ``fraction`` of its pixels pass (δ stops at half the smaller semi-axis)."""
    delta, step, limit = 0.0, 0.05, 0.5 * min(e.a, e.b)
    while _pass_fraction(_shrunk(e, delta), mask) < fraction and delta + step < limit:
        delta += step
    return _shrunk(e, delta)


def _shrunk(e: Ellipse, delta: float) -> Ellipse:
    return Ellipse(e.xc, e.yc, e.a - delta, e.b - delta, e.gamma_deg, e.intensity)


def _detect_moments(score, threshold, min_area, inscribed_fraction, strict):
    mask8 = cv2.compare(score, float(threshold), cv2.CMP_GE) // 255  # 0/1 uint8
    # Labels without per-region statistics are cheap; outer contours give each
    # region's box and a first pixel, in raster order once sorted.
    _, labels = cv2.connectedComponents(mask8, connectivity=8)
    contours, _ = cv2.findContours(mask8, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    firsts = [(int(c[0, 0, 0]), int(c[0, 0, 1])) for c in contours]
    order = sorted(range(len(contours)), key=lambda n: (firsts[n][1], firsts[n][0]))
    out = []
    for n in order:
        bbox = cv2.boundingRect(contours[n])
        if bbox[2] * bbox[3] < min_area:
            continue
        reg = _Region(score, mask8, labels, bbox)
        if not reg.select(firsts[n]) or reg.area < min_area:
            continue
        fit = _moment_fit(reg)
        core = _is_region_ellipse(fit, reg, inscribed_fraction) if fit is not None else None
        if core is not None:
            e, level = fit, core
            if strict:
                e = _shrink_to_pass(e, reg.mask, inscribed_fraction)
        else:
            e = _inscribed_for_region(reg, inscribed_fraction)
            if e is None:
                continue
            level = _pixel_stats(e, reg.mask, reg.score)[2]
        if np.pi * e.a * e.b < min_area:
            continue
        out.append(reg.to_image(e, level))
    return out


# -- the paper's route: Canny + ellipse fit ----------------------------------------


def _detect_canny(score, threshold, min_area, canny_low, canny_high):
    img8 = np.clip(np.rint(score), 0, 255).astype(np.uint8)
    edges = cv2.Canny(img8, canny_low, canny_high, L2gradient=True)
    _, labels = cv2.connectedComponents(edges, connectivity=8)
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols]
    order = np.argsort(lab, kind="stable")
    splits = np.flatnonzero(np.diff(lab[order])) + 1
    mask = score >= threshold
    out = []
    for idx in np.split(order, splits):
        if idx.size < 20:
            continue
        pts = np.column_stack([cols[idx], rows[idx]]).astype(np.float32)
        (cx, cy), (width, height), angle = cv2.fitEllipse(pts)
        if not (width > 0 and height > 0) or np.pi * width * height / 4 < min_area:
            continue
        t = np.deg2rad(angle)
        uw = np.array([np.cos(t), np.sin(t)])  # OpenCV: the width axis, y down
        uh = np.array([-np.sin(t), np.cos(t)])
        shape = (width / 2) ** 2 * np.outer(uw, uw) + (height / 2) ** 2 * np.outer(uh, uh)
        e = ellipse_from_shape((cx, cy), shape)
        if _pass_fraction(e, mask) < 0.5:
            continue  # the edge of a dark region, not of a bright one
        if any(np.hypot(e.xc - o.xc, e.yc - o.yc) < 2.0 and abs(e.a - o.a) < 3.0 for o in out):
            continue  # the same region's edge chain seen twice
        core = -1.0 if min(e.a, e.b) > 1.5 else 0.0  # pixels ≥ 1 px inside
        out.append(
            Ellipse(e.xc, e.yc, e.a, e.b, e.gamma_deg, _pixel_stats(e, mask, score, core)[2])
        )
    return out


# -- public entry point ------------------------------------------------------------


def detect_ellipses(
    image: ArrayLike,
    threshold: float = 128.0,
    metric: Metric | None = None,
    *,
    method: str = "moments",
    min_area: float = 25.0,
    color_order: str = "rgb",
    inscribed_fraction: float = 0.99,
    strict_inscribed: bool = False,
    canny_low: float = 50.0,
    canny_high: float = 150.0,
) -> list[Ellipse]:
    """Detect bright background regions as pixel ellipses (eq. (4)).

    Args:
        image: A camera frame: uint8 (0–255) or float (0–1), gray, RGB or RGBA
            (see :func:`prepare_image`; colour images become gray by BT.601 luma
            under the default metric).
        threshold: Score a pixel needs to count as good background (0–255 scale
            for the shipped metrics). Default 128, mid-gray.
        metric: Per-pixel score map (see :mod:`conic_planner.metrics`); default
            grayscale intensity, the paper's metric.
        method: ``"moments"`` (sub-pixel, inscribed; default) or ``"canny"`` (the
            paper's edges + ellipse fit).
        min_area: Regions (and ellipses) smaller than this are dropped [pixels²].
        color_order: ``"rgb"`` or ``"bgr"`` (OpenCV's ``imread`` order).
        inscribed_fraction: Share of pixels that must pass the threshold: in the
            moment fit shrunk by 1 px (to keep it), and in the inscribed ellipse
            of a region that is not an ellipse (moments method).
        strict_inscribed: Also shrink the sub-pixel fit of an elliptic region
            until ``inscribed_fraction`` of its pixels pass. Off by default: its
            boundary pixels are only partly covered, and some fall below the
            threshold (a median of 98.5 % pass, down to ~88 % for small, dim
            regions), so this trades a few tenths of a pixel of semi-axis (both
            semi-axes shrink by the same amount; at most 0.3 px in the tests) for
            the guarantee.
        canny_low: Canny's lower hysteresis threshold (canny method).
        canny_high: Canny's upper hysteresis threshold (canny method).

    Returns:
        One :class:`Ellipse` per region, in raster order of the regions' first
        pixel; ``intensity`` is the region's mean score (for a moment fit, over
        its pixels at least 1 px inside the boundary).

    Raises:
        ImageError: for an unusable image or score map; InputError for bad
            options.
    """
    if method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    try:
        threshold = float(threshold)
        min_area = float(min_area)
    except (TypeError, ValueError) as exn:
        raise InputError("threshold and min_area must be numbers") from exn
    if not np.isfinite(threshold):
        raise InputError(f"threshold must be finite, got {threshold}")
    if not (np.isfinite(min_area) and min_area >= 0):
        raise InputError(f"min_area must be ≥ 0 pixels², got {min_area}")
    if not 0.0 < inscribed_fraction <= 1.0:
        raise InputError(f"inscribed_fraction must be in (0, 1], got {inscribed_fraction}")
    score = score_map(image, metric, color_order)
    if method == "canny":
        return _detect_canny(score, threshold, min_area, canny_low, canny_high)
    return _detect_moments(score, threshold, min_area, inscribed_fraction, bool(strict_inscribed))
