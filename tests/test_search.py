"""The batched inscribed search: no region that can hold an ellipse of
``min_axis`` is dropped (thin crescents, L shapes, rings, blobs with spurs, and
every region of the shipped photographs), regions searched together get what each
gets alone, edge points by OpenCV are the loops' set, and results repeat bit for
bit."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from inputs import pixel_pass_fraction
from reference import edge_midpoints

from conic_planner import detect_ellipses
from conic_planner.detection.inscribed import edge_points
from conic_planner.detection.search import inscribed_ellipse, inscribed_ellipses

PHOTOS = Path(__file__).parent / "data" / "photos"


def _largest_disc(region: np.ndarray) -> float:
    """Independently of the package: the largest distance from a region pixel
    centre to the nearest pixel centre outside it (or outside the array), by
    brute force over the outside pixels."""
    framed = np.pad(region, 1)
    oj, oi = np.nonzero(~framed)
    jj, ii = np.nonzero(region)
    d2 = ((jj[:, None] + 1 - oj) ** 2 + (ii[:, None] + 1 - oi) ** 2).min(axis=1)
    return float(np.sqrt(d2.max()))


def crescent(rng) -> np.ndarray:
    m = np.zeros((80, 80), np.uint8)
    r = int(rng.integers(15, 30))
    cv2.circle(m, (40, 40), r, 1, -1)
    cv2.circle(m, (40 + int(rng.integers(r // 2, r - 2)), 40), r, 0, -1)
    return m.astype(bool)


def l_shape(rng) -> np.ndarray:
    m = np.zeros((80, 80), bool)
    w = int(rng.integers(3, 9))
    m[10:70, 10 : 10 + w] = True
    m[70 - w : 70, 10:70] = True
    return m


def ring(rng) -> np.ndarray:
    m = np.zeros((90, 90), np.uint8)
    r = int(rng.integers(20, 40))
    cv2.circle(m, (45, 45), r, 1, -1)
    cv2.circle(m, (45, 45), r - int(rng.integers(3, 8)), 0, -1)
    return m.astype(bool)


def spurred_blob(rng) -> np.ndarray:
    m = np.zeros((100, 100), np.uint8)
    cv2.circle(m, (50, 50), int(rng.integers(6, 20)), 1, -1)
    for _ in range(4):
        angle = rng.uniform(0, 2 * np.pi)
        end = (int(50 + 48 * np.cos(angle)), int(50 + 48 * np.sin(angle)))
        cv2.line(m, (50, 50), end, 1, int(rng.integers(1, 3)))
    return m.astype(bool)


@pytest.mark.parametrize("shape", [crescent, l_shape, ring, spurred_blob])
@pytest.mark.parametrize("seed", range(4))
def test_a_region_that_holds_a_disc_of_min_axis_gets_an_ellipse(shape, seed):
    # The region's largest disc (brute force) decides: radius > min_axis, then an
    # ellipse with b ≥ min_axis whose pixel centres pass (≥ 0.95 counted
    # independently); otherwise none.
    region = shape(np.random.default_rng(seed))
    r0 = _largest_disc(region)
    for min_axis in (1.0, 2.0, 3.5):
        got = inscribed_ellipse(region, 0.99, min_axis)
        if r0 <= min_axis:
            assert got is None
            continue
        assert got is not None, (shape.__name__, seed, min_axis, r0)
        e, passed = got
        assert e.b >= min_axis
        assert pixel_pass_fraction(e, region) == pytest.approx(passed) and passed >= 0.95


@pytest.mark.parametrize("path", sorted(PHOTOS.glob("*.*g")), ids=lambda p: p.stem)
def test_no_region_of_a_photograph_is_dropped(path):
    # Every 8-connected region (OpenCV's labels, threshold 128) whose largest disc
    # exceeds min_axis = 1 gets an ellipse that lies over it, at 256² and at full size.
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    for frame in (cv2.resize(img, (256, 256), interpolation=cv2.INTER_AREA), img):
        mask = frame >= 128
        n, labels = cv2.connectedComponents(mask.view(np.uint8), connectivity=8)
        dist = cv2.distanceTransform(np.pad(mask.view(np.uint8), 1), cv2.DIST_L2, 5)[1:-1, 1:-1]
        found = detect_ellipses(frame, min_area=0.0)
        covered = {int(labels[round(e.yc), round(e.xc)]) for e in found}
        for k in range(1, n):
            if float(dist[labels == k].max()) > 1.0 + 1e-3:  # mask 5: within 1e-3 px
                assert k in covered, (path.stem, frame.shape, k)
        for e in found:
            assert e.b >= 1.0 and pixel_pass_fraction(e, mask) >= 0.95


def test_regions_searched_together_get_what_each_gets_alone():
    # The batch shares its products between regions of different sizes; each
    # region's result is the same bits as its own search.
    rng = np.random.default_rng(4)
    regions = [f(rng) for f in (crescent, l_shape, ring, spurred_blob, crescent, ring)]
    together = inscribed_ellipses(regions, 0.99, 1.0)
    for region, got in zip(regions, together, strict=True):
        alone = inscribed_ellipse(region, 0.99, 1.0)
        assert got == alone


def test_edge_points_are_the_loops_midpoints_on_every_shape():
    # OpenCV's compares against the independent loops (tests/reference.py), each
    # point once; an empty region has none.
    rng = np.random.default_rng(5)
    for f in (crescent, l_shape, ring, spurred_blob):
        region = f(rng)
        got = edge_points(region)
        np.testing.assert_array_equal(
            got[np.lexsort((got[:, 1], got[:, 0]))], edge_midpoints(region)
        )
    assert edge_points(np.zeros((3, 3), bool)).shape == (0, 2)


def test_detection_repeats_bit_for_bit():
    img = cv2.imread(str(PHOTOS / "coins.png"), cv2.IMREAD_GRAYSCALE)
    first = detect_ellipses(img)
    for _ in range(3):
        assert detect_ellipses(img) == first


def rocket_on_pad(rng) -> np.ndarray:
    """A long bar (a rocket) standing on a wider disc (its lit pad) set off to one
    side: the region's deepest pixel is in the disc, its largest ellipse in the bar."""
    m = np.zeros((140, 140), np.uint8)
    w, length = float(rng.uniform(5, 8)), float(rng.uniform(55, 80))
    angle = float(rng.uniform(0, 180))
    d = np.array([np.cos(np.radians(angle)), np.sin(np.radians(angle))])
    top = np.array([70.0, 70.0]) - 0.5 * length * d
    foot = top + length * d
    box = cv2.boxPoints(((*(0.5 * (top + foot)),), (length, w), angle))
    cv2.fillPoly(m, [np.rint(box).astype(np.int32)], 1)
    side = np.array([-d[1], d[0]])
    pad = foot + 0.5 * w * side
    cv2.circle(m, tuple(int(v) for v in np.rint(pad)), int(rng.integers(5, 7)), 1, -1)
    return m.astype(bool)


