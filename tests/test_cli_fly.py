"""``conic-planner fly`` against a simulated autopilot speaking MAVLink over real UDP
sockets (the peer of tests/test_mavlink.py)."""

from __future__ import annotations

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
    climbs = [
        m
        for m in peer.of("SET_POSITION_TARGET_LOCAL_NED")
        if not m.type_mask & M.POSITION_TARGET_TYPEMASK_X_IGNORE
    ]
    assert climbs and all(m.z == pytest.approx(-5.0 - 3.0) for m in climbs)
    assert peer.p[2] < -5.0 - 2.0  # it climbed (up is −z in NED)
