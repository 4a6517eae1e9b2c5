"""A MAVLink vehicle for the closed loop: PX4 (offboard) or ArduPilot (guided).

:class:`MavlinkVehicle` implements :class:`~conic_planner.sim.vehicle.Vehicle` over
pymavlink (``pip install "conic-planner[mavlink]"``; imported only here). It reads
``HEARTBEAT``, ``LOCAL_POSITION_NED``, ``ATTITUDE`` and
``GIMBAL_DEVICE_ATTITUDE_STATUS`` (the camera's attitude for a real camera,
:meth:`MavlinkVehicle.camera_rotation`, and ``DISTANCE_SENSOR``, the threat's
range), and sends ``SET_POSITION_TARGET_LOCAL_NED`` in
``MAV_FRAME_LOCAL_NED`` (velocity and acceleration, and the position where the
setpoint gives one; the type mask says which), ``GIMBAL_MANAGER_SET_PITCHYAW``, its
own ``HEARTBEAT`` (``MAV_TYPE_ONBOARD_CONTROLLER``) at 1 Hz, and the mode command.

**Frames.** The planner's world frame has −Y up and the wall ahead along +Z (for
``R = I`` the camera looks along +Z). It is fixed to the vehicle's local NED frame at
connect, with the vehicle's position then as the scenario's host start ``X_0``::

    world = X_0 + W (ned − ned_0),   W = [[0, 1, 0],    x = east
                                          [0, 0, 1],    y = down
                                          [1, 0, 0]]    z = north

``W`` is a rotation (a cyclic permutation, det W = +1): the wall lies north of the
vehicle's start. Velocities and accelerations turn by ``W`` alone.

Nothing here arms the vehicle or takes off unless asked (:meth:`MavlinkVehicle.arm`,
:meth:`MavlinkVehicle.take_off`); no field sent is ever non-finite.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import ConicPlannerError, InputError
from conic_planner.sim.vehicle import Setpoint
from conic_planner.validation import MAX_COORDINATE, as_positive, as_vector

__all__ = [
    "ACCEL_ONLY_MASK",
    "ARDUPILOT_GUIDED",
    "HEARTBEAT_PERIOD",
    "HEARTBEAT_TIMEOUT",
    "POSITION_TIMEOUT",
    "PX4_OFFBOARD",
    "W_NED",
    "MavlinkVehicle",
    "VehicleError",
    "gimbal_rotation",
    "ned_to_world",
    "type_mask",
    "world_to_ned",
]

#: The rotation from local NED to the planner's world frame (module docstring).
W_NED = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
W_NED.setflags(write=False)


def gimbal_rotation(q, yaw: float = 0.0) -> NDArray[np.float64]:
    """The world→camera rotation ``R`` (:class:`~conic_planner.Camera`: rows image
    right, image down, optical axis, in world coordinates) of a camera on a gimbal
    whose attitude is the quaternion ``q = (w, x, y, z)`` of
    ``GIMBAL_DEVICE_ATTITUDE_STATUS``: the rotation of the gimbal's
    forward-right-down axes (the optical axis forward) into NED, turned by
    ``yaw`` [rad] about down when ``q`` is relative to the vehicle's heading
    (``q_earth = q_yaw · q_vehicle``).

    Raises:
        InputError: for a quaternion that is not four finite numbers of non-zero
            norm, or a non-finite yaw.
    """
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or not np.any(q) or not math.isfinite(yaw):
        raise InputError(f"a gimbal attitude must be a finite non-zero quaternion, got {q}")
    w, x, y, z = q
    # Columns: the gimbal's forward, right and down in NED, then in the world frame.
    ned = (Rotation.from_euler("z", yaw) * Rotation.from_quat([x, y, z, w])).as_matrix()
    axes = W_NED @ ned
    return np.vstack([axes[:, 1], axes[:, 2], axes[:, 0]])


#: Seconds between the companion's own heartbeats.
HEARTBEAT_PERIOD = 1.0
#: The fail-safe's limits [s]: a local position older than this, or no heartbeat
#: from the vehicle for this long, is a lost link (:meth:`MavlinkVehicle.loss`).
POSITION_TIMEOUT = 0.5
HEARTBEAT_TIMEOUT = 1.5
#: PX4's custom main mode OFFBOARD (``px4_custom_mode.h``), sent in param 2 of
#: ``MAV_CMD_DO_SET_MODE`` with ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED``.
PX4_OFFBOARD = 6
#: ArduCopter's custom mode GUIDED, sent the same way.
ARDUPILOT_GUIDED = 4

# POSITION_TARGET_TYPEMASK bits (MAVLink common.xml).
_X, _Y, _Z, _VX, _VY, _VZ, _AX, _AY, _AZ = (1 << k for k in range(9))
_YAW, _YAW_RATE = 1024, 2048
#: A setpoint of acceleration alone (position and velocity ignored, no yaw).
ACCEL_ONLY_MASK = _X | _Y | _Z | _VX | _VY | _VZ | _YAW | _YAW_RATE


class VehicleError(ConicPlannerError):
    """The vehicle did not answer as the protocol expects (no heartbeat within the
    wait, a refused mode command)."""


def ned_to_world(ned, ned0, start) -> NDArray[np.float64]:
    """A local NED position [m] in the planner's world frame (module docstring)."""
    return np.asarray(start, float) + W_NED @ (np.asarray(ned, float) - np.asarray(ned0, float))


