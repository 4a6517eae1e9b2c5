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
from collections.abc import Callable

import numpy as np

from conic_planner.exceptions import InputError
from conic_planner.sim.config import (
    FOCAL_PX,
    IMAGE_SIZE,
    SimConfig,
    cone_options,
    host_filter,
)
from conic_planner.sim.frames import camera_at, detect_regions, frames_of, reading_ms
from conic_planner.sim.metrics import (
    SimResult,
    bad_cause,
    blob_detector,
    compute_metrics,
    step_times,
    threat_contrast,
)
from conic_planner.sim.observation import Observation, StepNotes
from conic_planner.sim.policies import make_policy
from conic_planner.sim.render import noise_seed, render_async, wall_depth
from conic_planner.sim.team import TeamPolicy
from conic_planner.sim.vehicle import DoubleIntegrator, first_step
from conic_planner.sim.world import ThreatMotion
from conic_planner.tracking.estimation import measurement_from_pixel
from conic_planner.tracking.separation import separate
from conic_planner.validation import as_bool

__all__ = ["REACQUIRE", "Loop", "simulate"]


#: After this many measurements in a row refused by its gate, a host's filter
#: starts again from the latest one: the estimate has drifted off the threat (a
#: run of 10σ outliers, or a turn the filter missed), and the gate would refuse
#: good measurements from then on. Three outliers in a row at a 20 % rate happen
#: once in 125 steps; a false restart then heals at the next three good ones.
REACQUIRE = 3


