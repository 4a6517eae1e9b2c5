"""The closed loop (issue #9, in progress): a textured background wall, a black
spherical threat with seeded motion models, the camera's rendered view, the
policies (hover, follow, cone, cone-horizon) and :func:`simulate`.

``conic_planner.sim`` is not imported by ``import conic_planner``.
"""

from .loop import LOG_COLUMNS, Metrics, SimConfig, SimResult, simulate
from .policies import ConePolicy, FollowPolicy, HoverPolicy, Observation, make_policy
from .render import render, sphere_conic, sphere_coverage, wall_homography
from .sweep import expand, run_one, sweep
from .world import MOTIONS, PRESETS, Background, ThreatMotion, make_motion, preset

__all__ = [
    "LOG_COLUMNS",
    "MOTIONS",
    "PRESETS",
    "Background",
    "ConePolicy",
    "FollowPolicy",
    "HoverPolicy",
    "Metrics",
    "Observation",
    "SimConfig",
    "SimResult",
    "ThreatMotion",
    "expand",
    "make_motion",
    "make_policy",
    "preset",
    "render",
    "run_one",
    "simulate",
    "sphere_conic",
    "sphere_coverage",
    "sweep",
    "wall_homography",
]
