"""A horizon plan as a moving reference: the plan followed, then its last cone,
and every step's background point held behind a newer estimate."""

from __future__ import annotations

import numpy as np
import pytest
from reference import ray_hits_plane

from conic_planner import InputError, Planner
from conic_planner.fixtures.scenarios import random_scenario


def test_horizon_reference_follows_the_plan_then_its_cone():
    s, plan = _six_step_plan()
    knots = np.arange(7) * 0.5
    pos, _ = plan.reference(knots)
    np.testing.assert_allclose(pos, np.vstack([s.host, plan.positions]), atol=1e-12)
    mid, _ = plan.reference([0.25])
    np.testing.assert_allclose(mid[0], 0.5 * (s.host + plan.positions[0]), atol=1e-12)
    after, _ = plan.reference([3.0 + 1e-9, 4.0])
    np.testing.assert_allclose(after[0], plan.positions[-1], atol=1e-6)
    # elapsed shifts the clock: times then count from that moment after planning.
    shifted, _ = plan.reference([0.0, 0.7, 3.5], elapsed=0.8)
    np.testing.assert_allclose(shifted, plan.reference([0.8, 1.5, 4.3])[0], atol=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_reanchored_horizon_holds_each_steps_background_point_behind_a_new_estimate(seed):
    """HorizonPlan.reference(times, threat, threat_velocity, elapsed): each step's
    knot, seen through the *new* estimate's prediction for that step, lies in front
    of the background point the plan chose for that step, found by ray casting from
    the planned position through that step's planned apex (independent of eq. (7)'s
    inversion); beyond the horizon the last step's point is held. The plan's own
    estimate at elapsed 0 gives the plan itself."""
    from conic_planner import GeometryError

    rng = np.random.default_rng(700 + seed)
    dt, N = 0.5, 5
    for _ in range(20):  # a scenario whose threat stays in view over the horizon
        s = random_scenario(rng, n_ellipses=2)
        planner = Planner(s.camera, s.background_range)
        try:
            plan = planner.plan_horizon(
                s.ellipses, s.threat, s.threat_velocity, dt, N, 8.0, host=s.host
            ).best
        except GeometryError:
            continue
        if plan is not None:
            break
    else:
        pytest.fail("no random scenario with a horizon plan in 20 draws")
    lam = s.background_range
    apexes = [s.threat + (k + 1) * dt * s.threat_velocity for k in range(N)]
    points = [
        ray_hits_plane(s.camera, lam, x, a) for x, a in zip(plan.positions, apexes, strict=True)
    ]
    knots = np.arange(N + 1) * dt
    tail = np.array([N * dt + 0.7, N * dt + 2.0])
    same, same_v = plan.reference(np.r_[knots, tail], plan.threat, plan.threat_velocity)
    own, own_v = plan.reference(np.r_[knots, tail])
    np.testing.assert_allclose(same, own, atol=1e-8 * np.abs(own).max())
    np.testing.assert_allclose(same_v, own_v, atol=1e-8 * np.abs(own_v).max() + 1e-12)
    # A newer estimate 1.3 s after planning, a few metres off and turning.
    elapsed = 1.3
    threat = s.threat + elapsed * s.threat_velocity + rng.normal(0.0, 3.0, 3)
    vt = s.threat_velocity + rng.normal(0.0, 2.0, 3)
    ahead = knots[knots > elapsed]  # the knots still to come, from planning
    pos, _ = plan.reference(ahead - elapsed, threat, vt, elapsed)
    for p, t, k in zip(pos, ahead, np.rint(ahead / dt).astype(int), strict=True):
        hit = ray_hits_plane(s.camera, lam, p, threat + (t - elapsed) * vt)
        np.testing.assert_allclose(hit, points[k - 1], atol=1e-6 * np.linalg.norm(hit))
    beyond, beyond_v = plan.reference(tail - elapsed, threat, vt, elapsed)
    for p, t in zip(beyond, tail, strict=True):
        hit = ray_hits_plane(s.camera, lam, p, threat + (t - elapsed) * vt)
        np.testing.assert_allclose(hit, points[-1], atol=1e-6 * np.linalg.norm(hit))
    # Velocities: each segment's slope, and the held point's beyond the horizon.
    h = 1e-5
    num = (plan.reference(tail - elapsed + h, threat, vt, elapsed)[0] - beyond) / h
    np.testing.assert_allclose(beyond_v, num, atol=1e-4)
    mid = 0.5 * (ahead[0] + ahead[1]) - elapsed
    p0, v0 = plan.reference([mid], threat, vt, elapsed)
    np.testing.assert_allclose(v0[0], (pos[1] - pos[0]) / dt, atol=1e-9)
    np.testing.assert_allclose(p0[0], 0.5 * (pos[0] + pos[1]), atol=1e-9)


def test_reanchored_horizon_rejects_bad_estimates():
    s, plan = _six_step_plan()
    with pytest.raises(InputError, match="give both threat and threat_velocity"):
        plan.reference([0.0], threat=s.threat)
    with pytest.raises(InputError, match="threat_velocity must"):
        plan.reference([0.0], s.threat, [0.0, np.inf, 1.0])
    with pytest.raises(InputError, match="elapsed must be ≥ 0 s"):
        plan.reference([0.0], s.threat, s.threat_velocity, -1.0)
    with pytest.raises(InputError, match="elapsed must"):
        plan.reference([0.0], elapsed="soon")


def _six_step_plan():
    """A random scenario and its 6-step horizon plan (ΔT = 0.5 s, 8 m/s)."""
    s = random_scenario(np.random.default_rng(9), n_ellipses=1)
    planner = Planner(s.camera, s.background_range)
    return s, planner.plan_horizon(
        s.ellipses, s.threat, s.threat_velocity, 0.5, 6, 8.0, host=s.host
    ).best
