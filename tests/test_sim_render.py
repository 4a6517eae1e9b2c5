"""The renderer: the wall's homography and depth against ray casting on random
poses, the sphere's silhouette against its analytic projection, the sensor
noise against NumPy's, and the render thread bit for bit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from conic_planner import Camera
from conic_planner.sim import Background, preset, render, sphere_conic
from conic_planner.sim.render import (
    gaussian_noise,
    noise_seed,
    render_async,
    sensor_noise,
    sphere_coverage,
    wall_homography,
)


def random_camera_facing_the_wall(rng):
    """A camera 50–300 m in front of the wall at Z = 1000, turned within 30° of +Z."""
    position = np.array([rng.uniform(-200, 200), rng.uniform(-200, 200), rng.uniform(-300, 0)])
    target = position + np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), 1.0])
    f = rng.uniform(200, 600)
    cam = Camera(
        1.0,
        f,
        f * rng.uniform(0.9, 1.1),
        rng.uniform(100, 156),
        rng.uniform(100, 156),
        position=position,
    )
    return cam.looking_at(target)


def ray_cast(camera, background, pixels):
    """Independently: the wall point seen at each pixel, by a ray from the camera."""
    h = np.column_stack([pixels, np.ones(len(pixels))])
    rays = np.linalg.solve(camera.K, h.T).T @ camera.R  # world directions
    t = (background.distance - camera.position[2]) / rays[:, 2]
    return camera.position + t[:, None] * rays


@pytest.mark.parametrize("seed", range(10))
def test_homography_equals_ray_casting(seed):
    rng = np.random.default_rng(seed)
    bg = Background.from_image(np.zeros((300, 400), np.uint8), 4000.0, (100.0, -50.0), 1000.0)
    cam = random_camera_facing_the_wall(rng)
    pixels = rng.uniform(0, 256, (50, 2))
    world = ray_cast(cam, bg, pixels)
    s, (H, W) = bg.scale, bg.texture.shape
    tex = np.column_stack(
        [(world[:, 0] - 100.0) / s + (W - 1) / 2, (world[:, 1] + 50.0) / s + (H - 1) / 2]
    )
    G = wall_homography(cam, bg)
    mapped = np.column_stack([tex, np.ones(len(tex))]) @ G.T
    mapped = mapped[:, :2] / mapped[:, 2:]
    assert np.abs(mapped - pixels).max() <= 1e-6  # far inside the 0.5 px bound


@pytest.mark.parametrize("seed", range(8))
def test_rendered_wall_matches_ray_casting(seed):
    # A small bright square on the texture where the camera looks: the centroid of
    # its rendered image lies where ray casting puts its centre, within 0.5 px. (The
    # square is 12 m at over 1 km, so perspective moves its centroid off its
    # centre's projection by under 0.01 px.)
    rng = np.random.default_rng(100 + seed)
    cam = random_camera_facing_the_wall(rng)
    target = ray_cast(
        cam,
        Background.from_image(np.zeros((2, 2), np.uint8), 1.0),
        np.array([[cam.ox, cam.oy]]) + rng.uniform(-60, 60, (1, 2)),
    )[0]
    texture = np.zeros((1000, 1000), np.uint8)
    s = 2.0  # metres per texture pixel: the texture spans 2 km
    i0 = round(target[0] / s + 499.5) - 3
    j0 = round(target[1] / s + 499.5) - 3
    texture[j0 : j0 + 6, i0 : i0 + 6] = 255
    bg = Background.from_image(texture, 2000.0, (0.0, 0.0), 1000.0)
    centre = np.array([(i0 + 2.5 - 499.5) * s, (j0 + 2.5 - 499.5) * s, 1000.0])
    expected = cam.project(centre)
    img = render(cam, bg, np.array([0.0, 0.0, -1e6]), 1.0).astype(float)
    jj, ii = np.mgrid[0:256, 0:256]
    centroid = np.array([(img * ii).sum(), (img * jj).sum()]) / img.sum()
    assert np.linalg.norm(centroid - expected) <= 0.5


def conic_ellipse(C):
    """Centre and area of the ellipse {x : xᵀ C x ≥ 0} (C from sphere_conic)."""
    E = -C
    A, b, c = E[:2, :2], E[:2, 2], E[2, 2]
    centre = -np.linalg.solve(A, b)
    area = np.pi * (b @ np.linalg.solve(A, b) - c) / np.sqrt(np.linalg.det(A))
    return centre, area


@pytest.mark.parametrize("seed", range(10))
def test_sphere_silhouette_matches_its_analytic_projection(seed):
    rng = np.random.default_rng(200 + seed)
    cam = random_camera_facing_the_wall(rng)
    depth = rng.uniform(30, 150)
    pixel = np.array([cam.ox, cam.oy]) + rng.uniform(-40, 40, 2)
    centre = cam.backproject(pixel, depth)
    radius = rng.uniform(0.5, 3.0)
    cover = sphere_coverage(cam, centre, radius, (256, 256))
    ellipse_centre, area = conic_ellipse(sphere_conic(cam, centre, radius))
    # Area-covered to first order: the summed coverage is the silhouette's area to
    # a few hundredths of a pixel per boundary pixel.
    assert cover.sum() == pytest.approx(area, rel=0.02, abs=0.5)
    jj, ii = np.mgrid[0:256, 0:256]
    centroid = np.array([(cover * ii).sum(), (cover * jj).sum()]) / cover.sum()
    assert np.linalg.norm(centroid - ellipse_centre) <= 0.05
    # Every pixel centre inside the conic is (nearly) fully covered.
    h = np.stack([ii, jj, np.ones_like(ii)], axis=-1).astype(float)
    inside = np.einsum("...i,ij,...j->...", h, sphere_conic(cam, centre, radius), h) >= 0
    assert cover[inside].min() >= 0.45


@pytest.mark.parametrize("seed", range(6))
def test_pixels_whose_ray_misses_the_wall_get_the_fill(seed):
    # A camera near the wall looking almost along it: part of the view looks away
    # from the wall, where the homography alone would map those pixels onto the
    # wall behind the camera, inside the (4 km) texture. By ray casting, each pixel
    # is the texture's level (200) where its ray meets the wall ahead inside the
    # texture and the fill (50) elsewhere; the pixels within 2 px of a change of
    # class are anti-aliased and left out.
    rng = np.random.default_rng(300 + seed)
    bg = Background.from_image(np.full((400, 400), 200, np.uint8), 4000.0, (0, 0), 1000.0, 50.0)
    position = np.array([rng.uniform(-100, 100), rng.uniform(-100, 100), 1000 - rng.uniform(5, 40)])
    tilt = rng.uniform(-0.3, 0.3)  # the optical axis within ~17° of parallel to the wall
    heading = rng.uniform(0, 2 * np.pi)
    target = position + np.array([np.cos(heading), np.sin(heading), tilt])
    cam = Camera(1.0, 200.0, 200.0, 127.5, 127.5, position=position).looking_at(target)
    img = render(cam, bg, np.array([0.0, 0.0, -1e6]), 1.0)
    jj, ii = np.mgrid[0:256, 0:256]
    pixels = np.column_stack([ii.ravel(), jj.ravel()]).astype(float)
    rays = np.linalg.solve(cam.K, np.column_stack([pixels, np.ones(len(pixels))]).T).T @ cam.R
    with np.errstate(divide="ignore"):
        t = (bg.distance - position[2]) / rays[:, 2]
    hit = position + t[:, None] * rays
    on_texture = (t > 0) & (np.abs(hit[:, 0]) < 2000) & (np.abs(hit[:, 1]) < 2000)
    expected = np.where(on_texture, 200, 50).reshape(256, 256)
    assert 0 < np.count_nonzero(t <= 0) < len(t)  # the view holds both
    settled = (cv2.erode(expected.astype(np.uint8), np.ones((5, 5))) == expected) & (
        cv2.dilate(expected.astype(np.uint8), np.ones((5, 5))) == expected
    )
    assert np.count_nonzero(settled) > 0.8 * settled.size
    np.testing.assert_array_equal(img[settled], expected[settled])


def test_wall_depth_against_ray_casting():
    """wall_depth: each sampled pixel's ray, cast independently (backproject to unit
    depth, intersect Z = distance), hits the wall at that depth along the axis."""
    from conic_planner.sim import preset
    from conic_planner.sim.frames import camera_at
    from conic_planner.sim.render import wall_depth

    rng = np.random.default_rng(12)
    wall = preset("scene-b", focal_px=200.0)
    for _ in range(20):
        cam = camera_at(rng.normal(0, 20, 3), np.array([0.0, 0.0, 60.0]) + rng.normal(0, 15, 3))
        depth = wall_depth(cam, wall, (256, 256))
        for _ in range(20):
            i, j = rng.integers(0, 256, 2)
            X1 = cam.backproject([float(i), float(j)], 1.0)  # the point at unit depth
            d = X1 - cam.position
            if d[2] * (wall.distance - cam.position[2]) <= 0:
                assert np.isnan(depth[j, i])
                continue
            s = (wall.distance - cam.position[2]) / d[2]
            hit = cam.position + s * d
            assert depth[j, i] == pytest.approx(float(cam.depth(hit)), rel=1e-9)


def test_gaussian_noise_is_seeded_gaussian_in_every_channel():
    from scipy import stats

    a = gaussian_noise((200, 300, 3), 4.0, np.random.default_rng(5))
    b = gaussian_noise((200, 300, 3), 4.0, np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)  # the same generator state, the same noise
    assert not np.array_equal(a, gaussian_noise((200, 300, 3), 4.0, np.random.default_rng(6)))
    for c in range(3):  # OpenCV would leave channels 1 and 2 at 0 for a 3-channel array
        x = a[..., c].ravel().astype(float)
        n = x.size
        # Mean within 4 standard errors; the standard deviation within 4 of its own
        # (σ/√(2n)) of 4.0.
        assert abs(x.mean()) <= 4 * 4.0 / np.sqrt(n)
        assert abs(x.std() - 4.0) <= 4 * 4.0 / np.sqrt(2 * n)
        # Gaussian: a Kolmogorov–Smirnov test on a subsample does not reject it.
        assert stats.kstest(x[::37] / 4.0, "norm").pvalue > 1e-3
    # Consecutive draws from one generator differ (one seed per call).
    rng = np.random.default_rng(1)
    assert not np.array_equal(gaussian_noise((8, 8), 1.0, rng), gaussian_noise((8, 8), 1.0, rng))


def test_sensor_noise_rounds_and_saturates_like_numpy():
    frame = np.random.default_rng(2).integers(0, 256, (64, 80)).astype(np.uint8)
    frame[:4] = 0
    frame[-4:] = 255
    noisy = sensor_noise(frame, 30.0, np.random.default_rng(9))
    noise = gaussian_noise(frame.shape, 30.0, np.random.default_rng(9)).astype(float)
    expected = np.clip(np.rint(frame + noise), 0, 255).astype(np.uint8)
    np.testing.assert_array_equal(noisy, expected)
    assert noisy.dtype == np.uint8 and (noisy[:4] == 0).mean() > 0.4  # saturated, not wrapped
    assert sensor_noise(frame, 0.0) is frame


def test_a_seed_drawn_ahead_gives_the_noise_of_the_generator():
    # sensor_noise(seed=noise_seed(rng)) is sensor_noise(rng) from the same state:
    # the loop draws the seed in turn and adds the noise on its render thread.
    frame = np.random.default_rng(3).integers(0, 256, (48, 64)).astype(np.uint8)
    for state in range(5):
        want = sensor_noise(frame, 7.0, np.random.default_rng(state))
        got = sensor_noise(frame, 7.0, seed=noise_seed(np.random.default_rng(state)))
        np.testing.assert_array_equal(got, want)
    assert not np.array_equal(sensor_noise(frame, 7.0, seed=1), sensor_noise(frame, 7.0, seed=2))


@pytest.mark.parametrize("seed", range(6))
def test_a_frame_rendered_on_the_render_thread_is_renders_bit_for_bit(seed):
    # render_async's two frames against render (noise-free) and sensor_noise on it,
    # on random poses and walls, on the render thread and at once; the threat near
    # the line of sight, so that the sphere's blend is in the frame.
    rng = np.random.default_rng(300 + seed)
    wall = preset(["scene-a", "scene-b", "skyline", "random"][seed % 4], seed=seed, focal_px=300.0)
    cam = random_camera_facing_the_wall(rng)
    threat = cam.position + rng.uniform(40, 200) * cam.R[2] + rng.normal(0, 2, 3)
    noise = [0.0, 4.0][seed % 2]
    clean = render(cam, wall, threat, 1.5)
    noisy = sensor_noise(clean, noise, seed=1234 + seed)
    for thread in (True, False):
        job = render_async(cam, wall, threat, 1.5, (256, 256), noise, 1234 + seed, thread=thread)
        got_clean, got_noisy = job.result()
        np.testing.assert_array_equal(got_clean, clean)
        np.testing.assert_array_equal(got_noisy, noisy)
        assert job.finished and job.result()[0] is got_clean  # done once
        assert (job.thread_s > 0.0) == thread  # the render thread's time, if it ran there


def test_a_clean_frame_rounds_like_numpy_and_blends_the_sphere_over_the_wall():
    # Without noise, render rounds the wall's float32 samples by OpenCV and blends
    # the sphere (in double precision) in its box only. OpenCV's rounding must be
    # NumPy's (halves to even, saturated), exact halves and levels outside 0–255
    # included; away from the sphere the frame is the bare wall's; where the
    # sphere covers a pixel whole it is the threat's level; and at its rim it is
    # the coverage blend of the two to within a level (the bare frame's rounding,
    # ≤ ½, plus the frame's own, ≤ ½).
    from conic_planner.sim.render import to_uint8

    halves = np.arange(-8, 520, dtype=np.float32).reshape(8, 66) * np.float32(0.5)
    np.testing.assert_array_equal(
        to_uint8(halves), np.clip(np.rint(halves.astype(float)), 0, 255).astype(np.uint8)
    )
    rng = np.random.default_rng(14)
    wall = preset("random", seed=3, focal_px=200.0)
    for _ in range(5):
        threat = np.array([rng.uniform(-200, 200), rng.uniform(-200, 200), 700.0])
        position = threat + np.array([rng.uniform(-50, 50), rng.uniform(-50, 50), -60.0])
        cam = Camera(1.0, 200.0, 200.0, 127.5, 127.5, position=position).looking_at(threat)
        level = float(rng.uniform(0, 90))
        frame = render(cam, wall, threat, 2.0, threat_level=level).astype(float)
        bare = render(cam, wall, np.array([0.0, 0.0, -1e6]), 1.0).astype(float)
        cover = sphere_coverage(cam, threat, 2.0, (256, 256))
        assert cover.max() == 1.0 and np.count_nonzero(cover == 0) > 0
        np.testing.assert_array_equal(frame[cover == 0], bare[cover == 0])
        np.testing.assert_array_equal(frame[cover == 1], np.rint(level))
        blend = bare * (1.0 - cover) + level * cover
        assert np.abs(frame - blend).max() <= 1.0


def sphere_in_view(seed, spread, depths, radii):
    """``(camera, pixel, centre, radius)``: a random camera facing the wall and a
    sphere of a radius in ``radii`` [m] at a depth in ``depths`` [m], seen within
    ``spread`` pixels of the principal point."""
    rng = np.random.default_rng(seed)
    cam = random_camera_facing_the_wall(rng)
    pixel = np.array([cam.ox, cam.oy]) + rng.uniform(-spread, spread, 2)
    return cam, pixel, cam.backproject(pixel, rng.uniform(*depths)), rng.uniform(*radii)


@pytest.mark.parametrize("seed", range(6))
def test_a_coverage_window_is_that_window_of_the_full_coverage(seed):
    # The loop's contrast reads the coverage in a window about the threat. Windows
    # across the silhouette's edge, inside it, away from it and empty, against the
    # whole image's coverage sliced: the same values, bit for bit (each pixel's
    # coverage is its own).
    from conic_planner.sim import coverage_window

    cam, pixel, centre, radius = sphere_in_view(600 + seed, 40, (20, 80), (1.0, 3.0))
    full = sphere_coverage(cam, centre, radius, (256, 256))
    assert full.sum() > 1.0
    x, y = (int(v) for v in np.rint(pixel))
    for rows, cols in [
        (slice(y - 30, y + 31), slice(x - 30, x + 31)),
        (slice(y - 2, y + 3), slice(x, x + 40)),
        (slice(y + 5, y + 6), slice(x - 1, x + 1)),
        (slice(0, 10), slice(0, 10)),
        (slice(y, y), slice(x, x + 5)),
        (slice(0, 256), slice(0, 256)),
    ]:
        rows = slice(max(rows.start, 0), min(rows.stop, 256))
        cols = slice(max(cols.start, 0), min(cols.stop, 256))
        got = coverage_window(cam, centre, radius, (256, 256), rows, cols)
        np.testing.assert_array_equal(got, full[rows, cols])


@pytest.mark.parametrize("seed", range(10))
def test_the_silhouettes_box_comes_from_the_inverse_of_its_conic(seed):
    # sphere_box takes the dual conic in closed form (Sherman–Morrison); against
    # NumPy's inverse of sphere_conic's matrix, to round-off (relative 1e-9 of its
    # largest entry: the conic's entries span ~10 orders of magnitude).
    from conic_planner.sim.render import dual_conic

    cam, _, centre, radius = sphere_in_view(700 + seed, 60, (5, 300), (0.2, 4.0))
    want = np.linalg.inv(sphere_conic(cam, centre, radius))
    got = np.array(dual_conic(cam, cam.to_camera(centre), radius))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.abs(want).max())


def test_the_minification_test_against_numpys_inverse():
    # minifies takes G⁻¹'s third row and determinant from cofactors; against an
    # independent form with np.linalg.inv on random homographies (the decision
    # flips only where the area is within round-off of the threshold: none here).
    from conic_planner.sim.render import MINIFY_AREA, minifies

    rng = np.random.default_rng(5)
    decisions = []
    for _ in range(300):
        G = np.diag(rng.uniform(0.2, 3.0, 3)) + rng.normal(0.0, 0.3, (3, 3))
        G[2, :2] *= 1e-3 * rng.uniform(0, 3)
        W, H = (int(v) for v in rng.integers(16, 512, 2))
        Gi = np.linalg.inv(G)
        ws = [Gi[2] @ [i, j, 1.0] for i in (0, W - 1) for j in (0, H - 1)]
        if min(ws) * max(ws) <= 0:
            want = True
        else:
            want = max(abs(np.linalg.det(Gi)) / abs(w) ** 3 for w in ws) > MINIFY_AREA
        assert minifies(G, W, H) == want
        decisions.append(want)
    assert 0.2 < np.mean(decisions) < 0.8  # both answers are exercised
    assert minifies(np.zeros((3, 3)), 256, 256)  # singular: treated as minifying
