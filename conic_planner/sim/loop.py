"""The closed loop, one step: render → detect → measure → filter → policy (plan →
reference → MPC) → integrate the host → move the threat.

:func:`simulate` runs a :class:`SimConfig` and returns a :class:`SimResult`: one
log row per step and the run's :class:`Metrics`, computed from the world, not from
the detector (§V: "measure detectability"). A step that fails (no bright region,
no usable cone, an MPC failure) is logged with its reason and the run goes on.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.sim.world import MOTIONS, Background, ThreatMotion, preset
from conic_planner.validation import as_bool, as_choice, as_in_range, as_int, as_positive, as_vector

__all__ = [
    "HOST_COLUMNS",
    "LOG_COLUMNS",
    "POLICIES",
    "Loop",
    "Metrics",
    "SimConfig",
    "SimResult",
    "fill_threat",
    "log_columns",
    "separate",
    "simulate",
]

#: The simulated camera's focal length in pixels and image size: a 256² frame
#: with a 65° field of view. The presets are sized to it.
FOCAL_PX = 200.0
IMAGE_SIZE = (256, 256)

#: After this many measurements in a row refused by its gate, a host's filter
#: starts again from the latest one: the estimate has drifted off the threat (a
#: run of 10σ outliers, or a turn the filter missed), and the gate would refuse
#: good measurements from then on. Three outliers in a row at a 20 % rate happen
#: once in 125 steps; a false restart then heals at the next three good ones.
REACQUIRE = 3

#: The policies a :class:`SimConfig` names.
POLICIES = ("hover", "follow", "cone", "cone-horizon", "team")

#: The columns of a one-host run's log (one row per step); see :func:`log_columns`.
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
    "faults",
    "reason",
)

#: The columns each host has in a several-host log, as ``<name><i>`` (``host0_x``,
#: ``good0``, …), beside the shared ``t``, ``threat_*``, ``covered``, ``separation``
#: and the pipeline's timings.
HOST_COLUMNS = (
    "host{i}_x",
    "host{i}_y",
    "host{i}_z",
    "host{i}_vx",
    "host{i}_vy",
    "host{i}_vz",
    "accel{i}_x",
    "accel{i}_y",
    "accel{i}_z",
    "good{i}",
    "contrast{i}",
    "detected{i}",
    "ellipses{i}",
    "planned{i}",
    "region{i}",
    "plan_ms{i}",
    "faults{i}",
    "reason{i}",
)


def log_columns(hosts: int = 1) -> tuple[str, ...]:
    """The log's columns: :data:`LOG_COLUMNS` for one host; for several, ``t``, each
    host's :data:`HOST_COLUMNS`, the threat's position, ``covered`` (some host has
    good background), ``separation`` (the closest pair) and the timings.

    ``ellipses`` is the count of the frame's detected regions, or None (an empty
    CSV cell) on a step whose policy did not read them: frames are detected on
    demand (:class:`~conic_planner.sim.policies.Observation`)."""
    if hosts == 1:
        return LOG_COLUMNS
    per = [c.format(i=i) for i in range(hosts) for c in HOST_COLUMNS]
    shared = ["threat_x", "threat_y", "threat_z", "covered", "separation"]
    return ("t", *per, *shared, "render_ms", "detect_ms", "filter_ms", "step_ms")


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
            ``"cross_section"`` (:mod:`conic_planner.planning.extended`).
        flight_cost: ``(lateral, climb, descend)`` of the cone policies' proximity
            term (world −Y up), or None for eq. (9).
        robust_cones: Whether the cone policies plan cones robust to the filter's
            predicted covariance of X̂t (``threat_covariance`` of
            :meth:`~conic_planner.Planner.plan`), at ``confidence``; default True.
            False flies the paper's nominal cones, whose optimum lies on the
            cone's surface (proximity pulls to the nearest point), where the
            filter's lag, λ and the wall's tilt leave the threat just off its
            region (README, "Closed loop").
        mask_threat: Whether detection sees the frame with the threat's disc filled
            from its surroundings (:func:`fill_threat`), so that the threat does
            not carve a hole in the region behind it. The metrics always use the
            frame as rendered.
        hosts: How many hosts fly (each with its camera, detection, filter,
            planner and MPC), 1 to 8. Host i starts at
            ``host + (i − (N−1)/2)·2·separation`` along world X.
        separation: The distance [m] the hosts keep from each other (a control
            barrier filter on their accelerations, :func:`separate`).
        region_ranges: Whether the cone policies give each region its own λ_i: the
            median, inside its ellipse, of the depth image the loop renders beside
            the frame (``background_ranges`` of :meth:`Planner.plan`).
        anchor: What the cone policies' MPC tracks between re-plans (``cone`` and
            ``cone-horizon``): ``"estimate"`` (default) holds each plan's background
            point behind the filter's latest estimate of the threat, every step;
            ``"plan"`` follows the plan's reference as planned
            (:class:`~conic_planner.sim.ConePolicy`).
        faults: Injected faults (:class:`~conic_planner.sim.faults.Faults`, a dict
            of rates or the CLI's text ``"drop=0.2,outlier=0.05,delay=2,miss=0.1"``);
            None for none.

    ``policy`` may also be ``team`` (:class:`~conic_planner.sim.policies.TeamPolicy`:
    the hosts share out the bright regions) and ``motion`` ``evasive``.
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
    robust_cones: bool = True
    confidence: float = 0.95
    mask_threat: bool = True
    hosts: int = 1
    separation: float = 10.0
    faults: object = None
    region_ranges: bool = False
    anchor: str = "estimate"

    def validated(self) -> SimConfig:
        """The config with every field checked (an :class:`InputError` names the
        field that is wrong)."""
        if self.background is None and self.scenario is None:
            raise InputError("config: give a scenario (a preset name) or a background")
        if self.background is not None and not isinstance(self.background, Background):
            raise InputError("config.background must be a conic_planner.sim.Background")
        if self.motion not in MOTIONS:
            raise InputError(f"config.motion must be one of {MOTIONS}, got {self.motion!r}")
        if self.policy not in POLICIES:
            raise InputError(f"config.policy must be one of {POLICIES}, got {self.policy!r}")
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
        from conic_planner.model.costs import Weights
        from conic_planner.model.flight import FlightCost
        from conic_planner.model.options import ROBUSTNESS

        Weights.coerce(self.weights)
        if self.robustness not in ROBUSTNESS:
            raise InputError(
                f"config.robustness must be one of {ROBUSTNESS}, got {self.robustness!r}"
            )
        FlightCost.coerce(self.flight_cost)
        as_bool("config.robust_cones", self.robust_cones)
        as_bool("config.mask_threat", self.mask_threat)
        as_bool("config.region_ranges", self.region_ranges)
        from conic_planner.sim.policies import ANCHORS

        as_choice("config.anchor", self.anchor, ANCHORS)
        as_in_range("config.confidence", self.confidence, 1e-6, 1.0 - 1e-6)
        n = as_int("config.hosts", self.hosts, 1)
        if n > 8:
            raise InputError(f"config.hosts must be at most 8, got {n}")
        as_in_range("config.separation", self.separation, 0.0, 1e4, InputError, " m")
        from conic_planner.sim.faults import Faults

        Faults.coerce(self.faults)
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
            (noise included; on whichever thread it ran), of the measurement and
            ``detect_ellipses``, and of the filter update per step [ms]. A frame is
            detected only when the policy reads its regions (the cone policies: on
            re-plan steps; see :class:`~conic_planner.sim.policies.Observation`),
            so the median is that of the steps without detection when most are.
        step_ms_median, step_ms_mean: Time of the pipeline per step, render +
            detect + filter + plan + MPC [ms] (the metrics' own work is not
            counted): the median, and the mean, re-plan steps included (a run's
            pipeline takes ``steps × step_ms_mean``). With the render thread
            (:class:`Loop`) it is the step's own time: its work in turn and its
            waits for the frame, so the render's time, spent beside the filter's
            and the policy's, is in it only as far as they were waited for.
        no_cone_steps: Steps whose re-plan found no usable cone.
        failed_steps: Steps logged with a reason (fallbacks; host 0's).
        covered_fraction: Share of steps where at least one host has good
            background behind the threat (``good_fraction`` for one host);
            ``covered_after`` the same after 1, 3, 5 s.
        host_good_fractions: Each host's own good fraction.
        min_separation: The smallest distance between two hosts [m] (inf for one).
        fault_counts: How many times each fault struck: ``drop``, ``outlier``,
            ``delay`` (steps that had no frame yet), ``miss`` (regions dropped),
            ``rejected`` (measurements the filter's gate refused) and
            ``reacquired`` (filter restarts after :data:`REACQUIRE` refusals in a row).

    With several hosts ``good_fraction``, ``good_after``, ``contrast`` and
    ``detection_rate`` average over the hosts, ``path_length`` sums, and the
    peaks and ``min_distance`` are over all hosts.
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
    step_ms_mean: float
    no_cone_steps: int
    failed_steps: int
    covered_fraction: float = 0.0
    covered_after: dict = field(default_factory=dict)
    host_good_fractions: tuple = ()
    min_separation: float = math.inf
    fault_counts: dict = field(default_factory=dict)

    def good_fraction_after(self, t: float) -> float:
        """The good fraction after the first ``t`` seconds (1, 3 or 5)."""
        if t not in self.good_after:
            raise InputError(f"good_fraction_after is measured for {sorted(self.good_after)} s")
        return self.good_after[t]

    def covered_fraction_after(self, t: float) -> float:
        """The covered fraction after the first ``t`` seconds (1, 3 or 5)."""
        if t not in self.covered_after:
            raise InputError(
                f"covered_fraction_after is measured for {sorted(self.covered_after)} s"
            )
        return self.covered_after[t]


@dataclass(frozen=True)
class SimResult:
    """A run: its config, its log (one dict per step, :func:`log_columns`), its
    metrics, and (with ``keep_frames``) each step's frame and detected ellipses."""

    config: SimConfig
    log: list[dict] = field(repr=False)
    metrics: Metrics
    frames: list = field(default_factory=list, repr=False)

    def write_csv(self, path) -> None:
        """Write the log as CSV (one row per step)."""
        import csv

        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=log_columns(self.config.hosts))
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


