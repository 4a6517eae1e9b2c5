"""The onboard loop on real frames: the threat found in rendered frames against its
projection, the video source through OpenCV, and the loop's filter against the true
threat with a vehicle that integrates its setpoints."""

from __future__ import annotations

import time

import numpy as np
import pytest

from conic_planner import InputError
from conic_planner.onboard import (
    FRAME_TIMEOUT,
    OnboardLoop,
    VideoFrames,
    find_threat,
    intrinsics_camera,
)
from conic_planner.sim import SimConfig
from conic_planner.sim.config import FOCAL_PX, IMAGE_SIZE
from conic_planner.sim.frames import camera_at
from conic_planner.sim.render import render
from conic_planner.sim.vehicle import DoubleIntegrator
from conic_planner.sim.world import Background, preset

WALL = preset("scene-b")
#: A bright wall (gray 220 everywhere): the threat stands out from every pose.
BRIGHT = Background(np.full((8, 8), 220.0, np.float32), 1e4, (0.0, 0.0), 1000.0, fill=220.0)
CX, CY = (IMAGE_SIZE[0] - 1) / 2, (IMAGE_SIZE[1] - 1) / 2


@pytest.mark.parametrize("seed", range(6))
def test_find_threat_is_the_projection_of_the_sphere(seed):
    # Random host and threat poses in front of a bright wall, sensor noise σ = 4;
    # the camera looks near (not at) the threat. The blob centre is the sphere's projected
    # centre within 1 px (a sphere's image is an ellipse whose centre lies off the
    # projected centre by less than r²/ρ² of the focal length, here < 0.1 px, plus
    # the blob detector's sub-pixel error), its radius f·r/ρ within 1.5 px.
    rng = np.random.default_rng(seed)
    host = rng.uniform([-20, -20, -20], [20, 20, 0])
    threat = host + np.array([rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(40, 80)])
    camera = camera_at(host, threat + rng.normal(0, 1.0, 3))
    frame = render(camera, BRIGHT, threat, 1.5, IMAGE_SIZE, 4.0, rng)
    assert np.all(np.abs(camera.project(threat) - [CX, CY]) < 20)  # in the frame
    found = find_threat(frame, camera.project(threat) + rng.normal(0, 3, 2))
    assert found is not None
    pixel, radius = found
    rho = float(np.linalg.norm(threat - host))
    np.testing.assert_allclose(pixel, camera.project(threat), atol=1.0)
    assert radius == pytest.approx(FOCAL_PX * 1.5 / rho, abs=1.5)


def test_find_threat_takes_the_blob_nearest_the_prediction():
    frame = np.full((120, 160), 230, np.uint8)
    import cv2

    cv2.circle(frame, (30, 40), 5, 0, -1)
    cv2.circle(frame, (120, 80), 7, 0, -1)
    assert find_threat(frame, (35, 45))[0] == pytest.approx((30, 40), abs=0.5)
    assert find_threat(frame, (110, 70))[0] == pytest.approx((120, 80), abs=0.5)
    assert find_threat(frame)[0] == pytest.approx((120, 80), abs=0.5)  # the largest
    assert find_threat(np.full((50, 50), 230, np.uint8)) is None
    with pytest.raises(InputError):
        find_threat(np.zeros((4, 4, 3), np.uint8))


def write_video(path, frames, fps=10.0):
    import cv2

    H, W = frames[0].shape
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (W, H), False)
    for f in frames:
        out.write(f)
    out.release()


def test_video_frames_read_a_file_then_count_the_loss(tmp_path):
    # MJPG keeps the frames to a few gray levels (lossy); the loss starts when the
    # file ends and is reported after FRAME_TIMEOUT.
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (48, 64), dtype=np.uint8) // 64 * 64 for _ in range(5)]
    path = tmp_path / "clip.avi"
    write_video(path, frames)
    source = VideoFrames(str(path))
    got = [source.read() for _ in range(5)]
    assert all(g is not None and g.shape == (48, 64) and g.dtype == np.uint8 for g in got)
    assert (
        np.mean([np.abs(g.astype(int) - f).mean() for g, f in zip(got, frames, strict=True)]) < 12
    )
    assert source.read() is None
    assert source.loss() == ""
    time.sleep(FRAME_TIMEOUT + 0.05)
    assert source.loss().startswith("no camera frame for")
    source.close()
    with pytest.raises(InputError, match="cannot open"):
        VideoFrames(str(tmp_path / "missing.avi"))


class RenderedCamera:
    """A frame source that renders the world from the vehicle's pose and the loop's
    aim: what a real camera on the gimbal would see (the loop never reads the truth)."""

    def __init__(self, vehicle, threat, velocity, dt):
        self.vehicle, self.threat, self.velocity = vehicle, np.array(threat, float), velocity
        self.dt = dt
        self.aim = self.threat.copy()

    def point_at(self, target):
        self.aim = np.asarray(target, float).copy()

    def read(self):
        camera = camera_at(self.vehicle.position, self.aim)
        frame = render(camera, WALL, self.threat, 1.5, IMAGE_SIZE)
        self.threat = self.threat + self.dt * np.asarray(self.velocity)
        return frame


class GimballedIntegrator(DoubleIntegrator):
    def __init__(self, *args):
        super().__init__(*args)
        self.camera = None
        self.sent = []
        self.rng = np.random.default_rng(5)

    def point_at(self, target):
        self.camera.point_at(target)

    def range(self):
        """A rangefinder on the gimbal: the true range, σ = 0.3 m."""
        return float(np.linalg.norm(self.camera.threat - self.p)) + self.rng.normal(0.0, 0.3)

    def command(self, setpoint):
        self.sent.append(setpoint)
        super().command(setpoint)


