"""The planner: one SOCP per cone, the cheapest cone selected (§III.D–E).

Three stages, each inspectable on its own:

1. the description — :class:`~conic_planner.Camera`, a list of
   :class:`~conic_planner.Ellipse`, host, threat and weights;
2. the convex model — :meth:`Planner.cones` gives each
   :class:`~conic_planner.EllipticCone` (eq. (12)) and :meth:`Planner.model`
   the cvxpy problem for one of them;
3. the result — :meth:`Planner.plan` returns a :class:`~conic_planner.PlanResult`
   holding one :class:`~conic_planner.ConePlan` per ellipse and the one selected.

The camera (pose and intrinsics) and λ may change from call to call: nothing
compiled depends on them, so a loop keeps one Planner.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import CameraError, GeometryError, InputError, WeightsError
from conic_planner.geometry.camera import Camera
from conic_planner.geometry.cone import (
    ConeBatch,
    EllipticCone,
    check_between,
    check_ellipses,
)
from conic_planner.geometry.ellipse import Ellipse
from conic_planner.geometry.regions import region_batches, region_ranges
from conic_planner.model.costs import (
    CostTerms,
    References,
    Weights,
    cost_terms,
    rate_term_present,
    transverse_speed,
    weighted_total,
)
from conic_planner.model.flight import FlightCost
from conic_planner.model.options import ROBUSTNESS, ExtendedOptions, extended_terms
from conic_planner.model.uncertainty import ApexUncertainty, robust_margin
from conic_planner.planning.batch import plan_batch
from conic_planner.planning.extended import plan_extended_cone
from conic_planner.planning.horizon import check_horizon_limits, horizon_regions, solve_horizon
from conic_planner.planning.plans import make_plan
from conic_planner.planning.results import ConePlan, PlanResult, select_best
from conic_planner.socp.program import cone_program
from conic_planner.socp.solvers import SolveOutcome, SolverSet
from conic_planner.validation import (
    MAX_COORDINATE,
    MAX_DT,
    MAX_RANGE,
    MAX_SPEED,
    MIN_RANGE,
    as_choice,
    as_in_range,
    as_int,
    as_scalar,
    as_vector,
)

__all__ = ["DEFAULT_MIN_STANDOFF", "Planner"]

#: How the apex's errors name it: the cone apex is the predicted threat.
PREDICTED = "predicted threat Xt + dt·vt"

#: Default minimum stand-off σ between a planned position and the predicted
#: threat [m]. The paper's plans (Table 4) lie 35–50 m from the threat.
DEFAULT_MIN_STANDOFF = 5.0


class Planner:
    """Plans a host position that puts the threat in front of bright background.

    Args:
        camera: The camera (:class:`Camera`, eq. (6)) used when a call passes
            none, or None when every call passes one (a camera on a gimbal). Its
            pose defines the background plane and the optical axis of the rate
            term.
        background_range: λ, the depth of the background plane along the optical
            axis [m], in [10⁻³, 10⁷]; used when a call passes none, or None when
            every call passes one (or ``background_ranges``).
        weights: ``(w1, w2, w3, w4)`` of eq. (8) — proximity, robustness, rate,
            visibility. Each ≥ 0, not all zero. Default: the paper's equal weights.
        refs: The normalisation references of eq. (13) (paper defaults).
        min_standoff: σ [m], ≥ 0: every plan keeps ``‖X − X̂t‖ ≥ σ`` from the
            predicted threat (default :data:`DEFAULT_MIN_STANDOFF`, 5 m).
        clarabel_settings: Optional Clarabel settings (see
            :func:`conic_planner.socp.solvers.clarabel_settings`).
        robustness: ``"axial"`` (eq. (10), the default) or ``"cross_section"``: the
            clearance ``c(X) = σ_min(M)(−v − ‖v u‖)`` [m] of X inside its cone's
            cross-section (:mod:`conic_planner.planning.extended`), for eccentric regions.
        flight_cost: A :class:`~conic_planner.FlightCost` (or ``(lateral, climb,
            descend)``) replacing eq. (9)'s distance; None is eq. (9).

    Options beyond the paper's model (``robustness``, ``flight_cost`` and, per
    call, ``background_ranges`` and ``threat_covariance``) keep one SOCP per cone;
    with their defaults the plans are the paper's (Table 4).

    The first Planner of a process builds the cvxpy models (with and without the
    rate term) and checks them with ``is_dcp(dpp=True)``. A Planner is not
    thread-safe: give each thread its own.

    Example:
        >>> from conic_planner import Planner, paper
        >>> planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
        >>> result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, 0, 2], 1.0)
        >>> result.best_index
        1
    """

    def __init__(
        self,
        camera: Camera | None = None,
        background_range: float | None = None,
        weights: Sequence[float] = (0.25, 0.25, 0.25, 0.25),
        refs: References | None = None,
        min_standoff: float = DEFAULT_MIN_STANDOFF,
        clarabel_settings=None,
        *,
        robustness: str = "axial",
        flight_cost: FlightCost | Sequence[float] | None = None,
    ) -> None:
        self.camera = None if camera is None else _check_camera(camera)
        self.robustness = as_choice("robustness", robustness, ROBUSTNESS)
        self.flight_cost = FlightCost.coerce(flight_cost)
        self._base_options = ExtendedOptions(self.robustness, self.flight_cost, None)
        self.background_range = None if background_range is None else _check_range(background_range)
        self.weights = Weights.coerce(weights)
        refs = References() if refs is None else refs
        if not isinstance(refs, References):
            raise WeightsError(
                f"refs must be a conic_planner.References, got {type(refs).__name__}"
            )
        self.refs = refs
        self.min_standoff = as_in_range(
            "min_standoff", min_standoff, 0.0, MAX_COORDINATE, GeometryError, " m"
        )
        from conic_planner.model.cvxpy_models import (
            check_models,  # cvxpy: imported with the first Planner
        )

        check_models()
        #: This planner's Clarabel solvers (:class:`~conic_planner.socp.solvers.SolverSet`).
        self.solvers = SolverSet(clarabel_settings)

    # -- stage 2: the convex model --------------------------------------------------

    def predict_threat(
        self,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
        camera: Camera | None = None,
        background_range: float | None = None,
    ) -> NDArray[np.float64]:
        """``X̂t = Xt + ΔT vt`` of eq. (12) [m], with the inputs validated."""
        cam, lam = self._frame(camera, background_range)
        predicted = self._check_threat(cam, lam, threat, threat_velocity, dt)[3]
        check_between(cam, predicted, lam, PREDICTED)
        return predicted

    def cones(
        self,
        ellipses: Sequence[Ellipse],
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
        camera: Camera | None = None,
        background_range: float | None = None,
    ) -> list[EllipticCone]:
        """The cone of eq. (12) for each ellipse, apex at the predicted threat.

        ``camera`` and ``background_range`` default to the planner's.
        """
        cam, lam = self._frame(camera, background_range)
        apex = self._check_threat(cam, lam, threat, threat_velocity, dt)[3]
        return ConeBatch.build(cam, ellipses, lam, apex, PREDICTED).cones

    def rate_term_present(self, cone: EllipticCone, threat_velocity: ArrayLike) -> bool:
        """Whether this planner's model of ``cone`` has the rate term (eq. (11))."""
        _check_cone(cone)
        return rate_term_present(self.weights, transverse_speed(cone.normal, threat_velocity))

    def model(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        *,
        threat_covariance: ArrayLike | None = None,
        confidence: float = 0.95,
    ):
        """A new cvxpy problem for ``cone``, its parameters set, to print or solve.

        Each call returns an independent ``cvxpy.Problem`` in the variable ``X``
        [m], built from the same rows as the planner's own solve
        (:mod:`conic_planner.model.cvxpy_models`); its value is J of eq. (13). The
        rate term is present only where ``w3 ‖vt‖ sin φ > 0`` (eq. (11)). Under the
        planner's options (or a ``threat_covariance``) it is the model of
        :mod:`conic_planner.planning.extended`.

        Raises:
            GeometryError: if the threat's confidence ellipsoid reaches the
                background plane (no cone holds every apex).
        """
        from conic_planner.model.cvxpy_models import ConeModel, program_problem

        _check_cone(cone)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
        threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
        velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
        options = self._options(threat_covariance, confidence)
        with_rate = self.rate_term_present(cone, velocity)
        if not options.default:
            program = cone_program(
                [cone],
                host,
                threat,
                velocity,
                self.weights,
                self.refs,
                self.min_standoff,
                options,
                speed=transverse_speed(cone.normal, velocity),
                with_rate=with_rate,
            )
            if isinstance(program, str):
                raise GeometryError(f"no model for this cone: {program}")
            return program_problem(program)
        model = ConeModel(with_rate)
        model.update(cone, host, threat, velocity, self.weights, self.refs, self.min_standoff)
        return model.problem

    def evaluate(
        self,
        X: ArrayLike,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
    ) -> tuple[float, CostTerms]:
        """The cost J of eqs. (8), (13) at ``X`` and its four terms (NumPy), under the
        planner's ``robustness`` and ``flight_cost``."""
        _check_cone(cone)
        options = self._options(None, 0.95)
        if options.default:
            terms = cost_terms(X, cone, host, threat, threat_velocity, self.refs)
        else:
            X = as_vector("X", X, 3, InputError, MAX_COORDINATE)
            host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
            threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
            transverse = transverse_speed(cone.normal, threat_velocity)
            terms = extended_terms(X, cone, host, threat, transverse, self.refs, options)
        return terms.total(self.weights), terms

    # -- stage 3: the result --------------------------------------------------------

    def plan(
        self,
        ellipses: Sequence[Ellipse],
        host: ArrayLike | None,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
        *,
        camera: Camera | None = None,
        background_range: float | None = None,
        background_ranges: Sequence[float] | ArrayLike | None = None,
        threat_covariance: ArrayLike | None = None,
        confidence: float = 0.95,
    ) -> PlanResult:
        """Plan one host position per ellipse and select the cheapest (§III.D–E).

        Args:
            ellipses: Bright regions in the current image (pixels, eq. (4)).
            host: Current host position ``Xh`` [m], or None for the camera's
                position (the camera rides on the host, §II.A); a different host
                is allowed (a gimbal offset).
            threat: Current threat position ``Xt`` [m]; must lie strictly between
                the camera and the background plane.
            threat_velocity: Threat velocity ``vt`` [m/s].
            dt: Prediction step ΔT [s], in [0, 10⁴].
            camera: The camera of this frame (pose and intrinsics); default the
                planner's. Nothing is rebuilt when it changes.
            background_range: λ of this frame [m]; default the planner's.
            background_ranges: Per-region λ_i (§V: non-constant background depth):
                a sequence of one λ_i [m] per ellipse, or a depth image (metres,
                the size of the frame the ellipses were detected in) from which
                λ_i is the median of the finite positive depths inside ellipse i.
                Cone i is built on the plane at depth λ_i and its rate term uses
                λ_i. A region without a valid depth gets the status
                ``"no_background_range"``; one whose plane is not beyond the
                predicted threat, ``"infeasible"``. Not with ``background_range``.
            threat_covariance: Σ, the 3×3 covariance of X̂t [m²]: each plan then
                lies in the cone of every apex in the confidence ellipsoid
                ``{X̂t + e : eᵀΣ⁻¹e ≤ κ²}`` (:mod:`conic_planner.planning.extended`); a cone
                with no such position is ``"infeasible"``.
            confidence: The ellipsoid's probability, in (0, 1); κ² its χ²₃ quantile.

        Returns:
            A :class:`PlanResult`. Solver failures and unbounded cones are reported
            in each :class:`ConePlan`'s status, never raised. Every position keeps
            the stand-off ``‖X − X̂t‖ ≥ min_standoff``.

        Raises:
            InputError: (a ``ValueError``) for malformed or inconsistent input.
        """
        t_start = time.perf_counter()
        options = self._options(threat_covariance, confidence)
        if background_ranges is None:
            cam, lam = self._frame(camera, background_range)
            host = _host(cam, host)
            threat, velocity, _, apex = self._check_threat(cam, lam, threat, threat_velocity, dt)
            batch = ConeBatch.build(cam, ellipses, lam, apex, PREDICTED)
            if options.default:
                plans = plan_batch(self, batch, host, threat, velocity, t_start)
            else:
                plans = self._plan_extended(batch.cones, host, threat, velocity, options)
        else:
            if background_range is not None:
                raise InputError("pass background_range or background_ranges, not both")
            plans, apex = self._plan_regions(
                camera, ellipses, background_ranges, host, threat, threat_velocity, dt, options
            )
        best_index, status, message = select_best(plans)
        return PlanResult(
            cones=plans,
            best_index=best_index,
            status=status,
            message=message,
            wall_time=time.perf_counter() - t_start,
            predicted_threat=apex,
        )

    def plan_horizon(
        self,
        ellipses: Sequence[Ellipse],
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        dt: float,
        steps: int,
        max_speed: float,
        host: ArrayLike | None = None,
        camera: Camera | None = None,
        *,
        background_range: float | None = None,
        entry_weight: float | None = None,
        background_ranges: Sequence[float] | ArrayLike | None = None,
        threat_covariance: ArrayLike | None = None,
        confidence: float = 0.95,
    ):
        """Plan ``steps`` positions per region that enter its cone as soon as the
        speed limit allows and keep the perspective while the threat moves
        (:mod:`conic_planner.planning.horizon`: one SOCP per region).

        Args:
            ellipses: Bright regions in the current image (pixels, eq. (4)).
            threat: Current threat position ``Xt`` [m].
            threat_velocity: ``vt`` [m/s].
            dt: ΔT, the step between planned positions [s], > 0.
            steps: N, the number of steps, 1 to 200.
            max_speed: The host's speed limit [m/s], > 0: ``‖X_k − X_{k−1}‖ ≤
                max_speed·ΔT``.
            host: X_0 [m]; default the camera's position.
            camera: The camera of this frame; default the planner's.
            background_range: λ of this frame [m]; default the planner's.
            entry_weight: The slack's price w_e (default
                :data:`~conic_planner.planning.horizon.DEFAULT_ENTRY_WEIGHT`).
            background_ranges: Per-region λ_i, as in :meth:`plan`.
            threat_covariance: Σ [m²] of the threat's position, applied at every
                step (each step's robust condition is softened by its slack, like
                its cone membership), as in :meth:`plan`.
            confidence: The confidence ellipsoid's probability.

        The planner's ``robustness`` and ``flight_cost`` (each step's move) apply.
        Under any option beyond the paper's model each region's horizon SOCP is
        written in Clarabel's standard form for its options and solved by a fresh
        Clarabel solver (the default path updates one in place);
        :func:`~conic_planner.planning.horizon.horizon_problem` is the same model in cvxpy,
        checked DCP once per structure.

        Returns:
            A :class:`~conic_planner.planning.horizon.HorizonResult`; failures are statuses.
        """
        t_start = time.perf_counter()
        options = self._options(threat_covariance, confidence)
        if background_ranges is not None and background_range is not None:
            raise InputError("pass background_range or background_ranges, not both")
        cam, lam = self._frame(camera, background_range)
        ellipses = check_ellipses(ellipses)
        ranges = None
        if background_ranges is not None:
            ranges = region_ranges(ellipses, background_ranges)
            lam = max((r for r in ranges if r is not None), default=lam)
        host = _host(cam, host)
        threat, velocity, _, _ = self._check_threat(cam, lam, threat, threat_velocity, 0.0)
        dt, steps, max_speed, w_e = check_horizon_limits(dt, steps, max_speed, entry_weight)
        regions = horizon_regions(cam, ellipses, lam, ranges, threat, velocity, dt, steps)
        return solve_horizon(
            self, regions, host, threat, velocity, dt, steps, max_speed, w_e, t_start, options
        )

    def axis_plan(
        self,
        index: int,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        *,
        threat_covariance: ArrayLike | None = None,
        confidence: float = 0.95,
    ) -> ConePlan:
        """§III.E for a host inside ``cone``: the nearest point of its axis ray that
        keeps the stand-off, with its cost and checks (``method="axis"``). Under a
        flight cost "nearest" is in its distance, and with ``threat_covariance`` the
        point also meets the robust condition (one small SOCP then)."""
        index = as_int("index", index, 0)
        _check_cone(cone)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
        options = self._options(threat_covariance, confidence)
        if not options.default:
            threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
            velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
            return plan_extended_cone(self, cone, host, threat, velocity, options, True, index)
        X = cone.nearest_axis_point(host, self.min_standoff)
        return self.finish(index, cone, X, host, threat, threat_velocity, inside=True)

    def finish(
        self,
        index: int,
        cone: EllipticCone,
        X: ArrayLike,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        *,
        inside: bool = False,
        method: str | None = None,
        outcome: SolveOutcome | None = None,
        wall_time: float = 0.0,
        iterations: int = 0,
        threat_covariance: ArrayLike | None = None,
        confidence: float = 0.95,
    ) -> ConePlan:
        """The :class:`ConePlan` for a position ``X`` found in ``cone`` by any method:
        its cost evaluated in NumPy (under the planner's options) and its cone
        margin checked, and with ``threat_covariance`` its robust margin. Used by
        the planner's §III.E rule and by the NLP baselines."""
        index = as_int("index", index, 0)
        _check_cone(cone)
        X = as_vector("X", X, 3, InputError, MAX_COORDINATE)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
        options = self._options(threat_covariance, confidence)
        _, terms = self.evaluate(X, cone, host, threat, threat_velocity)
        robust = None
        if options.uncertainty is not None:
            robust = robust_margin(X, cone, options.uncertainty)
        method = method or ("axis" if inside else "socp")
        margin = float(cone.margin(X))
        cost = weighted_total(self.weights, terms)
        threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
        velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
        plan = make_plan(
            index,
            cone,
            tuple(X.tolist()),
            terms,
            cost,
            margin,
            inside,
            method,
            outcome,
            wall_time,
            threat,
            velocity,
        )
        if robust is not None:
            plan = replace(plan, robust_margin=robust)
        return replace(plan, iterations=iterations) if iterations else plan

    # -- internals ------------------------------------------------------------------

    def _options(self, threat_covariance, confidence) -> ExtendedOptions:
        """This call's options: the planner's, and the uncertain apex if given."""
        if threat_covariance is not None:
            uncertainty = ApexUncertainty(threat_covariance, confidence)
            return ExtendedOptions(self.robustness, self.flight_cost, uncertainty)
        if confidence != 0.95:  # the default needs no check (the hot path)
            ApexUncertainty.check_confidence(confidence)
        return self._base_options

    def _plan_regions(
        self, camera, ellipses, background_ranges, host, threat, velocity, dt, options
    ):
        """One cone per ellipse, each on its own background plane λ_i: the plans and
        the predicted apex, whose check uses the largest λ_i."""
        cam = self._frame(camera, 1.0)[0]
        ellipses = check_ellipses(ellipses)
        ranges = region_ranges(ellipses, background_ranges)
        valid = [r for r in ranges if r is not None]
        lam = max(valid) if valid else self._frame(cam, None)[1]
        host = _host(cam, host)
        threat, velocity, _, apex = self._check_threat(cam, lam, threat, velocity, dt)
        plans = []
        for i, region in enumerate(region_batches(cam, ellipses, ranges, [apex], [PREDICTED])):
            if isinstance(region, tuple):  # (status, message): no cone
                plans.append(ConePlan(i, region[0], None, message=region[1]))
                continue
            (batch,) = region
            if options.default:
                (plan,) = plan_batch(self, batch, host, threat, velocity, time.perf_counter())
            else:
                (plan,) = self._plan_extended(batch.cones, host, threat, velocity, options)
            plans.append(replace(plan, index=i))
        return tuple(plans), apex

    def _plan_extended(self, cones, host, threat, velocity, options) -> tuple[ConePlan, ...]:
        """Every cone's plan under options beyond the paper's model
        (:mod:`conic_planner.planning.extended`)."""
        return tuple(
            plan_extended_cone(self, cone, host, threat, velocity, options, index=i)
            for i, cone in enumerate(cones)
        )

    def _frame(self, camera, background_range) -> tuple[Camera, float]:
        """The call's camera and λ, else the planner's; an InputError if neither has one."""
        if camera is None and self.camera is None:
            raise CameraError("this Planner has no camera: pass camera= to the call or the Planner")
        if background_range is None and self.background_range is None:
            raise GeometryError(
                "this Planner has no background_range: pass background_range= "
                "to the call or the Planner"
            )
        cam = self.camera if camera is None else _check_camera(camera)
        lam = self.background_range if background_range is None else _check_range(background_range)
        return cam, lam

    @staticmethod
    def _check_threat(cam, lam, threat, threat_velocity, dt):
        threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
        velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
        dt = as_scalar("dt", dt, GeometryError)
        if not 0.0 <= dt <= MAX_DT:
            raise GeometryError(
                f"dt (the prediction step ΔT) must be ≥ 0 s and ≤ {MAX_DT:g} s, got {dt}"
            )
        check_between(cam, threat, lam, "threat")
        return threat, velocity, dt, threat + dt * velocity


def _host(camera: Camera, host) -> NDArray[np.float64]:
    """The host position [m]: ``host`` validated, or the camera's position when it is
    None (the camera rides on the host, §II.A)."""
    if host is None:
        return np.array(camera.position)
    return as_vector("host", host, 3, InputError, MAX_COORDINATE)


def _check_camera(camera) -> Camera:
    if not isinstance(camera, Camera):
        raise CameraError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
    return camera


def _check_range(background_range) -> float:
    return as_in_range(
        "background_range", background_range, MIN_RANGE, MAX_RANGE, GeometryError, " m"
    )


def _check_cone(cone) -> None:
    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
