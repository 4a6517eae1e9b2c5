"""The closed loop, one step: render → detect → measure → filter → policy (plan →
reference → MPC) → integrate the host → move the threat.

:func:`simulate` runs a :class:`SimConfig` and returns a :class:`SimResult`: one
log row per step and the run's :class:`Metrics`, computed from the world, not from
the detector (§V: "measure detectability"). A step that fails (no bright region,
no usable cone, an MPC failure) is logged with its reason and the run goes on.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._validation import as_bool, as_in_range, as_int, as_positive, as_vector
from ..exceptions import InputError
from .world import MOTIONS, Background, ThreatMotion, preset

__all__ = ["LOG_COLUMNS", "Metrics", "SimConfig", "SimResult", "simulate"]

#: The simulated camera's focal length in pixels and image size: a 256² frame
#: with a 65° field of view. The presets are sized to it.
FOCAL_PX = 200.0
IMAGE_SIZE = (256, 256)

#: The columns of a run's log (one row per step).
LOG_COLUMNS = (
    "t",
    "host_x",
    "host_y",
    "host_z",
    "host_vx",
    "host_vy",
    "host_vz",
    "accel_x",
    "accel_y",
    "accel_z",
    "threat_x",
    "threat_y",
    "threat_z",
    "good",
    "contrast",
    "detected",
    "ellipses",
    "planned",
    "render_ms",
    "detect_ms",
    "filter_ms",
    "plan_ms",
    "step_ms",
    "reason",
)


@dataclass(frozen=True)
class SimConfig:
    """One closed-loop run.

    Attributes:
        scenario: A preset wall (:data:`~conic_planner.sim.PRESETS`), or None with
            ``background`` given.
        background: A :class:`Background`, or None for the preset.
        host: The host's start [m]; threat, threat_velocity: the threat's [m, m/s].
        threat_radius: The black sphere's radius [m].
        motion: ``constant``, ``random`` or ``weave``.
        max_speed, max_accel: The host's per-axis limits [m/s, m/s²].
        dt: The step [s]; steps: how many.
        seed: Seeds the world (random presets, motion, noise).
        policy: ``hover``, ``follow``, ``cone`` or ``cone-horizon``.
        weights: w1..w4 of eq. (8) for the cone policies.
        noise: Gaussian sensor noise [gray levels].
        replan_every: Re-plan every this many steps (the MPC runs every step).
        threshold: The detection threshold, and the "good background" level.
        min_standoff: σ [m] of the planner.
        robustness: The cone policies' robustness term, ``"axial"`` (eq. (10)) or
            ``"cross_section"`` (:mod:`conic_planner.extended`).
        flight_cost: ``(lateral, climb, descend)`` of the cone policies' proximity
            term (world −Y up), or None for eq. (9).
        robust_cones: Whether the cone policies plan cones robust to the filter's
            predicted covariance of X̂t (``threat_covariance``), at ``confidence``.
        mask_threat: Whether detection sees the frame with the threat's disc filled
            from its surroundings (:func:`fill_threat`), so that the threat does
            not carve a hole in the region behind it. The metrics always use the
            frame as rendered.
    """

    scenario: str | None = "scene-b"
    background: Background | None = field(default=None, repr=False)
    host: tuple[float, float, float] = (0.0, 0.0, 0.0)
    threat: tuple[float, float, float] = (0.0, 0.0, 50.0)
    threat_velocity: tuple[float, float, float] = (0.0, -2.0, 1.0)
    threat_radius: float = 1.5
    motion: str = "constant"
    max_speed: float = 8.0
    max_accel: float = 4.0
    dt: float = 0.1
    steps: int = 300
    seed: int = 0
    policy: str = "cone"
    weights: tuple[float, float, float, float] = (0.25, 0.25, 0.25, 0.25)
    noise: float = 4.0
    replan_every: int = 5
    threshold: float = 128.0
    min_standoff: float = 5.0
    robustness: str = "axial"
    flight_cost: tuple[float, float, float] | None = None
    robust_cones: bool = False
    confidence: float = 0.95
    mask_threat: bool = True

    def validated(self) -> SimConfig:
        """The config with every field checked (an :class:`InputError` names the
        field that is wrong)."""
        if self.background is None and self.scenario is None:
            raise InputError("config: give a scenario (a preset name) or a background")
        if self.background is not None and not isinstance(self.background, Background):
            raise InputError("config.background must be a conic_planner.sim.Background")
        if self.motion not in MOTIONS:
            raise InputError(f"config.motion must be one of {MOTIONS}, got {self.motion!r}")
        if self.policy not in ("hover", "follow", "cone", "cone-horizon"):
            raise InputError(
                "config.policy must be one of ('hover', 'follow', 'cone', 'cone-horizon'), "
                f"got {self.policy!r}"
            )
        for name in ("host", "threat", "threat_velocity"):
            as_vector(f"config.{name}", getattr(self, name), 3)
        for name in ("threat_radius", "max_speed", "max_accel", "dt"):
            as_positive(f"config.{name}", getattr(self, name))
        as_int("config.steps", self.steps, 1)
        as_int("config.seed", self.seed, 0)
        as_int("config.replan_every", self.replan_every, 1)
        as_in_range("config.noise", self.noise, 0.0, 255.0)
        as_in_range("config.threshold", self.threshold, 0.0, 255.0)
        as_in_range("config.min_standoff", self.min_standoff, 0.0, 1e6)
        from ..costs import Weights
        from ..extended import ROBUSTNESS
        from ..flight import FlightCost

        Weights.coerce(self.weights)
        if self.robustness not in ROBUSTNESS:
            raise InputError(
                f"config.robustness must be one of {ROBUSTNESS}, got {self.robustness!r}"
            )
        FlightCost.coerce(self.flight_cost)
        as_bool("config.robust_cones", self.robust_cones)
        as_bool("config.mask_threat", self.mask_threat)
        as_in_range("config.confidence", self.confidence, 1e-6, 1.0 - 1e-6)
        return self

    def wall(self) -> Background:
        """The wall of this run."""
        if self.background is not None:
            return self.background
        return preset(self.scenario, self.seed, focal_px=FOCAL_PX)


@dataclass(frozen=True)
class Metrics:
    """What one run measured (from the world and the rendered frames).

    Attributes:
        good_fraction: Share of steps whose background behind the threat (the
            wall's texture where the ray from the host through the threat's centre
            meets it) is at least ``threshold``.
        good_after: ``{settling time [s]: good fraction after it}`` for 1, 3, 5 s
            (None for a run no longer than that).
        contrast: Mean Weber contrast ``(I_bg − I_threat)/I_bg`` of the threat
            against the wall in an annulus around its silhouette (noise-free frame).
        detection_rate: Share of frames in which OpenCV's ``SimpleBlobDetector``
            (dark blobs, the parameters of :func:`blob_detector`) finds the threat
            within 2 px of its true projected centre (the noisy frame).
        time_to_good: The first time [s] with good background, or None.
        path_length: The host's path length [m].
        peak_speed, peak_accel: The largest per-axis |v| and |a| [m/s, m/s²].
        min_distance: The smallest host–threat distance [m].
        plan_ms_median, plan_ms_p99: Time of the policy's call per step (plan,
            when it re-plans, and the MPC) [ms].
        render_ms_median, detect_ms_median, filter_ms_median: Time of the render
            (noise included), of ``detect_ellipses`` and of the measurement and
            filter update per step [ms].
        step_ms_median: Time of the pipeline per step, render + detect + filter +
            plan + MPC [ms] (the metrics' own work is not counted).
        no_cone_steps: Steps whose re-plan found no usable cone.
        failed_steps: Steps logged with a reason (fallbacks).
    """

    good_fraction: float
    good_after: dict
    contrast: float
    detection_rate: float
    time_to_good: float | None
    path_length: float
    peak_speed: float
    peak_accel: float
    min_distance: float
    plan_ms_median: float
    plan_ms_p99: float
    render_ms_median: float
    detect_ms_median: float
    filter_ms_median: float
    step_ms_median: float
    no_cone_steps: int
    failed_steps: int

    def good_fraction_after(self, t: float) -> float:
        """The good fraction after the first ``t`` seconds (1, 3 or 5)."""
        if t not in self.good_after:
            raise InputError(f"good_fraction_after is measured for {sorted(self.good_after)} s")
        return self.good_after[t]


@dataclass(frozen=True)
class SimResult:
    """A run: its config, its log (one dict per step, :data:`LOG_COLUMNS`), its
    metrics, and (with ``keep_frames``) each step's frame and detected ellipses."""

    config: SimConfig
    log: list[dict] = field(repr=False)
    metrics: Metrics
    frames: list = field(default_factory=list, repr=False)

    def write_csv(self, path) -> None:
        """Write the log as CSV (one row per step)."""
        import csv

        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=LOG_COLUMNS)
            w.writeheader()
            for row in self.log:
                w.writerow(row)


