"""Image → ellipses: sub-pixel accuracy on exact-coverage images, inscribed
ellipses for non-elliptical regions, the Canny route, and bad input.

Ground truth comes from conic_planner.fixtures.synthetic, whose exact area coverage is
itself checked here against the closed-form area π a b and a brute-force
sub-sampling of pixels.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conic_planner import (
    Ellipse,
    ImageError,
    InputError,
    clutter_penalized_intensity,
    detect_ellipses,
    paper,
    score_map,
)
from conic_planner.fixtures.synthetic import render_ellipses

ellipse_from_shape = Ellipse.from_shape


def angle_error(g1: float, g2: float) -> float:
    """|γ1 − γ2| modulo 180° [degrees]."""
    return abs((g1 - g2 + 90.0) % 180.0 - 90.0)


def random_ellipses(rng, shape, n, intensity=(160, 255), a_range=(8, 50)):
    """n non-overlapping ellipses well inside an image of ``shape``."""
    H, W = shape
    out = []
    while len(out) < n:
        a = rng.uniform(*a_range)
        b = rng.uniform(5.0, a)
        e = Ellipse(
            rng.uniform(a + 4, W - a - 4),
            rng.uniform(a + 4, H - a - 4),
            a,
            b,
            rng.uniform(-90, 90),
            rng.uniform(*intensity),
        )
        if all(np.hypot(e.xc - o.xc, e.yc - o.yc) > e.a + o.a + 8 for o in out):
            out.append(e)
    return out


def to_uint8(image):
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def match(found, truth):
    """Pair each true ellipse with the detected one nearest to it."""
    assert len(found) == len(truth), f"found {len(found)} regions, drew {len(truth)}"
    pairs = []
    for t in truth:
        d = min(found, key=lambda e: np.hypot(e.xc - t.xc, e.yc - t.yc))
        pairs.append((d, t))
    assert len({id(d) for d, _ in pairs}) == len(truth), "two truths matched one detection"
    return pairs


def pixel_pass_fraction(e: Ellipse, mask: np.ndarray) -> float:
    """Independent count: pixels whose centres satisfy eq. (4) and pass."""
    jj, ii = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    inside = e.level(np.column_stack([ii.ravel(), jj.ravel()])).reshape(mask.shape) <= 1.0
    return float(mask[inside].mean())


# -- accuracy ----------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(256, 256), (480, 640), (1080, 1920)])
def test_noise_free_accuracy(shape):
    rng = np.random.default_rng(shape[0])
    n_images = 12 if shape[0] == 256 else 3
    for _ in range(n_images):
        truth = random_ellipses(rng, shape, 3 if shape[0] == 256 else 4)
        img = to_uint8(render_ellipses(shape, truth, background=0.0))
        for d, t in match(detect_ellipses(img), truth):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.1
            assert abs(d.a - t.a) <= 0.15 and abs(d.b - t.b) <= 0.15
            if t.a / t.b >= 1.3:
                assert angle_error(d.gamma_deg, t.gamma_deg) <= 1.0
            assert abs(d.intensity - t.intensity) <= 2.0


@pytest.mark.parametrize("shape", [(256, 256), (720, 1280)])
def test_accuracy_with_noise_on_a_gradient(shape):
    rng = np.random.default_rng(7 + shape[0])
    H, W = shape
    jj, ii = np.mgrid[0:H, 0:W]
    background = 20.0 + 70.0 * ii / W + 20.0 * jj / H  # 20 … 110 gray levels
    for _ in range(10 if H == 256 else 3):
        truth = random_ellipses(rng, shape, 3, intensity=(190, 250))
        img = render_ellipses(shape, truth, background)
        img = to_uint8(img + rng.normal(0.0, 6.0, img.shape))
        for d, t in match(detect_ellipses(img), truth):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.5
            assert abs(d.a - t.a) <= 1.0 + 0.01 * t.a
            assert abs(d.b - t.b) <= 1.0 + 0.01 * t.b
            if t.a / t.b >= 1.3:
                assert angle_error(d.gamma_deg, t.gamma_deg) <= 2.0
            assert abs(d.intensity - t.intensity) <= 6.0


def test_paper_scenes_give_table_3_back():
    for name, table in paper.SCENES.items():
        found = detect_ellipses(paper.scene_image(name))
        for d, t in match(found, table):
            assert np.hypot(d.xc - t.xc, d.yc - t.yc) <= 0.1
            assert abs(d.a - t.a) <= 0.15 and abs(d.b - t.b) <= 0.15
            assert abs(d.intensity - t.intensity) <= 2.0


def test_from_images_reproduces_table_4():
    from conic_planner.fixtures.reproduce import detected_scene_ellipses, reproduce_table4

    detected = {s: detected_scene_ellipses(s) for s in paper.SCENES}
    for row in reproduce_table4(lambda ex: detected[ex.scene]):
        assert row.selection_matches, row.example.name
        assert max(row.cost_errors) <= 0.015
        assert max(row.position_errors) <= 3.0


# -- input forms and metrics ---------------------------------------------------------


def test_float_colour_and_bgr_inputs_agree_with_uint8():
    img = paper.scene_image("C")
    ref = detect_ellipses(img)
    as_float = detect_ellipses(img.astype(np.float64) / 255.0)
    rgb = np.repeat(img[:, :, None], 3, axis=2)
    rgba = np.dstack([rgb, np.full(img.shape, 255, np.uint8)])
    for other in (as_float, detect_ellipses(rgb), detect_ellipses(rgba)):
        for d, t in zip(other, ref, strict=True):
            assert (d.xc, d.yc, d.a, d.b) == pytest.approx((t.xc, t.yc, t.a, t.b), abs=1e-4)
            assert d.intensity == pytest.approx(t.intensity, abs=1e-3)
    # Colour conversion: BT.601 luma, in the channel order given.
    colour = np.zeros((8, 8, 3), np.uint8)
    colour[..., 0], colour[..., 1], colour[..., 2] = 200, 100, 50  # R, G, B
    luma = 0.299 * 200 + 0.587 * 100 + 0.114 * 50
    assert score_map(colour)[0, 0] == pytest.approx(luma, abs=1e-3)
    assert score_map(colour[..., ::-1], color_order="bgr")[0, 0] == pytest.approx(luma, abs=1e-3)
    expected = cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)[0, 0]
    assert abs(score_map(colour)[0, 0] - expected) <= 0.5


def test_custom_metric_is_used():
    # Inverting the image makes the dark background the "good" region.
    img = np.full((64, 64), 220, np.uint8)
    img = to_uint8(render_ellipses((64, 64), [Ellipse(32, 32, 12, 8, 20, 30)], 220.0))
    found = detect_ellipses(img, 128, metric=lambda im: 255.0 - im)
    assert len(found) == 1
    assert found[0].a == pytest.approx(12, abs=0.15) and found[0].intensity > 220
    with pytest.raises(ImageError, match=r"score map of shape \(64, 64\), got \(3,\)"):
        detect_ellipses(img, metric=lambda im: np.zeros(3))
    with pytest.raises(ImageError, match="NaN or infinite scores"):
        detect_ellipses(img, metric=lambda im: np.full(im.shape[:2], np.nan))
    with pytest.raises(InputError, match="metric must be a callable"):
        detect_ellipses(img, metric="intensity")


def test_clutter_metric_prefers_plain_background():
    # Two bright regions of the same mean gray: one plain, one textured (a
    # checkerboard of 160/240). Raw intensity cannot tell them apart; the
    # clutter-penalised metric keeps the plain one and scores the busy one low.
    img = np.full((128, 256), 40.0)
    img[32:96, 16:112] = 200.0
    jj, ii = np.mgrid[32:96, 144:240]
    img[32:96, 144:240] = np.where((ii // 2 + jj // 2) % 2 == 0, 160.0, 240.0)
    img = img.astype(np.uint8)
    plain_mean = score_map(img)[40:88, 24:104].mean()
    busy_mean = score_map(img)[40:88, 152:232].mean()
    assert abs(plain_mean - busy_mean) < 1.0
    score = score_map(img, clutter_penalized_intensity)
    assert score[40:88, 24:104].mean() == pytest.approx(200.0, abs=0.5)
    assert score[40:88, 152:232].mean() < 170.0
    found = detect_ellipses(img, 180, clutter_penalized_intensity)
    assert len(found) == 1 and found[0].xc < 128  # only the plain region is good background


# -- regions that are not ellipses ---------------------------------------------------


def skyline():
    H = W = 256
    jj, ii = np.mgrid[0:H, 0:W]
    horizon = 100 + 20 * np.sin(ii[0] / 15.0) + 10 * np.sign(np.sin(ii[0] / 7.0))
    return np.where(jj < horizon[None, :], 230, 40).astype(np.uint8)


def gradient():
    # Fig. 1: a vertical gradient, bright at the top.
    return np.tile(np.linspace(255, 0, 256)[:, None], (1, 256)).astype(np.uint8)


def blob_with_hole():
    ring = [Ellipse(128, 128, 80, 60, 20, 240), Ellipse(128, 128, 30, 25, 20, 30)]
    return to_uint8(render_ellipses((256, 256), ring, 20.0))


def rectangle():
    img = np.full((256, 256), 30, np.uint8)
    img[60:180, 50:210] = 220
    return img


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


def test_canny_route_is_less_accurate_and_not_inscribed():
    rng = np.random.default_rng(11)
    err = {"moments": [], "canny": []}
    for _ in range(8):
        truth = random_ellipses(rng, (256, 256), 2, a_range=(12, 45))
        img = to_uint8(render_ellipses((256, 256), truth, background=20.0))
        for method in err:
            for d, t in match(detect_ellipses(img, method=method), truth):
                err[method].append([np.hypot(d.xc - t.xc, d.yc - t.yc), abs(d.a - t.a)])
    moments, canny = np.array(err["moments"]), np.array(err["canny"])
    # The paper's route works, to about a pixel ...
    assert canny.max(axis=0)[0] <= 1.0 and canny.max(axis=0)[1] <= 1.5
    # ... and the coverage-weighted moments are several times more accurate.
    assert moments.mean(axis=0)[0] * 5 < canny.mean(axis=0)[0]
    assert moments.mean(axis=0)[1] * 2 < canny.mean(axis=0)[1]
    # On a skyline, the edge fit spills over the good region; ours does not.
    img = skyline()
    mask = img >= 128
    canny_fits = detect_ellipses(img, method="canny")
    assert canny_fits and min(pixel_pass_fraction(e, mask) for e in canny_fits) < 0.99
    assert pixel_pass_fraction(detect_ellipses(img)[0], mask) >= 0.99


# -- helpers, options, bad input ------------------------------------------------------


def test_ellipse_from_shape_round_trips():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = rng.uniform(2, 50)
        e = Ellipse(
            rng.uniform(0, 99), rng.uniform(0, 99), a, rng.uniform(1, a), rng.uniform(-89, 89), 1
        )
        back = ellipse_from_shape(e.center, e.shape_matrix, 1)
        assert (back.a, back.b) == pytest.approx((e.a, e.b), rel=1e-9)
        if e.a / e.b > 1.01:
            assert angle_error(back.gamma_deg, e.gamma_deg) < 1e-6


def test_no_spurious_regions_in_noise_and_small_specks_dropped():
    rng = np.random.default_rng(5)
    img = to_uint8(rng.normal(60.0, 6.0, (256, 256)))
    assert detect_ellipses(img) == []
    img[100:103, 100:103] = 255  # a 9-pixel speck is below min_area (25 px²)
    assert detect_ellipses(img) == []
    assert len(detect_ellipses(img, min_area=4)) == 1


@pytest.mark.parametrize(
    ("image", "match"),
    [
        (np.zeros((0, 5), np.uint8), r"the image is empty \(shape \(0, 5\)\)"),
        (np.zeros((8, 8), np.uint16), r"unsupported image dtype uint16: expected uint8"),
        (np.zeros((8, 8), bool), r"unsupported image dtype bool"),
        (np.zeros((8, 8), np.int64), r"unsupported image dtype int64"),
        (np.full((8, 8), 2.0), r"a float image must lie in \[0, 1\] .* \[2, 2\]"),
        (np.full((8, 8), np.nan), r"NaN or infinite"),
        (np.zeros((8, 8, 2), np.uint8), r"must have shape \(H, W\), \(H, W, 1\)"),
        (np.zeros(8, np.uint8), r"must have shape"),
        ("not an image", r"the image must be a NumPy array \(uint8 or float\), got 'not an image'"),
    ],
)
def test_bad_images(image, match):
    with pytest.raises(ImageError, match=match):
        detect_ellipses(image)


def test_bad_options():
    img = paper.scene_image("A")
    with pytest.raises(InputError, match=r"method must be one of \('moments', 'canny'\)"):
        detect_ellipses(img, method="hough")
    with pytest.raises(InputError, match="threshold must be finite"):
        detect_ellipses(img, threshold=np.nan)
    with pytest.raises(InputError, match="min_area must be ≥ 0"):
        detect_ellipses(img, min_area=-1)
    with pytest.raises(ImageError, match="color_order must be 'rgb' or 'bgr'"):
        detect_ellipses(img, color_order="hsv")
    with pytest.raises(InputError, match="window must be an odd whole number"):
        clutter_penalized_intensity(img.astype(np.float32), window=4)


def _edge_midpoints(region):
    """Independently, by loops: the midpoints between each pixel outside the region
    (or outside the array) and each of its 8 neighbours inside it."""
    H, W = region.shape
    pts = set()
    for j in range(-1, H + 1):
        for i in range(-1, W + 1):
            if 0 <= j < H and 0 <= i < W and region[j, i]:
                continue
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    jj, ii = j + dj, i + di
                    if (dj or di) and 0 <= jj < H and 0 <= ii < W and region[jj, ii]:
                        pts.add((i + 0.5 * di, j + 0.5 * dj))
    return np.array(sorted(pts))


def test_inscribed_search_against_an_exhaustive_one():
    # The inscribed search (distance transform, 50 candidates, pattern search) on
    # random convex and notched polygons, against an exhaustive search of the same
    # criterion (the largest ellipse whose interior holds no edge midpoint, centred
    # on a region pixel) over a coarse grid: ~400 centres × 12 orientations × 6
    # aspects. Its edge points are the independent loops' set, each point once.
    from conic_planner.detection.inscribed import _edge_points, inscribed_ellipse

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
        edge = _edge_midpoints(region)
        got = _edge_points(region)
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


def test_the_search_takes_large_products_in_blocks_with_the_same_values():
    # Products of many candidates and thousands of edge points are taken in blocks
    # (OpenBLAS would run one whole on threads that then spin for 0.1 s): against
    # the whole product in NumPy, to the round-off of a 6-term dot product (each
    # block is the same BLAS kernel on fewer rows and columns; 1e-12 relative to
    # the terms' size is far above a few ulps of them).
    from conic_planner.detection.inscribed import _BLOCK_COLUMNS, _BLOCK_ROWS, _forms, _scores

    rng = np.random.default_rng(8)
    for m, n in [(1, 5000), (50, 2880), (33, 1025), (8, 300), (_BLOCK_ROWS, _BLOCK_COLUMNS)]:
        rows = rng.normal(size=(m, 6))
        phi = rng.normal(size=(6, n)) * rng.uniform(1, 100, (6, 1))
        whole = rows @ phi
        scale = np.abs(rows) @ np.abs(phi)
        assert np.all(np.abs(_forms(rows, phi) - whole) <= 1e-12 * scale)
        least = _forms(rows, phi, least=True)
        assert least.shape == (m,)
        assert np.all(np.abs(least - whole.min(axis=1)) <= 1e-12 * scale.max(axis=1))
        ok = [bool(k % 3) for k in range(m)]
        got = _scores(rows.ravel().tolist(), phi, ok)
        want = [max(v, 0.0) if good else 0.0 for v, good in zip(whole.min(axis=1), ok, strict=True)]
        assert np.allclose(got, want, rtol=0, atol=1e-12 * float(scale.max()))
