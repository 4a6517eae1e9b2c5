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

from ._validation import (
    MAX_COORDINATE,
    MAX_DT,
    MAX_RANGE,
    MAX_SPEED,
    MIN_RANGE,
    as_in_range,
    as_scalar,
    as_vector,
)
from .camera import Camera
from .cone import ConeBatch, EllipticCone, check_between
from .costs import (
    CostTerms,
    References,
    Weights,
    cost_term_matrix,
    cost_terms,
    rate_term_present,
    transverse_speed,
)
from .ellipse import Ellipse
from .exceptions import CameraError, GeometryError, InputError, WeightsError
from .results import ConePlan, PlanResult, select_best
from .solver import ConeSolver, SolveOutcome, cone_problem_data

__all__ = ["DEFAULT_MIN_STANDOFF", "Planner"]

#: Default minimum stand-off σ between a planned position and the predicted
#: threat [m]. The paper's plans (Table 4) lie 35–50 m from the threat.
DEFAULT_MIN_STANDOFF = 5.0


class Planner:
    """Plans a host position that puts the threat in front of bright background.

    Args:
        camera: The camera (:class:`Camera`, eq. (6)) used when a call passes
            none. Its pose defines the background plane and the optical axis of
            the rate term.
        background_range: λ, the depth of the background plane along the optical
            axis [m], in [10⁻³, 10⁷]; used when a call passes none.
        weights: ``(w1, w2, w3, w4)`` of eq. (8) — proximity, robustness, rate,
            visibility. Each ≥ 0, not all zero. Default: the paper's equal weights.
        refs: The normalisation references of eq. (13) (paper defaults).
        min_standoff: σ [m], ≥ 0: every plan keeps ``‖X − X̂t‖ ≥ σ`` from the
            predicted threat (default :data:`DEFAULT_MIN_STANDOFF`, 5 m).
        clarabel_settings: Optional Clarabel settings (see
            :func:`conic_planner.solver.clarabel_settings`).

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
        camera: Camera,
        background_range: float,
        weights: Sequence[float] = (0.25, 0.25, 0.25, 0.25),
        refs: References | None = None,
        min_standoff: float = DEFAULT_MIN_STANDOFF,
        clarabel_settings=None,
    ) -> None:
        self.camera = _check_camera(camera)
        self.background_range = _check_range(background_range)
        self.weights = Weights.coerce(weights)
        if refs is None:
            refs = References()
        if not isinstance(refs, References):
            raise WeightsError(
                f"refs must be a conic_planner.References, got {type(refs).__name__}"
            )
        self.refs = refs
        self.min_standoff = as_in_range(
            "min_standoff", min_standoff, 0.0, MAX_COORDINATE, GeometryError, " m"
        )
        from .model import check_models  # cvxpy: imported with the first Planner

        check_models()
        self._solvers = {flag: ConeSolver(flag, clarabel_settings) for flag in (False, True)}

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
        return self._check_threat(cam, lam, threat, threat_velocity, dt)[3]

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
        return ConeBatch.build(cam, ellipses, lam, apex).cones()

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
    ):
        """A new cvxpy problem for ``cone``, its parameters set, to print or solve.

        Each call returns an independent ``cvxpy.Problem``. The rate term is
        present only where ``w3 ‖vt‖ sin φ > 0`` (eq. (11)).
        """
        from .model import ConeModel

        _check_cone(cone)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
        threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
        velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
        model = ConeModel(self.rate_term_present(cone, velocity))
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
        """The cost J of eqs. (8), (13) at ``X`` and its four terms (NumPy)."""
        _check_cone(cone)
        terms = cost_terms(X, cone, host, threat, threat_velocity, self.refs)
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

        Returns:
            A :class:`PlanResult`. Solver failures and unbounded cones are reported
            in each :class:`ConePlan`'s status, never raised. Every position keeps
            the stand-off ``‖X − X̂t‖ ≥ min_standoff``.

        Raises:
            InputError: (a ``ValueError``) for malformed or inconsistent input.
        """
        t_start = time.perf_counter()
        cam, lam = self._frame(camera, background_range)
        host = (
            np.array(cam.position)
            if host is None
            else as_vector("host", host, 3, InputError, MAX_COORDINATE)
        )
        threat, velocity, _, apex = self._check_threat(cam, lam, threat, threat_velocity, dt)
        batch = ConeBatch.build(cam, ellipses, lam, apex)
        cones = batch.cones()
        plans = self._plan_batch(batch, cones, host, threat, velocity, t_start)
        best_index, status, message = select_best(plans)
        return PlanResult(
            cones=plans,
            best_index=best_index,
            status=status,
            message=message,
            wall_time=time.perf_counter() - t_start,
            predicted_threat=batch.apex,
        )

    def axis_plan(
        self,
        index: int,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
    ) -> ConePlan:
        """§III.E for a host inside ``cone``: the nearest point of its axis ray that
        keeps the stand-off, with its cost and checks (``method="axis"``)."""
        _check_cone(cone)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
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
    ) -> ConePlan:
        """The :class:`ConePlan` for a position ``X`` found in ``cone`` by any method:
        its cost evaluated in NumPy and its cone margin checked. Used by the
        planner's §III.E rule and by the NLP baselines."""
        _check_cone(cone)
        X = as_vector("X", X, 3, InputError, MAX_COORDINATE)
        host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
        terms = cost_terms(X, cone, host, threat, threat_velocity, self.refs)
        method = method or ("axis" if inside else "socp")
        plan = _make_plan(
            index, cone, X, np.array(terms), self.weights, inside, method, outcome, wall_time
        )
        return replace(plan, iterations=iterations) if iterations else plan

    # -- internals ------------------------------------------------------------------

    def _frame(self, camera, background_range) -> tuple[Camera, float]:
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
        predicted = threat + dt * velocity
        check_between(cam, threat, lam, "threat")
        check_between(cam, predicted, lam, "predicted threat Xt + dt·vt")
        return threat, velocity, dt, predicted

    def _plan_batch(self, batch, cones, host, threat, velocity, t_start) -> tuple[ConePlan, ...]:
        """Every cone's plan: §III.E for the cones that hold the host, one SOCP for
        each of the others, then the costs and cone margins of all, vectorised."""
        k = len(cones)
        if k == 0:
            return ()
        apex, n, D = batch.apex, batch.normal, batch.plane_distance
        sigma = self.min_standoff
        speed = transverse_speed(n, velocity)  # ‖vt‖ sin φ, eq. (11)
        with_rate = rate_term_present(self.weights, speed)
        H = batch.soc_matrices
        axes = batch.centers - apex  # d (k, 3)
        yh = host - apex
        w = H @ yh  # (k, 2)
        inside = -(n @ yh) - np.sqrt(np.einsum("ij,ij->i", w, w)) >= 0.0
        X = np.full((k, 3), np.nan)
        # §III.E: the nearest axis point, v ≤ −σ/D (the stand-off), of the cones
        # that already hold the host.
        v_axis = np.minimum(-sigma / D, (axes @ yh) / np.einsum("ij,ij->i", axes, axes))
        X[inside] = apex + v_axis[inside, None] * axes[inside]
        outcomes: list[SolveOutcome | None] = [None] * k
        outside = np.flatnonzero(~inside)
        if len(outside):
            data = cone_problem_data(
                batch, outside, host, threat, speed, self.weights, self.refs, sigma, with_rate
            )
            solver = self._solvers[with_rate]
            for j, i in enumerate(outside):
                outcome = solver.solve(data, j, apex)
                outcomes[i] = outcome
                if outcome.status == "optimal":
                    X[i] = outcome.X
        found = np.all(np.isfinite(X), axis=1)
        Xf = np.where(found[:, None], X, apex)
        terms = cost_term_matrix(
            Xf,
            host,
            threat,
            ((Xf - apex) @ n) / D,
            batch.equivalent_radii,
            batch.intensities,
            batch.background_range,
            speed,
            self.refs,
        )
        share = (time.perf_counter() - t_start) / k
        return tuple(
            _make_plan(
                i,
                cones[i],
                X[i] if found[i] else None,
                terms[i],
                self.weights,
                bool(inside[i]),
                "axis" if inside[i] else "socp",
                outcomes[i],
                share,
            )
            for i in range(k)
        )


def _make_plan(index, cone, X, terms, weights, inside, method, outcome, share) -> ConePlan:
    """A :class:`ConePlan` from a position (or None) and its terms row."""
    solved = {}
    if outcome is not None:
        solved = {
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
    cost = float(sum(w * t for w, t in zip(weights, terms, strict=True) if w != 0.0))
    if not np.isfinite(cost):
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
    Y = X - cone.apex
    wv = cone.soc_matrix @ Y
    margin = float(-(cone.normal @ Y) - np.sqrt(wv @ wv))
    return ConePlan(
        index=index,
        status="optimal",
        cone=cone,
        method=method,
        wall_time=wall,
        cost=cost,
        position=X,
        terms=CostTerms(*(float(t) for t in terms)),
        inside=inside,
        cone_margin=margin,
        **solved,
    )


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
