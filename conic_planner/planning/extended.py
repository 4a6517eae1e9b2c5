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
cone to cone: :class:`~conic_planner.socp.solvers.RowSolvers`);
:func:`~conic_planner.model.options.extended_terms` evaluates the cost in NumPy,
and :func:`~conic_planner.model.cvxpy_models.extended_problem` gives the same
model as a cvxpy problem (checked DCP) to print or solve.
"""

from __future__ import annotations

import time
from dataclasses import replace

import clarabel
import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import ConeGeometry, EllipticCone
from conic_planner.geometry.kernels import cross_speed
from conic_planner.model.costs import References, Weights, rate_term_present, weighted_total
from conic_planner.model.options import EQ9, ExtendedOptions, extended_terms
from conic_planner.model.uncertainty import ROBUST_SAFETY, robust_bound, robust_margin_of
from conic_planner.planning.plans import into_cone, make_plan
from conic_planner.planning.results import ConePlan
from conic_planner.socp.solvers import (
    CLARABEL_STATUS,
    ConeRows,
    RowSolvers,
    SolveOutcome,
    outcome_of,
)

__all__ = ["plan_extended_cone", "solve_extended"]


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
    fc = options.flight_cost if options.flight_cost is not None else EQ9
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


def plan_extended_cone(
    planner, cone, host, threat, velocity, options, inside=None, index=0
) -> ConePlan:
    """One cone's plan under ``options``: an SOCP, or §III.E's axis rule (held to
    the same stand-off and robust condition) for a host already inside (the
    robust set's inside, with an uncertain apex)."""
    t0 = time.perf_counter()
    unc = options.uncertainty
    geometry = ConeGeometry.of(cone)
    transverse = cross_speed(cone.normal, velocity)
    with_rate = rate_term_present(planner.weights, transverse)
    robust_at = robust_margin_of(cone, unc, geometry) if unc is not None else None
    if inside is None:
        inside = float(cone.margin(host)) >= 0.0
        if inside and robust_at is not None:
            inside = robust_at(host) >= 0.0
    settings = planner.solvers.settings
    outcome = solve_extended(
        cone,
        host,
        threat,
        transverse,
        planner.weights,
        planner.refs,
        planner.min_standoff,
        options,
        with_rate,
        settings,
        on_axis=inside,
        geometry=geometry,
        solvers=planner.solvers.rows,
    )
    reach = float(np.linalg.norm(host - cone.apex))  # the SOCP's length scale
    outcome = into_cone(outcome, cone, planner.min_standoff, reach)
    terms = cost = margin = robust = X = None
    if outcome.X is not None:
        terms = extended_terms(
            outcome.X, cone, host, threat, transverse, planner.refs, options, geometry
        )
        cost = weighted_total(planner.weights, terms)
        margin = float(cone.margin(outcome.X))
        X = tuple(outcome.X.tolist())
        if robust_at is not None:
            robust = robust_at(outcome.X)
            if robust < -float(cone.margin_tolerance(outcome.X)):
                message = f"Clarabel's point misses the robust condition by {-robust:.2g} m"
                outcome = replace(outcome, status="inaccurate", X=None, message=message)
                X = None
    share = time.perf_counter() - t0 - outcome.clarabel_time
    return make_plan(
        index,
        cone,
        X,
        terms,
        cost,
        margin,
        inside,
        "axis" if inside else "socp",
        outcome,
        share,
        threat,
        velocity,
        robust_margin=robust,
    )
