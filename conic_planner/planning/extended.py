"""Beyond the paper's model: the options of :class:`~conic_planner.Planner`.

Each option keeps one SOCP per cone. With ``Y = X − X̂t``, ``v = nᵀY/D`` (eq. (7),
``D`` the apex's distance to the background plane), ``w = HY/D = v·u`` and ``M``
the world ellipse's 3×2 matrix:

* **Cross-section robustness** (``robustness="cross_section"``, §III.D's
  direction-dependent robustness). The clearance of X inside its cone's
  cross-section, ``c(X) = σ_min(M)·(−v − ‖w‖) = σ_min(M)·(−nᵀY − ‖HY‖)/D`` [m], is
  concave, equals ``|v|·b`` (b the world semi-minor axis) on the axis and 0 on the
  surface. The cross-section at v is the ellipse ``{|v| M u'}`` about the axis
  point, and X sits at ``u0 = w/v`` in it; the map ``u ↦ |v| M u`` stretches every
  direction by at least ``|v| σ_min(M)``, so the disc of radius ``c(X)`` about X in
  the cross-section plane lies in the cone: ``c`` is a certified lower bound on
  the distance from X to the cone's surface within that plane. The robustness
  term becomes ``(r_ref − c(X))/r_ref`` (eq. (13)'s normalisation).
* **Flight cost** (:class:`~conic_planner.FlightCost`): the proximity distance of
  eq. (9) with separate lateral, climb and descend factors.
* **Uncertain apex** (:class:`ApexUncertainty`): the plan lies in the cone of every
  apex ``X̂t + e`` with ``eᵀΣ⁻¹e ≤ κ²``. Derivation (the README has it in full):
  the line of sight from X through ``X̂t + e`` meets the background plane at
  ``P_e``; with ``h = −nᵀY``, ``e = e_⊥ + e_n n`` and ``u = M⁺(P − p0)`` the
  ellipse coordinate of a plane point, exactly
  ``u_e − u_0 = (h + D)/(h + e_n) · (M⁺e_⊥ + (M⁺Y_⊥/h) e_n)``. Inside the nominal
  cone ``‖M⁺Y_⊥‖ ≤ T h`` with ``T = (‖M⁺d_⊥‖ + 1)/D`` (d = p0 − X̂t), and over the
  ellipsoid ``‖M⁺e_⊥‖ + T|e_n| ≤ R := κ‖M⁺PΣ^{1/2}‖₂ + T κ√(nᵀΣn)`` (P the
  projector onto the plane; R is in units of the region: 1 is its size) and
  ``e_n ≥ −ρ_n = −κ√(nᵀΣn)``. So with ``t = −v`` and ``ε = ρ_n/D``,
  ``‖u_e − u_0‖ ≤ R (t + 1)/(t − ε)``, and ``P_e`` stays in the world ellipse (X
  in that apex's cone) whenever ``‖u_0‖ + R (t + 1)/(t − ε) ≤ 1``. Multiplied by
  t, with ``t (1 − ‖u_0‖) = −v − ‖w‖ = margin(X)/D``:
  ``margin(X)/D ≥ R (t + 1 + ε) + R ε (1 + ε)/(t − ε)``, ``t > ε``: concave ≥
  convex, one more SOC (the reciprocal). It is sufficient, not first-order; the
  robust set is empty when ``R ≥ 1`` (the uncertainty, seen on the background
  plane, is as large as the region).

:func:`solve_extended` writes the model in Clarabel's standard form (one solver
per layout of rows and cones, which the options decide, updated in place from
cone to cone: :class:`~conic_planner.socp.solvers.RowSolvers`), :func:`extended_terms`
evaluates the cost in NumPy, and :func:`extended_problem` gives the same model as
a cvxpy problem (checked DCP) to print or solve.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import clarabel
import numpy as np
from numpy.typing import ArrayLike, NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import EllipticCone
from conic_planner.model.costs import CostTerms, References, Weights
from conic_planner.model.flight import FlightCost
from conic_planner.socp.solvers import (
    CLARABEL_STATUS,
    ConeRows,
    RowSolvers,
    SolveOutcome,
    outcome_of,
)
from conic_planner.validation import as_in_range, as_points

__all__ = [
    "ROBUSTNESS",
    "ApexUncertainty",
    "ConeGeometry",
    "ExtendedOptions",
    "extended_problem",
    "extended_terms",
    "robust_margin",
    "solve_extended",
]

#: eq. (9)'s distance as a flight cost (the model's, when no flight cost is given).
_EQ9 = FlightCost()

#: The robustness terms :class:`~conic_planner.Planner` accepts.
ROBUSTNESS = ("axial", "cross_section")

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
        from conic_planner.tracking.estimation import chi2_quantile_3

        return math.sqrt(chi2_quantile_3(self.confidence))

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


@dataclass(frozen=True)
class ConeGeometry:
    """Per-cone quantities of the options (from the cone alone).

    Attributes:
        D: The apex's distance to the background plane [m].
        b_min: σ_min(M), the world ellipse's semi-minor axis [m].
        pinv: M⁺ (2 × 3) [1/m]: a plane point's ellipse coordinates ``u = M⁺(P − p0)``.
        tan_u: T = (‖M⁺d_⊥‖ + 1)/D [1/m], the largest ``‖M⁺Y_⊥‖/h`` in the cone.
    """

    D: float
    b_min: float
    pinv: NDArray[np.float64]
    tan_u: float

    @classmethod
    def of(cls, cone: EllipticCone) -> ConeGeometry:
        """The cone's geometry (computed once per cone: cones are immutable)."""
        cached = cone.__dict__.get("_extended_geometry")
        if cached is None:
            cached = cls._compute(cone)
            cone.__dict__["_extended_geometry"] = cached
        return cached

    @classmethod
    def _compute(cls, cone: EllipticCone) -> ConeGeometry:
        M = cone.directrix
        n = cone.normal
        d = cone.center - cone.apex
        D = float(n @ d)
        # M (3 × 2) has full column rank (a world ellipse's two axes), so with the
        # 2 × 2 Gram matrix G = MᵀM: M⁺ = G⁻¹Mᵀ and σ_min(M)² = λ_min(G) = det G / λ_max(G),
        # in closed form (λ_min as det/λ_max: no cancellation for a narrow ellipse).
        (g00, g01), (_, g11) = (M.T @ M).tolist()
        det = g00 * g11 - g01 * g01
        pinv = np.array([[g11, -g01], [-g01, g00]]) @ M.T / det
        b_min = math.sqrt(max(det, 0.0) / (0.5 * (g00 + g11) + math.hypot(0.5 * (g00 - g11), g01)))
        d_perp = d - (n @ d) * n
        return cls(D, b_min, pinv, (float(np.linalg.norm(pinv @ d_perp)) + 1.0) / D)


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
    bound = _robust_bound(geometry, uncertainty, normal)
    if isinstance(normal, np.ndarray) and not normal.flags.writeable:
        if len(memo) >= _KEPT_BOUNDS:  # an uncertainty a caller holds across many cones
            memo.clear()
        memo[key] = (geometry, normal, bound)  # the references keep the ids unique
    return bound


