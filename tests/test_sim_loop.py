"""The closed loop: its log against an independent recomputation from the world
(good background, limits, stand-off), planning against not planning, failures
logged not raised, and bad configs refused by field."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conic_planner.sim import LOG_COLUMNS, SimConfig, preset, simulate
from conic_planner.sim.config import FOCAL_PX, IMAGE_SIZE


def test_limits_and_standoff_hold_at_every_step(runs):
    cfg = runs["cone"].config
    for result in runs.values():
        log = result.log
        v = np.array([[r["host_vx"], r["host_vy"], r["host_vz"]] for r in log])
        a = np.array([[r["accel_x"], r["accel_y"], r["accel_z"]] for r in log])
        p = np.array([[r["host_x"], r["host_y"], r["host_z"]] for r in log])
        threat = np.array([[r["threat_x"], r["threat_y"], r["threat_z"]] for r in log])
        assert np.abs(v).max() <= cfg.max_speed + 1e-9
        assert np.abs(a).max() <= cfg.max_accel + 1e-9
        # The logged positions follow the double integrator with the logged inputs.
        step = p[:-1] + cfg.dt * v[:-1] + 0.5 * cfg.dt**2 * a[:-1]
        np.testing.assert_allclose(p[1:], step, atol=1e-9)
        assert np.linalg.norm(p - threat, axis=1).min() >= cfg.min_standoff


def test_planning_the_perspective_beats_not_planning_it(runs):
    cone, follow, hover = (runs[k].metrics for k in ("cone", "follow", "hover"))
    assert cone.good_fraction_after(3) >= 0.9
    assert cone.good_fraction_after(3) >= follow.good_fraction_after(3) + 0.5
    assert cone.good_fraction_after(3) > hover.good_fraction_after(3)
    assert cone.detection_rate > follow.detection_rate


def test_a_failing_policy_is_logged_and_the_run_goes_on():
    class Broken:
        def act(self, observation):
            raise RuntimeError("boom")

    result = simulate(SimConfig(steps=5), policy=Broken())
    assert len(result.log) == 5
    assert all("policy failed (RuntimeError: boom)" in r["reason"] for r in result.log)
    assert result.metrics.failed_steps == 5


def test_a_dark_wall_is_reported_not_raised():
    import numpy as np

    from conic_planner.sim import Background

    dark = Background.from_image(np.zeros((64, 64), np.uint8), 5000.0)
    result = simulate(SimConfig(scenario=None, background=dark, steps=12))
    assert result.metrics.good_fraction == 0.0
    assert any(
        "no bright region" in r["reason"] or "no plan yet" in r["reason"] for r in result.log
    )


def test_cone_policy_under_the_planners_options():
    """The options reach the planner: the loop's plans are robust to the filter's
    predicted covariance (their robust margin ≥ 0), priced by the flight cost and
    scored by the cross-section clearance."""
    from conic_planner import FlightCost
    from conic_planner.sim.policies import ConePolicy

    seen = []

    class Recording(ConePolicy):
        def adopt(self, plan, obs):
            super().adopt(plan, obs)
            if plan is not None:
                seen.append((plan, obs.predicted_covariance is not None))

    policy = Recording(
        8.0, 4.0, 0.1, robustness="cross_section", flight_cost=(1, 3, 0.5), confidence=0.95
    )
    result = simulate(SimConfig(scenario="scene-b", steps=40), policy=policy)
    assert len(result.log) == 40 and seen
    assert policy.planner.robustness == "cross_section"
    assert policy.planner.flight_cost == FlightCost(1, 3, 0.5)
    robust = [plan for plan, has_cov in seen if has_cov]
    assert robust and all(p.robust_margin is not None and p.robust_margin >= 0 for p in robust)
    # And through SimConfig: the same fields, validated, reach the default policy.
    r = simulate(SimConfig(scenario="scene-b", steps=20, robust_cones=True))
    assert len(r.log) == 20


def test_region_ranges_give_each_cone_its_own_depth():
    """With region_ranges the cone policy plans each region on its own plane: the
    adopted plans' λ are the median depths of the wall inside their ellipses."""
    from conic_planner.sim.policies import ConePolicy
    from conic_planner.sim.render import wall_depth

    ranges = []

    class Recording(ConePolicy):
        def plan_all(self, obs):
            result = super().plan_all(obs)
            if result is not None:
                depth = wall_depth(obs.camera, preset("scene-b", focal_px=FOCAL_PX), (256, 256))
                assert np.allclose(depth, obs.depth, equal_nan=True)
                ranges.append([c.cone.background_range for c in result.cones if c.cone])
            return result

    policy = Recording(8.0, 4.0, 0.1, region_ranges=True)
    simulate(SimConfig(scenario="scene-b", steps=30, region_ranges=True), policy=policy)
    assert ranges and any(len(set(r)) > 1 for r in ranges)  # the regions' planes differ


