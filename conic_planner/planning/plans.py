"""A :class:`~conic_planner.ConePlan` from a position found by any method: the
solver's point moved onto its cone when it misses by Clarabel's tolerance, its
status, cost, margins and solver figures."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from conic_planner.geometry.cone import EllipticCone
from conic_planner.model.costs import CostTerms
from conic_planner.planning.results import ConePlan
from conic_planner.socp.solvers import SolveOutcome

__all__ = ["REPAIR", "into_cone", "make_plan"]

#: The largest move :func:`into_cone` makes, relative to the point's distance from
#: the apex: 100 times Clarabel's feasibility tolerance (10⁻⁸) in the scaled model.
REPAIR = 1e-6


def into_cone(
    outcome: SolveOutcome, cone: EllipticCone, min_standoff: float, length: float = 0.0
) -> SolveOutcome:
    """The solver's point, moved onto its cone and its stand-off when it lies just
    outside them.

    Clarabel meets its constraints to a relative tolerance (10⁻⁸ in scaled
    variables), so an optimum on the cone's surface or on the stand-off plane can
    miss it by that much times ``‖H‖``: millimetres on a narrow cone a kilometre
    away. With ``X = X̂t + v (p0 + M u − X̂t)`` (eq. (7)) a miss of the cone is
    ``‖u‖ = 1 + κ``; the point is moved to ``u/‖u‖`` at the same v, which keeps
    ``nᵀ(X − X̂t)`` (``nᵀM = 0``). A miss of the stand-off is then mended by
    scaling ``X − X̂t`` about the apex (the cone is a cone, so it stays inside).
    Both moves are made only when they move the point by at most
    :data:`REPAIR` of its distance to the apex; a larger miss is ``"inaccurate"``.

    With no stand-off (``min_standoff = 0``) the optimum can be the apex itself, the
    cone's vertex, where an interior-point method converges slowly: a point within
    :data:`REPAIR` of ``length`` [m] (the SOCP's length scale, the host's distance
    to the apex) of the apex is taken to be the apex.
    """
    if outcome.X is None:
        return outcome
    a, n, H = cone.kernel_data
    x0, x1, x2 = outcome.X.tolist()
    Y = [x0 - a[0], x1 - a[1], x2 - a[2]]
    nY = n[0] * Y[0] + n[1] * Y[1] + n[2] * Y[2]
    w0 = H[0] * Y[0] + H[1] * Y[1] + H[2] * Y[2]
    w1 = H[3] * Y[0] + H[4] * Y[1] + H[5] * Y[2]
    wn = math.sqrt(w0 * w0 + w1 * w1)
    if -nY - wn >= 0.0 and -nY >= min_standoff:
        return outcome  # the usual case: in its cone and past the stand-off
    distance = math.sqrt(Y[0] * Y[0] + Y[1] * Y[1] + Y[2] * Y[2])
    if min_standoff == 0.0 and distance <= REPAIR * length:
        return replace(outcome, X=np.array(a))  # the vertex, within Clarabel's accuracy
    if nY >= 0.0:
        return _inaccurate(outcome, "Clarabel's point lies on the far side of the apex")
    if -nY - wn < 0.0:
        u_norm = wn / -nY  # ‖u‖, from H Y = D v u and nᵀY = D v
        D = cone.plane_distance
        v = nY / D
        keep = (1.0 - 1e-12) / u_norm
        du0, du1 = w0 / (D * v) * (1.0 - keep), w1 / (D * v) * (1.0 - keep)
        M = cone.directrix.tolist()
        moved = [v * (M[r][0] * du0 + M[r][1] * du1) for r in range(3)]
        shift = math.sqrt(moved[0] ** 2 + moved[1] ** 2 + moved[2] ** 2)
        if shift > REPAIR * distance:
            return _inaccurate(
                outcome,
                f"Clarabel's point lies outside its cone by ‖u‖ − 1 = {u_norm - 1:.2g} "
                f"({shift:.2g} m from it)",
            )
        Y = [Y[r] - moved[r] for r in range(3)]
    if -nY < min_standoff:
        stretch = min_standoff / -nY
        if stretch - 1.0 > REPAIR:
            return _inaccurate(
                outcome, f"Clarabel's point misses the stand-off by {stretch - 1:.2g}"
            )
        Y = [y * stretch * (1.0 + 1e-12) for y in Y]
    return replace(outcome, X=np.array([a[0] + Y[0], a[1] + Y[1], a[2] + Y[2]]))


def _inaccurate(outcome: SolveOutcome, message: str) -> SolveOutcome:
    return replace(outcome, status="inaccurate", X=None, message=message)


def make_plan(
    index,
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
    robust_margin=None,
) -> ConePlan:
    """A :class:`ConePlan` from a position (or None), its terms, cost and margin (and
    its robust margin, under a threat covariance)."""
    solved = {"threat": threat, "threat_velocity": velocity}
    if robust_margin is not None:
        solved["robust_margin"] = robust_margin
    if outcome is not None:
        solved |= {
            "clarabel_time": outcome.clarabel_time,
            "iterations": outcome.iterations,
            "duality_gap": outcome.duality_gap,
            "primal_residual": outcome.primal_residual,
            "dual_residual": outcome.dual_residual,
        }
    wall = share + (outcome.clarabel_time if outcome is not None else 0.0)
    if X is None:
        status = outcome.status if outcome is not None else "solver_error"
        if status == "unbounded":
            message = (
                "the cost is unbounded below on this cone: the robustness pull (w2) "
                "outweighs proximity (w1) and rate (w3) along the cone; raise w1 or w3"
            )
        else:
            message = f"no plan for this cone: {outcome.message if outcome else status}"
        return ConePlan(index, status, cone, method, wall, inside=inside, message=message, **solved)
    if not math.isfinite(cost):
        if inside:
            status = "outside_rate_domain"
            message = (
                "the host is inside this cone but its axis point is ‖X − Xt‖ ≥ λ from "
                "the threat, outside the rate term's domain (eq. (11))"
            )
        else:
            status, message = "numerical_error", "the cost is not finite at the solver's point"
        return ConePlan(index, status, cone, method, wall, inside=inside, message=message, **solved)
    X = np.array(X, dtype=float)
    X.setflags(write=False)
    return ConePlan(
        index=index,
        status="optimal",
        cone=cone,
        method=method,
        wall_time=wall,
        cost=cost,
        position=X,
        terms=CostTerms(*terms),
        inside=inside,
        cone_margin=margin,
        **solved,
    )
