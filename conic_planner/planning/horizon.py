"""Keeping the perspective over time: one SOCP per cone over a horizon (§III.E, §V).

The paper plans one position ΔT ahead; §V asks for "an actual trajectory" that
respects the host's limits. :meth:`Planner.plan_horizon` plans ``steps`` positions
``X_1 … X_N``, one per ΔT, for each background region: step k has the apex
``X̂t,k = Xt + k ΔT vt`` and the cone ``cone_k`` of the same region (the same world
ellipse) seen through it. Per cone it solves

.. math::

    \\min\\; &\\frac1N \\sum_{k=1}^N \\Big[\\frac{w_1}{d_{ref}} \\|X_k - X_{k-1}\\|
        + w_2 J_{robust,k}(X_k) + w_3 J_{rate,k}(X_k) + w_4 J_{vis}\\Big]
        + \\frac{w_e}{d_{ref}} \\sum_{k=1}^N s_k \\\\
    \\text{s.t.}\\; &\\|X_k - X_{k-1}\\| \\le v_{max} ΔT, \\quad
        \\|H_k (X_k - \\hat X_{t,k})\\| \\le -n^T (X_k - \\hat X_{t,k}) + s_k, \\quad
        s_k \\ge 0, \\quad n^T (X_k - \\hat X_{t,k}) \\le -σ,

with ``X_0`` the host, every term normalised as eq. (13), ``J_rate,k`` eq. (11)
with ``Xt + (k−1) ΔT vt`` as the current threat (so that step 1 is
:meth:`Planner.plan`'s term) and φ from the current optical axis, and the cone
membership softened by a slack ``s_k`` [m] priced by ``entry_weight`` (w_e): the
plan enters its cone as soon as the speed limit allows and stays in it. The
stand-off stays hard.

The problem's rows are :func:`~conic_planner.socp.program.cone_program`'s for N
stacked cones (centred on the host, lengths scaled by ``L``), with the options of
the planner (the flight cost, the cross-section clearance, an uncertain apex) as
additions, like a single cone's; without options the vectorised
:func:`~conic_planner.socp.rows.horizon_rows` builds the same rows.
:func:`horizon_problem` writes them in cvxpy, which checks them (DCP) the first
time each structure is solved.
"""

from __future__ import annotations

import time

import numpy as np

from conic_planner.exceptions import GeometryError, InputError
from conic_planner.geometry.cone import ConeBatch, ConeGeometry
from conic_planner.geometry.kernels import cross_speed
from conic_planner.geometry.regions import region_batches
from conic_planner.model.costs import (
    cost_term_values,
    present_terms,
    rate_term_present,
    total_of,
    weighted_total,
)
from conic_planner.model.options import extended_terms
from conic_planner.model.uncertainty import robust_margin
from conic_planner.planning.results import HorizonPlan, HorizonResult, select_best_of
from conic_planner.socp.program import Program, cone_program, length_scale
from conic_planner.socp.rows import horizon_layout, horizon_rows
from conic_planner.socp.solvers import (
    clarabel_settings,
    clarabel_status,
    largest,
    solve_once,
    solve_rescaled,
)
from conic_planner.validation import (
    MAX_DT,
    MAX_HORIZON_STEPS,
    MAX_HOST_SPEED,
    MIN_DT,
    as_in_range,
    as_int,
    as_positive,
)

__all__ = [
    "DEFAULT_ENTRY_WEIGHT",
    "SPEED_REPAIR",
    "check_horizon_limits",
    "check_horizon_model",
    "horizon_problem",
    "horizon_program",
    "horizon_regions",
    "nearest_in_ball_and_halfspace",
    "solve_horizon",
    "within_limits",
]

#: Default price w_e of the cone slack (per d_ref of slack, like proximity's w1):
#: far above the other terms' gradients (w1 ≤ 1, and robustness and rate change by
#: well under 1 per d_ref along a cone), so that no plan stays out of its cone to
#: save cost elsewhere.
DEFAULT_ENTRY_WEIGHT = 100.0

#: The largest excess over the speed limit :func:`within_limits` mends, relative
#: to the standard form's length scale L: 100 times Clarabel's feasibility
#: tolerance (10⁻⁸).
SPEED_REPAIR = 1e-6


