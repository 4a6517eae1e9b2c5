"""Scalar kernels of the planner's hot path (internal).

Each call of :meth:`conic_planner.Planner.plan` works on 3-vectors and 2x3
matrices per cone, where NumPy's per-call cost would exceed the arithmetic; these
functions do that arithmetic on plain floats. Their inputs are trusted: the
public functions that call them (:meth:`Planner.plan`, :func:`cost_terms`,
:func:`transverse_speed`) have validated them. The cost terms' scalar evaluation is
:func:`conic_planner.model.costs.cost_term_values`; the cone SOCP's data,
:func:`conic_planner.socp.rows.cone_problem_data`.
"""

from __future__ import annotations

import math

__all__ = [
    "axis_parameter",
    "cross_speed",
    "dot3",
    "norm3",
    "soc_margin",
]


def dot3(u, v) -> float:
    """``uᵀv`` of two 3-vectors (sequences of floats)."""
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def norm3(v) -> float:
    """``‖v‖`` of a 3-vector (a sequence of floats), summed in NumPy's order."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def cross_speed(axis, velocity) -> float:
    """``‖axis × v‖ / ‖axis‖`` for trusted 3-vectors (tuples or arrays), in scalar
    arithmetic: :func:`transverse_speed` without its checks."""
    ax, ay, az = (float(c) for c in axis)
    vx, vy, vz = (float(c) for c in velocity)
    cx, cy, cz = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
    return math.sqrt(cx * cx + cy * cy + cz * cz) / math.sqrt(ax * ax + ay * ay + az * az)


def axis_parameter(d, Y, v_max: float) -> float:
    """The v of the point of the axis ray ``{X̂t + v d}`` nearest ``X̂t + Y``, at most
    ``v_max`` (§III.E; ``v_max = −σ/D`` keeps the stand-off)."""
    v = (d[0] * Y[0] + d[1] * Y[1] + d[2] * Y[2]) / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    return min(v_max, v)


def soc_margin(H, n, Y) -> float:
    """:meth:`EllipticCone.margin` of the offset ``Y`` from the apex: ``−nᵀY − ‖H Y‖``
    (``H`` as six floats, row-major)."""
    w0 = H[0] * Y[0] + H[1] * Y[1] + H[2] * Y[2]
    w1 = H[3] * Y[0] + H[4] * Y[1] + H[5] * Y[2]
    return -(n[0] * Y[0] + n[1] * Y[1] + n[2] * Y[2]) - math.sqrt(w0 * w0 + w1 * w1)
