"""``conic-planner fly`` against a simulated autopilot speaking MAVLink over real UDP
sockets (the peer of tests/test_mavlink.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from test_mavlink import Autopilot, M, free_port

from conic_planner.mavlink import world_to_ned


def test_conic_planner_fly_streams_then_asks_for_offboard_then_flies(tmp_path, capsys):
    # The CLI against the peer: setpoints for at least a second before the mode
    # command, offboard acknowledged, one setpoint per step, the log in both frames.
    import csv
    import json

    from conic_planner.cli import main

    port = free_port()
    peer = Autopilot(port)
    peer.start()
    log = tmp_path / "fly.csv"
    try:
        code = main(
            [
                "fly",
                "--connect",
                f"udpin:127.0.0.1:{port}",
                "--duration",
                "1",
                "--rate",
                "10",
                "--quiet",
                "--json",
                "--log",
                str(log),
            ]
        )
    finally:
        peer.stop.set()
        peer.join(2.0)
    assert code == 0, capsys.readouterr().err
    assert 0.0 <= json.loads(capsys.readouterr().out)["good_fraction"] <= 1.0
    stamps = {id(m): k for k, m in enumerate(peer.received)}
    (mode,) = [m for m in peer.of("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE]
    before = [
        m for m in peer.of("SET_POSITION_TARGET_LOCAL_NED") if stamps[id(m)] < stamps[id(mode)]
    ]
    assert len(before) >= 10  # 1.5 s at 10 Hz before the mode command
    rows = list(csv.DictReader(log.open()))
    assert len(rows) == 10
    for row in rows:
        world = [float(row[f"host_{c}"]) for c in "xyz"]
        ned = [float(row[f"ned_{c}"]) for c in "xyz"]
        np.testing.assert_allclose(
            world_to_ned(world, (10.0, 20.0, -5.0), (0, 0, 0)), ned, atol=0.05
        )
    assert not any(m.command == M.MAV_CMD_COMPONENT_ARM_DISARM for m in peer.of("COMMAND_LONG"))


def test_fly_without_a_vehicle_exits_3_with_one_line(capsys):
    from conic_planner.cli import main

    code = main(["fly", "--connect", f"udpin:127.0.0.1:{free_port()}", "--wait", "0.5"])
    err = capsys.readouterr().err
    assert code == 3 and err.startswith("error: no heartbeat") and err.count("\n") == 1


def test_fly_arms_and_takes_off_only_with_arm(capsys):
    # With --arm: DO_SET_MODE, then ARM_DISARM(1), then position setpoints that climb
    # the peer 3 m (NED z falls by 3) before the loop's acceleration setpoints.
    from conic_planner.cli import main

    port = free_port()
    peer = Autopilot(port)
    peer.start()
    try:
        code = main(
            [
                "fly",
                "--connect",
                f"udpin:127.0.0.1:{port}",
                "--duration",
                "0.5",
                "--rate",
                "10",
                "--quiet",
                "--arm",
                "--takeoff-altitude",
                "3",
            ]
        )
    finally:
        peer.stop.set()
        peer.join(2.0)
    assert code == 0, capsys.readouterr().err
    commands = [c.command for c in peer.of("COMMAND_LONG")]
    assert commands == [M.MAV_CMD_DO_SET_MODE, M.MAV_CMD_COMPONENT_ARM_DISARM]
    # Before the arm command: the hold at the start (NED z = −5); after it, the
    # climb's position setpoints at z = −8 with zero velocity, then the loop's.
    order = {id(m): k for k, m in enumerate(peer.received)}
    (arm,) = [c for c in peer.of("COMMAND_LONG") if c.command == M.MAV_CMD_COMPONENT_ARM_DISARM]
    targets = peer.of("SET_POSITION_TARGET_LOCAL_NED")
    before = [m for m in targets if order[id(m)] < order[id(arm)]]
    after = [m for m in targets if order[id(m)] > order[id(arm)]]
    assert before and all(m.z == pytest.approx(-5.0, abs=0.05) for m in before)
    climbs = [m for m in after if m.z == pytest.approx(-5.0 - 3.0)]
    assert climbs and all((m.vx, m.vy, m.vz) == (0.0, 0.0, 0.0) for m in climbs)
    assert after[0].z == pytest.approx(-8.0)  # the climb comes first
    assert min(p[2] for _, p in peer.reports) < -5.0 - 2.7  # it climbed (up is −z in NED)


def fly_against_peer(argv, peer_port, during=None, at=2.5):
    """``main(["fly", …])`` against the peer on ``peer_port``; ``during()`` runs on a
    timer ``at`` seconds in (the loop starts after the 1.5 s stream and the mode
    command). Returns the exit code and the time ``during`` ran (monotonic)."""
    import threading

    from conic_planner.cli import main

    ran = []

    def fire():
        ran.append(time.monotonic())
        during()

    timer = threading.Timer(at, fire) if during is not None else None
    if timer is not None:
        timer.start()
    try:
        code = main(["fly", "--connect", f"udpin:127.0.0.1:{peer_port}", "--quiet", *argv])
    finally:
        if timer is not None:
            timer.cancel()
    return code, (ran[0] if ran else None), time.monotonic()


def held(targets) -> bool:
    """Whether every setpoint is the hold: zero velocity and acceleration, one position."""
    first = (targets[0].x, targets[0].y, targets[0].z)
    return all(
        (m.vx, m.vy, m.vz, m.afx, m.afy, m.afz) == (0,) * 6 and (m.x, m.y, m.z) == first
        for m in targets
    )


@pytest.fixture
def peer():
    port = free_port()
    p = Autopilot(port)
    p.port = port
    p.start()
    yield p
    p.stop.set()
    p.join(2.0)


def test_a_lost_position_holds_and_exits_3_within_3_s(peer, capsys):
    def silence():
        peer.send_position = False

    code, lost, ended = fly_against_peer(["--duration", "20"], peer.port, silence)
    err = capsys.readouterr().err
    assert code == 3 and "fail-safe" in err and "local position" in err
    assert err.count("\n") == 1
    assert lost is not None and ended - lost < 3.0
    # What it sent after the loss was seen: the hold, for FAILSAFE_HOLD at 10 Hz.
    targets = peer.of("SET_POSITION_TARGET_LOCAL_NED")
    assert held(targets[-8:])


def test_a_lost_heartbeat_holds_and_exits_3_within_3_s(peer, capsys):
    def silence():
        peer.send_heartbeat = False

    code, lost, ended = fly_against_peer(["--duration", "20"], peer.port, silence)
    assert code == 3 and "no heartbeat" in capsys.readouterr().err
    assert ended - lost < 3.0
    assert held(peer.of("SET_POSITION_TARGET_LOCAL_NED")[-8:])


def test_sigterm_holds_and_exits_0(peer, capsys):
    import os
    import signal

    code, sent_at, ended = fly_against_peer(
        ["--duration", "20"], peer.port, lambda: os.kill(os.getpid(), signal.SIGTERM)
    )
    assert code == 0 and "SIGTERM" in capsys.readouterr().err
    assert ended - sent_at < 1.5  # a step, then END_HOLD
    assert held(peer.of("SET_POSITION_TARGET_LOCAL_NED")[-4:])
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # put back


def test_every_setpoint_keeps_the_limits(peer, tmp_path, capsys):
    # Tight limits: every velocity and acceleration field sent is within them per
    # axis (NED and world axes are the same up to a permutation, W_NED).
    import csv

    log = tmp_path / "fly.csv"
    code, _, _ = fly_against_peer(
        ["--duration", "2", "--max-speed", "0.5", "--max-accel", "0.3", "--log", str(log)],
        peer.port,
    )
    assert code == 0, capsys.readouterr().err
    targets = peer.of("SET_POSITION_TARGET_LOCAL_NED")
    assert len(targets) >= 30
    for m in targets:
        assert max(abs(m.vx), abs(m.vy), abs(m.vz)) <= 0.5 + 1e-6
        assert max(abs(m.afx), abs(m.afy), abs(m.afz)) <= 0.3 + 1e-6
    rows = list(csv.DictReader(log.open()))
    assert len(rows) == 20
    assert any(abs(float(r["sp_az"])) > 0.0 for r in rows)  # the loop did command


def rendered_clip(path, count):
    """``count`` frames of Scene B from the origin with the threat at (18, 24, 50) in
    front of its lower bright region, written as MJPG."""
    import cv2

    from conic_planner.sim.config import IMAGE_SIZE
    from conic_planner.sim.frames import camera_at
    from conic_planner.sim.render import render
    from conic_planner.sim.world import preset

    threat = np.array([18.0, 24.0, 50.0])
    camera = camera_at(np.zeros(3), threat)
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, IMAGE_SIZE, False)
    for k in range(count):
        out.write(render(camera, preset("scene-b"), threat + np.array([0.0, -0.05 * k, 0.0]), 1.5))
    out.release()


def test_fly_on_a_real_camera_file_finds_the_threat(peer, tmp_path, capsys):
    import json

    clip = tmp_path / "clip.avi"
    rendered_clip(clip, 40)
    argv = ["--camera", str(clip), "--intrinsics", "200,200,127.5,127.5", "--json"]
    argv += ["--threat", "18,24,50", "--threat-range", "50", "--duration", "2"]
    code, _, _ = fly_against_peer(argv, peer.port)
    out, err = capsys.readouterr()
    assert code == 0, err
    metrics = json.loads(out)
    assert metrics["steps"] == 20 and metrics["threat_found_fraction"] >= 0.9


def test_fly_exits_3_when_the_camera_stops(peer, tmp_path, capsys):
    clip = tmp_path / "short.avi"
    rendered_clip(clip, 5)  # 0.5 s of frames for a 20 s flight
    argv = ["--camera", str(clip), "--intrinsics", "200,200,127.5,127.5"]
    argv += ["--threat", "18,24,50", "--threat-range", "50", "--duration", "20"]
    t0 = time.monotonic()
    code, _, ended = fly_against_peer(argv, peer.port)
    err = capsys.readouterr().err
    assert code == 3 and "no camera frame" in err
    # 1.5 s stream, 0.5 s of frames, FRAME_TIMEOUT 1 s, FAILSAFE_HOLD 1 s
    assert ended - t0 < 1.5 + 0.5 + 3.0 + 1.0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--camera", "clip.avi"], "--intrinsics"),
        (["--camera", "sim:nowhere"], "sim:PRESET"),
        (["--max-speed", "-1"], "max_speed"),
        (["--camera", "0", "--intrinsics", "1,2,3"], "intrinsics"),
        (["--threat-range", "0"], "--threat-range"),
        (["--switch-cost", "3"], "switch_cost"),
        (["--weights", "1,2"], "weights"),
    ],
)
def test_fly_refuses_bad_arguments_before_connecting(argv, message, capsys):
    from conic_planner.cli import main

    t0 = time.monotonic()
    code = main(["fly", "--connect", f"udpin:127.0.0.1:{free_port()}", *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1
    assert time.monotonic() - t0 < 1.0  # no wait for a vehicle


def rigid_fit(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Residuals [m] of the best rigid transform b ≈ R a + t (Kabsch, proper R)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    U, _, Vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    return np.linalg.norm((a - ca) @ R.T + cb - b, axis=1)


def test_a_15_s_flight_streams_tracks_and_ends_on_a_hold(peer, tmp_path, capsys):
    # The whole bridge against the peer (PX4's mode rule, setpoints tracked within
    # 6 m/s² with the vehicle's own lag): setpoints in local NED at ≥ 8 Hz with
    # finite fields, ≥ 1 s of them before the mode command, the gimbal pointed;
    # the log's host positions are the peer's own (matched by the report each came
    # from) after one rigid transform within 0.3 m; the threat against bright
    # background in ≥ 0.85 of the steps after 3 s (the simulator's loop holds 1.00
    # on scene-b); a hold as the last setpoint, and exit 0.
    import csv
    import json

    log = tmp_path / "fly.csv"
    t0 = time.monotonic()
    code, _, ended = fly_against_peer(["--duration", "15", "--json", "--log", str(log)], peer.port)
    out, err = capsys.readouterr()
    assert code == 0, err
    assert 0.0 <= json.loads(out)["good_fraction"] <= 1.0
    targets = peer.of("SET_POSITION_TARGET_LOCAL_NED")
    assert all(m.coordinate_frame == M.MAV_FRAME_LOCAL_NED for m in targets)
    fields = [[m.x, m.y, m.z, m.vx, m.vy, m.vz, m.afx, m.afy, m.afz] for m in targets]
    assert np.all(np.isfinite(fields))
    assert len(targets) / (ended - t0) >= 8.0
    order = {id(m): k for k, m in enumerate(peer.received)}
    (mode,) = [c for c in peer.of("COMMAND_LONG") if c.command == M.MAV_CMD_DO_SET_MODE]
    assert sum(order[id(m)] < order[id(mode)] for m in targets) >= 10
    assert len(peer.of("GIMBAL_MANAGER_SET_PITCHYAW")) >= 140
    rows = list(csv.DictReader(log.open()))
    assert len(rows) == 150
    reports = dict(peer.reports)
    host = np.array([[float(r[f"host_{c}"]) for c in "xyz"] for r in rows])
    truth = np.array([reports[int(r["ned_time_ms"])] for r in rows])
    assert rigid_fit(host, truth).max() <= 0.3
    good = [float(r["good"]) > 0.0 for r in rows if float(r["t"]) >= 3.0]
    assert np.mean(good) >= 0.85, np.mean(good)
    assert held(targets[-4:])


def test_fly_takes_the_planner_options_as_simulate_does():
    """Every planner option of ``simulate`` reaches the config ``fly`` flies, as it
    reaches simulate's (each set away from its default)."""
    from conic_planner.cli import build_parser
    from conic_planner.cli.fly import fly_config
    from conic_planner.cli.simulate import config_from
    from conic_planner.sim import SimConfig

    flags = ["--weights", "1,0,0,0", "--robustness", "cross_section", "--no-robust-cones"]
    flags += ["--anchor", "plan", "--transit", "straight", "--transit-weight", "0.5"]
    flags += ["--switch-cost", "0.2", "--covariance-horizon", "0.4"]
    parser = build_parser()
    flown = fly_config(parser.parse_args(["fly", "--connect", "udpin:0.0.0.0:1", *flags]))
    simulated = config_from(parser.parse_args(["simulate", *flags]))
    default = SimConfig().validated()
    fields = ("weights", "robustness", "robust_cones", "anchor", "transit")
    fields += ("transit_weight", "switch_cost", "covariance_horizon")
    for name in fields:
        assert getattr(flown, name) == getattr(simulated, name) != getattr(default, name), name
