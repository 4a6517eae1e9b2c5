"""The policies: the evasive threat against one host and a team, the team's
assignment of regions, and a one-host team against the cone policy."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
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
    # Against the cone policy it changes the run (its trajectory reacts to the
    # host's view) but finds no darker heading within its turn rate and look-ahead:
    # the host holds its region (0.61 nominal, 0.88 robust, under both motions).
    run = replace(base, seed=1, robust_cones=False)
    chased = simulate(replace(run, motion="evasive"))
    assert [r["threat_x"] for r in chased.log] != [r["threat_x"] for r in simulate(run).log]


def test_the_cone_policy_keeps_its_region_against_noise_of_cost():
    # Two regions of one frame planned by the Planner: the policy flying to the
    # dearer one keeps it while it costs less than 1/(1 − switch_cost) times the
    # cheaper, and moves when it costs more; without a plan it takes the cheapest;
    # a frame without the region flown to keeps the plan for MISSING_REPLANS
    # re-plans, then takes the cheapest.
    from conic_planner import Planner, paper
    from conic_planner.sim.observation import Observation
    from conic_planner.sim.policies import MISSING_REPLANS, ConePolicy

    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, -5, 2], 1.0)
    cheap, dear = sorted((c for c in result.cones if c.found), key=lambda c: c.cost)
    obs = Observation(
        0.0,
        np.zeros(3),
        np.zeros(3),
        None,
        None,
        [],
        np.zeros(3),
        np.zeros(3),
        np.eye(3),
        1000.0,
        0.1,
    )
    ratio = dear.cost / cheap.cost
    for switch_cost, keeps in ((1.0 - 1.0 / ratio + 0.01, True), (1.0 - 1.0 / ratio - 0.01, False)):
        policy = ConePolicy(8.0, 4.0, 0.1, switch_cost=switch_cost)
        assert policy.choose(result, obs) is cheap  # no plan yet
        policy.plan = dear
        assert (policy.choose(result, obs) is dear) == keeps
    policy = ConePolicy(8.0, 4.0, 0.1)
    policy.plan = dear
    only_cheap = replace(result, cones=(cheap,))
    for _ in range(MISSING_REPLANS):
        assert policy.choose(only_cheap, obs) is None  # hold the plan
    assert policy.choose(only_cheap, obs) is cheap


def test_the_damping_discounts_the_region_flown_to_with_its_way_there():
    # The region flown to has its whole cost, J + w·t_go, scaled by 1 − s: the
    # policy flying to the far region keeps it while (1 − s)(J_far + w·t_far) <
    # J_near + w·t_near, so up to w* = (J_near − (1 − s)·J_far) / ((1 − s)·t_far −
    # t_near), and leaves it past w*. Scaling J alone would leave it from a w
    # between 0 and w* on, where this rule keeps it.
    from conic_planner import Planner, paper
    from conic_planner.sim.observation import Observation
    from conic_planner.sim.policies import ConePolicy
    from conic_planner.sim.view import time_to_view

    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, -5, 2], 1.0)
    obs = Observation(
        0.0,
        np.asarray(paper.HOST, float),
        np.zeros(3),
        None,
        None,
        [],
        np.asarray(paper.THREAT, float),
        np.zeros(3),
        np.eye(3),
        1000.0,
        0.1,
    )
    speed, s = 8.0, 0.3
    times = {id(c): time_to_view(c, obs, speed) for c in result.cones if c.found}
    far, near = sorted((c for c in result.cones if c.found), key=lambda c: -times[id(c)])
    t_far, t_near = times[id(far)], times[id(near)]
    assert (1.0 - s) * t_far > t_near and (1.0 - s) * far.cost < near.cost  # w* > 0
    w = (near.cost - (1.0 - s) * far.cost) / ((1.0 - s) * t_far - t_near)
    j_only = (near.cost - (1.0 - s) * far.cost) / (t_far - t_near)
    assert 0.0 < j_only < w
    for weight, keeps in ((0.99 * w, True), (1.01 * w, False), (0.5 * (j_only + w), True)):
        policy = ConePolicy(speed, 4.0, 0.1, switch_cost=s, transit_weight=weight)
        policy.plan = far
        assert policy.choose(result, obs) is (far if keeps else near)


def test_bad_steps_have_one_cause_each():
    # bad_cause's order: a fault, then a lost threat, then no plan, a recent switch,
    # transit beyond 5 m and 10 % of the range, else off the region.
    from conic_planner.sim.metrics import SWITCH_WINDOW, bad_cause
    from conic_planner.sim.observation import StepNotes

    flying = StepNotes(flying=True, offset=1.0)
    assert bad_cause(True, "drop", StepNotes(), 0.0, 50.0) == ""
    assert bad_cause(False, "drop", flying, 0.0, 50.0) == "fault"
    lost = StepNotes(reason="the threat is behind the camera: no measurement")
    assert bad_cause(False, "", lost, 9.0, 50.0) == "threat lost"
    assert bad_cause(False, "", StepNotes(), 9.0, 50.0) == "no region"
    assert bad_cause(False, "", flying, SWITCH_WINDOW, 50.0) == "switched"
    far = StepNotes(flying=True, offset=30.0)
    assert bad_cause(False, "", far, 9.0, 200.0) == "transit"
    assert bad_cause(False, "", far, 9.0, 400.0) == "off region"  # 30 m < 10 % of 400 m
    assert bad_cause(False, "", flying, 9.0, 50.0) == "off region"
    assert sum(simulate(SimConfig(steps=30)).metrics.bad_causes.values()) <= 30


def test_a_still_bright_region_is_held_near_its_view_not_from_afar():
    # The region flown to is not among this frame's plans while its point is still
    # bright in the frame. A host on its line of sight (0 s from its view) holds
    # the plan for as long as that lasts, as does one with no other region to
    # plan; a host 30 m off that line (30 / 8 = 3.75 s at the speed limit, past
    # BRIGHT_HOLD_VIEW) holds it as a region not detected, for MISSING_REPLANS
    # re-plans, and then takes the frame's cheapest region instead of flying on
    # to a region chosen on an earlier frame.
    from conic_planner import Planner, paper
    from conic_planner.sim.frames import camera_at
    from conic_planner.sim.observation import Observation
    from conic_planner.sim.policies import BRIGHT_HOLD_VIEW, MISSING_REPLANS, ConePolicy
    from conic_planner.sim.view import still_bright, time_to_view

    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, [0, -5, 2], 1.0)
    cheap, dear = sorted((c for c in result.cones if c.found), key=lambda c: c.cost)
    threat = np.asarray(paper.THREAT, float)
    back = threat - dear.background_point
    on_line = threat + 40.0 * back / np.linalg.norm(back)
    side = np.cross(back, [0.0, 0.0, 1.0])
    off_line = on_line + 30.0 * side / np.linalg.norm(side)
    bright = np.full((256, 256), 255, np.uint8)

    def observe(host):
        return Observation(
            0.0,
            host,
            np.zeros(3),
            camera_at(host, threat),
            bright,
            [],
            threat,
            np.zeros(3),
            np.eye(3),
            1000.0,
            0.1,
        )

    only_cheap = replace(result, cones=(cheap,))
    none_found = replace(result, cones=())
    for host, held in ((on_line, True), (off_line, False)):
        obs = observe(host)
        assert still_bright(dear.background_point, obs, 128.0)
        t_go = time_to_view(dear, obs, 8.0)
        assert (t_go <= BRIGHT_HOLD_VIEW) == held
        policy = ConePolicy(8.0, 4.0, 0.1)
        policy.plan = dear
        for _ in range(MISSING_REPLANS):
            assert policy.choose(only_cheap, obs) is None
        assert policy.choose(only_cheap, obs) is (None if held else cheap)
        assert ("elsewhere" if held else "not detected") in obs.notes.reason
        policy = ConePolicy(8.0, 4.0, 0.1)
        policy.plan = dear
        for _ in range(MISSING_REPLANS + 2):
            assert policy.choose(none_found, obs) is None
        # A host flying the plan's own reference (anchor="plan") holds it anywhere.
        policy = ConePolicy(8.0, 4.0, 0.1, anchor="plan")
        policy.plan = dear
        for _ in range(MISSING_REPLANS + 2):
            assert policy.choose(only_cheap, obs) is None


def test_the_reference_tracked_follows_the_anchor_and_the_transit():
    # r(t) = X̂(t) + v*(X_ell − X̂(t)) of eq. (7)'s cone coordinates
    # (ConePlan.reference), with v* read off the plan: its position is r(ΔT), X̂(ΔT)
    # the predicted threat. anchor="plan" moves the plan's own apex on from when it
    # was planned; "estimate" holds X_ell behind this step's estimate, straight or,
    # for a host behind the threat, from the host's own point of the line of sight.
    from conic_planner import Planner, paper
    from conic_planner.sim.observation import Observation
    from conic_planner.sim.policies import ConePolicy

    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE)
    velocity = np.array([0.0, -5.0, 2.0])
    result = planner.plan(paper.SCENES["B"], paper.HOST, paper.THREAT, velocity, 1.0)
    plan = result.best
    x_ell, predicted = plan.background_point, result.predicted_threat
    span = x_ell - predicted
    v_star = (plan.position - predicted) @ span / (span @ span)  # < 0: the host's side
    rng = np.random.default_rng(4)
    for _ in range(5):
        estimate = np.asarray(paper.THREAT, float) + rng.normal(0.0, 2.0, 3)
        line = (x_ell - estimate) / np.linalg.norm(x_ell - estimate)
        host = estimate - rng.uniform(20.0, 60.0) * line + rng.normal(0.0, 3.0, 3)
        since = rng.uniform(0.0, 1.0)
        obs = Observation(
            3.0, host, np.zeros(3), None, None, [], estimate, velocity, np.eye(3), 1000.0, 0.1
        )
        for anchor, transit, want in (
            ("plan", "line_of_sight", None),
            ("estimate", "straight", estimate + v_star * (x_ell - estimate)),
            ("estimate", "line_of_sight", estimate + ((host - estimate) @ line) * line),
        ):
            policy = ConePolicy(8.0, 4.0, 0.1, anchor=anchor, transit=transit)
            policy.plan, policy.planned_at = plan, obs.t - since
            if want is None:
                apex = np.asarray(paper.THREAT, float) + since * velocity
                want = apex + v_star * (x_ell - apex)
            got = policy.reference(obs)([0.0])[0][0]
            np.testing.assert_allclose(got, want, atol=1e-6)  # 1 µm on tens of metres
