"""The tracking loop on a real camera: frames from ``cv2.VideoCapture``, the threat
found in them, its range from a rangefinder or a given value.

:class:`OnboardLoop` is the simulator's loop (:class:`~conic_planner.sim.Loop`)
without a simulated world: each step it points the gimbal at the filter's estimate,
reads a frame, finds the threat in it (the dark blob nearest the estimate's
pixel), turns that pixel and the range into a position measurement for the same
filter (:func:`~conic_planner.tracking.estimation.measurement_from_pixel`), detects
the bright regions with the threat's disc filled as an occluder, and sends the
policy's first MPC step to the vehicle (:func:`~conic_planner.sim.vehicle.first_step`).

The camera's pose is the vehicle's position and the gimbal's reported attitude
(the vehicle's ``camera_rotation()``, if it has one:
:meth:`MavlinkVehicle.camera_rotation <conic_planner.mavlink.MavlinkVehicle.camera_rotation>`
from ``GIMBAL_DEVICE_ATTITUDE_STATUS``), so that a gimbal that lags its command
or stops at its limits still gives the threat's true direction; without a report
it is the commanded aim. The log's ``gimbal_deg`` is the angle between the two
[degrees] (NaN without a report). The range is ``threat_range`` when given, else the
vehicle's ``range()`` (``DISTANCE_SENSOR`` on a MAVLink vehicle), else the last one
known. λ, the background's range along the optical axis, is ``background_range``.

OpenCV is imported when a frame source is opened.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.camera import Camera
from conic_planner.sim.config import SimConfig, cone_options, host_filter
from conic_planner.sim.frames import detect_regions
from conic_planner.sim.metrics import blob_detector
from conic_planner.sim.observation import Observation, StepNotes
from conic_planner.sim.policies import make_policy
from conic_planner.sim.vehicle import first_step
from conic_planner.tracking.estimation import measurement_from_pixel
from conic_planner.validation import MAX_RANGE, as_in_range, as_vector

__all__ = [
    "DEFAULT_BACKGROUND_RANGE",
    "FRAME_TIMEOUT",
    "OnboardLoop",
    "VideoFrames",
    "find_threat",
    "intrinsics_camera",
]

#: Seconds without a frame after which the camera counts as lost.
FRAME_TIMEOUT = 1.0
#: λ [m] when none is given: the simulator's wall distance.
DEFAULT_BACKGROUND_RANGE = 1000.0
#: The measurement's noise: the blob centre's σ [pixels] and the range's σ [m].
PIXEL_STD, RANGE_STD = 1.0, 0.5


def intrinsics_camera(fx: float, fy: float, cx: float, cy: float) -> Camera:
    """A calibrated camera's intrinsics [pixels] as the planner's :class:`Camera`
    (``f = 1``, ``sx = fx``, ``sy = fy``, principal point ``(cx, cy)``)."""
    return Camera(1.0, fx, fy, cx, cy)


class VideoFrames:
    """Gray frames from ``cv2.VideoCapture``: a device index ("0"), a video file or
    a stream URL.

    Raises:
        InputError: if OpenCV cannot open ``source``.
    """

    def __init__(self, source: str) -> None:
        import cv2  # only when a camera is opened

        if not isinstance(source, str) or not source:
            raise InputError(f"source must be a device, file or URL, got {source!r}")
        self.cv2 = cv2
        self.capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
        if not self.capture.isOpened():
            raise InputError(f"OpenCV cannot open the camera {source!r}")
        self.last_frame: float | None = None  # the loss counts from the first read
        self.count = 0

    def read(self) -> NDArray[np.uint8] | None:
        """The next frame as uint8 gray, or None when none came."""
        if self.last_frame is None:
            self.last_frame = time.monotonic()
        ok, frame = self.capture.read()
        if not ok or frame is None:
            return None
        if frame.ndim == 3:
            frame = self.cv2.cvtColor(frame, self.cv2.COLOR_BGR2GRAY)
        self.last_frame = time.monotonic()
        self.count += 1
        return np.ascontiguousarray(frame, dtype=np.uint8)

    def loss(self) -> str:
        """Why the camera counts as lost ("" while frames come): none for
        :data:`FRAME_TIMEOUT` seconds since the last one (or the first read)."""
        if self.last_frame is None:
            return ""
        age = time.monotonic() - self.last_frame
        return f"no camera frame for {age:.2f} s" if age > FRAME_TIMEOUT else ""

    def close(self) -> None:
        self.capture.release()


def find_threat(frame, predicted=None, detector=None) -> tuple[NDArray[np.float64], float] | None:
    """The threat in ``frame``: ``(pixel, radius [pixels])`` of the dark blob nearest
    ``predicted`` (a pixel; the largest blob without one), or None without a blob.
    Blobs are OpenCV's ``SimpleBlobDetector``'s
    (:func:`~conic_planner.sim.metrics.blob_detector`)."""
    frame = np.asarray(frame)
    if frame.ndim != 2 or frame.dtype != np.uint8:
        raise InputError(f"frame must be a 2-D uint8 image, got {frame.dtype} {frame.shape}")
    blobs = (detector or blob_detector()).detect(frame)
    if not blobs:
        return None
    if predicted is None:
        best = max(blobs, key=lambda b: b.size)
    else:
        u, v = np.asarray(predicted, float)
        best = min(blobs, key=lambda b: math.hypot(b.pt[0] - u, b.pt[1] - v))
    return np.array(best.pt, float), 0.5 * float(best.size)


class OnboardLoop:
    """The tracking loop on a vehicle and a real camera (module docstring).

    Args:
        vehicle: A :class:`~conic_planner.sim.vehicle.Vehicle` with ``point_at``
            (e.g. :class:`~conic_planner.mavlink.MavlinkVehicle`); its ``range()``,
            if it has one, gives the threat's range [m] or None, and its
            ``camera_rotation()`` the camera's world→camera rotation as the gimbal
            reports it, or None.
        frames: The frame source (:class:`VideoFrames` or anything with ``read()``).
        camera: The camera's intrinsics (:func:`intrinsics_camera`).
        config: The run: its policy, weights, limits, ``dt`` [s], ``steps``, the
            detection threshold, and ``threat``, the first aim [m] before the
            filter has an estimate.
        threat_range: The threat's range [m] when it is known in advance; None
            reads the vehicle's.
        background_range: λ [m].
    """

    def __init__(
        self,
        vehicle,
        frames,
        camera: Camera,
        config: SimConfig,
        threat_range: float | None = None,
        background_range: float = DEFAULT_BACKGROUND_RANGE,
    ) -> None:
        if not isinstance(camera, Camera):
            raise InputError(f"camera must be a conic_planner.Camera, got {type(camera).__name__}")
        if not isinstance(config, SimConfig):
            raise InputError(f"config must be a SimConfig, got {type(config).__name__}")
        self.config = cfg = config.validated()
        if cfg.hosts != 1 or cfg.policy == "team":
            raise InputError("an onboard loop flies one host")
        self.vehicle, self.frames, self.camera = vehicle, frames, camera
        self.threat_range = (
            None
            if threat_range is None
            else as_in_range("threat_range", threat_range, 0.1, MAX_RANGE, InputError, " m")
        )
        self.background_range = as_in_range(
            "background_range", background_range, 1.0, MAX_RANGE, InputError, " m"
        )
        options = cone_options(cfg) if cfg.policy.startswith("cone") else {}
        self.policy = make_policy(cfg.policy, cfg.max_speed, cfg.max_accel, cfg.dt, **options)
        self.filter = host_filter()
        self.detector = blob_detector()
        self.aim = as_vector("config.threat", cfg.threat).copy()
        self.last_range: float | None = self.threat_range
        self.log: list[dict] = []
        self.k = 0

    @property
    def done(self) -> bool:
        return self.k >= self.config.steps

    def range(self) -> float | None:
        """The threat's range [m] of this step: given, measured, or the last known."""
        if self.threat_range is not None:
            return self.threat_range
        measured = getattr(self.vehicle, "range", lambda: None)()
        if measured is not None and math.isfinite(measured) and measured > 0.0:
            self.last_range = float(measured)
        return self.last_range

    def step(self) -> dict:
        """One step: aim, read, measure, filter, detect, plan, command; its log row."""
        cfg, v, flt = self.config, self.vehicle, self.filter
        p, vel = np.array(v.position, float), np.array(v.velocity, float)
        aim = flt.position if flt.initialised else self.aim
        v.point_at(aim)
        camera, off = self.frame_camera(aim, p)
        notes = StepNotes()
        frame = self.frames.read()
        found, rho = None, self.range()
        if frame is None:
            notes.reason = "no frame: the filter predicts"
        else:
            found = find_threat(frame, camera.project(aim), self.detector)
            if found is None:
                notes.reason = "no dark blob in the frame: the filter predicts"
            elif rho is None:
                notes.reason = "no range to the threat yet: the filter predicts"
        if flt.initialised:
            flt.predict(cfg.dt)
        if found is not None and rho is not None:
            z, R = measurement_from_pixel(camera, found[0], rho, PIXEL_STD, RANGE_STD)
            if not flt.update(z, R).accepted:
                notes.reason = "measurement rejected by the gate: the filter predicts"
        a = (
            np.zeros(3)
            if not flt.initialised
            else self.act(p, vel, camera, frame, found, rho, notes)
        )
        a = np.clip(a, -cfg.max_accel, cfg.max_accel)
        v.command(first_step(p, vel, a, cfg.dt, cfg.max_speed))
        v.advance(cfg.dt)
        row = self.row(p, vel, a, found, notes) | {"gimbal_deg": off}
        self.log.append(row)
        self.k += 1
        return row

    def frame_camera(self, aim, p) -> tuple[Camera, float]:
        """The frame's camera at ``p``: turned by the gimbal's reported attitude
        when the vehicle gives one, else to ``aim``; and the angle [degrees]
        between the reported optical axis and the aim (NaN without a report)."""
        aimed = self.camera.looking_at(aim, position=p)
        R = getattr(self.vehicle, "camera_rotation", lambda: None)()
        if R is None:
            return aimed, math.nan
        reported = aimed.with_pose(R)
        cos = float(np.clip(reported.optical_axis @ aimed.optical_axis, -1.0, 1.0))
        return reported, math.degrees(math.acos(cos))

    def act(self, p, vel, camera, frame, found, rho, notes) -> NDArray[np.float64]:
        """The policy's acceleration [m/s²]; braking, with the reason noted, where it
        fails (the loop goes on)."""
        cfg, flt = self.config, self.filter

        def regions() -> list:
            if frame is None:
                return []
            return detect_regions(frame, cfg, *(found or ()))

        radius = 0.0 if found is None or rho is None else found[1] * rho / self.camera.sx
        obs = Observation(
            t=self.k * cfg.dt,
            host_position=p,
            host_velocity=vel,
            camera=camera,
            frame=frame,
            ellipses=regions,
            threat_position=flt.position,
            threat_velocity=flt.velocity,
            threat_covariance=flt.P[0:3, 0:3].copy(),
            background_range=self.background_range,
            dt=cfg.dt,
            notes=notes,
            predicted_covariance=lambda h, f=flt: f.predicted(h)[1],
            depth=None,
            threat_radius=radius,
        )
        try:
            a = np.asarray(self.policy.act(obs), dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ValueError(f"the policy returned {a!r}")
        except Exception as exn:  # a failed step is logged, and the loop goes on
            notes.reason = f"policy failed ({type(exn).__name__}: {exn}): braking"
            a = -vel / cfg.dt
        return a

    def row(self, p, vel, a, found, notes) -> dict:
        """The step's log row, in the simulator's column names where they apply."""
        est = self.filter.position if self.filter.initialised else np.full(3, math.nan)
        return {
            "t": self.k * self.config.dt,
            **{f"host_{c}": float(x) for c, x in zip("xyz", p, strict=True)},
            **{f"host_v{c}": float(x) for c, x in zip("xyz", vel, strict=True)},
            **{f"accel_{c}": float(x) for c, x in zip("xyz", a, strict=True)},
            **{f"threat_{c}": float(x) for c, x in zip("xyz", est, strict=True)},
            "detected": found is not None,
            "planned": getattr(getattr(self.policy, "plan", None), "index", None),
            "reason": notes.reason,
        }

    def metrics(self) -> dict:
        """What a real camera allows without ground truth: steps, the share of steps
        with the threat found, the path [m] and the largest speed [m/s] and
        acceleration [m/s²] per axis."""
        if not self.log:
            return {"steps": 0}
        host = np.array([[r[f"host_{c}"] for c in "xyz"] for r in self.log])
        speed = np.array([[r[f"host_v{c}"] for c in "xyz"] for r in self.log])
        accel = np.array([[r[f"accel_{c}"] for c in "xyz"] for r in self.log])
        return {
            "steps": len(self.log),
            "threat_found_fraction": float(np.mean([r["detected"] for r in self.log])),
            "path_length": float(np.sum(np.linalg.norm(np.diff(host, axis=0), axis=1))),
            "max_speed": float(np.max(np.abs(speed))),
            "max_accel": float(np.max(np.abs(accel))),
        }