# -- the model and its check ---------------------------------------------------------


_CHECKED: set[tuple] = set()


def horizon_program(
    cones,
    host,
    threat,
    threat_velocity,
    dt,
    max_speed_dt,
    weights,
    refs,
    min_standoff,
    entry_weight,
    options=None,
):
    """The horizon SOCP of one region as a
    :class:`~conic_planner.socp.program.Program` (the rows Clarabel solves), or a
    message when a step's confidence ellipsoid reaches the background plane.
    ``max_speed_dt`` is ``v_max ΔT`` [m]."""
    speed = cross_speed(cones[0].normal, threat_velocity)
    return cone_program(
        list(cones),
        host,
        threat,
        threat_velocity,
        weights,
        refs,
        min_standoff,
        options,
        speed=speed,
        with_rate=rate_term_present(weights, speed),
        dt=dt,
        max_step=max_speed_dt,
        entry_weight=entry_weight,
    )


def horizon_problem(
    cones,
    host,
    threat,
    threat_velocity,
    dt,
    max_speed_dt,
    weights,
    refs,
    min_standoff,
    entry_weight,
    options=None,
):
    """The horizon SOCP of one region in cvxpy, from the rows of
    :func:`horizon_program`: ``(problem, X, s)`` with ``X`` (steps, 3) the
    positions [m] and ``s`` the slacks over L (``s_k/L``). Its value is the
    objective of the module docstring; cvxpy checks it (DCP).

    Raises:
        GeometryError: if a step's confidence ellipsoid reaches the background
            plane (no cone holds every apex).
    """
    from conic_planner.model.cvxpy_models import program_problem  # cvxpy: on demand

    program = horizon_program(
        cones,
        host,
        threat,
        threat_velocity,
        dt,
        max_speed_dt,
        weights,
        refs,
        min_standoff,
        entry_weight,
        options,
    )
    if isinstance(program, str):
        raise GeometryError(f"no horizon model for this region: {program}")
    problem = program_problem(program)
    named = {v.name(): v for v in problem.variables()}
    slacks = [named[f"slack_{k}"] for k in range(program.steps)]
    return problem, named["X"], slacks


def check_horizon_model(key, build) -> None:
    """Check the cvxpy form of a horizon program for DCP once per structure
    ``key``; ``build()`` returns the program. :class:`~conic_planner.ModelError`
    if it is not DCP."""
    if key in _CHECKED:
        return
    from conic_planner.model.cvxpy_models import program_problem  # cvxpy: on demand

    program = build()
    if not isinstance(program, str):
        program_problem(program)  # raises ModelError if not DCP
    _CHECKED.add(key)


def within_limits(host, positions, cones, min_standoff: float, max_step: float, length: float):
    """``(positions, "")`` that keep the horizon's hard constraints, every move
    ``‖X_k − X_{k−1}‖ ≤ max_step`` = v_max ΔT [m] (``X_0`` the host) and every
    stand-off ``nᵀ(X_k − X̂t,k) ≤ −σ``, or ``(None, why)``.

    Clarabel meets each constraint to 10⁻⁸ of the problem's largest data, which for
    a host far from its cones is the length scale L [m] of the standard form, not
    the step: a move can exceed the limit by about 10⁻⁸ L, a large share of a
    short step. Where every excess is within :data:`SPEED_REPAIR` · ``length``,
    each position in turn is replaced by the nearest point that keeps its
    stand-off and its move from the one before (a ball and a half-space); a
    larger excess, or a step whose two sets do not meet, is no plan.
    """
    n = cones[0].normal
    offsets = np.array([float(n @ c.apex) - min_standoff for c in cones])  # nᵀX ≤ offset
    moves = np.linalg.norm(np.diff(np.vstack([host, positions]), axis=0), axis=1)
    deficit = positions @ n - offsets
    excess = max(float(np.max(moves)) - max_step, float(np.max(deficit)))
    if excess <= 0.0:
        return positions, ""  # the usual case
    if excess > SPEED_REPAIR * length:
        return None, (
            f"Clarabel's plan misses its speed limit or stand-off by {excess:.2g} m "
            f"(more than {SPEED_REPAIR:g} of the problem's length scale, {length:.3g} m)"
        )
    out = positions.copy()
    prev = host
    radius = max_step * (1.0 - 1e-12)
    for k in range(len(out)):
        offset = offsets[k] - 1e-12 * (abs(offsets[k]) + max_step)
        X = nearest_in_ball_and_halfspace(out[k], prev, radius, n, offset)
        if X is None:
            return None, f"no position of step {k + 1} keeps both its speed limit and stand-off"
        out[k] = prev = X
    return out, ""


