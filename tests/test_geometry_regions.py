"""Per-region background depth: per-region λ_i against single-range planners, a
depth image's median, and regions without depth as statuses."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import WEIGHTS
from reference import ellipse_level

from conic_planner import (
    Planner,
    scenarios,
)


def test_per_region_ranges_equal_single_range_planners():
    rng = np.random.default_rng(3)
    for _ in range(10):
        s = scenarios.random_scenario(rng, n_ellipses=3)
        depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
        lams = [s.background_range * f for f in rng.uniform(0.6, 1.6, 3)]
        lams = [max(lam, 1.3 * depth) for lam in lams]
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        got = planner.plan(*s.plan_args(), background_ranges=lams)
        for i, lam in enumerate(lams):
            alone = Planner(s.camera, lam, WEIGHTS).plan(
                [s.ellipses[i]], s.host, s.threat, s.threat_velocity, s.dt
            )
            p, q = got.cones[i], alone.cones[0]
            assert p.index == i and p.status == q.status
            if q.found:
                # Each Planner's Clarabel solver keeps the data scaling of its first
                # set-up across updates, so the two agree to the solver's tolerance
                # (1e-8 relative gap), not bit for bit.
                # Where the optimum is flat the positions then differ by millimetres;
                # the position is checked as optimal for the single-λ problem instead.
                assert p.cost == pytest.approx(q.cost, abs=1e-7)
                single = Planner(s.camera, lam, WEIGHTS)
                J, _ = single.evaluate(p.position, q.cone, s.host, s.threat, s.threat_velocity)
                assert J == pytest.approx(q.cost, abs=1e-7)
                assert p.verified and p.cone.background_range == lam


def test_depth_image_gives_each_region_its_median_depth():
    rng = np.random.default_rng(8)
    s = scenarios.random_scenario(rng, n_ellipses=3)
    depth = rng.uniform(0.9, 1.1, (256, 256)) * s.background_range
    depth[:5, :5] = np.nan  # missing depths are skipped
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    got = planner.plan(*s.plan_args(), background_ranges=depth)
    jj, ii = np.mgrid[0:256, 0:256]
    for i, e in enumerate(s.ellipses):
        inside = ellipse_level(e, np.column_stack([ii.ravel(), jj.ravel()])).reshape(256, 256) <= 1
        vals = depth[inside]
        expected = np.median(vals[np.isfinite(vals)])
        assert got.cones[i].cone.background_range == pytest.approx(expected, rel=1e-12)


def test_region_without_depth_and_region_before_the_threat_are_statuses():
    rng = np.random.default_rng(9)
    s = scenarios.random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    depth_t = float(s.camera.optical_axis @ (s.apex - s.camera.position))
    got = planner.plan(*s.plan_args(), background_ranges=[0.5 * depth_t, s.background_range])
    assert got.cones[0].status == "infeasible" and got.cones[0].position is None
    assert "not beyond the threat" in got.cones[0].message
    assert got.cones[1].found
    img = np.full((256, 256), np.nan)
    got = planner.plan(*s.plan_args(), background_ranges=img)
    assert [c.status for c in got.cones] == ["no_background_range"] * 2
    assert got.status == "no_usable_cone"