def blob_detector():
    """OpenCV's ``SimpleBlobDetector`` for dark blobs, fixed for all runs: gray
    thresholds 10–230 in steps of 10, areas 4–20 000 px², circularity ≥ 0.6,
    convexity ≥ 0.8, inertia ratio ≥ 0.3."""
    import cv2

    p = cv2.SimpleBlobDetector_Params()
    p.minThreshold, p.maxThreshold, p.thresholdStep = 10, 230, 10
    p.filterByColor, p.blobColor = True, 0
    p.filterByArea, p.minArea, p.maxArea = True, 4, 20000
    p.filterByCircularity, p.minCircularity = True, 0.6
    p.filterByConvexity, p.minConvexity = True, 0.8
    p.filterByInertia, p.minInertiaRatio = True, 0.3
    return cv2.SimpleBlobDetector_create(p)


def fill_threat(frame: NDArray[np.uint8], pixel, radius_px: float, margin: float = 2.0):
    """``frame`` with the threat's disc filled from its surroundings, for detection.

    The threat in front of a bright region carves a dark hole in it, and a region
    with a hole is not an ellipse: detection would fall back to an inscribed
    ellipse beside the threat, and the next plan would move the threat off the
    region it is in front of. The pipeline knows where the threat is (its measured
    pixel) and how large (``radius_px = f·r/ρ`` from its measured range ρ), so the
    disc of ``radius_px + margin`` pixels about ``pixel`` is set to the median of
    the ring 1–3 pixels outside it: bright when the threat is in front of a bright
    region, dark when it is not. Returns a new array (``frame`` is unchanged)."""
    H, W = frame.shape
    cx, cy = float(pixel[0]), float(pixel[1])
    inner = radius_px + margin
    outer = inner + 3.0
    i0, i1 = max(0, math.floor(cx - outer)), min(W, math.ceil(cx + outer) + 1)
    j0, j1 = max(0, math.floor(cy - outer)), min(H, math.ceil(cy + outer) + 1)
    if i0 >= i1 or j0 >= j1:
        return frame
    jj, ii = np.ogrid[j0:j1, i0:i1]
    r2 = (ii - cx) ** 2 + (jj - cy) ** 2
    disc = r2 <= inner * inner
    ring = (r2 > (inner + 1.0) ** 2) & (r2 <= outer * outer)
    if not ring.any() or not disc.any():
        return frame
    out = frame.copy()
    patch = out[j0:j1, i0:i1]
    patch[disc] = np.uint8(np.median(patch[ring]))
    return out


