"""Exceptions raised by conic_planner.

Every error caused by bad input derives from :class:`InputError`, which is also a
:class:`ValueError`, so ``except ValueError`` keeps working for callers who do not
care about the package's own types. Solver failures are never raised: they are
reported in :attr:`conic_planner.ConePlan.status`.
"""

from __future__ import annotations

__all__ = [
    "CameraError",
    "ConicPlannerError",
    "EllipseError",
    "GeometryError",
    "ImageError",
    "InputError",
    "ModelError",
    "WeightsError",
]


class ConicPlannerError(Exception):
    """Base class of every exception raised by conic_planner."""


class InputError(ConicPlannerError, ValueError):
    """An argument is malformed: wrong shape, non-finite, or out of its domain.

    The message names the argument, what was received and what was expected.
    """


class CameraError(InputError):
    """Invalid pinhole-camera parameters of eq. (6) (intrinsics or pose)."""


class EllipseError(InputError):
    """Invalid pixel ellipse of eq. (4)."""


class WeightsError(InputError):
    """Invalid weights w1..w4 of eq. (8) or references of eq. (13)."""


class GeometryError(InputError):
    """Host, threat and background are not in the configuration §II assumes.

    For example a threat that is not strictly between the camera and the
    background plane, or a negative prediction step ΔT.
    """


class ImageError(InputError):
    """An image or score map that detection cannot use (empty, bad dtype, NaN, …)."""


class ModelError(ConicPlannerError):
    """The convex model failed its disciplined-convex (DCP/DPP) check.

    This signals a bug in conic_planner, not in the caller's input.
    """
