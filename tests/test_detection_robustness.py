"""Detection on every frame a loop can meet: degenerate regions, noise, smooth
edges, real photographs. It never raises on a valid image, never lets a numpy
warning out (pytest turns RuntimeWarning into errors for the whole suite), and
every ellipse it returns lies inside its region's bright pixels.

The pass fraction is counted independently here: every pixel centre of the
image tested against eq. (4), not through the detector's own bounding boxes.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from conic_planner import Ellipse, clutter_penalized_intensity, detect_ellipses
from conic_planner.detection import MIN_PASS_FRACTION
from conic_planner.fixtures.synthetic import render_ellipses

PHOTOS = Path(__file__).parent / "data" / "photos"


def pass_fraction(e: Ellipse, mask: np.ndarray) -> float:
    jj, ii = np.mgrid[0 : mask.shape[0], 0 : mask.shape[1]]
    d = np.column_stack([ii.ravel() - e.xc, jj.ravel() - e.yc])
    g = np.deg2rad(e.gamma_deg)
    R = np.array([[np.cos(g), -np.sin(g)], [np.sin(g), np.cos(g)]])
    Sinv = R.T @ np.diag([1 / e.a**2, 1 / e.b**2]) @ R
    inside = (np.einsum("ni,ij,nj->n", d, Sinv, d) <= 1.0).reshape(mask.shape)
    return float(mask[inside].mean()) if inside.any() else 1.0


def assert_inside(ellipses, mask, min_axis=1.0):
    for e in ellipses:
        assert e.b >= min_axis
        assert pass_fraction(e, mask) >= MIN_PASS_FRACTION, e


def test_a_thin_line_is_dropped_and_does_not_hide_an_ellipse():
    img = np.zeros((20, 60), np.uint8)
    img[10, 5:50] = 255
    assert detect_ellipses(img) == []
    # An ellipse beside the line is found as accurately as alone.
    truth = Ellipse(60.3, 40.6, 25.2, 14.1, 30.0, 230)
    alone = np.clip(np.rint(render_ellipses((100, 140), [truth], 10.0)), 0, 255).astype(np.uint8)
    both = alone.copy()
    both[90, 10:130] = 255
    both[5:95, 130] = 255
    (a,) = detect_ellipses(alone)
    (b,) = detect_ellipses(both)
    assert (b.xc, b.yc, b.a, b.b, b.gamma_deg) == pytest.approx(
        (a.xc, a.yc, a.a, a.b, a.gamma_deg), abs=1e-9
    )
    assert np.hypot(b.xc - truth.xc, b.yc - truth.yc) < 0.01
    assert abs(b.a - truth.a) < 0.1 and abs(b.b - truth.b) < 0.1


@pytest.mark.parametrize("value", [0, 128, 255])
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (7, 1), (2, 2)])
def test_tiny_images(shape, value):
    img = np.full(shape, value, np.uint8)
    assert detect_ellipses(img, min_area=0) == []  # nothing can hold b ≥ 1 px
    assert detect_ellipses(img, min_area=0, method="canny") == []


def test_a_bright_3x3_image_holds_one_small_disc():
    # Its edge runs half a pixel outside the outer pixel centres: a disc of
    # radius 1.5 px about the middle pixel fits, and nothing larger.
    (e,) = detect_ellipses(np.full((3, 3), 255, np.uint8), min_area=0)
    assert (e.xc, e.yc) == pytest.approx((1.0, 1.0), abs=1e-6)
    assert 1.0 <= e.b <= e.a <= 1.5


def test_single_pixels_and_a_one_pixel_ring_are_dropped():
    img = np.zeros((64, 64), np.uint8)
    img[5, 5] = img[20, 40] = 255
    cv2.ellipse(img, (32, 32), (20, 12), 15, 0, 360, 255, 1)
    assert detect_ellipses(img, min_area=0) == []


def test_min_axis_drops_what_cannot_hold_it():
    img = np.zeros((80, 120), np.uint8)
    img[20:25, 10:110] = 255  # a 5 px band: b ≤ 2.5 px
    (e,) = detect_ellipses(img, min_axis=1.0)
    # The band's edge is sampled every half pixel; the ellipse may bulge past it
    # between samples by well under 10⁻³ px.
    assert 1.0 <= e.b <= 2.5 + 1e-3
    assert detect_ellipses(img, min_axis=3.0) == []


@settings(max_examples=60, deadline=None)
@given(
    arrays(np.uint8, st.tuples(st.integers(1, 40), st.integers(1, 40))),
    st.sampled_from([1, 64, 128, 200, 255]),
)
def test_any_small_uint8_image(img, threshold):
    for method in ("moments", "canny"):
        found = detect_ellipses(img, threshold, min_area=0, method=method)
        if method == "moments":
            assert_inside(found, img >= threshold)


@pytest.mark.parametrize("shape", [(256, 256), (240, 320)])
def test_uniform_noise(shape):
    img = np.random.default_rng(7).integers(0, 256, shape).astype(np.uint8)
    assert_inside(detect_ellipses(img), img >= 128)


def gaussian_blob(shape, center, sigma, angle_deg, peak=240.0, floor=20.0):
    jj, ii = np.mgrid[0 : shape[0], 0 : shape[1]].astype(float)
    g = np.deg2rad(angle_deg)
    dx, dy = ii - center[0], jj - center[1]
    u = np.cos(g) * dx - np.sin(g) * dy
    v = np.sin(g) * dx + np.cos(g) * dy
    return floor + (peak - floor) * np.exp(-0.5 * ((u / sigma[0]) ** 2 + (v / sigma[1]) ** 2))


@pytest.mark.parametrize("seed", range(12))
def test_smooth_blobs_get_ellipses_inside_their_threshold_contour(seed):
    rng = np.random.default_rng(400 + seed)
    sigma = (rng.uniform(3, 14), rng.uniform(3, 14))
    angle = rng.uniform(-90, 90)
    img = gaussian_blob((96, 96), (48.3, 47.6), sigma, angle)
    img = np.clip(np.rint(img + rng.normal(0, 2, img.shape)), 0, 255).astype(np.uint8)
    mask = img >= 128
    (e,) = detect_ellipses(img)
    assert pass_fraction(e, mask) >= MIN_PASS_FRACTION
    # The threshold contour of the noise-free blob is an ellipse of semi-axes
    # σ·√(2 ln(220/108)); the detected one lies within it (½ px for pixelation).
    k = np.sqrt(2 * np.log(220 / 108))
    assert e.a <= k * max(sigma) + 0.5 and e.b <= k * min(sigma) + 0.5
    # … and is not a token: at least half its area.
    assert e.a * e.b >= 0.5 * k * k * sigma[0] * sigma[1]


def test_an_elongated_gaussian_blob_gets_an_ellipse_inside_its_contour():
    # σ = 8 × 5 px, peak 240 on 20: the threshold contour has a = 9.54 px.
    img = np.clip(np.rint(gaussian_blob((64, 64), (32, 30), (8, 5), 0)), 0, 255)
    (e,) = detect_ellipses(img.astype(np.uint8))
    assert e.a <= 9.54 and pass_fraction(e, img >= 128) >= MIN_PASS_FRACTION


def photographs():
    for path in sorted(PHOTOS.glob("*.*g")):
        full = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        yield pytest.param(full, id=f"{path.stem}-full")
        small = cv2.resize(full, (256, 256), interpolation=cv2.INTER_AREA)
        yield pytest.param(small, id=f"{path.stem}-256")


@pytest.mark.parametrize("bgr", list(photographs()))
def test_real_photographs(bgr):
    gray = bgr if bgr.ndim == 2 else cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    found = detect_ellipses(bgr, color_order="bgr")
    assert found  # each photograph has bright regions
    # cvtColor rounds the luma to whole levels; the detector keeps it in float,
    # so a pixel within half a level of the threshold may go either way.
    luma = bgr if bgr.ndim == 2 else (bgr[:, :, ::-1].astype(np.float32) @ [0.299, 0.587, 0.114])
    assert_inside(found, luma >= 128)
    assert gray.shape == bgr.shape[:2]
    clutter = detect_ellipses(bgr, metric=clutter_penalized_intensity, color_order="bgr")
    score = clutter_penalized_intensity(
        bgr[:, :, ::-1].astype(np.float32) if bgr.ndim == 3 else bgr.astype(np.float32)
    )
    assert_inside(clutter, score >= 128)


def test_max_regions_keeps_the_best_by_area_times_score():
    ellipses = [
        Ellipse(40, 40, 20, 15, 0, 250),  # large and bright: kept
        Ellipse(120, 40, 8, 6, 0, 250),  # small: dropped
        Ellipse(40, 120, 20, 15, 0, 140),  # large and dim
        Ellipse(120, 120, 22, 16, 0, 200),  # larger, brighter than the dim one: kept
    ]
    img = np.clip(np.rint(render_ellipses((160, 160), ellipses, 0.0)), 0, 255).astype(np.uint8)
    every = detect_ellipses(img)
    assert len(every) == 4
    best = detect_ellipses(img, max_regions=2)
    assert [(round(e.xc), round(e.yc)) for e in best] == [(40, 40), (120, 120)]
