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

from conic_planner import detect_ellipses
from conic_planner.detection.inscribed import edge_points
from conic_planner.detection.search import inscribed_ellipse, inscribed_ellipses, window_edges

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


def test_window_edges_are_the_edge_points():
    rng = np.random.default_rng(5)
    for f in (crescent, l_shape, ring, spurred_blob):
        region = f(rng)
        a = window_edges(region.view(np.uint8))
        b = edge_points(region)
        key = np.lexsort
        np.testing.assert_array_equal(a[key((a[:, 1], a[:, 0]))], b[key((b[:, 1], b[:, 0]))])
    assert window_edges(np.zeros((3, 3), np.uint8)).shape == (0, 2)


def test_detection_repeats_bit_for_bit():
    img = cv2.imread(str(PHOTOS / "coins.png"), cv2.IMREAD_GRAYSCALE)
    first = detect_ellipses(img)
    for _ in range(3):
        assert detect_ellipses(img) == first
