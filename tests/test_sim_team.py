"""Issue #11: the evasive threat, several hosts (cone ×N and team), injected faults
and the gymnasium environment. Coverage, separation and stand-off are recomputed
from the logged positions and the wall's texture, independently of the loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from conic_planner import InputError
from conic_planner.sim import Faults, SimConfig, ThreatMotion, log_columns, preset, simulate
from conic_planner.sim.config import FOCAL_PX
from conic_planner.tracking.separation import separate


def texture_behind(wall, origin, through):
    """The wall's texture where the ray from ``origin`` through ``through`` meets
    the plane Z = distance, sampled at the nearest texture pixel (an independent
    reading of Background's geometry: texel (i, j) at X = cx + (i − (W−1)/2)·s)."""
    d = through - origin
    if d[2] == 0:
        return math.nan
    t = (wall.distance - origin[2]) / d[2]
    if t <= 0:
        return math.nan
    P = origin + t * d
    H, W = wall.texture.shape
    s = wall.scale
    i = (P[0] - wall.center[0]) / s + 0.5 * (W - 1)
    j = (P[1] - wall.center[1]) / s + 0.5 * (H - 1)
    if not (0 <= i <= W - 1 and 0 <= j <= H - 1):
        return float(wall.fill)
    return float(wall.texture[round(j), round(i)])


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


@pytest.fixture(scope="module")
def team_runs():
    out = {}
    for policy in ("cone", "team"):
        for motion in ("constant", "evasive"):
            cfg = SimConfig(
                scenario="scene-b",
                steps=80,
                hosts=2,
                policy=policy,
                motion=motion,
                threat=(5.0, -5.0, 60.0),
                threat_velocity=(1.0, 1.5, 0.5),
                seed=2,
            )
            out[policy, motion] = simulate(cfg)
    return out


def test_log_has_one_set_of_columns_per_host(team_runs):
    r = team_runs["team", "constant"]
    assert tuple(r.log[0]) == log_columns(2)
    assert {"host0_x", "host1_z", "good1", "region0", "covered"} <= set(r.log[0])
    assert log_columns(1)[1] == "host_x"


def test_coverage_separation_and_standoff_recomputed_from_the_log(team_runs):
    wall = preset("scene-b", seed=2, focal_px=FOCAL_PX)
    for r in team_runs.values():
        cfg = r.config
        covered = []
        for row in r.log:
            threat = np.array([row["threat_x"], row["threat_y"], row["threat_z"]])
            hosts = [np.array([row[f"host{i}_{c}"] for c in "xyz"]) for i in range(2)]
            seen = [texture_behind(wall, h, threat) for h in hosts]
            covered.append(any(x >= cfg.threshold for x in seen if not math.isnan(x)))
            # Separation and stand-off, from the positions alone.
            assert np.linalg.norm(hosts[0] - hosts[1]) >= cfg.separation
            for h in hosts:
                assert np.linalg.norm(h - threat) >= cfg.min_standoff
        # Nearest-texel against the loop's bilinear reading: they may differ on a
        # step whose ray grazes a region's rim; 5 % of the steps allowed.
        assert abs(np.mean(covered) - r.metrics.covered_fraction) <= 0.05
        assert r.metrics.min_separation >= cfg.separation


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


def test_separation_filter_keeps_two_hosts_apart():
    """Two hosts flown straight at each other at full speed stop short of the
    separation (the barrier, not the policies, keeps them apart)."""
    p = np.array([[-30.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    v = np.array([[8.0, 0.0, 0.0], [-8.0, 0.0, 0.0]])
    dt, a_max, d = 0.1, 4.0, 10.0
    closest = math.inf
    for _ in range(200):
        a = separate(p, v, np.array([[4.0, 0, 0], [-4.0, 0, 0]]), d, 8.0, a_max)
        assert np.all(np.abs(a) <= a_max)
        p = p + dt * v + 0.5 * dt * dt * a
        v = np.clip(v + dt * a, -8.0, 8.0)
        closest = min(closest, float(np.linalg.norm(p[0] - p[1])))
    assert closest >= d


# -- faults ------------------------------------------------------------------------------


def test_faults_parse_and_refuse_bad_text():
    assert Faults.parse("drop=0.2,outlier=0.05,delay=2,miss=0.1") == Faults(0.2, 0.05, 2, 0.1)
    assert Faults.parse(None) == Faults() and not Faults().any
    for bad in ("drop", "drop=x", "lag=2", "drop=2", "delay=-1", "delay=0.5"):
        with pytest.raises(InputError):
            Faults.parse(bad)


def test_each_fault_is_counted_in_the_metrics_and_the_log():
    cfg = SimConfig(scenario="scene-b", steps=60, faults="drop=0.2,outlier=0.2,delay=2,miss=0.3")
    r = simulate(cfg)
    counts = r.metrics.fault_counts
    tags = [row["faults"] for row in r.log]
    assert counts["drop"] == sum("drop" in t for t in tags) > 0
    assert counts["outlier"] == sum("outlier" in t for t in tags) > 0
    assert counts["delay"] == 2 == sum(t.startswith("delay;") or t == "delay" for t in tags)
    missed = sum(int(part.split("=")[1]) for t in tags for part in t.split(";") if "miss=" in part)
    assert counts["miss"] == missed > 0
    # The gate rejects the 10σ outliers (the chi-square gate at 0.9999: 4.6σ).
    assert counts["rejected"] >= 0.8 * counts["outlier"]
    assert all("no frame" in row["reason"] for row in r.log if "drop" in row["faults"])


def test_the_loop_never_raises_under_heavy_faults():
    for faults in ("drop=0.9", "outlier=0.9", "delay=20", "miss=1"):
        r = simulate(SimConfig(scenario="random", steps=40, faults=faults, seed=3))
        assert len(r.log) == 40


def test_dropped_frames_cost_little():
    """With 20 % of the frames dropped the cone policy keeps most of its good
    background (the filter predicts through the gaps, the plan is held)."""
    base = simulate(SimConfig(scenario="scene-a", steps=100, seed=1)).metrics
    drop = simulate(SimConfig(scenario="scene-a", steps=100, seed=1, faults="drop=0.2")).metrics
    assert drop.good_fraction_after(3) >= 0.9 * base.good_fraction_after(3)


# -- the gymnasium environment ---------------------------------------------------------


def test_gymnasium_checker_accepts_the_environment():
    pytest.importorskip("gymnasium")
    from gymnasium.utils.env_checker import check_env

    from conic_planner.sim import TrackingEnv

    env = TrackingEnv(SimConfig(steps=30))
    check_env(env, skip_render_check=False)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8


def test_cone_policy_through_the_environment_is_simulate():
    pytest.importorskip("gymnasium")
    from conic_planner.sim import TrackingEnv
    from conic_planner.sim.policies import ConePolicy

    cfg = SimConfig(scenario="scene-c", steps=60)
    env = TrackingEnv(cfg)
    env.reset(seed=5)
    policy = ConePolicy(cfg.max_speed, cfg.max_accel, cfg.dt)
    rewards = []
    truncated = False
    while not truncated:
        _, reward, terminated, truncated, _ = env.step(policy.act(env.observation))
        assert not terminated
        rewards.append(reward)
    ref = simulate(replace(cfg, seed=5))
    assert env.result().metrics.good_fraction == ref.metrics.good_fraction
    good = [row["good"] for row in ref.log]
    assert np.all(np.array(rewards) <= np.array(good) + 1e-12)
    assert sum(rewards) >= sum(good) - 0.01 * len(good)


def test_environment_refuses_several_hosts_and_steps_before_reset():
    pytest.importorskip("gymnasium")
    from conic_planner.sim import TrackingEnv

    with pytest.raises(InputError):
        TrackingEnv(SimConfig(hosts=2))
    with pytest.raises(InputError):
        TrackingEnv().step([0.0, 0.0, 0.0])


def test_simulate_cli_flies_a_team_with_faults(tmp_path, capsys):
    import json

    from conic_planner.cli import main

    log = tmp_path / "log.csv"
    args = ["simulate", "--hosts", "2", "--policy", "team", "--motion", "evasive", "--steps", "40"]
    args += ["--faults", "drop=0.2,outlier=0.1", "--quiet", "--json", "--log", str(log)]
    assert main(args) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert 0.0 <= metrics["covered_fraction"] <= 1.0
    assert len(metrics["host_good_fractions"]) == 2
    assert metrics["min_separation"] >= 10.0
    assert metrics["fault_counts"]["drop"] > 0
    header = log.read_text().splitlines()[0].split(",")
    assert tuple(header) == log_columns(2)
    for bad in (["--hosts", "0"], ["--faults", "lag=2"], ["--policy", "swarm"]):
        assert main(["simulate", "--steps", "5", "--quiet", *bad]) == 2
        assert capsys.readouterr().err.startswith("error: ")


def test_a_filter_pulled_off_the_threat_reacquires_it():
    """At 20 % outliers the gate also refuses good measurements once the estimate
    has been pulled off; after REACQUIRE refusals in a row the filter restarts,
    and the policy keeps ≥ 0.9 of its fault-free good fraction (scene B, seed 1:
    without the restart it fell to 0.59 of it)."""
    from conic_planner.sim.loop import REACQUIRE

    clean = simulate(SimConfig(scenario="scene-b", steps=100, seed=1)).metrics
    r = simulate(SimConfig(scenario="scene-b", steps=100, seed=1, faults="outlier=0.2"))
    assert r.metrics.fault_counts["reacquired"] >= 1
    assert any(f"re-acquired: {REACQUIRE}" in row["reason"] for row in r.log)
    assert r.metrics.good_fraction_after(3) >= 0.9 * clean.good_fraction_after(3)