def _camera_at(position, target):
    from ..camera import Camera

    cam = Camera(
        1.0, FOCAL_PX, FOCAL_PX, (IMAGE_SIZE[0] - 1) / 2, (IMAGE_SIZE[1] - 1) / 2, position=position
    )
    return cam.looking_at(target)


def _contrast(camera, threat, radius, clean: NDArray, centre, radius_px: float) -> float:
    """Weber contrast of the threat in ``clean`` against an annulus around it
    (1.5–2.5 silhouette radii, off the silhouette), computed in the annulus' box."""
    from .render import sphere_box, sphere_coverage

    H, W = clean.shape
    reach = 2.5 * radius_px + 4.0
    i0, i1 = max(0, math.floor(centre[0] - reach)), min(W, math.ceil(centre[0] + reach) + 1)
    j0, j1 = max(0, math.floor(centre[1] - reach)), min(H, math.ceil(centre[1] + reach) + 1)
    if i0 >= i1 or j0 >= j1 or sphere_box(camera, threat, radius, (W, H)) is None:
        return 0.0
    cover = sphere_coverage(camera, threat, radius, (W, H))[j0:j1, i0:i1]
    patch = clean[j0:j1, i0:i1].astype(float)
    inside = cover > 0.5
    if not inside.any():
        return 0.0
    jj, ii = np.mgrid[j0:j1, i0:i1]
    r = np.hypot(ii - centre[0], jj - centre[1])
    ring = (cover == 0) & (r >= 1.5 * radius_px + 1) & (r <= 2.5 * radius_px + 3)
    if not ring.any():
        return 0.0
    bg = float(patch[ring].mean())
    return (bg - float(patch[inside].mean())) / max(bg, 1.0)


