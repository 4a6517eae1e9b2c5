"""The closed loop: a textured background wall, a black spherical threat with
seeded motion models (evasive included), the camera's rendered view, the policies
(hover, follow, cone, cone-horizon, and team for several hosts), injected faults,
:func:`simulate` (and :class:`Loop`, one step at a time) and sweeps.

``conic_planner.sim`` is not imported by ``import conic_planner``.
"""

from conic_planner.sim.config import SimConfig
from conic_planner.sim.faults import Faults
from conic_planner.sim.loop import Loop, simulate
from conic_planner.sim.metrics import LOG_COLUMNS, Metrics, SimResult, log_columns
from conic_planner.sim.observation import Observation, StepNotes
from conic_planner.sim.policies import (
    ANCHORS,
    ConePolicy,
    FollowPolicy,
    HoverPolicy,
    make_policy,
)
from conic_planner.sim.render import (
    RenderJob,
    coverage_window,
    gaussian_noise,
    noise_seed,
    render,
    render_async,
    sensor_noise,
    sphere_conic,
    sphere_coverage,
    wall_homography,
)
from conic_planner.sim.sweep import expand, run_one, sweep
from conic_planner.sim.team import TeamPolicy
from conic_planner.sim.vehicle import DoubleIntegrator, Setpoint, Vehicle
from conic_planner.sim.world import MOTIONS, PRESETS, Background, ThreatMotion, make_motion, preset

__all__ = [
    "ANCHORS",
    "LOG_COLUMNS",
    "MOTIONS",
    "PRESETS",
    "Background",
    "ConePolicy",
    "DoubleIntegrator",
    "Faults",
    "FollowPolicy",
    "HoverPolicy",
    "Loop",
    "Metrics",
    "Observation",
    "RenderJob",
    "Setpoint",
    "SimConfig",
    "SimResult",
    "StepNotes",
    "TeamPolicy",
    "ThreatMotion",
    "TrackingEnv",
    "Vehicle",
    "coverage_window",
    "expand",
    "gaussian_noise",
    "log_columns",
    "make_motion",
    "make_policy",
    "noise_seed",
    "preset",
    "render",
    "render_async",
    "run_one",
    "sensor_noise",
    "simulate",
    "sphere_conic",
    "sphere_coverage",
    "sweep",
    "wall_homography",
]


def __getattr__(name: str):
    # TrackingEnv needs gymnasium (the optional extra "gym"): imported on first use.
    if name == "TrackingEnv":
        from conic_planner.sim.env import TrackingEnv

        return TrackingEnv
    raise AttributeError(f"module 'conic_planner.sim' has no attribute {name!r}")
