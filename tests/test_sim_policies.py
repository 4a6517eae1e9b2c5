"""The policies: the evasive threat against one host and a team, the team's
assignment of regions, and a one-host team against the cone policy."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from reference import texture_behind

from conic_planner.sim import SimConfig, ThreatMotion, preset, simulate
from conic_planner.sim.config import FOCAL_PX

# -- the evasive threat -------------------------------------------------------------------


def test_evasive_threat_keeps_its_speed_turns_within_its_limit_and_picks_the_darkest():
    wall = preset("scene-b", focal_px=FOCAL_PX)
    motion = ThreatMotion("evasive", (0.0, -20.0, 60.0), (2.0, 3.0, 0.5), seed=1)
    hosts = np.array([[-10.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    speed = float(np.linalg.norm([2.0, 3.0, 0.5]))
    limit = math.radians(motion.turn_rate * motion.evade_every)
    for _ in range(40):
        candidates = motion.headings()
        assert len(candidates) >= 16
        assert np.allclose(np.linalg.norm(candidates, axis=1), speed)
        before = motion.velocity
        position = motion.position
        # The darkest candidate, scored here by nearest-texel ray casting.
        scores = []
        for v in candidates:
            ahead = position + motion.look_ahead * v
            seen = [texture_behind(wall, h, ahead) for h in hosts]
            scores.append(max(-1.0 if math.isnan(x) else x for x in seen))
        for _ in range(5):  # 0.5 s: one decision
            motion.step(0.1, hosts=hosts, wall=wall)
        after = motion.velocity
        cos = float(before @ after) / (speed * speed)
        assert math.acos(min(1.0, cos)) <= limit + 1e-9
        chosen = int(np.argmin([np.linalg.norm(after - v) for v in candidates]))
        # Bilinear (the package) against nearest-texel (here) reading of the
        # texture: the choice is among the darkest within one texel's difference.
        assert scores[chosen] <= min(scores) + 40.0
    assert motion.decisions == 40


def test_evasive_motion_is_seeded_and_beats_a_single_host():
    base = SimConfig(
        scenario="scene-c", steps=80, threat=(5.0, -5.0, 60.0), threat_velocity=(1.0, 1.5, 0.5)
    )
    a = simulate(replace(base, motion="evasive"))
    b = simulate(replace(base, motion="evasive"))
    assert [r["threat_x"] for r in a.log] == [r["threat_x"] for r in b.log]
    # Against a host that does not react, the evasive threat finds dark background
    # that the constant one does not (the hovering host's runs are noise-free).
    hover = replace(base, policy="hover")
    evaded = simulate(replace(hover, motion="evasive")).metrics.good_fraction
    assert evaded < simulate(hover).metrics.good_fraction
    # Against the nominal cones' host, whose plans sit at their region's rim, on
    # average over seeds (one run's good fraction moves with the sensor noise's draw
    # by up to ±0.2 here). (Against robust cones, the default, it finds no darker
    # heading within its turn rate and look-ahead: both motions give 0.86-0.88.)
    nominal = replace(base, robust_cones=False)
    evasive, constant = [], []
    for seed in range(4):
        run = replace(nominal, seed=seed)
        evasive.append(simulate(replace(run, motion="evasive")).metrics.good_fraction)
        constant.append(simulate(run).metrics.good_fraction)
    assert np.mean(evasive) < np.mean(constant)


# -- several hosts ----------------------------------------------------------------------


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
    from conic_planner.sim.policies import TeamPolicy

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
    """With switch_cost = 0 the team of one host flies exactly the cone policy's
    path (the assignment of one host is its cheapest cone); with the default
    damping it changes region less often (TeamPolicy.switches)."""
    from conic_planner.sim.config import cone_options
    from conic_planner.sim.policies import TeamPolicy

    # Random scenario 40 of bench_closed_loop.py, where the cone policy's plans
    # jump between regions.
    cfg = SimConfig(
        scenario="random",
        seed=140,
        threat=(-2.3883047299891462, -7.325576223229547, 66.49784886457016),
        threat_velocity=(-2.8997276438132222, -0.9203876254493086, 1.486394526887908),
        steps=80,
    )
    options = cone_options(cfg)  # what the loop gives its cone policies
    cone = simulate(cfg)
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


# -- faults ------------------------------------------------------------------------------


# -- the gymnasium environment ---------------------------------------------------------


def test_step_notes_keep_the_first_reason():
    # explain() records a reason only when the step has none; assignment replaces it.
    from conic_planner.sim import StepNotes

    notes = StepNotes()
    assert (notes.planned, notes.plan_status, notes.region, notes.reason) == (False, "", -1, "")
    notes.explain("no bright region: holding the last plan")
    notes.explain("no plan yet: hovering")
    assert notes.reason == "no bright region: holding the last plan"
    notes.reason = "MPC infeasible: braking"
    assert notes.reason == "MPC infeasible: braking"
