"""The planner's options beyond the paper's model, and the cost they give.

Each option keeps one SOCP per cone. With ``Y = X − X̂t``, ``v = nᵀY/D`` (eq. (7),
``D`` the apex's distance to the background plane), ``w = HY/D = v·u`` and ``M``
the world ellipse's 3×2 matrix:

* **Cross-section robustness** (``robustness="cross_section"``, §III.D's
  direction-dependent robustness). The clearance of X inside its cone's
  cross-section, ``c(X) = σ_min(M)·(−v − ‖w‖) = σ_min(M)·(−nᵀY − ‖HY‖)/D`` [m], is
  concave, equals ``|v|·b`` (b the world semi-minor axis) on the axis and 0 on the
  surface. The map ``u ↦ |v| M u`` stretches every direction by at least
  ``|v| σ_min(M)``, so the disc of radius ``c(X)`` about X in the cross-section
  plane lies in the cone: ``c`` is a certified lower bound on the distance from X
  to the cone's surface within that plane. The robustness term becomes
  ``(r_ref − c(X))/r_ref`` (eq. (13)'s normalisation).
* **Flight cost** (:class:`~conic_planner.FlightCost`): the proximity distance of
  eq. (9) with separate lateral, climb and descend factors.
* **Uncertain apex** (:class:`~conic_planner.ApexUncertainty`,
  :mod:`conic_planner.model.uncertainty`): the plan lies in the cone of every apex
  of the threat's confidence ellipsoid.

:func:`extended_terms` evaluates the cost under the options in NumPy; the SOCP is
:func:`conic_planner.planning.extended.solve_extended`, and the same model in cvxpy
:func:`conic_planner.model.cvxpy_models.extended_problem`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from conic_planner.geometry.cone import ConeGeometry, EllipticCone, point_margin
from conic_planner.geometry.kernels import dot3, norm3
from conic_planner.model.costs import CostTerms, References
from conic_planner.model.flight import FlightCost
from conic_planner.model.uncertainty import ApexUncertainty

__all__ = ["EQ9", "ROBUSTNESS", "ExtendedOptions", "extended_terms"]


#: eq. (9)'s distance as a flight cost (the model's, when no flight cost is given).
EQ9 = FlightCost()


#: The robustness terms :class:`~conic_planner.Planner` accepts.
ROBUSTNESS = ("axial", "cross_section")


@dataclass(frozen=True)
class ExtendedOptions:
    """The options a plan is made with (the defaults are the paper's model)."""

    robustness: str = "axial"
    flight_cost: FlightCost | None = None
    uncertainty: ApexUncertainty | None = None

    @property
    def default(self) -> bool:
        """Whether these options are the paper's model."""
        return (
            self.robustness == "axial"
            and (self.flight_cost is None or self.flight_cost.isotropic)
            and self.uncertainty is None
        )


def extended_terms(
    X: ArrayLike,
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    transverse: float,
    refs: References,
    options: ExtendedOptions,
    geometry: ConeGeometry | None = None,
) -> CostTerms:
    """The four normalised terms of eq. (13) at ``X`` under ``options`` (NumPy):
    the proximity of eq. (9) or of the flight cost, the robustness of eq. (10) or
    of the cross-section clearance, the rate of eq. (11) with the cone's own λ."""
    X = np.asarray(X, float).tolist()
    geometry = geometry or ConeGeometry.of(cone)
    move = [x - h for x, h in zip(X, np.asarray(host, float).tolist(), strict=True)]
    fc = options.flight_cost
    distance = norm3(move) if fc is None else fc.distance(move)
    if options.robustness == "cross_section":
        clearance = geometry.b_min * point_margin(cone, X) / geometry.D
    else:
        a, n, _ = cone.kernel_data
        nY = dot3(n, [X[0] - a[0], X[1] - a[1], X[2] - a[2]])
        clearance = abs(nY) / geometry.D * cone.equivalent_radius
    lam = cone.background_range
    if transverse == 0.0:
        rate = 0.0
    else:
        to_threat = [x - t for x, t in zip(X, np.asarray(threat, float).tolist(), strict=True)]
        gap = lam - norm3(to_threat)
        rate = lam / gap * transverse / refs.v_ref if gap > 0 else math.inf
    return CostTerms(
        distance / refs.d_ref,
        (refs.r_ref - clearance) / refs.r_ref,
        rate,
        (refs.I_ref - cone.intensity) / refs.I_ref,
    )
