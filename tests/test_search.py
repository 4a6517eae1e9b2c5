"""The batched inscribed search: no region that can hold an ellipse of
``min_axis`` is dropped (thin crescents, L shapes, rings, blobs with spurs, and
every region of the shipped photographs), regions searched together get what each
gets alone, edge points by OpenCV are the loops' set, products in blocks have the
values of the whole, and results repeat bit for bit."""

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


def test_the_search_takes_large_products_in_blocks_with_the_same_values():
    # Products of many candidates and thousands of edge points are taken in blocks
    # (OpenBLAS would run one whole on threads that then spin for 0.1 s): against
    # the whole product in NumPy, to the round-off of a 6-term dot product (each
    # block is the same BLAS kernel on fewer rows and columns; 1e-12 relative to
    # the terms' size is far above a few ulps of them).
    from conic_planner.detection.search import BLOCK_COLUMNS, BLOCK_ROWS, least_forms

    rng = np.random.default_rng(8)
    for g, m, n in [
        (1, 1, 5000),
        (3, 50, 2880),
        (2, 33, 1025),
        (4, 8, 300),
        (1, BLOCK_ROWS, BLOCK_COLUMNS),
    ]:
        rows = rng.normal(size=(g, m, 6))
        phi = rng.normal(size=(g, 6, n)) * rng.uniform(1, 100, (g, 6, 1))
        whole = np.matmul(rows, phi)
        scale = np.matmul(np.abs(rows), np.abs(phi))
        least = least_forms(rows, phi)
        assert least.shape == (g, m)
        assert np.all(np.abs(least - whole.min(axis=2)) <= 1e-12 * scale.max(axis=2))


def test_detection_repeats_bit_for_bit():
    img = cv2.imread(str(PHOTOS / "coins.png"), cv2.IMREAD_GRAYSCALE)
    first = detect_ellipses(img)
    for _ in range(3):
        assert detect_ellipses(img) == first
