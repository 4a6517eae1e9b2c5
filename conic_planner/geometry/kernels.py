"""Scalar kernels of the planner's hot path (internal).

Each call of :meth:`conic_planner.Planner.plan` works on 3-vectors and 2x3
matrices per cone, where NumPy's per-call cost would exceed the arithmetic; these
functions do that arithmetic on plain floats. Their inputs are trusted: the
public functions that call them (:meth:`Planner.plan`, :func:`cost_terms`,
:func:`transverse_speed`) have validated them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from conic_planner.geometry.cone import ConeBatch
    from conic_planner.model.costs import References, Weights

__all__ = [
    "axis_parameter",
    "cone_problem_data",
    "cost_term_values",
    "cross_speed",
    "soc_margin",
]


def cross_speed(axis, velocity) -> float:
    """``‖axis × v‖ / ‖axis‖`` for trusted 3-vectors (tuples or arrays), in scalar
    arithmetic: :func:`transverse_speed` without its checks."""
    ax, ay, az = (float(c) for c in axis)
    vx, vy, vz = (float(c) for c in velocity)
    cx, cy, cz = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
    return math.sqrt(cx * cx + cy * cy + cz * cz) / math.sqrt(ax * ax + ay * ay + az * az)


def cost_term_values(
    X: tuple[float, float, float],
    host: tuple[float, float, float],
    threat: tuple[float, float, float],
    axial: float,
    equivalent_radius: float,
    intensity: float,
    background_range: float,
    transverse_speed: float,
    refs: References,
) -> tuple[float, float, float, float]:
    """The normalised terms of eq. (13) of position ``X`` in a cone with axial
    parameter ``axial`` (v of eq. (7), ≤ 0), ``√(ab)`` and intensity: (proximity,
    robustness, rate, visibility).

    The rate term is ``+inf`` outside its domain ``‖X − Xt‖ < λ`` (and 0
    wherever ``transverse_speed`` is 0). Inputs are trusted floats: this is the
    scalar evaluation behind :func:`cost_terms` and the planner's hot path.
    """
    dx, dy, dz = X[0] - host[0], X[1] - host[1], X[2] - host[2]
    proximity = math.sqrt(dx * dx + dy * dy + dz * dz) / refs.d_ref
    robustness = (refs.r_ref - abs(axial) * equivalent_radius) / refs.r_ref
    if transverse_speed == 0.0:
        rate = 0.0
    else:
        dx, dy, dz = X[0] - threat[0], X[1] - threat[1], X[2] - threat[2]
        gap = background_range - math.sqrt(dx * dx + dy * dy + dz * dz)
        rate = background_range / gap * transverse_speed / refs.v_ref if gap > 0 else math.inf
    return proximity, robustness, rate, (refs.I_ref - intensity) / refs.I_ref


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


def cone_problem_data(
    batch: ConeBatch,
    k: int,
    host: tuple[float, float, float],
    threat: tuple[float, float, float],
    transverse_speed: float,
    weights: Weights,
    refs: References,
    min_standoff: float,
    with_rate: bool,
    length: float | None = None,
) -> tuple[list[float], list[float], list[float], float, float, float]:
    """Clarabel's data for cone ``k`` of ``batch`` (the rows of
    :mod:`conic_planner.socp.solvers`): ``(q, A_data, b, L, scale,
    offset)``, with ``A_data`` the non-zeros of A in CSC order (the module
    docstring's rows), L the length of ``X = X̂t + L·Y``, ``scale`` what q was
    divided by and ``offset`` the model's constant ``w2 + w4 (I_ref − I)/I_ref``.

    Written in scalar arithmetic: the problem has at most 15 rows and 6 columns.
    Inputs are trusted (validated by the planner). ``length`` replaces
    ``‖Xh − X̂t‖`` in ``L = max(‖Xh − X̂t‖, σ, 10⁻³ D)``.
    """
    a0, a1, a2 = batch.apex
    n0, n1, n2 = batch.normal
    D = batch.plane_distance
    h00, h01, h02, h10, h11, h12 = batch.soc_rows[k]
    y0, y1, y2 = host[0] - a0, host[1] - a1, host[2] - a2
    if length is None:
        length = math.sqrt(y0 * y0 + y1 * y1 + y2 * y2)
    L = max(length, min_standoff, 1e-3 * D)
    inv = 1.0 / L
    g = weights.robustness * batch.equivalent_radii[k] * L / (refs.r_ref * D)
    q = [g * n0, g * n1, g * n2, weights.proximity / refs.d_ref * L]
    b = [-min_standoff * inv, 0.0, -y0 * inv, -y1 * inv, -y2 * inv, 0.0, 0.0, 0.0]
    if with_rate:
        kappa = L / batch.background_range
        A = [
            *(n0, -1.0, n0, -h00, -h10, -1.0),
            *(n1, -1.0, n1, -h01, -h11, -1.0),
            *(n2, -1.0, n2, -h02, -h12, -1.0),
            -1.0,
            *(-1.0, kappa, -kappa),
            *(-1.0, -1.0),
        ]
        b += [
            0.0,
            (a0 - threat[0]) * inv,
            (a1 - threat[1]) * inv,
            (a2 - threat[2]) * inv,
            1.0,
            2.0,
            -1.0,
        ]
        q += [0.0, weights.rate * transverse_speed / refs.v_ref]
    else:
        A = [
            *(n0, -1.0, n0, -h00, -h10),
            *(n1, -1.0, n1, -h01, -h11),
            *(n2, -1.0, n2, -h02, -h12),
            -1.0,
        ]
    scale = max(abs(v) for v in q) or 1.0  # 0: only w4, a feasibility problem
    q = [v / scale for v in q]
    offset = weights.robustness + weights.visibility * (
        (refs.I_ref - batch.intensities[k]) / refs.I_ref
    )
    return q, A, b, L, scale, offset