class _Host:
    """One host's state and pipeline: its policy, filter and delayed frames."""

    def __init__(self, index: int, vehicle, policy, faults) -> None:
        from collections import deque

        self.index = index
        self.vehicle = vehicle
        self.policy = policy
        self.filter = host_filter()
        self.history = deque(maxlen=faults.delay + 1)
        self.refused = 0  # measurements refused in a row by the filter's gate
        self.switched_at = -math.inf  # when its policy last moved to another region [s]

    @property
    def p(self):
        """The host's position [m] (its vehicle's)."""
        return self.vehicle.position

    @property
    def v(self):
        """The host's velocity [m/s] (its vehicle's)."""
        return self.vehicle.velocity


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
        vehicles: The hosts' :class:`~conic_planner.sim.vehicle.Vehicle` (one per
            host, each starting where the config puts its host); default the
            simulator's :class:`~conic_planner.sim.vehicle.DoubleIntegrator`.
    """

    def __init__(
        self,
        config: SimConfig,
        policy=None,
        keep_frames: bool = False,
        render_thread: bool = True,
        vehicles=None,
    ) -> None:
        if not isinstance(config, SimConfig):
            raise InputError(f"config must be a SimConfig, got {type(config).__name__}")
        cfg = self.config = config.validated()
        self.faults = cfg.faults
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
                options = cone_options(cfg, chooses=cfg.policy != "team")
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
        if vehicles is None:
            vehicles = [DoubleIntegrator(s, cfg.max_speed, cfg.max_accel) for s in starts]
        vehicles = list(vehicles)
        if len(vehicles) != n or not all(hasattr(v, "command") for v in vehicles):
            raise InputError(f"vehicles must be {n} Vehicle objects (one per host)")
        self.hosts = [_Host(i, vehicles[i], policies[i], self.faults) for i in range(n)]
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
        """Host ``h``'s pipeline up to the filter: ``(observation, frame, camera,
        clock, tags)``, with ``clock`` the parts' times [ms] and ``tags`` the faults
        of this step."""
        cfg = self.config
        t0 = time.perf_counter()
        camera, lam = self._view(h, threat)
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
        depth = wall_depth(camera, self.wall, IMAGE_SIZE) if cfg.region_ranges else None
        tags: list[str] = []
        record = self._delivered(h, (frame, camera, pixel, rho, lam, depth), tags)
        notes = StepNotes()
        clock = {"detect_ms": 0.0, "wait_ms": 0.0, "finish_ms": 0.0, "thread_ms": 0.0}
        seen_camera, seen_lam, seen_depth = camera, lam, None
        ellipses: list | Callable[[], list] = []
        if record is None:
            notes.reason = "no frame (" + ", ".join(tags) + "): the filter predicts"
        else:
            _, seen_camera, pixel, rho, seen_lam, seen_depth = record
            ellipses = self._detector(record, clock, tags)
        t_filter = time.perf_counter()
        flt = h.filter
        if record is not None and pixel is not None:
            self._update_filter(h, seen_camera, pixel, rho, notes, tags)
        else:
            if record is not None:
                notes.reason = "the threat is behind the camera: no measurement"
            if flt.initialised:
                flt.predict(cfg.dt)
        t_end = time.perf_counter()
        obs = Observation(
            self.k * cfg.dt,
            h.p.copy(),
            h.v.copy(),
            seen_camera,
            # The frame the record holds: a delayed one with its own camera.
            (lambda job=record[0]: frames_of(job, clock)[1]) if record is not None else None,
            ellipses,
            flt.position,
            flt.velocity,
            flt.P[0:3, 0:3].copy(),
            float(seen_lam) if seen_lam > 0 else self.wall.distance,
            cfg.dt,
            notes,
            (lambda horizon, f=flt: f.predicted(horizon)[1]) if flt.initialised else None,
            seen_depth,
            cfg.threat_radius,
        )
        clock["render_ms"] = 1e3 * (t_detect - t0)  # and the render's own, once done
        clock["measure_ms"] = 1e3 * (t_filter - t_detect)
        clock["filter_ms"] = 1e3 * (t_end - t_filter)
        return obs, frame, camera, clock, tags

    def _view(self, h: _Host, threat):
        """``(camera, λ)``: host ``h``'s gimballed camera turned to the filter's
        estimate (the true threat before it has one), and the wall's depth along its
        axis [m] (0 when the wall is behind it)."""
        aim = h.filter.position if h.filter.initialised else threat
        point_at = getattr(h.vehicle, "point_at", None)
        if point_at is not None:  # a real gimbal (the simulated one is the camera below)
            point_at(aim)
        try:
            camera = camera_at(h.p, aim)
        except ValueError:  # the threat straight above or below: keep the last view
            camera = camera_at(h.p, threat + np.array([1e-3, 0.0, 0.0]))
        R2 = camera.R[2][2]
        lam = (self.wall.distance - camera.position[2]) / R2 if R2 > 0 else 0.0
        return camera, lam

    def _delivered(self, h: _Host, record, tags):
        """The record the pipeline sees this step under the delay and drop faults
        (None: no frame), with the faults appended to ``tags``."""
        faults = self.faults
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
        return record

    def _detector(self, record, clock, tags):
        """The function that detects the record's frame when the policy first reads
        its regions (its time is the step's ``detect_ms``; the wait for the frame, if
        it is still rendering, its ``wait_ms``)."""
        cfg, faults = self.config, self.faults
        job, _, pixel, rho, _, _ = record

        def detect() -> list:
            seen = frames_of(job, clock)[1]
            t = time.perf_counter()
            radius_px = 0.0 if rho is None else FOCAL_PX * cfg.threat_radius / max(rho, 1e-3)
            found = detect_regions(seen, cfg, pixel, radius_px)
            if faults.miss and found:
                kept = [e for e in found if self.miss_rng.uniform() >= faults.miss]
                if len(kept) < len(found):
                    tags.append(f"miss={len(found) - len(kept)}")
                    self.counts["miss"] += len(found) - len(kept)
                found = kept
            clock["detect_ms"] += 1e3 * (time.perf_counter() - t)
            return found

        return detect

    def _update_filter(self, h: _Host, camera, pixel, rho, notes, tags) -> None:
        """Predict and update host ``h``'s filter with this step's measurement
        (an outlier under that fault); the gate's refusals are noted, and after
        :data:`REACQUIRE` in a row the filter starts again from the measurement."""
        cfg, faults, flt = self.config, self.faults, h.filter
        z, R = measurement_from_pixel(camera, pixel, max(rho, 1e-3), 0.5, 0.5)
        if faults.outlier and self.fault_rng.uniform() < faults.outlier:
            z = z + faults.outlier_jump(self.fault_rng, R)
            tags.append("outlier")
            self.counts["outlier"] += 1
        if flt.initialised:
            flt.predict(cfg.dt)
        update = flt.update(z, R)
        if update.accepted:
            h.refused = 0
            return
        self.counts["rejected"] += 1
        h.refused += 1
        notes.reason = "measurement rejected by the gate: the filter predicts"
        if h.refused >= REACQUIRE:
            # The estimate has drifted off the threat (the gate now refuses good
            # measurements too): start again from this measurement.
            flt.initialised = False
            flt.update(z, R)
            h.refused = 0
            self.counts["reacquired"] += 1
            notes.reason = f"re-acquired: {REACQUIRE} measurements in a row refused by the gate"

    def observe(self) -> list:
        """Every host's :class:`~conic_planner.sim.observation.Observation` of this step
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
        accels, plan_ms = self._accelerations(observations, actions, sensed)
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
            clean, noisy = frames_of(frame, clock)  # (the step waits for its frame)
            rows.append(self._measure(h, obs, noisy, clean, camera, threat, accels[i], tags))
            rows[-1].update(step_times(clock, plan_ms[i]))
        row = self._row(threat, rows)
        self.log.append(row)
        if self.keep_frames:
            plan = getattr(self.hosts[0].policy, "plan", None)
            obs0 = observations[0]
            frame0 = frames_of(sensed[0][1], sensed[0][3])[1]
            self.frames.append((frame0, obs0.ellipses, getattr(plan, "index", None)))
        # The hosts (their vehicles follow the MPC's first step), then the threat.
        for i, h in enumerate(self.hosts):
            h.vehicle.command(first_step(h.p, h.v, accels[i], cfg.dt, cfg.max_speed))
            h.vehicle.advance(cfg.dt)
        self.motion.step(cfg.dt, hosts=[h.p for h in self.hosts], wall=self.wall)
        self.k += 1
        self._sensed = None
        return row

    def _accelerations(self, observations, actions, sensed):
        """``(accelerations, plan_ms)``: each host's command [m/s²] from the agent's
        ``actions``, the team or its policy (braking, logged, where one fails), and
        each policy's time [ms] less the detection its reads of the regions ran."""
        cfg = self.config
        clocks = [c for _, _, _, c, _ in sensed]
        detected_before = sum(reading_ms(c) for c in clocks)
        t_plan = time.perf_counter()
        plan_ms, accels = [], []
        team_accels = None
        if self.team is not None and not actions:
            try:
                team_accels = list(self.team.act_all(observations))
            except Exception as exn:  # a failed step is logged, and the loop goes on
                for obs in observations:
                    obs.notes.reason = f"team failed ({type(exn).__name__}: {exn}): hovering"
        for i, h in enumerate(self.hosts):
            t_i = time.perf_counter()
            detected_i = reading_ms(clocks[i])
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
                obs.notes.reason = f"policy failed ({type(exn).__name__}: {exn}): hovering"
                a = -h.v / cfg.dt
            accels.append(a)
            # The policy's time, less the detection its first read of the regions ran
            # (and the wait for that frame, and its finish).
            detecting = reading_ms(clocks[i]) - detected_i
            plan_ms.append(1e3 * (time.perf_counter() - t_i) - detecting)
        if team_accels is not None:  # the team's planning, shared out evenly
            detecting = sum(reading_ms(c) for c in clocks) - detected_before
            share = (1e3 * (time.perf_counter() - t_plan) - detecting) / len(self.hosts)
            plan_ms = [share] * len(self.hosts)
        return accels, plan_ms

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
            contrast = threat_contrast(camera, threat, cfg.threat_radius, clean, centre, radius_px)
            for kp in self.detector.detect(frame):
                if math.hypot(kp.pt[0] - centre[0], kp.pt[1] - centre[1]) <= 2.0:
                    detected = True
                    break
        notes = obs.notes
        now = self.k * cfg.dt
        if notes.switched:
            h.switched_at = now
        range_m = float(np.linalg.norm(h.p - threat))
        cause = bad_cause(good, ";".join(tags), notes, now - h.switched_at, range_m)
        return {
            "cause": cause,
            "p": h.p.copy(),
            "v": h.v.copy(),
            "a": np.array(a),
            "good": int(good),
            "contrast": contrast,
            "detected": int(detected),
            "ellipses": len(obs.ellipses) if obs.detected else None,
            "planned": int(notes.planned),
            "region": notes.region,
            "faults": ";".join(tags),
            "reason": notes.reason,
            "no_cone": notes.plan_status == "no_usable_cone",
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
                "cause": r["cause"],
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
                f"cause{i}": r["cause"],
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
        metrics = compute_metrics(self.config, self.log, self.counts)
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
