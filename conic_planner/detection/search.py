"""The inscribed search (:mod:`conic_planner.detection.inscribed`) of every region
of a frame at once.

Per region it takes what a few calls of OpenCV give: the largest value of the
distance transform and where it is, the moments, the edge midpoints of the
window. The candidates of all regions are then scored together: the grid in one
stacked product per group of regions with a similar number of edge points, and
each round of the pattern search in one stacked product per group, for every
region still searching. The Python work grows with the passes, not with
regions × candidates × rounds.

Each stacked product is cut into blocks of at most
:data:`BLOCK_ROWS` candidates × :data:`BLOCK_COLUMNS` points per region:
OpenBLAS runs a larger one on threads that then spin.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.detection.inscribed import (
    ASPECT_MAX,
    MAX_ITERATIONS,
    STEP_TOLERANCE,
    distance_to_outside,
    edge_points,
    features,
    weight_rows,
)
from conic_planner.detection.pixels import RoiStack, shrink_all
from conic_planner.detection.regions import MIN_PASS_FRACTION
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse, ellipse_from_shape_values

__all__ = [
    "BLOCK_COLUMNS",
    "BLOCK_ROWS",
    "GRID_SIZE",
    "KEEP_POINTS",
    "LOBE_DEPTH",
    "LOBE_STARTS",
    "OTHER_GAIN",
    "RIVAL_GRID_SHARE",
    "VERIFY_ROUNDS",
    "Start",
    "inscribed_ellipse",
    "inscribed_ellipses",
    "least_forms",
    "lobe_starts",
    "other_starts",
    "ridge_start",
]

_RHO_MAX = 0.5 * math.log(ASPECT_MAX)
#: The largest products of candidate rows and edge-point features taken at once.
#: OpenBLAS runs a product on its threads past M·N·K = 2¹⁸ (a matrix–vector one
#: past m·n = 9,216), and they then spin for about 0.1 s, on the core the loop's
#: render thread and its next steps would use: blocks of 32 rows × 1,024 points
#: per region stay under both (a long horizon region has thousands of edge points).
BLOCK_ROWS, BLOCK_COLUMNS = 32, 1024
#: A point no candidate reaches: it pads a region's points to its group's count.
_FAR = features(np.array([1e6]), np.array([1e6]))[:, 0]
#: The pattern search scores at most this many edge points per region, those of
#: least form at its start (:meth:`_Batch.kept`).
KEEP_POINTS = 384
#: Candidates of the grid: 2 centres × (1 + 3 aspects × 8 orientations).
GRID_SIZE = 50
#: Rounds between checks of the pattern search's best over all points.
VERIFY_ROUNDS = 8
#: At most this many more starts per region, on the parts its own start's window
#: leaves out (:func:`lobe_starts`).
LOBE_STARTS = 3
#: A part of a region gets a start only where it is deeper than r0 / LOBE_DEPTH
#: (r0 the region's largest disc; :func:`lobe_starts`).
LOBE_DEPTH = 2.0
#: Another start goes on from the grid only where its grid best has at least this
#: share of its region's own start's grid best (the others keep theirs): its
#: ellipse must end :data:`OTHER_GAIN` times the own start's. On the shipped and
#: held-out photographs the winning starts' grid bests are at least 0.97 of the
#: own start's, and the share leaves out nearly half of the losing starts.
RIVAL_GRID_SHARE = 0.5
#: Another start's ellipse replaces the region's own start's only when larger by
#: this factor (:func:`other_starts`): near ties between the parts of one large
#: region would flip from frame to frame as a loop's view moves, and the planned
#: position with them.
OTHER_GAIN = 1.5


class Start:
    """One start of a region's search: a disc (centre, radius r0), the candidate
    centres, and the orientation and aspect of the moments.

    The region's own start is its largest disc, with the moments of the whole
    region. The others (:func:`other_starts`) are given their ``disc``, and take
    the moments of the region's part in their window, or, given ``shape`` (θ, ρ),
    that orientation and aspect and no second centre."""

    def __init__(
        self,
        region: NDArray[np.bool_],
        dist: NDArray[np.float32],
        moments,
        disc=None,
        shape: tuple[float, float] | None = None,
    ) -> None:
        self.region = region
        self.region_u8 = region.view(np.uint8)
        self.centroid = None  # the moments' centre, where it is not a centre
        if disc is None:
            _, r0, _, (i0, j0) = cv2.minMaxLoc(dist, self.region_u8)
        else:
            (i0, j0), r0 = disc
        self.r0 = float(r0)  # distance to the nearest pixel centre outside
        self.disc = (float(i0), float(j0))
        self.centres = [self.disc]
        self.theta_m = self.rho_m = 0.0
        if shape is not None:
            self.theta_m, self.rho_m = shape
        elif disc is not None and moments is None:  # the part in its window
            wi0, wi1, wj0, wj1 = _around([i0], [j0], _reach(r0), region.shape)
            part = cv2.moments(self.region_u8[wj0:wj1, wi0:wi1], binaryImage=True)
            self._take(part, wi0, wj0, dist)
        else:
            self._take(moments or cv2.moments(self.region_u8, binaryImage=True), 0, 0, dist)
        self.x0, self.y0 = self.centres[0]

    def _take(self, m, i0: int, j0: int, dist: NDArray[np.float32]) -> None:
        """The orientation and aspect of the moments ``m`` (of the region's part
        from pixel ``(i0, j0)`` on), and their centre as a second centre where it
        is a region pixel at least r0/2 deep (else :attr:`centroid`)."""
        if not m["m00"] > 0:
            return
        fx, fy = m["m10"] / m["m00"] + i0, m["m01"] / m["m00"] + j0
        sxx, sxy = m["mu20"] / m["m00"] + 1 / 12, m["mu11"] / m["m00"]
        try:
            shape = ellipse_from_shape_values(
                0.0, 0.0, sxx, sxy, m["mu02"] / m["m00"] + 1 / 12, 0.0
            )
        except EllipseError:
            shape = None  # past the pixel limit
        if shape is not None:  # (None: a line, no orientation)
            self.theta_m = math.radians(shape.gamma_deg)
            self.rho_m = min(0.5 * math.log(shape.a / shape.b), _RHO_MAX)
        H, W = self.region.shape
        jf, i_f = round(fy), round(fx)
        if 0 <= jf < H and 0 <= i_f < W and self.region[jf, i_f] and dist[jf, i_f] >= 0.5 * self.r0:
            self.centres.append((fx, fy))
        else:
            self.centroid = (fx, fy)

    def grid(self) -> list[tuple[float, float, float, float]]:
        """The grid ``(cx, cy, ρ, θ)``: each centre × the aspects 0, ½, 1 and 1½ of
        the moments' ρ × 8 orientations (one for a circle)."""
        rho_m = self.rho_m
        return [
            (cx, cy, rho, self.theta_m + k * math.pi / 8)
            for cx, cy in self.centres
            for rho in sorted({0.0, 0.5 * rho_m, rho_m, min(1.5 * rho_m, _RHO_MAX)})
            for k in range(1 if rho == 0.0 else 8)
        ]

    def window_box(self, reach: float) -> tuple[int, int, int, int]:
        """``(i0, i1, j0, j1)``: the pixels within ``reach`` of the centres' box."""
        xs, ys = [c[0] for c in self.centres], [c[1] for c in self.centres]
        return _around(xs, ys, reach, self.region.shape)

    def window(self, reach: float) -> NDArray[np.float64]:
        """The features (6 × P, about the first centre) of the edge points of the
        region cut to ``reach`` pixels around its centres (the cut counts as edge)."""
        self.box = wi0, wi1, wj0, wj1 = self.window_box(reach)
        edge = edge_points(self.region[wj0:wj1, wi0:wi1])
        return features(edge[:, 0] + (wi0 - self.x0), edge[:, 1] + (wj0 - self.y0))

    def near_edge(self, best, t2: float) -> bool:
        """Whether the ellipse ``best`` of scale² ``t2`` reaches within a pixel of
        the window's edge, where that is not the region array's own."""
        H, W = self.region.shape
        wi0, wi1, wj0, wj1 = self.box
        cx, cy = best[0], best[1]
        cuts = [
            cx - wi0 if wi0 > 0 else math.inf,
            wi1 - 1 - cx if wi1 < W else math.inf,
            cy - wj0 if wj0 > 0 else math.inf,
            wj1 - 1 - cy if wj1 < H else math.inf,
        ]
        return math.sqrt(t2) * math.exp(abs(best[2])) >= min(cuts) - 1.0


