"""What a plan returns: one :class:`ConePlan` per cone and the :class:`PlanResult`.

Every plan carries its status, its cost broken down by the terms of eq. (13),
and how it was verified (:attr:`ConePlan.verification`). The statuses, and what
a caller should do on each, are listed in the docs (Concepts, "Statuses").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import EllipticCone
from conic_planner.model.costs import CostTerms
from conic_planner.planning.reference import (
    as_times,
    background_point,
    cone_reference,
    held_reference,
    newer_estimate,
    transit_reference,
)
from conic_planner.validation import (
    MAX_COORDINATE,
    MAX_HOST_SPEED,
    as_in_range,
    as_positive,
    as_vector,
)

__all__ = [
    "ConePlan",
    "HorizonPlan",
    "HorizonResult",
    "PlanResult",
    "select_best",
    "select_best_of",
]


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
            point lies ‖X − Xt‖ ≥ λ from the threat, or ``"no_background_range"``
            for a region without a valid depth (``background_ranges``).
        cost: The normalised J of eqs. (8) and (13) at :attr:`position`, evaluated
            in NumPy; None unless ``status == "optimal"``.
        position: The proposed host position X [m]; None unless optimal.
        terms: The four normalised terms of eq. (13); None unless optimal.
        inside: Whether the host was already inside this cone (§III.E). Then the
            plan is the nearest point of the cone's axis ray and no SOCP is solved.
        method: ``"socp"`` (solved by Clarabel), ``"axis"`` (the §III.E rule), or
            ``"nlp-slsqp"``/``"nlp-trust-constr"`` (:mod:`conic_planner.fixtures.baselines`).
        wall_time: Wall time attributable to this cone [s]: its Clarabel calls plus an
            equal share of the plan's batched work (cones, data, checks).
        clarabel_time: Time spent inside Clarabel, data update and solve [s] (0
            for ``"axis"``).
        iterations: Interior-point iterations (0 for ``"axis"``).
        cone_margin: ``EllipticCone.margin`` at the position [m], checked in NumPy
            after solving; at least ``−EllipticCone.margin_tolerance`` for a plan in
            its cone (see :attr:`verified`). None unless optimal.
        duality_gap: ``|primal − dual|`` objective gap reported by Clarabel; None
            for ``"axis"`` plans and failures.
        primal_residual: Clarabel's primal residual, None when not solved.
        dual_residual: Clarabel's dual residual, None when not solved.
        message: Why the cone has no plan ("" when optimal).
        cone: The cone itself (eq. (12)); None for a region given no background
            range (``"no_background_range"``) or one whose plane is not beyond the
            threat (``"infeasible"``), see ``Planner.plan(background_ranges=)``.
        robust_margin: With ``threat_covariance``: the robust condition's slack at
            the position [m] (:func:`conic_planner.planning.extended.robust_margin`), ≥ 0
            when every apex of the confidence ellipsoid keeps X in its cone; None
            otherwise.
        threat: Xt [m] and ``threat_velocity`` vt [m/s] the plan was made for (for
            :meth:`reference`).
    """

    index: int
    status: str
    cone: EllipticCone | None = field(repr=False)
    method: str = "socp"
    wall_time: float = 0.0
    cost: float | None = None
    position: NDArray[np.float64] | None = None
    terms: CostTerms | None = None
    inside: bool = False
    clarabel_time: float = 0.0
    iterations: int = 0
    cone_margin: float | None = None
    duality_gap: float | None = None
    primal_residual: float | None = None
    dual_residual: float | None = None
    message: str = ""
    threat: NDArray[np.float64] | None = field(default=None, repr=False)
    threat_velocity: NDArray[np.float64] | None = field(default=None, repr=False)
    robust_margin: float | None = None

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

    def reference(
        self,
        times,
        threat=None,
        threat_velocity=None,
        *,
        host=None,
        transit_speed: float | None = None,
        standoff: float = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(positions, velocities)`` (n, 3): the plan as a moving reference at
        ``times`` [s].

        The plan's cone coordinates (u*, v*) of eq. (7) are kept while the apex
        moves with the threat: ``r(t) = X̂t(t) + v*(X_ell(u*) − X̂t(t))``, and
        ``ṙ = (1 − v*) vt``; the background point ``X_ell(u*)``
        (:attr:`background_point`) does not move, so the threat stays in front of
        it.

        Without ``threat``, ``times`` count from the moment of planning and
        ``X̂t(t) = Xt + t vt`` with the plan's own Xt and vt: at ``t = ΔT`` it is
        the planned position.

        With ``threat`` and ``threat_velocity`` (a newer estimate of the threat's
        position [m] and velocity [m/s], e.g. the filter's at this step), the apex
        is re-anchored on it: ``X̂t(t) = threat + t · threat_velocity``, ``times``
        counting from that estimate. This is the control law that holds the plan's
        perspective between re-plans: the host answers a turn of the threat at
        once, not at the next plan.

        With ``host`` [m] and ``transit_speed`` [m/s] the way there keeps the view
        too: the reference starts at the host's own point of the line of sight
        through X̂t and ``X_ell(u*)`` and moves along that line to v* at
        ``transit_speed`` (:func:`~conic_planner.planning.reference.transit_reference`),
        rather than straight to the planned position, so that the threat stays in
        front of the plan's region on the way. A host not behind the threat by
        ``standoff`` [m] keeps the straight reference.
        """
        if not self.found or self.threat is None:
            raise InputError(f"this cone has no plan to follow (status {self.status!r})")
        t = as_times(times)
        held = newer_estimate(threat, threat_velocity)
        apex, velocity = (self.threat, self.threat_velocity) if held is None else held
        x_ell, v = self._coordinates
        if host is not None or transit_speed is not None:
            if host is None or transit_speed is None:
                raise InputError("give both host and transit_speed, or neither")
            host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
            speed = as_positive("transit_speed", transit_speed, InputError, MAX_HOST_SPEED)
            standoff = as_in_range("standoff", standoff, 0.0, MAX_COORDINATE, InputError, " m")
            transit = transit_reference(x_ell, v, apex, velocity, t, host, speed, standoff)
            if transit is not None:
                return transit
        return held_reference(x_ell, v, apex, velocity, t)

    @property
    def background_point(self) -> NDArray[np.float64]:
        """``X_ell(u*)`` [m]: the point of the background plane (eq. (6)) in front of
        which the plan puts the predicted threat, seen from :attr:`position`."""
        if not self.found:
            raise InputError(f"this cone has no plan (status {self.status!r})")
        return self._coordinates[0].copy()

    @cached_property
    def _coordinates(self) -> tuple[NDArray[np.float64], float]:
        """``(X_ell(u*), v*)`` of :attr:`position` in its cone, eq. (7)."""
        return background_point(self.cone, self.position)

    @property
    def verified(self) -> bool:
        """True when the position was checked to lie in its cone (in NumPy)."""
        if not (self.found and self.cone_margin is not None):
            return False
        tol = self.cone.margin_tolerance(self.position)
        robust_ok = self.robust_margin is None or self.robust_margin >= -tol
        return bool(self.cone_margin >= -tol and robust_ok)


@dataclass(frozen=True)
class PlanResult:
    """All cones' plans and the selected one.

    Attributes:
        cones: One :class:`ConePlan` per input ellipse, in input order.
        best_index: Index of the cheapest optimal cone, or None.
        status: ``"optimal"`` when a cone was selected, ``"no_ellipses"`` for an
            empty input, ``"no_usable_cone"`` when no cone has an optimal plan.
        message: Why there is no best plan ("" when there is one).
        wall_time: Wall time of the whole :meth:`Planner.plan` call [s].
        predicted_threat: ``X̂t = Xt + ΔT vt`` (eq. (12)) [m].
    """

    cones: tuple[ConePlan, ...]
    best_index: int | None
    status: str
    message: str
    wall_time: float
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


def select_best_of(plans) -> tuple[int | None, str, str]:
    """:func:`select_best` for any plans with ``found``, ``cost``, ``index`` and
    ``status`` (cone plans and horizon plans), inputs trusted."""
    if not plans:
        return None, "no_ellipses", "no ellipses were given, so there is no cone to plan in"
    usable = [p for p in plans if p.found]
    if not usable:
        reasons = "; ".join(f"cone {p.index}: {p.status}" for p in plans)
        return None, "no_usable_cone", f"no cone has an optimal plan ({reasons})"
    best = min(usable, key=lambda p: (p.cost, p.index))
    return best.index, "optimal", ""


def select_best(plans: Sequence[ConePlan]) -> tuple[int | None, str, str]:
    """``(best_index, status, message)``: the cheapest cone whose status is
    ``"optimal"`` (ties: the lowest index), or why there is none."""
    try:
        plans = None if isinstance(plans, str | bytes) else list(plans)
    except TypeError:
        plans = None
    if plans is None or not all(isinstance(p, ConePlan) for p in plans):
        raise InputError("plans must be a sequence of conic_planner.ConePlan")
    return select_best_of(plans)


@dataclass(frozen=True)
class HorizonPlan:
    """The horizon plan for one background region.

    Attributes:
        index: 0-based position of the ellipse in the input list.
        status: ``"optimal"``, ``"unbounded"``, or a failure (as :class:`ConePlan`).
        positions: (steps, 3) X_1 … X_N [m], one per ΔT (None unless optimal).
        cost: The objective above at the positions, evaluated in NumPy.
        entry_step: The first step k (1-based) whose position lies in its cone
            (``cone_k.margin ≥ −margin_tolerance``), or None if none does.
        slacks: (steps,) s_k [m], how far each position is from its cone (0 inside).
        cones: cone_1 … cone_N of this region (eq. (12), apex X̂t,k).
        dt: ΔT [s].
        threat: Xt [m] and ``threat_velocity`` vt [m/s], for :meth:`reference`.
        host: X_0 [m].
        clarabel_time: Time inside Clarabel [s]; ``iterations`` its iterations.
        message: Why there is no plan ("" when optimal).
    """

    index: int
    status: str
    cones: tuple[EllipticCone, ...] = field(repr=False)
    dt: float
    threat: NDArray[np.float64] = field(repr=False)
    threat_velocity: NDArray[np.float64] = field(repr=False)
    host: NDArray[np.float64] = field(repr=False)
    positions: NDArray[np.float64] | None = None
    cost: float | None = None
    entry_step: int | None = None
    slacks: NDArray[np.float64] | None = None
    clarabel_time: float = 0.0
    iterations: int = 0
    message: str = ""

    @property
    def found(self) -> bool:
        """True when the region has a plan (``status == "optimal"``)."""
        return self.status == "optimal"

    def reference(
        self,
        times: ArrayLike,
        threat: ArrayLike | None = None,
        threat_velocity: ArrayLike | None = None,
        elapsed: float = 0.0,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(positions, velocities)`` (n, 3) of the plan at ``times`` [s], counted
        from ``elapsed`` seconds after the plan was made (default 0: from then).

        Within the horizon the plan is followed piecewise linearly through
        ``X_0 = host, X_1, …, X_N`` at ``0, ΔT, …, NΔT`` after planning (the
        velocity is each segment's); beyond it the last position's cone
        coordinates (u*, v*) are kept while the apex moves with the threat, as
        :meth:`ConePlan.reference`.

        With ``threat`` and ``threat_velocity`` (a newer estimate of the threat's
        position [m] and velocity [m/s], holding at ``elapsed``, e.g. the filter's
        at this step), every step is re-anchored on it, as
        :meth:`ConePlan.reference` re-anchors its one position: ``X_k`` keeps its
        background point ``X_ell(u_k)`` and ``v_k`` (eq. (7)) in ``cone_k`` while
        its apex becomes ``threat + (kΔT − elapsed) · threat_velocity``, the new
        estimate's prediction for that step. ``X_0`` stays the host.
        """
        if not self.found:
            raise InputError(f"this horizon plan has no positions (status {self.status!r})")
        t = as_times(times)
        elapsed = as_in_range("elapsed", elapsed, 0.0, np.inf, InputError, " s (since planning)")
        held = newer_estimate(threat, threat_velocity)
        tau = t + elapsed  # since planning
        N = len(self.positions)
        knots = np.arange(N + 1) * self.dt
        if held is None:
            path = np.vstack([self.host, self.positions])
        else:
            x_ell, v = self._coordinates
            apex = held[0][None, :] + (knots[1:] - elapsed)[:, None] * held[1][None, :]
            path = np.vstack([self.host, apex + v[:, None] * (x_ell - apex)])
        pos = np.empty((len(t), 3))
        vel = np.empty((len(t), 3))
        within = tau <= knots[-1]
        seg = np.clip(np.searchsorted(knots, tau[within], side="right") - 1, 0, N - 1)
        frac = (tau[within] - knots[seg]) / self.dt
        pos[within] = path[seg] + frac[:, None] * (path[seg + 1] - path[seg])
        vel[within] = (path[seg + 1] - path[seg]) / self.dt
        if np.any(~within):
            if held is None:
                p, w = cone_reference(
                    self.cones[-1],
                    self.positions[-1],
                    self.threat,
                    self.threat_velocity,
                    tau[~within],
                )
            else:
                x_ell, v = self._coordinates
                p, w = held_reference(x_ell[-1], v[-1], *held, tau[~within] - elapsed)
            pos[~within], vel[~within] = p, w
        return pos, vel

    @cached_property
    def _coordinates(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(X_ell(u_k), v_k)`` of every step's position in its cone, eq. (7):
        (steps, 3) and (steps,)."""
        pairs = [background_point(c, x) for c, x in zip(self.cones, self.positions, strict=True)]
        return np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])


@dataclass(frozen=True)
class HorizonResult:
    """Every region's horizon plan and the cheapest.

    Attributes:
        plans: One :class:`HorizonPlan` per ellipse, in input order.
        best_index: Index of the cheapest optimal plan, or None.
        status: ``"optimal"``, ``"no_ellipses"`` or ``"no_usable_cone"``.
        message: Why there is no best plan ("" when there is one).
        wall_time: Wall time of the call [s].
    """

    plans: tuple[HorizonPlan, ...]
    best_index: int | None
    status: str
    message: str
    wall_time: float

    @property
    def best(self) -> HorizonPlan | None:
        """The selected plan, or None."""
        return None if self.best_index is None else self.plans[self.best_index]
