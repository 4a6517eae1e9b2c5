"""The cone policy's judgements of a frame's regions (conic_planner.sim.view),
against geometry written here: points built from eq. (7)'s parameters, rays from
the host through the threat, and frames painted by hand."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from conic_planner import GeometryError, Planner
from conic_planner.fixtures.scenarios import random_scenario
from conic_planner.sim.frames import camera_at
from conic_planner.sim.view import (
    OCCLUSION_MARGIN,
    SAME_REGION,
    apparent_radius,
    occluded,
    same_region,
    still_bright,
    time_to_view,
)


def view(host, threat, radius=1.5, frame=None):
    host, threat = np.asarray(host, float), np.asarray(threat, float)
    return SimpleNamespace(
        camera=camera_at(host, threat),
        frame=frame,
        host_position=host,
        threat_position=threat,
        threat_radius=radius,
    )


def test_same_region_is_the_world_ellipse_grown_by_its_margin(rng):
    """A background point p0 + M u (eq. (7) at v = 1) is the region's exactly when
    ‖u‖ ≤ SAME_REGION."""
    for _ in range(20):
        s = random_scenario(rng)
        (cone,) = Planner(s.camera, s.background_range).cones(
            s.ellipses, s.threat, s.threat_velocity, s.dt
        )
        plan = SimpleNamespace(cone=cone)
        for _ in range(10):
            u = rng.normal(size=2)
            u *= rng.uniform(0.0, 2.0 * SAME_REGION) / np.linalg.norm(u)
            if abs(np.linalg.norm(u) - SAME_REGION) < 1e-9:
                continue
            point = cone.center + cone.directrix @ u
            assert same_region(plan, point) == (np.linalg.norm(u) <= SAME_REGION)


def test_a_point_on_the_ray_through_the_threat_is_occluded(rng):
    """Points on the ray from the host through the threat are behind its disc; a
    point whose image lies just outside the disc and its margin is not."""
    for _ in range(20):
        host = rng.uniform(-20, 20, 3)
        threat = host + np.array([0.0, 0.0, 1.0]) * rng.uniform(30, 200) + rng.normal(0, 5, 3)
        obs = view(host, threat)
        ray = (threat - host) / np.linalg.norm(threat - host)
        behind = threat + rng.uniform(100, 1000) * ray
        assert occluded(behind, obs)
        # Beside it: offset along the image's x axis by the disc, its margin and 1 px.
        cam = obs.camera
        reach = apparent_radius(obs) + OCCLUSION_MARGIN + 1.0
        depth = float(cam.depth(behind))
        beside = behind + cam.R[0] * reach * depth / (cam.f * cam.sx)
        assert not occluded(beside, obs)
        assert apparent_radius(obs) == pytest.approx(
            200.0 * 1.5 / np.linalg.norm(threat - host), rel=1e-12
        )
    assert not occluded(behind, view(host, threat, radius=0.0))  # size unknown


def test_still_bright_reads_the_frame_where_the_point_is_seen():
    host, threat = np.zeros(3), np.array([0.0, 0.0, 50.0])
    frame = np.full((256, 256), 10, np.uint8)
    frame[100:140, 60:90] = 200  # a bright patch, rows 100-139, columns 60-89
    obs = view(host, threat, frame=frame)
    cam = obs.camera

    def at(px, py, depth=1000.0):
        return cam.backproject(np.array([px, py], float), depth)

    assert still_bright(at(75, 120), obs, 128)
    assert not still_bright(at(75, 120), obs, 250)  # the level decides
    assert not still_bright(at(150, 120), obs, 128)  # dark sky
    assert not still_bright(at(300, 120), obs, 128)  # outside the frame
    assert not still_bright(at(75, 120), view(host, threat), 128)  # no frame


def test_time_to_view_is_the_hosts_distance_from_the_plans_line_of_sight(rng):
    for _ in range(20):
        threat = rng.uniform(-10, 10, 3) + np.array([0.0, 0.0, 60.0])
        background = threat + rng.normal(0, 1, 3) * 20 + np.array([0.0, 0.0, 900.0])
        d = (background - threat) / np.linalg.norm(background - threat)
        off = np.cross(d, rng.normal(size=3))
        off *= rng.uniform(0, 30) / np.linalg.norm(off)
        host = threat - rng.uniform(20, 80) * d + off  # off the line by `off`
        goal = host + np.array([5.0, -3.0, 1.0])
        plan = SimpleNamespace(background_point=background, position=goal)
        obs = view(host, threat)
        assert time_to_view(plan, obs, 8.0) == pytest.approx(np.max(np.abs(off)) / 8.0, abs=1e-9)
        assert time_to_view(plan, obs, 8.0, line_of_sight=False) == pytest.approx(5.0 / 8.0)


def test_a_horizon_plan_is_judged_on_its_last_steps_region(rng):
    """A HorizonPlan's region is its last cone's: region_point is that region's
    centre p0, which same_region takes as the region's own."""
    from conic_planner.sim.view import region_point

    checked = 0
    while checked < 10:
        s = random_scenario(rng)
        planner = Planner(s.camera, s.background_range)
        try:
            result = planner.plan_horizon(
                s.ellipses, s.threat, s.threat_velocity, s.dt, 4, 8.0, host=s.host
            )
        except GeometryError:  # the threat leaves the camera's depth range within 4 steps
            continue
        checked += 1
        plan = result.plans[0]
        assert np.array_equal(region_point(plan), plan.cones[-1].center)
        assert same_region(plan, region_point(plan))
        far = plan.cones[-1].center + plan.cones[-1].directrix @ np.array([2.0 * SAME_REGION, 0])
        assert not same_region(plan, far)
        cone_plan = planner.plan(*s.plan_args()).cones[0]
        if cone_plan.found:
            assert np.array_equal(region_point(cone_plan), cone_plan.background_point)
