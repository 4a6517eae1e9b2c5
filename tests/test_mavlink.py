"""``conic_planner.mavlink`` against a peer speaking MAVLink over real UDP sockets:
a simulated autopilot (pymavlink on the loopback) that sends its heartbeat and
local position, integrates the accelerations it is sent, and acknowledges commands."""

from __future__ import annotations

import os
import socket
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")
os.environ.setdefault("MAVLINK20", "1")  # the gimbal protocol v2 messages are MAVLink 2
from pymavlink import mavutil

from conic_planner.mavlink import (
    ACCEL_ONLY_MASK,
    PX4_OFFBOARD,
    W_NED,
    MavlinkVehicle,
    VehicleError,
    gimbal_rotation,
    ned_to_world,
    world_to_ned,
)
from conic_planner.sim.vehicle import Setpoint

M = mavutil.mavlink


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Autopilot(threading.Thread):
    """A PX4-like peer: a multirotor at ``ned0`` that tracks the setpoints it
    receives (position, velocity and acceleration, each where the type mask uses
    it, within ``max_accel`` per axis), sends its heartbeat at 2 Hz and its local
    position, attitude and gimbal attitude at 50 Hz, and answers commands with
    ``COMMAND_ACK``. PX4's offboard rule: the mode is refused unless setpoints have
    streamed for at least 1 s, the last within 0.5 s. It records what it receives."""

    def __init__(
        self, port: int, ned0=(10.0, 20.0, -5.0), autopilot=M.MAV_AUTOPILOT_PX4, max_accel=6.0
    ):
        super().__init__(daemon=True)
        self.link = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
        )
        self.p = np.array(ned0, float)
        self.v = np.zeros(3)
        self.target = None  # (mask, position, velocity, acceleration) of the last setpoint
        self.autopilot = autopilot
        self.max_accel = max_accel
        self.received: list = []
        self.reports: list = []  # (time_boot_ms, NED position) of each LOCAL_POSITION_NED
        self.stop = threading.Event()
        # Switches a test flips: stop the position or the heartbeat (a lost link),
        # and a rangefinder reading [cm] to send with DISTANCE_SENSOR.
        self.send_position = True
        self.send_heartbeat = True
        self.distance_cm: int | None = None
        # What it reports of its heading [rad] and gimbal: (flags, q, delta_yaw),
        # and whether it sends the gimbal's report at all.
        self.yaw = 0.0
        self.gimbal = (0, [1.0, 0.0, 0.0, 0.0], 0.0)
        self.send_gimbal = True
        self.stream_since = self.last_setpoint = None

    def acceleration(self) -> np.ndarray:
        """The setpoint's acceleration plus a critically damped pull (ω = 2 rad/s) to
        its position and velocity, each where the mask uses it; within the limit."""
        if self.target is None:
            return -2.0 * self.v
        mask, pos, vel, acc = self.target
        a = np.zeros(3) if mask & M.POSITION_TARGET_TYPEMASK_AX_IGNORE else acc.copy()
        if not mask & M.POSITION_TARGET_TYPEMASK_X_IGNORE:
            a += 4.0 * (pos - self.p)
        if not mask & M.POSITION_TARGET_TYPEMASK_VX_IGNORE:
            a += 4.0 * (vel - self.v)
        elif not mask & M.POSITION_TARGET_TYPEMASK_X_IGNORE:
            a -= 4.0 * self.v
        return np.clip(a, -self.max_accel, self.max_accel)

    def run(self) -> None:
        last_beat, last = 0.0, time.monotonic()
        while not self.stop.is_set():
            now = time.monotonic()
            dt, last = now - last, now
            a = self.acceleration()
            self.p += dt * self.v + 0.5 * dt * dt * a
            self.v += dt * a
            ms = int(now * 1e3) & 0xFFFFFFFF
            if now - last_beat > 0.5 and self.send_heartbeat:
                self.link.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, self.autopilot, 0, 0, 4)
                last_beat = now
            if self.send_position:
                self.link.mav.local_position_ned_send(ms, *self.p, *self.v)
                self.reports.append((ms, self.p.copy()))
                self.link.mav.attitude_send(ms, 0.0, 0.0, self.yaw, 0.0, 0.0, 0.0)
                if self.send_gimbal:
                    flags, q, delta_yaw = self.gimbal
                    self.link.mav.gimbal_device_attitude_status_send(
                        0, 0, ms, flags, q, 0.0, 0.0, 0.0, 0, delta_yaw
                    )
            if self.distance_cm is not None:
                # min 20 cm, max 400 m, a laser, pointing forward (orientation 0)
                self.link.mav.distance_sensor_send(ms, 20, 40000, self.distance_cm, 0, 0, 0, 0)
            while (msg := self.link.recv_match(blocking=False)) is not None:
                self.received.append(msg)
                self.take(msg, now)
            time.sleep(0.02)
        self.link.close()

    def take(self, msg, now: float) -> None:
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            if self.last_setpoint is None or now - self.last_setpoint > 0.5:
                self.stream_since = now
            self.last_setpoint = now
            self.target = (
                msg.type_mask,
                np.array([msg.x, msg.y, msg.z]),
                np.array([msg.vx, msg.vy, msg.vz]),
                np.array([msg.afx, msg.afy, msg.afz]),
            )
        elif kind == "COMMAND_LONG":
            result = M.MAV_RESULT_ACCEPTED
            if msg.command == M.MAV_CMD_DO_SET_MODE and self.autopilot == M.MAV_AUTOPILOT_PX4:
                streaming = self.last_setpoint is not None and now - self.last_setpoint <= 0.5
                if not (streaming and now - self.stream_since >= 1.0):
                    result = M.MAV_RESULT_DENIED
            self.link.mav.command_ack_send(msg.command, result)

    def of(self, kind: str) -> list:
        return [m for m in self.received if m.get_type() == kind]