def simulate(config: SimConfig, policy=None, progress=None, keep_frames: bool = False) -> SimResult:
    """Run the closed loop of ``config`` (see the module docstring).

    Args:
        config: The run.
        policy: Any object with ``act(observation) -> acceleration``; default the
            config's named policy.
        progress: Optional callable ``progress(step)`` after each step (the CLI's
            progress bar).
        keep_frames: Keep each step's ``(frame, ellipses, selected index)`` in
            :attr:`SimResult.frames` (for videos).
    """
    from ..detection import detect_ellipses
    from ..estimation import ThreatFilter, measurement_from_pixel
    from .policies import Observation, make_policy
    from .render import render

    if not isinstance(config, SimConfig):
        raise InputError(f"config must be a SimConfig, got {type(config).__name__}")
    cfg = config.validated()
    wall = cfg.wall()
    rng = np.random.default_rng(cfg.seed + 1)
    motion = ThreatMotion(
        cfg.motion,
        cfg.threat,
        cfg.threat_velocity,
        seed=cfg.seed,
        max_speed=max(1.0, float(np.linalg.norm(cfg.threat_velocity))),
    )
    if policy is None:
        options = {}
        if cfg.policy.startswith("cone"):
            options = {
                "weights": cfg.weights,
                "replan_every": cfg.replan_every,
                "min_standoff": cfg.min_standoff,
                "robustness": cfg.robustness,
                "flight_cost": cfg.flight_cost,
                "confidence": cfg.confidence if cfg.robust_cones else None,
            }
        policy = make_policy(cfg.policy, cfg.max_speed, cfg.max_accel, cfg.dt, **options)
    if not hasattr(policy, "act"):
        raise InputError("policy must have an act(observation) method")
    # σa = 3 m/s² lets the filter follow a turning threat (weave motion peaks at
    # about 6 m/s²); 1 m/s² lagged so far that the cones pointed the wrong way.
    flt = ThreatFilter(accel_std=3.0, measurement_std=1.0, initial_velocity_std=5.0, gate=0.9999)
    detector = blob_detector()
    p = np.array(cfg.host, dtype=float)
    v = np.zeros(3)
    log = []
    frames = []
    for k in range(cfg.steps):
        t0 = time.perf_counter()
        t = k * cfg.dt
        threat = motion.position
        aim = flt.position if flt.initialised else threat
        try:
            camera = _camera_at(p, aim)
        except ValueError:  # the threat straight above or below: keep the last view
            camera = _camera_at(p, threat + np.array([1e-3, 0.0, 0.0]))
        lam = (wall.distance - camera.position[2]) / camera.R[2][2] if camera.R[2][2] > 0 else 0
        clean = render(camera, wall, threat, cfg.threat_radius, IMAGE_SIZE, 0.0)
        frame = clean
        if cfg.noise > 0:
            noisy = rng.standard_normal(clean.shape, dtype=np.float32)
            noisy *= np.float32(cfg.noise)
            noisy += clean
            frame = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        t_detect = time.perf_counter()
        # The measurement: the threat's pixel and range, with noise (§II.B).
        depth = float(camera.depth(threat))
        pixel = rho = None
        if depth > 0:
            pixel = camera.project(threat) + rng.normal(0.0, 0.5, 2)
            rho = float(np.linalg.norm(threat - p)) + float(rng.normal(0.0, 0.5))
        seen = frame
        if cfg.mask_threat and pixel is not None:
            seen = fill_threat(frame, pixel, FOCAL_PX * cfg.threat_radius / max(rho, 1e-3))
        ellipses = detect_ellipses(seen, cfg.threshold, max_regions=8)
        t_filter = time.perf_counter()
        info: dict = {}
        if pixel is not None:
            z, R = measurement_from_pixel(camera, pixel, max(rho, 1e-3), 0.5, 0.5)
            if flt.initialised:
                flt.predict(cfg.dt)
            flt.update(z, R)
        else:
            info["reason"] = "the threat is behind the camera: no measurement"
            if flt.initialised:
                flt.predict(cfg.dt)
        obs = Observation(
            t,
            p.copy(),
            v.copy(),
            camera,
            frame,
            ellipses,
            flt.position,
            flt.velocity,
            flt.P[0:3, 0:3].copy(),
            float(lam) if lam > 0 else wall.distance,
            cfg.dt,
            info,
            (lambda h: flt.predicted(h)[1]) if flt.initialised else None,
        )
        t_plan = time.perf_counter()
        render_ms, detect_ms = 1e3 * (t_detect - t0), 1e3 * (t_filter - t_detect)
        filter_ms = 1e3 * (t_plan - t_filter)
        try:
            a = np.asarray(policy.act(obs), dtype=float)
            if a.shape != (3,) or not np.all(np.isfinite(a)):
                raise ValueError(f"the policy returned {a!r}")
        except Exception as exn:  # a failed step is logged, and the loop goes on
            info["reason"] = f"policy failed ({type(exn).__name__}: {exn}): hovering"
            a = -v / cfg.dt
        plan_ms = 1e3 * (time.perf_counter() - t_plan)
        step_ms = render_ms + detect_ms + filter_ms + plan_ms  # the pipeline, no metrics
        a = np.clip(a, -cfg.max_accel, cfg.max_accel)
        # Metrics of this step, from the world.
        hit = wall.hit(p, threat)[0]
        behind = float(wall.intensity_at(hit)[0]) if np.all(np.isfinite(hit)) else float("nan")
        good = bool(np.isfinite(behind) and behind >= cfg.threshold)
        contrast = 0.0
        detected = False
        if depth > 0:
            centre = camera.project(threat)
            radius_px = FOCAL_PX * cfg.threat_radius / max(depth, 1e-9)
            contrast = _contrast(camera, threat, cfg.threat_radius, clean, centre, radius_px)
            for kp in detector.detect(frame):
                if math.hypot(kp.pt[0] - centre[0], kp.pt[1] - centre[1]) <= 2.0:
                    detected = True
                    break
        log.append(
            {
                "t": round(t, 9),
                "host_x": p[0],
                "host_y": p[1],
                "host_z": p[2],
                "host_vx": v[0],
                "host_vy": v[1],
                "host_vz": v[2],
                "accel_x": a[0],
                "accel_y": a[1],
                "accel_z": a[2],
                "threat_x": threat[0],
                "threat_y": threat[1],
                "threat_z": threat[2],
                "good": int(good),
                "contrast": contrast,
                "detected": int(detected),
                "ellipses": len(ellipses),
                "planned": int(bool(info.get("planned"))),
                "render_ms": render_ms,
                "detect_ms": detect_ms,
                "filter_ms": filter_ms,
                "plan_ms": plan_ms,
                "step_ms": step_ms,
                "reason": info.get("reason", ""),
                "_no_cone": info.get("plan_status") == "no_usable_cone",
            }
        )
        # The host (a double integrator, its speed held within the limit) and the threat.
        p = p + cfg.dt * v + 0.5 * cfg.dt**2 * a
        v = np.clip(v + cfg.dt * a, -cfg.max_speed, cfg.max_speed)
        motion.step(cfg.dt)
        if keep_frames:
            plan = getattr(policy, "plan", None)
            frames.append((frame, ellipses, getattr(plan, "index", None)))
        if progress is not None:
            progress(k)
    metrics = _metrics(cfg, log)
    for row in log:
        row.pop("_no_cone")
    return SimResult(cfg, log, metrics, frames)