def test_robust_cones_keep_the_frames_background_range():
    """Robust cones (the loop's default) are planned on the frame's own λ: the range
    to the wall along the optical axis, not the planner's construction-time one (a
    robust plan once dropped the frame's λ with its covariance)."""
    from conic_planner.sim.policies import ConePolicy

    seen = []

    class Recording(ConePolicy):
        def plan_all(self, obs):
            result = super().plan_all(obs)
            if result is not None:
                seen.append((obs.background_range, [c.cone.background_range for c in result.cones]))
                assert all(c.robust_margin is not None for c in result.cones if c.found)
            return result

    policy = Recording(8.0, 4.0, 0.1)
    assert policy.confidence == 0.95
    simulate(SimConfig(scenario="scene-b", steps=30), policy=policy)
    # The wall is at Z = 1000 m: λ is 1000 m only while the camera looks along +Z.
    assert any(lam != pytest.approx(1000.0) for lam, _ in seen)
    for lam, ranges in seen:
        assert ranges == pytest.approx([lam] * len(ranges))


@pytest.mark.parametrize("anchor", ["estimate", "plan"])
def test_cone_policy_tracks_its_plan_as_anchored(anchor):
    """What the MPC is given between re-plans. ``anchor="estimate"``: the line of
    sight from every reference point through the filter's latest estimate of the
    threat (moved on at its velocity) meets the plan's background plane at the
    plan's background point, itself where the line from the planned position
    through the plan's X̂t meets it (ray casting). ``anchor="plan"``: the plan's
    own reference, its times counted from the plan."""
    from conic_planner.sim.policies import ConePolicy

    checked = []

    class Recording(ConePolicy):
        def track(self, obs, reference):
            plan = self.plan
            times = obs.dt * np.arange(1, self.horizon + 1)
            r, _ = reference(times)
            n = plan.cone.normal
            predicted = plan.threat + self.prediction * plan.threat_velocity
            d = predicted - plan.position
            bp = plan.position + (n @ (plan.background_point - plan.position)) / (n @ d) * d
            np.testing.assert_allclose(bp, plan.background_point, rtol=1e-9, atol=1e-6)
            if self.anchor == "plan":
                since = obs.t - self.planned_at
                np.testing.assert_allclose(r, plan.reference(times + since)[0], atol=1e-9)
            else:
                for p, t in zip(r, times, strict=True):
                    d = obs.threat_position + t * obs.threat_velocity - p
                    hit = p + (n @ (bp - p)) / (n @ d) * d
                    np.testing.assert_allclose(hit, bp, rtol=1e-9, atol=1e-6)
            checked.append(obs.t - self.planned_at)
            return super().track(obs, reference)

    policy = Recording(8.0, 4.0, 0.1, anchor=anchor)
    simulate(SimConfig(scenario="scene-c", motion="weave", steps=25, anchor=anchor), policy=policy)
    assert any(since > 0 for since in checked)  # steps between re-plans were checked


def test_holding_the_background_point_behind_the_estimate_beats_following_the_plan():
    """Under weave on Scene C the threat's acceleration (6.2 m/s² across the line of
    sight) exceeds the host's 4 m/s², and a reference extrapolated from the velocity
    at planning time sweeps the background point across the region: re-anchored on
    the filter's estimate every step, the host keeps it. The two anchors differ in
    nothing else here: the region choice's aids are off (switch_cost = 0 and
    transit_weight = 0, each of which on its own also keeps this region) and both
    take the covariance ΔT ahead (the estimate anchor's default is the re-plan
    interval). Seeds 1–2 give 1.00 against 0.26 (100 steps); the margin asked,
    0.3, is under half of that gap."""
    from conic_planner.sim import ConePolicy
    from conic_planner.sim.config import cone_options

    good = {}
    for anchor in ("estimate", "plan"):
        runs = []
        for s in (1, 2):
            cfg = SimConfig(scenario="scene-c", motion="weave", steps=100, seed=s, anchor=anchor)
            options = {
                **cone_options(cfg.validated()),
                "switch_cost": 0.0,
                "transit_weight": 0.0,
                "covariance_horizon": 1.0,
            }
            policy = ConePolicy(cfg.max_speed, cfg.max_accel, cfg.dt, **options)
            runs.append(simulate(cfg, policy=policy))
        good[anchor] = np.mean([r.metrics.good_fraction_after(3) for r in runs])
    assert good["estimate"] >= 0.9
    assert good["estimate"] >= good["plan"] + 0.3