@pytest.fixture
def autopilot():
    port = free_port()
    peer = Autopilot(port)
    peer.start()
    vehicle = MavlinkVehicle(f"udpin:127.0.0.1:{port}", start=(1.0, 2.0, 3.0), wait=10.0)
    yield peer, vehicle
    vehicle.close()
    peer.stop.set()
    peer.join(2.0)


def test_the_frames_are_a_rotation_and_each_others_inverse():
    # W is proper (det +1, orthonormal); world -Y is up (NED down is +y); the round
    # trip is the identity on random points.
    np.testing.assert_allclose(W_NED @ W_NED.T, np.eye(3))
    assert np.linalg.det(W_NED) == pytest.approx(1.0)
    np.testing.assert_array_equal(W_NED @ [0, 0, -1.0], [0, -1.0, 0])  # up is -Y
    rng = np.random.default_rng(2)
    for _ in range(20):
        ned0, start, x = rng.normal(0, 100, (3, 3))
        np.testing.assert_allclose(ned_to_world(world_to_ned(x, ned0, start), ned0, start), x)


def test_it_connects_and_speaks_as_a_companion(autopilot):
    peer, vehicle = autopilot
    # The vehicle's position at connect is the scenario's host start.
    np.testing.assert_allclose(vehicle.position, [1.0, 2.0, 3.0], atol=0.05)
    assert vehicle.autopilot == M.MAV_AUTOPILOT_PX4
    vehicle.advance(1.2)
    beats = peer.of("HEARTBEAT")
    assert beats and all(b.type == M.MAV_TYPE_ONBOARD_CONTROLLER for b in beats)
    # A world acceleration along +X (east) arrives as NED (0, a, 0), acceleration only.
    vehicle.command(Setpoint(np.array([1.5, 0.0, 0.0])))
    vehicle.advance(0.3)
    (target,) = peer.of("SET_POSITION_TARGET_LOCAL_NED")[-1:]
    assert target.coordinate_frame == M.MAV_FRAME_LOCAL_NED
    assert target.type_mask == ACCEL_ONLY_MASK
    assert (target.afx, target.afy, target.afz) == pytest.approx((0.0, 1.5, 0.0))
    # With velocity and position the mask uses them; the position in local NED.
    vehicle.command(Setpoint(np.zeros(3), np.array([0, 0, 2.0]), np.array([1.0, 2.0, 13.0])))
    vehicle.advance(0.2)
    target = peer.of("SET_POSITION_TARGET_LOCAL_NED")[-1]
    assert target.type_mask == M.POSITION_TARGET_TYPEMASK_YAW_IGNORE | (
        M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    )
    assert (target.x, target.y, target.z) == pytest.approx((20.0, 20.0, -5.0), abs=0.01)
    assert (target.vx, target.vy, target.vz) == pytest.approx((2.0, 0.0, 0.0))
    # Offboard for PX4: DO_SET_MODE with the custom main mode, acknowledged once
    # setpoints have streamed for a second (the peer keeps PX4's rule).
    vehicle.hold(1.2, 10.0)
    assert vehicle.set_mode()
    (mode,) = [c for c in peer.of("COMMAND_LONG") if c.command == M.MAV_CMD_DO_SET_MODE]
    assert (mode.param1, mode.param2) == (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, PX4_OFFBOARD)
    with pytest.raises(ValueError):
        vehicle.command(Setpoint(np.array([np.inf, 0.0, 0.0])))


