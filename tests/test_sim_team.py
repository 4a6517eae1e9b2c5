"""The team policy (``conic_planner.sim.team``): several hosts share out the
bright regions of their views."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from conic_planner.sim import SimConfig, simulate


def test_team_assigns_distinct_regions_at_least_cost(team_runs):
    r = team_runs["team", "constant"]
    replans = [row for row in r.log if row["planned0"] and row["planned1"]]
    assert replans
    distinct = [row for row in replans if row["region0"] >= 0 and row["region1"] >= 0]
    assert distinct and all(row["region0"] != row["region1"] for row in distinct)


def test_team_assignment_is_the_minimum_total_cost():
    """TeamPolicy.assign against brute force over the hosts' PlanResults."""
    from itertools import permutations

    from conic_planner.sim import Loop
    from conic_planner.sim.team import TeamPolicy

    cfg = SimConfig(scenario="scene-b", steps=5, hosts=2, policy="team", seed=4)
    loop = Loop(cfg)
    observations = loop.observe()
    team = TeamPolicy(2, 8.0, 4.0, 0.1, switch_cost=0.0)
    choice = team.assign(observations)
    results = []
    for member, obs in zip(team.members, observations, strict=True):
        args, kwargs = _args(obs)
        results.append(member.planner.plan(*args, **kwargs))
    # Regions by axis point, as TeamPolicy documents them.
    regions = []
    costs = [{}, {}]
    for i, res in enumerate(results):
        for plan in res.cones:
            if not plan.found:
                continue
            reach = np.linalg.norm(plan.cone.directrix, 2)
            k = next(
                (k for k, (q, rq) in enumerate(regions)
                 if np.linalg.norm(plan.cone.center - q) <= max(reach, rq)),
                None,
            )  # fmt: skip
            if k is None:
                regions.append((plan.cone.center, reach))
                k = len(regions) - 1
            costs[i][k] = min(costs[i].get(k, math.inf), plan.cost)
    best = min(
        (costs[0].get(a, 1e6) + costs[1].get(b, 1e6), (a, b))
        for a, b in permutations(range(len(regions)), 2)
    )
    got = sum(costs[i].get(r, 1e6) for i, (_, r) in enumerate(choice))
    # The same plans solved twice: J to Clarabel's tolerance.
    assert got == pytest.approx(best[0], rel=1e-7)


def _args(obs):
    return (
        obs.ellipses,
        obs.host_position,
        obs.threat_position,
        obs.threat_velocity,
        1.0,
    ), {"camera": obs.camera, "background_range": obs.background_range}


def test_a_one_host_team_is_the_cone_policy_with_its_switches_damped():
    """With switch_cost = 0 the team of one host flies exactly the path of the cone
    policy without its damping and its transit weight (the team has neither: the
    assignment of one host is its cheapest cone);
    with the team's damping it changes region less often (TeamPolicy.switches)."""
    from conic_planner.sim import ConePolicy
    from conic_planner.sim.config import cone_options
    from conic_planner.sim.team import TeamPolicy

    # Random scenario 40 of bench_closed_loop.py, where the cone policy's plans
    # jump between regions.
    cfg = SimConfig(
        scenario="random",
        seed=140,
        threat=(-2.3883047299891462, -7.325576223229547, 66.49784886457016),
        threat_velocity=(-2.8997276438132222, -0.9203876254493086, 1.486394526887908),
        steps=80,
    )
    options = cone_options(cfg, chooses=False)  # what the loop gives a team's members
    cone = simulate(
        cfg,
        policy=ConePolicy(
            cfg.max_speed, cfg.max_accel, cfg.dt, switch_cost=0.0, transit_weight=0.0, **options
        ),
    )
    switches = {}
    for switch_cost in (0.0, 0.05):
        team = TeamPolicy(1, cfg.max_speed, cfg.max_accel, cfg.dt, switch_cost, **options)
        run = simulate(replace(cfg, policy="team"), policy=team)
        switches[switch_cost] = team.switches
        if switch_cost == 0.0:
            for a, b in zip(cone.log, run.log, strict=True):
                assert [a[k] for k in ("host_x", "host_y", "host_z")] == [
                    b[k] for k in ("host_x", "host_y", "host_z")
                ]
    assert switches[0.05] < switches[0.0]


def test_the_team_keeps_its_own_damping_whatever_the_cone_choice_options():
    """The team assigns the regions (its own switch_cost, in J): a config's
    ``switch_cost`` and ``transit_weight``, which are the cone policy's choice,
    leave the team's run as it is, while ``covariance_horizon`` reaches its
    members' robust cones."""
    import inspect

    from conic_planner.sim import Loop
    from conic_planner.sim.team import TeamPolicy

    base = SimConfig(scenario="scene-b", policy="team", hosts=2, steps=30, seed=2)
    keys = ("host0_x", "host0_y", "host1_x", "host1_y", "region0", "region1")
    default = [[row[k] for k in keys] for row in simulate(base).log]
    other = replace(base, switch_cost=0.0, transit_weight=50.0)
    assert [[row[k] for k in keys] for row in simulate(other).log] == default
    loop = Loop(replace(base, covariance_horizon=0.3))
    own = inspect.signature(TeamPolicy).parameters["switch_cost"].default
    assert loop.team.switch_cost == own
    assert all(m.covariance_ahead() == 0.3 for m in loop.team.members)
