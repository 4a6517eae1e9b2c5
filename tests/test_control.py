"""The tracking MPC: the fast OSQP path against qpsolvers (solve_qp and Problem),
an independently written QP with the states as variables, and qpmpc; its limits,
its relaxed starts, the speed polytope, and bad input."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import qpsolvers
import scipy.sparse as sp

from conic_planner import InputError
from conic_planner.tracking.control import OSQP_SETTINGS, TrackingMPC, speed_polytope

N, T = 20, 0.1


def random_case(rng, max_speed=6.0):
    """A start within the limits (speed ≤ 0.7 v_max, inside the speed polytope)
    at least 3 m above the floor used below (world −Y is up), from which it can
    always stop in time, and a wandering reference."""
    ref = np.cumsum(rng.normal(0, 0.4, (N, 3)), axis=0) + rng.uniform(-15, 15, 3)
    ref_v = rng.normal(0, 1.0, (N, 3))
    v0 = rng.normal(size=3)
    v0 *= rng.uniform(0, 0.7 * max_speed) / np.linalg.norm(v0)
    p0 = rng.normal(0, 2, 3)
    p0[1] = -abs(p0[1])  # at or above altitude 0
    return p0, v0, ref, ref_v


def independent(mpc, p0, v0, ref, ref_v):
    """The MPC's problem written again from its docstring, states as variables,
    solved by Clarabel at tight tolerances: (cost, accelerations)."""
    n = mpc.horizon
    P, V, A = cp.Variable((n + 1, 3)), cp.Variable((n + 1, 3)), cp.Variable((n, 3))
    up = mpc.up
    cons = [P[0] == p0, V[0] == v0]
    for k in range(n):
        cons += [P[k + 1] == P[k] + mpc.dt * V[k] + mpc.dt**2 / 2 * A[k]]
        cons += [V[k + 1] == V[k] + mpc.dt * A[k]]
    cons += [cp.abs(V[1:]) <= mpc.max_speed, cp.abs(A) <= mpc.max_accel]
    if mpc.min_altitude is not None:
        cons += [P[1:] @ up >= mpc.min_altitude]
    if mpc.speed_norm:
        D, h = speed_polytope()
        cons += [V[1:] @ D.T <= h * mpc.max_speed]
    cost = (
        mpc.position_weight * cp.sum_squares(P[1:] - ref)
        + mpc.velocity_weight * cp.sum_squares(V[1:] - ref_v)
        + mpc.accel_weight * (cp.sum_squares(A) + (mpc.climb_weight - 1) * cp.sum_squares(A @ up))
    )
    problem = cp.Problem(cp.Minimize(cost), cons)
    problem.solve(solver="CLARABEL", tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11)
    return problem.value, A.value


OPTIONS = [
    {},
    {"climb_weight": 4.0},
    {"min_altitude": -3.0},
    {"speed_norm": True, "max_speed": 3.0},
    {"velocity_weight": 0.0, "accel_weight": 0.1, "max_accel": 1.0},
]


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("seed", range(4))
def test_fast_path_equals_an_independent_qp(options, seed):
    rng = np.random.default_rng(40 + seed)
    kwargs = {"max_speed": 6.0, "max_accel": 3.0, **options}
    mpc = TrackingMPC(T, N, **kwargs)
    case = random_case(rng, mpc.max_speed)
    plan = mpc.solve(*case)
    assert plan.status == "optimal", plan.message
    cost, acc = independent(mpc, *case)
    # OSQP stops at residuals of 1e-7 (OSQP_SETTINGS); where its polishing finds the
    # active set the solution is exact, where it does not (degenerate active sets)
    # the ADMM iterate is first-order accurate: on these instances J agrees with
    # Clarabel at 1e-11 to 1e-8 of its size and the accelerations to a few 1e-5
    # m/s²; 1e-4 m/s² is the bound.
    assert plan.cost == pytest.approx(cost, rel=1e-7)
    np.testing.assert_allclose(plan.accelerations, acc, atol=1e-4)
    assert_limits_and_dynamics(mpc, plan)


@pytest.mark.parametrize("options", [{}, {"min_altitude": -3.0, "speed_norm": True}])
def test_limits_changed_between_solves_hold_at_the_next(options):
    # The bounds of the QP are kept between calls: an MPC whose limits are changed
    # after a solve plans as one built with the new limits (the same QP; the two
    # solves start OSQP from different points, so they agree to its tolerances, see
    # test_fast_path_equals_an_independent_qp).
    rng = np.random.default_rng(7)
    mpc = TrackingMPC(T, N, **mpc_kwargs(options))
    case = far_case(rng, 2.0)
    assert mpc.solve(*case).status == "optimal"
    mpc.max_speed, mpc.max_accel = 2.0, 1.5
    if "min_altitude" in options:
        mpc.min_altitude = -1.0
    plan = mpc.solve(*case)
    fresh = TrackingMPC(T, N, **{**mpc_kwargs(options), "max_speed": 2.0, "max_accel": 1.5})
    if "min_altitude" in options:
        fresh.min_altitude = -1.0
    want = fresh.solve(*case)
    assert plan.status == want.status == "optimal"
    np.testing.assert_allclose(plan.accelerations, want.accelerations, atol=1e-4)
    assert_limits_and_dynamics(mpc, plan)


def assert_limits_and_dynamics(mpc, plan):
    """Limits and dynamics, recomputed from the plan itself (to the solvers'
    feasibility tolerances: OSQP's 1e-7 absolute plus relative, Clarabel's 1e-10)."""
    assert np.all(np.abs(plan.accelerations) <= mpc.max_accel + 1e-6)
    assert np.all(np.abs(plan.velocities[1:]) <= mpc.max_speed + 1e-6)
    np.testing.assert_allclose(np.diff(plan.velocities, axis=0), T * plan.accelerations, atol=1e-6)
    step = plan.positions[:-1] + T * plan.velocities[:-1] + T * T / 2 * plan.accelerations
    np.testing.assert_allclose(plan.positions[1:], step, atol=1e-6)
    if mpc.speed_norm:
        assert np.all(np.linalg.norm(plan.velocities[1:], axis=1) <= mpc.max_speed + 1e-6)
    if mpc.min_altitude is not None:
        assert np.all(plan.positions[1:] @ mpc.up >= mpc.min_altitude - 1e-6)


def mpc_kwargs(options):
    return {"max_speed": 6.0, "max_accel": 3.0, **options}


def far_case(rng, max_speed):
    """A start 60–150 m from a reference that barely moves: the host sprints, so
    nearly every speed and acceleration bound is active (a degenerate QP, on
    which OSQP's ADMM stalls for thousands of iterations)."""
    d = rng.normal(size=3)
    p0 = rng.normal(0, 2, 3)
    p0[1] = -abs(p0[1])
    ref = p0 + d / np.linalg.norm(d) * rng.uniform(60, 150)
    ref = ref + np.cumsum(rng.normal(0, 0.2, (N, 3)), axis=0)
    v0 = rng.normal(size=3)
    v0 *= rng.uniform(0, 0.7 * max_speed) / np.linalg.norm(v0)
    return p0, v0, ref, np.zeros((N, 3))


@pytest.mark.parametrize("options", OPTIONS)
@pytest.mark.parametrize("seed", range(3))
def test_a_qp_osqp_stalls_on_is_solved_by_clarabel(options, seed):
    rng = np.random.default_rng(70 + seed)
    mpc = TrackingMPC(T, N, **mpc_kwargs(options))
    case = far_case(rng, mpc.max_speed)
    plan = mpc.solve(*case)
    assert plan.status == "optimal", plan.message
    cost, acc = independent(mpc, *case)
    if plan.solver == "osqp":  # it converged within its limit: the bound above holds
        assert plan.iterations <= OSQP_SETTINGS["max_iter"]
    else:
        assert plan.solver == "clarabel" and plan.iterations > OSQP_SETTINGS["max_iter"]
    # Against the states-as-variables model at Clarabel's 1e-11: on these QPs the
    # accelerations agree to 7.2e-5 m/s² at worst (measured; the objective, 10³–10⁴
    # here, is flat in them, w_a = 0.01) and J to 3.4e-12 of its size.
    assert plan.cost == pytest.approx(cost, rel=1e-9)
    np.testing.assert_allclose(plan.accelerations, acc, atol=1e-4)
    assert_limits_and_dynamics(mpc, plan)
    # The next call, warm-started from where this one left OSQP, gives what a fresh
    # controller gives.
    case = random_case(rng, mpc.max_speed)
    again, fresh = mpc.solve(*case), TrackingMPC(T, N, **mpc_kwargs(options)).solve(*case)
    assert again.status == fresh.status == "optimal"
    np.testing.assert_allclose(again.accelerations, fresh.accelerations, atol=1e-4)


def test_clarabel_takes_over_in_the_fallbacks_counted():
    """Of 12 sprinting starts (far_case) OSQP stalls on most: the fallback is
    exercised, not only allowed."""
    rng = np.random.default_rng(90)
    mpc = TrackingMPC(T, N, 6.0, 3.0)
    solvers = [mpc.solve(*far_case(rng, 6.0)).solver for _ in range(12)]
    assert solvers.count("clarabel") >= 6


@pytest.mark.parametrize("seed", range(5))
def test_fast_path_equals_qpsolvers_solve_qp_and_problem(seed):
    rng = np.random.default_rng(50 + seed)
    mpc = TrackingMPC(T, N, 5.0, 2.0, climb_weight=2.0, min_altitude=-1.0)
    for _ in range(3):  # warm-started re-solves, each against a fresh solve
        case = random_case(rng, 5.0)
        plan = mpc.solve(*case)
        P, q, A, lo, hi, constant = mpc.qp(*case)
        A = A.toarray()
        eq = lo == hi
        G = np.vstack([A[~eq], -A[~eq]])
        h = np.concatenate([hi[~eq], -lo[~eq]])
        keep = np.isfinite(h)
        settings = {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True, "max_iter": 100000}
        x = qpsolvers.solve_qp(
            P,
            q,
            sp.csc_matrix(G[keep]),
            h[keep],
            sp.csc_matrix(A[eq]),
            lo[eq],
            solver="osqp",
            **settings,
        )
        sol = qpsolvers.solve_problem(mpc.problem(*case), solver="osqp", **settings)
        assert sol.found
        # Three OSQP solves of one QP, the MPC's at 1e-7 and warm-started, the references
        # cold at 1e-8: as in test_fast_path_equals_an_independent_qp, 1e-4 m/s².
        np.testing.assert_allclose(plan.accelerations.ravel(), x[: 3 * N], atol=1e-4)
        np.testing.assert_allclose(plan.accelerations.ravel(), sol.x[: 3 * N], atol=1e-4)
        assert plan.cost == pytest.approx(0.5 * x @ (P @ x) + q @ x + constant, rel=1e-7)


def test_isotropic_case_matches_qpmpc():
    from qpmpc import MPCProblem, solve_mpc

    rng = np.random.default_rng(3)
    w, wa = 1.0, 0.05
    mpc = TrackingMPC(T, N, 1e4, 2.0, position_weight=w, velocity_weight=w, accel_weight=wa)
    p0, v0, ref, ref_v = random_case(rng)
    plan = mpc.solve(p0, v0, ref, ref_v)
    A = np.block([[np.eye(3), T * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    B = np.vstack([T * T / 2 * np.eye(3), T * np.eye(3)])
    targets = np.hstack([np.vstack([np.r_[p0], ref[:-1]]), np.vstack([v0, ref_v[:-1]])])
    problem = MPCProblem(
        transition_state_matrix=A,
        transition_input_matrix=B,
        ineq_state_matrix=None,
        ineq_input_matrix=np.vstack([np.eye(3), -np.eye(3)]),
        ineq_vector=np.full(6, 2.0),
        nb_timesteps=N,
        terminal_cost_weight=w,
        stage_state_cost_weight=w,
        stage_input_cost_weight=wa,
        initial_state=np.r_[p0, v0],
        goal_state=np.r_[ref[-1], ref_v[-1]],
        target_states=targets,
    )
    # Clarabel's default tolerances (1e-8) leave qpmpc's answer 1.5e-3 m/s² off the
    # exact optimum on this instance (its condensed QP is ill-conditioned); at
    # 1e-11 it is exact, and against OSQP at 1e-7 the bound of the tests above holds.
    tight = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11}
    ref_plan = solve_mpc(problem, solver="clarabel", **tight)
    np.testing.assert_allclose(plan.accelerations.ravel(), ref_plan.inputs.ravel(), atol=1e-4)
    states = ref_plan.states.reshape(N + 1, 6)
    np.testing.assert_allclose(plan.positions, states[:, :3], atol=1e-4)
    np.testing.assert_allclose(plan.velocities, states[:, 3:], atol=1e-4)


@pytest.mark.parametrize("speed_norm", [False, True])
def test_a_start_above_the_speed_limit_is_relaxed_not_raised(speed_norm):
    n = 30
    mpc = TrackingMPC(T, n, max_speed=5.0, max_accel=2.0, speed_norm=speed_norm)
    v0 = np.array([9.0, -3.0, 1.0])
    plan = mpc.solve([0, 0, 0], v0, np.tile([30.0, 0, 0], (n, 1)), np.tile(v0, (n, 1)))
    assert plan.status == "relaxed_start" and "exceeds the speed limit" in plan.message
    # The bounds follow the braking trajectory: each axis slows as fast as a_max
    # allows towards the largest admissible velocity along v₀, then holds it.
    limit = 5.0 * (speed_polytope()[1] if speed_norm else 1.0)
    target = v0 * min(1.0, limit / np.linalg.norm(v0))
    k = np.arange(1, n + 1)[:, None]
    brake = np.sign(v0) * np.maximum(np.abs(v0) - k * T * 2.0, np.abs(target))
    # (1e-6: OSQP's feasibility tolerance.)
    assert np.all(np.abs(plan.velocities[1:]) <= np.maximum(5.0, np.abs(brake)) + 1e-6)
    assert np.all(np.abs(plan.velocities[-5:]) <= 5.0 + 1e-6)  # the limit holds in the end
    assert np.all(np.abs(plan.accelerations) <= 2.0 + 1e-6)


@pytest.mark.parametrize("speed_norm", [False, True])
def test_clarabel_alone_finds_the_infeasible_start_and_solves_it_relaxed(monkeypatch, speed_norm):
    """With OSQP stopped after one iteration every QP goes to Clarabel: its
    infeasibility certificate must lead to the relaxed start, as OSQP's does, and
    the relaxed plan must be the one OSQP gives when let run to convergence."""
    n = 30
    v0 = np.array([9.0, -3.0, 1.0])
    case = ([0, 0, 0], v0, np.tile([30.0, 0, 0], (n, 1)), np.tile(v0, (n, 1)))
    monkeypatch.setitem(OSQP_SETTINGS, "max_iter", 200000)
    osqp_plan = TrackingMPC(T, n, 5.0, 2.0, speed_norm=speed_norm).solve(*case)
    monkeypatch.setitem(OSQP_SETTINGS, "max_iter", 1)
    plan = TrackingMPC(T, n, 5.0, 2.0, speed_norm=speed_norm).solve(*case)
    assert osqp_plan.solver == "osqp" and plan.solver == "clarabel"
    assert plan.status == osqp_plan.status == "relaxed_start"
    assert "exceeds the speed limit" in plan.message
    # The same relaxed QP solved by both (OSQP at 1e-7: see the first tests).
    np.testing.assert_allclose(plan.accelerations, osqp_plan.accelerations, atol=1e-4)
    assert plan.cost == pytest.approx(osqp_plan.cost, rel=1e-7)


def test_speed_polytope_is_inscribed():
    D, h = speed_polytope()
    rng = np.random.default_rng(0)
    v = rng.normal(size=(200000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    dots = v @ D.T
    # Along each direction the polytope {D x ≤ h} ends at t = min over dⱼᵀv > 0 of
    # h/dⱼᵀv: never beyond the unit sphere, and never before radius h.
    t = np.min(np.where(dots > 0, h / np.where(dots > 0, dots, 1), np.inf), axis=1)
    assert t.max() <= 1.0 + 1e-12 and t.min() >= h - 1e-12
    assert h == pytest.approx(0.8864518862828912, rel=1e-12)


def test_bad_input_raises():
    with pytest.raises(InputError, match="dt must"):
        TrackingMPC(0.0, N, 5.0, 2.0)
    with pytest.raises(InputError, match="horizon must"):
        TrackingMPC(T, 0, 5.0, 2.0)
    with pytest.raises(InputError, match="max_speed must be > 0"):
        TrackingMPC(T, N, -1.0, 2.0)
    with pytest.raises(InputError, match="accel_weight must be > 0"):
        TrackingMPC(T, N, 5.0, 2.0, accel_weight=0.0)
    mpc = TrackingMPC(T, N, 5.0, 2.0)
    with pytest.raises(InputError, match=r"reference_positions must have shape \(20, 3\)"):
        mpc.solve([0, 0, 0], [0, 0, 0], np.zeros((19, 3)))
    with pytest.raises(InputError, match="velocity must be finite"):
        mpc.solve([0, 0, 0], [0, np.nan, 0], np.zeros((N, 3)))


def test_solving_lets_no_warning_out():
    import warnings

    mpc = TrackingMPC(T, N, 5.0, 2.0, speed_norm=True, min_altitude=-3.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for v in ([0, 0, 0], [9.0, 0, 0]):  # a regular start and a relaxed one
            assert mpc.solve([0, 0, 0], v, np.ones((N, 3))).found
    assert caught == []