def test_the_world_position_follows_the_vehicle(autopilot):
    # Commanded east at 2 m/s² for 0.5 s, the peer's own integration: the vehicle
    # reports its NED motion turned into the world frame (+X), to the position's
    # 50 Hz sampling (the peer moves ≤ 2 cm between reports).
    peer, vehicle = autopilot
    vehicle.command(Setpoint(np.array([2.0, 0.0, 0.0])))
    vehicle.advance(0.5)
    vehicle.command(Setpoint(np.zeros(3)))
    vehicle.advance(0.1)
    moved = vehicle.position - [1.0, 2.0, 3.0]
    np.testing.assert_allclose(moved, W_NED @ (peer.p - [10.0, 20.0, -5.0]), atol=0.05)
    assert moved[0] > 0.1 and abs(moved[1]) < 0.02 and abs(moved[2]) < 0.02


def test_no_heartbeat_is_an_error_within_the_wait():
    t0 = time.monotonic()
    with pytest.raises(VehicleError, match="no heartbeat"):
        MavlinkVehicle(f"udpin:127.0.0.1:{free_port()}", wait=0.5)
    assert time.monotonic() - t0 < 2.0


def test_the_closed_loop_flies_the_autopilot(autopilot):
    # Software in the loop: the simulator's frames drawn from the vehicle's reported
    # position, the cone policy's MPC steps sent as setpoints, 10 steps of 0.1 s in
    # real time. Every step sends one setpoint, and the log's host is the vehicle's.
    from conic_planner.sim import Loop, SimConfig

    peer, vehicle = autopilot
    cfg = SimConfig(host=(1.0, 2.0, 3.0), steps=10)
    loop = Loop(cfg, vehicles=[vehicle])
    before = len(peer.of("SET_POSITION_TARGET_LOCAL_NED"))
    # The vehicle's reports are read while it waits out each step (advance), so the
    # row's host is exactly what the vehicle reported when the step began.
    for _ in range(10):
        reported = vehicle.position.copy()
        row = loop.step()
        assert [row["host_x"], row["host_y"], row["host_z"]] == reported.tolist()
    vehicle.advance(0.1)
    assert len(peer.of("SET_POSITION_TARGET_LOCAL_NED")) - before == 10
    assert len(vehicle.sent) == 10 and all(np.all(np.isfinite(s[4])) for s in vehicle.sent)
    # The gimbal is pointed every step, at finite angles.
    aims = peer.of("GIMBAL_MANAGER_SET_PITCHYAW")
    assert len(aims) >= 10 and all(np.isfinite([g.pitch, g.yaw]).all() for g in aims)


def wait_for_loss(vehicle, limit: float) -> float:
    """Serve the vehicle (every 50 ms) until it reports a loss, at most ``limit``
    seconds; the seconds waited."""
    t0 = time.monotonic()
    while not vehicle.loss() and time.monotonic() - t0 < limit:
        vehicle.advance(0.05)
    return time.monotonic() - t0


def test_a_silent_position_or_heartbeat_is_a_loss_within_its_timeout(autopilot):
    from conic_planner.mavlink import HEARTBEAT_TIMEOUT, POSITION_TIMEOUT

    peer, vehicle = autopilot
    vehicle.advance(0.3)
    assert vehicle.loss() == ""
    peer.send_position = False
    waited = wait_for_loss(vehicle, 3.0)
    assert "local position" in vehicle.loss()
    # the position stops within the peer's 20 ms period; read every 50 ms
    assert POSITION_TIMEOUT <= waited + 0.03 <= POSITION_TIMEOUT + 0.2
    peer.send_position = True
    vehicle.advance(0.2)
    assert vehicle.loss() == ""
    peer.send_heartbeat = False
    waited = wait_for_loss(vehicle, 4.0)
    assert "no heartbeat" in vehicle.loss()
    # the last heartbeat came up to 0.5 s before the switch (the peer's 2 Hz)
    assert HEARTBEAT_TIMEOUT - 0.55 <= waited <= HEARTBEAT_TIMEOUT + 0.2


def test_distance_sensor_gives_the_range_in_metres_within_its_limits(autopilot):
    peer, vehicle = autopilot
    assert vehicle.range() is None
    peer.distance_cm = 4321
    vehicle.advance(0.2)
    assert vehicle.range() == pytest.approx(43.21)
    peer.distance_cm = 10  # below the sensor's 20 cm minimum: no reading
    vehicle.advance(0.8)
    assert vehicle.range() is None  # and the last valid one has gone stale


def test_hold_stops_the_vehicle_where_it_is(autopilot):
    peer, vehicle = autopilot
    here = vehicle.position.copy()
    vehicle.hold(0.3, 10.0)
    target = peer.of("SET_POSITION_TARGET_LOCAL_NED")[-1]
    assert (target.vx, target.vy, target.vz, target.afx, target.afy, target.afz) == (0,) * 6
    np.testing.assert_allclose(
        (target.x, target.y, target.z), world_to_ned(here, vehicle.ned0, vehicle.start), atol=1e-4
    )


