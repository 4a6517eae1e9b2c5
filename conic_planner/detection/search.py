"""The inscribed search (:mod:`conic_planner.detection.inscribed`) of every region
of a frame at once.

Per region it takes what a few calls of OpenCV give: the largest value of the
distance transform and where it is, the moments, the edge midpoints of the
window (a :class:`Start`, and the starts on the region's other parts,
:func:`other_starts`). The candidates of all starts are then scored together
(:class:`~conic_planner.detection.scoring.Batch`): the grid in one stacked product
per group of starts with a similar number of edge points, and each round of the
pattern search (:mod:`conic_planner.detection.rounds`) in one stacked product for
every start still searching. The Python work grows with the passes, not with
regions × candidates × rounds.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from conic_planner.detection.inscribed import (
    ASPECT_MAX,
    RHO_MAX,
    distance_to_outside,
    edge_points,
    features,
)
from conic_planner.detection.pixels import RoiStack, shrink_all
from conic_planner.detection.regions import MIN_PASS_FRACTION
from conic_planner.detection.rounds import grid_best, pattern_search
from conic_planner.detection.scoring import Batch
from conic_planner.exceptions import EllipseError
from conic_planner.geometry.ellipse import Ellipse, ellipse_from_shape_values

__all__ = [
    "LOBE_DEPTH",
    "LOBE_STARTS",
    "OTHER_GAIN",
    "RIVAL_GRID_SHARE",
    "Start",
    "inscribed_ellipse",
    "inscribed_ellipses",
    "lobe_starts",
    "other_starts",
    "ridge_start",
]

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
    centres, and the orientation ``theta_m`` and aspect ``rho_m`` of the moments,
    from which :func:`~conic_planner.detection.rounds.grid` makes its grid.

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
            self.rho_m = min(0.5 * math.log(shape.a / shape.b), RHO_MAX)
        H, W = self.region.shape
        jf, i_f = round(fy), round(fx)
        if 0 <= jf < H and 0 <= i_f < W and self.region[jf, i_f] and dist[jf, i_f] >= 0.5 * self.r0:
            self.centres.append((fx, fy))
        else:
            self.centroid = (fx, fy)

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


def _search(starts: list[Start], reaches: list[float], min_axis: float, init=None, rivals=None):
    """Grid (or ``init``, each region's start), pattern search and the t² over
    every window point: ``(best, t²)``. ``rivals[k]`` is the index of the start
    that start k has to beat (its region's own), or −1: a start whose grid best is
    under :data:`RIVAL_GRID_SHARE` of its rival's keeps that best, unsearched."""
    batch = Batch(starts, [s.window(r) for s, r in zip(starts, reaches, strict=True)], min_axis)
    if init is None:
        best, best_t2 = grid_best(batch)
    else:
        best = np.array(init, dtype=float)
        best_t2 = batch.t2(best[:, None, :])[:, 0]
    searching = np.ones(batch.n, bool)
    if rivals is not None:
        rivals = np.asarray(rivals)
        other = rivals >= 0
        searching[other] = best_t2[other] >= RIVAL_GRID_SHARE * best_t2[rivals[other]]
    pattern_search(batch, best, best_t2, searching)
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