def _around(xs, ys, reach: float, shape) -> tuple[int, int, int, int]:
    """``(i0, i1, j0, j1)``: the pixels of an array of ``shape`` within ``reach``
    [px] of the box of the points ``(xs, ys)``."""
    H, W = shape
    i0, i1 = max(0, math.floor(min(xs) - reach)), min(W, math.ceil(max(xs) + reach) + 1)
    j0, j1 = max(0, math.floor(min(ys) - reach)), min(H, math.ceil(max(ys) + reach) + 1)
    return i0, i1, j0, j1


def _reach(r0: float) -> float:
    """The first search window's reach around a start of disc radius ``r0`` [px]."""
    return min(4.0 * r0 + 2.0, ASPECT_MAX * r0 + 2.0)


def _bar(own: float) -> float:
    """The t² [px²] another start's ellipse must pass to replace the own start's of
    t² ``own``: :data:`OTHER_GAIN` times it; none passes with ``OTHER_GAIN = inf``."""
    return math.inf if math.isinf(OTHER_GAIN) else OTHER_GAIN * own


def _wide(r0: float) -> float:
    """The full search window's reach around a start of disc radius ``r0`` [px]: no
    admissible ellipse about it reaches farther."""
    return ASPECT_MAX * r0 + 2.0


def ridge_start(start: Start, dist: NDArray[np.float32], min_axis: float) -> Start | None:
    """A start at the deepest pixel within r0 of the region's moment centre, where
    that centre is not one of ``start``'s (off the region, or shallower than r0/2:
    a bar beside a wider blob, whose centre falls beside the bar), with the whole
    region's orientation and aspect; None where that pixel is the disc's, or no
    deeper than ``min_axis`` and r0 / :data:`LOBE_DEPTH`."""
    if start.centroid is None:
        return None
    cx, cy = start.centroid
    i0, i1, j0, j1 = _around([cx], [cy], start.r0, start.region.shape)
    if i0 >= i1 or j0 >= j1:
        return None
    _, depth, _, (i, j) = cv2.minMaxLoc(dist[j0:j1, i0:i1], start.region_u8[j0:j1, i0:i1])
    disc = (i + i0, j + j0)
    if not (depth > min_axis and depth * LOBE_DEPTH > start.r0) or disc == start.disc:
        return None
    return Start(start.region, dist, None, (disc, float(depth)), (start.theta_m, start.rho_m))


