"""fmincon-style baselines: the per-cone problem solved the paper's way, by NLP.

The paper minimised each cone's cost (eq. (8), normalised by eq. (13)) with
MATLAB's local solver ``fmincon``. Here the same problem is written over the
parametrisation (7)/(12) of the cone,

.. math::

    \\min_{u, v}\\; J\\big(\\hat X_t + v\\,(p_0 + M u - \\hat X_t)\\big)
    \\quad \\text{s.t.}\\quad \\|u\\|_2^2 \\le 1,\\; v \\le 0,

and solved by scipy's SLSQP or trust-constr, from one start or many. When the
rate term is present its domain is added as ``‖X − Xt‖ ≤ (1 − 10⁻⁹) λ``, and
the planner's stand-off as the bound ``v ≤ −σ/D``. The
solver's final (u, v) is clipped to ``‖u‖ ≤ 1, v ≤ −σ/D`` (local solvers meet
constraints only to their tolerance), so every reported point lies in the cone
and its cost is comparable with the SOCP's.

The map (u, v) ↦ X is bilinear, so the NLP is non-convex in its variables and
degenerate at the apex (v = 0, where every u gives the same X): a local solver
can stop early, at the apex, or at a worse point. :class:`~conic_planner.Planner`
solves the same problem as an exact SOCP in X instead; the tests and
``benchmarks/bench_planner.py`` compare the two.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_int, as_vector
from .cone import EllipticCone, check_ellipses
from .ellipse import Ellipse
from .exceptions import InputError
from .extended import (
    ApexUncertainty,
    ConeGeometry,
    region_batches,
    region_ranges,
    robust_bound,
    robust_margin,
    robust_margin_of,
)
from .planner import Planner
from .results import ConePlan, PlanResult, select_best

__all__ = ["axis_start", "plan_nlp", "solve_cone_nlp"]

Method = Literal["SLSQP", "trust-constr"]
_METHODS = ("SLSQP", "trust-constr")
#: Solver tolerances: tighter than scipy's defaults (SLSQP's ftol is 1e-6), in
#: the spirit of fmincon's StepTolerance 1e-10, to give the baseline a fair chance.
_OPTIONS = {"SLSQP": {"ftol": 1e-10}, "trust-constr": {"gtol": 1e-9, "xtol": 1e-10}}


def axis_start(cone: EllipticCone, host: ArrayLike, min_standoff: float = 0.0) -> np.ndarray:
    """The start ``(u, v) = (0, v*)`` at the axis point nearest the host (§III.E),
    the planner's own rule (:meth:`EllipticCone.nearest_axis_parameter`).

    ``v*`` is kept at most −10⁻³ so that the start is not the degenerate apex.
    """
    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
    v = cone.nearest_axis_parameter(host, min_standoff)
    return np.array([0.0, 0.0, min(-1e-3, v)])


def _random_starts(rng: np.random.Generator, cone, host, sigma, n: int) -> list[np.ndarray]:
    v0 = axis_start(cone, host, sigma)[2]
    starts = []
    for _ in range(n):
        r, t = np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
        starts.append(np.array([r * np.cos(t), r * np.sin(t), v0 * rng.uniform(0.1, 3.0)]))
    return starts


def solve_cone_nlp(
    planner: Planner,
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    threat_velocity: ArrayLike,
    *,
    method: Method = "SLSQP",
    starts: int = 1,
    seed: int = 0,
    x0: ArrayLike | None = None,
    index: int = 0,
    maxiter: int = 200,
    threat_covariance: ArrayLike | None = None,
    confidence: float = 0.95,
) -> ConePlan:
    """Minimise one cone's cost over (u, v) of eq. (12) with a local NLP solver.

    Args:
        planner: Supplies the weights, references and cost (:meth:`Planner.evaluate`).
        cone: The cone (from :meth:`Planner.cones`).
        host: Current host position ``Xh`` [m].
        threat: Current threat position ``Xt`` [m].
        threat_velocity: ``vt`` [m/s].
        method: ``"SLSQP"`` or ``"trust-constr"``.
        starts: Number of starts: the first is ``x0`` (default :func:`axis_start`),
            the others random in the unit disc with v up to 3× the axis start's.
        seed: Seed of the random starts.
        x0: First start ``(u1, u2, v)``.
        index: The ``ConePlan.index`` to report.
        maxiter: Iteration limit per start.
        threat_covariance: Σ of X̂t [m²]: adds the robust condition of
            :mod:`conic_planner.extended` as ``robust_margin(X) ≥ 0`` (and
            ``t = −v ≥ ε`` as a bound), as :meth:`Planner.plan` does.
        confidence: The confidence ellipsoid's probability.

    The cost is :meth:`Planner.evaluate`, so the planner's ``robustness`` and
    ``flight_cost`` apply.

    Returns:
        A :class:`ConePlan` (``method`` is ``"nlp-slsqp"`` or ``"nlp-trust-constr"``):
        status ``"optimal"`` if the best start converged to a point in the cone,
        ``"not_converged"`` if none converged, ``"infeasible"`` if the best point
        is outside the rate term's domain; ``iterations`` sums all starts,
        ``wall_time`` is the wall time.
    """
    from scipy.optimize import Bounds, NonlinearConstraint, minimize

    if not isinstance(planner, Planner):
        raise InputError(f"planner must be a conic_planner.Planner, got {type(planner).__name__}")
    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
    if not isinstance(method, str) or method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    index = as_int("index", index, 0)
    starts = as_int("starts", starts, 1)
    maxiter = as_int("maxiter", maxiter, 1)
    seed = as_int("seed", seed, 0)
    host = as_vector("host", host)
    threat = as_vector("threat", threat)
    velocity = as_vector("threat_velocity", threat_velocity)
    with_rate = planner.rate_term_present(cone, velocity)
    uncertainty = None
    if threat_covariance is not None:
        uncertainty = ApexUncertainty(threat_covariance, confidence)
    t0 = time.perf_counter()
    M, p0, apex = cone.directrix, cone.center, cone.apex
    lam = cone.background_range
    sigma = planner.min_standoff
    v_max = cone.standoff_parameter(sigma)  # the planner's stand-off, v ≤ −σ/D

    def point(z):
        return apex + z[2] * (p0 + M @ z[:2] - apex)

    def objective(z):
        return planner.evaluate(point(z), cone, host, threat, velocity)[0]

    first = axis_start(cone, host, sigma) if x0 is None else as_vector("x0", x0, 3)
    rng = np.random.default_rng(seed)
    candidates = [first, *_random_starts(rng, cone, host, sigma, starts - 1)]
    disc = NonlinearConstraint(lambda z: z[0] ** 2 + z[1] ** 2, -np.inf, 1.0)
    domain = NonlinearConstraint(
        lambda z: np.linalg.norm(point(z) - threat), -np.inf, (1.0 - 1e-9) * lam
    )
    constraints = [disc, domain] if with_rate else [disc]
    robust_ok = None
    if uncertainty is not None:
        geometry = ConeGeometry.of(cone)
        _, eps = robust_bound(geometry, uncertainty, cone.normal)
        v_max = min(v_max, -eps * (1.0 + 1e-6))  # t = −v > ε: beyond the ellipsoid

        robust_ok = robust_margin_of(cone, uncertainty, geometry)

        constraints.append(NonlinearConstraint(lambda z: robust_ok(point(z)), 0.0, np.inf))
    bounds = Bounds([-1.0, -1.0, -np.inf], [1.0, 1.0, v_max])
    best, iterations = None, 0
    errors = []
    for z0 in candidates:
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # scipy's quasi-Newton chatter
                res = minimize(
                    objective,
                    z0,
                    method=method,
                    bounds=bounds,
                    constraints=constraints,
                    options={"maxiter": maxiter, **_OPTIONS[method]},
                )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exn:
            errors.append(f"{type(exn).__name__}: {exn}")  # reported, never raised
            continue
        iterations += int(getattr(res, "nit", 0) or 0)
        # Local solvers meet constraints only to their tolerance (~1e-6 here);
        # clip to ‖u‖ ≤ 1, v ≤ −σ/D so that the reported point lies in the cone.
        z = np.array(res.x, dtype=float)
        z[:2] /= max(1.0, float(np.hypot(z[0], z[1])))
        z[2] = min(z[2], v_max)
        X = point(z)
        cost = objective(z)
        feasible = bool(cone.margin(X) >= -cone.margin_tolerance(X))
        if robust_ok is not None:
            feasible = feasible and robust_ok(X) >= -cone.margin_tolerance(X)
        if not np.isfinite(cost):
            continue
        key = (not (res.success and feasible), cost)
        if best is None or key < best[0]:
            best = (key, X, bool(res.success), feasible, cost)
    elapsed = time.perf_counter() - t0
    name = "nlp-" + method.lower()
    if best is None and errors:
        status = "solver_error"
        message = f"{method} failed from every start: {errors[0]}"
    elif best is None or not best[2]:
        status = "not_converged"
        message = f"{method} did not converge from {len(candidates)} start(s)"
    elif not best[3]:
        status, message = "infeasible", f"{method} stopped outside the cone"
    else:
        status, message = "optimal", ""
    if status != "optimal":
        return ConePlan(index, status, cone, name, elapsed, iterations=iterations, message=message)
    return planner.finish(
        index,
        cone,
        best[1],
        host,
        threat,
        velocity,
        method=name,
        wall_time=elapsed,
        iterations=iterations,
        threat_covariance=threat_covariance,
        confidence=confidence,
    )


def plan_nlp(
    planner: Planner,
    ellipses: Sequence[Ellipse],
    host: ArrayLike,
    threat: ArrayLike,
    threat_velocity: ArrayLike,
    dt: float,
    *,
    method: Method = "SLSQP",
    starts: int = 1,
    seed: int = 0,
    background_ranges=None,
    threat_covariance: ArrayLike | None = None,
    confidence: float = 0.95,
) -> PlanResult:
    """The planner's selection with every cone solved by :func:`solve_cone_nlp`.

    Hosts already inside a cone get the §III.E axis point, as in
    :meth:`Planner.plan` (:meth:`Planner.axis_plan`); the selector is the same
    (:func:`~conic_planner.select_best`). ``background_ranges``,
    ``threat_covariance`` and ``confidence`` are those of :meth:`Planner.plan`.
    """
    t0 = time.perf_counter()
    if not isinstance(planner, Planner):
        raise InputError(f"planner must be a conic_planner.Planner, got {type(planner).__name__}")
    if not isinstance(method, str) or method not in _METHODS:
        raise InputError(f"method must be one of {_METHODS}, got {method!r}")
    as_int("starts", starts, 1)
    as_int("seed", seed, 0)
    host = as_vector("host", host)
    velocity = as_vector("threat_velocity", threat_velocity)
    robust = {"threat_covariance": threat_covariance, "confidence": confidence}
    uncertainty = None
    if threat_covariance is not None:
        uncertainty = ApexUncertainty(threat_covariance, confidence)
    if background_ranges is None:
        cones = planner.cones(ellipses, threat, velocity, dt)
        apex = planner.predict_threat(threat, velocity, dt)
    else:
        ellipses = check_ellipses(ellipses)
        ranges = region_ranges(ellipses, background_ranges)
        lam_max = max((lam for lam in ranges if lam is not None), default=None)
        apex = planner.predict_threat(threat, velocity, dt, background_range=lam_max)
        cones = [
            r if isinstance(r, tuple) else r[0].cones[0]
            for r in region_batches(planner.camera, ellipses, ranges, [apex], ["predicted threat"])
        ]
    plans = []
    for i, cone in enumerate(cones):
        if isinstance(cone, tuple):
            plans.append(ConePlan(i, cone[0], None, message=cone[1]))
            continue
        inside = cone.contains(host)
        if inside and uncertainty is not None:
            inside = robust_margin(host, cone, uncertainty) >= 0.0
        if inside:  # §III.E, exactly as the planner does it
            plans.append(planner.axis_plan(i, cone, host, threat, velocity, **robust))
            continue
        plans.append(
            solve_cone_nlp(
                planner,
                cone,
                host,
                threat,
                threat_velocity,
                method=method,
                starts=starts,
                seed=seed + i,
                index=i,
                **robust,
            )
        )
    best_index, status, message = select_best(plans)
    return PlanResult(
        cones=tuple(plans),
        best_index=best_index,
        status=status,
        message=message,
        wall_time=time.perf_counter() - t0,
        predicted_threat=apex,
    )