def _reading(clock: dict) -> float:
    """The step's time so far in reading its frame [ms]: detection, the wait for the
    frame and its finish (charged to those, not to the policy that read it)."""
    return clock["detect_ms"] + clock["wait_ms"] + clock["finish_ms"]


def _frames(job, clock: dict) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """``(clean, noisy)`` of a :class:`~conic_planner.sim.render.RenderJob`, the first
    call's wait and finish added to ``clock`` (``wait_ms``, ``finish_ms``)."""
    first = not job.finished
    frames = job.result()
    if first:
        clock["wait_ms"] += 1e3 * job.wait_s
        clock["finish_ms"] += 1e3 * job.finish_s
        clock["thread_ms"] += 1e3 * job.thread_s
    return frames


@functools.cache
def _gimbal():
    """The loop's camera (intrinsics; its pose is set per frame)."""
    from conic_planner.geometry.camera import Camera

    return Camera(1.0, FOCAL_PX, FOCAL_PX, (IMAGE_SIZE[0] - 1) / 2, (IMAGE_SIZE[1] - 1) / 2)


def _camera_at(position, target):
    return _gimbal().looking_at(target, position=position)


def _contrast(camera, threat, radius, clean: NDArray, centre, radius_px: float) -> float:
    """Weber contrast of the threat in ``clean`` against an annulus around it
    (1.5–2.5 silhouette radii, off the silhouette), computed in the annulus' box."""
    from conic_planner.sim.render import coverage_window

    H, W = clean.shape
    reach = 2.5 * radius_px + 4.0
    i0, i1 = max(0, math.floor(centre[0] - reach)), min(W, math.ceil(centre[0] + reach) + 1)
    j0, j1 = max(0, math.floor(centre[1] - reach)), min(H, math.ceil(centre[1] + reach) + 1)
    if i0 >= i1 or j0 >= j1:
        return 0.0
    cover = coverage_window(camera, threat, radius, (W, H), slice(j0, j1), slice(i0, i1))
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


