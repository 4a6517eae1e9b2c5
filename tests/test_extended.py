"""The options beyond the paper's model (conic_planner.planning.extended, FlightCost), each
checked against an independent evaluation: an SOCP written here from the
formulas with the cone parametrised as ``X = X̂t + v d + M w, ‖w‖ ≤ −v`` (the
world ellipse from tests/reference.py), sampled points of the parametric cone, and
ray casting through sampled apexes."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from reference import ellipse_A, ellipse_level, pixel_of_world_point, world_point_of_pixel

from conic_planner import (
    DEFAULT_MIN_STANDOFF,
    ApexUncertainty,
    FlightCost,
    InputError,
    Planner,
    References,
    paper,
    scenarios,
)
from conic_planner.geometry.cone import ConeGeometry
from conic_planner.model.uncertainty import chi2_quantile_3, robust_margin

WEIGHTS = (0.4, 0.3, 0.2, 0.1)


def world_ellipse(cam, lam, e):
    """(p0, M): the world ellipse of pixel ellipse e on the plane at depth λ."""
    A = ellipse_A(e)
    c = np.array([e.xc, e.yc])
    pts = world_point_of_pixel(cam, lam, np.array([c, c + A[:, 0], c + A[:, 1]]))
    return pts[0], np.column_stack([pts[1] - pts[0], pts[2] - pts[0]])


def in_cone_of_apex(cam, lam, e, apex, X):
    """Ray casting: whether the line of sight from X through ``apex`` meets the
    plane at depth λ inside e's world ellipse (X in front of the apex)."""
    n = cam.R[2]
    dX, da = (X - cam.position) @ n, (apex - cam.position) @ n
    if not dX < da:
        return False
    s = (lam - dX) / (da - dX)
    P = X + s * (apex - X)
    return ellipse_level(e, pixel_of_world_point(cam, P[None, :]))[0] <= 1.0


def reference_socp(s, e, lam, host, *, weights, robustness, flight=None, cov=None, conf=0.95):
    """The extended model written from the issue's formulas, in (v, w)."""
    cam, apex = s.camera, s.apex
    n = cam.R[2]
    p0, M = world_ellipse(cam, lam, e)
    d = p0 - apex
    D = float(n @ d)
    sv = np.linalg.svd(M, compute_uv=False)
    b_min, root_ab = sv[-1], np.sqrt(sv[0] * sv[1])
    v, w = cp.Variable(), cp.Variable(2)
    X = apex + v * d + M @ w
    cons = [cp.norm(w) <= -v, v * D <= -DEFAULT_MIN_STANDOFF]
    refs = References()
    move = X - host
    if flight is None:
        distance = cp.norm(move)
    else:
        up = np.asarray(flight.up)
        z = cp.Variable()
        cons += [z >= flight.climb * (up @ move), z >= -flight.descend * (up @ move)]
        distance = cp.norm(
            cp.hstack([flight.lateral * (move - (up @ move) * up), cp.reshape(z, (1,), order="C")])
        )
    if robustness == "cross_section":
        robust = (refs.r_ref - b_min * (-v - cp.norm(w))) / refs.r_ref
    else:
        robust = (refs.r_ref + v * root_ab) / refs.r_ref
    if cov is not None:
        # R = κ‖M⁺PΣ^½‖ + T κ√(nᵀΣn), T = (‖M⁺d_⊥‖ + 1)/D, ε = κ√(nᵀΣn)/D (README).
        kappa = np.sqrt(chi2_quantile_3(conf))
        P = np.eye(3) - np.outer(n, n)
        Mp = np.linalg.solve(M.T @ M, M.T)
        L = np.linalg.cholesky(cov)  # any square root: ‖M⁺PΣ^½‖₂ = ‖M⁺P L‖₂
        rho_n = kappa * np.sqrt(n @ cov @ n)
        T = (np.linalg.norm(Mp @ P @ d) + 1) / D
        R = kappa * np.linalg.norm(Mp @ P @ L, 2) + T * rho_n
        eps = rho_n / D
        cons.append(
            -v - cp.norm(w) >= R * (-v + 1 + eps) + R * eps * (1 + eps) * cp.inv_pos(-v - eps)
        )
    transverse = np.linalg.norm(np.cross(n, s.threat_velocity))
    cost = weights[0] * distance / refs.d_ref + weights[1] * robust
    if weights[2] * transverse > 0:
        r = cp.Variable()
        cons.append(cp.norm(X - s.threat) <= r)
        cost += weights[2] * transverse / refs.v_ref * cp.inv_pos(1 - r / lam)
    cost += weights[3] * (refs.I_ref - e.intensity) / refs.I_ref
    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL)
    return prob, X


