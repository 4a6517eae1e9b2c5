"""A cone plan as a moving reference: its background point held behind the
threat, re-anchored on a newer estimate, checked by ray casting."""

from __future__ import annotations

import numpy as np
import pytest
from reference import ray_hits_plane

from conic_planner import InputError, Planner, paper
from conic_planner.fixtures.scenarios import random_scenario


def test_cone_plan_reference_keeps_the_background_point():
    ex = paper.EXAMPLES[4]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    vt = np.array(ex.threat_velocity, float)
    plan = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, vt, ex.dt).best
    times = np.array([0.0, 0.3, ex.dt, 2.5, 7.0])
    pos, vel = plan.reference(times)
    np.testing.assert_allclose(pos[2], plan.position, atol=1e-9)  # t = ΔT: the plan
    behind = [
        ray_hits_plane(paper.CAMERA, 1000.0, p, paper.THREAT + t * vt)
        for p, t in zip(pos, times, strict=True)
    ]
    np.testing.assert_allclose(behind, np.tile(behind[2], (len(times), 1)), atol=1e-6)
    # The velocity is the derivative of the position (finite differences).
    h = 1e-4
    num = (plan.reference(times + h)[0] - plan.reference(times)[0]) / h
    np.testing.assert_allclose(vel, num, atol=1e-6)


@pytest.mark.parametrize("seed", range(6))
def test_reanchored_reference_holds_the_background_point_behind_a_new_estimate(seed):
    """ConePlan.reference(times, threat, threat_velocity): the line of sight from the
    reference through the *new* estimate's apex meets the background plane at the
    plan's background point, which is where the line from the planned position
    through X̂t meets it (ray casting, independent of eq. (7)'s inversion)."""
    rng = np.random.default_rng(300 + seed)
    s = random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range)
    dt = 1.0
    plan = planner.plan(s.ellipses, s.host, s.threat, s.threat_velocity, dt).best
    if plan is None:
        pytest.skip("no usable cone in this scenario")
    predicted = s.threat + dt * s.threat_velocity
    bp = ray_hits_plane(s.camera, s.background_range, plan.position, predicted)
    np.testing.assert_allclose(plan.background_point, bp, atol=1e-6 * np.linalg.norm(bp))
    # The plan's own estimate gives the plan's own reference.
    times = np.array([0.0, 0.4, 1.0, 3.0])
    same = plan.reference(times, plan.threat, plan.threat_velocity)
    np.testing.assert_allclose(same[0], plan.reference(times)[0], atol=1e-9)
    np.testing.assert_allclose(same[1], plan.reference(times)[1], atol=1e-12)
    # A newer estimate, a few metres off and turning.
    threat = s.threat + rng.normal(0.0, 3.0, 3)
    vt = s.threat_velocity + rng.normal(0.0, 2.0, 3)
    pos, vel = plan.reference(times, threat, vt)
    for p, t in zip(pos, times, strict=True):
        hit = ray_hits_plane(s.camera, s.background_range, p, threat + t * vt)
        np.testing.assert_allclose(hit, bp, atol=1e-6 * np.linalg.norm(bp))
    h = 1e-4
    num = (plan.reference(times + h, threat, vt)[0] - pos) / h
    np.testing.assert_allclose(vel, num, atol=1e-6)


def test_reanchored_reference_rejects_half_an_estimate():
    ex = paper.EXAMPLES[4]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    plan = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt).best
    with pytest.raises(InputError, match="give both threat and threat_velocity"):
        plan.reference([0.0], threat=paper.THREAT)
    with pytest.raises(InputError, match="threat must"):
        plan.reference([0.0], [0.0, np.nan, 50.0], [0.0, 0.0, 1.0])
    with pytest.raises(InputError, match="threat_velocity must"):
        plan.reference([0.0], paper.THREAT, [0.0, 1.0])


def test_the_transit_stays_on_the_line_of_sight_and_ends_at_the_plan():
    # Random lines, hosts behind the threat, plans nearer and farther along the
    # line: every reference point is collinear with the moving apex and the
    # background point (the ray from it through the apex meets x_ell: a threat
    # there is seen in front of x_ell), the coordinate starts at the host's
    # projection, moves at the given speed and stops at v*; ṙ is r's derivative
    # (central differences, to 1e-6 of the speeds).
    from conic_planner.planning.reference import transit_reference

    rng = np.random.default_rng(31)
    for _ in range(50):
        threat = rng.normal(0, 50, 3)
        velocity = rng.normal(0, 3, 3)
        x_ell = threat + rng.normal(0, 1, 3) * 1000.0
        d0 = x_ell - threat
        length = np.linalg.norm(d0)
        w_h = -rng.uniform(0.02, 0.3)
        host = threat + w_h * d0 + rng.normal(0, 5, 3)
        w_h = float((host - threat) @ d0) / length**2
        v = w_h + rng.choice([-1, 1]) * rng.uniform(0.01, 0.2)
        speed = rng.uniform(2, 10)
        t = np.linspace(0, 20, 401)
        pos, vel = transit_reference(x_ell, v, threat, velocity, t, host, speed)
        apex = threat + t[:, None] * velocity
        to_point = x_ell - apex
        w = np.einsum("ij,ij->i", pos - apex, to_point) / np.einsum("ij,ij->i", to_point, to_point)
        off_line = np.linalg.norm(pos - apex - w[:, None] * to_point, axis=1)
        assert off_line.max() <= 1e-9 * length
        assert w[0] == pytest.approx(w_h, abs=1e-12)
        travelled = np.minimum(abs(v - w_h), speed * t / length)
        np.testing.assert_allclose(np.abs(w - w_h), travelled, atol=1e-12)
        assert w[-1] == pytest.approx(v) or speed * 20 < abs(v - w_h) * length
        h = 1e-6
        plus, _ = transit_reference(x_ell, v, threat, velocity, t + h, host, speed)
        minus, _ = transit_reference(x_ell, v, threat, velocity, np.abs(t - h), host, speed)
        smooth = np.abs(np.abs(w - w_h) - abs(v - w_h)) > 1e-4  # off the stop
        fd = (plus - minus) / (2 * h)
        np.testing.assert_allclose(vel[1:][smooth[1:]], fd[1:][smooth[1:]], atol=1e-5 * speed)


def test_a_host_past_the_threat_keeps_the_straight_reference():
    from conic_planner.planning.reference import transit_reference

    threat, x_ell = np.zeros(3), np.array([0.0, 0.0, 1000.0])
    for host in ([0.0, 0.0, 3.0], [0.0, 0.0, -4.0], [10.0, 0.0, 1.0]):
        got = transit_reference(
            x_ell, -0.05, threat, np.zeros(3), np.ones(3), np.array(host), 5.0, 5.0
        )
        assert got is None
    assert (
        transit_reference(
            x_ell, -0.05, threat, np.zeros(3), np.ones(3), np.array([0, 0, -6.0]), 5.0, 5.0
        )
        is not None
    )
