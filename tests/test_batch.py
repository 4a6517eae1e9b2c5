"""§III.E (host already inside a cone) and unbounded cones."""

from __future__ import annotations

import numpy as np
import pytest
from reference import parametric_points, world_point_of_pixel

from conic_planner import DEFAULT_MIN_STANDOFF, Ellipse, Planner, paper
from conic_planner.fixtures.scenarios import random_scenario


@pytest.mark.parametrize("seed", range(10))
def test_host_inside_cone_gets_the_nearest_axis_point(seed):
    rng = np.random.default_rng(500 + seed)
    s = random_scenario(rng)
    # |v| ≤ 0.3 keeps the host within λ of the threat (the rate term's domain).
    s = s.with_host(
        parametric_points(s, np.array([[0.3, -0.4]]), np.array([-rng.uniform(0.02, 0.3)]))[0]
    )
    planner = Planner(s.camera, s.background_range, (0.25, 0.25, 0.25, 0.25))
    plan = planner.plan([s.ellipse], s.host, s.threat, s.threat_velocity, s.dt).cones[0]
    assert plan.inside and plan.method == "axis" and plan.status == "optimal"
    # Independent axis: from the apex through the world point of the ellipse centre.
    p0 = world_point_of_pixel(
        s.camera, s.background_range, np.array([[s.ellipse.xc, s.ellipse.yc]])
    )[0]
    d = p0 - s.apex
    # The axis point keeps the stand-off σ: v ≤ −σ / (nᵀd).
    v = min(-DEFAULT_MIN_STANDOFF / (s.camera.R[2] @ d), d @ (s.host - s.apex) / (d @ d))
    np.testing.assert_allclose(plan.position, s.apex + v * d, rtol=1e-10, atol=1e-9)
    cost, _ = planner.evaluate(plan.position, plan.cone, s.host, s.threat, s.threat_velocity)
    assert plan.cost == pytest.approx(cost, abs=1e-12)
    assert plan.cone_margin > 0.0


def test_host_inside_but_beyond_the_rate_domain_is_reported():
    e = paper.SCENES["A"][0]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
    cone = planner.cones([e], paper.THREAT, [3, 0, 0], 1.0)[0]
    host = cone.apex - 1.5 * cone.axis  # about 1.5 λ behind the threat, on the axis
    plan = planner.plan([e], host, paper.THREAT, [3, 0, 0], 1.0).cones[0]
    assert plan.inside and plan.status == "outside_rate_domain"
    assert plan.position is None and plan.cost is None
    assert "rate term's domain" in plan.message


def test_host_outside_is_not_inside():
    ex = paper.EXAMPLES[0]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    plan = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, 1).cones[0]
    assert not plan.inside and plan.method == "socp"


def test_host_on_the_axis_stays_put():
    e = paper.SCENES["A"][0]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.5, 0.5, 0, 0))
    cone = planner.cones([e], paper.THREAT, [0, 0, 2], 1.0)[0]
    host = cone.apex - 0.05 * cone.axis
    plan = planner.plan([e], host, paper.THREAT, [0, 0, 2], 1.0).cones[0]
    assert plan.inside
    np.testing.assert_allclose(plan.position, host, atol=1e-12)
    assert plan.terms.proximity == pytest.approx(0.0, abs=1e-12)


# Scene B: cone 1 has √(ab)/‖d‖ ≈ 0.50 and cone 2 ≈ 0.28. Along the axis the cost
# falls without bound when w2·√(ab)/(r_ref‖d‖) > w1/d_ref, i.e. w2/w1 > 4.0 for
# cone 1 and > 7.1 for cone 2. w = (0.15, 0.85, 0, 0) has w2/w1 = 5.7.
UNBOUNDED_WEIGHTS = (0.15, 0.85, 0.0, 0.0)


def test_strong_robustness_without_rate_is_unbounded():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, UNBOUNDED_WEIGHTS)
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
    first, second = result.cones
    assert first.status == "unbounded"
    assert first.position is None and first.cost is None and first.terms is None
    assert "unbounded" in first.message
    assert second.status == "optimal"
    assert result.best_index == 1


def test_no_usable_cone_says_why():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.05, 0.95, 0, 0))
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
    assert [c.status for c in result.cones] == ["unbounded", "unbounded"]
    assert result.best is None and result.best_index is None and result.position is None
    assert result.status == "no_usable_cone"
    assert "cone 0: unbounded" in result.message and "cone 1: unbounded" in result.message


def test_rate_term_bounds_the_same_weights():
    # With a sideways threat the rate ratio λ/(λ − ‖X − Xt‖) grows without bound,
    # so the same robustness pull now has a finite optimum.
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.15, 0.75, 0.1, 0.0))
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, -5, 2], 1.0)
    assert all(c.status == "optimal" for c in result.cones)
    for c in result.cones:
        assert np.linalg.norm(c.position - paper.THREAT) < paper.BACKGROUND_RANGE


def test_empty_ellipse_list_is_not_an_error():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    result = planner.plan([], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
    assert result.cones == () and result.best is None and result.status == "no_ellipses"
    assert "no ellipses" in result.message


def test_rate_domain_does_not_constrain_when_the_term_is_absent():
    # λ = 120 m, threat at 50 m, a sideways threat but w3 = 0. Near the edge of
    # boundedness (w2/w1 ≈ 1.6 here) the optimum lies more than λ from the threat.
    # The rate term, and with it its domain ‖X − Xt‖ < λ, must be absent, so the
    # optimum may lie there, and its cost must be finite.
    e = Ellipse(128, 60, 60, 40, 0, 255)
    planner = Planner(paper.CAMERA, 120.0, (0.385, 0.615, 0.0, 0.0))
    plan = planner.plan([e], paper.HOST, paper.THREAT, [4, 0, 0], 0.0).cones[0]
    assert plan.status == "optimal"
    assert np.linalg.norm(plan.position - paper.THREAT) > 120.0
    assert np.isfinite(plan.cost)
    # The same model with vt = 0 (no rate term either way) gives the same point.
    same = planner.plan([e], paper.HOST, paper.THREAT, [0, 0, 0], 0.0).cones[0]
    np.testing.assert_allclose(plan.position, same.position, rtol=1e-6)
