"""The SOCP against the paper's way (NLP over the parametrisation (12)), and the
certificates each plan carries.

Property-based with hypothesis over random non-identity camera poses, intrinsics,
ellipses, threat motion and weights; ``derandomize=True`` keeps CI reproducible.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from conic_planner import Camera, Ellipse, FlightCost, InputError, Planner, paper, scenarios
from conic_planner.fixtures.baselines import axis_start, plan_nlp, solve_cone_nlp

# SOCP never worse: Clarabel stops at a 1e-8 relative gap, so its J is within
# ~1e-8 of the true optimum; the NLP's J is the cost of a point in the cone.
NEVER_WORSE = 1e-6
# Agreement where the NLP converges: scipy's finite-difference gradients (steps
# ~1.5e-8 in u and v) limit the NLP to a few 1e-6 in J (trust-constr's worst
# seen: 6.4e-6), so 1e-5.
AGREE = 1e-5
# Away from the apex: at v = 0 every u gives the same X, the parametrisation is
# singular and the NLP has spurious stationary points there.
APEX = 1e-3

finite = {"allow_nan": False, "allow_infinity": False}


@st.composite
def instances(draw):
    q = np.array([draw(st.floats(-1, 1, **finite)) for _ in range(4)])
    assume(np.linalg.norm(q) > 0.1)
    R = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    sx = draw(st.floats(30, 80))
    cam = Camera(
        f=draw(st.floats(0.5, 2.0)),
        sx=sx,
        sy=draw(st.floats(30, 80)),
        ox=draw(st.floats(100, 160)),
        oy=draw(st.floats(90, 170)),
        skew=draw(st.floats(-0.1, 0.1)) * sx,
        R=R,
        position=np.array([draw(st.floats(-50, 50)) for _ in range(3)]),
    )
    lam = draw(st.floats(300, 2000))
    depth = draw(st.floats(0.02, 0.15)) * lam
    px = np.array([cam.ox, cam.oy]) + [draw(st.floats(-20, 20)) for _ in range(2)]
    threat = cam.backproject(px, depth)
    velocity = np.array([draw(st.floats(-8, 8)) for _ in range(3)])
    dt = draw(st.floats(0.0, 1.5))
    closing = -float(cam.optical_axis @ velocity)
    if closing * dt > 0.5 * depth:
        dt = 0.5 * depth / closing
    a = draw(st.floats(8, 60))
    ellipse = Ellipse(
        xc=draw(st.floats(20, 236)),
        yc=draw(st.floats(20, 236)),
        a=a,
        b=draw(st.floats(5, 60)),
        gamma_deg=draw(st.floats(-90, 90)),
        intensity=draw(st.floats(100, 255)),
    )
    w = np.array([draw(st.floats(0.0, 1.0)) for _ in range(4)])
    w = tuple(w / max(w.sum(), 1e-9) * 0.8 + np.array([0.2, 0, 0, 0]))
    host = cam.position + np.array([draw(st.floats(-5, 5)) for _ in range(3)])
    return cam, lam, ellipse, host, threat, velocity, dt, w


def socp_plan(inst):
    cam, lam, ellipse, host, threat, velocity, dt, w = inst
    planner = Planner(cam, lam, w)
    plan = planner.plan([ellipse], host, threat, velocity, dt).cones[0]
    assume(plan.found and not plan.inside)
    return planner, plan


def check_against(planner, plan, inst, nlp):
    assert plan.verified
    if not nlp.found:
        return
    assert nlp.cone_margin >= -plan.cone.margin_tolerance(nlp.position)  # a point in the cone
    assert plan.cost <= nlp.cost + NEVER_WORSE
    v = float(plan.cone.axial_parameter(nlp.position))
    if abs(v) >= APEX:
        assert abs(nlp.cost - plan.cost) <= AGREE


SLOW = settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


@SLOW
@given(instances())
def test_socp_never_worse_than_single_start_slsqp(inst):
    planner, plan = socp_plan(inst)
    _, _, _, host, threat, velocity, _, _ = inst
    nlp = solve_cone_nlp(planner, plan.cone, host, threat, velocity, method="SLSQP")
    assert plan.cost <= (nlp.cost if nlp.found else np.inf) + NEVER_WORSE
    if nlp.found:
        assert nlp.cone_margin >= -plan.cone.margin_tolerance(nlp.position)


@SLOW
@given(instances())
def test_multi_start_slsqp_agrees_with_socp(inst):
    planner, plan = socp_plan(inst)
    _, _, _, host, threat, velocity, _, _ = inst
    nlp = solve_cone_nlp(planner, plan.cone, host, threat, velocity, method="SLSQP", starts=6)
    check_against(planner, plan, inst, nlp)


@settings(SLOW, max_examples=8)
@given(instances())
def test_trust_constr_agrees_with_socp(inst):
    planner, plan = socp_plan(inst)
    _, _, _, host, threat, velocity, _, _ = inst
    nlp = solve_cone_nlp(planner, plan.cone, host, threat, velocity, method="trust-constr")
    check_against(planner, plan, inst, nlp)


# Under threat_covariance the planner imposes the robust condition with R·(1 + 1e-6)
# (extended.ROBUST_SAFETY) and the NLP the exact one, so the NLP may come out
# ahead by about 1e-6 of J's sensitivity to R: 1e-5 allowed there.
ROBUST_NEVER_WORSE = 1e-5

OPTION_KINDS = ["cross_section", "flight", "robust", "robust_cross_flight"]


def option_planner(inst, kind, scale):
    cam, lam, _, _, threat, _, _, w = inst
    kw = {}
    if "cross" in kind:
        kw["robustness"] = "cross_section"
    if "flight" in kind:
        kw["flight_cost"] = FlightCost(0.8, 3.0, 0.5)
    cov = None
    if "robust" in kind:
        depth = float(cam.optical_axis @ (threat - cam.position))
        cov = (scale * depth) ** 2 * np.diag([1.0, 0.5, 2.0])
    return Planner(cam, lam, w, **kw), cov


@settings(SLOW, max_examples=24)
@given(instances(), st.sampled_from(OPTION_KINDS), st.floats(0.001, 0.02))
def test_socp_never_worse_than_slsqp_under_options(inst, kind, scale):
    """The property tests, under each option beyond the paper's model (24 examples
    of 4 starts: SLSQP's finite differences under the options cost ~1 s each)."""
    _, _, ellipse, host, threat, velocity, dt, _ = inst
    planner, cov = option_planner(inst, kind, scale)
    plan = planner.plan([ellipse], host, threat, velocity, dt, threat_covariance=cov).cones[0]
    assume(plan.found and not plan.inside)
    assert plan.verified
    nlp = solve_cone_nlp(
        planner,
        plan.cone,
        host,
        threat,
        velocity,
        method="SLSQP",
        starts=4,
        threat_covariance=cov,
    )
    if not nlp.found:
        return
    assert nlp.cone_margin >= -plan.cone.margin_tolerance(nlp.position)
    if cov is not None:
        assert nlp.robust_margin >= -plan.cone.margin_tolerance(nlp.position)
    slack = ROBUST_NEVER_WORSE if cov is not None else NEVER_WORSE
    assert plan.cost <= nlp.cost + slack