#: Cones whose robust bound one ApexUncertainty keeps (a plan's cones, and more).
_KEPT_BOUNDS = 256


def _robust_bound(geometry: ConeGeometry, uncertainty: ApexUncertainty, normal) -> tuple:
    """:func:`robust_bound`, computed."""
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
    from conic_planner.validation import MAX_COORDINATE, as_vector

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
        return -nY - float(np.linalg.norm(H @ Y)) - D * R * (1.0 + t) * t / (t - eps)

    return margin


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
    X = np.asarray(X, float)
    geometry = geometry or ConeGeometry.of(cone)
    move = X - np.asarray(host, float)
    fc = options.flight_cost
    distance = float(np.linalg.norm(move)) if fc is None else fc.distance(move)
    Y = X - cone.apex
    if options.robustness == "cross_section":
        clearance = geometry.b_min * float(cone.margin(X)) / geometry.D
    else:
        clearance = abs(float(cone.normal @ Y)) / geometry.D * cone.equivalent_radius
    lam = cone.background_range
    if transverse == 0.0:
        rate = 0.0
    else:
        gap = lam - float(np.linalg.norm(X - np.asarray(threat, float)))
        rate = lam / gap * transverse / refs.v_ref if gap > 0 else math.inf
    return CostTerms(
        distance / refs.d_ref,
        (refs.r_ref - clearance) / refs.r_ref,
        rate,
        (refs.I_ref - cone.intensity) / refs.I_ref,
    )


