"""The planner's scalar kernels against NumPy and the cone's own methods."""

from __future__ import annotations

import numpy as np

from conic_planner import Planner
from conic_planner.fixtures import scenarios
from conic_planner.geometry.cone import point_margin
from conic_planner.geometry.kernels import axis_parameter, cross_speed, dot3, norm3, soc_margin


def test_cross_speed_is_the_transverse_speed(rng):
    for _ in range(200):
        axis, v = rng.normal(size=3) * rng.uniform(0.1, 10), rng.normal(size=3) * 5
        expected = np.linalg.norm(np.cross(axis, v)) / np.linalg.norm(axis)
        assert np.isclose(cross_speed(axis, v), expected, rtol=1e-13)  # rounding only


def test_soc_margin_and_axis_parameter_against_the_cone(rng):
    for _ in range(50):
        s = scenarios.random_scenario(rng)
        planner = Planner(s.camera, s.background_range)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        H = cone.soc_matrix.ravel().tolist()
        for X in cone.apex + rng.normal(0, 50, (10, 3)):
            Y = X - cone.apex
            np.testing.assert_allclose(
                soc_margin(H, cone.normal, Y), cone.margin(X), rtol=1e-12, atol=1e-9
            )
            # The axis ray X̂t + v d: v of the nearest point, capped at v_max.
            d = cone.axis
            v = float(d @ Y / (d @ d))
            assert np.isclose(axis_parameter(d, Y, 0.0), min(0.0, v), rtol=1e-13, atol=0)


def test_point_margin_is_the_cones_margin(rng):
    """point_margin (the planner's float path, through kernel_data) against
    EllipticCone.margin in NumPy; both sum three products, so to round-off of the
    larger of the point's distance and the margin."""
    for _ in range(30):
        s = scenarios.random_scenario(rng)
        planner = Planner(s.camera, s.background_range)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        for X in cone.apex + rng.normal(0, 80, (10, 3)):
            reach = float(np.linalg.norm(X - cone.apex))
            want = float(cone.margin(X))
            assert abs(point_margin(cone, X.tolist()) - want) <= 1e-12 * (reach + abs(want))
        assert point_margin(cone, cone.apex.tolist()) == 0.0


def test_dot3_and_norm3_sum_in_numpys_order(rng):
    """Bit for bit NumPy's dot and norm of 3-vectors (the cost terms of the options
    path must not move by an ulp from the NumPy evaluation the NLP baselines use)."""
    for _ in range(2000):
        u, v = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3), rng.normal(size=3)
        assert dot3(u.tolist(), v.tolist()) == float(u @ v)
        assert norm3(u.tolist()) == float(np.linalg.norm(u))