def _metrics(cfg: SimConfig, log: list[dict]) -> Metrics:
    t = np.array([r["t"] for r in log])
    good = np.array([r["good"] for r in log], bool)
    host = np.array([[r["host_x"], r["host_y"], r["host_z"]] for r in log])
    vel = np.array([[r["host_vx"], r["host_vy"], r["host_vz"]] for r in log])
    acc = np.array([[r["accel_x"], r["accel_y"], r["accel_z"]] for r in log])
    threat = np.array([[r["threat_x"], r["threat_y"], r["threat_z"]] for r in log])
    plan_ms = np.array([r["plan_ms"] for r in log])
    after = {s: float(good[t >= s].mean()) if np.any(t >= s) else None for s in (1, 3, 5)}
    first = np.flatnonzero(good)
    return Metrics(
        good_fraction=float(good.mean()),
        good_after=after,
        contrast=float(np.mean([r["contrast"] for r in log])),
        detection_rate=float(np.mean([r["detected"] for r in log])),
        time_to_good=float(t[first[0]]) if len(first) else None,
        path_length=float(np.sum(np.linalg.norm(np.diff(host, axis=0), axis=1))),
        peak_speed=float(np.abs(vel).max()),
        peak_accel=float(np.abs(acc).max()),
        min_distance=float(np.linalg.norm(host - threat, axis=1).min()),
        plan_ms_median=float(np.median(plan_ms)),
        plan_ms_p99=float(np.percentile(plan_ms, 99)),
        render_ms_median=float(np.median([r["render_ms"] for r in log])),
        detect_ms_median=float(np.median([r["detect_ms"] for r in log])),
        filter_ms_median=float(np.median([r["filter_ms"] for r in log])),
        step_ms_median=float(np.median([r["step_ms"] for r in log])),
        no_cone_steps=int(sum(r["_no_cone"] for r in log)),
        failed_steps=int(sum(bool(r["reason"]) for r in log)),
    )


def metrics_dict(metrics: Metrics) -> dict:
    """The metrics as a JSON-ready dict."""
    return asdict(metrics)
