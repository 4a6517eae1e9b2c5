"""The options beyond the paper's model (conic_planner.planning.extended, FlightCost), each
checked against an independent evaluation: an SOCP written here from the
formulas with the cone parametrised as ``X = X̂t + v d + M w, ‖w‖ ≤ −v`` (the
world ellipse from tests/reference.py), sampled points of the parametric cone, and
ray casting through sampled apexes."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from inputs import WEIGHTS, outside_scenarios, random_covariance
from reference import (
    in_cone_of_apex,
    world_ellipse,
)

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
from conic_planner.model.uncertainty import chi2_quantile_3, robust_margin


def reference_socp(s, e, lam, host, *, weights, robustness, flight=None, cov=None, conf=0.95):
    """The extended model written again from the formulas, in (v, w)."""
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
        # R = κ‖M⁺PΣ^½‖ + T κ√(nᵀΣn), T = (‖M⁺d_⊥‖ + 1)/D, ε = κ√(nᵀΣn)/D (docs, the model).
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


# -- cross-section robustness ------------------------------------------------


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


# -- cones robust to the threat estimate -------------------------------------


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