def outside_scenarios(seed, count, **kw):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        s = scenarios.random_scenario(rng, **kw)
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        if cone.margin(s.host) < 0:
            out.append(s)
    return out


# -- item 1: cross-section robustness ------------------------------------------------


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


@pytest.mark.parametrize("option", ["cross_section", "flight", "both"])
def test_options_match_an_independent_socp(option):
    """Planner.plan under each option equals the SOCP written from the formulas
    (J to 1e-6: both solvers run to Clarabel's 1e-8 gap, J is O(1))."""
    flight = FlightCost(0.7, 2.5, 0.4, up=(0.1, -1.0, 0.2)) if option != "cross_section" else None
    robustness = "axial" if option == "flight" else "cross_section"
    for s in outside_scenarios(11, 12):
        planner = Planner(
            s.camera, s.background_range, WEIGHTS, robustness=robustness, flight_cost=flight
        )
        plan = planner.plan(*s.plan_args()).cones[0]
        prob, _ = reference_socp(
            s,
            s.ellipse,
            s.background_range,
            s.host,
            weights=WEIGHTS,
            robustness=robustness,
            flight=flight,
        )
        assert prob.status == "optimal"
        assert plan.status == "optimal" and plan.verified
        assert plan.cost == pytest.approx(prob.value, abs=1e-6)
        # The package's own cvxpy model agrees too.
        cone = plan.cone
        model = planner.model(cone, s.host, s.threat, s.threat_velocity)
        model.solve(solver=cp.CLARABEL)
        assert model.value == pytest.approx(prob.value, abs=1e-6)
        # The NumPy cost at the plan is the reported cost.
        J, _ = planner.evaluate(plan.position, cone, s.host, s.threat, s.threat_velocity)
        assert J == pytest.approx(plan.cost, rel=1e-12)


def test_isotropic_flight_cost_is_eq_9_exactly():
    """FlightCost(1, 1, 1) is the paper's model: the same plans as the default,
    Table 4's selections included."""
    for ex in paper.EXAMPLES:
        args = (ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
        a = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights).plan(*args)
        b = Planner(
            paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights, flight_cost=FlightCost()
        ).plan(*args)
        assert a.best_index == b.best_index
        for p, q in zip(a.cones, b.cones, strict=True):
            assert p.status == q.status
            if p.found:
                np.testing.assert_array_equal(p.position, q.position)


def test_flight_cost_distance_against_numpy(rng):
    for _ in range(200):
        lat, climb, desc = rng.uniform(0, 5, 3)
        up = rng.normal(size=3)
        fc = FlightCost(lat, climb, desc, up=up)
        delta = rng.normal(0, 10, 3)
        u = up / np.linalg.norm(up)
        vertical = delta @ u
        horiz = delta - vertical * u
        rise = climb * vertical if vertical > 0 else -desc * vertical
        assert fc.distance(delta) == pytest.approx(np.hypot(lat * np.linalg.norm(horiz), rise))
    assert FlightCost().distance([3.0, 4.0, 12.0]) == pytest.approx(13.0)


def test_flight_cost_makes_climbing_dearer():
    """A dearer climb never plans a higher position than the default (same cone)."""
    for s in outside_scenarios(5, 8):
        up = np.array([0.0, -1.0, 0.0])
        base = Planner(s.camera, s.background_range, WEIGHTS).plan(*s.plan_args()).cones[0]
        dear = (
            Planner(s.camera, s.background_range, WEIGHTS, flight_cost=FlightCost(climb=10.0))
            .plan(*s.plan_args())
            .cones[0]
        )
        rise_dear = max((dear.position - s.host) @ up, 0.0)
        assert rise_dear <= max((base.position - s.host) @ up, 0.0) + 1e-6


