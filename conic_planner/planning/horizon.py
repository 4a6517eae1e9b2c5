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

The problem is written in Clarabel's standard form (centred on the host, lengths
scaled by ``L``), like the single-cone model of :mod:`conic_planner.socp.solvers`, and
under the planner's options (the flight cost, the cross-section clearance, an
uncertain apex) like :func:`conic_planner.planning.extended.solve_extended`;
:func:`horizon_problem` writes the same problem in cvxpy, which checks it (DCP)
the first time each structure is solved and which the tests solve as the
reference.
"""

from __future__ import annotations

import time

import numpy as np

from conic_planner.exceptions import ModelError
from conic_planner.geometry.camera import Camera
from conic_planner.geometry.cone import ConeBatch, ConeGeometry
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.geometry.kernels import cross_speed
from conic_planner.model.costs import (
    References,
    Weights,
    cost_term_values,
    present_terms,
    rate_term_present,
    total_of,
    weighted_total,
)
from conic_planner.model.options import extended_terms
from conic_planner.model.uncertainty import robust_bound, robust_margin
from conic_planner.planning.results import HorizonPlan, HorizonResult, select_best_of
from conic_planner.socp.rows import extended_horizon_rows, horizon_layout, horizon_rows
from conic_planner.socp.solvers import clarabel_settings, solve_once

__all__ = [
    "DEFAULT_ENTRY_WEIGHT",
    "SPEED_REPAIR",
    "horizon_problem",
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


# -- the standard form ------------------------------------------------------------------


_CHECKED: set[tuple[int, bool]] = set()


def check_horizon_model(steps: int, with_rate: bool) -> None:
    """Check the cvxpy form of the horizon problem (:func:`horizon_problem`) for DCP
    once per structure, on unit data; :class:`~conic_planner.ModelError` if not."""
    key = (steps, with_rate)
    if key in _CHECKED:
        return
    problem = horizon_problem(
        _unit_cones(steps),
        np.zeros(3),
        np.array([0.0, 0.0, 10.0]),
        np.array([1.0, 0.0, 0.0]) if with_rate else np.zeros(3),
        1.0,
        1.0,
        10.0,
        Weights(0.25, 0.25, 0.25, 0.25),
        References(),
        1.0,
        DEFAULT_ENTRY_WEIGHT,
    )[0]
    if not problem.is_dcp():
        raise ModelError("internal error: the horizon model is not DCP; please report this bug")
    _CHECKED.add(key)


def _unit_cones(steps):
    cam = Camera(1.0, 50.0, 50.0, 128.0, 128.0)
    e = Ellipse(128, 128, 20, 10, 0, 255)
    return [
        ConeBatch.build(cam, [e], 100.0, [0.0, 0.0, 10.0 + 0.1 * k]).cones[0]
        for k in range(1, steps + 1)
    ]


def horizon_problem(
    cones,
    host,
    threat,
    threat_velocity,
    dt,
    max_speed_dt,
    background_range,
    weights,
    refs,
    min_standoff,
    entry_weight,
    options=None,
):
    """The horizon SOCP of one region written in cvxpy, constants and all:
    ``(problem, X, s)`` with ``X`` (steps, 3) the positions and ``s`` the slacks.

    ``max_speed_dt`` is ``v_max ΔT`` [m]. The reference route of
    :meth:`Planner.plan_horizon` (the tests solve it and compare), and the form
    cvxpy checks for DCP. With ``options``
    (:class:`~conic_planner.planning.extended.ExtendedOptions`) each step's move is priced
    by the flight cost, its robustness is the cross-section clearance, and with an
    uncertain apex each step must also meet the robust condition, softened by the
    same slack: ``(margin_k(X_k) + s_k)/D_k ≥ R_k (t_k + 1 + ε_k) + R_k ε_k (1 + ε_k)/(t_k − ε_k)``
    (``t_k > ε_k`` hard); :meth:`Planner.plan_horizon` solves the same model in
    Clarabel's standard form (:func:`~conic_planner.socp.rows.extended_horizon_rows`).
    """
    import cvxpy as cp

    N = len(cones)
    X = cp.Variable((N, 3), name="X")
    s = cp.Variable(N, nonneg=True, name="slack")
    prev = [host] + [X[k - 1] for k in range(1, N)]
    moves = [cp.norm(X[k] - prev[k], 2) for k in range(N)]
    speed = float(np.linalg.norm(np.cross(cones[0].normal, threat_velocity)))
    lam = background_range
    terms = []
    cons = [s >= 0]
    fc = None if options is None else options.flight_cost
    if fc is not None and fc.isotropic:
        fc = None
    unc = None if options is None else options.uncertainty
    cross = options is not None and options.robustness == "cross_section"
    for k, c in enumerate(cones):
        y = X[k] - c.apex
        cons += [
            moves[k] <= max_speed_dt,
            cp.norm(c.soc_matrix @ y, 2) <= -(c.normal @ y) + s[k],
            c.normal @ y <= -min_standoff,
        ]
        v = (c.normal @ y) / c.plane_distance
        distance = moves[k]
        if fc is not None:
            up = np.asarray(fc.up)
            move = X[k] - prev[k]
            z = cp.Variable(name=f"z{k}")  # the vertical epigraph
            cons += [z >= fc.climb * (up @ move), z >= -fc.descend * (up @ move)]
            lateral = fc.lateral * (np.eye(3) - np.outer(up, up)) @ move
            distance = cp.norm(cp.hstack([lateral, cp.reshape(z, (1,), order="C")]))
        if cross or unc is not None:
            geometry = ConeGeometry.of(c)
            margin = -(c.normal @ y) - cp.norm(c.soc_matrix @ y)  # the cone's margin [m]
        if cross:
            robust = (refs.r_ref - geometry.b_min * margin / geometry.D) / refs.r_ref
        else:
            robust = (refs.r_ref + c.equivalent_radius * v) / refs.r_ref
        if unc is not None:
            R, eps = robust_bound(geometry, unc, c.normal)
            t = -v
            rhs = R * (t + 1.0 + eps)
            if eps > 0.0:
                rhs = rhs + R * eps * (1.0 + eps) * cp.inv_pos(t - eps)
            cons.append((margin + s[k]) / geometry.D >= rhs)
        term = (
            weights.proximity / refs.d_ref * distance
            + weights.robustness * robust
            + weights.visibility * (refs.I_ref - c.intensity) / refs.I_ref
        )
        if weights.rate * speed > 0:
            current = threat + k * dt * threat_velocity
            ratio = cp.inv_pos(1 - cp.norm(X[k] - current, 2) / lam)
            term = term + weights.rate * speed / refs.v_ref * ratio
        terms.append(term)
    objective = sum(terms) / N + entry_weight / refs.d_ref * cp.sum(s)
    return cp.Problem(cp.Minimize(objective), cons), X, s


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
    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    plans = []
    speed = with_rate = None
    for i, cones in enumerate(regions):
        if isinstance(cones[0], str):
            status, message = cones
            plans.append(_no_plan(i, status, message, dt, threat, velocity, host))
            continue
        if speed is None:
            speed = cross_speed(cones[0].normal, velocity)  # ‖vt‖ sin φ, the current axis
            with_rate = rate_term_present(weights, speed)
            check_horizon_model(steps, with_rate)
        if options is not None and not options.default:
            plan = _solve_extended_horizon(
                planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
            )
            plans.append(plan)
            continue
        apexes = [c.apex for c in cones]
        apexes_arr = np.array(apexes)
        soc_stack = np.array([c.soc_matrix for c in cones])  # (N, 2, 3)
        L = max(float(np.linalg.norm(host - apexes[0])), sigma, 1.0)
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
        scale = float(np.max(np.abs(q))) or 1.0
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
            plans.append(HorizonPlan(i, status, message=message, **common))
            continue
        nb = horizon_layout(steps, with_rate)[0]
        Y = x.reshape(steps, nb)
        positions, why = within_limits(host, host + L * Y[:, 0:3], cones, sigma, max_speed * dt, L)
        if positions is None:
            plans.append(HorizonPlan(i, "inaccurate", message=why, **common))
            continue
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
            plans.append(
                HorizonPlan(i, "numerical_error", message="the cost is not finite", **common)
            )
            continue
        positions.setflags(write=False)
        entry = int(np.argmax(inside)) + 1 if inside.any() else None
        plans.append(
            HorizonPlan(
                i,
                "optimal",
                positions=positions,
                cost=cost,
                entry_step=entry,
                slacks=slacks,
                **common,
            )
        )
    best_index, status, message = select_best_of(plans)
    return HorizonResult(tuple(plans), best_index, status, message, time.perf_counter() - t_start)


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


_CHECKED_EXTENDED: set[tuple] = set()


def _check_extended_model(key, cones, host, threat, velocity, dt, max_speed, planner, options):
    """Check :func:`horizon_problem` with ``options`` for DCP once per structure
    ``key`` (the steps and the variables
    :func:`~conic_planner.socp.rows.extended_horizon_rows` laid out), on this call's
    data; :class:`~conic_planner.ModelError` if not."""
    if key in _CHECKED_EXTENDED:
        return
    problem = horizon_problem(
        cones,
        host,
        threat,
        velocity,
        dt,
        max_speed * dt,
        cones[0].background_range,
        planner.weights,
        planner.refs,
        planner.min_standoff,
        DEFAULT_ENTRY_WEIGHT,
        options,
    )[0]
    if not problem.is_dcp():
        raise ModelError("internal error: the horizon model is not DCP; please report this bug")
    _CHECKED_EXTENDED.add(key)


def _solve_extended_horizon(
    planner, i, cones, host, threat, velocity, dt, max_speed, entry_weight, options
) -> HorizonPlan:
    """One region's horizon under the planner's options: :func:`horizon_problem`'s
    model with ``options``, in Clarabel's standard form
    (:func:`~conic_planner.socp.rows.extended_horizon_rows`; a fresh solver per
    region, since the rows depend on the options and the cones); the cost
    re-evaluated in NumPy. The cvxpy form is checked DCP once per
    structure."""
    weights, refs, sigma = planner.weights, planner.refs, planner.min_standoff
    common = dict(cones=cones, dt=dt, threat=threat, threat_velocity=velocity, host=host)
    built = extended_horizon_rows(
        cones, host, threat, velocity, dt, max_speed, weights, refs, sigma, entry_weight, options
    )
    if isinstance(built, str):
        return HorizonPlan(i, "infeasible", message=f"no plan for this region: {built}", **common)
    q, A, b, kinds, L, names = built
    nv = len(names)
    key = (len(cones), names)
    _check_extended_model(key, cones, host, threat, velocity, dt, max_speed, planner, options)
    scale = float(np.max(np.abs(q))) or 1.0
    settings = clarabel_settings(iterative_refinement_enable=False)
    sol, status, message, elapsed = solve_once(q / scale, A, b, kinds, settings)
    common |= dict(clarabel_time=elapsed, iterations=int(sol.iterations) if sol is not None else 0)
    x = np.array(sol.x) if status == "optimal" else None
    if x is None or not np.all(np.isfinite(x)):
        if status == "optimal":
            status, message = "numerical_error", "Clarabel returned a non-finite point"
        return HorizonPlan(i, status, message=f"no plan for this region: {message}", **common)
    positions, why = within_limits(
        host, host + L * x.reshape(len(cones), nv)[:, 0:3], cones, sigma, max_speed * dt, L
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