def separate(positions, velocities, accels, distance: float, max_speed: float, max_accel: float):
    """The hosts' accelerations, corrected to keep them ``distance`` [m] apart.

    A control barrier on each pair: with ``h = ‖Δp‖ − distance`` and ``ḣ``,
    ``ḧ + 2k ḣ + k² h ≥ 0`` (a critically damped approach) is linear in the pair's
    relative acceleration along the line of centres; where the nominal
    accelerations break it, half the missing relative acceleration is added to
    each host, along that line. Three passes over the pairs, then the per-axis
    limits. The rate ``k = a/(√3 v)`` (a, v the per-axis limits) keeps the braking
    it asks for, at most ``k`` times the closing speed (≤ 2√3 v), within the
    relative acceleration the limits allow along any line (≥ 2a), so hosts that
    start at least ``distance`` apart and at rest stay so. Returns the corrected
    accelerations (N, 3) [m/s²]."""
    a = np.array(accels, dtype=float)
    n = len(a)
    if n < 2 or distance <= 0.0:
        return a
    p = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    k = max_accel / (math.sqrt(3.0) * max_speed)
    for _ in range(3):
        for i in range(n):
            for j in range(i + 1, n):
                dp, dv = p[i] - p[j], v[i] - v[j]
                r = float(np.linalg.norm(dp))
                if r < 1e-9:
                    dp, r = np.array([1.0, 0.0, 0.0]), 1e-9
                u = dp / r
                hd = float(u @ dv)
                curvature = (float(dv @ dv) - hd * hd) / r
                need = -2.0 * k * hd - k * k * (r - distance) - curvature
                have = float(u @ (a[i] - a[j]))
                if have < need:
                    a[i] += 0.5 * (need - have) * u
                    a[j] -= 0.5 * (need - have) * u
    return np.clip(a, -max_accel, max_accel)


class _Host:
    """One host's state and pipeline: its policy, filter and delayed frames."""

    def __init__(self, index: int, start, policy, faults) -> None:
        from collections import deque

        from conic_planner.tracking.estimation import ThreatFilter

        self.index = index
        self.p = np.array(start, dtype=float)
        self.v = np.zeros(3)
        self.policy = policy
        # σa = 3 m/s² lets the filter follow a turning threat (weave motion peaks
        # at about 6 m/s²); 1 m/s² lagged so far that the cones pointed the wrong way.
        self.filter = ThreatFilter(
            accel_std=3.0, measurement_std=1.0, initial_velocity_std=5.0, gate=0.9999
        )
        self.history = deque(maxlen=faults.delay + 1)
        self.refused = 0  # measurements refused in a row by the filter's gate


