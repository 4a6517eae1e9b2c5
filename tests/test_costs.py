"""The reported cost is honest and globally optimal.

``independent_cost`` evaluates eqs. (8)–(11) and (13) in plain NumPy with the axial
parameter v from a ray–plane intersection (reference.inverse_parametric) and
√(ab) from the pixel-to-plane area scale, sharing no code with conic_planner.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import inverse_parametric, parametric_points, sample_disc

from conic_planner import DEFAULT_MIN_STANDOFF, Planner, References, paper
from conic_planner.fixtures.scenarios import random_scenario

REFS = References()


def independent_cost(s, X, weights, refs=REFS):
    w1, w2, w3, w4 = weights
    X = np.atleast_2d(X)
    _, v = inverse_parametric(s, X)
    c = s.camera
    sqrt_ab = np.sqrt(s.ellipse.a * s.ellipse.b) * s.background_range / (c.f * np.sqrt(c.sx * c.sy))
    prox = np.linalg.norm(X - s.host, axis=1)  # eq. (9)
    robust = -np.abs(v) * sqrt_ab  # eq. (10)
    speed = np.linalg.norm(s.threat_velocity)
    if speed > 0 and w3 > 0:  # the term is present only where w3 ‖vt‖ sin φ > 0
        phi = np.arccos(np.clip(c.R[2] @ s.threat_velocity / speed, -1, 1))  # eq. (11)
        dist = np.linalg.norm(X - s.threat, axis=1)
        # Eq. (11) is defined for ‖X − Xt‖ < λ; beyond, the host would be behind
        # the background, and the term is +inf (outside its domain).
        with np.errstate(divide="ignore"):
            rate = (
                np.where(
                    dist < s.background_range,
                    s.background_range / (s.background_range - dist),
                    np.inf,
                )
                * speed
                * np.sin(phi)
            )
    else:
        rate = np.zeros(len(X))
    vis = -s.ellipse.intensity
    return (  # eqs. (8) and (13)
        w1 * prox / refs.d_ref
        + w2 * (robust + refs.r_ref) / refs.r_ref
        + w3 * rate / refs.v_ref
        + w4 * (vis + refs.I_ref) / refs.I_ref
    )


def plan_one(s, weights):
    planner = Planner(s.camera, s.background_range, weights)
    return planner.plan([s.ellipse], s.host, s.threat, s.threat_velocity, s.dt).cones[0]


@pytest.mark.parametrize("seed", range(30))
def test_reported_cost_equals_numpy_evaluation_and_is_global(seed):
    rng = np.random.default_rng(1000 + seed)
    s = random_scenario(rng)
    weights = tuple(rng.dirichlet([1, 1, 1, 1]))
    # A proximity weight large enough to keep most instances bounded.
    weights = (weights[0] + 0.3, *weights[1:])
    plan = plan_one(s, weights)
    if plan.status == "unbounded":
        # The rate term grows without bound, so only a model without it can be
        # unbounded; and then the cost must really fall without bound along
        # some generator of the cone.
        assert weights[2] * np.linalg.norm(np.cross(s.camera.R[2], s.threat_velocity)) == 0.0
        u = np.vstack([sample_disc(rng, 200), sample_disc(rng, 200, (1.0, 1.0))])
        near = independent_cost(s, parametric_points(s, u, np.full(len(u), -1e2)), weights)
        far = independent_cost(s, parametric_points(s, u, np.full(len(u), -1e5)), weights)
        assert far.min() < near.min() - 10.0
        return
    assert plan.status == "optimal"
    assert plan.cost == pytest.approx(independent_cost(s, plan.position, weights)[0], abs=1e-9)
    t = plan.terms
    assert plan.cost == pytest.approx(
        np.dot(weights, [t.proximity, t.robustness, t.rate, t.visibility]), abs=1e-12
    )
    if plan.inside:
        return  # §III.E: the axis point is a rule, not a minimiser of J.
    # The cvxpy model's optimal value, from a separate solve through cvxpy, is the
    # same J: the model is exact and well scaled. Clarabel stops at a 1e-8 relative
    # gap measured on the terms before they cancel, so two solves agree to about
    # 1e-8 of Σ|wᵢ·termᵢ|; 1e-7 of it is the bound.
    problem = Planner(s.camera, s.background_range, weights).model(
        plan.cone, s.host, s.threat, s.threat_velocity
    )
    problem.solve(solver="CLARABEL")
    scale = 1.0 + sum(abs(w * term) for w, term in zip(weights, plan.terms, strict=True))
    assert problem.value == pytest.approx(plan.cost, abs=1e-7 * scale)
    # Global optimality: no sampled point of the parametric cone (12) is cheaper.
    # The solver stops at a relative gap of 1e-8 (Clarabel's default), so 1e-7.
    u = sample_disc(rng, 4000)
    v = -np.abs(plan.cone.axial_parameter(plan.position)) * rng.uniform(0.0, 3.0, 4000)
    samples = parametric_points(s, u, v)
    j = independent_cost(s, samples, weights)
    # Only points that keep the planner's stand-off compete: σ in front of the
    # predicted threat along the optical axis.
    keeps = (s.apex - samples) @ s.camera.R[2] >= DEFAULT_MIN_STANDOFF
    assert plan.cost <= np.nanmin(j[keeps]) + 1e-7
    # Points near the optimum, perturbed inside the cone, are not cheaper either.
    u0, v0 = inverse_parametric(s, plan.position[None, :])
    du = rng.normal(0, 0.02, (500, 2))
    un = u0 + du
    un /= np.maximum(1.0, np.linalg.norm(un, axis=1))[:, None]
    vn = np.minimum(0.0, v0 + rng.normal(0, 0.02 * abs(v0[0]) + 1e-6, 500))
    near = parametric_points(s, un, vn)
    keeps = (s.apex - near) @ s.camera.R[2] >= DEFAULT_MIN_STANDOFF
    assert plan.cost <= independent_cost(s, near[keeps], weights).min() + 1e-7


def test_solver_objective_agrees_with_numpy_cost():
    ex = paper.EXAMPLES[4]  # Ex V: the rate term is active
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    result = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
    for plan in result.cones:
        problem = planner.model(plan.cone, paper.HOST, paper.THREAT, ex.threat_velocity)
        problem.solve(solver="CLARABEL")
        assert problem.value == pytest.approx(plan.cost, abs=1e-7)
        assert plan.terms.rate > 0.0


def test_rate_term_uses_current_optical_axis_and_current_threat():
    # φ is the angle between Rᵀe3 and vt; vt along the axis gives no rate cost.
    ex = paper.EXAMPLES[2]  # Ex III, vt = (0, 0, 2) along the optical axis
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    result = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
    assert all(c.terms.rate == 0.0 for c in result.cones)
    X = result.cones[0].position
    lam = paper.BACKGROUND_RANGE
    # Sideways velocity: the term is λ/(λ − ‖X − Xt‖)·‖vt‖ sin φ / v_ref with Xt current.
    _, terms = planner.evaluate(X, result.cones[0].cone, paper.HOST, paper.THREAT, [3, 4, 0])
    expected = lam / (lam - np.linalg.norm(X - paper.THREAT)) * 5.0 / 20.0
    assert terms.rate == pytest.approx(expected, rel=1e-12)
