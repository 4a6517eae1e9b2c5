"""Inscribed ellipses of non-elliptic regions: every one inside its region, the
search against an exhaustive one, the distance transform exact and the same on
every call."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from inputs import (
    blob_with_hole,
    gradient,
    match,
    pixel_pass_fraction,
    random_ellipses,
    rectangle,
    skyline,
    to_uint8,
)
from reference import edge_midpoints

from conic_planner import (
    detect_ellipses,
)
from conic_planner.fixtures.synthetic import render_ellipses


@pytest.mark.parametrize("make", [skyline, gradient, blob_with_hole, rectangle])
def test_non_elliptic_regions_get_an_inscribed_ellipse(make):
    img = make()
    mask = img >= 128
    (e,) = detect_ellipses(img)
    assert pixel_pass_fraction(e, mask) >= 0.99
    # Within the image: the region's edge is sampled every half pixel, so the
    # ellipse may bulge past it between samples by far less than 0.1 px.
    ex, ey = np.sqrt(np.diag(e.shape_matrix))
    assert e.xc - ex >= -0.6 and e.xc + ex <= 255.6
    assert e.yc - ey >= -0.6 and e.yc + ey <= 255.6
    # It is not a token ellipse: at least the largest inscribed disc's area.
    dist = cv2.distanceTransform(np.pad(mask.astype(np.uint8), 1), cv2.DIST_L2, 5)
    r = float(dist.max()) - 0.5
    assert np.pi * e.a * e.b >= 0.95 * np.pi * r * r
    assert e.intensity >= 128


def test_strict_inscribed_holds_for_elliptic_regions_too():
    rng = np.random.default_rng(21)
    shrunk_by = []
    for _ in range(10):
        truth = random_ellipses(rng, (256, 256), 3)
        img = to_uint8(render_ellipses((256, 256), truth, background=0.0))
        mask = img >= 128
        for d, t in match(detect_ellipses(img, strict_inscribed=True), truth):
            assert pixel_pass_fraction(d, mask) >= 0.99
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.1  # shrunk about its centre
            shrunk_by += [t.a - d.a, t.b - d.b]
    # The price: under a pixel on each semi-axis (the fit itself is within 0.15 px).
    assert min(shrunk_by) >= -0.15 and max(shrunk_by) <= 1.0


def test_rectangle_gets_its_inscribed_ellipse():
    (e,) = detect_ellipses(rectangle())
    # Rows 60–179 and columns 50–209: the inscribed ellipse is 80 × 60 about (129.5, 119.5).
    assert (e.xc, e.yc) == pytest.approx((129.5, 119.5), abs=0.3)
    assert sorted([e.a, e.b]) == pytest.approx([60.0, 80.0], abs=0.5)


def test_inscribed_search_against_an_exhaustive_one():
    # The inscribed search (distance transform, 50 candidates, pattern search) on
    # random convex and notched polygons, against an exhaustive search of the same
    # criterion (the largest ellipse whose interior holds no edge midpoint, centred
    # on a region pixel) over a coarse grid: ~400 centres × 12 orientations × 6
    # aspects. Its edge points are the independent loops' set, each point once.
    from conic_planner.detection.inscribed import edge_points
    from conic_planner.detection.search import inscribed_ellipse

    rng = np.random.default_rng(3)
    ratios = []
    for k in range(8):
        img = np.zeros((64, 64), np.uint8)
        c = rng.integers(20, 44, 2)
        n = int(rng.integers(3, 8))
        angle, radius = rng.uniform(0, 2 * np.pi, n), rng.uniform(10, 30, n)
        pts = c + np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
        cv2.fillPoly(img, [cv2.convexHull(np.clip(np.rint(pts), 0, 63).astype(np.int32))], 1)
        if k % 3 == 0:
            img[c[1] - 2 : c[1] + 2, : c[0]] = 0  # a notch to the centre: not convex
        _, labels, stats, _ = cv2.connectedComponentsWithStats(img, connectivity=8)
        region = labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        edge = edge_midpoints(region)
        got = edge_points(region)
        assert len(got) == len(edge)  # each midpoint once
        np.testing.assert_array_equal(got[np.lexsort((got[:, 1], got[:, 0]))], edge)
        js, is_ = np.nonzero(region)
        sel = np.arange(len(js))[:: max(1, len(js) // 400)]
        dx, dy = edge[None, :, 0] - is_[sel, None], edge[None, :, 1] - js[sel, None]
        best = 0.0
        for th in np.linspace(0, np.pi, 12, endpoint=False):
            u, v = np.cos(th) * dx - np.sin(th) * dy, np.sin(th) * dx + np.cos(th) * dy
            for rho in np.linspace(0, 0.5 * np.log(16), 6):
                t2 = (u * u * np.exp(-2 * rho) + v * v * np.exp(2 * rho)).min(axis=1)
                best = max(best, float(t2.max()))  # a·b = t² at the best centre
        e, passed = inscribed_ellipse(region, 0.99, 1.0)
        assert passed >= 0.99
        ratios.append(e.area / (np.pi * best))
    # A local search: as good as the grid or better on most shapes (it is not
    # confined to the grid), and never far below it on any (0.87 the worst seen).
    assert np.median(ratios) >= 0.98
    assert min(ratios) >= 0.8


def _ellipse_masks(seed: int, count: int):
    """Seeded solid ellipses (bool masks of 20–80 pixels a side)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        H, W = (int(v) for v in rng.integers(20, 80, 2))
        m = np.zeros((H, W), np.uint8)
        axes = (int(W / 2.5), int(H / 3))
        cv2.ellipse(m, (W // 2, H // 2), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        yield m.astype(bool)


def test_the_distance_transform_is_exact_and_the_same_on_every_call():
    # The inscribed search starts from the largest value of this transform. Against
    # a brute-force one (the nearest pixel centre outside, the array's frame
    # included); ≤ 1 ulp of float32, since OpenCV takes the square root in single
    # precision of what the reference rounds from double. And the same bits on
    # every call with the heap in another state: OpenCV's IPP path, which this
    # function avoids, differs between such calls on 18 of these 20 masks
    # (opencv/opencv#24082).
    from conic_planner.detection.inscribed import distance_to_outside

    churn = np.random.default_rng(0)
    for m in _ellipse_masks(3, 20):
        framed = np.pad(m, 1)
        oj, oi = np.nonzero(~framed)
        jj, ii = np.nonzero(m)
        d2 = ((jj[:, None] + 1 - oj) ** 2 + (ii[:, None] + 1 - oi) ** 2).min(axis=1)
        exact = np.zeros(m.shape, np.float32)
        exact[jj, ii] = np.sqrt(d2)
        got = distance_to_outside(m)
        assert got.dtype == np.float32 and got.shape == m.shape
        assert np.all(np.abs(got - exact) <= np.spacing(exact))
        for _ in range(20):
            _ = [np.empty(int(n)) for n in churn.integers(100, 20000, 5)]
            np.testing.assert_array_equal(distance_to_outside(m), got)


@pytest.mark.parametrize("per_roi", [True, False])
def test_region_distances_are_the_frames_whichever_way_they_are_taken(per_roi, monkeypatch):
    # Each region's distances from the frame's transform or from its ROI's alone
    # (forced here through CALL_PIXELS) are the same bits on the region's pixels,
    # and within 1 ulp of float32 of SciPy's exact Euclidean transform of the
    # passing pixels (the frame's edge counting as outside), on random frames of
    # drawn blobs and rings, touching each other's boxes and the border.
    from scipy import ndimage

    import conic_planner.detection.inscribed as inscribed
    from conic_planner.detection.regions import label_regions

    monkeypatch.setattr(inscribed, "CALL_PIXELS", -(10**9) if per_roi else 10**9)
    rng = np.random.default_rng(21)
    checked = 0
    for _ in range(12):
        img = np.zeros((120, 160), np.uint8)
        for _ in range(int(rng.integers(3, 12))):
            c = (int(rng.integers(-5, 165)), int(rng.integers(-5, 125)))
            axes = (int(rng.integers(3, 30)), int(rng.integers(3, 30)))
            thick = -1 if rng.random() < 0.6 else int(rng.integers(2, 6))
            cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, 255, thick)
        regions = label_regions(img, 128.0, 4.0, None)
        passing = np.pad(img >= 128, 1)
        exact = ndimage.distance_transform_edt(passing)[1:-1, 1:-1].astype(np.float32)
        whole = inscribed.distance_to_outside(regions[0].frame_mask)
        for reg, got in zip(regions, inscribed.region_distances(regions), strict=True):
            want = reg.cut(exact)[reg.region]
            np.testing.assert_array_equal(got[reg.region], reg.cut(whole)[reg.region])
            assert np.all(np.abs(got[reg.region] - want) <= np.spacing(want))
            checked += 1
    assert checked >= 40
