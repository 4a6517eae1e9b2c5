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
  apex ``X̂t + e`` with ``eᵀΣ⁻¹e ≤ κ²``. Derivation (in full on the docs' model page):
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

:func:`solve_extended` solves the model's rows, built by
:func:`~conic_planner.socp.program.cone_program` (one Clarabel solver per layout
of rows and cones, which the options decide, updated in place from cone to cone:
:class:`~conic_planner.socp.solvers.RowSolvers`);
:func:`~conic_planner.model.options.extended_terms` evaluates the cost in NumPy,
and :meth:`Planner.model() <conic_planner.Planner.model>` writes the same rows as a
cvxpy problem (checked DCP) to print or solve.
"""

from __future__ import annotations

import time
from dataclasses import replace

import clarabel
import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.geometry.cone import ConeGeometry, EllipticCone, point_margin
from conic_planner.geometry.kernels import cross_speed
from conic_planner.model.costs import References, Weights, rate_term_present, weighted_total
from conic_planner.model.options import ExtendedOptions, extended_terms
from conic_planner.model.uncertainty import robust_bound, robust_margin_of
from conic_planner.planning.plans import into_cone, make_plan
from conic_planner.planning.results import ConePlan
from conic_planner.socp.program import cone_program
from conic_planner.socp.solvers import RowSolvers, SolveOutcome, solve_program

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

    The rows are :func:`~conic_planner.socp.program.cone_program`'s for one cone
    (its variables and length scale are listed there); ``transverse`` is
    ``‖vt‖ sin φ`` [m/s].
    """
    geometry = geometry or ConeGeometry.of(cone)
    program = cone_program(
        [cone],
        host,
        threat,
        np.zeros(3),
        weights,
        refs,
        min_standoff,
        options,
        speed=transverse,
        with_rate=with_rate,
        on_axis=on_axis,
    )
    if isinstance(program, str):
        return SolveOutcome.failure("infeasible", program)
    if solvers is None:
        solvers = RowSolvers(settings)
    elif not isinstance(solvers, RowSolvers):
        raise InputError(
            f"solvers must be a conic_planner.socp.solvers.RowSolvers, got {type(solvers).__name__}"
        )
    outcome = solve_program(program, solvers)
    unc = options.uncertainty
    if unc is not None and outcome.status == "infeasible":
        R = robust_bound(geometry, unc, cone.normal)[0]
        message = (
            f"no position in this cone keeps every apex of the threat's confidence "
            f"ellipsoid (κ = {unc.kappa:.3g}) in front of the region: seen on the "
            f"background plane the uncertainty is R = {R:.3g} of the region's size"
            + (" (≥ 1: the robust set is empty)" if R >= 1.0 else "")
        )
        outcome = replace(outcome, message=message)
    return outcome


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
        inside = point_margin(cone, host.tolist()) >= 0.0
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
        X = tuple(outcome.X.tolist())
        margin = point_margin(cone, X)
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
