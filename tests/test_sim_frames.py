"""The loop's frames: the threat's disc filled before detection."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conic_planner.sim import SimConfig
from conic_planner.sim.frames import detect_regions

#: The loop's detection settings (threshold 128, minimum area LOOP_MIN_AREA).
LOOP_CONFIG = SimConfig().validated()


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
        # The loop's own detection (its smaller minimum area, the fill's guesses
        # left out) keeps the completed region too.
        loop = detect_regions(noisy, LOOP_CONFIG, pixel, radius)
        assert same_regions(loop, detect_ellipses(bare, 128.0, min_area=LOOP_CONFIG.min_area))
        checked += 1
    assert checked >= 30


def texture_with_threat(rng):
    """``(frame, truth, pixel, radius)``: a texture of bright and dark patches
    finer than the threat's disc (Gaussian-smoothed noise, σ 0.15–0.4 of its
    radius, about half of it bright, as grass or gravel), the threat's dark disc
    (radius 3–8 px) drawn on it, and the texture itself."""
    import cv2

    r = rng.uniform(3.0, 8.0)
    noise = cv2.GaussianBlur(rng.normal(size=(128, 128)), (0, 0), rng.uniform(0.15, 0.4) * r)
    level = np.median(noise) + rng.uniform(-0.3, 0.3) * noise.std()
    truth = np.where(noise > level, 230, 20).astype(np.uint8)
    pixel = rng.uniform(40.0, 88.0, 2)
    jj, ii = np.mgrid[0:128, 0:128]
    frame = truth.copy()
    frame[(ii - pixel[0]) ** 2 + (jj - pixel[1]) ** 2 <= r * r] = 5
    return frame, truth, pixel, r


def bright_shares_at(found, bright, pixel, radius):
    """The share of ``bright`` pixel centres in each ellipse of ``found`` whose
    centre lies within ``radius`` [px] of ``pixel``."""
    from conic_planner.detection.pixels import pass_fraction

    near = [e for e in found if np.hypot(e.xc - pixel[0], e.yc - pixel[1]) <= radius]
    return [pass_fraction(e, bright) for e in near]


def test_the_fill_makes_no_region_of_a_texture_behind_the_threat():
    # On a texture finer than the threat's disc the inpainting turns the disc into
    # a bright blob of its own size, which detection takes for a region right
    # behind the threat; against the threat-free texture such an ellipse is about
    # half dark. The loop's detection leaves those out. Every ellipse it keeps is
    # at least half seen pixels (MAX_FILLED_SHARE), of which all but 5 % of the
    # ellipse pass (detection's inscribed fraction), so at least 45 % of it is
    # bright in the texture itself, whatever the fill guessed; and the cases with
    # an ellipse under 80 % bright at the threat fall to an eighth or fewer.
    from conic_planner.detection import detect_ellipses
    from conic_planner.sim.frames import MAX_FILLED_SHARE, fill_threat

    rng = np.random.default_rng(3)
    made = kept = 0
    for _ in range(60):
        frame, truth, pixel, r = texture_with_threat(rng)
        bright = truth >= 128
        found = detect_ellipses(fill_threat(frame, pixel, r), 128.0, min_area=LOOP_CONFIG.min_area)
        raw = bright_shares_at(found, bright, pixel, r + 1.5)
        regions = detect_regions(frame, LOOP_CONFIG, pixel, r)
        loop = bright_shares_at(regions, bright, pixel, r + 1.5)
        assert all(share >= (1.0 - MAX_FILLED_SHARE) - 0.05 for share in loop)
        made += any(share < 0.8 for share in raw)
        kept += any(share < 0.8 for share in loop)
    assert made >= 20 and kept <= made / 8


def test_complete_threat_says_which_pixels_it_wrote(rng):
    # The mask holds every pixel the fill changed, and only pixels within the
    # disc of radius + FILL_MARGIN: all of the disc where the ring around it is
    # bright (filled at the ring's median), else the disc's dark pixels alone
    # (inpainted); a disc with nothing dark to inpaint writes nothing.
    from conic_planner.sim.frames import FILL_MARGIN, complete_threat

    for _ in range(20):
        frame, _, pixel, r = texture_with_threat(rng)
        filled, written = complete_threat(frame, pixel, r)
        assert np.all(filled[~written] == frame[~written])
        jj, ii = np.nonzero(written)
        assert np.all(np.hypot(ii - pixel[0], jj - pixel[1]) <= r + FILL_MARGIN)
        uniform = np.all(filled[written] == filled[written][0])
        assert uniform or np.all(frame[written] < 128)
    bright = np.full((32, 32), 200, np.uint8)
    bright[14:18, 14:18] = 0
    filled, written = complete_threat(bright, (15.5, 15.5), 2.0)
    assert np.all(filled[written] == 200) and written[14:18, 14:18].all()
    spot = np.full((32, 32), 20, np.uint8)  # dark ring, nothing dark in the disc
    jj, ii = np.mgrid[0:32, 0:32]
    spot[np.hypot(ii - 16.0, jj - 16.0) <= 2.0 + FILL_MARGIN + 0.5] = 200
    filled, written = complete_threat(spot, (16.0, 16.0), 2.0)
    assert written is None and filled is spot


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


def line_to_blob(rng):
    """``(frame, truth, pixel, radius)``: a dark frame with one bright region, a line
    4 px wide across the frame at a random angle, passing 1.5–2 threat radii from
    the threat's dark disc (radius 4–6 px), with a disc of radius 30 px on it 90 px
    along from there; and the frame without the threat."""
    import cv2

    r = rng.uniform(4.0, 6.0)
    pixel = rng.uniform(110.0, 146.0, 2)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    along = np.array([np.cos(angle), np.sin(angle)])
    through = pixel + rng.uniform(1.5, 2.0) * r * np.array([-along[1], along[0]])
    truth = np.full((256, 256), 20, np.uint8)
    ends = [np.rint(through + k * 400.0 * along).astype(int).tolist() for k in (-1, 1)]
    cv2.line(truth, ends[0], ends[1], 230, 4)
    cv2.circle(truth, np.rint(through + 90.0 * along).astype(int).tolist(), 30, 230, -1)
    frame = truth.copy()
    cv2.circle(frame, np.rint(pixel).astype(int).tolist(), round(r), 5, -1)
    return frame, truth, pixel, r


def test_local_regions_give_the_part_of_a_large_region_next_to_the_threat(rng):
    # One region: a thin line that passes the threat 1.5–2 radii away and a disc
    # of radius 30 px on it, 90 px along. The frame's own ellipse of it is the
    # disc's, too far from the threat to reach it; the loop's detection adds the
    # line's part next to the threat: an ellipse whose rim reaches the threat,
    # inscribed in the threat-free frame (≥ 95 % of its pixel centres bright, the
    # detector's fraction), and resting on no pixel the fill wrote (those are
    # dark for the local search, so at most the 5 % the detector lets fail).
    from conic_planner.detection import detect_ellipses
    from conic_planner.detection.pixels import pass_fraction
    from conic_planner.sim.frames import complete_threat, local_regions, reaches

    for _ in range(20):
        frame, truth, pixel, r = line_to_blob(rng)
        seen, written = complete_threat(frame, pixel, r)
        whole = detect_ellipses(seen, 128.0, min_area=LOOP_CONFIG.min_area)
        assert not reaches(whole, pixel, r)
        got = detect_regions(frame, LOOP_CONFIG, pixel, r)
        near = [e for e in got if reaches([e], pixel, r)]
        assert near, "no ellipse next to the threat"
        for e in near:
            assert pass_fraction(e, truth >= 128) >= 0.95
            assert written is None or pass_fraction(e, written) <= 0.05
        # A host that flies each plan's own reference gets the frame's own alone.
        planned = detect_regions(frame, replace(LOOP_CONFIG, anchor="plan"), pixel, r)
        assert not reaches(planned, pixel, r)
        # Searched again with those already found, the window gives nothing new.
        camera_seen = seen.copy()
        if written is not None:
            camera_seen[written] = 0
        assert local_regions(camera_seen, pixel, r, near, 128.0, LOOP_CONFIG.min_area) == []


def test_no_local_regions_where_a_frame_region_reaches_the_threat_or_on_dark_sky(rng):
    # The threat inside the corner disc: the frame's ellipse holds it, and the
    # loop's regions are the frame's alone; the threat on dark sky with nothing
    # bright within its window: no region at all.
    import cv2

    from conic_planner.detection import detect_ellipses
    from conic_planner.sim.frames import fill_threat

    truth = np.full((256, 256), 20, np.uint8)
    cv2.circle(truth, (60, 60), 40, 230, -1)
    for _ in range(10):
        pixel, r = rng.uniform(50.0, 70.0, 2), rng.uniform(3.0, 6.0)
        frame = truth.copy()
        cv2.circle(frame, np.rint(pixel).astype(int).tolist(), round(r), 5, -1)
        want = detect_ellipses(fill_threat(frame, pixel, r), 128.0, min_area=LOOP_CONFIG.min_area)
        assert detect_regions(frame, LOOP_CONFIG, pixel, r) == want
        dark = np.full((256, 256), 20, np.uint8)
        cv2.circle(dark, np.rint(pixel + 100).astype(int).tolist(), round(r), 5, -1)
        assert detect_regions(dark, LOOP_CONFIG, pixel + 100, r) == []


def test_the_loop_detects_lit_windows_two_by_three_pixels(rng):
    # A facade of windows lit at full brightness, drawn 4 × 6 texels on a 1,280 m
    # wall of 512 texels at 1,000 m: 2 × 3 px each at the loop's focal length,
    # rendered with the loop's sensor noise, where a window shows 2-6 pixels above
    # the threshold. The
    # loop's detection (LOOP_MIN_AREA) finds windows where a minimum of 6 px²
    # finds almost none, and each ellipse it finds lies within 1.5 px (half a
    # window's height) of a window's projected centre.
    from conic_planner.sim import Background
    from conic_planner.sim.config import FOCAL_PX
    from conic_planner.sim.frames import camera_at
    from conic_planner.sim.render import render

    texture = np.full((512, 512), 15.0, np.float32)
    centres = []
    for j in range(20, 492, 14):
        for i in range(20, 492, 10):
            texture[j : j + 6, i : i + 4] = 255.0
            centres.append((i + 1.5, j + 2.5))
    wall = Background(texture, 1280.0, (0.0, 0.0), 1000.0)
    M = wall.texture_to_world()
    world = (M @ np.vstack([np.array(centres).T, np.ones(len(centres))])).T
    assert abs(1280.0 / 512 * FOCAL_PX / 1000.0 - 0.5) < 1e-12  # 0.5 px per texel
    fine = coarse = 0
    for seed in range(5):
        host = np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), 0.0])
        cam = camera_at(host, np.array([host[0], host[1], 1000.0]))
        far = np.array([0.0, 0.0, -1e6])  # no threat in the frame
        frame = render(cam, wall, far, 1.5, (256, 256), 4.0, np.random.default_rng(seed))
        seen = cam.project(world)
        found = detect_regions(frame, LOOP_CONFIG)
        for e in found:
            assert np.min(np.hypot(seen[:, 0] - e.xc, seen[:, 1] - e.yc)) <= 1.5
        fine += len(found)
        coarse += len(detect_regions(frame, replace(LOOP_CONFIG, min_area=6.0)))
    # About 1,600 windows in each frame: the loop finds over a hundred per frame
    # (those whose rendered pixels can hold its smallest disc), 6 px² none.
    assert fine >= 100 * 5 and coarse <= fine / 5
