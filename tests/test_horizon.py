"""plan_horizon against an independently written SOCP (the formulas of the module docstring in
cvxpy), against plan() for one step, its limits, and the references a plan gives
the MPC (ConePlan.reference, HorizonPlan.reference) against ray casting."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from reference import written_horizon_problem

from conic_planner import InputError, Planner
from conic_planner.fixtures.scenarios import random_scenario
from conic_planner.planning.horizon import DEFAULT_ENTRY_WEIGHT


def independent(planner, cones, host, threat, vt, dt, max_speed):
    """The horizon problem written from the formulas of the module docstring, with the cones'
    H, n and apexes: (objective, positions)."""
    w, refs, N = planner.weights, planner.refs, len(cones)
    X = cp.Variable((N, 3))
    s = cp.Variable(N)
    speed = np.linalg.norm(np.cross(cones[0].normal, vt))
    lam = cones[0].background_range
    cons, total = [s >= 0], 0
    for k, c in enumerate(cones):
        prev = host if k == 0 else X[k - 1]
        move = cp.norm(X[k] - prev)
        y = X[k] - c.apex
        cons += [move <= max_speed * dt, cp.norm(c.soc_matrix @ y) <= -(c.normal @ y) + s[k]]
        cons += [c.normal @ y <= -planner.min_standoff]
        # J_robust = −|v|√(ab) with v = nᵀy / D ≤ 0 here.
        robust = (refs.r_ref + c.equivalent_radius * (c.normal @ y) / c.plane_distance) / refs.r_ref
        total += w.proximity * move / refs.d_ref + w.robustness * robust
        total += w.visibility * (refs.I_ref - c.intensity) / refs.I_ref
        if w.rate * speed > 0:
            current = threat + k * dt * vt  # Xt + (k−1)ΔT vt for step k = 1..N
            total += w.rate * speed / refs.v_ref * cp.inv_pos(1 - cp.norm(X[k] - current) / lam)
    objective = total / N + DEFAULT_ENTRY_WEIGHT / refs.d_ref * cp.sum(s)
    problem = cp.Problem(cp.Minimize(objective), cons)
    problem.solve(solver="CLARABEL")
    return problem.value, X.value


@pytest.mark.parametrize("seed", range(12))
def test_horizon_equals_an_independent_socp(seed):
    rng = np.random.default_rng(2000 + seed)
    s = random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
    steps, dt = int(rng.integers(2, 12)), float(rng.uniform(0.1, 1.0))
    max_speed = float(rng.uniform(2, 15))
    result = planner.plan_horizon(
        s.ellipses, s.threat, s.threat_velocity, dt, steps, max_speed, host=s.host
    )
    for plan in result.plans:
        assert plan.status == "optimal", plan.message
        value, _ = independent(
            planner, plan.cones, s.host, s.threat, s.threat_velocity, dt, max_speed
        )
        # Two Clarabel solves of two formulations, each to a 1e-8 relative gap on
        # an objective whose terms reach 100 (the slack's price per d_ref) while
        # they cancel to O(1): J agrees to 1e-6.
        assert plan.cost == pytest.approx(value, rel=1e-6, abs=1e-6)
        # Limits recomputed from the positions: Clarabel meets them to 1e-8 of the
        # problem's length scale (up to ~100 m here), so to 1e-6 m.
        path = np.vstack([s.host, plan.positions])
        moves = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert np.all(moves <= max_speed * dt + 1e-6 * (1 + np.linalg.norm(s.host - s.threat)))
        for c, p in zip(plan.cones, plan.positions, strict=True):
            assert float(c.normal @ (c.apex - p)) >= planner.min_standoff - 1e-6
        # entry_step: the first position inside its cone; all later ones stay inside
        # (the slack is dearer than any other term).
        inside = [
            c.margin(p) >= -1e-6 * (1 + np.linalg.norm(p - c.apex))
            for c, p in zip(plan.cones, plan.positions, strict=True)
        ]
        if plan.entry_step is not None:
            assert inside[plan.entry_step - 1] and not any(inside[: plan.entry_step - 1])


@pytest.mark.parametrize("seed", range(10))
def test_one_step_with_a_loose_speed_limit_is_plan(seed):
    rng = np.random.default_rng(2100 + seed)
    s = random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
    dt = max(s.dt, 0.05)
    one = planner.plan(s.ellipses, s.host, s.threat, s.threat_velocity, dt)
    horizon = planner.plan_horizon(s.ellipses, s.threat, s.threat_velocity, dt, 1, 1e5, host=s.host)
    for a, b in zip(one.cones, horizon.plans, strict=True):
        if a.inside or not a.found:
            continue  # §III.E's axis rule is not a minimiser; unbounded cones differ
        assert b.found and b.entry_step == 1
        # The horizon objective's scale is set by the slack's price (100 per
        # d_ref, ~10³ of the other coefficients), so Clarabel's relative 1e-8
        # stands for ~1e-6 of J there.
        assert b.cost == pytest.approx(a.cost, abs=1e-6 * (1 + abs(a.cost)))
        scale = 1 + np.linalg.norm(a.position - a.cone.apex)
        np.testing.assert_allclose(b.positions[0], a.position, atol=1e-3 * scale)


# -- the planner's options over a horizon --------------------------------------------


def _options_planner(s, kind):
    from conic_planner import FlightCost

    kw = {}
    if "cross" in kind:
        kw["robustness"] = "cross_section"
    if "flight" in kind:
        kw["flight_cost"] = FlightCost(0.8, 3.0, 0.5)
    return Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2), **kw)


@pytest.mark.parametrize("kind", ["cross", "flight", "cross_flight"])
@pytest.mark.parametrize("seed", range(3))
def test_one_step_horizon_under_options_is_plan(kind, seed):
    """N = 1 with a loose speed limit is plan() under the same options."""
    rng = np.random.default_rng(2200 + seed)
    s = random_scenario(rng, n_ellipses=2)
    planner = _options_planner(s, kind)
    dt = max(s.dt, 0.05)
    one = planner.plan(s.ellipses, s.host, s.threat, s.threat_velocity, dt)
    horizon = planner.plan_horizon(s.ellipses, s.threat, s.threat_velocity, dt, 1, 1e5, host=s.host)
    compared = 0
    for a, b in zip(one.cones, horizon.plans, strict=True):
        if a.inside or not a.found:
            continue
        assert b.found and b.entry_step == 1
        # As above: J to ~1e-6 (cvxpy's Clarabel call at its default 1e-8 gap).
        assert b.cost == pytest.approx(a.cost, abs=1e-6 * (1 + abs(a.cost)))
        compared += 1
    assert compared >= 1


def test_flight_cost_prices_each_horizon_move():
    """Every step's move is priced by the flight cost: the NumPy cost of the plan
    recomputed here from FlightCost.distance matches the reported cost."""
    from conic_planner import FlightCost

    rng = np.random.default_rng(2300)
    s = random_scenario(rng)
    fc = FlightCost(0.8, 3.0, 0.5)
    planner = Planner(s.camera, s.background_range, (0.6, 0.2, 0.0, 0.2), flight_cost=fc)
    dt, steps = 0.5, 6
    plan = planner.plan_horizon(
        s.ellipses, s.threat, s.threat_velocity, dt, steps, 8.0, host=s.host
    )
    p = plan.plans[0]
    assert p.found
    refs, w = planner.refs, planner.weights
    path = np.vstack([s.host, p.positions])
    total = 0.0
    for k, c in enumerate(p.cones):
        move = fc.distance(path[k + 1] - path[k])
        v = float(c.normal @ (path[k + 1] - c.apex)) / c.plane_distance
        total += w.proximity * move / refs.d_ref
        total += w.robustness * (refs.r_ref + c.equivalent_radius * v) / refs.r_ref
        total += w.visibility * (refs.I_ref - c.intensity) / refs.I_ref
    total = total / steps + DEFAULT_ENTRY_WEIGHT / refs.d_ref * float(np.sum(p.slacks))
    assert p.cost == pytest.approx(total, rel=1e-9)
    assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) <= 8.0 * dt * (1 + 1e-6))


def test_robust_horizon_positions_after_entry_keep_every_sampled_apex():
    from conic_planner import ApexUncertainty

    rng = np.random.default_rng(2400)
    done = 0
    while done < 3:
        s = random_scenario(rng)
        depth = float(s.camera.optical_axis @ (s.threat - s.camera.position))
        cov = (0.01 * depth) ** 2 * np.eye(3)
        planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
        dt, steps = 0.5, 5
        result = planner.plan_horizon(
            s.ellipses,
            s.threat,
            s.threat_velocity,
            dt,
            steps,
            30.0,
            host=s.host,
            threat_covariance=cov,
        )
        p = result.plans[0]
        if not p.found or p.entry_step is None:
            continue
        offsets = ApexUncertainty(cov).sample(rng, 300)
        n = s.camera.R[2]
        for c, X in zip(p.cones[p.entry_step - 1 :], p.positions[p.entry_step - 1 :], strict=True):
            for e in offsets:
                apex = c.apex + e
                # Ray casting through the displaced apex onto the plane.
                t = (s.background_range - n @ (X - s.camera.position)) / (n @ (apex - X))
                P = X + t * (apex - X)
                u, _ = c.coordinates(P)  # on the plane: v = 1, u its ellipse coordinates
                assert np.linalg.norm(u) <= 1.0 + 1e-9
        done += 1


@pytest.mark.parametrize("kind", ["robust", "cross", "flight", "robust_cross_flight"])
@pytest.mark.parametrize("seed", range(3))
def test_horizon_under_options_equals_its_cvxpy_form(kind, seed):
    """plan_horizon under options solves its own standard form in Clarabel; the
    model written again in cvxpy from the formulas (tests/reference.py) and solved by
    cvxpy and Clarabel gives the same objective, and positions of the same cost."""
    from conic_planner import GeometryError
    from conic_planner.model.options import ExtendedOptions
    from conic_planner.model.uncertainty import ApexUncertainty

    rng = np.random.default_rng(2600 + seed)
    done = 0
    while done < 1:
        s = random_scenario(rng, n_ellipses=2)
        planner = _options_planner(s, kind)
        dt, steps, max_speed = 0.5, int(rng.integers(2, 7)), float(rng.uniform(4, 15))
        cov = None
        if "robust" in kind:
            depth = float(s.camera.optical_axis @ (s.threat - s.camera.position))
            cov = (0.01 * depth) ** 2 * np.diag(rng.uniform(0.5, 2.0, 3))
        try:
            result = planner.plan_horizon(
                s.ellipses,
                s.threat,
                s.threat_velocity,
                dt,
                steps,
                max_speed,
                host=s.host,
                threat_covariance=cov,
            )
        except GeometryError:  # the threat leaves the view within the horizon
            continue
        unc = ApexUncertainty(cov) if cov is not None else None
        options = ExtendedOptions(planner.robustness, planner.flight_cost, unc)
        for plan in result.plans:
            if not plan.cones:
                continue
            problem = written_horizon_problem(
                plan.cones,
                s.host,
                s.threat,
                s.threat_velocity,
                dt,
                max_speed * dt,
                plan.cones[0].background_range,
                planner.weights,
                planner.refs,
                planner.min_standoff,
                DEFAULT_ENTRY_WEIGHT,
                options,
            )[0]
            problem.solve(solver=cp.CLARABEL)
            if problem.status != "optimal":
                assert plan.status != "optimal"
                continue
            assert plan.status == "optimal", plan.message
            # As test_horizon_equals_an_independent_socp: two formulations, each to
            # a 1e-8 relative gap on an objective whose slack terms reach 100 per
            # d_ref: J to 1e-6. The reported cost is NumPy's at the positions.
            assert plan.cost == pytest.approx(problem.value, rel=1e-6, abs=1e-6)
            path = np.vstack([s.host, plan.positions])
            moves = np.linalg.norm(np.diff(path, axis=0), axis=1)
            assert np.all(moves <= max_speed * dt + 1e-6 * (1 + np.linalg.norm(s.host - s.threat)))
            done += 1


def test_per_region_ranges_over_a_horizon_equal_single_range_planners():
    rng = np.random.default_rng(2500)
    s = random_scenario(rng, n_ellipses=2)
    lams = [s.background_range, 1.3 * s.background_range]
    planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
    got = planner.plan_horizon(
        s.ellipses, s.threat, s.threat_velocity, 0.5, 4, 10.0, host=s.host, background_ranges=lams
    )
    for i, lam in enumerate(lams):
        alone = Planner(s.camera, lam, (0.4, 0.2, 0.2, 0.2)).plan_horizon(
            [s.ellipses[i]], s.threat, s.threat_velocity, 0.5, 4, 10.0, host=s.host
        )
        a, b = got.plans[i], alone.plans[0]
        assert a.status == b.status
        if b.found:
            # Two Clarabel solvers with their own scaling history, each to a 1e-8
            # relative gap on an objective whose slack terms reach 100 per d_ref (as
            # in test_horizon_equals_an_independent_socp): J to 1e-6 relative.
            assert a.cost == pytest.approx(b.cost, rel=1e-6, abs=1e-6)
            assert a.cones[0].background_range == lam


def test_a_far_host_keeps_its_speed_limit_exactly():
    # Hosts up to kilometres from their cones: the standard form's length scale is
    # then the host's distance, and Clarabel's 10⁻⁸ of it exceeded the limit of a
    # 0.2 m step by up to 10⁻³ of the step. Every move now keeps the limit (float
    # rounding aside: 10⁻¹² of the step), and the stand-off holds.
    from conic_planner.fixtures import scenarios

    planned = 0
    for seed in range(120):
        rng = np.random.default_rng(7000 + seed)
        s = scenarios.random_scenario(rng)
        host = s.camera.position + rng.normal(0, rng.choice([50.0, 500.0, 3000.0]), 3)
        dt = float(rng.choice([0.1, 0.5, 1.0]))
        vmax = float(rng.choice([2.0, 8.0, 30.0]))
        planner = Planner(s.camera, s.background_range)
        try:
            result = planner.plan_horizon(
                s.ellipses, s.threat, s.threat_velocity, dt, 20, vmax, host=host
            )
        except InputError:  # the threat leaves the view within 20 steps
            continue
        for plan in result.plans:
            assert plan.status != "inaccurate", plan.message
            if not plan.found:
                continue
            planned += 1
            moves = np.linalg.norm(np.diff(np.vstack([host, plan.positions]), axis=0), axis=1)
            assert np.all(moves <= vmax * dt * (1 + 1e-12))
            for cone, X in zip(plan.cones, plan.positions, strict=True):
                assert cone.normal @ (X - cone.apex) <= -planner.min_standoff * (1 - 1e-9)
    assert planned >= 40


def test_nearest_point_of_a_ball_and_a_half_space_against_cvxpy(rng):

    from conic_planner.planning.horizon import nearest_in_ball_and_halfspace

    for _ in range(60):
        X, centre = rng.normal(0, 3, 3), rng.normal(0, 1, 3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        radius, offset = rng.uniform(0.5, 2.0), float(n @ centre) + rng.uniform(-1.5, 1.0)
        Y = cp.Variable(3)
        problem = cp.Problem(
            cp.Minimize(cp.norm(Y - X)), [cp.norm(Y - centre) <= radius, n @ Y <= offset]
        )
        problem.solve(solver="CLARABEL")
        got = nearest_in_ball_and_halfspace(X, centre, radius, n, offset)
        if problem.status == "infeasible":
            assert got is None
            continue
        # cvxpy's point is optimal to Clarabel's 10⁻⁸ gaps: its distance, not its
        # position, is compared at that tolerance.
        assert got is not None
        assert np.linalg.norm(got - centre) <= radius * (1 + 1e-12)
        assert n @ got <= offset + 1e-12
        assert np.linalg.norm(got - X) == pytest.approx(problem.value, rel=1e-6, abs=1e-7)


def test_check_horizon_limits_takes_the_package_limits():
    from conic_planner.planning.horizon import check_horizon_limits
    from conic_planner.validation import MAX_HORIZON_STEPS, MAX_HOST_SPEED

    assert check_horizon_limits(0.5, 3, 4.0, None) == (0.5, 3, 4.0, DEFAULT_ENTRY_WEIGHT)
    assert check_horizon_limits(0.5, MAX_HORIZON_STEPS, MAX_HOST_SPEED, 7.0)[1:] == (
        MAX_HORIZON_STEPS,
        MAX_HOST_SPEED,
        7.0,
    )
    with pytest.raises(InputError, match="steps must be at most"):
        check_horizon_limits(0.5, MAX_HORIZON_STEPS + 1, 4.0, None)
    with pytest.raises(InputError, match="max_speed"):
        check_horizon_limits(0.5, 3, MAX_HOST_SPEED * 2, None)
    with pytest.raises(InputError, match="entry_weight"):
        check_horizon_limits(0.5, 3, 4.0, -1.0)


@pytest.mark.parametrize("seed", range(4))
def test_horizon_regions_put_step_k_apex_at_the_prediction(seed):
    """Each region's k-th cone has its apex at Xt + k ΔT vt and is the cone
    Planner.cones builds for that prediction (an independent route to the same cone)."""
    from conic_planner.planning.horizon import horizon_regions

    rng = np.random.default_rng(seed)
    s = random_scenario(rng, n_ellipses=3)
    planner = Planner(s.camera, s.background_range)
    dt, steps = 0.4, 5
    velocity = np.asarray(s.threat_velocity, float)
    regions = horizon_regions(
        s.camera, s.ellipses, s.background_range, None, np.asarray(s.threat), velocity, dt, steps
    )
    assert len(regions) == len(s.ellipses)
    for k in range(1, steps + 1):
        expected = planner.cones(s.ellipses, s.threat, velocity, k * dt)
        for region, cone in zip(regions, expected, strict=True):
            np.testing.assert_allclose(region[k - 1].apex, s.threat + k * dt * velocity, atol=1e-12)
            np.testing.assert_allclose(region[k - 1].soc_matrix, cone.soc_matrix, rtol=1e-12)
