"""The paper's model for every cone of one frame (§III.D–E): the §III.E axis rule
for the cones that hold the host, one SOCP for each of the others, then each
position's cost and cone margin, in scalar arithmetic (3-vectors and 2×3
matrices, where NumPy's per-call cost would exceed the work)."""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from conic_planner.geometry.kernels import axis_parameter, cross_speed, soc_margin
from conic_planner.model.costs import cost_term_values, rate_term_present, weighted_total
from conic_planner.planning.plans import into_cone, make_plan
from conic_planner.planning.results import ConePlan
from conic_planner.socp.rows import cone_problem_data
from conic_planner.socp.solvers import SolveOutcome

__all__ = ["plan_batch", "solve_cone"]


def solve_cone(planner, solver, batch, i, host_t, threat_t, transverse, with_rate) -> SolveOutcome:
    """Cone ``i``'s SOCP through Clarabel (see :mod:`conic_planner.socp.solvers`).

    Lengths are scaled by ``L = ‖Xh − X̂t‖``. A host far from a cone whose
    optimum lies near its apex leaves that optimum at ``‖Y‖ ≪ 1``, where
    Clarabel's tolerance of 10⁻⁸ in Y is coarse in metres: when the point then
    misses its cone by more than :func:`~conic_planner.planning.plans.into_cone`
    repairs, the cone is solved once more with L the optimum's own distance from
    the apex.
    """

    def solve(solver, length=None):
        q, A, b, L, scale, offset = cone_problem_data(
            batch,
            i,
            host_t,
            threat_t,
            transverse,
            planner.weights,
            planner.refs,
            planner.min_standoff,
            with_rate,
            length,
        )
        return solver.solve(q, A, b, batch.apex, L, scale, offset)

    first = solve(solver)
    reach = math.dist(host_t, batch.apex)  # the first solve's length scale
    outcome = into_cone(first, batch.cones[i], planner.min_standoff, reach)
    if outcome.status == "inaccurate" and first.X is not None:
        length = float(np.linalg.norm(first.X - batch.cones[i].apex))
        again = into_cone(solve(solver, length), batch.cones[i], planner.min_standoff, reach)
        outcome = replace(again, clarabel_time=again.clarabel_time + first.clarabel_time)
    return outcome


def plan_batch(planner, batch, host, threat, velocity, t_start) -> tuple[ConePlan, ...]:
    """Every cone's plan: §III.E for the cones that hold the host, one SOCP for
    each of the others; then each position's cost and cone margin.

    Scalar arithmetic throughout (3-vectors and 2x3 matrices): NumPy's
    per-call cost would exceed the work."""
    k = len(batch)
    if k == 0:
        return ()
    apex, n, D = batch.apex, batch.normal, batch.plane_distance
    a0, a1, a2 = apex
    n0, n1, n2 = n
    sigma, lam, refs = planner.min_standoff, batch.background_range, planner.refs
    host_t, threat_t = tuple(host.tolist()), tuple(threat.tolist())
    transverse = cross_speed(n, velocity)  # ‖vt‖ sin φ, eq. (11)
    with_rate = rate_term_present(planner.weights, transverse)
    solver = planner.solvers.cone[with_rate]
    yh = (host_t[0] - a0, host_t[1] - a1, host_t[2] - a2)
    v_standoff = -sigma / D
    found = []
    for i in range(k):
        H = batch.soc_rows[i]
        inside = soc_margin(H, n, yh) >= 0.0
        outcome = None
        if inside:
            # §III.E: the nearest axis point, v ≤ −σ/D (the stand-off).
            d0, d1, d2 = batch.axes[i]
            v = axis_parameter(batch.axes[i], yh, v_standoff)
            X = (a0 + v * d0, a1 + v * d1, a2 + v * d2)
        else:
            outcome = solve_cone(planner, solver, batch, i, host_t, threat_t, transverse, with_rate)
            X = None if outcome.X is None else tuple(outcome.X.tolist())
        found.append((i, inside, X, outcome))
    share = (time.perf_counter() - t_start) / k
    plans = []
    for i, inside, X, outcome in found:
        cone = batch.cones[i]
        terms = cost = margin = None
        if X is not None:
            Y = (X[0] - a0, X[1] - a1, X[2] - a2)
            terms = cost_term_values(
                X,
                host_t,
                threat_t,
                (n0 * Y[0] + n1 * Y[1] + n2 * Y[2]) / D,
                batch.equivalent_radii[i],
                batch.intensities[i],
                lam,
                transverse,
                refs,
            )
            cost = weighted_total(planner.weights, terms)
            margin = soc_margin(batch.soc_rows[i], n, Y)
        method = "axis" if inside else "socp"
        plans.append(
            make_plan(
                i,
                cone,
                X,
                terms,
                cost,
                margin,
                inside,
                method,
                outcome,
                share,
                threat,
                velocity,
            )
        )
    return tuple(plans)