def solve_extended(
    cone: EllipticCone,
    host: NDArray[np.float64],
    threat: NDArray[np.float64],
    transverse: float,
    weights: Weights,
    refs: References,
    min_standoff: float,
    options: ExtendedOptions,
    with_rate: bool,
    settings: clarabel.DefaultSettings,
    *,
    on_axis: bool = False,
    geometry: ConeGeometry | None = None,
    solvers: RowSolvers | None = None,
) -> SolveOutcome:
    """One cone's SOCP under ``options`` through Clarabel; failures are statuses.

    ``solvers`` keeps one Clarabel solver per layout of the model, updated in place
    from call to call (a :class:`~conic_planner.Planner` passes its own); None sets
    one up for this call alone.

    With ``on_axis`` the point is held on the cone's axis (``HY = 0``) and only
    its (flight) distance from the host is minimised: §III.E's rule for a host
    already inside, under the same stand-off and robust condition.

    Variables, in lengths scaled by ``L = max(‖Xh − X̂t‖, σ, 10⁻³ D)``:
    ``y`` (3), the proximity epigraph τ, then as the options need them the
    vertical epigraph z, the cross-section epigraph ``s ≥ ‖Hy‖``, the rate's
    ``r ≥ ‖y − yt‖`` and ρ, and the robust condition's reciprocal ψ.
    """
    geometry = geometry or ConeGeometry.of(cone)
    D = geometry.D
    a = cone.apex
    n = cone.normal
    H = cone.soc_matrix
    yh = host - a
    L = max(float(np.linalg.norm(yh)), min_standoff, 1e-3 * D)
    yh = yh / L
    fc = options.flight_cost if options.flight_cost is not None else _EQ9
    flight = not fc.isotropic
    cross = options.robustness == "cross_section"
    unc = options.uncertainty
    rate = with_rate and not on_axis
    R = eps = 0.0
    if unc is not None:
        R, eps = robust_bound(geometry, unc, n)
        R *= 1.0 + ROBUST_SAFETY
        if eps >= 1.0:
            return SolveOutcome.failure(
                "infeasible",
                f"the threat's confidence ellipsoid reaches the background plane "
                f"(ρ_n = {eps * D:.3g} m ≥ D = {D:.3g} m): no cone holds every apex",
            )
    names = ["y0", "y1", "y2", "tau"]
    if flight:
        names.append("z")
    if cross or unc is not None:
        names.append("s")
    if rate:
        names += ["r", "rho"]
    if unc is not None and eps > 0.0:
        names.append("psi")
    col = {name: i for i, name in enumerate(names)}
    nv = len(names)
    # Rows as lists of Python floats (the same arithmetic as NumPy's, without its
    # per-call cost on vectors of a few entries): e(name) is a variable's unit
    # row, on_y(v) a row on y alone, lin(...) a linear combination of rows.

    def e(name: str, value: float = 1.0) -> list[float]:
        c = [0.0] * nv
        c[col[name]] = value
        return c

    def on_y(vec) -> list[float]:
        return [*vec, *[0.0] * (nv - 3)]

    def lin(*terms) -> list[float]:
        """Σ wᵢ rᵢ of ``(wᵢ, rᵢ)`` pairs, summed left to right."""
        (w0, r0), *rest = terms
        out = [w0 * v for v in r0] if w0 != 1.0 else list(r0)
        for w, r in rest:
            out = [o + w * v for o, v in zip(out, r, strict=True)]
        return out

    nl = n.tolist()
    minus_n = [-v for v in nl]
    H0, H1 = H.tolist()
    unit = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    yh_l = yh.tolist()
    rows = ConeRows(nv)
    zero = [0.0] * nv
    # Stand-off: −σ/L − nᵀy ≥ 0.
    nonneg = [(on_y(minus_n), -min_standoff / L)]
    if flight:
        up = np.asarray(fc.up)
        # z ≥ climb·upᵀ(y − yh) and z ≥ −descend·upᵀ(y − yh).
        climb, descend = (on_y((k * up).tolist()) for k in (fc.climb, fc.descend))
        nonneg.append((lin((1.0, e("z")), (-1.0, climb)), fc.climb * float(up @ yh)))
        nonneg.append((lin((1.0, e("z")), (1.0, descend)), -fc.descend * float(up @ yh)))
    if "s" in col and unc is None:
        nonneg.append((lin((1.0, on_y(minus_n)), (-1.0, e("s"))), 0.0))  # c(X) ≥ 0: in the cone
    if unc is not None:
        # (L/D)(−nᵀy − s) − R (t + 1 + ε) − R ε (1 + ε) ψ ≥ 0 with t = −(L/D) nᵀy:
        # margin(X)/D ≥ the bound.
        g = L / D
        Rg = R * g
        c = lin((1.0, on_y([-g * v + Rg * v for v in nl])), (-1.0, e("s", g)))
        if "psi" in col:
            c = lin((1.0, c), (-1.0, e("psi", R * eps * (1.0 + eps))))
        nonneg.append((c, -R * (1.0 + eps)))
    rows.add(clarabel.NonnegativeConeT, nonneg)
    if on_axis:
        rows.add(clarabel.ZeroConeT, [(on_y(H0), 0.0), (on_y(H1), 0.0)])
    # Proximity: τ ≥ ‖y − yh‖, or τ ≥ ‖(lateral·P(y − yh), z)‖.
    if flight:
        up = np.asarray(fc.up)
        P = fc.lateral * (np.eye(3) - np.outer(up, up))
        prox = [(e("tau"), 0.0)] + [(on_y(P[i].tolist()), -float(P[i] @ yh)) for i in range(3)]
        prox.append((e("z"), 0.0))
    else:
        prox = [(e("tau"), 0.0)] + [(on_y(unit[i]), -yh_l[i]) for i in range(3)]
    rows.add(clarabel.SecondOrderConeT, prox)
    # The cone: ‖Hy‖ ≤ −nᵀy, or ‖Hy‖ ≤ s.
    head = e("s") if "s" in col else on_y(minus_n)
    rows.add(clarabel.SecondOrderConeT, [(head, 0.0), (on_y(H0), 0.0), (on_y(H1), 0.0)])
    if rate:
        yt = ((threat - a) / L).tolist()
        kappa = L / cone.background_range
        soc = [(e("r"), 0.0)] + [(on_y(unit[i]), -yt[i]) for i in range(3)]
        rows.add(clarabel.SecondOrderConeT, soc)
        # ρ (1 − κ r) ≥ 1: (ρ + 1 − κ r, 2, ρ − 1 + κ r) ∈ SOC.
        rows.add(
            clarabel.SecondOrderConeT,
            [
                (lin((1.0, e("rho")), (-1.0, e("r", kappa))), 1.0),
                (zero, 2.0),
                (lin((1.0, e("rho")), (1.0, e("r", kappa))), -1.0),
            ],
        )
    if "psi" in col:
        # ψ (t − ε) ≥ 1 with t = −(L/D) nᵀy: (ψ + t − ε, 2, ψ − t + ε) ∈ SOC.
        tv = on_y([-(L / D) * v for v in nl])
        rows.add(
            clarabel.SecondOrderConeT,
            [
                (lin((1.0, e("psi")), (1.0, tv)), -eps),
                (zero, 2.0),
                (lin((1.0, e("psi")), (-1.0, tv)), eps),
            ],
        )
    # The objective.
    q = [0.0] * nv
    offset = 0.0
    if on_axis:
        q[col["tau"]] = 1.0
    else:
        q[col["tau"]] = weights.proximity * L / refs.d_ref
        if cross:
            g = weights.robustness * geometry.b_min * L / (refs.r_ref * D)
            q[:3] = [qi + g * v for qi, v in zip(q[:3], nl, strict=True)]
            q[col["s"]] += g
        else:
            g = weights.robustness * cone.equivalent_radius * L / (refs.r_ref * D)
            q[:3] = [qi + g * v for qi, v in zip(q[:3], nl, strict=True)]
        if rate:
            q[col["rho"]] = weights.rate * transverse / refs.v_ref
        dark = (refs.I_ref - cone.intensity) / refs.I_ref
        offset = weights.robustness + weights.visibility * dark
    scale = max(abs(v) for v in q) or 1.0
    q = np.array(q) / scale
    if solvers is None:
        solvers = RowSolvers(settings)
    elif not isinstance(solvers, RowSolvers):
        raise InputError(
            f"solvers must be a conic_planner.socp.solvers.RowSolvers, got {type(solvers).__name__}"
        )
    t0 = time.perf_counter()
    try:
        sol = solvers.solve(rows, q)
    except Exception as exn:  # reported in the status, never raised
        return SolveOutcome.failure(
            "solver_error",
            f"Clarabel raised {type(exn).__name__}: {exn}",
            clarabel_time=time.perf_counter() - t0,
        )
    infeasible = ""
    if unc is not None and CLARABEL_STATUS.get(str(sol.status)) == "infeasible":
        infeasible = (
            f"no position in this cone keeps every apex of the threat's confidence "
            f"ellipsoid (κ = {unc.kappa:.3g}) in front of the region: seen on the "
            f"background plane the uncertainty is R = {R:.3g} of the region's size"
            + (" (≥ 1: the robust set is empty)" if R >= 1.0 else "")
        )
    return outcome_of(sol, time.perf_counter() - t0, a, L, scale, offset, infeasible)