def lobe_starts(start: Start, dist: NDArray[np.float32], min_axis: float, taken=()) -> list[Start]:
    """Starts on the parts of a region that the windows of ``start`` and of the
    starts ``taken`` leave out: in turn, the deepest pixel (distance d to the
    outside) of the region outside every window so far, while one has d >
    ``min_axis`` and d > r0 / :data:`LOBE_DEPTH`, at most :data:`LOBE_STARTS`;
    each with the moments of the region's part in its window.

    The pattern search is local: from the region's largest disc it finds the best
    ellipse around that disc, while a region of several parts (a rocket on its
    lit pad, a lamp's glare joined to a wall) may hold a larger one elsewhere. An
    ellipse centred at a pixel of depth d holds a disc of radius b ≈ d at most
    and has a ≤ ASPECT_MAX·b: its area is at most about ASPECT_MAX·π·d², while
    the region's own start gives about π·r0² or more, so a part shallower than
    r0/4 cannot win. The starts that win on the shipped and held-out photographs
    (15 of 1,502 regions, by 1.57 to 3.9 times the area) all lie at least 0.66·r0
    deep, so a start is made only deeper than r0/2 (:data:`LOBE_DEPTH`)."""
    free = start.region_u8.copy()
    for s in (start, *taken):
        i0, i1, j0, j1 = s.window_box(_reach(s.r0))
        free[j0:j1, i0:i1] = 0
    out: list[Start] = []
    while len(out) < LOBE_STARTS:
        _, depth, _, (i, j) = cv2.minMaxLoc(dist, free)
        if not (depth > min_axis and depth * LOBE_DEPTH > start.r0):
            break
        s = Start(start.region, dist, None, ((i, j), float(depth)))
        out.append(s)
        i0, i1, j0, j1 = s.window_box(_reach(s.r0))
        free[j0:j1, i0:i1] = 0
    return out


