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

__all__ = [
    "as_times",
    "background_point",
    "cone_reference",
    "held_reference",
    "newer_estimate",
    "transit_reference",
]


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


def transit_reference(x_ell, v, threat, velocity, t, host, speed, standoff=0.0):
    """The line-of-sight transit to ``r = X̂t + v (x_ell − X̂t)`` (n, 3 each), or None
    where it does not apply.

    The host keeps the threat in front of the plan's background point on its way:
    the reference lies on the line of sight ``X̂t(t) + w (x_ell − X̂t(t))``, its
    coordinate ``w`` starting at the host's own (the projection of ``host`` [m] on
    the line at t = 0) and moving to the plan's ``v`` at ``speed`` [m/s] along the
    line, ``w(t) = w_h + sign(v − w_h) min(|v − w_h|, speed·t/‖x_ell − X̂t‖)``, with
    ``ṙ = (1 − w) vt + ẇ (x_ell − X̂t)``. None (follow :func:`held_reference`) when
    the host is not behind the threat by ``standoff`` [m] (the line would pass
    through the threat).
    """
    d0 = x_ell - threat
    length = float(np.sqrt(d0 @ d0))
    if not length > 0.0:
        return None
    w_h = float((host - threat) @ d0) / (length * length)
    if w_h * length > -standoff:
        return None
    step = speed / length
    gap = v - w_h
    reach = np.minimum(abs(gap), step * t)
    w = w_h + np.sign(gap) * reach
    moving = reach < abs(gap)
    apex = threat[None, :] + t[:, None] * velocity[None, :]
    d = x_ell[None, :] - apex
    pos = apex + w[:, None] * d
    rate = np.where(moving, np.sign(gap) * step, 0.0)
    vel = (1.0 - w)[:, None] * velocity[None, :] + rate[:, None] * d
    return pos, vel
