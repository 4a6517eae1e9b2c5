"""How a cone policy judges the bright regions of a frame against its plan: whether
the region flown to is still the one a plan names, hidden by the threat, or still
bright where the plan aims, and how long until a plan's region is behind the
threat. Each function takes the step's
:class:`~conic_planner.sim.observation.Observation` (its camera, frame and the filter's
estimate)."""

from __future__ import annotations

import numpy as np

from conic_planner.geometry.cone import ConeGeometry

__all__ = [
    "OCCLUSION_MARGIN",
    "SAME_REGION",
    "apparent_radius",
    "occluded",
    "region_point",
    "same_region",
    "still_bright",
    "time_to_view",
]

#: How far from a region's world ellipse a background point may lie and still be
#: that region's, in units of the ellipse (``‖M⁺(P − p0)‖``, 1 on the rim): a
#: small region's detected ellipse moves and changes size between frames by
#: about its own size.
SAME_REGION = 1.5

#: How far beyond the threat's disc [px] a held region's point may lie and still
#: count as hidden by it (:func:`occluded`): the fill's margin (3σ of the measured
#: pixel's noise) and as much again for the region's own extent.
OCCLUSION_MARGIN = 3.0


def apparent_radius(obs) -> float:
    """The threat's radius in the image [px], ``f·r/ρ`` (r its known radius, ρ the
    estimated range from the host); 0 when the radius is unknown or there is no
    camera."""
    cam = obs.camera
    if cam is None or obs.threat_radius <= 0.0:
        return 0.0
    rho = float(np.linalg.norm(obs.threat_position - obs.host_position))
    return cam.f * min(cam.sx, cam.sy) * obs.threat_radius / max(rho, 1e-3)


def region_point(plan):
    """The background point [m] a plan holds the threat in front of: a
    :class:`~conic_planner.ConePlan`'s own (eq. (7)'s X_ell(u*)), a
    :class:`~conic_planner.HorizonPlan`'s region centre p0 at its last step."""
    if hasattr(plan, "background_point"):
        return plan.background_point
    return plan.cones[-1].center


def same_region(plan, point) -> bool:
    """Whether the background ``point`` [m] belongs to ``plan``'s region (a
    :class:`~conic_planner.ConePlan`'s, or a :class:`~conic_planner.HorizonPlan`'s
    at its last step): within
    :data:`SAME_REGION` of its world ellipse (``‖M⁺(point − p0)‖``, eq. (7)'s u of
    that point)."""
    cone = plan.cone if hasattr(plan, "cone") else plan.cones[-1]
    u = ConeGeometry.of(cone).pinv @ (np.asarray(point, float) - cone.center)
    return float(np.linalg.norm(u)) <= SAME_REGION


def occluded(point, obs) -> bool:
    """Whether the background ``point`` [m] lies behind the threat's disc in this
    frame (its image within :func:`apparent_radius` plus :data:`OCCLUSION_MARGIN`
    of the estimate's image): a region smaller than the threat's image, held in
    front of, is hidden by the threat and cannot be detected
    (:func:`~conic_planner.sim.frames.fill_threat` recovers regions down to about
    twice the disc's radius)."""
    radius_px = apparent_radius(obs)
    if radius_px <= 0.0:
        return False
    try:
        seen, threat = obs.camera.project(np.vstack([point, obs.threat_position]))
    except ValueError:  # behind the camera: not in this frame
        return False
    return float(np.linalg.norm(seen - threat)) <= radius_px + OCCLUSION_MARGIN


def still_bright(point, obs, threshold: float) -> bool:
    """Whether the background ``point`` [m] is still bright in this frame: the 3 × 3
    pixels around its image average at least ``threshold`` [gray levels]. The
    region is there though no detected ellipse holds the point (a large irregular
    region's inscribed ellipse jumps within it from frame to frame)."""
    cam, frame = obs.camera, obs.frame
    if cam is None or frame is None:
        return False
    try:
        x, y = cam.project(point)
    except ValueError:  # behind the camera: not in this frame
        return False
    i, j = round(float(x)), round(float(y))
    H, W = frame.shape[:2]
    if not (1 <= i < W - 1 and 1 <= j < H - 1):
        return False
    return float(frame[j - 1 : j + 2, i - 1 : i + 2].mean()) >= threshold


def time_to_view(plan, obs, max_speed: float, line_of_sight: bool = True) -> float:
    """How long [s] the host needs at its per-axis speed limit ``max_speed`` [m/s]
    before ``plan``'s region is behind the threat. With the line-of-sight transit
    it is the host's distance from the plan's line of sight (through the latest
    estimate X̂t and the plan's background point), which the transit closes first;
    flown straight, its distance to the planned position (``max|X − Xh|`` per axis)."""
    host = obs.host_position
    if not line_of_sight:
        return float(np.max(np.abs(plan.position - host))) / max_speed
    p = obs.threat_position
    d = plan.background_point - p
    w = host - p
    off = w - (w @ d) / (d @ d) * d
    return float(np.max(np.abs(off))) / max_speed