def _cone_options(cfg: SimConfig) -> dict:
    """The :class:`~conic_planner.sim.policies.ConePolicy` options of ``cfg`` (its
    cone and team policies' members)."""
    return {
        "weights": cfg.weights,
        "replan_every": cfg.replan_every,
        "min_standoff": cfg.min_standoff,
        "robustness": cfg.robustness,
        "flight_cost": cfg.flight_cost,
        "confidence": cfg.confidence if cfg.robust_cones else None,
        "region_ranges": cfg.region_ranges,
        "anchor": cfg.anchor,
    }


class Loop:
    """The closed loop of a :class:`SimConfig`, one step at a time (what
    :func:`simulate` runs, and what :class:`~conic_planner.sim.env.TrackingEnv`
    drives).

    Each step, for each host: aim the gimbal at the filter's estimate, render,
    add noise, measure the threat (pixel and range), apply the faults, fill the
    threat's disc and detect, update the filter; then every host's policy (or the
    team's) gives an acceleration, the separation filter and the limits apply,
    the metrics are taken from the world, the hosts and the threat move.

    Args:
        config: The run.
        policy: For one host, any object with ``act(observation)``; for several, a
            list of them (one per host) or an object with ``act_all(observations)``;
            default the config's named policy.
        keep_frames: Keep each step's ``(frame, ellipses, selected index)`` of host 0.
        render_thread: Render each frame on a thread of its own while the
            measurement, the filter and the policy run (they do not read it; a
            frame's first reader, detection or the metrics, waits for it). The
            results are the same either way (the noise's seed is drawn in turn);
            False renders in turn, as the pipeline's order reads.
    """

    def __init__(
        self,
        config: SimConfig,
        policy=None,
        keep_frames: bool = False,
        render_thread: bool = True,
    ) -> None:
        from conic_planner.sim.faults import Faults
        from conic_planner.sim.policies import TeamPolicy, make_policy

        if not isinstance(config, SimConfig):
            raise InputError(f"config must be a SimConfig, got {type(config).__name__}")
        cfg = self.config = config.validated()
        self.faults = Faults.coerce(cfg.faults)
        self.wall = cfg.wall()
        self.rng = np.random.default_rng(cfg.seed + 1)
        self.fault_rng = np.random.default_rng([cfg.seed, 11])
        # Misses draw from their own stream: a frame's regions are detected when the
        # policy reads them, after the step's other faults are drawn.
        self.miss_rng = np.random.default_rng([cfg.seed, 12])
        self.motion = ThreatMotion(
            cfg.motion,
            cfg.threat,
            cfg.threat_velocity,
            seed=cfg.seed,
            max_speed=max(1.0, float(np.linalg.norm(cfg.threat_velocity))),
        )
        n = cfg.hosts
        self.team = None
        if policy is None:
            options = {}
            if cfg.policy.startswith("cone") or cfg.policy == "team":
                options = _cone_options(cfg)
            if cfg.policy == "team":
                self.team = TeamPolicy(n, cfg.max_speed, cfg.max_accel, cfg.dt, **options)
                policies = list(self.team.members)
            else:
                policies = [
                    make_policy(cfg.policy, cfg.max_speed, cfg.max_accel, cfg.dt, **options)
                    for _ in range(n)
                ]
        elif hasattr(policy, "act_all"):
            self.team = policy
            policies = list(getattr(policy, "members", [None] * n))
        elif isinstance(policy, list | tuple):
            policies = list(policy)
        else:
            policies = [policy]
        if len(policies) != n:
            raise InputError(f"{n} host(s) need {n} policies, got {len(policies)}")
        if self.team is None and not all(hasattr(q, "act") for q in policies):
            raise InputError("policy must have an act(observation) method")
        offsets = (np.arange(n) - 0.5 * (n - 1)) * 2.0 * cfg.separation
        starts = [np.array(cfg.host, float) + np.array([dx, 0.0, 0.0]) for dx in offsets]
        self.hosts = [_Host(i, starts[i], policies[i], self.faults) for i in range(n)]
        self.detector = blob_detector()
        self.keep_frames = keep_frames
        self.render_thread = as_bool("render_thread", render_thread)
        self.log: list[dict] = []
        self.frames: list = []
        self.k = 0
        self._sensed = None
        self.counts = {
            "drop": 0,
            "outlier": 0,
            "delay": 0,
            "miss": 0,
            "rejected": 0,
            "reacquired": 0,
        }

    @property
    def done(self) -> bool:
        """Whether every step of the config has run."""
        return self.k >= self.config.steps

    def _sense(self, h: _Host, threat):
        """Host ``h``'s pipeline up to the filter: ``(observation, frame, clean,
        camera, ms, tags)``."""
        from conic_planner.detection import detect_ellipses
        from conic_planner.sim.policies import Observation
        from conic_planner.sim.render import noise_seed, render_async
        from conic_planner.tracking.estimation import measurement_from_pixel

        cfg, faults = self.config, self.faults
        t0 = time.perf_counter()
        aim = h.filter.position if h.filter.initialised else threat
        try:
            camera = _camera_at(h.p, aim)
        except ValueError:  # the threat straight above or below: keep the last view
            camera = _camera_at(h.p, threat + np.array([1e-3, 0.0, 0.0]))
        R2 = camera.R[2][2]
        lam = (self.wall.distance - camera.position[2]) / R2 if R2 > 0 else 0.0
        # The frame renders (on the render thread) while the measurement, the filter
        # and the policy, which do not read it, run; its noise seed is drawn here, in
        # turn with the step's other draws.
        seed = noise_seed(self.rng) if cfg.noise > 0 else None
        frame = render_async(
            camera,
            self.wall,
            threat,
            cfg.threat_radius,
            IMAGE_SIZE,
            cfg.noise,
            seed,
            thread=self.render_thread,
        )
        t_detect = time.perf_counter()
        # The measurement: the threat's pixel and range, with noise (§II.B).
        pixel = rho = None
        if float(camera.depth(threat)) > 0:
            pixel = camera.project(threat) + self.rng.normal(0.0, 0.5, 2)
            rho = float(np.linalg.norm(threat - h.p)) + float(self.rng.normal(0.0, 0.5))
        tags = []
        depth = None
        if cfg.region_ranges:
            from conic_planner.sim.render import wall_depth

            depth = wall_depth(camera, self.wall, IMAGE_SIZE)
        record = (frame, camera, pixel, rho, lam, depth)
        if faults.delay:
            h.history.append(record)
            record = h.history[0] if len(h.history) > faults.delay else None
            if record is None:
                tags.append("delay")
                self.counts["delay"] += 1
            else:
                tags.append(f"delay={faults.delay}")
        if record is not None and faults.drop and self.fault_rng.uniform() < faults.drop:
            tags.append("drop")
            self.counts["drop"] += 1
            record = None
        info: dict = {}
        ellipses: list | Callable[[], list] = []
        clock = {"detect_ms": 0.0, "wait_ms": 0.0, "finish_ms": 0.0, "thread_ms": 0.0}
        seen_camera, seen_lam, seen_depth = camera, lam, None
        if record is None:
            info["reason"] = "no frame (" + ", ".join(tags) + "): the filter predicts"
        else:
            seen, seen_camera, pixel, rho, seen_lam, seen_depth = record

            def detect(seen=seen, pixel=pixel, rho=rho) -> list:
                """The frame's bright regions, detected when the policy first reads
                them (its time is the step's ``detect_ms``; the wait for the frame,
                if it is still rendering, its ``wait_ms``)."""
                seen = _frames(seen, clock)[1]
                t = time.perf_counter()
                if cfg.mask_threat and pixel is not None:
                    seen = fill_threat(seen, pixel, FOCAL_PX * cfg.threat_radius / max(rho, 1e-3))
                found = detect_ellipses(seen, cfg.threshold, max_regions=8)
                if faults.miss and found:
                    kept = [e for e in found if self.miss_rng.uniform() >= faults.miss]
                    if len(kept) < len(found):
                        tags.append(f"miss={len(found) - len(kept)}")
                        self.counts["miss"] += len(found) - len(kept)
                    found = kept
                clock["detect_ms"] += 1e3 * (time.perf_counter() - t)
                return found

            ellipses = detect
        t_filter = time.perf_counter()
        flt = h.filter
        if record is not None and pixel is not None:
            z, R = measurement_from_pixel(seen_camera, pixel, max(rho, 1e-3), 0.5, 0.5)
            if faults.outlier and self.fault_rng.uniform() < faults.outlier:
                z = z + faults.outlier_jump(self.fault_rng, R)
                tags.append("outlier")
                self.counts["outlier"] += 1
            if flt.initialised:
                flt.predict(cfg.dt)
            update = flt.update(z, R)
            if update.accepted:
                h.refused = 0
            else:
                self.counts["rejected"] += 1
                h.refused += 1
                info["reason"] = "measurement rejected by the gate: the filter predicts"
                if h.refused >= REACQUIRE:
                    # The estimate has drifted off the threat (the gate now refuses
                    # good measurements too): start again from this measurement.
                    flt.initialised = False
                    flt.update(z, R)
                    h.refused = 0
                    self.counts["reacquired"] += 1
                    info["reason"] = (
                        f"re-acquired: {REACQUIRE} measurements in a row refused by the gate"
                    )
        else:
            if record is not None:
                info["reason"] = "the threat is behind the camera: no measurement"
            if flt.initialised:
                flt.predict(cfg.dt)
        t_end = time.perf_counter()
        obs = Observation(
            self.k * cfg.dt,
            h.p.copy(),
            h.v.copy(),
            seen_camera,
            # The frame the record holds: a delayed one with its own camera.
            (lambda job=record[0]: _frames(job, clock)[1]) if record is not None else None,
            ellipses,
            flt.position,
            flt.velocity,
            flt.P[0:3, 0:3].copy(),
            float(seen_lam) if seen_lam > 0 else self.wall.distance,
            cfg.dt,
            info,
            (lambda horizon, f=flt: f.predicted(horizon)[1]) if flt.initialised else None,
            seen_depth,
        )
        clock["render_ms"] = 1e3 * (t_detect - t0)  # and the render's own, once done
        clock["measure_ms"] = 1e3 * (t_filter - t_detect)
        clock["filter_ms"] = 1e3 * (t_end - t_filter)
        return obs, frame, camera, clock, tags

    def observe(self) -> list:
        """Every host's :class:`~conic_planner.sim.policies.Observation` of this step
        (its pipeline up to the filter; sensed once per step)."""
        if self.done:
            raise InputError("the run is over: every step of the config has run")
        if self._sensed is None:
            threat = self.motion.position
            self._sensed = (threat, [self._sense(h, threat) for h in self.hosts])
        return [s[0] for s in self._sensed[1]]

    def step(self, actions: dict | None = None) -> dict:
        """Run one step and return its log row. ``actions`` maps a host index to an
        acceleration [m/s²] that replaces its policy's (the gymnasium
        environment's agent)."""
        cfg = self.config
        observations = self.observe()
        threat, sensed = self._sensed
        clocks = [c for _, _, _, c, _ in sensed]
        detected_before = sum(_reading(c) for c in clocks)
        t_plan = time.perf_counter()
        plan_ms = []
        accels = []
        team_accels = None
        if self.team is not None and not actions:
            try:
                team_accels = list(self.team.act_all(observations))
            except Exception as exn:  # a failed step is logged, and the loop goes on
                for obs in observations:
                    obs.info["reason"] = f"team failed ({type(exn).__name__}: {exn}): hovering"
        for i, h in enumerate(self.hosts):
            t_i = time.perf_counter()
            detected_i = _reading(clocks[i])
            obs = observations[i]
            try:
                if actions and i in actions:
                    a = np.asarray(actions[i], dtype=float)
                elif team_accels is not None:
                    a = np.asarray(team_accels[i], dtype=float)
                elif self.team is not None:
                    a = -h.v / cfg.dt
                else:
                    a = np.asarray(h.policy.act(obs), dtype=float)
                if a.shape != (3,) or not np.all(np.isfinite(a)):
                    raise ValueError(f"the policy returned {a!r}")
            except Exception as exn:  # a failed step is logged, and the loop goes on
                obs.info["reason"] = f"policy failed ({type(exn).__name__}: {exn}): hovering"
                a = -h.v / cfg.dt
            accels.append(a)
            # The policy's time, less the detection its first read of the regions ran
            # (and the wait for that frame, and its finish).
            detecting = _reading(clocks[i]) - detected_i
            plan_ms.append(1e3 * (time.perf_counter() - t_i) - detecting)
        if team_accels is not None:  # the team's planning, shared out evenly
            detecting = sum(_reading(c) for c in clocks) - detected_before
            share = (1e3 * (time.perf_counter() - t_plan) - detecting) / len(self.hosts)
            plan_ms = [share] * len(self.hosts)
        if self.keep_frames:
            observations[0].ellipses  # noqa: B018 (the frames keep them: detect now)
        accels = np.clip(np.array(accels), -cfg.max_accel, cfg.max_accel)
        if len(self.hosts) > 1:
            accels = separate(
                [h.p for h in self.hosts],
                [h.v for h in self.hosts],
                accels,
                cfg.separation,
                cfg.max_speed,
                cfg.max_accel,
            )
        rows = []
        for i, h in enumerate(self.hosts):
            obs, frame, camera, clock, tags = sensed[i]
            clean, noisy = _frames(frame, clock)  # (the step waits for its frame)
            rows.append(self._measure(h, obs, noisy, clean, camera, threat, accels[i], tags))
            rows[-1].update(
                render_ms=clock["render_ms"] + clock["thread_ms"] + clock["finish_ms"],
                detect_ms=clock["measure_ms"] + clock["detect_ms"],
                filter_ms=clock["filter_ms"],
                plan_ms=plan_ms[i],
                # The step's own time: what ran in turn, and the waits for the frame
                # (it renders while the measurement, the filter and the policy run).
                step_ms=clock["render_ms"]
                + clock["finish_ms"]
                + clock["wait_ms"]
                + clock["measure_ms"]
                + clock["detect_ms"]
                + clock["filter_ms"]
                + plan_ms[i],
            )
        row = self._row(threat, rows)
        self.log.append(row)
        if self.keep_frames:
            plan = getattr(self.hosts[0].policy, "plan", None)
            obs0 = observations[0]
            frame0 = _frames(sensed[0][1], sensed[0][3])[1]
            self.frames.append((frame0, obs0.ellipses, getattr(plan, "index", None)))
        # The hosts (double integrators, their speed held within the limit), the threat.
        for i, h in enumerate(self.hosts):
            a = accels[i]
            h.p = h.p + cfg.dt * h.v + 0.5 * cfg.dt**2 * a
            h.v = np.clip(h.v + cfg.dt * a, -cfg.max_speed, cfg.max_speed)
        self.motion.step(cfg.dt, hosts=[h.p for h in self.hosts], wall=self.wall)
        self.k += 1
        self._sensed = None
        return row

    def _measure(self, h, obs, frame, clean, camera, threat, a, tags) -> dict:
        """Host ``h``'s metrics of this step, from the world."""
        cfg = self.config
        hit = self.wall.hit(h.p, threat)[0]
        behind = float(self.wall.intensity_at(hit)[0]) if np.all(np.isfinite(hit)) else float("nan")
        good = bool(np.isfinite(behind) and behind >= cfg.threshold)
        contrast, detected = 0.0, False
        depth = float(camera.depth(threat))
        if depth > 0:
            centre = camera.project(threat)
            radius_px = FOCAL_PX * cfg.threat_radius / max(depth, 1e-9)
            contrast = _contrast(camera, threat, cfg.threat_radius, clean, centre, radius_px)
            for kp in self.detector.detect(frame):
                if math.hypot(kp.pt[0] - centre[0], kp.pt[1] - centre[1]) <= 2.0:
                    detected = True
                    break
        info = obs.info
        return {
            "p": h.p.copy(),
            "v": h.v.copy(),
            "a": np.array(a),
            "good": int(good),
            "contrast": contrast,
            "detected": int(detected),
            "ellipses": len(obs.ellipses) if obs.detected else None,
            "planned": int(bool(info.get("planned"))),
            "region": info.get("region", -1),
            "faults": ";".join(tags),
            "reason": info.get("reason", ""),
            "no_cone": info.get("plan_status") == "no_usable_cone",
        }

    def _row(self, threat, rows) -> dict:
        t = round(self.k * self.config.dt, 9)
        ms = {
            key: float(sum(r[key] for r in rows))
            for key in ("render_ms", "detect_ms", "filter_ms", "plan_ms")
        }
        step_ms = float(sum(r["step_ms"] for r in rows))  # the pipeline, not the metrics
        if len(rows) == 1:
            r = rows[0]
            p, v, a = r["p"], r["v"], r["a"]
            return {
                "t": t,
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
                "good": r["good"],
                "contrast": r["contrast"],
                "detected": r["detected"],
                "ellipses": r["ellipses"],
                "planned": r["planned"],
                **ms,
                "step_ms": step_ms,
                "faults": r["faults"],
                "reason": r["reason"],
                "_no_cone": int(r["no_cone"]),
            }
        row: dict = {"t": t}
        for i, r in enumerate(rows):
            p, v, a = r["p"], r["v"], r["a"]
            row |= {
                f"host{i}_x": p[0],
                f"host{i}_y": p[1],
                f"host{i}_z": p[2],
                f"host{i}_vx": v[0],
                f"host{i}_vy": v[1],
                f"host{i}_vz": v[2],
                f"accel{i}_x": a[0],
                f"accel{i}_y": a[1],
                f"accel{i}_z": a[2],
                f"good{i}": r["good"],
                f"contrast{i}": r["contrast"],
                f"detected{i}": r["detected"],
                f"ellipses{i}": r["ellipses"],
                f"planned{i}": r["planned"],
                f"region{i}": r["region"],
                f"plan_ms{i}": r["plan_ms"],
                f"faults{i}": r["faults"],
                f"reason{i}": r["reason"],
            }
        positions = np.array([r["p"] for r in rows])
        gaps = [
            float(np.linalg.norm(positions[i] - positions[j]))
            for i in range(len(rows))
            for j in range(i + 1, len(rows))
        ]
        row |= {
            "threat_x": threat[0],
            "threat_y": threat[1],
            "threat_z": threat[2],
            "covered": int(any(r["good"] for r in rows)),
            "separation": min(gaps),
            "render_ms": ms["render_ms"],
            "detect_ms": ms["detect_ms"],
            "filter_ms": ms["filter_ms"],
            "step_ms": step_ms,
            "_no_cone": int(sum(r["no_cone"] for r in rows)),
        }
        return row

    def run(self, progress=None) -> SimResult:
        """Run the remaining steps; ``progress(step)`` after each."""
        while not self.done:
            self.step()
            if progress is not None:
                progress(self.k - 1)
        return self.result()

    def result(self) -> SimResult:
        """The run so far: its log (the internal ``_no_cone`` column dropped) and
        metrics."""
        metrics = _metrics(self.config, self.log, self.counts)
        log = [{k: v for k, v in row.items() if k != "_no_cone"} for row in self.log]
        return SimResult(self.config, log, metrics, self.frames)


