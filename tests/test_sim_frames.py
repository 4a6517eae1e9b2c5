"""The loop's frames: the threat's disc filled before detection."""

from __future__ import annotations

import numpy as np
import pytest


def test_fill_threat_closes_the_hole_the_threat_carves():
    """A black disc inside a bright ellipse (the threat in front of its region):
    after fill_threat the moments fit recovers the region's own ellipse (an
    independent rendering with exact coverage); on dark background it adds no region."""
    from conic_planner import Ellipse, detect_ellipses
    from conic_planner.fixtures.synthetic import render_ellipses
    from conic_planner.sim.frames import fill_threat

    truth = Ellipse(120.3, 130.7, 40.0, 25.0, 20.0, 230.0)
    img = render_ellipses((256, 256), [truth], 20.0)
    jj, ii = np.mgrid[0:256, 0:256]
    centre, r = (118.0, 128.0), 6.0
    img[(ii - centre[0]) ** 2 + (jj - centre[1]) ** 2 <= r * r] = 0.0
    frame = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    (holed,) = detect_ellipses(frame)
    (filled,) = detect_ellipses(fill_threat(frame, centre, r))
    # The filled disc is uniform at the region's level, so the sub-pixel fit's
    # accuracy (tests/test_detection.py: ≤ 0.1 px on clean regions) degrades only by
    # the disc's rim: 0.5 px centre, 1 px semi-axes.
    assert abs(filled.xc - truth.xc) <= 0.5 and abs(filled.yc - truth.yc) <= 0.5
    assert abs(filled.a - truth.a) <= 1.0 and abs(filled.b - truth.b) <= 1.0
    assert filled.area > 1.5 * holed.area  # the inscribed ellipse beside the hole
    dark = np.full((64, 64), 20, np.uint8)
    dark[30:34, 30:34] = 0
    assert detect_ellipses(fill_threat(dark, (31.5, 31.5), 2.0)) == []
    assert np.array_equal(dark, np.where(dark == 0, 0, 20))  # the input is unchanged


def disc_wall(radius_m, centre):
    """A dark wall at Z = 1000 m with one bright disc of ``radius_m`` about ``centre``."""
    from conic_planner.sim import Background

    size, width = 512, 1280.0
    s = width / size
    jj, ii = np.mgrid[0:size, 0:size]
    x, y = (ii - (size - 1) / 2) * s, (jj - (size - 1) / 2) * s
    texture = np.full((size, size), 15.0, np.float32)
    texture[(x - centre[0]) ** 2 + (y - centre[1]) ** 2 <= radius_m**2] = 230.0
    return Background(texture, width, (0.0, 0.0), 1000.0)


def threat_frames(rng, seed, region_ratio, offset):
    """``(with, without, pixel, radius_px)``: a frame of the threat (1.5 m, 40–300 m
    out) in front of a disc region ``region_ratio`` times its apparent radius r_px,
    its centre ``offset·r_px`` from the threat's; the renderer's own frame of the
    same wall without the threat; and the measured pixel and radius (σ = 0.5 px,
    0.5 m)."""
    from conic_planner.sim.config import FOCAL_PX
    from conic_planner.sim.frames import camera_at
    from conic_planner.sim.render import render

    rho, r = rng.uniform(40, 300), 1.5
    r_px = FOCAL_PX * r / rho
    angle = rng.uniform(0, 2 * np.pi)
    shift = offset * r_px * 1000.0 / FOCAL_PX
    wall = disc_wall(
        region_ratio * r_px * 1000.0 / FOCAL_PX, (shift * np.cos(angle), shift * np.sin(angle))
    )
    threat = np.array([0.0, 0.0, rho])
    host = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), 0.0])
    cam = camera_at(host, threat)
    noisy = render(cam, wall, threat, r, (256, 256), 4.0, np.random.default_rng(seed))
    bare = render(
        cam, wall, np.array([0.0, 0.0, -1e6]), r, (256, 256), 4.0, np.random.default_rng(seed)
    )
    pixel = cam.project(threat) + rng.normal(0.0, 0.5, 2)
    radius = FOCAL_PX * r / (float(np.linalg.norm(threat - host)) + rng.normal(0.0, 0.5))
    return noisy, bare, pixel, radius


