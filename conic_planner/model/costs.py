"""The four cost terms of §III.D, their normalisation (eq. (13)) and total (eq. (8)).

These are plain NumPy evaluations, used to report and verify a plan. The convex
model that minimises them is in :mod:`conic_planner.model.cvxpy_models`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from conic_planner.exceptions import InputError, WeightsError
from conic_planner.geometry.cone import EllipticCone
from conic_planner.geometry.kernels import cross_speed
from conic_planner.validation import MAX_COORDINATE, MAX_SPEED, as_positive, as_scalar, as_vector

__all__ = [
    "CostTerms",
    "References",
    "Weights",
    "cost_term_values",
    "cost_terms",
    "present_terms",
    "proximity_cost",
    "rate_cost",
    "rate_term_present",
    "robustness_cost",
    "total_of",
    "transverse_speed",
    "visibility_cost",
    "weighted_total",
]


class Weights(NamedTuple):
    """The weights ``w1..w4`` of eq. (8): proximity, robustness, rate, visibility.

    Each must be finite and ≥ 0, and at least one > 0. The paper uses
    ``0 ≤ wi ≤ 1`` with ``Σ wi = 1``; other sums are accepted and not rescaled.
    """

    proximity: float
    robustness: float
    rate: float
    visibility: float

    @classmethod
    def coerce(cls, weights: object) -> Weights:
        """Validate ``weights`` (a sequence of four numbers) and return a ``Weights``."""
        try:
            if isinstance(weights, str | bytes) or any(
                isinstance(w, str | bytes | bool) or w is None
                for w in weights  # type: ignore[attr-defined]
            ):
                raise TypeError("not numbers")
            values = [float(w) for w in weights]  # type: ignore[attr-defined]
        except (TypeError, ValueError) as exn:
            raise WeightsError(
                f"weights must be four numbers (w1, w2, w3, w4), got {weights!r}"
            ) from exn
        if len(values) != 4:
            raise WeightsError(
                "weights must be four numbers (w1 proximity, w2 robustness, w3 rate, "
                f"w4 visibility), got {len(values)}: {values}"
            )
        if not all(math.isfinite(w) for w in values):
            raise WeightsError(f"weights must be finite, got {values}")
        if any(w < 0.0 for w in values):
            raise WeightsError(f"weights must be ≥ 0, got {values}")
        if not any(w > 0.0 for w in values):
            raise WeightsError(f"at least one weight must be > 0, got {values}")
        return cls(*values)


@dataclass(frozen=True)
class References:
    """Normalisation references of eq. (13).

    Args:
        d_ref: Distance that maps proximity to cost 1 [m].
        r_ref: Cone radius that maps robustness to cost 0 [m].
        v_ref: Speed that maps rate to cost 1 [m/s].
        I_ref: Visibility score that maps visibility to cost 0 (255 for 8-bit
            grayscale).
    """

    d_ref: float = 50.0
    r_ref: float = 100.0
    v_ref: float = 20.0
    I_ref: float = 255.0

    def __post_init__(self) -> None:
        for name in ("d_ref", "r_ref", "v_ref", "I_ref"):
            object.__setattr__(
                self, name, as_positive(f"refs.{name}", getattr(self, name), WeightsError)
            )


class CostTerms(NamedTuple):
    """The four normalised terms of eq. (13) (dimensionless)."""

    proximity: float
    robustness: float
    rate: float
    visibility: float

    def total(self, weights: Weights) -> float:
        """The weighted sum of eq. (8).

        A term whose weight is zero is absent, even where its value is infinite
        (the rate term outside its domain ``‖X − Xt‖ < λ``).
        """
        return weighted_total(weights, self)


def weighted_total(weights: Weights, terms) -> float:
    """Eq. (8): ``Σ wᵢ·termᵢ`` over the four terms; a term of zero weight is absent,
    even where its value is infinite."""
    if len(terms) != 4:
        raise InputError(f"terms must be the four terms of eq. (13), got {len(terms)}")
    return total_of(present_terms(weights), terms)


def present_terms(weights: Weights) -> tuple[tuple[int, float], ...]:
    """``(i, wᵢ)`` of the terms of eq. (8) present under ``weights``: those of
    non-zero weight (for :func:`total_of`, when many totals share the weights)."""
    if not isinstance(weights, Weights):
        weights = Weights.coerce(weights)
    return tuple((i, w) for i, w in enumerate(weights) if w != 0.0)


def total_of(present: tuple[tuple[int, float], ...], terms) -> float:
    """``Σ wᵢ·termᵢ`` over the ``present`` terms (:func:`present_terms`), in their
    order: :func:`weighted_total` with the weights taken apart once."""
    total = 0
    for i, w in present:
        total = total + w * terms[i]
    return float(total)


def _distance(p: ArrayLike, q: ArrayLike) -> float:
    d = np.asarray(p, float) - np.asarray(q, float)
    return math.sqrt(float(d @ d))


def proximity_cost(X: ArrayLike, host: ArrayLike) -> float:
    """``J_proximity = ‖X − Xh‖₂``, eq. (9) [m]."""
    return _distance(as_vector("X", X), as_vector("host", host))


def robustness_cost(v: float, equivalent_radius: float) -> float:
    """``J_robust = −|v| √(ab)``, eq. (10) [m]; ``√(ab)`` of the world ellipse."""
    v = as_scalar("v", v)
    return -abs(v) * as_positive("equivalent_radius", equivalent_radius)


def transverse_speed(optical_axis: ArrayLike, threat_velocity: ArrayLike) -> float:
    """``‖vt‖ sin φ`` of eq. (11) [m/s], φ the angle between ``Rᵀe3`` and ``vt``:
    the threat's speed across the line of sight.

    Computed as ``‖Rᵀe3 × vt‖ / ‖Rᵀe3‖`` (``‖vt‖ sin φ``, well conditioned near
    φ = 0); zero for a threat at rest.
    """
    axis = as_vector("optical_axis", optical_axis)
    if not np.any(axis):
        raise InputError("optical_axis must be a non-zero vector")
    velocity = as_vector("threat_velocity", threat_velocity, 3, InputError, MAX_SPEED)
    return cross_speed(axis, velocity)


def rate_term_present(weights: Weights, transverse_speed: float) -> bool:
    """Whether the rate term of eq. (11) is part of the model: ``w3 ‖vt‖ sin φ > 0``.

    Where it is absent, its domain ``‖X − Xt‖ < λ`` does not constrain the plan.
    This is the one place that decides it, for the planner, the cvxpy model and
    the NLP baselines alike.
    """
    if not isinstance(weights, Weights):
        weights = Weights.coerce(weights)
    speed = as_scalar("transverse_speed", transverse_speed)
    if speed < 0.0:
        raise InputError(f"transverse_speed (‖vt‖ sin φ) must be ≥ 0 m/s, got {speed:g}")
    return weights.rate * speed > 0.0


def rate_cost(
    X: ArrayLike,
    threat: ArrayLike,
    transverse_speed: float,
    background_range: float,
) -> float:
    """``J_rate = λ / (λ − ‖X − Xt‖) · ‖vt‖ sin φ``, eq. (11) [m/s].

    ``transverse_speed`` is ``‖vt‖ sin φ`` from :func:`transverse_speed`. Where it
    is 0 the term is 0 everywhere. Elsewhere it is ``+inf`` for ``‖X − Xt‖ ≥ λ``,
    outside the term's domain.
    """
    speed = as_scalar("transverse_speed", transverse_speed)
    lam = as_positive("background_range", background_range)
    if speed == 0.0:
        return 0.0
    dist = _distance(as_vector("X", X), as_vector("threat", threat))
    if dist >= lam:
        return math.inf
    return lam / (lam - dist) * speed


def visibility_cost(intensity: float) -> float:
    """``J_visibility = −intensity`` (§III.D.4), the region's visibility score."""
    return -as_scalar("intensity", intensity)