def other_starts(start: Start, dist: NDArray[np.float32], min_axis: float) -> list[Start]:
    """The starts of a region beside its own: :func:`ridge_start`, then
    :func:`lobe_starts`. The inscribed search takes the largest of their ellipses
    where it is at least :data:`OTHER_GAIN` times the own start's, else the own
    start's."""
    ridge = ridge_start(start, dist, min_axis)
    taken = () if ridge is None else (ridge,)
    return [*taken, *lobe_starts(start, dist, min_axis, taken)]


def grouped(counts: list[int]) -> list[tuple[NDArray[np.intp], int]]:
    """Indices grouped by their padded count (the next power of 2 of each count):
    ``(indices, padded count)``. A region's padding depends on its own count alone,
    so its products, and so its result, do not depend on the other regions."""
    groups: dict[int, list[int]] = {}
    for i, n in enumerate(counts):
        groups.setdefault(1 << (max(n, 1) - 1).bit_length(), []).append(i)
    return [(np.array(g), size) for size, g in groups.items()]


def stacked(feats: list[NDArray[np.float64]], size: int) -> NDArray[np.float64]:
    """``feats`` (each 6 × P_i, P_i ≤ ``size``) padded with far points to one array
    n × 6 × ``size``."""
    out = np.empty((len(feats), 6, size))
    out[:] = _FAR[None, :, None]
    for i, f in enumerate(feats):
        out[i, :, : f.shape[1]] = f
    return out


def least_forms(rows: NDArray[np.float64], phi: NDArray[np.float64]) -> NDArray[np.float64]:
    """``min_p rows[g, c] · phi[g, :, p]`` for g regions × c candidates, in blocks
    of at most BLOCK_ROWS × BLOCK_COLUMNS per region."""
    G, C, _ = rows.shape
    out = np.full((G, C), np.inf)
    for i in range(0, C, BLOCK_ROWS):
        part = out[:, i : i + BLOCK_ROWS]
        r = rows[:, i : i + BLOCK_ROWS]
        for j in range(0, phi.shape[2], BLOCK_COLUMNS):
            np.minimum(part, np.matmul(r, phi[:, :, j : j + BLOCK_COLUMNS]).min(axis=2), out=part)
    return out


