"""The cross-section clearance: a certified disc in the cone's cross-section, checked
by ray casting."""

from __future__ import annotations

import numpy as np
import pytest
from reference import (
    in_cone_of_apex,
    world_ellipse,
)

from conic_planner import (
    Planner,
    scenarios,
)
from conic_planner.geometry.cone import ConeGeometry


def test_clearance_is_a_certified_disc_in_the_cross_section(rng):
    """No sampled point of the cross-section disc of radius c(X) about X leaves the
    cone (ray casting), on random poses; c = |v|·b on the axis and 0 on the surface."""
    for _ in range(20):
        s = scenarios.random_scenario(rng)
        planner = Planner(s.camera, s.background_range, robustness="cross_section")
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        geom = ConeGeometry.of(cone)
        p0, M = world_ellipse(s.camera, s.background_range, s.ellipse)
        b = np.linalg.svd(M, compute_uv=False)[-1]
        n = s.camera.R[2]
        E1 = M[:, 0] / np.linalg.norm(M[:, 0])
        E2 = np.cross(n, E1)
        for _ in range(5):
            u = rng.uniform(-1, 1, 2)
            u *= rng.uniform(0, 0.98) / max(np.linalg.norm(u), 1e-9)
            v = -rng.uniform(0.05, 3.0)
            X = s.apex + v * (p0 + M @ u - s.apex)
            c = geom.b_min * cone.margin(X) / geom.D
            assert c == pytest.approx(b * (-v) * (1 - np.linalg.norm(u)), rel=1e-6)
            ang = rng.uniform(0, 2 * np.pi, 64)
            ring = X + (c * (1 - 1e-9)) * (np.outer(np.cos(ang), E1) + np.outer(np.sin(ang), E2))
            assert all(
                in_cone_of_apex(s.camera, s.background_range, s.ellipse, s.apex, x) for x in ring
            )
        X_axis = s.apex - 1.5 * (p0 - s.apex)
        assert geom.b_min * cone.margin(X_axis) / geom.D == pytest.approx(1.5 * b, rel=1e-9)
        X_surf = s.apex - 1.5 * (p0 + M @ np.array([1.0, 0.0]) - s.apex)
        assert abs(cone.margin(X_surf)) < 1e-7 * np.linalg.norm(X_surf - s.apex)
