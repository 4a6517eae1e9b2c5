"""Flight-mode cost (§V: "cost to ascend vs. cost for lateral movement").

A multirotor spends more to climb than to fly level, and less to descend. With
the move ``Δ = X − Xh`` split into its vertical part ``δ = upᵀΔ`` and its lateral
part ``Δ_lat = Δ − δ·up``, :class:`FlightCost` replaces the proximity distance of
eq. (9) by

.. math::

    d_f(Δ) = \\big\\| \\big(\\text{lateral}·Δ_{lat},\\;
        \\text{climb}·\\max(δ, 0) + \\text{descend}·\\max(−δ, 0)\\big) \\big\\|_2 ,

convex in Δ (the second component is ``max(climb·δ, −descend·δ) ≥ 0`` and the
norm is non-decreasing in a non-negative component), and exactly ``‖Δ‖`` when the
three factors are 1. In a cone program it is an SOC through one epigraph
variable ``z ≥ climb·δ``, ``z ≥ −descend·δ``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from conic_planner.exceptions import InputError
from conic_planner.validation import as_in_range, as_vector

__all__ = ["FlightCost"]

#: Largest factor accepted: beyond this the cost's conditioning, not the flight
#: model, decides the plan.
MAX_FACTOR = 1e6


@dataclass(frozen=True)
class FlightCost:
    """Weights of lateral, climbing and descending flight in the proximity term.

    Args:
        lateral: Factor on the horizontal part of the move, ≥ 0.
        climb: Factor on the upward part, ≥ 0.
        descend: Factor on the downward part, ≥ 0.
        up: The world's up direction (normalised here). Default ``(0, −1, 0)``:
            for the paper's ``R = I`` camera, image-down is world +Y, so up is −Y.

    ``FlightCost()`` is eq. (9) itself. At least one factor must be positive.

    Example:
        >>> FlightCost(climb=3.0).distance([0.0, -2.0, 0.0])  # 2 m up at 3x
        6.0
    """

    lateral: float = 1.0
    climb: float = 1.0
    descend: float = 1.0
    up: tuple[float, float, float] = (0.0, -1.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("lateral", "climb", "descend"):
            value = as_in_range(f"FlightCost.{name}", getattr(self, name), 0.0, MAX_FACTOR)
            set_(self, name, value)
        if self.lateral == self.climb == self.descend == 0.0:
            raise InputError("FlightCost needs at least one positive factor, got all three 0")
        up = as_vector("FlightCost.up", self.up, 3, InputError, 1e12)
        norm = math.sqrt(float(up @ up))
        if not norm > 1e-12:
            raise InputError(f"FlightCost.up must be a non-zero direction, got {up.tolist()}")
        set_(self, "up", tuple(float(c) / norm for c in up))

    @classmethod
    def coerce(cls, value: object) -> FlightCost | None:
        """``value`` as a FlightCost: None, a FlightCost, or ``(lateral, climb,
        descend)``."""
        if value is None or isinstance(value, FlightCost):
            return value
        if isinstance(value, str | bytes) or not hasattr(value, "__len__") or len(value) != 3:
            raise InputError(
                "flight_cost must be a conic_planner.FlightCost or (lateral, climb, descend), "
                f"got {value!r}"
            )
        return cls(*value)

    @property
    def isotropic(self) -> bool:
        """Whether this is eq. (9) itself (all three factors 1)."""
        return self.lateral == self.climb == self.descend == 1.0

    def split(self, delta: ArrayLike) -> tuple[np.ndarray, float]:
        """``(Δ_lat, δ)``: the lateral part [m] and the upward component [m] of ``Δ``."""
        d = as_vector("delta", delta, 3, InputError, 1e12)
        up = np.asarray(self.up)
        vertical = float(up @ d)
        return d - vertical * up, vertical

    def distance(self, delta: ArrayLike) -> float:
        """``d_f(Δ)`` of the module docstring [m] for a move ``Δ = X − Xh`` [m]."""
        lateral, vertical = self.split(delta)
        rise = self.climb * max(vertical, 0.0) + self.descend * max(-vertical, 0.0)
        return math.hypot(self.lateral * float(np.linalg.norm(lateral)), rise)
