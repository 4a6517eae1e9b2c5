"""The planner's standard form of each cone SOCP against cvxpy's own solve of the
readable model (conic_planner.model.cvxpy_models), on random poses, hosts past the threat and
extreme magnitudes."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import Planner, paper
from conic_planner.fixtures.scenarios import host_past_threat, random_scenario
from conic_planner.model.cvxpy_models import solve_with_cvxpy
from conic_planner.socp.solvers import ConeSolver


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


def test_one_solver_serves_many_cones_and_poses_in_turn():
    # Re-solves by update() of one Clarabel solver equal fresh planners' solves.
    rng = np.random.default_rng(42)
    scenarios = [random_scenario(rng, n_ellipses=3) for _ in range(4)]
    shared = Planner(paper.CAMERA, 1000.0, (0.4, 0.2, 0.2, 0.2))
    for _ in range(2):
        for s in scenarios:
            a = shared.plan(*s.plan_args(), camera=s.camera, background_range=s.background_range)
            fresh = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
            b = fresh.plan(*s.plan_args())
            assert [c.status for c in a.cones] == [c.status for c in b.cones]
            for pa, pb in zip(a.cones, b.cones, strict=True):
                if pa.found:
                    # Not bit-identical: after update() Clarabel keeps internal
                    # state from earlier data, so its iterates differ within its
                    # 1e-8 relative tolerances; J is flat to second order at its
                    # minimum, so X agrees to about √(1e-8) of its scale (see
                    # compare_with_cvxpy).
                    scale = 1.0 + float(np.linalg.norm(pb.position - pb.cone.apex))
                    np.testing.assert_allclose(pa.position, pb.position, atol=1e-3 * scale)
                    assert pa.cost == pytest.approx(pb.cost, abs=1e-7)
