"""The planner's standard form of each cone SOCP against cvxpy's own solve of the
readable model (conic_planner.model.cvxpy_models), on random poses, hosts past the threat and
extreme magnitudes."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import WEIGHTS, outside_scenarios, random_covariance

from conic_planner import (
    Planner,
    paper,
)
from conic_planner.fixtures.scenarios import random_scenario
from conic_planner.socp.solvers import largest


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


def test_a_planner_reuses_its_extended_solvers_with_the_same_results():
    # The extended models' Clarabel solvers are kept per layout and updated in
    # place: a planner that has planned other cones before gives the plans a fresh
    # planner gives, on the same scenarios. Not bit for bit: Clarabel scales updated
    # data by the equilibration of the first problem it was set up with
    # (clarabel's data_updating.rs), so the two take different paths to its 1e-8
    # tolerances; J agrees to 7e-8 on these (measured; 1e-6 is the bound) and both
    # points are verified in their cones. Where J is flat the points differ by more
    # (up to 1.4 cm here), as any two solves within tolerance may.
    kwargs = {"robustness": "cross_section"}
    used = None
    compared = 0
    for s in outside_scenarios(41, 6):
        cov = random_covariance(np.random.default_rng(5), 0.5)
        if used is None:
            used = Planner(s.camera, s.background_range, WEIGHTS, **kwargs)
        fresh = Planner(s.camera, s.background_range, WEIGHTS, **kwargs)
        args = s.plan_args()
        frame = {"camera": s.camera, "background_range": s.background_range}
        for options in ({}, {"threat_covariance": cov}):
            got = used.plan(*args, **frame, **options).cones[0]
            want = fresh.plan(*args, **options).cones[0]
            assert got.status == want.status
            if want.found:
                assert got.verified and want.verified
                assert got.cost == pytest.approx(want.cost, rel=0, abs=1e-6)
                compared += 1
    assert compared >= 10
    assert len(used.solvers.rows) == 2  # one per layout, reused since


def test_largest_is_the_objectives_divisor():
    assert largest(np.array([0.5, -3.0, 2.0])) == 3.0
    assert largest(np.zeros(4)) == 1.0  # a feasibility problem keeps its q


def test_solve_rescaled_solves_again_only_past_the_reciprocal_limit():
    """solve_rescaled's contract on a program of two steps with a reciprocal ψ
    each (columns 3 and 8): a solution with ψ above RECIPROCAL_RESCALE is solved
    again with those columns scaled by ψ, and that one is returned with its
    scales unless it is not solved; a solution within the limit is solved once."""
    from types import SimpleNamespace

    from conic_planner.socp.solvers import RECIPROCAL_RESCALE, solve_rescaled

    class Two:
        names, steps, width = ("y0", "y1", "y2", "reciprocal", "t"), 2, 5

        def __init__(self, q):
            self.q, self.rows = np.asarray(q, float), "rows"

        def column(self, k, name):
            return k * self.width + self.names.index(name)

        def rescaled(self, scales):
            q = self.q.copy()
            for j, s in scales.items():
                q[j] *= s
            out = Two(q)
            out.rows = ("scaled", tuple(sorted(scales.items())))
            return out

    big = 2.0 * RECIPROCAL_RESCALE
    q = np.array([1.0, 0, 0, 4.0, 0, 0, 0, 0, 0.5, 0])
    for psi, second, calls, returned in (
        ((0.5 * RECIPROCAL_RESCALE, 1.0), "Solved", 1, {}),
        ((big, 1.0), "Solved", 2, {3: big}),
        ((big, big), "Solved", 2, {3: big, 8: big}),
        ((big, 1.0), "NumericalError", 2, {}),
    ):
        seen = []

        def solve(rows, q_scaled, psi=psi, second=second, seen=seen):
            x = np.zeros(10)
            x[3], x[8] = psi
            sol = SimpleNamespace(status="Solved" if not seen else second, x=x)
            seen.append((rows, q_scaled, sol))
            return sol

        sol, divisor, scales = solve_rescaled(Two(q), solve)
        assert len(seen) == calls and scales == returned
        assert sol is seen[1 if scales else 0][2]
        np.testing.assert_array_equal(seen[0][1], q / 4.0)  # q over its largest |q_j|
        if calls == 2:
            over = {j: v for j, v in ((3, psi[0]), (8, psi[1])) if v > RECIPROCAL_RESCALE}
            wanted = Two(q).rescaled(over)
            assert seen[1][0] == wanted.rows
            np.testing.assert_array_equal(seen[1][1], wanted.q / np.abs(wanted.q).max())
        assert divisor == (np.abs(Two(q).rescaled(scales).q).max() if scales else 4.0)


def test_clarabel_status_names_every_status_and_why():
    from types import SimpleNamespace

    from conic_planner.socp.solvers import CLARABEL_STATUS, clarabel_status

    for name, status in CLARABEL_STATUS.items():
        got = clarabel_status(SimpleNamespace(status=name))
        assert got == (status, "" if status == "optimal" else f"Clarabel status {name}")
    assert clarabel_status(SimpleNamespace(status="Unheard")) == (
        "solver_error",
        "Clarabel status Unheard",
    )
