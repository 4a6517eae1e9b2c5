"""An uncertain apex: the confidence ellipsoid of the predicted threat, and the
robust condition that keeps a plan in the cone of every apex inside it.

With ``Y = X − X̂t``, ``h = −nᵀY``, ``e = e_⊥ + e_n n`` and ``u = M⁺(P − p0)`` the
ellipse coordinate of a background-plane point, the line of sight from X through
``X̂t + e`` meets the plane at ``u_e`` with, exactly,
``u_e − u_0 = (h + D)/(h + e_n) · (M⁺e_⊥ + (M⁺Y_⊥/h) e_n)``. Inside the nominal
cone ``‖M⁺Y_⊥‖ ≤ T h`` with ``T = (‖M⁺d_⊥‖ + 1)/D`` (d = p0 − X̂t), and over the
ellipsoid ``‖M⁺e_⊥‖ + T|e_n| ≤ R := κ‖M⁺PΣ^{1/2}‖₂ + T κ√(nᵀΣn)`` (P the projector
onto the plane; R is in units of the region: 1 is its size) and
``e_n ≥ −ρ_n = −κ√(nᵀΣn)``. So with ``t = −v`` and ``ε = ρ_n/D``, the point stays
in every apex's cone whenever
``margin(X)/D ≥ R (t + 1 + ε) + R ε (1 + ε)/(t − ε)``, ``t > ε``: concave ≥ convex,
one more SOC (the reciprocal). It is sufficient, not first-order; the robust set
is empty when ``R ≥ 1``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import ConeGeometry, EllipticCone
from conic_planner.validation import MAX_COORDINATE, as_in_range, as_points, as_vector

__all__ = [
    "KEPT_BOUNDS",
    "ROBUST_SAFETY",
    "ApexUncertainty",
    "chi2_quantile_3",
    "compute_robust_bound",
    "robust_bound",
    "robust_margin",
    "robust_margin_of",
]


#: Relative safety factor on the robust condition's R: Clarabel meets constraints
#: to 10⁻⁸ relative, so the condition is imposed with R·(1 + 10⁻⁶) to keep the
#: returned point on the safe side of the exact bound.
ROBUST_SAFETY = 1e-6


@dataclass(frozen=True)
class ApexUncertainty:
    """The confidence ellipsoid ``{X̂t + e : eᵀΣ⁻¹e ≤ κ²}`` of the predicted threat.

    Args:
        covariance: Σ, the 3×3 covariance of X̂t [m²], symmetric positive
            semi-definite (e.g. ``ThreatFilter.predicted(dt)[1]``).
        confidence: Probability mass of the ellipsoid, in (0, 1); κ² is its
            chi-square quantile with 3 degrees of freedom.
    """

    covariance: NDArray[np.float64]
    confidence: float = 0.95

    def __post_init__(self) -> None:
        S = as_points("threat_covariance", self.covariance, 3)
        if S.shape != (3, 3):
            raise InputError(f"threat_covariance must have shape (3, 3), got {S.shape}")
        rows = S.tolist()
        scale = max(abs(v) for row in rows for v in row)
        if scale > 1e12:
            raise InputError(f"threat_covariance must have entries ≤ 1e12 m², got {scale:g}")
        # np.allclose(S, Sᵀ, rtol=1e-9, atol=1e-12·scale), entry by entry in scalars.
        atol = 1e-12 * (scale or 1.0)
        for i, j in ((0, 1), (0, 2), (1, 2)):
            a, b = rows[i][j], rows[j][i]
            if abs(a - b) > atol + 1e-9 * min(abs(a), abs(b)):
                raise InputError("threat_covariance must be symmetric")
        S = 0.5 * (S + S.T)
        # One eigendecomposition for the check and for Σ^{1/2} (:attr:`root`).
        w, V = np.linalg.eigh(S)
        lowest = float(w[0])
        if lowest < -1e-9 * (scale or 1.0):
            raise InputError(
                f"threat_covariance must be positive semi-definite, got an eigenvalue {lowest:g}"
            )
        conf = self.check_confidence(self.confidence)
        S.setflags(write=False)
        root = (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
        root.setflags(write=False)
        object.__setattr__(self, "covariance", S)
        object.__setattr__(self, "confidence", conf)
        self.__dict__["_root"] = root
        self.__dict__["_bounds"] = {}

    @staticmethod
    def check_confidence(confidence) -> float:
        """``confidence`` as a float strictly between 0 and 1, or InputError."""
        conf = as_in_range("confidence", confidence, 0.0, 1.0)
        if not 0.0 < conf < 1.0:
            raise InputError(f"confidence must lie strictly between 0 and 1, got {conf:g}")
        return conf

    @property
    def kappa(self) -> float:
        """κ = √(χ²₃ quantile of :attr:`confidence`)."""
        return math.sqrt(chi2_quantile_3(self.confidence))

    @property
    def kept_bounds(self) -> int:
        """How many cones' robust bounds (R, ε) this uncertainty keeps (at most
        :data:`KEPT_BOUNDS`; see :func:`robust_bound`)."""
        return len(self.__dict__["_bounds"])

    @property
    def root(self) -> NDArray[np.float64]:
        """Σ^{1/2}, the symmetric square root of :attr:`covariance` [m] (read-only;
        computed once, from the eigendecomposition of the PSD check: the object is
        immutable)."""
        return self.__dict__["_root"]

    def radii(self, normal: ArrayLike) -> tuple[float, float, float]:
        """``(ρ, ρ_⊥, ρ_n)`` [m]: the ellipsoid's largest extent, its largest extent
        within the plane ⊥ ``normal``, and its extent along ``normal``."""
        n = np.asarray(normal, float)
        S = self.covariance
        k = self.kappa
        P = np.eye(3) - np.outer(n, n)
        top = max(float(np.linalg.eigvalsh(S)[-1]), 0.0)
        top_perp = max(float(np.linalg.eigvalsh(P @ S @ P)[-1]), 0.0)
        along = max(float(n @ S @ n), 0.0)
        return k * math.sqrt(top), k * math.sqrt(top_perp), k * math.sqrt(along)

    def sample(self, rng: np.random.Generator, count: int) -> NDArray[np.float64]:
        """``count`` offsets e in the ellipsoid, half of them on its surface [m]."""
        z = rng.normal(size=(count, 3))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        radius = np.ones(count)
        radius[count // 2 :] = rng.uniform(0.0, 1.0, count - count // 2) ** (1.0 / 3.0)
        w, V = np.linalg.eigh(self.covariance)
        root = V @ np.diag(np.sqrt(np.maximum(w, 0.0))) @ V.T
        return self.kappa * (radius[:, None] * z) @ root.T


def robust_bound(geometry: ConeGeometry, uncertainty: ApexUncertainty, normal) -> tuple:
    """``(R, ε)`` of the robust condition for one cone (module docstring), both
    dimensionless: R in units of the region, ε = ρ_n/D.

    Kept on ``uncertainty`` per cone (``geometry`` and a read-only ``normal``, as a
    cone's own is): a plan asks for it when it checks the host, sets up the SOCP
    and verifies the point."""
    memo = uncertainty.__dict__["_bounds"]
    key = (id(geometry), id(normal))
    hit = memo.get(key)
    if hit is not None and hit[0] is geometry and hit[1] is normal:
        return hit[2]
    bound = compute_robust_bound(geometry, uncertainty, normal)
    if isinstance(normal, np.ndarray) and not normal.flags.writeable:
        if len(memo) >= KEPT_BOUNDS:  # an uncertainty a caller holds across many cones
            memo.clear()
        memo[key] = (geometry, normal, bound)  # the references keep the ids unique
    return bound


#: Cones whose robust bound one ApexUncertainty keeps (a plan's cones, and more).
KEPT_BOUNDS = 256


def compute_robust_bound(geometry: ConeGeometry, uncertainty: ApexUncertainty, normal) -> tuple:
    """:func:`robust_bound` computed afresh, without the bounds kept per cone."""
    n = np.asarray(normal, float)
    root = uncertainty.root  # Σ^{1/2}
    kappa = uncertainty.kappa
    along = n @ root
    B = geometry.pinv @ (root - np.outer(n, along))  # M⁺ P Σ^{1/2}, P = I − n nᵀ
    # ‖B‖₂ of the 2 × 3 B: the root of the larger eigenvalue of the 2 × 2 B Bᵀ.
    (g00, g01), (_, g11) = (B @ B.T).tolist()
    top = 0.5 * (g00 + g11) + math.hypot(0.5 * (g00 - g11), g01)
    rho_u = kappa * math.sqrt(max(top, 0.0))
    rho_n = kappa * math.sqrt(float(along @ along))
    return rho_u + geometry.tan_u * rho_n, rho_n / geometry.D


def robust_margin(
    X: ArrayLike, cone: EllipticCone, uncertainty: ApexUncertainty, geometry=None
) -> float:
    """``margin(X) − D R (1 + t) t/(t − ε)`` [m]: ≥ 0 where the robust condition
    holds (−inf where ``t ≤ ε``: X is not beyond the confidence ellipsoid)."""
    X = as_vector("X", X, 3, InputError, MAX_COORDINATE)
    return robust_margin_of(cone, uncertainty, geometry)(X)


def robust_margin_of(cone: EllipticCone, uncertainty: ApexUncertainty, geometry=None):
    """:func:`robust_margin` as a function of X alone (X trusted), with R and ε
    computed once (for the many evaluations of an NLP)."""
    if not isinstance(cone, EllipticCone):
        raise InputError(f"cone must be a conic_planner.EllipticCone, got {type(cone).__name__}")
    if not isinstance(uncertainty, ApexUncertainty):
        raise InputError(
            f"uncertainty must be a conic_planner.ApexUncertainty, got {type(uncertainty).__name__}"
        )
    geometry = geometry or ConeGeometry.of(cone)
    R, eps = robust_bound(geometry, uncertainty, cone.normal)
    D, n, H, apex = geometry.D, cone.normal, cone.soc_matrix, cone.apex

    def margin(X: ArrayLike) -> float:
        Y = np.asarray(X, float) - apex
        nY = float(n @ Y)
        t = -nY / D
        if not t > eps:
            return -math.inf
        w = H @ Y
        # ‖w‖ as NumPy's norm computes it (√(wᵀw)), without its call overhead.
        return -nY - math.sqrt(float(w @ w)) - D * R * (1.0 + t) * t / (t - eps)

    return margin


def _chi2_cdf_3(x: float) -> float:
    """The chi-square CDF with 3 degrees of freedom, in closed form."""
    if x <= 0.0:
        return 0.0
    return math.erf(math.sqrt(x / 2.0)) - math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)


def chi2_quantile_3(probability: float) -> float:
    """The ``probability`` quantile of the chi-square distribution with 3 degrees of
    freedom (bisection on the closed-form CDF, to 10⁻¹² relative).

    >>> round(chi2_quantile_3(0.95), 4)
    7.8147
    """
    p = as_in_range("probability", probability, 0.0, 1.0)
    if not 0.0 < p < 1.0:
        raise InputError(f"probability must lie strictly between 0 and 1, got {p:g}")
    return _chi2_quantile_3(p)


@functools.lru_cache(maxsize=64)
def _chi2_quantile_3(p: float) -> float:
    """:func:`chi2_quantile_3` of a validated probability (kept: the loop asks for
    the same confidence at every re-plan)."""
    lo, hi = 0.0, 10.0
    while _chi2_cdf_3(hi) < p:
        hi *= 2.0
    while hi - lo > 1e-12 * hi:
        mid = 0.5 * (lo + hi)
        if _chi2_cdf_3(mid) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
