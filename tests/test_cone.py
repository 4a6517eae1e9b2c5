"""The cone of eq. (12) as an exact SOC, on random non-identity poses and intrinsics.

Every check compares conic_planner's cone with the parametric form (7)/(12)
re-derived in reference.py from eqs. (4)–(6) alone.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import (
    ellipse_level,
    inverse_parametric,
    parametric_points,
    pixel_of_world_point,
    sample_disc,
)

from conic_planner import EllipticCone
from conic_planner.fixtures.scenarios import random_scenario

N_POSES = 25
N_POINTS = 400


def make_cone(s) -> EllipticCone:
    return EllipticCone.from_ellipse(s.camera, s.ellipse, s.background_range, s.apex)


def margin_tol(s) -> float:
    # The margin is in metres on a problem of size λ; float64 round-off in the
    # maps of eq. (6) is ~1e-13 relative, so 1e-9·λ is a generous bound.
    return 1e-9 * s.background_range


@pytest.mark.parametrize("seed", range(N_POSES))
def test_world_ellipse_projects_back_onto_pixel_ellipse(seed):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng)
    cone = make_cone(s)
    t = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    u = np.column_stack([np.cos(t), np.sin(t)])
    X_ell = cone.center + u @ cone.directrix.T
    # On the background plane …
    np.testing.assert_allclose(
        (X_ell - s.camera.position) @ s.camera.R[2], s.background_range, rtol=1e-12
    )
    # … and on the boundary of the pixel ellipse of eq. (4).
    level = ellipse_level(s.ellipse, pixel_of_world_point(s.camera, X_ell))
    np.testing.assert_allclose(level, 1.0, rtol=1e-9)
    # √(ab) of the world ellipse: the pixel area scales by λ² / (f² sx sy).
    c = s.camera
    expected = (
        np.sqrt(s.ellipse.a * s.ellipse.b) * s.background_range / (c.f * np.sqrt(c.sx * c.sy))
    )
    assert cone.equivalent_radius == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("seed", range(N_POSES))
def test_parametric_points_satisfy_the_soc(seed):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng)
    cone = make_cone(s)
    u = np.vstack([sample_disc(rng, N_POINTS), sample_disc(rng, 50, (1.0, 1.0))])
    v = -rng.uniform(0.0, 3.0, len(u))
    X = parametric_points(s, u, v)
    assert np.all(cone.margin(X) >= -margin_tol(s))
    # The margin is |v| nᵀd (1 − ‖u‖) (cone.py docstring).
    nd = float(cone.normal @ cone.axis)
    np.testing.assert_allclose(
        cone.margin(X), -v * nd * (1 - np.linalg.norm(u, axis=1)), atol=margin_tol(s)
    )
    # And the package's own inverse agrees with the independent one.
    u_pkg, v_pkg = cone.coordinates(X)
    np.testing.assert_allclose(v_pkg, v, atol=1e-12)
    ok = v < -1e-6
    np.testing.assert_allclose(u_pkg[ok], u[ok], atol=1e-6)


@pytest.mark.parametrize("seed", range(N_POSES))
def test_points_satisfying_the_soc_are_in_the_parametric_cone(seed):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng)
    cone = make_cone(s)
    # Random points around the apex on the host side, at the scale of the cone.
    scale = np.linalg.norm(s.apex - s.camera.position)
    X = s.apex + rng.normal(0.0, scale, (20000, 3))
    inside = cone.margin(X) >= 0.0
    assert inside.sum() > 20, "the sample must hit the cone"
    u, v = inverse_parametric(s, X[inside])
    assert np.all(v <= 0.0)
    assert np.all(np.linalg.norm(u, axis=1) <= 1.0 + 1e-9)


@pytest.mark.parametrize("seed", range(N_POSES))
def test_points_outside_the_cone_fail_the_soc(seed):
    rng = np.random.default_rng(seed)
    s = random_scenario(rng)
    cone = make_cone(s)
    # Outside the directrix, behind the apex.
    u = sample_disc(rng, N_POINTS, (1.001, 3.0))
    v = -rng.uniform(0.01, 3.0, N_POINTS)
    assert np.all(cone.margin(parametric_points(s, u, v)) < 0.0)
    # The mirrored nappe (v > 0: between the apex and the background) is excluded.
    u = sample_disc(rng, N_POINTS, (0.0, 0.999))
    v = rng.uniform(0.01, 3.0, N_POINTS)
    assert np.all(cone.margin(parametric_points(s, u, v)) < 0.0)
    # Random points: the SOC and the independent test classify alike.
    scale = np.linalg.norm(s.apex - s.camera.position)
    X = s.apex + rng.normal(0.0, scale, (5000, 3))
    u, v = inverse_parametric(s, X)
    independent = (v <= 0) & (np.linalg.norm(u, axis=1) <= 1.0)
    m = cone.margin(X)
    clear = np.abs(m) > margin_tol(s)
    np.testing.assert_array_equal((m >= 0)[clear], independent[clear])


def test_nearest_axis_point_is_the_projection_clipped_to_the_host_nappe(rng):
    s = random_scenario(rng)
    cone = make_cone(s)
    d = cone.axis
    behind = s.apex - 0.7 * d + 3.0 * np.cross(d, [1.0, 0, 0])  # projects to v = −0.7
    np.testing.assert_allclose(cone.nearest_axis_point(behind), s.apex - 0.7 * d, rtol=1e-12)
    ahead = s.apex + 0.2 * d  # projects to v = +0.2, clipped to the apex
    np.testing.assert_allclose(cone.nearest_axis_point(ahead), s.apex, atol=1e-12)
