"""The four cost terms of §III.D, their normalisation (eq. (13)) and total (eq. (8)).

These are plain NumPy evaluations, used to report and verify a plan. The convex
model that minimises them is in :mod:`conic_planner.model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ._validation import as_positive, as_vector
from .cone import EllipticCone
from .exceptions import WeightsError

__all__ = [
    "CostTerms",
    "References",
    "Weights",
    "cost_terms",
    "proximity_cost",
    "rate_cost",
    "rate_speed",
    "robustness_cost",
    "visibility_cost",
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
        return float(sum(w * t for w, t in zip(weights, self, strict=True) if w != 0.0))


def _distance(p: ArrayLike, q: ArrayLike) -> float:
    d = np.asarray(p, float) - np.asarray(q, float)
    return math.sqrt(float(d @ d))


def proximity_cost(X: ArrayLike, host: ArrayLike) -> float:
    """``J_proximity = ‖X − Xh‖₂``, eq. (9) [m]."""
    return _distance(X, host)


def robustness_cost(v: float, equivalent_radius: float) -> float:
    """``J_robust = −|v| √(ab)``, eq. (10) [m]; ``√(ab)`` of the world ellipse."""
    return -abs(float(v)) * float(equivalent_radius)


def rate_speed(optical_axis: ArrayLike, threat_velocity: ArrayLike) -> float:
    """``‖vt‖ sin φ`` of eq. (11) [m/s], φ the angle between ``Rᵀe3`` and ``vt``.

    Computed as ``‖Rᵀe3 × vt‖`` (equal to ``‖vt‖ sin φ`` for a unit axis, and
    well conditioned near φ = 0); zero for a threat at rest.
    """
    ax, ay, az = (float(c) for c in optical_axis)
    vx, vy, vz = (float(c) for c in threat_velocity)
    # ‖axis × vt‖ / ‖axis‖, written out (np.cross is slow on 3-vectors).
    cx, cy, cz = ay * vz - az * vy, az * vx - ax * vz, ax * vy - ay * vx
    return math.sqrt(cx * cx + cy * cy + cz * cz) / math.sqrt(ax * ax + ay * ay + az * az)


def rate_cost(
    X: ArrayLike,
    threat: ArrayLike,
    speed: float,
    background_range: float,
) -> float:
    """``J_rate = λ / (λ − ‖X − Xt‖) · ‖vt‖ sin φ``, eq. (11) [m/s].

    ``speed`` is ``‖vt‖ sin φ`` from :func:`rate_speed`. Where ``speed`` is 0 the
    term is 0 everywhere. Elsewhere it is ``+inf`` for ``‖X − Xt‖ ≥ λ``, outside
    the term's domain.
    """
    if speed == 0.0:
        return 0.0
    dist = _distance(X, threat)
    if dist >= background_range:
        return math.inf
    return background_range / (background_range - dist) * float(speed)


def visibility_cost(intensity: float) -> float:
    """``J_visibility = −intensity`` (§III.D.4), the region's visibility score."""
    return -float(intensity)


def cost_terms(
    X: ArrayLike,
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    threat_velocity: ArrayLike,
    refs: References = References(),
    speed: float | None = None,
) -> CostTerms:
    """Normalised terms of eq. (13) for host position ``X`` in ``cone``.

    Args:
        X: Proposed host position [m].
        cone: The cone (its apex is the predicted threat ``X̂t``).
        host: Current host position ``Xh`` [m].
        threat: Current threat position ``Xt`` [m] (eq. (11) uses the current one).
        threat_velocity: ``vt`` [m/s].
        refs: The references of eq. (13).
        speed: ``‖vt‖ sin φ`` if already known (from :func:`rate_speed`).
    """
    X = as_vector("X", X)
    if speed is None:
        speed = rate_speed(cone.normal, threat_velocity)
    v = float(cone.axial_parameter(X))
    return CostTerms(
        proximity=proximity_cost(X, host) / refs.d_ref,
        robustness=(robustness_cost(v, cone.equivalent_radius) + refs.r_ref) / refs.r_ref,
        rate=rate_cost(X, threat, speed, cone.background_range) / refs.v_ref,
        visibility=(visibility_cost(cone.intensity) + refs.I_ref) / refs.I_ref,
    )
