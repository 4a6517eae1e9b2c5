"""Region labelling: no spurious regions in noise, small specks dropped, and every
region (islands in holes, nested rings, regions on the border) against SciPy's
labelling."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from inputs import to_uint8
from scipy import ndimage

from conic_planner import detect_ellipses
from conic_planner.detection.regions import Region, label_regions


def test_no_spurious_regions_in_noise_and_small_specks_dropped():
    rng = np.random.default_rng(5)
    img = to_uint8(rng.normal(60.0, 6.0, (256, 256)))
    assert detect_ellipses(img) == []
    img[100:103, 100:103] = 255  # a 9-pixel speck is below min_area (25 px²)
    assert detect_ellipses(img) == []
    assert len(detect_ellipses(img, min_area=4)) == 1


def _nested_frame(rng) -> np.ndarray:
    """Rings within rings, discs in their holes, thin rings with islands of their
    own, specks, and shapes cut by the border, on dark."""
    img = np.full((160, 160), 20, np.uint8)
    for _ in range(int(rng.integers(3, 7))):
        c = (int(rng.integers(-10, 170)), int(rng.integers(-10, 170)))
        r = int(rng.integers(6, 45))
        for k in range(int(rng.integers(1, 4))):
            rk = max(1, r - 9 * k)
            cv2.circle(img, c, rk, 220, int(rng.integers(1, 4)))
        cv2.circle(img, c, max(1, r // 5), 220, -1)
    for _ in range(int(rng.integers(0, 20))):
        j, i = rng.integers(0, 160, 2)
        img[j : j + int(rng.integers(1, 4)), i : i + int(rng.integers(1, 4))] = 220
    return img


@pytest.mark.parametrize("min_area", [0.0, 6.0, 25.0])
def test_regions_are_scipys_8_connected_components(min_area):
    # Independently: scipy.ndimage.label with the 3 × 3 structure. The regions are
    # its components of at least max(min_area, 1) pixels, each pixel for pixel, in
    # raster order of their first pixel, each with that first pixel and a ROI that
    # holds it whole.
    rng = np.random.default_rng(31)
    for _ in range(25):
        img = _nested_frame(rng)
        mask = img >= 128
        labels, count = ndimage.label(mask, structure=np.ones((3, 3), int))
        want = []
        for k in range(1, count + 1):
            jj, ii = np.nonzero(labels == k)
            if jj.size >= max(min_area, 1):
                want.append(
                    ((int(jj[0]), int(ii[0])), set(zip(jj.tolist(), ii.tolist(), strict=True)))
                )
        got = label_regions(img, 128.0, min_area, None)
        assert len(got) == len(want)
        for reg, (first, pixels) in zip(got, want, strict=True):
            assert isinstance(reg, Region)
            assert (reg.first[1], reg.first[0]) == first
            rj, ri = np.nonzero(reg.region)
            i0, j0 = reg.offset
            assert set(zip((rj + j0).tolist(), (ri + i0).tolist(), strict=True)) == pixels
            assert reg.area == len(pixels)
        assert [(r.first[1], r.first[0]) for r in got] == sorted(f for f, _ in want)


def _screen_distance(reg: Region) -> float | None:
    """Independently of the package: b · max |√ℓ − 1| over the region's outer
    contour, ℓ the form of its moment ellipse (S = 4 Σ, Σ its pixels' covariance
    with Sheppard's 1/12), b that ellipse's semi-minor axis; None where the screen
    does not apply (no contour: True; cut by the border: False)."""
    jj, ii = np.nonzero(reg.region)
    pts = np.column_stack([ii, jj]).astype(float)
    centre = pts.mean(axis=0)
    S = 4.0 * (np.cov(pts.T, bias=True) + np.eye(2) / 12.0)
    b = float(np.sqrt(np.linalg.eigvalsh(S)[0]))
    d = reg.contour - centre
    level = np.einsum("ni,ij,nj->n", d, np.linalg.inv(S), d)
    return b * float(np.max(np.abs(np.sqrt(level) - 1.0)))


def test_the_ellipse_screen_of_all_regions_at_once_is_each_regions_own():
    # On drawn frames of ellipses, rings, bars and blobs cut by the border, and on
    # the shipped photographs: the screen passes a region where its contour lies
    # within ELLIPSE_SCREEN px of its moment ellipse, by the distance computed here
    # from the pixels alone (regions within 1e-6 px of the bound are not judged:
    # the moments' round-off decides them).
    from pathlib import Path

    from conic_planner.detection.regions import ELLIPSE_SCREEN, may_be_ellipses

    rng = np.random.default_rng(17)
    frames = [_nested_frame(rng) for _ in range(8)]
    for _ in range(6):
        img = np.full((200, 200), 20, np.uint8)
        for _ in range(int(rng.integers(2, 6))):
            c = (int(rng.integers(-20, 220)), int(rng.integers(-20, 220)))
            axes = (int(rng.integers(4, 40)), int(rng.integers(3, 30)))
            cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, 230, -1)
        frames.append(img)
    for path in sorted((Path(__file__).parent / "data" / "photos").glob("*.*g")):
        frames.append(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))
    passed = judged = 0
    for img in frames:
        regions = label_regions(img, 128.0, 25.0, None)
        for reg, got in zip(regions, may_be_ellipses(regions), strict=True):
            assert len(reg.contour) > 0  # every region, islands in holes too
            if reg.touches_border:
                assert not got
                continue
            d = _screen_distance(reg)
            if abs(d - ELLIPSE_SCREEN) > 1e-6:
                judged += 1
                passed += got
                assert got == (d <= ELLIPSE_SCREEN)
    assert judged > 200 and 30 < passed < judged  # both outcomes, many times
