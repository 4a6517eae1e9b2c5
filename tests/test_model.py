"""The convex model: DCP/DPP-checked once, and the fast path equals cvxpy's own solve."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from conftest import random_scenario

from conic_planner import CompiledConeModel, ConeModel, EllipticCone, Planner, Weights, paper
from conic_planner.costs import References


@pytest.mark.parametrize("with_rate", [False, True])
def test_models_are_dcp_under_dpp(with_rate):
    model = ConeModel(with_rate)
    assert model.problem.is_dcp(dpp=True)
    # One SOC for the cone, one for the proximity epigraph (+ two for the rate).
    assert len(model.problem.constraints) == (4 if with_rate else 2)


def test_rate_term_is_absent_where_w3_speed_sin_phi_is_zero():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
    cone = planner.cones(paper.SCENES["B"], paper.THREAT, [0, 0, 2], 1.0)[0]
    along_axis = planner.model(cone, paper.HOST, paper.THREAT, [0, 0, 2])
    sideways = planner.model(cone, paper.HOST, paper.THREAT, [0, -5, 2])
    assert "rate_ratio" not in str(along_axis) and "rate_ratio" in str(sideways)
    no_w3 = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.5, 0.5, 0.0, 0.0))
    assert "rate_ratio" not in str(no_w3.model(cone, paper.HOST, paper.THREAT, [0, -5, 2]))


@pytest.mark.parametrize("seed", range(20))
def test_fast_path_equals_a_fresh_cvxpy_solve(seed):
    rng = np.random.default_rng(3000 + seed)
    s = random_scenario(rng)
    w = rng.dirichlet([1, 1, 1, 1])
    weights = Weights(w[0] + 0.3, w[1], w[2] + 0.1, w[3])
    refs = References()
    cone = EllipticCone.from_ellipse(s.camera, s.ellipse, s.lam, s.apex)
    with_rate = ConeModel.needs_rate(cone, s.velocity, weights)
    fast = CompiledConeModel(ConeModel(with_rate)).solve(
        cone, s.host, s.threat, s.velocity, weights, refs
    )
    # A fresh model, built and solved through cvxpy for this instance alone.
    fresh = ConeModel(with_rate)
    fresh.update(cone, s.host, s.threat, s.velocity, weights, refs)
    fresh.problem.solve(solver=cp.CLARABEL)
    if fresh.problem.status == cp.UNBOUNDED:
        assert fast.status == "unbounded"
        return
    assert fresh.problem.status == cp.OPTIMAL and fast.status == "optimal"
    # Both are Clarabel at its default tolerances (1e-8 relative gap), fed the
    # same data: they agree far inside those tolerances.
    assert fast.objective == pytest.approx(fresh.problem.value, abs=1e-9)
    scale = max(1.0, np.linalg.norm(fresh.X.value))
    np.testing.assert_allclose(fast.X, fresh.X.value, atol=1e-6 * scale)
    assert fast.duality_gap < 1e-6


def test_one_compiled_model_serves_many_cones_in_turn():
    ex = paper.EXAMPLES[4]
    weights = Weights.coerce(ex.weights)
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, weights)
    cones = planner.cones(ex.ellipses, paper.THREAT, ex.threat_velocity, ex.dt)
    compiled = CompiledConeModel(ConeModel(True))
    for _ in range(3):  # interleaved re-solves with updated data
        for cone in cones:
            args = (cone, paper.HOST, paper.THREAT, ex.threat_velocity, weights, References())
            a = compiled.solve(*args)
            b = compiled.solve_cvxpy(*args)
            np.testing.assert_allclose(a.X, b.X, atol=1e-6)


def test_planners_share_the_compiled_map_but_not_their_solvers():
    # Two planners with different camera poses, used in turn: each keeps its own
    # Clarabel solver, so interleaving changes nothing.
    from conftest import random_scenario

    rng = np.random.default_rng(42)
    scenarios = [random_scenario(rng) for _ in range(2)]
    planners = [Planner(s.camera, s.lam, (0.4, 0.2, 0.2, 0.2)) for s in scenarios]

    def run(k):
        s = scenarios[k]
        return planners[k].plan([s.ellipse], s.host, s.threat, s.velocity, s.dt).cones[0]

    alone = [run(0), run(1)]
    interleaved = [run(0), run(1), run(0), run(1)]
    for k, plan in enumerate(interleaved):
        ref = alone[k % 2]
        assert plan.status == ref.status
        if ref.found:
            # Not bit-identical: after update() Clarabel keeps internal scaling from
            # earlier data, so its iterates differ within its 1e-8 relative
            # tolerances (a repeated same-data solve moves X by ~5e-9 m at 30 m).
            scale = max(1.0, float(np.linalg.norm(ref.position)))
            np.testing.assert_allclose(plan.position, ref.position, atol=1e-6 * scale)
            assert plan.cost == pytest.approx(ref.cost, abs=1e-7)
    assert planners[0]._compiled[True]._map is planners[1]._compiled[True]._map
    assert planners[0]._compiled[True]._solver is not planners[1]._compiled[True]._solver
