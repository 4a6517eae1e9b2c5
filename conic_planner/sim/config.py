"""A closed-loop run's configuration: :class:`SimConfig`, validated once into the
typed values the loop uses, and the simulated camera it flies."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from conic_planner.exceptions import InputError
from conic_planner.model.costs import Weights
from conic_planner.model.flight import FlightCost
from conic_planner.model.options import ROBUSTNESS
from conic_planner.planning.planner import DEFAULT_MIN_STANDOFF
from conic_planner.sim.faults import Faults
from conic_planner.sim.policies import (
    ANCHORS,
    MAX_COVARIANCE_HORIZON,
    MAX_TRANSIT_WEIGHT,
    SWITCH_COST,
    TRANSIT_WEIGHT,
    TRANSITS,
)
from conic_planner.sim.world import MOTIONS, PRESETS, Background, preset
from conic_planner.tracking.estimation import ThreatFilter
from conic_planner.validation import (
    MAX_ACCEL,
    MAX_COORDINATE,
    MAX_DT,
    MAX_HOST_SPEED,
    MAX_SPEED,
    MIN_DT,
    as_bool,
    as_choice,
    as_in_range,
    as_int,
    as_positive,
    as_vector,
)

__all__ = [
    "FOCAL_PX",
    "IMAGE_SIZE",
    "MAX_HOSTS",
    "MAX_REGIONS",
    "MAX_STEPS",
    "MAX_THREAT_RADIUS",
    "POLICIES",
    "SimConfig",
    "cone_options",
    "host_filter",
]

#: Most steps of one run: the log keeps a row of about 1 kB per step in memory
#: (10⁵ steps ≈ 100 MB; 10⁴ s at the default 0.1 s step).
MAX_STEPS = 100_000
#: Most hosts of one run (the team's region assignment enumerates them).
MAX_HOSTS = 8
#: Largest threat radius [m]: the threat is a small target against the background.
MAX_THREAT_RADIUS = 100.0


#: The simulated camera's focal length in pixels and image size: a 256² frame
#: with a 65° field of view. The presets are sized to it.
FOCAL_PX = 200.0


IMAGE_SIZE = (256, 256)

#: The most regions a frame gives the planner (the nearest the threat's image,
#: :func:`~conic_planner.sim.frames.nearest_regions`).
MAX_REGIONS = 8

#: The loop's smallest bright region [pixels²]. A lit window drawn 2 × 3 px
#: (6 px²) shows 2–6 pixels above the threshold once rendered with its
#: anti-aliased rim and noise (two thirds of them under 6), and on a drawn
#: facade of such windows (held out, seeds 1–5) ``cone`` held 0.29 against 0.98
#: at 3 px². The loop's sensor noise (σ = 4 levels) makes no three neighbours
#: pass on dark sky. (:func:`~conic_planner.detect_ellipses`' own default,
#: 25 px², is for frames looked at one at a time.)
LOOP_MIN_AREA = 3.0


#: The policies a :class:`SimConfig` names.
POLICIES = ("hover", "follow", "cone", "cone-horizon", "team")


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
        min_area: The smallest bright region detection keeps [pixels²] (default
            :data:`LOOP_MIN_AREA`).
        min_standoff: σ [m] the host keeps from the predicted threat (the cone
            policies plan with σ + their 2 m tracking margin).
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
            region (docs, "The closed loop").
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
        transit: How the ``cone`` policy flies to a far plan: ``"line_of_sight"``
            (default) keeps the threat in front of the plan's region on the way,
            ``"straight"`` flies straight to the planned position
            (:class:`~conic_planner.sim.ConePolicy`).
        transit_weight: The ``cone`` policy's price of a second of transit when it
            chooses between regions [J/s] (:meth:`ConePolicy.choose
            <conic_planner.sim.ConePolicy.choose>`; default
            :data:`~conic_planner.sim.policies.TRANSIT_WEIGHT`).
        switch_cost: The share of its cost (J and the transit's price) the region
            flown to is discounted by in that choice, in [0, 1] (default
            :data:`~conic_planner.sim.policies.SWITCH_COST`). ``team`` assigns the
            regions by its own rule and takes neither.
        covariance_horizon: How far ahead [s] the cone policies' robust cones take
            the filter's covariance; None for the policy's default
            (:meth:`ConePolicy.covariance_ahead
            <conic_planner.sim.ConePolicy.covariance_ahead>`).
        faults: Injected faults (:class:`~conic_planner.sim.faults.Faults`, a dict
            of rates or the CLI's text ``"drop=0.2,outlier=0.05,delay=2,miss=0.1"``);
            None for none.

    ``policy`` may also be ``team`` (:class:`~conic_planner.sim.team.TeamPolicy`:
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
    min_area: float = LOOP_MIN_AREA
    min_standoff: float = DEFAULT_MIN_STANDOFF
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
    transit: str = "line_of_sight"
    transit_weight: float = TRANSIT_WEIGHT
    switch_cost: float = SWITCH_COST
    covariance_horizon: float | None = None

    def validated(self) -> SimConfig:
        """This config with every field checked against its one range and converted
        to the types the loop uses (tuples of floats, :class:`~conic_planner.Weights`,
        :class:`~conic_planner.FlightCost`, :class:`~conic_planner.sim.faults.Faults`).

        An :class:`~conic_planner.InputError` names the field that is wrong; nothing
        downstream checks or converts the config again.
        """
        if self.background is None and self.scenario is None:
            raise InputError("config: give a scenario (a preset name) or a background")
        if self.background is not None and not isinstance(self.background, Background):
            raise InputError("config.background must be a conic_planner.sim.Background")
        if self.background is None:
            as_choice("config.scenario", self.scenario, PRESETS)
        as_choice("config.motion", self.motion, MOTIONS)
        as_choice("config.policy", self.policy, POLICIES)
        host = as_vector("config.host", self.host, 3, InputError, MAX_COORDINATE)
        threat = as_vector("config.threat", self.threat, 3, InputError, MAX_COORDINATE)
        velocity = as_vector(
            "config.threat_velocity", self.threat_velocity, 3, InputError, MAX_SPEED
        )
        radius = as_in_range(
            "config.threat_radius", self.threat_radius, 1e-3, MAX_THREAT_RADIUS, unit=" m"
        )
        gap = float(((host - threat) ** 2).sum() ** 0.5)
        if gap <= radius:
            raise InputError(
                f"config.host must lie outside the threat (a sphere of radius {radius:g} m "
                f"at {tuple(threat.tolist())}), got a host {gap:.3g} m from its centre"
            )
        standoff = as_in_range(
            "config.min_standoff", self.min_standoff, 0.0, MAX_COORDINATE, unit=" m"
        )
        faults = Faults.coerce(self.faults)
        checked = {
            "host": tuple(host.tolist()),
            "threat": tuple(threat.tolist()),
            "threat_velocity": tuple(velocity.tolist()),
            "threat_radius": radius,
            "max_speed": as_positive(
                "config.max_speed", self.max_speed, InputError, MAX_HOST_SPEED
            ),
            "max_accel": as_positive("config.max_accel", self.max_accel, InputError, MAX_ACCEL),
            "dt": as_in_range("config.dt", self.dt, MIN_DT, MAX_DT, unit=" s"),
            "steps": as_int("config.steps", self.steps, 1),
            "seed": as_int("config.seed", self.seed, 0),
            "weights": Weights.coerce(self.weights),
            "noise": as_in_range("config.noise", self.noise, 0.0, 255.0),
            "replan_every": as_int("config.replan_every", self.replan_every, 1),
            "threshold": as_in_range("config.threshold", self.threshold, 0.0, 255.0),
            "min_area": as_in_range(
                "config.min_area", self.min_area, 0.0, IMAGE_SIZE[0] * IMAGE_SIZE[1], unit=" px²"
            ),
            "min_standoff": standoff,
            "robustness": as_choice("config.robustness", self.robustness, ROBUSTNESS),
            "flight_cost": FlightCost.coerce(self.flight_cost),
            "robust_cones": as_bool("config.robust_cones", self.robust_cones),
            "confidence": as_in_range("config.confidence", self.confidence, 1e-6, 1.0 - 1e-6),
            "mask_threat": as_bool("config.mask_threat", self.mask_threat),
            "hosts": as_int("config.hosts", self.hosts, 1),
            "separation": as_in_range("config.separation", self.separation, 0.0, 1e4, unit=" m"),
            "faults": faults,
            **self._cone_fields(),
        }
        if checked["steps"] > MAX_STEPS:
            raise InputError(
                f"config.steps must be at most {MAX_STEPS:,}, got {checked['steps']:,}"
            )
        if checked["hosts"] > MAX_HOSTS:
            raise InputError(f"config.hosts must be at most {MAX_HOSTS}, got {checked['hosts']}")
        return replace(self, **checked)

    def _cone_fields(self) -> dict:
        """The cone policies' own fields, checked (for :meth:`validated`)."""
        horizon = self.covariance_horizon
        return {
            "region_ranges": as_bool("config.region_ranges", self.region_ranges),
            "anchor": as_choice("config.anchor", self.anchor, ANCHORS),
            "transit": as_choice("config.transit", self.transit, TRANSITS),
            "transit_weight": as_in_range(
                "config.transit_weight", self.transit_weight, 0.0, MAX_TRANSIT_WEIGHT, unit=" J/s"
            ),
            "switch_cost": as_in_range("config.switch_cost", self.switch_cost, 0.0, 1.0),
            "covariance_horizon": None
            if horizon is None
            else as_in_range(
                "config.covariance_horizon", horizon, 0.0, MAX_COVARIANCE_HORIZON, unit=" s"
            ),
        }

    def wall(self) -> Background:
        """The wall of this run."""
        if self.background is not None:
            return self.background
        return preset(self.scenario, self.seed, focal_px=FOCAL_PX)


