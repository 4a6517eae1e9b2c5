"""The planner: one SOCP per cone, the cheapest cone selected (§III.D–E).

Three stages, each inspectable on its own:

1. the description — :class:`~conic_planner.Camera`, a list of
   :class:`~conic_planner.Ellipse`, host, threat and weights;
2. the convex model — :meth:`Planner.cones` gives each
   :class:`~conic_planner.EllipticCone` (eq. (12)) and :meth:`Planner.model`
   the cvxpy problem for one of them;
3. the result — :meth:`Planner.plan` returns a :class:`PlanResult` holding one
   :class:`ConePlan` per ellipse and the one selected.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._validation import as_positive, as_scalar, as_vector
from .camera import Camera
from .cone import EllipticCone
from .costs import CostTerms, References, Weights, cost_terms, rate_speed
from .ellipse import Ellipse
from .exceptions import CameraError, GeometryError, InputError, WeightsError
from .model import ConeModel
from .solver import CompiledConeModel, SolveOutcome

__all__ = ["ConePlan", "PlanResult", "Planner"]


@dataclass(frozen=True)
class ConePlan:
    """The plan for one cone.

    Attributes:
        index: 0-based position of the ellipse in the input list.
        status: ``"optimal"`` when a minimiser was found; ``"unbounded"`` when the
            cost is unbounded below on the cone (robustness outweighs proximity);
            otherwise a named failure (``"infeasible"``, ``"inaccurate"``,
            ``"max_iterations"``, ``"numerical_error"``, ``"solver_error"``, …),
            or ``"outside_rate_domain"`` for a host inside the cone whose axis
            point lies ‖X − Xt‖ ≥ λ from the threat.
        cost: The normalised J of eqs. (8) and (13) at :attr:`position`, evaluated
            in NumPy; None unless ``status == "optimal"``.
        position: The proposed host position X [m]; None unless optimal.
        terms: The four normalised terms of eq. (13); None unless optimal.
        inside: Whether the host was already inside this cone (§III.E). Then the
            plan is the nearest point of the cone's axis ray and no SOCP is solved.
        method: ``"socp"`` (solved by Clarabel), ``"axis"`` (the §III.E rule), or
            ``"nlp-slsqp"``/``"nlp-trust-constr"`` (:mod:`conic_planner.baselines`).
        solve_time: Wall time spent on this cone, model update included [s].
        solver_time: Time spent inside Clarabel, data update and solve [s] (0 for
            ``"axis"``).
        iterations: Interior-point iterations (0 for ``"axis"``).
        cone_margin: ``EllipticCone.margin`` at the position [m], checked in NumPy
            after solving; at least ``−EllipticCone.margin_tolerance`` for a plan in
            its cone (see :attr:`verified`). None unless optimal.
        duality_gap: ``|primal − dual|`` objective gap reported by Clarabel; None
            for ``"axis"`` plans and failures.
        primal_residual: Clarabel's primal residual, None when not solved.
        dual_residual: Clarabel's dual residual, None when not solved.
        message: Why the cone has no plan ("" when optimal).
        cone: The cone itself (eq. (12)).
    """

    index: int
    status: str
    cone: EllipticCone = field(repr=False)
    method: str = "socp"
    solve_time: float = 0.0
    cost: float | None = None
    position: NDArray[np.float64] | None = None
    terms: CostTerms | None = None
    inside: bool = False
    solver_time: float = 0.0
    iterations: int = 0
    cone_margin: float | None = None
    duality_gap: float | None = None
    primal_residual: float | None = None
    dual_residual: float | None = None
    message: str = ""

    @property
    def found(self) -> bool:
        """True when the cone has a plan (``status == "optimal"``)."""
        return self.status == "optimal"

    @property
    def verification(self) -> str:
        """How the plan was verified, in words (empty-handed plans say why not)."""
        if not self.found:
            return f"no plan to verify ({self.status})"
        tol = float(self.cone.margin_tolerance(self.position))
        where = "in its cone" if self.cone_margin >= -tol else "NOT in its cone"
        text = (
            f"position {where}: SOC margin {self.cone_margin:+.3g} m "
            f"(NumPy check, tolerance {tol:.1g} m)"
        )
        if self.duality_gap is not None:
            text += (
                f"; Clarabel duality gap {self.duality_gap:.2g}, primal residual "
                f"{self.primal_residual:.2g}, dual residual {self.dual_residual:.2g}"
            )
        elif self.method == "axis":
            text += "; §III.E axis point, no solver involved"
        return text

    @property
    def verified(self) -> bool:
        """True when the position was checked to lie in its cone (in NumPy)."""
        return (
            self.found
            and self.cone_margin is not None
            and self.cone_margin >= -self.cone.margin_tolerance(self.position)
        )


@dataclass(frozen=True)
class PlanResult:
    """All cones' plans and the selected one.

    Attributes:
        cones: One :class:`ConePlan` per input ellipse, in input order.
        best_index: Index of the cheapest optimal cone, or None.
        status: ``"optimal"`` when a cone was selected, ``"no_ellipses"`` for an
            empty input, ``"no_usable_cone"`` when no cone has an optimal plan.
        message: Why there is no best plan ("" when there is one).
        solve_time: Wall time of the whole :meth:`Planner.plan` call [s].
        predicted_threat: ``X̂t = Xt + ΔT vt`` (eq. (12)) [m].
    """

    cones: tuple[ConePlan, ...]
    best_index: int | None
    status: str
    message: str
    solve_time: float
    predicted_threat: NDArray[np.float64]

    @property
    def best(self) -> ConePlan | None:
        """The selected cone's plan, or None."""
        return None if self.best_index is None else self.cones[self.best_index]

    @property
    def position(self) -> NDArray[np.float64] | None:
        """The selected host position [m], or None."""
        best = self.best
        return None if best is None else best.position


