"""The cvxpy model: DCP/DPP-checked, independent per call, and the same optimum as
the planner's own standard form (tests/test_solver.py compares the solves)."""

from __future__ import annotations

import numpy as np

from conic_planner import ConeModel, Planner, paper


def test_models_are_dcp_under_dpp():
    for with_rate in (False, True):
        model = ConeModel(with_rate)
        assert model.problem.is_dcp(dpp=True)
        # The cone, the proximity epigraph and the stand-off (+ two for the rate).
        assert len(model.problem.constraints) == (5 if with_rate else 3)


def test_rate_term_is_absent_where_w3_speed_sin_phi_is_zero():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
    cone = planner.cones(paper.SCENES["B"], paper.THREAT, [0, 0, 2], 1.0)[0]
    along_axis = planner.model(cone, paper.HOST, paper.THREAT, [0, 0, 2])
    sideways = planner.model(cone, paper.HOST, paper.THREAT, [0, -5, 2])
    assert "rate_ratio" not in str(along_axis) and "rate_ratio" in str(sideways)
    no_w3 = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.5, 0.5, 0.0, 0.0))
    assert "rate_ratio" not in str(no_w3.model(cone, paper.HOST, paper.THREAT, [0, -5, 2]))


def test_model_returns_an_independent_problem_per_call():
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    cones = planner.cones(paper.SCENES["B"], paper.THREAT, [0, -5, 2], 1.0)
    first = planner.model(cones[0], paper.HOST, paper.THREAT, [0, -5, 2])
    H_first = next(p for p in first.parameters() if p.name() == "H").value.copy()
    second = planner.model(cones[1], paper.HOST, paper.THREAT, [0, -5, 2])
    assert first is not second
    H_after = next(p for p in first.parameters() if p.name() == "H").value
    np.testing.assert_array_equal(H_after, H_first)  # the first problem is untouched
    assert not np.allclose(H_first, cones[1].soc_matrix)
    first.solve(solver="CLARABEL")
    second.solve(solver="CLARABEL")
    assert first.value != second.value


def test_parameter_names_match_their_keys():
    model = ConeModel(True)
    for key, parameter in model.parameters.items():
        assert parameter.name() == key
