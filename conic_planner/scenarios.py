"""Seeded random planning scenarios, shared by the tests, the benchmarks and users.

Every function takes a :class:`numpy.random.Generator`: the same seed gives the
same scenario, never the global random state. The scenarios are the paper's
geometry with everything randomised: a camera of random pose and intrinsics, an
ellipse in its 256 × 256 image, a threat in view at 2–15 % of λ, threat motion,
and a host near the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ._validation import as_generator, as_in_range, as_int, as_vector
from .camera import Camera
from .ellipse import Ellipse
from .exceptions import InputError

__all__ = [
    "Scenario",
    "host_past_threat",
    "random_camera",
    "random_ellipse",
    "random_rotation",
    "random_scenario",
]


@dataclass(frozen=True)
class Scenario:
    """One planning problem: the arguments of :meth:`conic_planner.Planner.plan`.

    Attributes:
        camera: The camera (random pose and intrinsics).
        background_range: λ [m].
        ellipses: Pixel ellipses in the camera's image.
        host: Host position ``Xh`` [m].
        threat: Threat position ``Xt`` [m], in view, in front of the background.
        threat_velocity: ``vt`` [m/s].
        dt: ΔT [s]; the predicted threat stays at least half its depth in front of
            the camera.
    """

    camera: Camera
    background_range: float
    ellipses: tuple[Ellipse, ...]
    host: NDArray[np.float64]
    threat: NDArray[np.float64]
    threat_velocity: NDArray[np.float64]
    dt: float

    @property
    def ellipse(self) -> Ellipse:
        """The first ellipse."""
        return self.ellipses[0]

    @property
    def apex(self) -> NDArray[np.float64]:
        """The predicted threat ``X̂t = Xt + ΔT vt`` [m]."""
        return self.threat + self.dt * self.threat_velocity

    def plan_args(self) -> tuple:
        """``(ellipses, host, threat, threat_velocity, dt)`` for ``Planner.plan``."""
        return (self.ellipses, self.host, self.threat, self.threat_velocity, self.dt)

    def with_host(self, host) -> Scenario:
        """The same scenario with another host position [m]."""
        return replace(self, host=as_vector("host", host))


def _rng(rng) -> np.random.Generator:
    return as_generator("rng", rng)


def random_rotation(rng: np.random.Generator) -> NDArray[np.float64]:
    """A rotation matrix drawn uniformly (Haar) from SO(3): a normalised Gaussian
    quaternion."""
    rng = _rng(rng)
    w, x, y, z = (q := rng.normal(size=4)) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_camera(rng: np.random.Generator) -> Camera:
    """A camera of random intrinsics (f·sx, f·sy of 15–160 px, some skew) and pose
    (uniform rotation, position within 50 m of the origin), for 256² images."""
    rng = _rng(rng)
    f = rng.uniform(0.5, 2.0)
    sx = rng.uniform(30.0, 80.0)
    sy = rng.uniform(30.0, 80.0)
    return Camera(
        f=f,
        sx=sx,
        sy=sy,
        ox=rng.uniform(100.0, 160.0),
        oy=rng.uniform(90.0, 170.0),
        skew=rng.uniform(-0.1, 0.1) * sx,
        R=random_rotation(rng),
        position=rng.uniform(-50.0, 50.0, 3),
    )


def random_ellipse(rng: np.random.Generator, size: int = 256) -> Ellipse:
    """An ellipse in a ``size``² image: semi-axes 8–60 px (for 256²), any angle,
    intensity 100–255."""
    rng = _rng(rng)
    k = as_int("size", size, 16) / 256.0
    return Ellipse(
        xc=rng.uniform(20, 236) * k,
        yc=rng.uniform(20, 236) * k,
        a=rng.uniform(8, 60) * k,
        b=rng.uniform(8, 60) * k,
        gamma_deg=rng.uniform(-90, 90),
        intensity=rng.uniform(100, 255),
    )


def random_scenario(
    rng: np.random.Generator, velocity_scale: float = 5.0, n_ellipses: int = 1
) -> Scenario:
    """A random non-identity camera, ``n_ellipses`` ellipses in its image, a threat
    in view and a host within a few metres of the camera.

    Args:
        rng: The random generator (seed it for a reproducible scenario).
        velocity_scale: Standard deviation of each threat velocity component [m/s].
        n_ellipses: How many ellipses.
    """
    rng = _rng(rng)
    velocity_scale = as_in_range("velocity_scale", velocity_scale, 0.0, 1e4, InputError, " m/s")
    n_ellipses = as_int("n_ellipses", n_ellipses, 1)
    cam = random_camera(rng)
    lam = rng.uniform(300.0, 2000.0)
    # Threat at a random pixel near the principal point, at 2–15 % of λ.
    depth = rng.uniform(0.02, 0.15) * lam
    px_t = np.array([cam.ox, cam.oy]) + rng.uniform(-20, 20, 2)
    threat = cam.backproject(px_t, depth)
    velocity = rng.normal(0.0, velocity_scale, 3)
    dt = rng.uniform(0.0, 1.5)
    # Keep the predicted threat in front of the camera (at least half its depth).
    closing = -float(cam.optical_axis @ velocity)
    if closing * dt > 0.5 * depth:
        dt = 0.5 * depth / closing
    ellipses = tuple(random_ellipse(rng) for _ in range(n_ellipses))
    host = cam.position + rng.normal(0.0, 5.0, 3)
    return Scenario(cam, lam, ellipses, host, threat, velocity, float(dt))


def host_past_threat(scenario: Scenario, rng: np.random.Generator) -> Scenario:
    """The scenario with the host moved past the predicted threat: deeper along the
    optical axis than ``X̂t`` (0–90 % of the way to the background), or onto it."""
    if not isinstance(scenario, Scenario):
        raise InputError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    rng = _rng(rng)
    cam, apex = scenario.camera, scenario.apex
    depth_apex = float(cam.optical_axis @ (apex - cam.position))
    gap = scenario.background_range - depth_apex
    if rng.uniform() < 0.1:
        return scenario.with_host(apex)
    offset = rng.normal(0.0, 0.1 * gap, 3)
    offset += (rng.uniform(0.0, 0.9) * gap - cam.optical_axis @ offset) * cam.optical_axis
    return scenario.with_host(apex + offset)