def _exhaustive_t2(region: np.ndarray, orientations: int = 36, aspects: int = 12) -> float:
    """Independently of the package: the largest t² (= a·b) of an ellipse centred on
    a region pixel whose interior holds no edge midpoint (tests/reference.py), over
    every region pixel × ``orientations`` × ``aspects`` up to 16:1."""
    edge = edge_midpoints(region)
    js, is_ = np.nonzero(region)
    dx, dy = edge[None, :, 0] - is_[:, None], edge[None, :, 1] - js[:, None]
    best = 0.0
    for th in np.linspace(0, np.pi, orientations, endpoint=False):
        u, v = np.cos(th) * dx - np.sin(th) * dy, np.sin(th) * dx + np.cos(th) * dy
        for rho in np.linspace(0, 0.5 * np.log(16), aspects):
            t2 = (u * u * np.exp(-2 * rho) + v * v * np.exp(2 * rho)).min(axis=1)
            best = max(best, float(t2.max()))
    return best


@pytest.mark.parametrize("seed", range(8))
def test_a_region_of_two_parts_gets_the_larger_parts_ellipse(seed):
    # The search starts at the region's deepest pixel (the pad) and is local; the
    # other starts (the deepest pixel by the moments' centre, the parts the
    # windows leave out) find the bar: without them seeds 3 and 6 get the pad's
    # disc, half the bar's area. Against the exhaustive search of the same
    # criterion, with the bound of the polygons' test above (a local search,
    # never far below the exhaustive one: 0.87 the worst seen here).
    region = rocket_on_pad(np.random.default_rng(seed))
    e, passed = inscribed_ellipse(region, 0.99, 1.0)
    assert passed >= 0.99 and pixel_pass_fraction(e, region) == pytest.approx(passed)
    assert e.area >= 0.8 * np.pi * _exhaustive_t2(region)
    assert e.a / e.b > 4.0  # the bar's, not the pad's