def extended_problem(
    cone: EllipticCone,
    host: ArrayLike,
    threat: ArrayLike,
    transverse: float,
    weights: Weights,
    refs: References,
    min_standoff: float,
    options: ExtendedOptions,
    with_rate: bool,
):
    """The model of :func:`solve_extended` as a cvxpy problem in X [m] (checked
    DCP), to print, inspect or solve; its variable is ``problem.variables()[0]``."""
    import cvxpy as cp

    from conic_planner.exceptions import ModelError

    geometry = ConeGeometry.of(cone)
    D = geometry.D
    a, n, H = cone.apex, cone.normal, cone.soc_matrix
    X = cp.Variable(3, name="X")
    Y = X - a
    move = X - np.asarray(host, float)
    fc = options.flight_cost
    cons = [n @ Y <= -min_standoff]
    if fc is None or fc.isotropic:
        distance = cp.norm(move)
    else:
        up = np.asarray(fc.up)
        z = cp.Variable(name="z")  # the vertical epigraph
        cons += [z >= fc.climb * (up @ move), z >= -fc.descend * (up @ move)]
        lateral = fc.lateral * (np.eye(3) - np.outer(up, up)) @ move
        distance = cp.norm(cp.hstack([lateral, cp.reshape(z, (1,), order="C")]))
    margin = -(n @ Y) - cp.norm(H @ Y)  # concave: the cone's margin [m]
    if options.robustness == "cross_section":
        robust = (refs.r_ref - geometry.b_min * margin / D) / refs.r_ref
    else:
        robust = (refs.r_ref + cone.equivalent_radius * (n @ Y) / D) / refs.r_ref
    cons.append(cp.norm(H @ Y) <= -(n @ Y))
    unc = options.uncertainty
    if unc is not None:
        R, eps = robust_bound(geometry, unc, n)
        t = -(n @ Y) / D
        rhs = R * (t + 1.0 + eps)
        if eps > 0.0:
            rhs = rhs + R * eps * (1.0 + eps) * cp.inv_pos(t - eps)
        cons.append(margin / D >= rhs)
    cost = weights.proximity * distance / refs.d_ref + weights.robustness * robust
    if with_rate:
        r = cp.Variable(name="r")
        cons.append(cp.norm(X - np.asarray(threat, float)) <= r)
        lam = cone.background_range
        cost = cost + weights.rate * transverse / refs.v_ref * cp.inv_pos(1.0 - r / lam)
    cost = cost + weights.visibility * (refs.I_ref - cone.intensity) / refs.I_ref
    problem = cp.Problem(cp.Minimize(cost), cons)
    if not problem.is_dcp():
        raise ModelError("the extended cone model is not DCP (a bug in conic_planner)")
    return problem