@pytest.mark.parametrize("policy", ["follow", "cone"])
def test_onboard_loop_tracks_the_true_threat_from_frames_alone(policy):
    # The filter sees only the blob in the frames and the vehicle's rangefinder
    # (σ = 0.3 m), the threat starting in front of Scene B's lower bright region
    # (a threat against dark sky is not seen at all); its estimate ends within 1 m
    # of the truth (range σ 0.3 m, pixel σ 1 px ≈ 0.25 m across at 50 m: a 95 %
    # radius of about 0.85 m), the cone policy plans, and every setpoint keeps
    # the limits.
    cfg = SimConfig(policy=policy, steps=40, threat=(18.0, 24.0, 50.0), max_speed=3.0)
    vehicle = GimballedIntegrator((0.0, 0.0, 0.0), cfg.max_speed, cfg.max_accel)
    velocity = (0.0, -0.5, 0.2)
    frames = RenderedCamera(vehicle, cfg.threat, velocity, cfg.dt)
    vehicle.camera = frames
    camera = intrinsics_camera(FOCAL_PX, FOCAL_PX, CX, CY)
    loop = OnboardLoop(vehicle, frames, camera, cfg)
    while not loop.done:
        loop.step()
    m = loop.metrics()
    assert m["steps"] == 40 and m["threat_found_fraction"] > 0.9
    truth = np.array(cfg.threat) + 40 * cfg.dt * np.array(velocity)
    assert np.linalg.norm(loop.filter.position - truth) < 1.0
    if policy == "cone":
        assert any(r["planned"] is not None for r in loop.log)
    for s in vehicle.sent:
        assert np.all(np.abs(s.acceleration) <= cfg.max_accel + 1e-12)
        assert np.all(np.abs(s.velocity) <= cfg.max_speed + 1e-12)
    assert m["max_speed"] <= cfg.max_speed + 1e-12


def test_onboard_loop_rejects_what_it_cannot_fly():
    cfg = SimConfig(policy="team", hosts=2)
    camera = intrinsics_camera(200, 200, 128, 128)
    with pytest.raises(InputError, match="one host"):
        OnboardLoop(object(), object(), camera, cfg)
    with pytest.raises(InputError, match="threat_range"):
        OnboardLoop(object(), object(), camera, SimConfig(), threat_range=-1.0)
    with pytest.raises(InputError, match="camera"):
        OnboardLoop(object(), object(), "camera", SimConfig())


class LaggingCamera(RenderedCamera):
    """A gimbal that stops ``lag`` [rad] short in yaw of every aim it is given (a
    slow or limited gimbal): the frames are rendered from where it points."""

    def __init__(self, *args, lag: float):
        super().__init__(*args)
        self.lag = lag

    def actual(self):
        p = self.vehicle.position
        c, s = np.cos(self.lag), np.sin(self.lag)
        turn = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])  # about world Y
        return camera_at(p, p + turn @ (self.aim - p))

    def read(self):
        frame = render(self.actual(), WALL, self.threat, 1.5, IMAGE_SIZE)
        self.threat = self.threat + self.dt * np.asarray(self.velocity)
        return frame


class ReportingIntegrator(GimballedIntegrator):
    """A vehicle whose gimbal reports its attitude, as ``MavlinkVehicle`` does."""

    def camera_rotation(self):
        return self.camera.actual().R


@pytest.mark.parametrize("reports", [True, False])
def test_the_loop_sees_through_the_gimbal_as_it_reports_itself(reports):
    # The gimbal points 3° off every aim. With its attitude reported the frame's
    # camera is the one that took the frame, and the filter ends within 1 m of the
    # truth (the bound of the test above); taken as the commanded aim, every
    # pixel's direction is 3° off, about 2.6 m at 50 m, and the estimate is not.
    lag = np.radians(3.0)
    cfg = SimConfig(policy="follow", steps=40, threat=(18.0, 24.0, 50.0), max_speed=3.0)
    kind = ReportingIntegrator if reports else GimballedIntegrator
    vehicle = kind((0.0, 0.0, 0.0), cfg.max_speed, cfg.max_accel)
    velocity = (0.0, -0.5, 0.2)
    frames = LaggingCamera(vehicle, cfg.threat, velocity, cfg.dt, lag=lag)
    vehicle.camera = frames
    loop = OnboardLoop(vehicle, frames, intrinsics_camera(FOCAL_PX, FOCAL_PX, CX, CY), cfg)
    while not loop.done:
        loop.step()
    assert loop.metrics()["threat_found_fraction"] > 0.9
    truth = np.array(cfg.threat) + 40 * cfg.dt * np.array(velocity)
    error = np.linalg.norm(loop.filter.position - truth)
    offsets = np.array([row["gimbal_deg"] for row in loop.log])
    if reports:
        assert error < 1.0
        # A 3° turn about the vertical moves the aim by 3° · cos(its elevation)
        # (2.73° at the start's 25°); the first step's aim is the start's threat.
        aim = np.array(cfg.threat)
        c, s = np.cos(lag), np.sin(lag)
        turned = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]]) @ aim
        assert offsets[0] == pytest.approx(np.degrees(np.arccos(turned @ aim / (aim @ aim))))
        assert np.all((offsets > 2.5) & (offsets <= 3.0))
    else:
        assert error > 2.0
        assert np.isnan(offsets).all()