def world_to_ned(world, ned0, start) -> NDArray[np.float64]:
    """A world position [m] in local NED, the inverse of :func:`ned_to_world`."""
    return np.asarray(ned0, float) + W_NED.T @ (np.asarray(world, float) - np.asarray(start, float))


def type_mask(setpoint: Setpoint) -> int:
    """The ``SET_POSITION_TARGET_LOCAL_NED`` type mask of ``setpoint``: acceleration
    always, velocity and position where given; yaw and yaw rate ignored."""
    mask = _YAW | _YAW_RATE
    if setpoint.position is None:
        mask |= _X | _Y | _Z
    if setpoint.velocity is None:
        mask |= _VX | _VY | _VZ
    return mask


class MavlinkVehicle:
    """A PX4 or ArduPilot vehicle over MAVLink, as the loop's host.

    Args:
        url: A pymavlink connection string: ``udpin:0.0.0.0:14540`` (PX4's SITL
            and companion links), ``udpout:HOST:PORT``, ``tcp:HOST:PORT``, or a
            serial device (with ``baud``).
        start: X_0, the scenario's host start in the planner's world frame [m].
        wait: Seconds to wait for the vehicle's heartbeat, then :class:`VehicleError`.
        baud: The serial link's baud rate.
        system, component: This companion's MAVLink ids.
    """

    def __init__(
        self,
        url: str,
        start=(0.0, 0.0, 0.0),
        wait: float = 10.0,
        baud: int = 57600,
        system: int = 1,
        component: int = 191,
    ) -> None:
        import os

        os.environ.setdefault("MAVLINK20", "1")  # the gimbal protocol v2 is MAVLink 2
        from pymavlink import mavutil  # the [mavlink] extra, imported only here

        if not isinstance(url, str) or not url:
            raise InputError(f"url must be a pymavlink connection string, got {url!r}")
        self.start = as_vector("start", start, 3, InputError, MAX_COORDINATE).copy()
        wait = as_positive("wait", wait, InputError, 3600.0)
        self.mavutil = mavutil
        self.link = mavutil.mavlink_connection(
            url, baud=baud, source_system=system, source_component=component, dialect="common"
        )
        self.last_heartbeat = -math.inf  # the companion's own, last sent
        self.vehicle_heartbeat = -math.inf  # the vehicle's, last received
        self.position_time = -math.inf  # the last LOCAL_POSITION_NED received
        self.autopilot = None
        self.ned0 = None
        self.ned = np.zeros(3)
        self.ned_velocity = np.zeros(3)
        self.attitude = None  # (roll, pitch, yaw) [rad]
        self.attitude_time = -math.inf
        self.gimbal = None  # the gimbal device's quaternion (w, x, y, z)
        self.gimbal_report = None  # (flags, delta_yaw, time) of that quaternion
        self.last_ack = None  # (command, result) of the last COMMAND_ACK
        self.distance = None  # (range [m], time) of the last valid DISTANCE_SENSOR
        # Per setpoint sent: (time, type mask, NED position, velocity, acceleration,
        # the time_boot_ms of the LOCAL_POSITION_NED the vehicle's state came from).
        self.sent: list = []
        self.position_stamp = 0
        self.t0 = time.monotonic()
        deadline = self.t0 + wait
        while time.monotonic() < deadline:
            self.service()
            if self.autopilot is not None and self.ned0 is not None:
                return
            time.sleep(0.01)
        self.link.close()
        raise VehicleError(
            f"no heartbeat and local position from a vehicle on {url} within {wait:g} s"
        )

    # -- reading ----------------------------------------------------------------------

    def service(self) -> None:
        """Send the heartbeat when due and read every message waiting."""
        now = time.monotonic()
        if now - self.last_heartbeat >= HEARTBEAT_PERIOD:
            m = self.mavutil.mavlink
            self.link.mav.heartbeat_send(
                m.MAV_TYPE_ONBOARD_CONTROLLER, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE
            )
            self.last_heartbeat = now
        while (msg := self.link.recv_match(blocking=False)) is not None:
            self.read(msg)

    def read(self, msg) -> None:
        """Take in one received message."""
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() != self.link.source_component:
            if msg.autopilot != self.mavutil.mavlink.MAV_AUTOPILOT_INVALID:
                self.autopilot = msg.autopilot
                self.target = (msg.get_srcSystem(), msg.get_srcComponent())
                self.vehicle_heartbeat = time.monotonic()
        elif kind == "LOCAL_POSITION_NED":
            ned = np.array([msg.x, msg.y, msg.z], float)
            vel = np.array([msg.vx, msg.vy, msg.vz], float)
            if np.all(np.isfinite(ned)) and np.all(np.isfinite(vel)):
                if self.ned0 is None:
                    self.ned0 = ned.copy()
                self.ned, self.ned_velocity = ned, vel
                self.position_time = time.monotonic()
                self.position_stamp = int(msg.time_boot_ms)
        elif kind == "ATTITUDE":
            self.attitude = (msg.roll, msg.pitch, msg.yaw)
            self.attitude_time = time.monotonic()
        elif kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            self.gimbal = tuple(msg.q)
            self.gimbal_report = (int(msg.flags), float(msg.delta_yaw), time.monotonic())
        elif kind == "COMMAND_ACK":
            self.last_ack = (msg.command, msg.result)
        elif kind == "DISTANCE_SENSOR":
            # current_distance [cm]; a reading outside the sensor's own
            # [min_distance, max_distance] is no reading.
            if msg.min_distance <= msg.current_distance <= msg.max_distance:
                self.distance = (msg.current_distance / 100.0, time.monotonic())

    def loss(self) -> str:
        """Why the link counts as lost now ("" while it holds): a local position
        older than :data:`POSITION_TIMEOUT`, or no vehicle heartbeat for
        :data:`HEARTBEAT_TIMEOUT`."""
        now = time.monotonic()
        if now - self.vehicle_heartbeat > HEARTBEAT_TIMEOUT:
            return f"no heartbeat from the vehicle for {now - self.vehicle_heartbeat:.2f} s"
        if now - self.position_time > POSITION_TIMEOUT:
            return f"the vehicle's local position is {now - self.position_time:.2f} s old"
        return ""

    def range(self) -> float | None:
        """The latest ``DISTANCE_SENSOR`` range [m] (a rangefinder on the gimbal,
        along the camera's axis), or None when there is none younger than
        :data:`POSITION_TIMEOUT`."""
        if self.distance is None or time.monotonic() - self.distance[1] > POSITION_TIMEOUT:
            return None
        return self.distance[0]

    def camera_rotation(self) -> NDArray[np.float64] | None:
        """The camera's world→camera rotation from the gimbal's latest
        ``GIMBAL_DEVICE_ATTITUDE_STATUS`` (:func:`gimbal_rotation`), or None when
        there is none younger than :data:`POSITION_TIMEOUT`, its quaternion is not
        finite, or it is relative to the vehicle's heading and no heading is known.

        The quaternion is in the earth frame with the flag ``YAW_IN_EARTH_FRAME``,
        or with ``YAW_LOCK`` when neither frame flag is set (the protocol's older
        rule; pymavlink's ``GIMBAL_DEVICE_FLAGS_*``); otherwise it is relative to
        the heading: ``delta_yaw`` when ``YAW_IN_VEHICLE_FRAME`` is set and it is
        finite, else the yaw of an ``ATTITUDE`` younger than
        :data:`POSITION_TIMEOUT`."""
        now = time.monotonic()
        if self.gimbal_report is None or now - self.gimbal_report[2] > POSITION_TIMEOUT:
            return None
        flags, delta_yaw, _ = self.gimbal_report
        m = self.mavutil.mavlink
        in_vehicle = flags & m.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
        earth = flags & m.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME or (
            not in_vehicle and flags & m.GIMBAL_DEVICE_FLAGS_YAW_LOCK
        )
        yaw = 0.0
        if not earth:
            if in_vehicle and math.isfinite(delta_yaw):
                yaw = delta_yaw
            elif self.attitude is not None and now - self.attitude_time <= POSITION_TIMEOUT:
                yaw = float(self.attitude[2])
            else:
                return None
        try:
            return gimbal_rotation(self.gimbal, yaw)
        except InputError:  # a report with NaN fields: no attitude this step
            return None

    @property
    def time(self) -> float:
        """Seconds since connect (this computer's clock)."""
        return time.monotonic() - self.t0

    @property
    def position(self) -> NDArray[np.float64]:
        """The vehicle's position in the planner's world frame [m]."""
        return ned_to_world(self.ned, self.ned0, self.start)

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The vehicle's velocity in the planner's world frame [m/s]."""
        return W_NED @ self.ned_velocity

    # -- commanding -------------------------------------------------------------------

    def command(self, setpoint: Setpoint) -> None:
        """Send ``setpoint`` (world frame) as ``SET_POSITION_TARGET_LOCAL_NED``."""
        a = np.asarray(setpoint.acceleration, float)
        fields = [a] + [
            np.asarray(x, float) for x in (setpoint.velocity, setpoint.position) if x is not None
        ]
        if any(f.shape != (3,) or not np.all(np.isfinite(f)) for f in fields):
            raise InputError("a setpoint's fields must be 3 finite numbers each")
        ned_a = W_NED.T @ a
        ned_v = np.zeros(3) if setpoint.velocity is None else W_NED.T @ setpoint.velocity
        ned_p = (
            np.zeros(3)
            if setpoint.position is None
            else world_to_ned(setpoint.position, self.ned0, self.start)
        )
        mask = type_mask(setpoint)
        ms = int(1e3 * (time.monotonic() - self.t0)) & 0xFFFFFFFF
        self.link.mav.set_position_target_local_ned_send(
            ms,
            *self.target,
            self.mavutil.mavlink.MAV_FRAME_LOCAL_NED,
            mask,
            *ned_p,
            *ned_v,
            *ned_a,
            0.0,
            0.0,
        )
        stamp = self.position_stamp
        self.sent.append((time.monotonic() - self.t0, mask, ned_p, ned_v, ned_a, stamp))

    def point_gimbal(self, pitch: float, yaw: float) -> None:
        """``GIMBAL_MANAGER_SET_PITCHYAW``: pitch and yaw [rad] (NED, yaw from north)."""
        if not (math.isfinite(pitch) and math.isfinite(yaw)):
            raise InputError("gimbal pitch and yaw must be finite")
        self.link.mav.gimbal_manager_set_pitchyaw_send(
            *self.target, 0, 0, float(pitch), float(yaw), math.nan, math.nan
        )

    def point_at(self, target) -> None:
        """Point the gimbal at ``target`` (world frame [m]) from the vehicle's
        position: its NED direction's pitch (up positive) and yaw (from north)."""
        d = W_NED.T @ (np.asarray(target, float) - self.position)
        if not np.all(np.isfinite(d)) or not np.any(d):
            return
        yaw = math.atan2(d[1], d[0])
        pitch = math.atan2(-d[2], math.hypot(d[0], d[1]))
        self.point_gimbal(pitch, yaw)

    def hold(self, seconds: float, rate: float) -> None:
        """Stream the hold setpoint at ``rate`` [Hz] for ``seconds``: zero velocity
        and acceleration at the last known position. Before offboard it is the
        stream PX4 needs to see; after a loss, the end or an interrupt it stops the
        vehicle where it is."""
        here = self.position.copy()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.command(Setpoint(np.zeros(3), np.zeros(3), here))
            self.advance(1.0 / rate)

    def arm(self, timeout: float = 3.0) -> bool:
        """Arm (``MAV_CMD_COMPONENT_ARM_DISARM``, param 1 = 1); True when the
        ``COMMAND_ACK`` accepts it. Never called unless asked (``fly --arm``)."""
        return self.command_long(
            self.mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, timeout=timeout
        )

    def take_off(self, altitude: float, rate: float, timeout: float = 30.0) -> bool:
        """Climb ``altitude`` [m] above the connect position by position setpoints
        in ``MAV_FRAME_LOCAL_NED`` (the same message the loop streams, so it works
        in PX4's offboard and ArduPilot's guided mode alike), at ``rate`` [Hz],
        until within 0.3 m of it; True when reached within ``timeout`` [s]."""
        altitude = as_positive("altitude", altitude, InputError, 1e3)
        target_ned = self.ned0 + np.array([0.0, 0.0, -altitude])
        target = ned_to_world(target_ned, self.ned0, self.start)
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.command(Setpoint(np.zeros(3), np.zeros(3), target))
            self.advance(1.0 / rate)
            if abs(self.ned[2] - target_ned[2]) < 0.3:
                return True
        return False

    def set_mode(self, timeout: float = 3.0) -> bool:
        """Ask for offboard (PX4) or guided (ArduPilot), by the heartbeat's autopilot,
        with ``MAV_CMD_DO_SET_MODE``; True when the ``COMMAND_ACK`` accepts it."""
        m = self.mavutil.mavlink
        mode = PX4_OFFBOARD if self.autopilot == m.MAV_AUTOPILOT_PX4 else ARDUPILOT_GUIDED
        return self.command_long(
            m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode, timeout=timeout
        )

    def command_long(self, command: int, *params: float, timeout: float = 3.0) -> bool:
        """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK``: True if accepted."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.last_ack = None
        self.link.mav.command_long_send(*self.target, command, 0, *p)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.service()
            if self.last_ack is not None and self.last_ack[0] == command:
                return self.last_ack[1] == self.mavutil.mavlink.MAV_RESULT_ACCEPTED
            time.sleep(0.01)
        return False

    def advance(self, dt: float) -> None:
        """Wait ``dt`` seconds of real time, serving the link meanwhile."""
        end = time.monotonic() + as_positive("dt", dt)
        while (left := end - time.monotonic()) > 0:
            self.service()
            time.sleep(min(left, 0.005))
        self.service()

    def close(self) -> None:
        self.link.close()