def nearest_in_ball_and_halfspace(X, centre, radius: float, n, offset: float):
    """The point nearest ``X`` of ``{‖Y − centre‖ ≤ radius} ∩ {nᵀY ≤ offset}``
    (``n`` a unit vector), or None when they do not meet."""
    above = float(n @ X) - offset
    X1 = X - max(above, 0.0) * n  # onto the half-space
    if np.linalg.norm(X1 - centre) <= radius:
        return X1
    d = X - centre
    X2 = centre + d * (radius / float(np.linalg.norm(d)))  # onto the ball
    if float(n @ X2) <= offset:
        return X2
    gap = offset - float(n @ centre)  # the centre's distance below the plane
    if gap < -radius:
        return None
    c = centre + gap * n  # the circle where the plane cuts the ball
    rho = np.sqrt(max(radius * radius - gap * gap, 0.0))
    w = X - above * n - c  # X's projection onto the plane, from the circle's centre
    norm = float(np.linalg.norm(w))
    return c if norm == 0.0 else c + w * (rho / norm)


def numpy_horizon_cost(
    positions, slacks, cones, host, threat, threat_velocity, dt, weights, refs, entry_weight
) -> float:
    """The horizon objective at ``positions`` (NumPy): the plan's reported cost,
    each step's terms by the planner's own scalar evaluation of eq. (13)."""
    N = len(cones)
    speed = cross_speed(cones[0].normal, threat_velocity)
    apexes = np.array([c.apex for c in cones])
    axial = ((positions - apexes) @ cones[0].normal) / np.array([c.plane_distance for c in cones])
    X = positions.tolist()
    prev = [host.tolist(), *X[:-1]]
    current = (threat + dt * np.arange(N)[:, None] * threat_velocity).tolist()
    present = present_terms(weights)  # the weights taken apart once, not per step
    total = 0.0
    for k, c in enumerate(cones):
        terms = cost_term_values(
            X[k],
            prev[k],
            current[k],
            float(axial[k]),
            c.equivalent_radius,
            c.intensity,
            c.background_range,
            speed,
            refs,
        )
        total += total_of(present, terms)
    return total / N + entry_weight / refs.d_ref * float(np.sum(slacks))


def check_horizon_limits(dt, steps, max_speed, entry_weight):
    """``(ΔT [s], N, v_max [m/s], w_e)`` of a horizon plan, checked against the
    package's limits (:data:`~conic_planner.validation.MIN_DT`,
    :data:`~conic_planner.validation.MAX_HORIZON_STEPS`,
    :data:`~conic_planner.validation.MAX_HOST_SPEED`); ``entry_weight=None`` is
    :data:`DEFAULT_ENTRY_WEIGHT`."""
    dt = as_in_range("dt", dt, MIN_DT, MAX_DT, GeometryError, " s")
    steps = as_int("steps", steps, 1)
    if steps > MAX_HORIZON_STEPS:
        raise InputError(f"steps must be at most {MAX_HORIZON_STEPS}, got {steps}")
    max_speed = as_positive("max_speed", max_speed, InputError, MAX_HOST_SPEED)
    w_e = (
        DEFAULT_ENTRY_WEIGHT
        if entry_weight is None
        else as_positive("entry_weight", entry_weight, InputError, 1e9)
    )
    return dt, steps, max_speed, w_e


