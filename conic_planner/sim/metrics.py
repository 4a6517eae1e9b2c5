"""What a run measured, from the world and the rendered frames (§V: "measure
detectability"), not from the detector: :class:`Metrics`, the log's columns and
:class:`SimResult`."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.sim.config import SimConfig
from conic_planner.sim.render import coverage_window

__all__ = [
    "BAD_CAUSES",
    "HOST_COLUMNS",
    "LOG_COLUMNS",
    "SWITCH_WINDOW",
    "TRANSIT_OFFSET",
    "TRANSIT_SHARE",
    "Metrics",
    "SimResult",
    "bad_cause",
    "blob_detector",
    "compute_metrics",
    "log_columns",
    "metrics_dict",
    "step_times",
    "threat_contrast",
]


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
    "cause",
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
    "cause{i}",
)


def log_columns(hosts: int = 1) -> tuple[str, ...]:
    """The log's columns: :data:`LOG_COLUMNS` for one host; for several, ``t``, each
    host's :data:`HOST_COLUMNS`, the threat's position, ``covered`` (some host has
    good background), ``separation`` (the closest pair) and the timings.

    ``ellipses`` is the count of the frame's detected regions, or None (an empty
    CSV cell) on a step whose policy did not read them: frames are detected on
    demand (:class:`~conic_planner.sim.observation.Observation`)."""
    if hosts == 1:
        return LOG_COLUMNS
    per = [c.format(i=i) for i in range(hosts) for c in HOST_COLUMNS]
    shared = ["threat_x", "threat_y", "threat_z", "covered", "separation"]
    return ("t", *per, *shared, "render_ms", "detect_ms", "filter_ms", "step_ms")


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
            re-plan steps; see :class:`~conic_planner.sim.observation.Observation`),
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
        bad_causes: Why the steps without good background went bad, counted over
            every host's steps: ``{cause: steps}`` with the causes of
            :data:`BAD_CAUSES` (:func:`bad_cause`).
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
    bad_causes: dict = field(default_factory=dict)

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


def threat_contrast(camera, threat, radius, clean: NDArray, centre, radius_px: float) -> float:
    """Weber contrast of the threat in ``clean`` against an annulus around it
    (1.5–2.5 silhouette radii, off the silhouette), computed in the annulus' box."""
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


#: Why a step had no good background behind the threat, in the order
#: :func:`bad_cause` tests them.
BAD_CAUSES = ("fault", "threat lost", "no region", "switched", "transit", "off region")

#: A step within this time [s] after its policy moved to another region counts as
#: ``switched`` (the host is on its way from the old region to the new).
SWITCH_WINDOW = 2.0

#: A host farther than this from its plan's reference point [m], or than this
#: share of its distance to the threat, is ``transit``.
TRANSIT_OFFSET, TRANSIT_SHARE = 5.0, 0.1


def bad_cause(good: bool, faults: str, notes, since_switch: float, range_m: float) -> str:
    """Why a step went bad ("" for a good step), the first that holds of
    :data:`BAD_CAUSES`: a fault struck (``faults``: the step's fault tags); the
    threat was lost (no measurement, or the gate refused it); the policy had no
    region to fly to (no plan); it moved to another region within
    :data:`SWITCH_WINDOW` s (``since_switch`` [s]); the host was in transit, farther
    from its plan's reference than :data:`TRANSIT_OFFSET` m and
    :data:`TRANSIT_SHARE` of its ``range_m`` to the threat; else it was at its plan
    and the threat was still off the region (``off region``: the model's error,
    the region's detected edge, λ)."""
    if good:
        return ""
    reason = notes.reason
    if faults:
        return "fault"
    if "no measurement" in reason or "gate" in reason or "re-acquired" in reason:
        return "threat lost"
    if not notes.flying:
        return "no region"
    if since_switch <= SWITCH_WINDOW:
        return "switched"
    offset = notes.offset
    if math.isfinite(offset) and offset > max(TRANSIT_OFFSET, TRANSIT_SHARE * range_m):
        return "transit"
    return "off region"


def compute_metrics(cfg: SimConfig, log: list[dict], counts: dict) -> Metrics:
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
    cause_keys = ["cause"] if n == 1 else [f"cause{i}" for i in range(n)]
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
        bad_causes={
            cause: sum(r[key] == cause for r in log for key in cause_keys) for cause in BAD_CAUSES
        },
    )


def metrics_dict(metrics: Metrics) -> dict:
    """The metrics as a JSON-ready dict (an infinite separation, one host's, is
    None)."""
    out = asdict(metrics)
    if not math.isfinite(out["min_separation"]):
        out["min_separation"] = None
    return out


def step_times(clock: dict, plan_ms: float) -> dict:
    """A host's time columns of one step [ms] from its ``clock`` and its policy's
    time: the render (on whichever thread), measurement and detection, the filter,
    the plan, and the step's own time: what ran in turn and the waits for the frame
    (it renders while the measurement, the filter and the policy run)."""
    return {
        "render_ms": clock["render_ms"] + clock["thread_ms"] + clock["finish_ms"],
        "detect_ms": clock["measure_ms"] + clock["detect_ms"],
        "filter_ms": clock["filter_ms"],
        "plan_ms": plan_ms,
        "step_ms": clock["render_ms"]
        + clock["finish_ms"]
        + clock["wait_ms"]
        + clock["measure_ms"]
        + clock["detect_ms"]
        + clock["filter_ms"]
        + plan_ms,
    }
