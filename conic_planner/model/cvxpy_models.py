"""The convex model of one cone: eqs. (8)–(13) as a DPP-compliant cvxpy problem.

For a cone with apex ``X̂t``, SOC matrix ``H``, optical axis ``n``, axial
gradient ``c = n / D`` and stand-off σ (see :mod:`conic_planner.geometry.cone`), the problem is

.. math::

    \\min_X\\; &\\frac{w_1}{d_{ref}} \\|X - X_h\\|_2
        + w_2 \\frac{r_{ref} + \\sqrt{ab}\\, v(X)}{r_{ref}}
        + \\frac{w_3 \\|v_t\\| \\sin φ}{v_{ref}}\\,
          \\frac{λ}{λ - \\|X - X_t\\|_2}
        + w_4 \\frac{I_{ref} - I}{I_{ref}} \\\\
    \\text{s.t.}\\; &\\|H (X - \\hat X_t)\\|_2 \\le -n^T (X - \\hat X_t),
        \\qquad n^T (X - \\hat X_t) \\le -σ

with ``v(X) = cᵀ(X − X̂t) ≤ 0`` (so ``|v| = −v`` and eq. (10) is linear). The
proximity term (9) is an SOC; the rate ratio of eq. (11) is written
``inv_pos(1 − r/λ)`` with ``r ≥ ‖X − Xt‖``, convex and non-decreasing in r. Where
``w3 ‖vt‖ sin φ = 0`` the rate term is left out of the model altogether
(:func:`~conic_planner.model.costs.rate_term_present`), so its domain
``‖X − Xt‖ < λ`` does not constrain the solution. The stand-off row keeps
``‖X − X̂t‖ ≥ |nᵀ(X − X̂t)| ≥ σ``.

This is the readable model: cvxpy checks it (``is_dcp(dpp=True)``) when the
first :class:`~conic_planner.Planner` is built, and :meth:`Planner.model` returns
it to print or solve. The planner's own solves go through the same problem
written directly in Clarabel's standard form (:mod:`conic_planner.socp.solvers`); the
tests check that both give the same optimum. When printed, cvxpy names the SOC
forms of ``norm`` and ``inv_pos`` ``PnormApprox``/``PowerApprox``: these are exact
second-order-cone representations, not approximations of the model.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike

from conic_planner.exceptions import InputError, ModelError, WeightsError
from conic_planner.geometry.cone import ConeGeometry, EllipticCone
from conic_planner.model.costs import References, Weights, transverse_speed
from conic_planner.model.options import ExtendedOptions
from conic_planner.model.uncertainty import robust_bound
from conic_planner.socp.solvers import SolveOutcome
from conic_planner.validation import as_bool, as_in_range, as_vector

__all__ = ["ConeModel", "check_models", "solve_with_cvxpy"]


class ConeModel:
    """The parametrised cvxpy problem for one cone (with or without the rate term).

    Build it, then call :meth:`update` with a cone's data. The problem is exposed
    as :attr:`problem` so that it can be printed, inspected and solved directly.

    Args:
        with_rate: Whether the model includes the rate term of eq. (11).

    Raises:
        ModelError: if the problem is not DCP under DPP (a bug in conic_planner).
    """

    def __init__(self, with_rate: bool) -> None:
        self.with_rate = as_bool("with_rate", with_rate)
        self.X = cp.Variable(3, name="X")
        names = {
            "host": 3,
            "proximity_weight": (),
            "robust_gradient": 3,
            "offset": (),
            "H": (2, 3),
            "H_apex": 2,
            "normal": 3,
            "normal_apex": (),
            "standoff": (),
        }
        p = {
            name: cp.Parameter(shape, name=name, nonneg=name in ("proximity_weight", "standoff"))
            for name, shape in names.items()
        }
        X = self.X
        # Epigraph variables keep the products "parameter x convex term" DPP.
        self.distance = cp.Variable(nonneg=True, name="distance_to_host")
        objective = p["proximity_weight"] * self.distance + p["robust_gradient"] @ X + p["offset"]
        constraints = [
            cp.norm(X - p["host"], 2) <= self.distance,
            cp.norm(p["H"] @ X - p["H_apex"], 2) <= p["normal_apex"] - p["normal"] @ X,
            p["normal"] @ X <= p["normal_apex"] - p["standoff"],
        ]
        if self.with_rate:
            p["rate_weight"] = cp.Parameter(nonneg=True, name="rate_weight")
            p["threat"] = cp.Parameter(3, name="threat")
            p["inv_lambda"] = cp.Parameter(pos=True, name="inv_lambda")
            # λ/(λ − ‖X − Xt‖) = 1/(1 − r/λ) with r ≥ ‖X − Xt‖: written this way the
            # ratio is O(1), which keeps the solver's relative tolerances meaningful.
            self.threat_distance = cp.Variable(nonneg=True, name="threat_distance")
            self.rate_ratio = cp.Variable(nonneg=True, name="rate_ratio")
            objective = objective + p["rate_weight"] * self.rate_ratio
            constraints += [
                cp.norm(X - p["threat"], 2) <= self.threat_distance,
                cp.inv_pos(1 - p["inv_lambda"] * self.threat_distance) <= self.rate_ratio,
            ]
        self.parameters = p
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dcp(dpp=True):
            raise ModelError(
                "internal error: the cone model is not DCP under DPP; "
                "please report this as a bug in conic_planner"
            )

    def values(
        self,
        cone: EllipticCone,
        host: np.ndarray,
        threat: np.ndarray,
        threat_velocity: np.ndarray,
        weights: Weights,
        refs: References,
        min_standoff: float = 0.0,
    ) -> dict[str, np.ndarray | float]:
        """The parameter values for ``cone``, keyed like :attr:`parameters`."""
        if not isinstance(cone, EllipticCone):
            raise InputError(
                f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}"
            )
        if not isinstance(weights, Weights) or not isinstance(refs, References):
            raise WeightsError("weights and refs must be a conic_planner Weights and References")
        host = as_vector("host", host)
        threat = as_vector("threat", threat)
        threat_velocity = as_vector("threat_velocity", threat_velocity)
        min_standoff = as_in_range("min_standoff", min_standoff, 0.0, np.inf, InputError, " m")
        grad = weights.robustness * cone.equivalent_radius / refs.r_ref * cone.axial_gradient
        visibility = weights.visibility * (refs.I_ref - cone.intensity) / refs.I_ref
        H = np.asarray(cone.soc_matrix)
        values: dict[str, np.ndarray | float] = {
            "host": np.asarray(host, dtype=float),
            "proximity_weight": weights.proximity / refs.d_ref,
            "robust_gradient": grad,
            "offset": weights.robustness - float(grad @ cone.apex) + visibility,
            "H": H,
            "H_apex": H @ cone.apex,
            "normal": np.asarray(cone.normal),
            "normal_apex": float(cone.normal @ cone.apex),
            "standoff": float(min_standoff),
        }
        if self.with_rate:
            speed = transverse_speed(cone.normal, threat_velocity)
            values["rate_weight"] = weights.rate * speed / refs.v_ref
            values["threat"] = np.asarray(threat, dtype=float)
            values["inv_lambda"] = 1.0 / cone.background_range
        return values

    def update(
        self,
        cone: EllipticCone,
        host: np.ndarray,
        threat: np.ndarray,
        threat_velocity: np.ndarray,
        weights: Weights,
        refs: References,
        min_standoff: float = 0.0,
    ) -> None:
        """Set the cvxpy parameters for ``cone`` (see :meth:`values`)."""
        values = self.values(cone, host, threat, threat_velocity, weights, refs, min_standoff)
        for name, value in values.items():
            self.parameters[name].value = value


_CHECKED = False


def check_models() -> None:
    """Build both models once per process and check them (``is_dcp(dpp=True)``).

    :class:`~conic_planner.Planner` calls this when it is built; it raises
    :class:`~conic_planner.ModelError` if a model fails its check.
    """
    global _CHECKED
    if not _CHECKED:
        ConeModel(False)
        ConeModel(True)
        _CHECKED = True


#: cvxpy's statuses mapped onto conic_planner's statuses.
_CVXPY_STATUS = {
    "optimal": "optimal",
    "optimal_inaccurate": "inaccurate",
    "unbounded": "unbounded",
    "unbounded_inaccurate": "unbounded",
    "infeasible": "infeasible",
    "infeasible_inaccurate": "infeasible",
    "user_limit": "max_iterations",
    "solver_error": "solver_error",
}


def solve_with_cvxpy(problem: cp.Problem) -> SolveOutcome:
    """Solve a problem of :meth:`Planner.model` with ``Problem.solve`` (Clarabel):
    the reference route, which the tests compare with the planner's own.

    The host position is the problem's variable named ``"X"``.
    """
    if not isinstance(problem, cp.Problem):
        raise InputError(f"problem must be a cvxpy.Problem, got {type(problem).__name__}")
    X = next((v for v in problem.variables() if v.name() == "X"), None)
    if X is None:
        raise InputError("problem has no variable named 'X': pass one of Planner.model()'s")
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exn:
        return SolveOutcome.failure("solver_error", f"cvxpy raised SolverError: {exn}")
    status = _CVXPY_STATUS.get(problem.status, "solver_error")
    if status != "optimal":
        return SolveOutcome.failure(status, f"cvxpy status {problem.status}")
    stats = problem.solver_stats
    return SolveOutcome(
        status=status,
        X=np.array(X.value),
        objective=float(problem.value),
        iterations=int(stats.num_iters or 0),
        clarabel_time=float(stats.solve_time or 0.0),
    )


def extended_problem(
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    transverse: float,
    weights: Weights,
    refs: References,
    min_standoff: float,
    options: ExtendedOptions,
    with_rate: bool,
):
    """The model of :func:`solve_extended` as a cvxpy problem in X [m] (checked
    DCP), to print, inspect or solve; its variable is ``problem.variables()[0]``."""
    import cvxpy as cp

    geometry = ConeGeometry.of(cone)
    D = geometry.D
    a, n, H = cone.apex, cone.normal, cone.soc_matrix
    X = cp.Variable(3, name="X")
    Y = X - a
    move = X - np.asarray(host, float)
    fc = options.flight_cost
    cons = [n @ Y <= -min_standoff]
    if fc is None or fc.isotropic:
        distance = cp.norm(move)
    else:
        up = np.asarray(fc.up)
        z = cp.Variable(name="z")  # the vertical epigraph
        cons += [z >= fc.climb * (up @ move), z >= -fc.descend * (up @ move)]
        lateral = fc.lateral * (np.eye(3) - np.outer(up, up)) @ move
        distance = cp.norm(cp.hstack([lateral, cp.reshape(z, (1,), order="C")]))
    margin = -(n @ Y) - cp.norm(H @ Y)  # concave: the cone's margin [m]
    if options.robustness == "cross_section":
        robust = (refs.r_ref - geometry.b_min * margin / D) / refs.r_ref
    else:
        robust = (refs.r_ref + cone.equivalent_radius * (n @ Y) / D) / refs.r_ref
    cons.append(cp.norm(H @ Y) <= -(n @ Y))
    unc = options.uncertainty
    if unc is not None:
        R, eps = robust_bound(geometry, unc, n)
        t = -(n @ Y) / D
        rhs = R * (t + 1.0 + eps)
        if eps > 0.0:
            rhs = rhs + R * eps * (1.0 + eps) * cp.inv_pos(t - eps)
        cons.append(margin / D >= rhs)
    cost = weights.proximity * distance / refs.d_ref + weights.robustness * robust
    if with_rate:
        r = cp.Variable(name="r")
        cons.append(cp.norm(X - np.asarray(threat, float)) <= r)
        lam = cone.background_range
        cost = cost + weights.rate * transverse / refs.v_ref * cp.inv_pos(1.0 - r / lam)
    cost = cost + weights.visibility * (refs.I_ref - cone.intensity) / refs.I_ref
    problem = cp.Problem(cp.Minimize(cost), cons)
    if not problem.is_dcp():
        raise ModelError("the extended cone model is not DCP (a bug in conic_planner)")
    return problem
