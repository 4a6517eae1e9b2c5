"""The pinhole camera of eq. (6) on random non-identity poses."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import Camera, Ellipse, GeometryError
from conic_planner.fixtures.scenarios import random_camera


@pytest.mark.parametrize("seed", range(10))
def test_eq6_and_its_inverse_on_a_plane(seed):
    rng = np.random.default_rng(seed)
    cam = random_camera(rng)
    lam = rng.uniform(10, 2000)
    px = rng.uniform(0, 256, (20, 2))
    X = cam.backproject(px, lam)
    # Eq. (6) written out: λ [x, y, 1]ᵀ = K (R X + T), T = −R·position.
    h = (X @ cam.R.T + cam.T) @ cam.K.T
    np.testing.assert_allclose(h[:, 2], lam, rtol=1e-12)
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], px, atol=1e-9)
    np.testing.assert_allclose(cam.project(X), px, atol=1e-9)
    np.testing.assert_allclose(cam.depth(X), lam, rtol=1e-12)
    # The plane is the one at depth λ along the optical axis Rᵀe3.
    np.testing.assert_allclose((X - cam.position) @ cam.optical_axis, lam, rtol=1e-12)
    origin, J = cam.plane_map(lam)
    np.testing.assert_allclose(origin + px @ J.T, X, atol=1e-9 * lam)


def test_paper_camera_maps_the_principal_point_to_the_axis():
    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0)
    np.testing.assert_allclose(cam.backproject([128.0, 128.0], 1000.0), [0, 0, 1000.0])
    # 50 pixels per metre at f = 1: one pixel is 20 m on the background at 1000 m.
    np.testing.assert_allclose(cam.backproject([129.0, 128.0], 1000.0), [20.0, 0, 1000.0])
    assert Ellipse(128, 66, 92, 42, 0, 255).center.tolist() == [128.0, 66.0]


def test_with_pose_and_equality():
    cam = Camera(1.0, 50.0, 60.0, 128.0, 120.0, skew=1.0)
    moved = cam.with_pose(position=[1.0, 2.0, 3.0])
    assert moved != cam and moved.with_pose(position=[0, 0, 0]) == cam
    assert moved.K.tolist() == cam.K.tolist()
    for array in (cam.R, cam.position, cam.K, cam.K_inv):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 2.0  # a Camera cannot be changed behind the planner's back


@pytest.mark.parametrize("seed", range(20))
def test_looking_at_points_the_axis_and_stays_level(seed):
    rng = np.random.default_rng(60 + seed)
    cam = random_camera(rng)
    target = cam.position + rng.normal(0, 50, 3)
    up = rng.normal(size=3)
    turned = cam.looking_at(target, up=up)
    # Same position and intrinsics; a proper rotation.
    np.testing.assert_array_equal(turned.position, cam.position)
    np.testing.assert_array_equal(turned.K, cam.K)
    np.testing.assert_allclose(turned.R @ turned.R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(turned.R) == pytest.approx(1.0, abs=1e-12)
    # The optical axis passes through the target: it projects onto the principal point.
    np.testing.assert_allclose(turned.project(target), [cam.ox, cam.oy], atol=1e-9)
    # Level: the camera's x-axis (image right) is orthogonal to up, and image-up
    # (−y) leans towards up.
    assert abs(turned.R[0] @ up) < 1e-12 * np.linalg.norm(up)
    assert -turned.R[1] @ up > 0


@pytest.mark.parametrize("seed", range(5))
def test_looking_at_from_a_position_is_the_moved_camera_turned(seed):
    # The one-call gimbal pose equals moving the camera (validated) and turning it,
    # and its pose passes the constructor's own rotation check.
    rng = np.random.default_rng(90 + seed)
    cam = random_camera(rng)
    position = rng.normal(0, 100, 3)
    target = position + rng.normal(0, 50, 3)
    turned = cam.looking_at(target, position=position)
    reference = cam.with_pose(position=position).looking_at(target)
    np.testing.assert_array_equal(turned.position, position)
    np.testing.assert_allclose(turned.R, reference.R, atol=1e-14)
    np.testing.assert_array_equal(turned.K, cam.K)
    rebuilt = Camera(cam.f, cam.sx, cam.sy, cam.ox, cam.oy, cam.skew, turned.R, turned.position)
    np.testing.assert_array_equal(rebuilt.R, turned.R)
    np.testing.assert_allclose(turned.project(target), [cam.ox, cam.oy], atol=1e-9)
    assert not turned.R.flags.writeable and not turned.position.flags.writeable
    # The posed camera shares its intrinsics' K⁻¹ (read-only) with the camera it was
    # turned from: NumPy's inverse of the same K, computed once.
    np.testing.assert_array_equal(turned.K_inv, np.linalg.inv(rebuilt.K))
    assert turned.K_inv is cam.K_inv and not turned.K_inv.flags.writeable


def test_looking_at_default_up_is_image_up_of_the_identity_pose():
    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0)
    np.testing.assert_allclose(cam.looking_at([0, 0, 10]).R, np.eye(3), atol=1e-15)
    # A point above (world −Y) the axis appears above the principal point (smaller row).
    assert cam.looking_at([0, 0, 10]).project([0, -1, 10])[1] < 128


def test_looking_at_refuses_degenerate_targets():
    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0, position=[1, 2, 3])
    with pytest.raises(GeometryError, match="is at the camera's position"):
        cam.looking_at([1, 2, 3])
    with pytest.raises(GeometryError, match="straight along up"):
        cam.looking_at([1, -5, 3])
    with pytest.raises(GeometryError, match="straight along up"):
        cam.looking_at([1, 9, 3])