def cost_terms(
    X: ArrayLike,
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    threat_velocity: ArrayLike,
    refs: References | None = None,
) -> CostTerms:
    """Normalised terms of eq. (13) for host position ``X`` in ``cone``.

    Args:
        X: Proposed host position [m].
        cone: The cone (its apex is the predicted threat ``X̂t``).
        host: Current host position ``Xh`` [m].
        threat: Current threat position ``Xt`` [m] (eq. (11) uses the current one).
        threat_velocity: ``vt`` [m/s].
        refs: The references of eq. (13) (default :class:`References`).
    """
    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
    if refs is None:
        refs = References()
    if not isinstance(refs, References):
        raise WeightsError(f"refs must be a conic_planner.References, got {type(refs).__name__}")
    X = as_vector("X", X, 3, InputError, MAX_COORDINATE)
    host = as_vector("host", host, 3, InputError, MAX_COORDINATE)
    threat = as_vector("threat", threat, 3, InputError, MAX_COORDINATE)
    speed = transverse_speed(cone.normal, threat_velocity)
    terms = cost_term_values(
        tuple(X.tolist()),
        tuple(host.tolist()),
        tuple(threat.tolist()),
        float((X - cone.apex) @ cone.axial_gradient),
        cone.equivalent_radius,
        cone.intensity,
        cone.background_range,
        speed,
        refs,
    )
    return CostTerms(*terms)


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