def test_plan_nlp_takes_the_options():
    rng = np.random.default_rng(2)
    s = scenarios.random_scenario(rng, n_ellipses=2)
    depth = float(s.camera.optical_axis @ (s.apex - s.camera.position))
    cov = (0.01 * depth) ** 2 * np.eye(3)
    planner = Planner(s.camera, s.background_range, robustness="cross_section")
    lams = [s.background_range, 1.2 * s.background_range]
    socp = planner.plan(*s.plan_args(), background_ranges=lams, threat_covariance=cov)
    nlp = plan_nlp(planner, *s.plan_args(), starts=6, background_ranges=lams, threat_covariance=cov)
    for a, b in zip(socp.cones, nlp.cones, strict=True):
        assert a.status == b.status
        if a.found:
            assert a.cone.background_range == b.cone.background_range
            assert a.cost <= b.cost + ROBUST_NEVER_WORSE
            assert b.robust_margin >= -b.cone.margin_tolerance(b.position)


def test_paper_examples_nlp_matches_socp():
    for ex in paper.EXAMPLES:
        planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
        args = (ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
        socp = planner.plan(*args)
        nlp = plan_nlp(planner, *args, method="SLSQP")
        assert nlp.best_index == socp.best_index
        for a, b in zip(socp.cones, nlp.cones, strict=True):
            assert b.status == "optimal" and b.method == "nlp-slsqp"
            assert a.cost <= b.cost + NEVER_WORSE
            assert abs(a.cost - b.cost) <= AGREE
            assert b.iterations > 0 and b.wall_time > 0


def test_axis_start_is_the_axis_point_off_the_apex():
    ex = paper.EXAMPLES[2]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    cone = planner.cones(ex.ellipses, paper.THREAT, ex.threat_velocity, ex.dt)[0]
    start = axis_start(cone, paper.HOST)
    assert start[:2].tolist() == [0.0, 0.0] and start[2] <= -1e-3
    # (0, v) is the axis point X̂t + v d; the host projects onto it.
    X = cone.apex + start[2] * cone.axis
    np.testing.assert_allclose(X, cone.nearest_axis_point(paper.HOST), atol=1e-9)


def test_nlp_input_errors():
    ex = paper.EXAMPLES[0]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    cone = planner.cones(ex.ellipses, paper.THREAT, ex.threat_velocity, ex.dt)[0]
    with pytest.raises(InputError, match=r"method must be one of \('SLSQP', 'trust-constr'\)"):
        solve_cone_nlp(planner, cone, paper.HOST, paper.THREAT, (0, 0, 2), method="ipopt")
    with pytest.raises(InputError, match="starts must be a whole number ≥ 1"):
        solve_cone_nlp(planner, cone, paper.HOST, paper.THREAT, (0, 0, 2), starts=0)


# -- certificates ------------------------------------------------------------------


def test_every_socp_plan_carries_its_certificate():
    for ex in paper.EXAMPLES:
        planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
        for plan in planner.plan(
            ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt
        ).cones:
            # Checked afterwards in NumPy: the position is in its cone.
            assert plan.cone_margin == pytest.approx(float(plan.cone.margin(plan.position)))
            assert plan.cone_margin >= -plan.cone.margin_tolerance(plan.position)
            # Clarabel's own optimality evidence, at its default tolerances (1e-8).
            assert 0.0 <= plan.duality_gap <= 1e-6
            assert plan.primal_residual <= 1e-6 and plan.dual_residual <= 1e-6
            assert plan.verified and plan.iterations > 0 and plan.clarabel_time > 0.0
            assert "in its cone" in plan.verification and "duality gap" in plan.verification


def test_certificate_flags_a_point_outside_the_cone():
    import dataclasses

    ex = paper.EXAMPLES[0]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    plan = planner.plan(ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt).best
    outside = plan.cone.apex + 0.5 * plan.cone.axis  # v = +0.5: the other nappe
    forged = dataclasses.replace(
        plan, position=outside, cone_margin=float(plan.cone.margin(outside))
    )
    assert not forged.verified
    assert "NOT in its cone" in forged.verification