class _Batch:
    """The regions searched together, their points grouped by count."""

    def __init__(self, starts: list[Start], feats: list[NDArray[np.float64]], min_axis: float):
        self.starts, self.feats, self.min_axis = starts, feats, min_axis
        self.n = len(starts)
        self.x0 = np.array([s.x0 for s in starts])
        self.y0 = np.array([s.y0 for s in starts])
        self.r0 = np.array([s.r0 for s in starts])
        masks = [s.region for s in starts]
        self.widths = np.array([m.shape[1] for m in masks])
        self.heights = np.array([m.shape[0] for m in masks])
        # Each region's pixels framed by a ring of False: a candidate's centre
        # pixel, clipped to the ring, is then one lookup whether on the array or off.
        framed = [
            cv2.copyMakeBorder(np.ascontiguousarray(s.region_u8), 1, 1, 1, 1, cv2.BORDER_CONSTANT)
            for s in starts
        ]
        self.offsets = np.cumsum([0] + [f.size for f in framed[:-1]])
        self.flat = np.concatenate([f.ravel() for f in framed]).view(bool)
        self.groups = [
            (g, stacked([feats[i] for i in g], size))
            for g, size in grouped([f.shape[1] for f in feats])
        ]
        self.phi = np.empty((self.n, 6, KEEP_POINTS))  # the kept points (:meth:`kept`)

    def t2(self, params, valid=None) -> NDArray[np.float64]:
        """t² of candidates ``params`` (n × C × 4, all regions) over each region's
        window points, 0 where not admissible (:meth:`admissible`)."""
        out = np.zeros(params.shape[:2])
        for members, phi in self.groups:
            rows = weight_rows(params[members], self.x0[members, None], self.y0[members, None])
            out[members] = least_forms(rows, phi)
        return self.admissible(params, out, valid)

    def admissible(self, params, t2, valid=None, idx=None) -> NDArray[np.float64]:
        """``t2`` with 0 for each candidate whose centre is off its region's pixels
        (the ellipse would sit in a hole) or off the array, whose aspect is past
        ASPECT_MAX, whose semi-minor axis would be under ``min_axis``, or not
        ``valid``; ``idx`` the regions of the rows (default all)."""
        if idx is None:
            idx = np.arange(self.n)
        np.maximum(t2, 0.0, out=t2)
        W, H = self.widths[idx, None], self.heights[idx, None]
        ci = np.clip(np.rint(params[..., 0]), -1, W).astype(np.intp)
        cj = np.clip(np.rint(params[..., 1]), -1, H).astype(np.intp)
        ok = self.flat[self.offsets[idx, None] + (cj + 1) * (W + 2) + (ci + 1)]
        rho = np.abs(params[..., 2])
        ok &= rho <= _RHO_MAX
        ok &= t2 * np.exp(-2.0 * rho) >= self.min_axis**2
        if valid is not None:
            ok &= valid
        t2[~ok] = 0.0
        return t2

    def kept(self, best, best_t2, which) -> None:
        """For the regions ``which``: the points within twice the scale of
        ``best`` (the pattern search's moves are a fraction of its size: the points
        farther out cannot bound them before nearer ones do), at most
        :data:`KEEP_POINTS` of them, the least form first, into :attr:`phi`
        (n × 6 × KEEP_POINTS, padded)."""
        rows = weight_rows(best[:, None, :], self.x0[:, None], self.y0[:, None])[:, 0, :]
        bound = 4.0 * np.maximum(best_t2, self.r0 * self.r0)
        for i in np.flatnonzero(which):
            f = self.feats[i]
            level = rows[i] @ f
            near = np.flatnonzero(level <= bound[i])
            if near.size > KEEP_POINTS:
                near = np.sort(near[np.argpartition(level[near], KEEP_POINTS - 1)[:KEEP_POINTS]])
            self.phi[i] = _FAR[:, None]
            self.phi[i, :, : near.size] = f[:, near]


def _grid(batch: _Batch):
    """The best grid candidate of each region (the first of the best) and its t²."""
    grids = [s.grid() for s in batch.starts]
    C = GRID_SIZE  # one size whatever the regions, so that each region's products are its own
    params = np.empty((batch.n, C, 4))
    valid = np.zeros((batch.n, C), bool)
    for i, g in enumerate(grids):
        params[i, : len(g)] = g
        params[i, len(g) :] = g[0]
        valid[i, : len(g)] = True
    t2 = batch.t2(params, valid=valid)
    k = np.argmax(t2, axis=1)
    rows = np.arange(batch.n)
    return params[rows, k], t2[rows, k]


