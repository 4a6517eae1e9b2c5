"""The ideal host of the closed-loop benchmark: what the loop could reach on a world.

It knows what the pipeline estimates: the threat's true position and velocity
every step, and the wall's texture. At the start it picks the bright point of the
wall that the threat is seen nearest to from the host's start, deepest inside its
region (a texel at least ``DEPTH`` texels from the region's edge), and then flies,
with the loop's own MPC and limits, to hold the threat in front of that point at
the start's range, along the line of sight (the loop's transit law). Its good
fraction after 3 s is the benchmark's measure of what a world allows: where it is
below 0.95 the threat cannot be held in front of bright background with the
host's limits, whatever the planner does.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from conic_planner import TrackingMPC
from conic_planner.planning.reference import held_reference, transit_reference
from conic_planner.sim import Loop, SimConfig

#: How far inside its bright region the ideal point lies [texels].
DEPTH = 2.0


def ideal_point(cfg: SimConfig, wall) -> np.ndarray:
    """The bright wall point [m] nearest to the threat's background point seen from
    the host's start, at least :data:`DEPTH` texels inside its region."""
    bright = (wall.texture >= cfg.threshold).astype(np.uint8)
    depth = cv2.distanceTransform(bright, cv2.DIST_L2, 5)
    js, is_ = np.nonzero(depth >= DEPTH)
    if len(js) == 0:
        js, is_ = np.nonzero(bright)
    M = wall.texture_to_world()
    points = (M @ np.vstack([is_, js, np.ones_like(is_)])).T
    seen = wall.hit(np.array(cfg.host, float), np.array(cfg.threat, float))[0]
    return points[np.argmin(np.linalg.norm(points - seen, axis=1))]


def ideal_good(cfg: SimConfig) -> float:
    """The ideal host's good fraction after 3 s on ``cfg``'s world and threat."""
    loop = Loop(replace(cfg, policy="hover"))
    cfg = loop.config
    x_b = ideal_point(cfg, loop.wall)
    rng_mpc = TrackingMPC(cfg.dt, 20, cfg.max_speed, cfg.max_accel)
    reach = float(np.linalg.norm(np.array(cfg.host) - np.array(cfg.threat)))
    times = cfg.dt * np.arange(1, 21)
    while not loop.done:
        loop.observe()
        p, v = loop.motion.position, loop.motion.velocity
        host = loop.hosts[0]
        w = -reach / float(np.linalg.norm(x_b - p))
        path = transit_reference(x_b, w, p, v, times, host.p, 0.8 * cfg.max_speed)
        if path is None:
            path = held_reference(x_b, w, p, v, times)
        plan = rng_mpc.solve(host.p, host.v, *path)
        a = plan.first_accel if plan.found else -host.v / cfg.dt
        loop.step({0: a})
    return loop.result().metrics.good_fraction_after(3)
