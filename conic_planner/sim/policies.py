"""Policies: what the host does each step, behind one small protocol.

A policy has ``act(observation) -> acceleration`` [m/s², world frame] and an optional
``reset(config)``. The loop (:func:`conic_planner.sim.simulate`) clips the
acceleration to the host's limits and integrates the double integrator; a user's
own policy plugs in the same way (any object with ``act``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.planning.planner import DEFAULT_MIN_STANDOFF, Planner
from conic_planner.planning.results import ConePlan
from conic_planner.tracking.control import TrackingMPC
from conic_planner.validation import as_choice, as_in_range, as_int

__all__ = [
    "ANCHORS",
    "ConePolicy",
    "FollowPolicy",
    "HoverPolicy",
    "Observation",
    "Policy",
    "StepNotes",
    "make_policy",
]

#: What a cone policy's MPC tracks between re-plans (:class:`ConePolicy`).
ANCHORS = ("estimate", "plan")


@dataclass
class StepNotes:
    """What the loop and the policy record of one step (the log's columns).

    Attributes:
        planned: Whether the policy planned this step.
        plan_status: The plan's status (:attr:`PlanResult.status
            <conic_planner.PlanResult.status>`), "" when not planned.
        mpc_status: The MPC's status (:attr:`MPCPlan.status
            <conic_planner.MPCPlan.status>`), "" when it did not run.
        region: The region a team member was assigned, −1 for none.
        reason: Why the step did not go as planned ("" when it did).
    """

    planned: bool = False
    plan_status: str = ""
    mpc_status: str = ""
    region: int = -1
    reason: str = ""

    def explain(self, reason: str) -> None:
        """Record ``reason`` unless the step has one already (the first cause stands)."""
        if not self.reason:
            self.reason = reason


@dataclass
class Observation:
    """What a policy sees at one step.

    Attributes:
        t: Time [s].
        host_position, host_velocity: The host's state [m, m/s] (it self-localises
            perfectly, §II.A).
        camera: The camera of this frame (at the host, turned to the threat).
        frame: The rendered camera frame (uint8 gray), noise included. It may be
            given as a function of no arguments that returns it: it is then called
            once, on the first read (the loop renders on a thread of its own, and a
            policy that reads the frame waits for it).
        ellipses: The bright regions detected in it (a list of
            :class:`~conic_planner.Ellipse`). It may be given as a function of no
            arguments that returns them: it is then called once, on the first
            read. The loop does so, so that a frame is detected only when a
            policy looks at its regions (the cone policies: on re-plan steps);
            :attr:`detected` tells whether that has happened.
        threat_position, threat_velocity: The filter's estimate [m, m/s].
        threat_covariance: Its 3 × 3 position covariance [m²].
        background_range: λ, the range to the wall along the optical axis [m].
        dt: The step [s].
        predicted_covariance: ``h ↦`` the 3 × 3 covariance [m²] of the threat's
            position ``h`` seconds ahead (the filter's ``predicted(h)[1]``), or None
            before the filter has a state.
        depth: The frame's depth image [m along the optical axis] (the loop's
            depth camera, :func:`~conic_planner.sim.render.wall_depth`), or None.
        notes: The step's :class:`StepNotes`, which the policy fills in.
    """

    t: float
    host_position: NDArray[np.float64]
    host_velocity: NDArray[np.float64]
    camera: object
    frame: NDArray[np.uint8] | None
    ellipses: list | Callable[[], list]
    threat_position: NDArray[np.float64]
    threat_velocity: NDArray[np.float64]
    threat_covariance: NDArray[np.float64]
    background_range: float
    dt: float
    notes: StepNotes = field(default_factory=StepNotes)
    predicted_covariance: Callable[[float], NDArray[np.float64]] | None = None
    depth: NDArray[np.float64] | None = None

    @property
    def detected(self) -> bool:
        """Whether :attr:`ellipses` is known: given as a list, or its function
        already called."""
        return not callable(self.__dict__["_ellipses"])


def _get_ellipses(obs: Observation) -> list:
    value = obs.__dict__["_ellipses"]
    if callable(value):
        value = obs.__dict__["_ellipses"] = list(value())
    return value


def _set_ellipses(obs: Observation, value) -> None:
    obs.__dict__["_ellipses"] = value


def _get_frame(obs: Observation):
    value = obs.__dict__["_frame"]
    if callable(value):
        value = obs.__dict__["_frame"] = value()
    return value


def _set_frame(obs: Observation, value) -> None:
    obs.__dict__["_frame"] = value


# Properties over the dataclass fields (set after the class is made, so that the
# fields keep no default): the loop's detection runs on the first read of the
# regions, and a frame still rendering is waited for on the first read.
Observation.ellipses = property(  # type: ignore[method-assign, assignment]
    _get_ellipses, _set_ellipses, doc="The bright regions detected in the frame."
)
Observation.frame = property(  # type: ignore[method-assign, assignment]
    _get_frame, _set_frame, doc="The camera frame (uint8 gray), noise included."
)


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
    ):
        super().__init__(max_speed, max_accel, dt)
        self.anchor = as_choice("anchor", anchor, ANCHORS)
        self.confidence = confidence
        self.region_ranges = bool(region_ranges)
        self.weights = weights
        self.replan_every = int(replan_every)
        self.prediction = float(prediction)
        self.horizon_steps = horizon_steps
        self.min_standoff = min_standoff
        self.max_speed = max_speed

        # Built here, not in the loop: the first Planner of a process imports cvxpy
        # and checks its models. The camera and λ are passed per call.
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

    def plan_all(self, obs: Observation):
        """Plan every cone of this frame: the :class:`~conic_planner.PlanResult` (or
        ``HorizonResult``), or None (no bright region, bad geometry: the reason is
        in ``obs.notes``)."""
        if not obs.ellipses:  # (a dropped frame's reason, if any, is kept)
            obs.notes.explain("no bright region: holding the last plan")
            return None
        robust = {"background_range": obs.background_range}
        if self.region_ranges and obs.depth is not None and self.horizon_steps is None:
            robust = {"background_ranges": obs.depth}
        if self.confidence is not None and obs.predicted_covariance is not None:
            # ΔT ahead: the apex of plan(), and the first step of plan_horizon
            # (applied to every step of the horizon). The frame's λ (or the
            # regions' own) still applies.
            robust["threat_covariance"] = obs.predicted_covariance(self.prediction)
            robust["confidence"] = self.confidence
        try:
            if self.horizon_steps is None:
                result = self.planner.plan(
                    obs.ellipses,
                    obs.host_position,
                    obs.threat_position,
                    obs.threat_velocity,
                    self.prediction,
                    camera=obs.camera,
                    **robust,
                )
            else:
                result = self.planner.plan_horizon(
                    obs.ellipses,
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

    def adopt(self, plan, obs: Observation) -> None:
        """Follow ``plan`` (a :class:`~conic_planner.ConePlan` or ``HorizonPlan``)
        from now on; None keeps the last plan (logged)."""
        if plan is None:
            obs.notes.explain(f"{obs.notes.plan_status}: holding the last plan")
            return
        self.plan = plan
        self.planned_at = obs.t

    def follow_plan(self, obs: Observation) -> NDArray[np.float64]:
        """The MPC's acceleration along the current plan (hover before the first)."""
        if self.plan is None:
            obs.notes.explain("no plan yet: hovering")
            return brake(obs)
        plan = self.plan
        since = obs.t - self.planned_at
        if self.anchor == "estimate":
            p, v = obs.threat_position, obs.threat_velocity
            if isinstance(plan, ConePlan):
                return self.track(obs, lambda times: plan.reference(times, p, v))
            return self.track(obs, lambda times: plan.reference(times, p, v, since))
        return self.track(obs, lambda times: plan.reference(times + since))

    def act(self, obs: Observation) -> NDArray[np.float64]:
        if self.steps % self.replan_every == 0:
            result = self.plan_all(obs)
            if result is not None:
                self.adopt(result.best, obs)
        self.steps += 1
        return self.follow_plan(obs)


class TeamPolicy:
    """Several hosts share out the bright regions (§V: "coordinate to assign
    regions of coverage to one another").

    Every ``replan_every`` steps each host plans every cone of its own view
    (:meth:`ConePolicy.plan_all`). Cones of different hosts are the same
    background region when their axis points on the background plane (``p0``, the
    world ellipse's centre) lie within the larger world semi-major axis of the two
    (the regions overlap). The hosts are then assigned to distinct regions by the
    minimum-total-cost assignment (``scipy.optimize.linear_sum_assignment`` on the
    hosts × regions matrix of each host's optimal J, a region the host cannot plan
    costing :data:`UNPLANNED`); a host with no distinct region left takes its own
    best. A host's current region costs ``switch_cost`` less than any other (J is
    normalised, eq. (13): 0.05 is a twentieth of a term), so hosts do not swap
    regions on noise. Each host then follows its plan with its own MPC.

    Args:
        hosts: How many hosts.
        max_speed, max_accel, dt: The hosts' limits and the step.
        switch_cost: The re-assignment damping (in J).
        **options: Those of :class:`ConePolicy` (weights, replan_every, ...).
    """

    name = "team"

    #: The cost of a region a host has no optimal plan for.
    UNPLANNED = 1e6

    def __init__(self, hosts, max_speed, max_accel, dt, switch_cost: float = 0.05, **options):
        n = as_int("hosts", hosts, 1)
        self.switch_cost = as_in_range("switch_cost", switch_cost, 0.0, 1e3)
        self.members = [ConePolicy(max_speed, max_accel, dt, **options) for _ in range(n)]
        self.replan_every = self.members[0].replan_every
        self.regions: list = [None] * n  # each host's assigned region: (p0, reach)
        self.steps = 0
        self.switches = 0

    def assign(self, observations) -> list:
        """Plan every host's cones and share out the regions: per host the
        :class:`~conic_planner.ConePlan` it adopts (or None) and its region index."""
        from scipy.optimize import linear_sum_assignment

        regions: list = []  # (p0, reach)
        entries: dict = {}  # (host, region) -> the cheapest optimal plan
        own_best = []
        for i, (member, obs) in enumerate(zip(self.members, observations, strict=True)):
            result = member.plan_all(obs)
            own_best.append(None if result is None else result.best)
            if result is None:
                continue
            for plan in result.cones:
                if not plan.found:
                    continue
                p0 = plan.cone.center
                reach = float(np.linalg.norm(plan.cone.directrix, 2))  # semi-major [m]
                r = next(
                    (
                        k
                        for k, (q, rk) in enumerate(regions)
                        if np.linalg.norm(p0 - q) <= max(reach, rk)
                    ),
                    None,
                )
                if r is None:
                    regions.append((p0, reach))
                    r = len(regions) - 1
                if (i, r) not in entries or plan.cost < entries[i, r].cost:
                    entries[i, r] = plan
        n = len(self.members)
        if not regions:
            return [(None, -1)] * n
        C = np.full((n, len(regions)), self.UNPLANNED)
        for (i, r), plan in entries.items():
            C[i, r] = plan.cost
        for i, held in enumerate(self.regions):
            if held is None:
                continue
            for r, (q, rk) in enumerate(regions):
                same = np.linalg.norm(held[0] - q) <= max(held[1], rk)
                if not same and C[i, r] < self.UNPLANNED:
                    C[i, r] += self.switch_cost
        rows, cols = linear_sum_assignment(C)
        choice = [(own_best[i], -1) for i in range(n)]
        for i, r in zip(rows.tolist(), cols.tolist(), strict=True):
            if (i, r) in entries:
                choice[i] = (entries[i, r], r)
        for i, (plan, r) in enumerate(choice):
            if plan is not None and r < 0:  # its own best: find that plan's region
                for (j, k), p in entries.items():
                    if j == i and p is plan:
                        choice[i] = (plan, k)
            new = None if choice[i][1] < 0 else regions[choice[i][1]]
            held = self.regions[i]
            if held is not None and new is not None:
                if np.linalg.norm(held[0] - new[0]) > max(held[1], new[1]):
                    self.switches += 1
            if new is not None:
                self.regions[i] = new
        return choice

    def act_all(self, observations) -> list:
        """Every host's acceleration [m/s²]: re-assign on re-plan steps, then each
        host's MPC along its plan."""
        if self.steps % self.replan_every == 0:
            for (plan, r), member, obs in zip(
                self.assign(observations), self.members, observations, strict=True
            ):
                obs.notes.region = r
                member.adopt(plan, obs)
        self.steps += 1
        return [m.follow_plan(o) for m, o in zip(self.members, observations, strict=True)]


def make_policy(name: str, max_speed: float, max_accel: float, dt: float, **options) -> Policy:
    """A policy by name: ``hover``, ``follow``, ``cone`` or ``cone-horizon`` (one
    host's; ``team`` is :class:`TeamPolicy`, for all hosts at once)."""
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
