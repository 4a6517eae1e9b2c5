"""What a policy sees at one step (:class:`Observation`) and what the step records
(:class:`StepNotes`, the log's columns)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

__all__ = ["Observation", "StepNotes"]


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
        offset: The host's distance from where its plan's reference is now [m]
            (NaN without a plan): large while the host flies to a far plan.
        switched: Whether this step's re-plan moved to another region (the last
            plan's background point not in the new one's region,
            :func:`~conic_planner.sim.view.same_region`).
        flying: Whether the host follows a plan this step.
    """

    planned: bool = False
    plan_status: str = ""
    mpc_status: str = ""
    region: int = -1
    reason: str = ""
    offset: float = math.nan
    switched: bool = False
    flying: bool = False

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
        threat_radius: The threat's radius [m] (a known target size; 0 if unknown).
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
    threat_radius: float = 0.0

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


# Properties over the dataclass fields (set after the class is made, so that the fields
# keep no default): detection runs, and a frame still rendering is awaited, on first read.
Observation.ellipses = property(  # type: ignore[method-assign, assignment]
    _get_ellipses, _set_ellipses, doc="The bright regions detected in the frame."
)
Observation.frame = property(  # type: ignore[method-assign, assignment]
    _get_frame, _set_frame, doc="The camera frame (uint8 gray), noise included."
)
