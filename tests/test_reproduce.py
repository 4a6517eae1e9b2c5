"""Table 4 of the paper, reproduced from Table 3's ellipses.

Table 3 rounds the ellipses to whole pixels, so even an exact model cannot match
Table 4 exactly: with Table 3's values an exact model lands within 0.0063 in J and
1.94 m in X. The bounds below (0.01, 2.5 m) leave no room for a wrong
model: e.g. dropping the rate term moves Ex V's costs by ≈ 0.06, and a sign error
in the robustness term moves every X by tens of metres.
"""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import Planner, paper

J_TOL = 0.01
X_TOL = 2.5  # m


@pytest.fixture(scope="module")
def results():
    out = {}
    for ex in paper.EXAMPLES:
        planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
        out[ex.name] = planner.plan(
            ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt
        )
    return out


@pytest.mark.parametrize("ex", paper.EXAMPLES, ids=lambda e: f"Ex{e.name}")
def test_selected_cone_matches_paper(ex, results):
    result = results[ex.name]
    assert result.status == "optimal"
    assert result.best_index == ex.selected
    assert result.best is result.cones[ex.selected]


@pytest.mark.parametrize("ex", paper.EXAMPLES, ids=lambda e: f"Ex{e.name}")
def test_costs_and_positions_match_paper(ex, results):
    cones = results[ex.name].cones
    assert len(cones) == len(ex.costs)
    for cone, j_paper, x_paper in zip(cones, ex.costs, ex.positions, strict=True):
        assert cone.status == "optimal"
        assert not cone.inside
        assert abs(cone.cost - j_paper) <= J_TOL
        assert np.linalg.norm(cone.position - np.asarray(x_paper)) <= X_TOL


def test_paper_data_is_table_3_and_4():
    # Spot checks typed from the paper, so that an edit of paper.py is caught.
    b2 = paper.SCENES["B"][1]
    assert (b2.xc, b2.yc, b2.a, b2.b, b2.gamma_deg, b2.intensity) == (146, 160, 19, 15, -85, 255)
    assert paper.SCENES["C"][1].intensity == 199
    assert [ex.selected for ex in paper.EXAMPLES] == [0, 0, 1, 0, 0, 0, 0, 1]
    assert paper.EXAMPLES[4].threat_velocity == (0, -5, 2)
    assert paper.BACKGROUND_RANGE == 1000.0
    np.testing.assert_array_equal(paper.CAMERA.K, [[50, 0, 128], [0, 50, 128], [0, 0, 1]])
