"""Policies: what the host does each step, behind one small protocol.

A policy has ``act(observation) -> acceleration`` [m/s², world frame] and an optional
``reset(config)``. The loop (:func:`conic_planner.sim.simulate`) clips the
acceleration to the host's limits and integrates the double integrator; a user's
own policy plugs in the same way (any object with ``act``).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.planning.planner import DEFAULT_MIN_STANDOFF, Planner
from conic_planner.planning.results import ConePlan
from conic_planner.sim.observation import Observation
from conic_planner.sim.view import (
    apparent_radius,
    occluded,
    region_point,
    same_region,
    still_bright,
    time_to_view,
)
from conic_planner.tracking.control import TrackingMPC
from conic_planner.validation import as_bool, as_choice, as_in_range

__all__ = [
    "ANCHORS",
    "MISSING_REPLANS",
    "SWITCH_COST",
    "TRANSITS",
    "TRANSIT_SPEED",
    "TRANSIT_WEIGHT",
    "ConePolicy",
    "FollowPolicy",
    "HoverPolicy",
    "Policy",
    "make_policy",
]

#: What a cone policy's MPC tracks between re-plans (:class:`ConePolicy`).
ANCHORS = ("estimate", "plan")
#: How a cone policy's host flies to a far plan (:class:`ConePolicy`).
TRANSITS = ("line_of_sight", "straight")
#: The share of its cost (J and the transit's price) a cone policy takes off the
#: region it flies to when it re-plans (:meth:`ConePolicy.choose`): a small region's
#: robust cost changes by half from frame to frame with its detected size and the
#: filter's covariance, and a host that follows each cheapest region never arrives.
SWITCH_COST = 0.8
#: The price of a second of getting there in a cone policy's choice between
#: regions [J/s] (``transit_weight``, :func:`~conic_planner.sim.view.time_to_view`): J of
#: eq. (8) is of order one, the time to a region's line of sight a few seconds.
TRANSIT_WEIGHT = 0.1
#: The largest ``transit_weight`` [J/s] and ``covariance_horizon`` [s] allowed.
MAX_TRANSIT_WEIGHT = 1e3
MAX_COVARIANCE_HORIZON = 1e3
#: Re-plans in a row a cone policy keeps its plan while the region it flies to is
#: not detected (a small region drops out of single frames on the noise).
MISSING_REPLANS = 2
#: How near its view [s of transit] the region flown to must be for a cone policy
#: to hold it only because its point is still bright in the frame
#: (:func:`~conic_planner.sim.view.still_bright`), while another region is
#: plannable: the hold is for a large region whose inscribed ellipse jumps within
#: it from frame to frame while the threat is in front of it; far from its view
#: it would keep the host in transit to a region chosen on an earlier frame.
BRIGHT_HOLD_VIEW = 1.0
#: The line-of-sight transit's speed along the line, as a share of the per-axis speed
#: limit (the rest is for the move across to the line and the threat's own motion).
TRANSIT_SPEED = 0.8


class Policy(Protocol):
    """``act(observation) -> acceleration`` [m/s²]."""

    def act(self, observation: Observation) -> NDArray[np.float64]: ...


def brake(obs: Observation) -> NDArray[np.float64]:
    """The acceleration that stops the host within one step (the loop clips it to
    the host's limits): every policy's fallback."""
    return -obs.host_velocity / max(obs.dt, 1e-9)


class _Tracker:
    """Shared by the policies that track a reference with :class:`TrackingMPC`."""

    def __init__(self, max_speed: float, max_accel: float, dt: float, horizon: int = 20):
        self.mpc = TrackingMPC(dt, horizon, max_speed, max_accel)
        self.horizon = horizon
        self.dt = float(dt)

    def track(self, obs: Observation, reference) -> NDArray[np.float64]:
        """The MPC's first acceleration towards ``reference(times) -> (r, ṙ)``; a
        braking acceleration if the MPC fails (reported in ``obs.notes``)."""
        times = obs.dt * np.arange(1, self.horizon + 1)
        r, rd = reference(times)
        plan = self.mpc.solve(obs.host_position, obs.host_velocity, r, rd)
        obs.notes.mpc_status = plan.status
        if plan.found:
            return plan.first_accel
        obs.notes.reason = f"MPC {plan.status}: braking"
        return brake(obs)


class HoverPolicy:
    """Stay: brake to a stop where the host is."""

    name = "hover"

    def act(self, obs: Observation) -> NDArray[np.float64]:
        return brake(obs)


class FollowPolicy(_Tracker):
    """§III.B: keep the initial host–threat offset, so that the background point
    behind the threat stays fixed (for a distant background)."""

    name = "follow"

    def __init__(self, max_speed, max_accel, dt):
        super().__init__(max_speed, max_accel, dt)
        self.offset = None

    def act(self, obs: Observation) -> NDArray[np.float64]:
        if self.offset is None:
            self.offset = obs.host_position - obs.threat_position
        p, v = obs.threat_position, obs.threat_velocity

        def reference(times):
            return p + self.offset + times[:, None] * v, np.tile(v, (len(times), 1))

        return self.track(obs, reference)


class ConePolicy(_Tracker):
    """The paper's planner in the loop: re-plan every ``replan_every`` steps with
    :meth:`Planner.plan` (or :meth:`Planner.plan_horizon` when ``horizon_steps`` is
    set), follow the plan's reference with the MPC every step.

    Fallback, logged in ``obs.notes.reason``: no usable cone (or no bright region)
    keeps the last plan; with none yet, it hovers.

    ``prediction`` is the planner's ΔT [s] (eq. (12)), the paper's 1 s by default.
    The planner keeps ``min_standoff + standoff_margin`` from the predicted threat:
    the host follows its plan through the MPC with bounded acceleration, and the
    margin (default 2 m) absorbs that tracking lag so that the host itself stays
    ``min_standoff`` away.

    ``robustness`` and ``flight_cost`` are the planner's options
    (:class:`~conic_planner.Planner`); with ``confidence`` set (0.95 by default)
    every plan is robust to the filter's predicted covariance of X̂t at that
    confidence (``threat_covariance`` of :meth:`Planner.plan`); None plans the
    paper's nominal cones, whose optimum lies on the cone's surface, where a small
    error of the model (the filter's lag, λ, the wall's tilt) leaves the threat
    just off its region. With ``region_ranges`` each
    region's λ_i is its median depth in the observation's depth image
    (``background_ranges``), where the camera, tilted to the threat, sees the wall
    nearer on one side than on the other.

    ``anchor`` says what the MPC tracks between re-plans (:meth:`ConePlan.reference
    <conic_planner.ConePlan.reference>`, :meth:`HorizonPlan.reference
    <conic_planner.HorizonPlan.reference>`): ``"estimate"`` (default) holds
    the plan's background point X_ell(u*) and v* of eq. (7) (each step's, for a
    ``cone-horizon`` plan) behind the filter's *latest* estimate of the threat,
    every step, so the host answers a turn of the threat at once (the control law
    that enforces the perspective); ``"plan"`` follows the plan's own reference,
    its apex moving on at the velocity estimated when it was planned.

    ``transit`` says how the host flies to a plan far from it (with ``anchor =
    "estimate"``): ``"line_of_sight"`` (default) keeps the threat in front of the
    plan's background point on the way, moving along the line of sight through the
    latest estimate at :data:`TRANSIT_SPEED` of the speed limit
    (:meth:`ConePlan.reference <conic_planner.ConePlan.reference>` with ``host``);
    ``"straight"`` flies straight to the planned position, which sweeps the line
    of sight across the background on the way.

    Between regions (:meth:`choose`, with the judgements of
    :mod:`conic_planner.sim.view`): each optimal cone costs its J plus
    ``transit_weight`` (default :data:`TRANSIT_WEIGHT`) times the seconds until its
    region is behind the threat (``time_to_view``); the region flown to has that
    cost scaled by ``1 − switch_cost`` (default :data:`SWITCH_COST`), and is held while
    the threat hides it (``occluded``) or its point stays bright
    (``still_bright``; flying the line of sight, only while the host is within
    :data:`BRIGHT_HOLD_VIEW` seconds of its view or no other region is
    plannable), and otherwise through up to :data:`MISSING_REPLANS` re-plans
    whose frame lacks it. With ``inset`` (default) nominal cones are planned on
    the regions inset by the threat's apparent radius (:meth:`regions`).

    ``covariance_horizon`` [s] is how far ahead the filter's covariance is taken
    for the robust cones (:meth:`covariance_ahead`). By default it is the time a
    plan is flown before the next one, ``replan_every·dt``, plus the frame's age,
    ``dt``: the host holds the plan's background point behind the filter's latest
    estimate every step (``anchor="estimate"``), so the prediction a plan must
    survive is the one to the next re-plan, not the planner's ΔT (``prediction``),
    which still places the cone's apex (eq. (12)). With ``anchor="plan"``, and
    for ``cone-horizon``, the default is ΔT.
    ``threshold`` is the detection threshold [gray levels] ``still_bright`` uses.
    """

    name = "cone"

    def __init__(
        self,
        max_speed,
        max_accel,
        dt,
        weights=(0.25, 0.25, 0.25, 0.25),
        replan_every: int = 5,
        prediction: float = 1.0,
        horizon_steps: int | None = None,
        min_standoff: float = DEFAULT_MIN_STANDOFF,
        standoff_margin: float = 2.0,
        robustness: str = "axial",
        flight_cost=None,
        confidence: float | None = 0.95,
        region_ranges: bool = False,
        anchor: str = "estimate",
        transit: str = "line_of_sight",
        covariance_horizon: float | None = None,
        transit_weight: float = TRANSIT_WEIGHT,
        switch_cost: float = SWITCH_COST,
        inset: bool = True,
        threshold: float = 128.0,
    ):
        super().__init__(max_speed, max_accel, dt)
        self.anchor = as_choice("anchor", anchor, ANCHORS)
        self.transit = as_choice("transit", transit, TRANSITS)
        self.covariance_horizon = (
            None
            if covariance_horizon is None
            else as_in_range(
                "covariance_horizon", covariance_horizon, 0.0, MAX_COVARIANCE_HORIZON, unit=" s"
            )
        )
        self.transit_weight = as_in_range(
            "transit_weight", transit_weight, 0.0, MAX_TRANSIT_WEIGHT, unit=" J/s"
        )
        self.switch_cost = as_in_range("switch_cost", switch_cost, 0.0, 1.0)
        self.missing = 0  # re-plans in a row whose frame lacked the region flown to
        self.inset = as_bool("inset", inset)
        self.threshold = as_in_range("threshold", threshold, 0.0, 255.0)
        self.confidence = confidence
        self.region_ranges = bool(region_ranges)
        self.weights = weights
        self.replan_every = int(replan_every)
        self.prediction = float(prediction)
        self.horizon_steps = horizon_steps
        self.min_standoff = min_standoff
        self.max_speed = max_speed

        # Built here, not in the loop (the first Planner imports cvxpy); camera, λ per call.
        self.planner = Planner(
            None,
            None,
            weights,
            min_standoff=min_standoff + standoff_margin,
            robustness=robustness,
            flight_cost=flight_cost,
        )
        self.plan = None
        self.planned_at = 0.0
        self.steps = 0
        if horizon_steps is not None:
            self.name = "cone-horizon"

    def regions(self, obs: Observation) -> list:
        """The frame's regions as the planner sees them: with ``inset`` each ellipse's
        semi-axes shortened by the threat's apparent radius ``f·r/ρ`` [px] (r the
        threat's radius, ρ its estimated range), so that a plan keeps the whole
        threat, not only its centre, in front of the region; by at most half the
        minor semi-axis, so that a region smaller than the threat (seen from near)
        stays a region to fly back from. Nominal cones only: a nominal plan lies on
        its cone's surface, near the host, where the threat's disc at the current
        range straddles the region's rim; a robust plan keeps the confidence
        ellipsoid inside, far larger than the threat at the range it plans for."""
        robust = self.confidence is not None and obs.predicted_covariance is not None
        radius_px = apparent_radius(obs)
        if not self.inset or robust or radius_px <= 0.0:
            return list(obs.ellipses)
        return [e.inset(min(radius_px, 0.5 * e.b)) for e in obs.ellipses]

    def plan_all(self, obs: Observation):
        """Plan every cone of this frame: the :class:`~conic_planner.PlanResult` (or
        ``HorizonResult``), or None (no bright region, bad geometry: the reason is
        in ``obs.notes``)."""
        if not obs.ellipses:  # (a dropped frame's reason, if any, is kept)
            obs.notes.explain("no bright region: holding the last plan")
            return None
        ellipses = self.regions(obs)
        robust = {"background_range": obs.background_range}
        if self.region_ranges and obs.depth is not None and self.horizon_steps is None:
            robust = {"background_ranges": obs.depth}
        if self.confidence is not None and obs.predicted_covariance is not None:
            # The first step of plan_horizon's covariance applies to every step of
            # the horizon. The frame's λ (or the regions' own) still applies.
            robust["threat_covariance"] = obs.predicted_covariance(self.covariance_ahead())
            robust["confidence"] = self.confidence
        try:
            if self.horizon_steps is None:
                result = self.planner.plan(
                    ellipses,
                    obs.host_position,
                    obs.threat_position,
                    obs.threat_velocity,
                    self.prediction,
                    camera=obs.camera,
                    **robust,
                )
            else:
                result = self.planner.plan_horizon(
                    ellipses,
                    obs.threat_position,
                    obs.threat_velocity,
                    self.prediction,
                    self.horizon_steps,
                    self.max_speed,
                    host=obs.host_position,
                    camera=obs.camera,
                    **robust,
                )
        except ValueError as exn:  # the package's InputError: bad geometry this frame
            obs.notes.reason = f"not planned: {exn}"
            return None
        obs.notes.planned = True
        obs.notes.plan_status = result.status
        return result

    def covariance_ahead(self) -> float:
        """How far ahead [s] the robust cones take the filter's covariance (the
        class docstring): ``covariance_horizon``, or by default ``(replan_every +
        1)·dt`` for one cone with ``anchor="estimate"``, and ΔT with
        ``anchor="plan"`` and for a horizon plan (its steps are flown over NΔT;
        at the shorter horizon ``cone-horizon`` loses Scene C under weave, 1.00 →
        0.28)."""
        if self.covariance_horizon is not None:
            return self.covariance_horizon
        if self.anchor == "estimate" and self.horizon_steps is None:
            return (self.replan_every + 1) * self.dt
        return self.prediction

    def choose(self, result, obs: Observation):
        """The plan to fly among ``result``'s optimal cones: the one minimising
        ``J + w·t_go`` (``transit_weight`` w; t_go [s]
        :func:`~conic_planner.sim.view.time_to_view`), where the cone of the region
        being flown to (:func:`~conic_planner.sim.view.same_region` of the current
        plan's background point) has that total scaled by ``1 − switch_cost``, so
        that the host does not swap between regions of similar cost on the noise
        of their detection. With neither (both 0) it is the planner's selection,
        the cheapest cone. Horizon plans (:class:`~conic_planner.HorizonPlan`) take the
        same damping and holds on their region
        (:func:`~conic_planner.sim.view.region_point`), without the transit weight:
        a horizon plan prices its own transit."""
        plans = result.plans if self.horizon_steps is not None else result.cones
        found = [c for c in plans if c.status == "optimal"]
        held = None if self.plan is None else region_point(self.plan)
        # The plans of the region flown to (the held point's), judged once.
        flown = {id(c) for c in found if held is not None and same_region(c, held)}
        if held is not None and self.switch_cost > 0.0:
            if not flown:
                if occluded(held, obs):
                    obs.notes.explain("the region flown to is behind the threat: holding its plan")
                    return None
                if still_bright(held, obs, self.threshold) and (not found or self.near_view(obs)):
                    obs.notes.explain("the region flown to is detected elsewhere: holding its plan")
                    return None
                self.missing += 1
                if self.missing <= MISSING_REPLANS:  # not seen this frame: hold it
                    obs.notes.explain("the region flown to is not detected: holding its plan")
                    return None
            else:
                self.missing = 0
        if not found:
            return result.best

        def total(plan):
            cost = plan.cost
            if self.transit_weight and isinstance(plan, ConePlan):
                t_go = time_to_view(plan, obs, self.max_speed, self.flies_line_of_sight)
                cost += self.transit_weight * t_go
            if id(plan) in flown:
                cost *= 1.0 - self.switch_cost
            return cost

        return min(found, key=total)

    def near_view(self, obs: Observation) -> bool:
        """Whether the current plan's region is within :data:`BRIGHT_HOLD_VIEW` s of
        transit of its view along the line of sight
        (:func:`~conic_planner.sim.view.time_to_view`). Always for a horizon plan,
        which prices its own transit, and for a host that does not hold the line
        of sight on the way (:attr:`flies_line_of_sight` false: ``transit =
        "straight"``, or ``anchor = "plan"``, where the rule would take the
        closed-loop benchmark's 50 random scenarios from 0.98 (worst 0.80) to 0.97
        (0.69))."""
        if not isinstance(self.plan, ConePlan) or not self.flies_line_of_sight:
            return True
        return time_to_view(self.plan, obs, self.max_speed) <= BRIGHT_HOLD_VIEW

    @property
    def flies_line_of_sight(self) -> bool:
        """Whether the host flies to a far plan along its line of sight (``transit =
        "line_of_sight"`` with ``anchor = "estimate"``); with ``anchor = "plan"`` it
        follows the plan's own reference, straight to the planned position."""
        return self.anchor == "estimate" and self.transit == "line_of_sight"

    def adopt(self, plan, obs: Observation) -> None:
        """Follow ``plan`` (a :class:`~conic_planner.ConePlan` or ``HorizonPlan``)
        from now on; None keeps the last plan (logged)."""
        if plan is None:
            obs.notes.explain(f"{obs.notes.plan_status}: holding the last plan")
            return
        old = self.plan
        if old is not None:
            obs.notes.switched = not same_region(plan, region_point(old))
        self.plan = plan
        self.planned_at = obs.t

    def follow_plan(self, obs: Observation) -> NDArray[np.float64]:
        """The MPC's acceleration along the current plan (hover before the first)."""
        if self.plan is None:
            obs.notes.explain("no plan yet: hovering")
            return brake(obs)
        obs.notes.flying = True
        if isinstance(self.plan, ConePlan):
            now = self.plan.reference([0.0], obs.threat_position, obs.threat_velocity)[0][0]
            obs.notes.offset = float(np.linalg.norm(now - obs.host_position))
        return self.track(obs, self.reference(obs))

    def reference(self, obs: Observation):
        """The reference the MPC tracks this step: ``times`` [s] ahead ↦ positions
        and velocities, by ``anchor`` and ``transit`` (the class docstring)."""
        plan = self.plan
        since = obs.t - self.planned_at
        if self.anchor == "plan":
            return lambda times: plan.reference(np.asarray(times, float) + since)
        p, v = obs.threat_position, obs.threat_velocity
        if not isinstance(plan, ConePlan):
            return lambda times: plan.reference(times, p, v, since)
        along = {}
        if self.transit == "line_of_sight":
            along = {
                "host": obs.host_position,
                "transit_speed": TRANSIT_SPEED * self.max_speed,
                "standoff": self.min_standoff,
            }
        return lambda times: plan.reference(times, p, v, **along)

    def act(self, obs: Observation) -> NDArray[np.float64]:
        if self.steps % self.replan_every == 0:
            result = self.plan_all(obs)
            if result is not None:
                self.adopt(self.choose(result, obs), obs)
        self.steps += 1
        return self.follow_plan(obs)


def make_policy(name: str, max_speed: float, max_accel: float, dt: float, **options) -> Policy:
    """A policy by name: ``hover``, ``follow``, ``cone`` or ``cone-horizon`` (one
    host's; ``team`` is :class:`~conic_planner.sim.team.TeamPolicy`, for all hosts at once)."""
    if name == "hover":
        return HoverPolicy()
    if name == "follow":
        return FollowPolicy(max_speed, max_accel, dt)
    if name == "cone":
        return ConePolicy(max_speed, max_accel, dt, **options)
    if name == "cone-horizon":
        return ConePolicy(max_speed, max_accel, dt, horizon_steps=10, **options)
    raise InputError(
        f"policy must be one of ('hover', 'follow', 'cone', 'cone-horizon'), got {name!r}"
    )