def test_host_inside_takes_the_nearest_axis_point_under_the_flight_cost(rng):
    """§III.E under a flight cost: the plan lies on the axis ray and no axis point
    past the stand-off is cheaper (dense sampling of the ray)."""
    fc = FlightCost(1.0, 4.0, 0.5)
    done = 0
    while done < 6:
        s = scenarios.random_scenario(rng)
        planner = Planner(s.camera, s.background_range, WEIGHTS, flight_cost=fc)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        host = cone.point([0.3, -0.2], -rng.uniform(0.1, 0.6))
        plan = planner.plan(s.ellipses, host, s.threat, s.threat_velocity, s.dt).cones[0]
        if plan.status == "outside_rate_domain":
            continue
        assert plan.method == "axis" and plan.found
        Y = plan.position - cone.apex
        assert np.linalg.norm(cone.soc_matrix @ Y) <= 1e-6 * np.linalg.norm(Y)
        d = cone.axis
        v_max = -planner.min_standoff / cone.plane_distance
        vs = np.linspace(v_max, 3 * min(-1.0, v_max), 20001)
        best = min(fc.distance(cone.apex + v * d - host) for v in vs)
        assert fc.distance(plan.position - host) <= best + 1e-6 * (1 + best)
        done += 1


# -- item 3: per-region background range ---------------------------------------------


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


# -- item 4: cones robust to the threat estimate -------------------------------------


def random_covariance(rng, scale):
    A = rng.normal(size=(3, 3))
    return scale**2 * (A @ A.T / 3 + 0.05 * np.eye(3))


@pytest.mark.parametrize("robustness", ["axial", "cross_section"])
def test_robust_plan_lies_in_the_cone_of_every_sampled_apex(rng, robustness):
    """≥ 1,000 apexes in the confidence ellipsoid (half on its surface): the plan
    is inside each one's cone by ray casting, on random poses and covariances."""
    checked = 0
    while checked < 8:
        s = scenarios.random_scenario(rng)
        depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
        cov = random_covariance(rng, rng.uniform(0.002, 0.03) * depth)
        planner = Planner(s.camera, s.background_range, WEIGHTS, robustness=robustness)
        plan = planner.plan(*s.plan_args(), threat_covariance=cov).cones[0]
        if not plan.found:
            assert plan.status == "infeasible" and plan.message
            continue
        assert plan.verified and plan.robust_margin >= 0.0
        offsets = ApexUncertainty(cov, 0.95).sample(rng, 1200)
        kappa2 = chi2_quantile_3(0.95)
        assert np.all(
            np.einsum("ni,ij,nj->n", offsets, np.linalg.inv(cov), offsets) <= kappa2 * (1 + 1e-9)
        )
        inside = [
            in_cone_of_apex(s.camera, s.background_range, s.ellipse, s.apex + e, plan.position)
            for e in offsets
        ]
        assert all(inside)
        checked += 1


def test_robust_plan_matches_an_independent_socp():
    for s in outside_scenarios(21, 8):
        depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
        cov = random_covariance(np.random.default_rng(int(depth)), 0.01 * depth)
        planner = Planner(s.camera, s.background_range, WEIGHTS, robustness="cross_section")
        plan = planner.plan(*s.plan_args(), threat_covariance=cov).cones[0]
        prob, _ = reference_socp(
            s,
            s.ellipse,
            s.background_range,
            s.host,
            weights=WEIGHTS,
            robustness="cross_section",
            cov=cov,
        )
        if prob.status == "infeasible":
            assert plan.status == "infeasible"
            continue
        assert plan.found
        # The package imposes R·(1 + 1e-6) (ROBUST_SAFETY): J moves by about 1e-6.
        assert plan.cost == pytest.approx(prob.value, abs=1e-5)
        # Planner.model() with the covariance is the same problem (exact R there).
        model = planner.model(plan.cone, s.host, s.threat, s.threat_velocity, threat_covariance=cov)
        model.solve(solver=cp.CLARABEL)
        assert model.value == pytest.approx(prob.value, abs=1e-6)


def test_robust_cone_too_small_for_the_uncertainty_is_infeasible():
    rng = np.random.default_rng(4)
    s = scenarios.random_scenario(rng)
    depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    for cov in (np.eye(3) * (0.3 * depth) ** 2, np.eye(3) * (2.0 * s.background_range) ** 2):
        plan = planner.plan(*s.plan_args(), threat_covariance=cov).cones[0]
        assert plan.status == "infeasible" and plan.position is None
        assert "confidence ellipsoid" in plan.message


