"""The cone SOCP's standard-form rows against the cvxpy model on random poses, the
stand-off active, and the lean layout."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import (
    Planner,
)
from conic_planner.fixtures.scenarios import host_past_threat, random_scenario
from conic_planner.model.cvxpy_models import solve_with_cvxpy
from conic_planner.socp.solvers import ConeSolver


@pytest.mark.parametrize("seed", range(30))
def test_standard_form_equals_cvxpy_on_random_poses(seed):
    rng = np.random.default_rng(3000 + seed)
    s = random_scenario(rng, n_ellipses=2)
    w = rng.dirichlet([1, 1, 1, 1])
    planner = Planner(s.camera, s.background_range, (w[0] + 0.3, w[1], w[2] + 0.1, w[3]))
    compare_with_cvxpy(planner, s)


@pytest.mark.parametrize("seed", range(15))
def test_standard_form_equals_cvxpy_with_the_standoff_active(seed):
    rng = np.random.default_rng(3500 + seed)
    s = host_past_threat(random_scenario(rng), rng)
    planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2), min_standoff=20.0)
    result = compare_with_cvxpy(planner, s)
    for plan in result.cones:
        if plan.found:
            assert np.linalg.norm(plan.position - plan.cone.apex) >= 20.0 * (1 - 1e-7)


def test_layout_is_the_lean_one():
    # 8 rows x 4 columns without the rate term, 15 x 6 with it (module docstring).
    assert ConeSolver(False).shape == (8, 4)
    assert ConeSolver(True).shape == (15, 6)


def compare_with_cvxpy(planner, s):
    """Plan with the planner's standard form, and solve every outside cone again
    through cvxpy; both must agree."""
    result = planner.plan(*s.plan_args())
    for plan in result.cones:
        if plan.inside:
            continue
        ref = solve_with_cvxpy(planner.model(plan.cone, s.host, s.threat, s.threat_velocity))
        if ref.status == "unbounded":
            assert plan.status == "unbounded"
            continue
        assert ref.status == "optimal" and plan.status == "optimal", (ref, plan)
        # Both are Clarabel at its default tolerances (1e-8 relative gap and
        # feasibility) on two formulations of one convex problem: the objectives
        # agree to 1e-7 of their size. J is flat to second order at its minimum,
        # so the minimisers agree only to about √(1e-8) = 1e-4 of the distance
        # from the apex; 1e-3 of it is the bound.
        assert plan.cost == pytest.approx(ref.objective, abs=1e-7 * (1 + abs(ref.objective)))
        scale = 1.0 + np.linalg.norm(ref.X - plan.cone.apex)
        np.testing.assert_allclose(plan.position, ref.X, atol=1e-3 * scale)
        assert plan.duality_gap < 1e-6 * (1 + abs(plan.cost))
    return result