class Planner:
    """Plans a host position that puts the threat in front of bright background.

    Args:
        camera: The current camera (:class:`Camera`, eq. (6)). Its pose defines the
            background plane and the optical axis used by the rate term.
        background_range: λ, the depth of the background plane along the optical
            axis [m], > 0.
        weights: ``(w1, w2, w3, w4)`` of eq. (8) — proximity, robustness, rate,
            visibility. Each ≥ 0, not all zero. Default: the paper's equal weights.
        refs: The normalisation references of eq. (13) (paper defaults).
        clarabel_settings: Optional Clarabel settings (see
            :func:`conic_planner.solver.clarabel_settings`).

    The cvxpy models (with and without the rate term) are built and checked with
    ``is_dcp(dpp=True)`` here, once. A Planner is not thread-safe: give each
    thread its own.

    Example:
        >>> from conic_planner import Planner, paper
        >>> planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
        >>> result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
        >>> result.best_index
        1
    """

    def __init__(
        self,
        camera: Camera,
        background_range: float,
        weights: Sequence[float] = (0.25, 0.25, 0.25, 0.25),
        refs: References | None = None,
        clarabel_settings=None,
    ) -> None:
        if not isinstance(camera, Camera):
            raise CameraError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
        self.camera = camera
        self.background_range = as_positive("background_range", background_range, GeometryError)
        self.weights = Weights.coerce(weights)
        if refs is None:
            refs = References()
        if not isinstance(refs, References):
            raise WeightsError(
                f"refs must be a conic_planner.References, got {type(refs).__name__}"
            )
        self.refs = refs
        self._plane = camera.plane_map(self.background_range)  # fixed camera and λ
        self._compiled = {
            with_rate: CompiledConeModel(ConeModel(with_rate), clarabel_settings)
            for with_rate in (False, True)
        }

    # -- stage 2: the convex model --------------------------------------------------

    def predict_threat(
        self, threat: ArrayLike, threat_velocity: ArrayLike, dt: float
    ) -> NDArray[np.float64]:
        """``X̂t = Xt + ΔT vt`` of eq. (12) [m], with the inputs validated."""
        threat, velocity, dt = self._check_threat(threat, threat_velocity, dt)
        return threat + dt * velocity

    def cones(
        self,
        ellipses: Sequence[Ellipse],
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
    ) -> list[EllipticCone]:
        """The cone of eq. (12) for each ellipse, apex at the predicted threat."""
        return self._cones(ellipses, self.predict_threat(threat, threat_velocity, dt))

    def model(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
    ) -> cp.Problem:
        """The cvxpy problem for ``cone`` with its parameters set, to print or solve.

        The rate term is present only where ``w3 ‖vt‖ sin φ > 0`` (eq. (11)).
        """
        host = as_vector("host", host)
        threat = as_vector("threat", threat)
        velocity = as_vector("threat_velocity", threat_velocity)
        compiled = self._model_for(rate_speed(cone.normal, velocity))
        compiled.model.update(cone, host, threat, velocity, self.weights, self.refs)
        return compiled.model.problem

    def evaluate(
        self,
        X: ArrayLike,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
    ) -> tuple[float, CostTerms]:
        """The cost J of eqs. (8), (13) at ``X`` and its four terms (NumPy)."""
        terms = cost_terms(X, cone, host, threat, threat_velocity, self.refs)
        return terms.total(self.weights), terms

    # -- stage 3: the result --------------------------------------------------------

    def plan(
        self,
        ellipses: Sequence[Ellipse],
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
    ) -> PlanResult:
        """Plan one host position per ellipse and select the cheapest (§III.D–E).

        Args:
            ellipses: Bright regions in the current image (pixels, eq. (4)).
            host: Current host position ``Xh`` [m].
            threat: Current threat position ``Xt`` [m]; must lie strictly between
                the camera and the background plane.
            threat_velocity: Threat velocity ``vt`` [m/s].
            dt: Prediction step ΔT [s], ≥ 0.

        Returns:
            A :class:`PlanResult`. Solver failures and unbounded cones are reported
            in each :class:`ConePlan`'s status, never raised.

        Raises:
            InputError: (a ``ValueError``) for malformed or inconsistent input.
        """
        t_start = time.perf_counter()
        host = as_vector("host", host)
        threat, velocity, dt = self._check_threat(threat, threat_velocity, dt)
        apex = threat + dt * velocity
        cones = self._cones(ellipses, apex)
        speed = rate_speed(self.camera.optical_axis, velocity)  # ‖vt‖ sin φ, eq. (11)
        plans = tuple(
            self._plan_cone(i, cone, host, threat, velocity, speed) for i, cone in enumerate(cones)
        )
        best_index, status, message = _select(plans)
        return PlanResult(
            cones=plans,
            best_index=best_index,
            status=status,
            message=message,
            solve_time=time.perf_counter() - t_start,
            predicted_threat=apex,
        )

    # -- internals ------------------------------------------------------------------

    def _cones(self, ellipses, apex) -> list[EllipticCone]:
        """The cones of eq. (12) for an apex already checked by :meth:`_check_threat`."""
        lam, n = self.background_range, self.camera.optical_axis
        return [
            EllipticCone._build(self._plane, n, e, lam, apex)
            for e in self._check_ellipses(ellipses)
        ]

    def _model_for(self, speed: float) -> CompiledConeModel:
        """The compiled model with the rate term iff ``w3 ‖vt‖ sin φ > 0`` (eq. (11))."""
        return self._compiled[self.weights.rate * speed > 0.0]

    def _check_threat(self, threat, threat_velocity, dt):
        threat = as_vector("threat", threat)
        velocity = as_vector("threat_velocity", threat_velocity)
        dt = as_scalar("dt", dt, GeometryError)
        if dt < 0.0:
            raise GeometryError(f"dt (the prediction step ΔT) must be ≥ 0 s, got {dt}")
        lam = self.background_range
        predicted = threat + dt * velocity
        for name, point in (("threat", threat), ("predicted threat Xt + dt·vt", predicted)):
            depth = float(self.camera.depth(point))
            if not 0.0 < depth < lam:
                raise GeometryError(
                    f"the {name} must lie strictly between the camera and the "
                    f"background plane (0 < depth < λ = {lam:g} m along the optical "
                    f"axis); its depth is {depth:.6g} m"
                )
        return threat, velocity, dt

    @staticmethod
    def _check_ellipses(ellipses) -> list[Ellipse]:
        if isinstance(ellipses, Ellipse):
            raise InputError("ellipses must be a sequence of Ellipse; wrap a single one in a list")
        try:
            items = list(ellipses)
        except TypeError as exn:
            raise InputError(
                "ellipses must be a sequence of conic_planner.Ellipse, got "
                f"{type(ellipses).__name__}"
            ) from exn
        for i, e in enumerate(items):
            if not isinstance(e, Ellipse):
                raise InputError(
                    f"ellipses[{i}] must be a conic_planner.Ellipse, got {type(e).__name__}"
                )
        return items

    def _axis_plan(self, index, cone, host, threat, velocity, speed, t0) -> ConePlan:
        """§III.E: the host is inside ``cone``; plan the nearest point of its axis ray."""
        X = cone.nearest_axis_point(host)
        return self._finish(index, cone, X, host, threat, velocity, speed, t0, inside=True)

    def _plan_cone(self, index, cone, host, threat, velocity, speed) -> ConePlan:
        t0 = time.perf_counter()
        if cone.contains(host):
            return self._axis_plan(index, cone, host, threat, velocity, speed, t0)
        compiled = self._model_for(speed)
        outcome = compiled.solve(cone, host, threat, velocity, self.weights, self.refs, speed)
        if outcome.status != "optimal":
            return _failed(index, cone, outcome, time.perf_counter() - t0)
        return self._finish(
            index, cone, outcome.X, host, threat, velocity, speed, t0, outcome=outcome
        )

    def _finish(
        self, index, cone, X, host, threat, velocity, speed, t0, inside=False, outcome=None
    ):
        terms = cost_terms(X, cone, host, threat, velocity, self.refs, speed)
        cost = terms.total(self.weights)
        X = np.array(X, dtype=float)
        X.setflags(write=False)
        status, message = "optimal", ""
        if not np.isfinite(cost) and inside:
            status = "outside_rate_domain"
            message = (
                "the host is inside this cone but its axis point is ‖X − Xt‖ ≥ λ from "
                "the threat, outside the rate term's domain (eq. (11))"
            )
        elif not np.isfinite(cost):
            status, message = "numerical_error", "the cost is not finite at the solver's point"
        if status != "optimal":
            return ConePlan(
                index,
                status,
                cone,
                "axis" if inside else "socp",
                time.perf_counter() - t0,
                inside=inside,
                message=message,
            )
        solved = (
            {}
            if outcome is None
            else {
                "solver_time": outcome.solver_time,
                "iterations": outcome.iterations,
                "duality_gap": outcome.duality_gap,
                "primal_residual": outcome.primal_residual,
                "dual_residual": outcome.dual_residual,
            }
        )
        return ConePlan(
            index=index,
            status=status,
            cone=cone,
            method="axis" if inside else "socp",
            solve_time=time.perf_counter() - t0,
            cost=float(cost),
            position=X,
            terms=terms,
            inside=inside,
            cone_margin=float(cone.margin(X)),
            **solved,
        )


def _failed(index: int, cone: EllipticCone, outcome: SolveOutcome, elapsed: float) -> ConePlan:
    if outcome.status == "unbounded":
        message = (
            "the cost is unbounded below on this cone: the robustness pull (w2) "
            "outweighs proximity (w1) and rate (w3) along the cone; raise w1 or w3"
        )
    else:
        message = f"no plan for this cone: {outcome.message or outcome.status}"
    return ConePlan(
        index,
        outcome.status,
        cone,
        solve_time=elapsed,
        solver_time=outcome.solver_time,
        iterations=outcome.iterations,
        message=message,
    )


def _select(plans: Sequence[ConePlan]) -> tuple[int | None, str, str]:
    """The cheapest cone whose status is optimal (ties: the lowest index)."""
    if not plans:
        return None, "no_ellipses", "no ellipses were given, so there is no cone to plan in"
    usable = [p for p in plans if p.found]
    if not usable:
        reasons = "; ".join(f"cone {p.index}: {p.status}" for p in plans)
        return None, "no_usable_cone", f"no cone has an optimal plan ({reasons})"
    best = min(usable, key=lambda p: (p.cost, p.index))
    return best.index, "optimal", ""