def _rounds(batch: _Batch, best, best_t2, active) -> None:
    """The pattern search of every region at once, in place on ``best`` and
    ``best_t2``: each round the 8 moves of each region still searching (centre,
    ρ, θ by ± its steps) on its kept points; a better move is taken (the first of
    the best), else the region's steps are halved, until its centre step falls
    under STEP_TOLERANCE or MAX_ITERATIONS rounds have run; ``active`` (in place)
    marks the starts that search.

    Every :data:`VERIFY_ROUNDS` rounds and at the end each region's best is
    checked over all its window's points: a region whose kept points let it move
    where a point left out binds goes back to its last checked best, with its
    steps halved and its kept points chosen afresh there."""
    steps = np.column_stack(
        [0.5 * batch.r0, 0.5 * batch.r0, np.full(batch.n, 0.25), np.full(batch.n, 0.2)]
    )
    moves = np.zeros((8, 4))
    for k, (sign, axis) in enumerate((sg, ax) for sg in (1.0, -1.0) for ax in range(4)):
        moves[k, axis] = sign
    checked, checked_t2 = best.copy(), best_t2.copy()
    batch.kept(best, best_t2, active)
    for round_ in range(1, MAX_ITERATIONS + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        phi = batch.phi if idx.size == batch.n else batch.phi[idx]  # (a copy of the few)
        _round(batch, idx, phi, moves, best, best_t2, steps, active)
        if round_ % VERIFY_ROUNDS == 0 or not active.any() or round_ == MAX_ITERATIONS:
            true = batch.t2(best[:, None, :])[:, 0]
            off = true < best_t2 * (1.0 - 1e-9)
            good = ~off
            checked[good], checked_t2[good] = best[good], true[good]
            best_t2[good] = true[good]
            if off.any():
                best[off], best_t2[off] = checked[off], checked_t2[off]
                steps[off] *= 0.5
                active[off] = steps[off, 0] >= STEP_TOLERANCE
                batch.kept(best, best_t2, off)
    best[:], best_t2[:] = checked, checked_t2


def _round(batch, idx, phi, moves, best, best_t2, steps, active) -> None:
    """One round of :func:`_rounds` for the regions ``idx`` on their points ``phi``."""
    trial = best[idx, None, :] + moves[None, :, :] * steps[idx, None, :]
    rows = weight_rows(trial, batch.x0[idx, None], batch.y0[idx, None])
    t2 = batch.admissible(trial, least_forms(rows, phi), idx=idx)
    k = np.argmax(t2, axis=1)
    top = t2[np.arange(idx.size), k]
    better = top > best_t2[idx] * (1.0 + 1e-9)
    up = idx[better]
    best[up] = trial[better, k[better]]
    best_t2[up] = top[better]
    down = idx[~better]
    steps[down] *= 0.5
    active[down[steps[down, 0] < STEP_TOLERANCE]] = False


def _search(starts: list[Start], reaches: list[float], min_axis: float, init=None, rivals=None):
    """Grid (or ``init``, each region's start), pattern search and the t² over
    every window point: ``(best, t²)``. ``rivals[k]`` is the index of the start
    that start k has to beat (its region's own), or −1: a start whose grid best is
    under :data:`RIVAL_GRID_SHARE` of its rival's keeps that best, unsearched."""
    batch = _Batch(starts, [s.window(r) for s, r in zip(starts, reaches, strict=True)], min_axis)
    if init is None:
        best, best_t2 = _grid(batch)
    else:
        best = np.array(init, dtype=float)
        best_t2 = batch.t2(best[:, None, :])[:, 0]
    searching = np.ones(batch.n, bool)
    if rivals is not None:
        rivals = np.asarray(rivals)
        other = rivals >= 0
        searching[other] = best_t2[other] >= RIVAL_GRID_SHARE * best_t2[rivals[other]]
    _rounds(batch, best, best_t2, searching)
    return best, best_t2


def inscribed_ellipses(
    regions: list[NDArray[np.bool_]],
    fraction: float,
    min_axis: float,
    dists: list[NDArray[np.float32]] | None = None,
    moments: list[dict | None] | None = None,
) -> list[tuple[Ellipse, float] | None]:
    """The largest inscribed ellipse of each region (each in its own array
    coordinates) and the share of its pixel centres in the region; None for a
    region that cannot hold an ellipse of semi-minor axis ≥ ``min_axis`` pixels.

    ``dists`` are the regions' distance transforms (e.g. the frame's cut to each
    region's array: a pixel's nearest pixel centre outside its region is one that
    does not pass) and ``moments`` their ``cv2.moments``; computed here when None.

    A region whose largest inscribed disc has radius r0 > ``min_axis`` (the pixel
    centres within r0 of its centre are all the region's) always gets an ellipse
    with b ≥ ``min_axis``: the search admits only such candidates, and the disc is
    the fallback. At least ``fraction`` of the pixel centres inside each result are
    in its region whenever a shrink of under half its semi-minor axis achieves it.
    """
    n = len(regions)
    dists = dists if dists is not None else [distance_to_outside(r) for r in regions]
    moments = moments if moments is not None else [None] * n
    starts = [
        Start(r, d, m) if r.any() else None for r, d, m in zip(regions, dists, moments, strict=True)
    ]
    live = [i for i, s in enumerate(starts) if s is not None and s.r0 > min_axis]
    out: list[tuple[Ellipse, float] | None] = [None] * n
    if not live:
        return out
    # Each live region's own start (at own_at), then the starts on its other parts;
    # rivals[k] is the index of start k's own start, −1 for an own start.
    first: list[Start] = []
    rivals: list[int] = []
    own_at: list[int] = []
    for i in live:
        others = other_starts(starts[i], dists[i], min_axis)
        own_at.append(len(first))
        first += [starts[i], *others]
        rivals += [-1] + [own_at[-1]] * len(others)
    reaches = [_reach(s.r0) if r < 0 else _wide(s.r0) for s, r in zip(first, rivals, strict=True)]
    best, t2 = _search(first, reaches, min_axis, rivals=rivals)
    # The window counts as region edge: a result that comes near it is searched
    # on, from where it is, in the full window (no admissible ellipse reaches
    # beyond it; the window's own edge moves out, so the result stays admissible).
    again = [k for k, s in enumerate(first) if t2[k] > 0.0 and s.near_edge(best[k], t2[k])]
    if again:
        wide = [first[k] for k in again]
        best[again], t2[again] = _search(wide, [_wide(s.r0) for s in wide], min_axis, best[again])
    # Each region's own start's ellipse, or another's OTHER_GAIN times larger.
    chosen = []
    for own, end in zip(own_at, [*own_at[1:], len(first)], strict=True):
        pick = own
        for k in range(own + 1, end):
            if t2[k] > max(t2[pick], _bar(t2[own])):
                pick = k
        chosen.append(pick)
    best, t2 = best[chosen], t2[chosen]
    finished = _finish([starts[i] for i in live], best, t2, fraction, min_axis)
    for i, got in zip(live, finished, strict=True):
        out[i] = got
    return out


def inscribed_ellipse(
    region: NDArray[np.bool_], fraction: float, min_axis: float
) -> tuple[Ellipse, float] | None:
    """:func:`inscribed_ellipses` of one region."""
    return inscribed_ellipses([region], fraction, min_axis)[0]


def _finish(starts: list[Start], best, t2, fraction: float, min_axis: float):
    """Each region's best ellipse, shrunk until ``fraction`` of its pixel centres
    pass (all the regions together, :func:`~conic_planner.detection.pixels.shrink_all`);
    the region's largest disc where no admissible candidate is left or the shrunk
    ellipse fails."""
    stack = RoiStack([s.region for s in starts])
    found = [k for k in range(len(starts)) if t2[k] > 0.0]
    # Edge points bound the ellipse to within a pixel's leak; make sure.
    shrunk = shrink_all(stack, [_ellipse(best[k], float(t2[k])) for k in found], found, fraction)
    out: list[tuple[Ellipse, float] | None] = [None] * len(starts)
    for k, (e, passed) in zip(found, shrunk, strict=True):
        if e.b >= min_axis and passed >= min(fraction, MIN_PASS_FRACTION):
            out[k] = (e, passed)
    # Every pixel centre within r0 of the disc's centre is the region's; the disc
    # keeps half a pixel inside, but not below min_axis (r0 > min_axis).
    rest = [k for k, got in enumerate(out) if got is None]
    if not rest:
        return out
    discs = []
    for k in rest:
        s = starts[k]
        r = max(s.r0 - 0.5, min(min_axis, s.r0 * (1.0 - 1e-9)))
        discs.append(Ellipse(s.disc[0], s.disc[1], r, r, 0.0, 0.0))
    for k, e, passed in zip(rest, discs, stack.cover(discs, rest).shares().tolist(), strict=True):
        out[k] = (e, passed)
    return out


def _ellipse(best, t2: float) -> Ellipse:
    """The ellipse ``(cx, cy, ρ, θ)`` of scale² ``t2`` (just inside it)."""
    t = math.sqrt(t2) * (1.0 - 1e-9)
    cx, cy, rho, theta = best.tolist()
    a, b = t * math.exp(rho), t * math.exp(-rho)
    if a < b:
        a, b, theta = b, a, theta + math.pi / 2
    gamma = (math.degrees(theta) + 90.0) % 180.0 - 90.0
    return Ellipse(cx, cy, a, b, gamma if gamma != -90.0 else 90.0, 0.0)