def same_regions(got, want):
    """The same count, and each region's centre within 0.5 px + 10 % of its minor
    semi-axis and its semi-axes within 1 px + 15 % (the moment fit's accuracy on
    noisy 4-level frames is 0.1 px; the tolerance is for the threat's rim, which
    the fill reconstructs from neighbours, not from the scene)."""
    if len(got) != len(want):
        return False
    key = lambda e: (round(e.xc), round(e.yc))  # noqa: E731
    return all(
        np.hypot(a.xc - b.xc, a.yc - b.yc) <= 0.5 + 0.1 * b.b
        and abs(a.a - b.a) <= 1.0 + 0.15 * b.a
        and abs(a.b - b.b) <= 1.0 + 0.15 * b.b
        for a, b in zip(sorted(got, key=key), sorted(want, key=key), strict=True)
    )


@pytest.mark.parametrize("ratio", [2.5, 4.0, 8.0])
def test_a_region_behind_the_threat_is_completed_through_it(ratio):
    # Regions from 2.5 to 8 times the threat's apparent radius, the threat anywhere
    # in the inner half of the region, random ranges: detection on the filled frame
    # finds what it finds on the renderer's threat-free frame, in every case (the
    # median fill of a ring 1-3 px outside a disc 2 px larger than the threat, which
    # this replaces, matched 14 of 52 at 2.5 and 34 of 42 at 4).
    from conic_planner import detect_ellipses
    from conic_planner.sim.frames import fill_threat

    rng = np.random.default_rng(int(ratio * 10))
    checked = 0
    for seed in range(40):
        inner = rng.uniform(0, 0.5) * (ratio - 1.0)
        noisy, bare, pixel, radius = threat_frames(rng, seed, ratio, inner)
        want = detect_ellipses(bare, 128.0)
        if not want:  # the region is below detection's minimum at this range
            continue
        assert same_regions(detect_ellipses(fill_threat(noisy, pixel, radius), 128.0), want)
        checked += 1
    assert checked >= 30


def test_the_fill_erases_no_region_beside_the_threat_and_makes_none_on_dark_sky():
    # The threat 0-3 radii beside a region's edge: the regions of the threat-free
    # frame, in at least 98 % of 100 random cases (a threat within a pixel of an edge
    # can shift the fitted edge by its rim); on dark sky the fill adds nothing.
    from conic_planner import detect_ellipses
    from conic_planner.sim.frames import fill_threat

    rng = np.random.default_rng(9)
    kept = 0
    for seed in range(100):
        ratio, gap = rng.uniform(1.5, 8.0), rng.uniform(0.0, 3.0)
        noisy, bare, pixel, radius = threat_frames(rng, seed, ratio, ratio + 1.0 + gap)
        got = detect_ellipses(fill_threat(noisy, pixel, radius), 128.0)
        kept += same_regions(got, detect_ellipses(bare, 128.0))
        # The fill does not carry the region over the threat's pixel.
        assert not any(np.hypot(e.xc - pixel[0], e.yc - pixel[1]) < e.b for e in got)
    assert kept >= 98
    for seed in range(20):
        noisy, _, pixel, radius = threat_frames(rng, seed, 1.0, 1e4)
        assert detect_ellipses(fill_threat(noisy, pixel, radius), 128.0) == []


def test_nearest_regions_keeps_the_regions_nearest_the_threats_pixel(rng):
    """Against a brute-force distance from the pixel to each region's rim, sampled
    at 720 points, on circles (where ``‖c − pixel‖ − a`` is that distance)."""
    from conic_planner import Ellipse
    from conic_planner.sim.frames import nearest_regions

    t = np.linspace(0, 2 * np.pi, 720, endpoint=False)

    def rim_gap(e, pixel):
        rim = np.column_stack([e.xc + e.a * np.cos(t), e.yc + e.a * np.sin(t)])
        inside = np.hypot(e.xc - pixel[0], e.yc - pixel[1]) <= e.a
        return 0.0 if inside else float(np.min(np.linalg.norm(rim - pixel, axis=1)))

    for _ in range(20):
        xyr = zip(
            rng.uniform(0, 256, 12), rng.uniform(0, 256, 12), rng.uniform(1, 10, 12), strict=True
        )
        circles = [Ellipse(float(x), float(y), float(r), float(r), 0.0, 1.0) for x, y, r in xyr]
        pixel = rng.uniform(0, 256, 2)
        kept = nearest_regions(circles, pixel, 5)
        assert len(kept) == 5
        gaps = sorted(rim_gap(e, pixel) for e in circles)
        # Sampled rims lie within a·(1 − cos(π/720)) < 1e-4 px of the true rim.
        assert [rim_gap(e, pixel) for e in kept] == pytest.approx(gaps[:5], abs=1e-3)
    assert nearest_regions(circles, None, 5) == circles
    assert nearest_regions(circles[:3], pixel, 5) == circles[:3]