def simulate(
    config: SimConfig,
    policy=None,
    progress=None,
    keep_frames: bool = False,
    render_thread: bool = True,
) -> SimResult:
    """Run the closed loop of ``config`` (see the module docstring and :class:`Loop`).

    Args:
        config: The run.
        policy: Any object with ``act(observation) -> acceleration`` (one per host,
            as a list, for several hosts, or one with ``act_all``); default the
            config's named policy.
        progress: Optional callable ``progress(step)`` after each step (the CLI's
            progress bar).
        keep_frames: Keep each step's ``(frame, ellipses, selected index)`` of host 0
            in :attr:`SimResult.frames` (for videos).
        render_thread: Render on a thread of its own, overlapped with the filter and
            the policy (:class:`Loop`; the same results).
    """
    return Loop(config, policy, keep_frames, render_thread).run(progress)


def _metrics(cfg: SimConfig, log: list[dict], counts: dict) -> Metrics:
    n = cfg.hosts
    t = np.array([r["t"] for r in log])
    threat = np.array([[r["threat_x"], r["threat_y"], r["threat_z"]] for r in log])

    def col(name, i):
        return np.array([r[name if n == 1 else f"{name}{i}"] for r in log])

    goods, paths, speeds, accs, dists = [], [], [], [], []
    for i in range(n):
        if n == 1:
            host = np.array([[r["host_x"], r["host_y"], r["host_z"]] for r in log])
            vel = np.array([[r["host_vx"], r["host_vy"], r["host_vz"]] for r in log])
            acc = np.array([[r["accel_x"], r["accel_y"], r["accel_z"]] for r in log])
        else:
            host = np.array([[r[f"host{i}_{c}"] for c in "xyz"] for r in log])
            vel = np.array([[r[f"host{i}_v{c}"] for c in "xyz"] for r in log])
            acc = np.array([[r[f"accel{i}_{c}"] for c in "xyz"] for r in log])
        goods.append(col("good", i).astype(bool))
        paths.append(float(np.sum(np.linalg.norm(np.diff(host, axis=0), axis=1))))
        speeds.append(float(np.abs(vel).max()))
        accs.append(float(np.abs(acc).max()))
        dists.append(float(np.linalg.norm(host - threat, axis=1).min()))
    good = np.mean(goods, axis=0)  # per step: the share of hosts with good background
    covered = np.any(goods, axis=0)

    def after(x):
        return {s: float(x[t >= s].mean()) if np.any(t >= s) else None for s in (1, 3, 5)}

    first = np.flatnonzero(covered)
    plan_ms = np.array([r["plan_ms"] if n == 1 else r["plan_ms0"] for r in log])
    reasons = [r["reason"] if n == 1 else r["reason0"] for r in log]
    return Metrics(
        good_fraction=float(good.mean()),
        good_after=after(good),
        contrast=float(np.mean([col("contrast", i).mean() for i in range(n)])),
        detection_rate=float(np.mean([col("detected", i).mean() for i in range(n)])),
        time_to_good=float(t[first[0]]) if len(first) else None,
        path_length=float(sum(paths)),
        peak_speed=max(speeds),
        peak_accel=max(accs),
        min_distance=min(dists),
        plan_ms_median=float(np.median(plan_ms)),
        plan_ms_p99=float(np.percentile(plan_ms, 99)),
        render_ms_median=float(np.median([r["render_ms"] for r in log])),
        detect_ms_median=float(np.median([r["detect_ms"] for r in log])),
        filter_ms_median=float(np.median([r["filter_ms"] for r in log])),
        step_ms_median=float(np.median([r["step_ms"] for r in log])),
        step_ms_mean=float(np.mean([r["step_ms"] for r in log])),
        no_cone_steps=int(sum(r["_no_cone"] > 0 for r in log)),
        failed_steps=int(sum(bool(x) for x in reasons)),
        covered_fraction=float(covered.mean()),
        covered_after=after(covered.astype(float)),
        host_good_fractions=tuple(float(g.mean()) for g in goods),
        min_separation=(float(min(r["separation"] for r in log)) if n > 1 else math.inf),
        fault_counts=dict(counts),
    )


def metrics_dict(metrics: Metrics) -> dict:
    """The metrics as a JSON-ready dict (an infinite separation, one host's, is
    None)."""
    out = asdict(metrics)
    if not math.isfinite(out["min_separation"]):
        out["min_separation"] = None
    return out