def test_a_horizon_plan_held_behind_the_estimate_beats_following_it():
    """The same for ``cone-horizon``: each step of its plan keeps its background
    point behind the filter's latest estimate (HorizonPlan.reference with the
    estimate and the time since planning). Seeds 1–4 gave 1.00 against 0.80, 0.81,
    0.86 and 0.86 (100 steps); the margin asked over seeds 1–2 (1.00 against 0.81),
    0.1, is about half of their gap."""
    from conic_planner.sim.policies import ConePolicy

    given = []

    class Recording(ConePolicy):
        def track(self, obs, reference):
            times = obs.dt * np.arange(1, self.horizon + 1)
            since = obs.t - self.planned_at
            args = (obs.threat_position, obs.threat_velocity, since)
            expected = self.plan.reference(times, *args)[0]
            np.testing.assert_allclose(reference(times)[0], expected, atol=1e-9)
            given.append(since)
            return super().track(obs, reference)

    policy = Recording(8.0, 4.0, 0.1, horizon_steps=4)
    simulate(SimConfig(scenario="scene-c", motion="weave", steps=15, policy="cone-horizon"), policy)
    assert any(since > 0 for since in given)
    good = {}
    for anchor in ("estimate", "plan"):
        runs = [
            simulate(
                SimConfig(
                    scenario="scene-c",
                    motion="weave",
                    policy="cone-horizon",
                    steps=100,
                    seed=s,
                    anchor=anchor,
                )
            )
            for s in (1, 2)
        ]
        good[anchor] = np.mean([r.metrics.good_fraction_after(3) for r in runs])
    assert good["estimate"] >= 0.9
    assert good["estimate"] >= good["plan"] + 0.1


def test_frames_are_detected_when_a_policy_reads_their_regions(monkeypatch):
    """The loop detects a frame only when the policy reads ``obs.ellipses``: the
    cone policy on its re-plan steps, hover never, a policy that reads every step
    every step. Counted by a spy on ``detect_ellipses`` of whole frames (the local
    search around the threat's image runs it on a window of the same frame); the
    regions a policy sees are the detector's, on the policy's own frame with only
    the threat's disc filled (about its true projection, from the log)."""
    import conic_planner.detection as detection

    calls = []
    real = detection.detect_ellipses

    def spy(image, *args, **kwargs):
        if image.shape == IMAGE_SIZE[::-1]:
            calls.append(image.copy())
        return real(image, *args, **kwargs)

    monkeypatch.setattr(detection, "detect_ellipses", spy)
    config = SimConfig(policy="cone", steps=12, scenario="scene-b", seed=2, replan_every=5)
    cone = simulate(config)
    assert len(calls) == 3  # steps 0, 5, 10
    counts = [r["ellipses"] for r in cone.log]
    assert [k for k, c in enumerate(counts) if c is not None] == [0, 5, 10]

    calls.clear()
    hover = simulate(replace(config, policy="hover"))
    assert calls == [] and all(r["ellipses"] is None for r in hover.log)

    seen = []

    class Reader:
        def act(self, obs):
            assert not obs.detected
            seen.append((obs.frame.copy(), list(obs.ellipses), obs.camera))
            assert obs.detected
            return np.zeros(3)

    calls.clear()
    reader = simulate(replace(config, policy="hover"), policy=Reader())
    assert len(calls) == 12 and all(r["ellipses"] is not None for r in reader.log)
    for (frame, ellipses, camera), image, row in zip(seen, calls, reader.log, strict=True):
        assert ellipses == real(image, config.threshold, max_regions=8)
        threat = np.array([row["threat_x"], row["threat_y"], row["threat_z"]])
        host = np.array([row["host_x"], row["host_y"], row["host_z"]])
        centre = camera.project(threat)
        radius = FOCAL_PX * config.threat_radius / np.linalg.norm(threat - host)
        jj, ii = np.nonzero(image != frame)
        assert len(ii) > 0
        # fill_threat's disc: radius + 2 px, about the measured pixel (σ = 0.5 px
        # per axis: 2 px is 4σ) at the measured range (σ = 0.5 m, under 2 % here).
        assert np.hypot(ii - centre[0], jj - centre[1]).max() <= 1.02 * radius + 2.0 + 2.0