def cone_options(cfg: SimConfig, chooses: bool = True) -> dict:
    """The :class:`~conic_planner.sim.policies.ConePolicy` options of ``cfg``: with
    ``chooses`` those of a cone policy, with its choice between regions
    (``transit_weight``, ``switch_cost``); without, those of a team's members,
    whose regions the team assigns (:class:`~conic_planner.sim.team.TeamPolicy`,
    with a ``switch_cost`` of its own)."""
    options = {
        "weights": cfg.weights,
        "replan_every": cfg.replan_every,
        "min_standoff": cfg.min_standoff,
        "robustness": cfg.robustness,
        "flight_cost": cfg.flight_cost,
        "confidence": cfg.confidence if cfg.robust_cones else None,
        "region_ranges": cfg.region_ranges,
        "anchor": cfg.anchor,
        "transit": cfg.transit,
        "threshold": cfg.threshold,
        "covariance_horizon": cfg.covariance_horizon,
    }
    if chooses:
        options.update(transit_weight=cfg.transit_weight, switch_cost=cfg.switch_cost)
    return options


def host_filter() -> ThreatFilter:
    """A host's threat filter. σa = 3 m/s² lets it follow a turning threat (weave
    motion peaks at about 6 m/s²); a smaller σa lags a turn until the cones point
    away."""
    return ThreatFilter(accel_std=3.0, measurement_std=1.0, initial_velocity_std=5.0, gate=0.9999)
