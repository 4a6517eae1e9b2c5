"""Plans whose optimum lies on the cone's vertex or on the edge where the cone meets
the stand-off plane, where Clarabel's point misses by its tolerance, against an
independent cvxpy model of the same cone (tests/reference.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from reference import independent_cone_problem

from conic_planner import Planner, References
from conic_planner.fixtures import scenarios
from conic_planner.planning.plans import REPAIR

# Clarabel stops at a relative duality gap of 10⁻⁸ in both models; the plan's J is
# re-evaluated in NumPy at its (repaired) point, whose move is at most REPAIR of
# its distance to the apex. 10⁻⁶ relative covers both.
J_TOLERANCE = 1e-6
# The reference is solved to tighter gaps where Clarabel reaches them: its optimum
# on the vertex is reached as slowly as the planner's, and at Clarabel's defaults
# it stops up to ~10⁻⁶ above it.
REFERENCE_TOLERANCES = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, max_iter=500)


def _check_against_reference(planner, s, host, sigma) -> bool:
    """Whether the cone was compared: a host inside it gets §III.E's axis point, not
    the SOCP's optimum, and is left out."""
    result = planner.plan(s.ellipses, host, s.threat, s.threat_velocity, s.dt)
    (plan,) = result.cones
    if plan.method == "axis":
        return False
    problem, _ = independent_cone_problem(
        s.camera,
        s.background_range,
        s.ellipse,
        host,
        s.threat,
        s.threat_velocity,
        s.dt,
        planner.weights,
        sigma,
        References(),
    )
    with warnings.catch_warnings():  # cvxpy warns of the optimal_inaccurate it returns
        warnings.simplefilter("ignore", UserWarning)
        problem.solve(solver="CLARABEL", **REFERENCE_TOLERANCES)
    if problem.status == "optimal_inaccurate":  # retried at Clarabel's defaults
        problem.solve(solver="CLARABEL")
    if problem.status == "unbounded":
        assert plan.status == "unbounded"
        return True
    assert problem.status == "optimal"
    assert plan.status == "optimal", plan.message
    assert plan.verified
    assert plan.cost == pytest.approx(problem.value, rel=J_TOLERANCE, abs=J_TOLERANCE)
    return True


def test_no_standoff_optimum_at_the_apex_against_an_independent_model():
    # σ = 0 with the host past the threat: the optimum is often the apex itself,
    # the cone's vertex (seeds 12, 14 and 59 of this generator have it there).
    compared = 0
    for seed in range(80):
        rng = np.random.default_rng(10_000 + seed)
        s = scenarios.random_scenario(rng, velocity_scale=float(rng.choice([0.0, 5.0, 30.0])))
        w = rng.dirichlet(np.ones(4))
        w[0] = max(w[0], 0.05)
        s = scenarios.host_past_threat(s, rng)
        planner = Planner(s.camera, s.background_range, tuple(w), min_standoff=0.0)
        compared += _check_against_reference(planner, s, s.host, 0.0)
    assert compared >= 60


def test_host_deep_past_the_threat_on_oblique_poses_against_an_independent_model():
    # Hosts up to 99 % of the way to the wall, off the axis: the optimum lies on the
    # edge of the cone and the stand-off plane, where a narrow cone's surface is
    # missed by more than 10⁻⁶ of the cross-section (seed 1668) while the point is
    # within 10⁻⁶ of its distance to the apex.
    compared = 0
    for seed in [*range(60), 1668]:
        rng = np.random.default_rng(90_000 + seed)
        s = scenarios.random_scenario(rng, velocity_scale=float(rng.choice([0.0, 5.0, 20.0])))
        cam, apex = s.camera, s.apex
        gap = s.background_range - float(cam.optical_axis @ (apex - cam.position))
        off = rng.normal(0.0, rng.choice([0.01, 0.1, 0.5]) * gap, 3)
        off += (rng.uniform(0.0, 0.99) * gap - cam.optical_axis @ off) * cam.optical_axis
        planner = Planner(s.camera, s.background_range)
        compared += _check_against_reference(planner, s, apex + off, planner.min_standoff)
    assert compared >= 50


def test_repair_bound_is_a_hundred_times_clarabels_feasibility_tolerance():
    assert REPAIR == pytest.approx(100 * 1e-8)
