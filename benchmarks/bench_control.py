"""Control-layer speed, side by side: ``python benchmarks/bench_control.py``.

Targets, measured in this one run on the same inputs:

- ``TrackingMPC.solve`` (N = 20, ΔT = 0.1 s; one OSQP solver updated and warm
  started) at least 3× faster per call than ``qpsolvers.solve_qp(..., solver="osqp")``
  on the same QP (a new solver each call), and at least 30× faster than the same
  QP built in cvxpy per call;
- ``Planner.plan_horizon`` with 20 steps: at most 3 ms per cone, and at least 10×
  faster than building the horizon problem in cvxpy per call.

It also times ``plan_horizon`` with an uncertain apex beside the same model built in
cvxpy per call (no target).

Every target missed is named on its line and at the end.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import qpsolvers
import scipy.sparse as sp
from _timing import median_s, report, run_benchmark

from conic_planner import Planner, paper
from conic_planner.planning.horizon import horizon_problem
from conic_planner.tracking.control import TrackingMPC

MISSED: list[str] = []


def verdict(name: str, ok: bool) -> str:
    if not ok:
        MISSED.append(name)
    return "met" if ok else f"MISSED: {name}"


def cvxpy_mpc(mpc, p0, v0, ref, ref_v):
    """The tracking QP written in cvxpy and solved with OSQP, per call."""
    n, T = mpc.horizon, mpc.dt
    P, V, A = cp.Variable((n + 1, 3)), cp.Variable((n + 1, 3)), cp.Variable((n, 3))
    cons = [P[0] == p0, V[0] == v0, P[1:] == P[:-1] + T * V[:-1] + T * T / 2 * A]
    cons += [V[1:] == V[:-1] + T * A, cp.abs(V[1:]) <= mpc.max_speed, cp.abs(A) <= mpc.max_accel]
    cost = (
        mpc.position_weight * cp.sum_squares(P[1:] - ref)
        + mpc.velocity_weight * cp.sum_squares(V[1:] - ref_v)
        + mpc.accel_weight * cp.sum_squares(A)
    )
    cp.Problem(cp.Minimize(cost), cons).solve(solver="OSQP", eps_abs=1e-7, eps_rel=1e-7)
    return A.value


def loop_cases(count: int):
    """The MPC's inputs along a closed loop: a reference moving at 3 m/s on a
    curve, the host integrated with each plan's first acceleration (the warm path
    is for exactly this: consecutive QPs that differ a little)."""
    mpc = TrackingMPC(0.1, 20, max_speed=8.0, max_accel=4.0)
    p, v = np.zeros(3), np.zeros(3)
    cases = []
    for i in range(count):
        t = 0.1 * (i + np.arange(1, 21))
        ref = np.column_stack([3 * t + 5, 5 * np.sin(0.3 * t), 2 * np.cos(0.2 * t)])
        ref_v = np.column_stack([np.full(20, 3.0), 1.5 * np.cos(0.3 * t), -0.4 * np.sin(0.2 * t)])
        cases.append((p.copy(), v.copy(), ref, ref_v))
        a = mpc.solve(p, v, ref, ref_v).first_accel
        p, v = p + 0.1 * v + 0.005 * a, v + 0.1 * a
    return cases


def mpc_rows(repeat: int) -> None:
    cases = loop_cases(repeat)
    mpc = TrackingMPC(0.1, 20, max_speed=8.0, max_accel=4.0)
    mpc.solve(*cases[0])
    it = iter(range(10**9))
    warm = median_s(lambda: mpc.solve(*cases[next(it) % len(cases)]), repeat - 1)

    def per_call_qpsolvers(case):
        P, q, A, lo, hi, _ = mpc.qp(*case)
        eq = lo == hi
        G = sp.vstack([A[~eq], -A[~eq]], format="csc")
        h = np.concatenate([hi[~eq], -lo[~eq]])
        keep = np.isfinite(h)
        return qpsolvers.solve_qp(
            P,
            q,
            G[keep],
            h[keep],
            A[eq],
            lo[eq],
            solver="osqp",
            eps_abs=1e-7,
            eps_rel=1e-7,
            polishing=True,
        )

    it = iter(range(10**9))
    ref = median_s(lambda: per_call_qpsolvers(cases[next(it) % len(cases)]), max(20, repeat // 4))
    it = iter(range(10**9))
    cvx = median_s(lambda: cvxpy_mpc(mpc, *cases[next(it) % len(cases)]), max(10, repeat // 20))
    print("TrackingMPC, N = 20, ΔT = 0.1 s, along a closed loop, median per call:")
    print(f"  warm OSQP (update + solve)            {warm * 1e6:9.0f} µs")
    r1, r2 = ref / warm, cvx / warm
    print(
        f"  qpsolvers.solve_qp(solver='osqp')     {ref * 1e6:9.0f} µs  {r1:5.1f}x "
        f"(target ≥ 3x: {verdict('MPC vs qpsolvers', r1 >= 3)})"
    )
    print(
        f"  cvxpy, built and solved per call      {cvx * 1e6:9.0f} µs  {r2:5.1f}x "
        f"(target ≥ 30x: {verdict('MPC vs cvxpy', r2 >= 30)})"
    )


def solve_in_cvxpy(planner, plans, options=None) -> None:
    """Build each plan's horizon problem in cvxpy (Ex V's host, threat and motion,
    ΔT = 0.5 s, 6 m/s) and solve it with Clarabel: the route without the fast path."""
    ex = paper.EXAMPLES[4]
    for plan in plans:
        problem, _, _ = horizon_problem(
            plan.cones,
            paper.HOST,
            paper.THREAT,
            np.array(ex.threat_velocity, float),
            0.5,
            6.0 * 0.5,
            planner.weights,
            planner.refs,
            planner.min_standoff,
            100.0,
            options,
        )
        problem.solve(solver="CLARABEL")


def horizon_rows(repeat: int) -> None:
    ex = paper.EXAMPLES[4]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    args = (ex.ellipses, paper.THREAT, ex.threat_velocity, 0.5, 20, 6.0)
    result = planner.plan_horizon(*args, host=paper.HOST)
    cones = len(result.plans)
    t = median_s(lambda: planner.plan_horizon(*args, host=paper.HOST), repeat)

    def cvxpy_per_call():
        solve_in_cvxpy(planner, planner.plan_horizon(*args, host=paper.HOST).plans)

    cvx = median_s(cvxpy_per_call, max(5, repeat // 10)) - t  # minus the plan inside
    per_cone = t / cones
    print(f"\nplan_horizon, 20 steps, Ex V's scene and motion ({cones} cones), median per call:")
    print(
        f"  plan_horizon                          {t * 1e3:9.3f} ms  ({per_cone * 1e3:.3f} ms per "
        f"cone; target ≤ 3 ms: {verdict('horizon per cone', per_cone <= 3e-3)})"
    )
    ratio = cvx / t
    print(
        f"  cvxpy, built and solved per call      {cvx * 1e3:9.3f} ms  {ratio:5.1f}x "
        f"(target ≥ 10x: {verdict('horizon vs cvxpy', ratio >= 10)})"
    )


def robust_horizon_rows(repeat: int) -> None:
    """The same horizon with an uncertain apex (the closed loop's cone-horizon
    default): plan_horizon's own standard form against the same model built in
    cvxpy (``horizon_problem`` with the options) and solved per call. No target."""
    from conic_planner.model.options import ExtendedOptions
    from conic_planner.model.uncertainty import ApexUncertainty

    ex = paper.EXAMPLES[4]
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    cov = np.diag([0.5, 0.5, 2.0]) ** 2  # [m²]: the filter's order of magnitude
    args = (ex.ellipses, paper.THREAT, ex.threat_velocity, 0.5, 10, 6.0)
    kw = {"host": paper.HOST, "threat_covariance": cov}
    result = planner.plan_horizon(*args, **kw)
    options = ExtendedOptions(planner.robustness, planner.flight_cost, ApexUncertainty(cov))
    t = median_s(lambda: planner.plan_horizon(*args, **kw), repeat)
    cvx = median_s(lambda: solve_in_cvxpy(planner, result.plans, options), max(3, repeat // 10))
    found = sum(p.found for p in result.plans)
    print(
        f"\nplan_horizon with an uncertain apex, 10 steps ({len(result.plans)} cones, "
        f"{found} planned), median per call:"
    )
    print(f"  plan_horizon                          {t * 1e3:9.3f} ms")
    print(f"  cvxpy, built and solved per call      {cvx * 1e3:9.3f} ms  {cvx / t:5.1f}x")


def main() -> int:
    mpc_rows(400)
    horizon_rows(60)
    robust_horizon_rows(30)
    return report(MISSED)


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_control.py", "Control: the MPC and the horizon"))
