"""The closed loop's world (issue #9, in progress): a textured background wall, a
black spherical threat with seeded motion models, and the camera's rendered view.

``conic_planner.sim`` is not imported by ``import conic_planner``.
"""

from .render import render, sphere_conic, sphere_coverage, wall_homography
from .world import MOTIONS, PRESETS, Background, ThreatMotion, make_motion, preset

__all__ = [
    "MOTIONS",
    "PRESETS",
    "Background",
    "ThreatMotion",
    "make_motion",
    "preset",
    "render",
    "sphere_conic",
    "sphere_coverage",
    "wall_homography",
]