def test_detecting_on_demand_changes_nothing_the_policy_sees():
    """With every frame detected (``keep_frames``: the video keeps them all) the
    run is the same as with frames detected on demand, and its regions on the
    re-plan steps are the ones the on-demand run logged."""
    config = SimConfig(policy="cone", steps=40, scenario="scene-c", motion="weave", seed=3)
    lazy = simulate(config)
    eager = simulate(config, keep_frames=True)
    assert len(eager.frames) == 40
    columns = [c for c in LOG_COLUMNS if not c.endswith("_ms") and c != "ellipses"]
    for a, b, (_, ellipses, _) in zip(lazy.log, eager.log, eager.frames, strict=True):
        assert [a[c] for c in columns] == [b[c] for c in columns]
        assert b["ellipses"] == len(ellipses)
        if a["ellipses"] is not None:
            assert a["ellipses"] == b["ellipses"]
    assert sum(a["ellipses"] is not None for a in lazy.log) == 8  # replan_every = 5


@pytest.mark.parametrize(
    "config",
    [
        SimConfig(policy="cone", steps=30, scenario="scene-b", seed=4),
        SimConfig(policy="team", hosts=2, steps=20, scenario="scene-a", seed=2),
        SimConfig(
            policy="cone", steps=30, scenario="skyline", seed=5, faults="drop=0.2,delay=1,miss=0.1"
        ),
        SimConfig(policy="follow", steps=15, scenario="gradient", seed=1, noise=0.0),
    ],
    ids=["cone", "team", "faults", "no-noise"],
)
def test_the_render_thread_changes_nothing_but_the_times(config):
    """Frames rendered on the render thread, overlapped with the filter and the
    policy, give the run of frames rendered in turn: the same log but for the
    times, and the same frames (the noise's seed is drawn in turn either way)."""
    threaded = simulate(config, keep_frames=True)
    in_turn = simulate(config, keep_frames=True, render_thread=False)
    for a, b in zip(threaded.log, in_turn.log, strict=True):
        assert {k: v for k, v in a.items() if "_ms" not in k} == {
            k: v for k, v in b.items() if "_ms" not in k
        }
    for (fa, ea, ia), (fb, eb, ib) in zip(threaded.frames, in_turn.frames, strict=True):
        np.testing.assert_array_equal(fa, fb)
        assert (ea, ia) == (eb, ib)


def test_a_step_rendered_in_turn_takes_the_sum_of_its_parts():
    """Rendered in turn, a step's time is its parts' sum (render, measurement and
    detection, filter, policy); on the render thread the render's own time is
    still logged, and the step counts only the waits for it."""
    config = SimConfig(policy="cone", steps=12, scenario="scene-b", seed=2)
    for row in simulate(config, render_thread=False).log:
        parts = row["render_ms"] + row["detect_ms"] + row["filter_ms"] + row["plan_ms"]
        assert row["step_ms"] == pytest.approx(parts, rel=1e-12)
    for row in simulate(config).log:
        assert row["render_ms"] > 0.0 and row["step_ms"] > row["plan_ms"] > 0.0


def test_a_delayed_frame_is_the_one_the_policy_sees():
    """Under ``delay=2`` the policy's frame is the one rendered two steps before, as
    its camera is: at step k the frame kept (host 0's current) at step k − 2."""
    seen = []

    class Reader:
        def act(self, obs):
            seen.append(None if obs.frame is None else obs.frame.copy())
            return np.zeros(3)

    config = SimConfig(policy="hover", steps=8, scenario="scene-b", seed=3, faults="delay=2")
    run = simulate(config, policy=Reader(), keep_frames=True)
    assert seen[:2] == [None, None]  # nothing delivered yet
    for k in range(2, 8):
        np.testing.assert_array_equal(seen[k], run.frames[k - 2][0])
    assert not np.array_equal(run.frames[0][0], run.frames[5][0])  # the frames do change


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


def test_the_line_of_sight_transit_holds_a_star_field():
    # The Hubble Deep Field as the wall (many bright regions a few pixels across at
    # the ranges flown): robust plans lie hundreds of metres back, and the straight
    # flight there sweeps the line of sight across dark sky. Flying along the line
    # of sight keeps the threat on bright background; the same run flown straight
    # does not (with the CLI's defaults otherwise, seed 1, 25 s).
    import cv2

    from conic_planner.sim import Background, SimConfig, simulate

    photo = Path(__file__).parent / "data" / "photos" / "hubble_deep_field.jpg"
    image = cv2.imread(str(photo), cv2.IMREAD_GRAYSCALE)
    wall = Background.from_image(image, 1280.0, (0.0, 0.0), 1000.0)
    good = {}
    for transit in ("line_of_sight", "straight"):
        cfg = SimConfig(scenario=None, background=wall, transit=transit, seed=1, steps=250)
        good[transit] = simulate(cfg).metrics.good_fraction_after(3)
    assert good["line_of_sight"] >= 0.9
    assert good["line_of_sight"] - good["straight"] >= 0.3