def test_the_ridge_start_is_the_deepest_pixel_by_an_outlying_moment_centre():
    # Where the moments' centre is no start of the region's own (off the region or
    # shallow), the deepest pixel within r0 of it, by brute force over that box.
    from conic_planner.detection.inscribed import distance_to_outside
    from conic_planner.detection.search import LOBE_DEPTH, Start, ridge_start

    found = 0
    for seed in range(8):
        region = rocket_on_pad(np.random.default_rng(seed))
        dist = distance_to_outside(region)
        own = Start(region, dist, None)
        ridge = ridge_start(own, dist, 1.0)
        if own.centroid is None:
            assert ridge is None and len(own.centres) == 2
            continue
        (cx, cy), r = own.centroid, own.r0
        js, is_ = np.nonzero(region)
        near = (np.abs(is_ - cx) <= r + 1) & (np.abs(js - cy) <= r + 1)
        near &= (is_ >= np.floor(cx - r)) & (is_ <= np.ceil(cx + r))
        near &= (js >= np.floor(cy - r)) & (js <= np.ceil(cy + r))
        deepest = float(dist[js[near], is_[near]].max())
        if ridge is None:
            assert deepest * LOBE_DEPTH <= own.r0 or deepest <= 1.0 or deepest == own.r0
            continue
        found += 1
        i, j = (int(v) for v in ridge.disc)
        assert region[j, i] and ridge.r0 == pytest.approx(deepest)
        assert (ridge.theta_m, ridge.rho_m) == (own.theta_m, own.rho_m)
        assert ridge.centres == [ridge.disc]
    assert found >= 2  # seeds 3 and 6 at least


def test_starts_on_other_parts_lie_outside_the_windows_so_far():
    from conic_planner.detection.inscribed import distance_to_outside
    from conic_planner.detection.search import LOBE_DEPTH, LOBE_STARTS, Start, lobe_starts

    rng = np.random.default_rng(11)
    for f in (rocket_on_pad, l_shape, ring, spurred_blob, crescent):
        region = f(rng)
        dist = distance_to_outside(region)
        own = Start(region, dist, None)
        starts = lobe_starts(own, dist, 1.0)
        assert len(starts) <= LOBE_STARTS
        seen = [own]
        for s in starts:
            i, j = (int(v) for v in s.disc)
            assert region[j, i] and s.r0 == pytest.approx(float(dist[j, i]))
            assert s.r0 > 1.0 and s.r0 * LOBE_DEPTH > own.r0
            for prev in seen:
                i0, i1, j0, j1 = prev.window_box(min(4.0 * prev.r0 + 2.0, 16.0 * prev.r0 + 2.0))
                assert not (i0 <= i < i1 and j0 <= j < j1)
            seen.append(s)
    # A disc has no other part.
    disc = np.zeros((60, 60), np.uint8)
    cv2.circle(disc, (30, 30), 20, 1, -1)
    dist = distance_to_outside(disc.astype(bool))
    assert lobe_starts(Start(disc.astype(bool), dist, None), dist, 1.0) == []


@pytest.mark.parametrize("path", sorted(PHOTOS.glob("*.*g")), ids=lambda p: p.stem)
def test_the_other_parts_starts_only_add(path, monkeypatch):
    # A region takes another start's ellipse only where it is OTHER_GAIN times
    # its own start's: no region of a photograph gets a smaller ellipse than from
    # its own start alone, and with the gain out of reach the ellipses are those
    # of the own starts searched alone, bit for bit (the search of each start
    # does not depend on the others in its batch).
    import conic_planner.detection.search as search

    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    frame = cv2.resize(img, (256, 256), interpolation=cv2.INTER_AREA)
    labels = cv2.connectedComponents((frame >= 128).view(np.uint8), connectivity=8)[1]

    def areas():
        return {int(labels[round(e.yc), round(e.xc)]): e.area for e in detect_ellipses(frame)}

    both = areas()
    with monkeypatch.context() as m:
        m.setattr(search, "OTHER_GAIN", np.inf)  # searched, never taken
        never = detect_ellipses(frame)
    monkeypatch.setattr(search, "other_starts", lambda start, dist, min_axis: [])
    alone = areas()
    assert set(both) == set(alone)
    assert all(both[k] >= alone[k] for k in alone)
    # The other starts share the batch without touching the own start's bits.
    assert never == detect_ellipses(frame)