def test_robust_margin_is_conservative_not_first_order(rng):
    """Where robust_margin ≥ 0 every sampled apex keeps the point (random points)."""
    s = scenarios.random_scenario(rng)
    planner = Planner(s.camera, s.background_range)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
    unc = ApexUncertainty(random_covariance(rng, 0.01 * depth))
    offsets = unc.sample(rng, 300)
    hits = 0
    for _ in range(400):
        X = cone.point(rng.uniform(-0.7, 0.7, 2), -rng.uniform(0.2, 4.0))
        if robust_margin(X, cone, unc) >= 0:
            hits += 1
            assert all(
                in_cone_of_apex(s.camera, s.background_range, s.ellipse, s.apex + e, X)
                for e in offsets
            )
    assert hits > 20


# -- bad input ------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs",
    [
        {"robustness": "eccentric"},
        {"robustness": 1},
        {"flight_cost": "fast"},
        {"flight_cost": (1, 2)},
        {"flight_cost": (1, -2, 1)},
        {"flight_cost": (0, 0, 0)},
        {"flight_cost": (1, np.nan, 1)},
    ],
)
def test_bad_options_raise(kwargs):
    with pytest.raises(InputError):
        Planner(paper.CAMERA, paper.BACKGROUND_RANGE, **kwargs)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"threat_covariance": np.ones((3, 3)) * [[1], [2], [3]]},
        {"threat_covariance": -np.eye(3)},
        {"threat_covariance": np.eye(2)},
        {"threat_covariance": np.full((3, 3), np.nan)},
        {"threat_covariance": np.eye(3), "confidence": 1.0},
        {"confidence": "high"},
        {"background_ranges": [100.0]},
        {"background_ranges": [100.0, np.nan]},
        {"background_ranges": "deep"},
        {"background_ranges": np.ones((2, 2, 2))},
        {"background_ranges": [500.0, 500.0], "background_range": 500.0},
    ],
)
def test_bad_plan_options_raise(kwargs):
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    with pytest.raises(InputError):
        planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0, **kwargs)


def test_flight_cost_up_must_be_a_direction():
    with pytest.raises(InputError):
        FlightCost(up=(0, 0, 0))
    with pytest.raises(InputError):
        FlightCost.coerce(3.0)


def test_cone_geometry_and_robust_bound_against_numpy(rng):
    # M⁺ and σ_min(M) come from M's 2 × 2 Gram matrix in closed form, ‖M⁺PΣ^½‖₂ from
    # a 2 × 2 eigenvalue: against NumPy's pinv and SVD and the README's formula with
    # a Cholesky root (any root gives the same norm), on random cones (axis ratios
    # up to 50) and covariances; to 1e-9 relative (the closed forms lose no more
    # than the Gram matrix's condition number, ≤ 50² here, times round-off).
    from conic_planner.model.uncertainty import robust_bound

    checked = 0
    for s in outside_scenarios(31, 10):
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        g = ConeGeometry._compute(cone)
        M, n = cone.directrix, cone.normal
        np.testing.assert_allclose(g.pinv, np.linalg.pinv(M), rtol=1e-9, atol=1e-12)
        b_min = np.linalg.svd(M, compute_uv=False)[-1]
        assert g.b_min == pytest.approx(b_min, rel=1e-9)
        cov = random_covariance(rng, rng.uniform(0.1, 5.0))
        unc = ApexUncertainty(cov, 0.9)
        R, eps = robust_bound(g, unc, n)
        kappa = np.sqrt(chi2_quantile_3(0.9))
        P = np.eye(3) - np.outer(n, n)
        L = np.linalg.cholesky(cov)
        rho_n = kappa * np.sqrt(n @ cov @ n)
        want = kappa * np.linalg.norm(np.linalg.pinv(M) @ P @ L, 2) + g.tan_u * rho_n
        assert R == pytest.approx(want, rel=1e-9)
        assert eps == pytest.approx(rho_n / g.D, rel=1e-12)
        checked += 1
    assert checked == 10