def horizon_regions(camera, ellipses, lam, ranges, threat, velocity, dt: float, steps: int):
    """Per region, its cones at the predicted apexes ``X̂t + k ΔT vt``, k = 1..N, on
    the plane λ (``ranges`` None) or on each region's λ_i; a region without a cone
    is its ``(status, message)``."""
    apexes = [threat + k * dt * velocity for k in range(1, steps + 1)]
    names = [f"predicted threat at step {k}" for k in range(1, steps + 1)]
    if ranges is None:
        batches = ConeBatch.build_many(camera, ellipses, lam, apexes, names)
        return [tuple(b.cones[i] for b in batches) for i in range(len(ellipses))]
    return [
        r if isinstance(r, tuple) else tuple(b.cones[0] for b in r)
        for r in region_batches(camera, ellipses, ranges, apexes, names)
    ]


def solve_horizon(
    planner,
    regions,
    host,
    threat,
    velocity,
    dt,
    steps,
    max_speed,
    entry_weight,
    t_start,
    options=None,
) -> HorizonResult:
    """Every region's horizon SOCP (see the module docstring); inputs validated by
    :meth:`Planner.plan_horizon`. ``regions[i]`` holds region i's cones of steps
    1 … N, or ``(status, message)`` for a region without a plan."""
    plans = []
    speed = None
    for i, cones in enumerate(regions):
        if isinstance(cones[0], str):
            status, message = cones
            plans.append(_no_plan(i, status, message, dt, threat, velocity, host))
            continue
        if speed is None:
            speed = cross_speed(cones[0].normal, velocity)  # ‖vt‖ sin φ, the current axis
        if options is not None and not options.default:
            plan = _solve_extended_horizon(
                planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
            )
            plans.append(plan)
            continue
        plans.append(
            _solve_paper_horizon(
                planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, speed
            )
        )
    best_index, status, message = select_best_of(plans)
    return HorizonResult(tuple(plans), best_index, status, message, time.perf_counter() - t_start)


def _solve_paper_horizon(
    planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, speed
) -> HorizonPlan:
    """One region's horizon in the paper's model: the vectorised rows of
    :func:`~conic_planner.socp.rows.horizon_rows` through the planner's horizon
    solver (updated in place), the cost re-evaluated in NumPy."""
    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    steps = len(cones)
    with_rate = rate_term_present(weights, speed)
    check_horizon_model(
        (steps, with_rate),
        lambda cones=cones: horizon_program(
            cones, host, threat, velocity, dt, max_speed * dt, weights, refs, sigma, 1.0
        ),
    )
    apexes = [c.apex for c in cones]
    apexes_arr = np.array(apexes)
    soc_stack = np.array([c.soc_matrix for c in cones])  # (N, 2, 3)
    L = length_scale(host, apexes[0], sigma, cones[0].plane_distance)
    q, A, b, _ = horizon_rows(
        steps,
        with_rate,
        apexes,
        cones,
        host,
        threat,
        velocity,
        dt,
        speed,
        max_speed,
        weights,
        refs,
        sigma,
        entry_weight,
        L,
        soc_stack,
    )
    scale = largest(q)
    solver = planner.solvers.horizon(steps, with_rate)
    status, x, iterations, elapsed, why = solver.solve(q / scale, A, b)
    common = dict(
        cones=cones,
        dt=dt,
        threat=threat,
        threat_velocity=velocity,
        host=host,
        clarabel_time=elapsed,
        iterations=iterations,
    )
    if x is None:
        message = f"no plan for this region: Clarabel status {why or status}"
        return HorizonPlan(i, status, message=message, **common)
    nb = horizon_layout(steps, with_rate)[0]
    Y = x.reshape(steps, nb)
    positions, why = within_limits(host, host + L * Y[:, 0:3], cones, sigma, max_speed * dt, L)
    if positions is None:
        return HorizonPlan(i, "inaccurate", message=why, **common)
    Ys = positions - apexes_arr
    # EllipticCone.margin of every step at once: −nᵀY − ‖H Y‖.
    margins = -(Ys @ cones[0].normal) - np.linalg.norm(
        np.einsum("kij,kj->ki", soc_stack, Ys), axis=1
    )
    slacks = np.maximum(-margins, 0.0)
    inside = margins >= -1e-7 * (1.0 + np.linalg.norm(Ys, axis=1))  # margin_tolerance
    slacks[inside] = 0.0
    cost = numpy_horizon_cost(
        positions, slacks, cones, host, threat, velocity, dt, weights, refs, entry_weight
    )
    if not np.isfinite(cost):
        return HorizonPlan(i, "numerical_error", message="the cost is not finite", **common)
    positions.setflags(write=False)
    entry = int(np.argmax(inside)) + 1 if inside.any() else None
    return HorizonPlan(
        i, "optimal", positions=positions, cost=cost, entry_step=entry, slacks=slacks, **common
    )


