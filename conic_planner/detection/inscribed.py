"""The largest inscribed ellipse of a thresholded region, in bounded time.

For a region that is not a sharp-edged ellipse (a skyline, a gradient, a blob
with a hole, a smooth-edged blob, a region cut by the image border) the detector
returns the largest-area ellipse whose pixel centres pass the threshold, so that
a line of sight through it lands on good background.

The search works on the region's *edge points*, halfway between each pixel
outside the region and each of its 8 neighbours inside. For a centre c, an
orientation θ and an aspect ``e^{2ρ}``, the largest admissible scale is
``t² = min_q (u² e^{−2ρ} + v² e^{2ρ})`` over the edge points q (u, v their
offsets from c along the axes), and the area is ``π t²``. Its cost is bounded:

1. one distance transform of the region's ROI gives the largest inscribed disc
   (radius r0, centre c0). An ellipse of semi-minor axis b holds a disc of radius
   b, so a region with ``r0 − ½ < min_axis`` is dropped, and no ellipse with
   ``a/b ≤`` :data:`ASPECT_MAX` reaches farther than ``ASPECT_MAX · r0`` from its
   centre: only the edge points in that window around the candidate centres
   count, whatever the region's size;
2. a fixed grid of candidates (2 centres × 8 orientations × 4 aspects, from the
   region's own moments) is scored at once;
3. a pattern search refines the best, at most :data:`MAX_ITERATIONS` rounds of 8
   moves, each round one matrix product of the candidates' quadratic forms
   with the features of the window's edge points;
4. a bisection on a common shrink of both semi-axes (at most 12 steps, each a
   pass over the ellipse's bounding box) makes sure that ``fraction`` of the
   pixel centres inside pass.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.detection.regions import pass_fraction
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse

__all__ = [
    "ASPECT_MAX",
    "BLOCK_COLUMNS",
    "BLOCK_ROWS",
    "MAX_ITERATIONS",
    "clearance_scores",
    "distance_to_outside",
    "edge_points",
    "inscribed_ellipse",
    "quadratic_forms",
    "shrink_to_pass",
]

#: Largest axis ratio a/b searched. It bounds the search window (see the module
#: docstring); a region longer than this relative to its width (a long horizon
#: band) gets an ellipse of this ratio.
ASPECT_MAX = 16.0

#: Rounds of the pattern search (each halves the steps when no move improves).
MAX_ITERATIONS = 40

#: The pattern search stops when its centre step falls below this [pixels]; the
#: final shrink makes the result safe whatever is left.
STEP_TOLERANCE = 0.05

_RHO_MAX = 0.5 * math.log(ASPECT_MAX)


def distance_to_outside(region: NDArray[np.bool_]) -> NDArray[np.float32]:
    """The exact Euclidean distance [pixels] from each pixel centre of ``region`` to
    the nearest pixel centre outside it (or outside the array), 0 outside; float32,
    of ``region``'s shape.

    OpenCV's ``distanceTransform(DIST_L2, DIST_MASK_PRECISE)``, run by OpenCV's own
    code: with Intel IPP enabled (the default of the PyPI wheels) that call goes to
    ``ippiTrueDistanceTransform``, whose values change from call to call by a few
    10⁻⁶ pixels (opencv/opencv#24082, open), enough to move the inscribed search's
    start between tied maxima, so that the same frame would not always give the
    same ellipse. ``cv2.ipp.setUseIPP`` is per thread; it is restored afterwards.
    """
    padded = np.pad(region.view(np.uint8), 1)
    ipp = cv2.ipp.useIPP()
    cv2.ipp.setUseIPP(False)
    try:
        dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    finally:
        cv2.ipp.setUseIPP(ipp)
    return dist[1:-1, 1:-1]


def edge_points(region: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Edge points (x, y) of ``region``: halfway between each pixel outside the
    region (or outside the array) and each of its 8 neighbours inside it, each
    point once.

    Each is the midpoint of a pair of neighbours one in and one out: of a row pair
    (x + ½, y), of a column pair (x, y + ½), or of either diagonal of a 2 × 2 block
    (its centre, which both diagonals share). So three comparisons of the framed
    array find them all, each once: index k of a comparison is the pair of framed
    pixels k and k + 1, at x (or y) = k − ½.
    """
    framed = np.pad(region, 1)
    rows = np.not_equal(framed[1:-1, :-1], framed[1:-1, 1:])
    cols = np.not_equal(framed[:-1, 1:-1], framed[1:, 1:-1])
    blocks = np.not_equal(framed[:-1, :-1], framed[1:, 1:])
    blocks |= np.not_equal(framed[:-1, 1:], framed[1:, :-1])
    (rj, ri), (cj, ci), (bj, bi) = np.nonzero(rows), np.nonzero(cols), np.nonzero(blocks)
    x = np.concatenate([ri - 0.5, ci.astype(np.float64), bi - 0.5])
    y = np.concatenate([rj.astype(np.float64), cj - 0.5, bj - 0.5])
    return np.column_stack([x, y])


def inscribed_ellipse(
    region: NDArray[np.bool_], fraction: float, min_axis: float
) -> tuple[Ellipse, float] | None:
    """The largest inscribed ellipse of ``region`` (array coordinates) and the share
    of its pixel centres in ``region``, or None when the region cannot hold one of
    semi-minor axis ≥ ``min_axis`` pixels.

    At least ``fraction`` of the pixel centres inside the result are in ``region``
    whenever a shrink of under half its semi-minor axis achieves it.
    """
    H, W = region.shape
    dist = distance_to_outside(region)
    j0, i0 = np.unravel_index(int(np.argmax(dist)), dist.shape)
    r0 = float(dist[j0, i0])  # distance to the nearest pixel centre outside
    if r0 - 0.5 < min_axis:
        return None  # a line, a speck, a thin ring: no ellipse of b ≥ min_axis fits
    centres = [(float(i0), float(j0))]
    theta_m, rho_m = 0.0, 0.0
    m = cv2.moments(region.view(np.uint8), binaryImage=True)
    if m["m00"] > 0:
        fx, fy = m["m10"] / m["m00"], m["m01"] / m["m00"]
        cov = [[m["mu20"] / m["m00"] + 1 / 12, m["mu11"] / m["m00"]]]
        cov.append([cov[0][1], m["mu02"] / m["m00"] + 1 / 12])
        try:
            shape = Ellipse.from_shape((0.0, 0.0), cov)
            theta_m = math.radians(shape.gamma_deg)
            rho_m = min(0.5 * math.log(shape.a / shape.b), _RHO_MAX)
        except EllipseError:
            pass
        jf, i_f = round(fy), round(fx)
        if 0 <= jf < H and 0 <= i_f < W and dist[jf, i_f] >= 0.5 * r0:
            centres.append((fx, fy))
    # The window: no admissible ellipse reaches beyond ASPECT_MAX · r0 of its
    # centre. Search a window of a quarter of that first; only if the ellipse found
    # comes near the window's edge (which counts as region edge) widen it.
    full = ASPECT_MAX * r0 + 2.0
    for reach in (min(4.0 * r0 + 2.0, full), full):
        best, best_t2, limit = _search(region, centres, reach, r0, theta_m, rho_m)
        if best_t2 <= 0.0 or math.sqrt(best_t2) * math.exp(abs(best[2])) < limit - 1.0:
            break
    if best_t2 <= 0.0:
        return None
    t = math.sqrt(best_t2) * (1.0 - 1e-9)
    cx, cy, rho, theta = best
    a, b = t * math.exp(rho), t * math.exp(-rho)
    if a < b:
        a, b, theta = b, a, theta + math.pi / 2
    if b < min_axis:
        return None
    gamma = (math.degrees(theta) + 90.0) % 180.0 - 90.0
    e = Ellipse(cx, cy, a, b, gamma if gamma != -90.0 else 90.0, 0.0)
    # Edge points bound the ellipse to within a pixel's leak; make sure.
    e, passed = shrink_to_pass(e, region, fraction)
    return (e, passed) if e.b >= min_axis else None


def _search(region, centres, reach, r0, theta_m, rho_m):
    """Grid and pattern search for the largest inscribed ellipse within ``reach``
    pixels of the candidate centres: ``(params, t², limit)``, ``limit`` the
    distance from the best centre to the nearest window edge not on the array's
    own border."""
    H, W = region.shape
    xs, ys = [c[0] for c in centres], [c[1] for c in centres]
    wi0, wi1 = max(0, math.floor(min(xs) - reach)), min(W, math.ceil(max(xs) + reach) + 1)
    wj0, wj1 = max(0, math.floor(min(ys) - reach)), min(H, math.ceil(max(ys) + reach) + 1)
    edge = edge_points(region[wj0:wj1, wi0:wi1])
    # Coordinates about the first centre, so that the expanded quadratic form loses
    # no precision to large pixel coordinates.
    x0, y0 = xs[0], ys[0]
    feats = _features(edge[:, 0] + (wi0 - x0), edge[:, 1] + (wj0 - y0))

    on_region = _region_test(region)

    def t2(params, phi) -> list[float]:
        """t² of each candidate ``(cx, cy, ρ, θ)`` (:func:`clearance_scores`)."""
        rows = [v for p in params for v in _weight_row(p, x0, y0)]
        ok = [on_region(p[0], p[1]) and abs(p[2]) <= _RHO_MAX for p in params]
        return clearance_scores(rows, phi, ok)

    grid = [
        (cx, cy, rho, theta_m + k * math.pi / 8)
        for cx, cy in centres
        for rho in sorted({0.0, 0.5 * rho_m, rho_m, min(1.5 * rho_m, _RHO_MAX)})
        for k in range(1 if rho == 0.0 else 8)
    ]
    scores = t2(grid, feats)
    k = max(range(len(scores)), key=scores.__getitem__)
    best, best_t2 = list(grid[k]), scores[k]
    # The pattern search moves the ellipse by a fraction of its size: only the edge
    # points within twice its scale can bound it. The final value is over all.
    keep = quadratic_forms(np.array([_weight_row(best, x0, y0)]), feats)[0] <= 4.0 * max(
        best_t2, r0 * r0
    )
    phi = np.ascontiguousarray(feats[:, keep])
    steps = [0.5 * r0, 0.5 * r0, 0.25, 0.2]
    for _ in range(MAX_ITERATIONS):
        scores, trial = _round(best, steps, phi, on_region, x0, y0)
        k = max(range(8), key=scores.__getitem__)
        if scores[k] > best_t2 * (1.0 + 1e-9):
            best, best_t2 = trial[k], scores[k]
        else:
            steps = [0.5 * v for v in steps]
            if steps[0] < STEP_TOLERANCE:
                break
    best_t2 = t2([best], feats)[0]
    cx, cy = best[0], best[1]
    cuts = [
        cx - wi0 if wi0 > 0 else math.inf,
        wi1 - 1 - cx if wi1 < W else math.inf,
        cy - wj0 if wj0 > 0 else math.inf,
        wj1 - 1 - cy if wj1 < H else math.inf,
    ]
    return best, best_t2, min(cuts)


def _round(best, steps, phi, on_region, x0: float, y0: float):
    """One round of the pattern search: the 8 moves of ``best`` by ±``steps`` and
    their t² (:func:`clearance_scores`). A move of the centre keeps the form's P, Q, R; a
    move of ρ or θ keeps the centre, which is on the region."""
    P, Q, R = _weight_row(best, x0, y0)[:3]
    trial, rows, ok = [], [], []
    for sign in (1.0, -1.0):
        for axis in (0, 1):
            p = best.copy()
            p[axis] += sign * steps[axis]
            dx, dy = p[0] - x0, p[1] - y0
            gx, gy = P * dx + Q * dy, Q * dx + R * dy
            trial.append(p)
            rows += (P, Q, R, gx, gy, gx * dx + gy * dy)
            ok.append(on_region(p[0], p[1]))
        for axis in (2, 3):
            p = best.copy()
            p[axis] += sign * steps[axis]
            trial.append(p)
            rows += _weight_row(p, x0, y0)
            ok.append(abs(p[2]) <= _RHO_MAX)
    return clearance_scores(rows, phi, ok), trial


def clearance_scores(rows: list[float], phi, ok) -> list[float]:
    """t² of the candidates whose :func:`_weight_row` are ``rows`` (one after
    another, 6 numbers each): the least form over the edge points' features
    ``phi``; 0 for a candidate not ``ok`` (its centre off the region's pixels, where
    the ellipse would sit in a hole, or its aspect past ASPECT_MAX)."""
    forms = np.array(rows).reshape(-1, 6)
    if forms.shape[0] <= BLOCK_ROWS and phi.shape[1] <= BLOCK_COLUMNS:  # one block
        out = (forms @ phi).min(axis=1).tolist()
    else:
        out = quadratic_forms(forms, phi, least=True).tolist()
    return [max(v, 0.0) if good else 0.0 for v, good in zip(out, ok, strict=True)]  # ≥ 0


#: The largest products of candidate rows and edge-point features taken at once.
#: OpenBLAS runs a product on its threads past M·N·K = 2¹⁸ (a matrix–vector one
#: past m·n = 9,216), and they then spin for about 0.1 s, on the core the loop's
#: render thread and its next steps would use: blocks of 32 rows × 1,024 points
#: stay under both (a long horizon region has thousands of edge points).
BLOCK_ROWS, BLOCK_COLUMNS = 32, 1024


def quadratic_forms(rows: NDArray[np.float64], phi: NDArray[np.float64], least: bool = False):
    """``rows @ phi`` (each candidate's form at each edge point), or with ``least``
    its minimum over the points, in blocks of :data:`BLOCK_ROWS` ×
    :data:`BLOCK_COLUMNS`."""
    m, n = rows.shape[0], phi.shape[1]
    blocks = []
    for i in range(0, m, BLOCK_ROWS):
        part = [
            rows[i : i + BLOCK_ROWS] @ phi[:, j : j + BLOCK_COLUMNS]
            for j in range(0, n, BLOCK_COLUMNS)
        ]
        if least:
            blocks.append(np.minimum.reduce([b.min(axis=1) for b in part]))
        else:
            blocks.append(np.concatenate(part, axis=1))
    return np.concatenate(blocks)


def _region_test(region: NDArray[np.bool_]):
    """``on_region(cx, cy)``: whether the pixel nearest ``(cx, cy)`` (clamped to the
    array) is in ``region``, read from its bytes (a search asks it hundreds of
    times)."""
    H, W = region.shape
    flat = region.tobytes()

    def on_region(cx: float, cy: float) -> bool:
        return flat[min(max(round(cy), 0), H - 1) * W + min(max(round(cx), 0), W - 1)] != 0

    return on_region


def _features(dx: NDArray[np.float64], dy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The columns ``(x², 2xy, y², −2x, −2y, 1)`` of the points ``(dx, dy)`` (6 × N):
    the quadratic form of any ellipse at every point is then one matrix product
    (:func:`_weight_row`)."""
    return np.vstack([dx * dx, 2.0 * dx * dy, dy * dy, -2.0 * dx, -2.0 * dy, np.ones_like(dx)])


def _weight_row(params, x0: float, y0: float) -> tuple[float, ...]:
    """The row that gives ``u² e^{−2ρ} + v² e^{2ρ}`` for the ellipse ``(cx, cy, ρ, θ)``
    from :func:`_features` of points taken about ``(x0, y0)``: the form
    ``P dx² + 2Q dx dy + R dy²`` of the rotated axes, expanded about the ellipse's
    centre."""
    cx, cy, rho, theta = params
    c, s = math.cos(theta), math.sin(theta)
    alpha, beta = math.exp(-2.0 * rho), math.exp(2.0 * rho)
    P = alpha * c * c + beta * s * s
    Q = (beta - alpha) * c * s
    R = alpha * s * s + beta * c * c
    dx, dy = cx - x0, cy - y0
    gx, gy = P * dx + Q * dy, Q * dx + R * dy
    return (P, Q, R, gx, gy, gx * dx + gy * dy)


def shrink_to_pass(e: Ellipse, mask: NDArray[np.bool_], fraction: float) -> tuple[Ellipse, float]:
    """``e`` with both semi-axes reduced by the smallest common δ (found by
    bisection to 0.01 px, at most 12 steps; δ ≤ ½ b) such that ``fraction`` of the
    pixel centres inside it pass (``mask``), and the share that passes.

    If even δ = ½ b does not reach ``fraction``, that ellipse is returned with its
    (lower) share, for the caller to drop.
    """
    passed = pass_fraction(e, mask)
    if passed >= fraction:
        return e, passed
    lo, hi = 0.0, 0.5 * e.b
    best = (e.shrunk(hi), pass_fraction(e.shrunk(hi), mask))
    if best[1] < fraction:
        return best
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        trial = e.shrunk(mid)
        share = pass_fraction(trial, mask)
        if share >= fraction:
            hi, best = mid, (trial, share)
        else:
            lo = mid
        if hi - lo < 0.01:
            break
    return best
