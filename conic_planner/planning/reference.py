"""A plan as a moving reference: eq. (7)'s cone coordinates of a planned position,
held while the apex moves with the threat (the control law that keeps the plan's
perspective between re-plans, the paper's second objective).

Used by :meth:`~conic_planner.ConePlan.reference` and
:meth:`~conic_planner.HorizonPlan.reference`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.validation import MAX_COORDINATE, as_points, as_vector

__all__ = ["as_times", "background_point", "cone_reference", "held_reference", "newer_estimate"]


def as_times(times) -> NDArray[np.float64]:
    """``times`` [s] as a finite 1-D array ≥ 0, or :class:`InputError`."""

    if type(times) is np.ndarray and times.ndim == 1 and times.dtype.kind == "f":
        t = times.astype(float)  # the loop's case: one finite, non-negative check
        if np.isfinite(t).all() and not (t < 0).any():
            return t
    if isinstance(times, str | bytes) or times is None:
        raise InputError(f"times must be numbers of seconds ≥ 0, got {times!r}")
    try:
        arr = np.atleast_1d(np.asarray(times))
    except (TypeError, ValueError) as exn:
        raise InputError(f"times must be numbers of seconds ≥ 0, got {times!r}") from exn
    if arr.ndim != 1:
        raise InputError(f"times must be a number or a 1-D sequence, got shape {arr.shape}")
    t = as_points("times", arr[:, None], 1).ravel()
    if np.any(t < 0):
        raise InputError("times must be ≥ 0 s (measured from now)")
    return t


def newer_estimate(threat, threat_velocity):
    """``(threat, threat_velocity)`` validated (3-vectors [m], [m/s]) for a plan's
    ``reference`` to re-anchor on, or None when neither is given (the plan's own
    estimate); :class:`InputError` for one without the other."""

    if threat is None and threat_velocity is None:
        return None
    if threat is None or threat_velocity is None:
        raise InputError(
            "give both threat and threat_velocity (a newer estimate of the threat), "
            "or neither (the plan's own)"
        )
    return (
        as_vector("threat", threat, 3, InputError, MAX_COORDINATE),
        as_vector("threat_velocity", threat_velocity, 3, InputError, 1e4),
    )


def cone_reference(cone, position, threat, velocity, t):
    """Eq. (7)'s coordinates (u*, v*) of ``position`` in ``cone`` kept while the apex
    moves as ``Xt + t vt`` (:func:`held_reference`)."""
    return held_reference(*background_point(cone, position), threat, velocity, t)


def background_point(cone, position) -> tuple[NDArray[np.float64], float]:
    """``(X_ell(u*), v*)``: eq. (7)'s coordinates of ``position`` in ``cone``, with
    u* as the point of the background plane it puts behind the apex."""
    u, v = cone.coordinates(position)
    return cone.center + cone.directrix @ u, float(v)


def held_reference(x_ell, v, threat, velocity, t):
    """``r(t) = X̂t(t) + v (x_ell − X̂t(t))`` with ``X̂t(t) = threat + t velocity``, and
    ``ṙ = (1 − v) velocity`` (n, 3 each): the background point ``x_ell`` held
    behind a threat moving at constant velocity (trusted arrays)."""
    pos = threat[None, :] + t[:, None] * velocity[None, :]
    pos += v * (x_ell[None, :] - pos)
    vel = np.empty_like(pos)
    vel[:] = (1.0 - v) * velocity
    return pos, vel