def _no_plan(i, status, message, dt, threat, velocity, host) -> HorizonPlan:
    return HorizonPlan(
        i,
        status,
        cones=(),
        dt=dt,
        threat=threat,
        threat_velocity=velocity,
        host=host,
        message=message,
    )


def _solve_extended_horizon(
    planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
) -> HorizonPlan:
    """One region's horizon under the planner's options: the rows of
    :func:`horizon_program` (a fresh solver per region, since the rows depend on
    the options and the cones), the cost re-evaluated in NumPy. The cvxpy form
    is checked DCP once per structure."""
    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    common = dict(cones=cones, dt=dt, threat=threat, threat_velocity=velocity, host=host)
    program = horizon_program(
        cones,
        host,
        threat,
        velocity,
        dt,
        max_speed * dt,
        weights,
        refs,
        sigma,
        entry_weight,
        options,
    )
    if isinstance(program, str):
        return HorizonPlan(i, "infeasible", message=f"no plan for this region: {program}", **common)
    check_horizon_model((program.steps, program.names), lambda: program)
    settings = clarabel_settings(iterative_refinement_enable=False)
    seconds = []

    def once(rows, q):  # a solver for this program alone: its rows change shape
        sol, _, message, elapsed = solve_once(
            q, rows.matrix(), np.array(rows.b), rows.cones, settings
        )
        seconds.append(elapsed)
        if sol is None:
            raise RuntimeError(message)
        return sol

    try:
        sol, _, scales = solve_rescaled(program, once)
    except RuntimeError as exn:  # Clarabel raised: a status, never a raise
        common |= dict(clarabel_time=sum(seconds), iterations=0)
        return HorizonPlan(i, "solver_error", message=f"no plan for this region: {exn}", **common)
    status, message = clarabel_status(sol)
    x = Program.unscale(sol.x, scales) if status == "optimal" else None
    common |= dict(clarabel_time=sum(seconds), iterations=int(sol.iterations))
    if x is None or not np.all(np.isfinite(x)):
        if status == "optimal":
            status, message = "numerical_error", "Clarabel returned a non-finite point"
        return HorizonPlan(i, status, message=f"no plan for this region: {message}", **common)
    positions, why = within_limits(
        host, program.positions(x), cones, sigma, max_speed * dt, program.L
    )
    if positions is None:
        return HorizonPlan(i, "inaccurate", message=why, **common)
    speed = float(np.linalg.norm(np.cross(cones[0].normal, velocity)))
    prev = np.vstack([host, positions[:-1]])
    slacks = np.zeros(len(cones))
    inside = np.zeros(len(cones), bool)
    total = 0.0
    for k, c in enumerate(cones):
        geometry = ConeGeometry.of(c)
        current = threat + k * dt * velocity
        terms = extended_terms(positions[k], c, prev[k], current, speed, refs, options, geometry)
        total += weighted_total(weights, terms)
        need = max(0.0, -float(c.margin(positions[k])))
        if options.uncertainty is not None:
            need = max(need, -robust_margin(positions[k], c, options.uncertainty, geometry))
        tol = float(c.margin_tolerance(positions[k]))
        inside[k] = need <= tol
        slacks[k] = 0.0 if inside[k] else need
    cost = total / len(cones) + entry_weight / refs.d_ref * float(np.sum(slacks))
    if not np.isfinite(cost):
        return HorizonPlan(i, "numerical_error", message="the cost is not finite", **common)
    positions.setflags(write=False)
    entry = int(np.argmax(inside)) + 1 if inside.any() else None
    return HorizonPlan(
        i, "optimal", positions=positions, cost=cost, entry_step=entry, slacks=slacks, **common
    )
