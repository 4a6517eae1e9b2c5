"""The team policy: several hosts share out the bright regions of their views."""

from __future__ import annotations

import numpy as np

from conic_planner.sim.policies import ConePolicy
from conic_planner.validation import as_in_range, as_int

__all__ = ["TeamPolicy"]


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