def test_px4_refuses_offboard_without_a_setpoint_stream(autopilot):
    # PX4's rule, kept by the peer: no offboard before setpoints have streamed for
    # a second; `fly` streams for STREAM_BEFORE_MODE (1.5 s) first.
    peer, vehicle = autopilot
    assert not vehicle.set_mode()
    assert peer.of("COMMAND_ACK") == [] and vehicle.last_ack[1] == M.MAV_RESULT_DENIED
    vehicle.hold(1.2, 10.0)
    assert vehicle.set_mode()


def test_it_reads_attitude_gimbal_and_keeps_time(autopilot):
    # The peer reports a level body and a gimbal at the identity quaternion.
    _, vehicle = autopilot
    t = vehicle.time
    vehicle.advance(0.3)
    assert vehicle.time >= t + 0.3
    assert vehicle.attitude == pytest.approx((0.0, 0.0, 0.0))
    assert vehicle.gimbal == pytest.approx((1.0, 0.0, 0.0, 0.0))


def quaternion(yaw: float, pitch: float, roll: float = 0.0) -> list[float]:
    """(w, x, y, z) of the forward-right-down body turned by yaw, then pitch (up
    positive), then roll [rad], by SciPy's intrinsic Z-Y-X Euler angles."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    return [w, x, y, z]


def test_the_gimbal_rotation_is_the_level_camera_looking_where_the_gimbal_points():
    # Against an independent construction: Camera.looking_at the NED direction of
    # yaw (from north) and pitch (up), which keeps the camera level; with a roll the
    # optical axis is the same and the image axes turn about it by the roll.
    from conic_planner import Camera, InputError

    rng = np.random.default_rng(11)
    camera = Camera(1.0, 200.0, 200.0, 128.0, 128.0)
    for _ in range(50):
        yaw, pitch = rng.uniform(-np.pi, np.pi), rng.uniform(-1.2, 1.2)
        d = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
        level = camera.looking_at(W_NED @ d)
        np.testing.assert_allclose(gimbal_rotation(quaternion(yaw, pitch)), level.R, atol=1e-12)
        # Relative to a heading: the same camera from the yaw that is left over.
        heading = rng.uniform(-np.pi, np.pi)
        relative = gimbal_rotation(quaternion(yaw - heading, pitch), heading)
        np.testing.assert_allclose(relative, level.R, atol=1e-12)
        roll = rng.uniform(-0.5, 0.5)
        rolled = gimbal_rotation(quaternion(yaw, pitch, roll))
        np.testing.assert_allclose(rolled[2], level.R[2], atol=1e-12)
        assert np.arccos(np.clip(rolled[0] @ level.R[0], -1, 1)) == pytest.approx(abs(roll))
    for bad in ([0.0, 0.0, 0.0, 0.0], [np.nan, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0]):
        with pytest.raises(InputError, match="quaternion"):
            gimbal_rotation(bad)


def test_the_camera_turns_as_the_gimbal_reports_in_either_frame(autopilot):
    # The peer's gimbal looks 40° east of north and 15° up, reported in the earth
    # frame, in the vehicle frame with delta_yaw, in the vehicle frame of the
    # protocol's older rule (the heading from ATTITUDE), and with YAW_LOCK (older:
    # earth); each gives the same camera. A report that stops is no attitude.
    from conic_planner.mavlink import POSITION_TIMEOUT

    peer, vehicle = autopilot
    yaw, pitch, heading = np.radians(40.0), np.radians(15.0), np.radians(25.0)
    want = gimbal_rotation(quaternion(yaw, pitch))
    peer.yaw = heading
    relative = quaternion(yaw - heading, pitch)
    for report in (
        (M.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME, quaternion(yaw, pitch), np.nan),
        (M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, relative, heading),
        (0, relative, 0.0),
        (M.GIMBAL_DEVICE_FLAGS_YAW_LOCK, quaternion(yaw, pitch), 0.0),
    ):
        peer.gimbal = report
        vehicle.advance(0.2)
        np.testing.assert_allclose(vehicle.camera_rotation(), want, atol=1e-6)  # float32 q
    # No delta_yaw: the heading from ATTITUDE.
    peer.gimbal = (M.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME, relative, np.nan)
    vehicle.advance(0.2)
    np.testing.assert_allclose(vehicle.camera_rotation(), want, atol=1e-6)
    peer.send_gimbal = False
    vehicle.advance(POSITION_TIMEOUT + 0.2)
    assert vehicle.camera_rotation() is None