def test_a_planner_reuses_its_extended_solvers_with_the_same_results():
    # The extended models' Clarabel solvers are kept per layout and updated in
    # place: a planner that has planned other cones before gives the plans a fresh
    # planner gives, on the same scenarios. Not bit for bit: Clarabel scales updated
    # data by the equilibration of the first problem it was set up with
    # (clarabel's data_updating.rs), so the two take different paths to its 1e-8
    # tolerances; J agrees to 7e-8 on these (measured; 1e-6 is the bound) and both
    # points are verified in their cones. Where J is flat the points differ by more
    # (up to 1.4 cm here), as any two solves within tolerance may.
    kwargs = {"robustness": "cross_section"}
    used = None
    compared = 0
    for s in outside_scenarios(41, 6):
        cov = random_covariance(np.random.default_rng(5), 0.5)
        if used is None:
            used = Planner(s.camera, s.background_range, WEIGHTS, **kwargs)
        fresh = Planner(s.camera, s.background_range, WEIGHTS, **kwargs)
        args = s.plan_args()
        frame = {"camera": s.camera, "background_range": s.background_range}
        for options in ({}, {"threat_covariance": cov}):
            got = used.plan(*args, **frame, **options).cones[0]
            want = fresh.plan(*args, **options).cones[0]
            assert got.status == want.status
            if want.found:
                assert got.verified and want.verified
                assert got.cost == pytest.approx(want.cost, rel=0, abs=1e-6)
                compared += 1
    assert compared >= 10
    assert len(used.solvers.rows) == 2  # one per layout, reused since


def test_the_robust_bound_is_kept_per_cone_and_recomputed_for_a_writable_normal(rng):
    # A plan asks for (R, ε) of a cone three times (the host's check, the SOCP, the
    # point's check): the uncertainty keeps it per cone. Kept or not, it is the
    # bound computed afresh (the README's formula above), and a normal that could
    # change under it (a writable array) is never kept.
    from conic_planner.model.uncertainty import compute_robust_bound, robust_bound

    s = next(iter(outside_scenarios(41, 1)))
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    g = ConeGeometry.of(cone)
    unc = ApexUncertainty(random_covariance(rng, 2.0), 0.95)
    first = robust_bound(g, unc, cone.normal)
    assert first == compute_robust_bound(g, unc, cone.normal)
    assert robust_bound(g, unc, cone.normal) is first  # kept
    other = ApexUncertainty(random_covariance(rng, 4.0), 0.95)
    assert (
        robust_bound(g, other, cone.normal) == compute_robust_bound(g, other, cone.normal) != first
    )
    n = np.array(cone.normal)  # writable
    assert robust_bound(g, unc, n) == first
    n += [0.2, -0.3, 0.1]  # another direction (−n would give the same bound)
    n /= np.linalg.norm(n)
    fresh = compute_robust_bound(g, unc, n)
    assert fresh != first and robust_bound(g, unc, n) == fresh


def test_the_covariance_checks_are_numpys(rng):
    # ApexUncertainty tests symmetry entry by entry in scalars: the verdict of
    # np.allclose(S, Sᵀ, rtol=1e-9, atol=1e-12·max|S|), on covariances made just
    # symmetric enough and just not (an off-diagonal pair apart by 0.5× and 2× the
    # tolerance); and Σ^½, from the check's one eigendecomposition, squares to Σ.
    for _ in range(200):
        S = random_covariance(rng, rng.uniform(1e-3, 1e3))
        i, j = sorted(rng.choice(3, 2, replace=False))
        scale = np.abs(S).max()
        tol = 1e-12 * scale + 1e-9 * abs(S[j, i])
        S[i, j] = S[j, i] + rng.choice([-1, 1]) * rng.choice([0.5, 2.0]) * tol
        want = np.allclose(S, S.T, rtol=1e-9, atol=1e-12 * scale)
        try:
            unc = ApexUncertainty(S)
        except InputError as exn:
            assert not want and "symmetric" in str(exn)
            continue
        assert want
        root = unc.root
        np.testing.assert_allclose(root @ root, unc.covariance, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(root, root.T, rtol=0, atol=1e-14 * np.sqrt(scale))


def test_an_uncertainty_held_across_many_cones_keeps_few_bounds(rng):
    # A caller may hold one ApexUncertainty for a long run (robust_margin, the NLP
    # baselines): it keeps the bounds of at most KEPT_BOUNDS cones, not of all.
    from conic_planner.model.uncertainty import KEPT_BOUNDS, robust_bound

    s = next(iter(outside_scenarios(43, 1)))
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    unc = ApexUncertainty(random_covariance(rng, 1.0))
    for _ in range(KEPT_BOUNDS + 40):
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)  # new cones
        robust_bound(ConeGeometry.of(cone), unc, cone.normal)
        assert unc.kept_bounds <= KEPT_BOUNDS
