"""The pinhole camera of eq. (6) on random non-identity poses."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import Camera, Ellipse
from conic_planner.scenarios import random_camera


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
