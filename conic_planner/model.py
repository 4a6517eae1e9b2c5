"""The convex model of one cone: eqs. (8)–(13) as a DPP-compliant cvxpy problem.

For a cone with apex ``X̂t``, SOC matrix ``H``, optical axis ``n`` and
axial gradient ``c`` (see :mod:`conic_planner.cone`), the problem is

.. math::

    \\min_X\\; &\\frac{w_1}{d_{ref}} \\|X - X_h\\|_2
        + w_2 \\frac{r_{ref} + \\sqrt{ab}\\, v(X)}{r_{ref}}
        + \\frac{w_3 \\|v_t\\| \\sin φ}{v_{ref}}\\,
          \\frac{λ}{λ - \\|X - X_t\\|_2}
        + w_4 \\frac{I_{ref} - I}{I_{ref}} \\\\
    \\text{s.t.}\\; &\\|H (X - \\hat X_t)\\|_2 \\le -n^T (X - \\hat X_t)

with ``v(X) = cᵀ(X − X̂t) ≤ 0`` (so ``|v| = −v`` and eq. (10) is linear). The
proximity term (9) is an SOC; the rate ratio of eq. (11) is written
``inv_pos(1 − r/λ)`` with ``r ≥ ‖X − Xt‖``, convex and non-decreasing in r. Where
``w3 ‖vt‖ sin φ = 0`` the rate term is left out of the model altogether, so its
domain ``‖X − Xt‖ < λ`` does not constrain the solution.

Each model is built once with cvxpy Parameters and checked with
``is_dcp(dpp=True)``; new data only updates the parameter values.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
from numpy.typing import ArrayLike

from .cone import EllipticCone
from .costs import References, Weights, rate_speed
from .exceptions import ModelError

__all__ = ["ConeModel"]


class ConeModel:
    """The parametrised cvxpy problem for one cone (with or without the rate term).

    Build it once, then call :meth:`update` with each cone's data. The problem is
    exposed as :attr:`problem` so that it can be printed, inspected and solved
    directly.

    Args:
        with_rate: Whether the model includes the rate term of eq. (11).

    Raises:
        ModelError: if the problem is not DCP under DPP (a bug in conic_planner).
    """

    def __init__(self, with_rate: bool) -> None:
        self.with_rate = bool(with_rate)
        self.X = cp.Variable(3, name="X")
        p = {
            "host": cp.Parameter(3, name="host"),
            "prox_weight": cp.Parameter(nonneg=True, name="w1_over_dref"),
            "linear": cp.Parameter(3, name="robust_gradient"),
            "offset": cp.Parameter(name="offset"),
            "H": cp.Parameter((2, 3), name="H"),
            "H_apex": cp.Parameter(2, name="H_apex"),
            "normal": cp.Parameter(3, name="normal"),
            "normal_apex": cp.Parameter(name="normal_apex"),
        }
        X = self.X
        # Epigraph variables keep the products "parameter x convex term" DPP.
        self.distance = cp.Variable(nonneg=True, name="distance_to_host")
        objective = p["prox_weight"] * self.distance + p["linear"] @ X + p["offset"]
        constraints = [
            cp.norm(X - p["host"], 2) <= self.distance,
            cp.norm(p["H"] @ X - p["H_apex"], 2) <= p["normal_apex"] - p["normal"] @ X,
        ]
        if self.with_rate:
            p["rate_weight"] = cp.Parameter(nonneg=True, name="rate_weight")
            p["threat"] = cp.Parameter(3, name="threat")
            p["inv_lambda"] = cp.Parameter(pos=True, name="inv_lambda")
            # λ/(λ − ‖X − Xt‖) = 1/(1 − r/λ) with r ≥ ‖X − Xt‖: written this way the
            # ratio is O(1), which keeps Clarabel's relative tolerances meaningful
            # (λ·inv_pos(λ − r) asks it to resolve a quantity of size 1/λ).
            self.threat_distance = cp.Variable(nonneg=True, name="threat_distance")
            self.rate_ratio = cp.Variable(nonneg=True, name="rate_ratio")
            objective = objective + p["rate_weight"] * self.rate_ratio
            constraints += [
                cp.norm(X - p["threat"], 2) <= self.threat_distance,
                cp.inv_pos(1 - p["inv_lambda"] * self.threat_distance) <= self.rate_ratio,
            ]
        self.parameters = p
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        if not self.problem.is_dcp(dpp=True):
            raise ModelError(
                "internal error: the cone model is not DCP under DPP; "
                "please report this as a bug in conic_planner"
            )

    @staticmethod
    def needs_rate(cone: EllipticCone, threat_velocity: ArrayLike, weights: Weights) -> bool:
        """Whether ``w3 ‖vt‖ sin φ > 0``, i.e. the rate term is present (eq. (11))."""
        return weights.rate * rate_speed(cone.normal, threat_velocity) > 0.0

    def values(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        weights: Weights,
        refs: References,
        speed: float | None = None,
    ) -> dict[str, np.ndarray | float]:
        """The parameter values for ``cone``, keyed like :attr:`parameters`.

        See the module docstring for the model they parametrise. ``speed`` is
        ``‖vt‖ sin φ`` if already known (computed from ``threat_velocity`` if not).
        """
        grad = weights.robustness * cone.equivalent_radius / refs.r_ref * cone.axial_gradient
        visibility = weights.visibility * (refs.I_ref - cone.intensity) / refs.I_ref
        H = np.asarray(cone.soc_matrix)
        values: dict[str, np.ndarray | float] = {
            "host": np.asarray(host, dtype=float),
            "prox_weight": weights.proximity / refs.d_ref,
            "linear": grad,
            "offset": weights.robustness - float(grad @ cone.apex) + visibility,
            "H": H,
            "H_apex": H @ cone.apex,
            "normal": np.asarray(cone.normal),
            "normal_apex": float(cone.normal @ cone.apex),
        }
        if self.with_rate:
            lam = cone.background_range
            if speed is None:
                speed = rate_speed(cone.normal, threat_velocity)
            values["rate_weight"] = weights.rate * speed / refs.v_ref
            values["threat"] = np.asarray(threat, dtype=float)
            values["inv_lambda"] = 1.0 / lam
        return values

    def update(
        self,
        cone: EllipticCone,
        host: ArrayLike,
        threat: ArrayLike,
        threat_velocity: ArrayLike,
        weights: Weights,
        refs: References,
    ) -> None:
        """Set the cvxpy parameters for ``cone`` (see :meth:`values`)."""
        for name, value in self.values(cone, host, threat, threat_velocity, weights, refs).items():
            self.parameters[name].value = value