def region_ranges(ellipses, background_ranges) -> list[float | None]:
    """λ_i per ellipse [m] from ``background_ranges``: a sequence of one λ_i per
    ellipse, or a depth image (metres) from which λ_i is the median of the finite
    positive depths whose pixel centres lie inside ellipse i (the depth at its
    centre pixel when none does). None where a region has no valid depth."""
    from conic_planner.validation import MAX_RANGE, MIN_RANGE, is_numeric

    if not is_numeric(background_ranges):
        raise InputError(
            "background_ranges must be a sequence of λ_i [m] or a depth image (metres), "
            f"got {type(background_ranges).__name__}"
        )
    arr = np.asarray(background_ranges, dtype=float)
    if arr.ndim == 1:
        if arr.shape != (len(ellipses),):
            raise InputError(
                f"background_ranges must hold one λ_i per ellipse ({len(ellipses)}), "
                f"got {arr.shape[0]}"
            )
        return [
            as_in_range(f"background_ranges[{i}]", v, MIN_RANGE, MAX_RANGE, InputError, " m")
            for i, v in enumerate(arr.tolist())
        ]
    if arr.ndim != 2 or arr.size == 0:
        raise InputError(
            f"a depth image must be a non-empty (H, W) array of metres, got shape {arr.shape}"
        )
    H, W = arr.shape
    out: list[float | None] = []
    for i, e in enumerate(ellipses):
        if not (-0.5 <= e.xc <= W - 0.5 and -0.5 <= e.yc <= H - 0.5):
            raise InputError(
                f"ellipse {i}'s centre ({e.xc:g}, {e.yc:g}) lies outside the depth image of "
                f"shape {arr.shape}; pass the depth image of the frame the ellipses came from"
            )
        box, inside = e.pixels_inside(arr.shape)
        if inside.any():
            values = arr[box][inside]
        else:
            j = min(max(math.floor(e.yc + 0.5), 0), H - 1)
            values = arr[j, min(max(math.floor(e.xc + 0.5), 0), W - 1)][None]
        good = values[np.isfinite(values) & (values > 0.0)]
        if good.size == 0:
            out.append(None)
            continue
        lam = float(np.median(good))
        out.append(lam if MIN_RANGE <= lam <= MAX_RANGE else None)
    return out


def region_batches(camera, ellipses, ranges, apexes, apex_names) -> list:
    """Per region, its one-cone batches on its own background plane λ_i (one per
    apex, :meth:`ConeBatch.build_many <conic_planner.ConeBatch.build_many>`), or
    ``(status, message)`` when it has none: ``"no_background_range"`` for a region
    without a valid depth (``ranges[i]`` None), ``"infeasible"`` for one whose plane
    is not beyond an apex."""
    from conic_planner.exceptions import GeometryError
    from conic_planner.geometry.cone import ConeBatch

    out: list = []
    for i, (e, lam) in enumerate(zip(ellipses, ranges, strict=True)):
        if lam is None:
            message = f"region {i} has no finite positive depth inside its ellipse"
            out.append(("no_background_range", message))
            continue
        try:
            batches = ConeBatch.build_many(camera, [e], lam, apexes, apex_names)
        except GeometryError as exn:
            message = f"region {i}'s background (λ = {lam:g} m) is not beyond the threat: {exn}"
            out.append(("infeasible", message))
            continue
        out.append(batches)
    return out
