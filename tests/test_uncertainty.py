"""The uncertain apex: the robust bound against NumPy's pseudo-inverse and SVD, kept
per cone, and the covariance checks against NumPy's."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import WEIGHTS, outside_scenarios, random_covariance

from conic_planner import (
    ApexUncertainty,
    InputError,
    Planner,
)
from conic_planner.geometry.cone import ConeGeometry
from conic_planner.model.uncertainty import chi2_quantile_3


def test_cone_geometry_and_robust_bound_against_numpy(rng):
    # M⁺ and σ_min(M) come from M's 2 × 2 Gram matrix in closed form, ‖M⁺PΣ^½‖₂ from
    # a 2 × 2 eigenvalue: against NumPy's pinv and SVD and the docs' formula with
    # a Cholesky root (any root gives the same norm), on random cones (axis ratios
    # up to 50) and covariances; to 1e-9 relative (the closed forms lose no more
    # than the Gram matrix's condition number, ≤ 50² here, times round-off).
    from conic_planner.model.uncertainty import robust_bound

    checked = 0
    for s in outside_scenarios(31, 10):
        planner = Planner(s.camera, s.background_range, WEIGHTS)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        g = ConeGeometry.of(cone)
        M, n = cone.directrix, cone.normal
        np.testing.assert_allclose(g.pinv, np.linalg.pinv(M), rtol=1e-9, atol=1e-12)
        b_min = np.linalg.svd(M, compute_uv=False)[-1]
        assert g.b_min == pytest.approx(b_min, rel=1e-9)
        cov = random_covariance(rng, rng.uniform(0.1, 5.0))
        unc = ApexUncertainty(cov, 0.9)
        R, eps = robust_bound(g, unc, n)
        kappa = np.sqrt(chi2_quantile_3(0.9))
        P = np.eye(3) - np.outer(n, n)
        L = np.linalg.cholesky(cov)
        rho_n = kappa * np.sqrt(n @ cov @ n)
        want = kappa * np.linalg.norm(np.linalg.pinv(M) @ P @ L, 2) + g.tan_u * rho_n
        assert R == pytest.approx(want, rel=1e-9)
        assert eps == pytest.approx(rho_n / g.D, rel=1e-12)
        checked += 1
    assert checked == 10


def test_the_robust_bound_is_kept_per_cone_and_recomputed_for_a_writable_normal(rng):
    # A plan asks for (R, ε) of a cone three times (the host's check, the SOCP, the
    # point's check): the uncertainty keeps it per cone. Kept or not, it is the
    # bound computed afresh (the docs' formula above), and a normal that could
    # change under it (a writable array) is never kept.
    from conic_planner.model.uncertainty import compute_robust_bound, robust_bound

    s = next(iter(outside_scenarios(41, 1)))
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
    g = ConeGeometry.of(cone)
    unc = ApexUncertainty(random_covariance(rng, 2.0), 0.95)
    first = robust_bound(g, unc, cone.normal)
    assert first == compute_robust_bound(g, unc, cone.normal)
    assert robust_bound(g, unc, cone.normal) is first  # kept
    other = ApexUncertainty(random_covariance(rng, 4.0), 0.95)
    assert (
        robust_bound(g, other, cone.normal) == compute_robust_bound(g, other, cone.normal) != first
    )
    n = np.array(cone.normal)  # writable
    assert robust_bound(g, unc, n) == first
    n += [0.2, -0.3, 0.1]  # another direction (−n would give the same bound)
    n /= np.linalg.norm(n)
    fresh = compute_robust_bound(g, unc, n)
    assert fresh != first and robust_bound(g, unc, n) == fresh


def test_the_covariance_checks_are_numpys(rng):
    # ApexUncertainty tests symmetry entry by entry in scalars: the verdict of
    # np.allclose(S, Sᵀ, rtol=1e-9, atol=1e-12·max|S|), on covariances made just
    # symmetric enough and just not (an off-diagonal pair apart by 0.5× and 2× the
    # tolerance); and Σ^½, from the check's one eigendecomposition, squares to Σ.
    for _ in range(200):
        S = random_covariance(rng, rng.uniform(1e-3, 1e3))
        i, j = sorted(rng.choice(3, 2, replace=False))
        scale = np.abs(S).max()
        tol = 1e-12 * scale + 1e-9 * abs(S[j, i])
        S[i, j] = S[j, i] + rng.choice([-1, 1]) * rng.choice([0.5, 2.0]) * tol
        want = np.allclose(S, S.T, rtol=1e-9, atol=1e-12 * scale)
        try:
            unc = ApexUncertainty(S)
        except InputError as exn:
            assert not want and "symmetric" in str(exn)
            continue
        assert want
        root = unc.root
        np.testing.assert_allclose(root @ root, unc.covariance, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(root, root.T, rtol=0, atol=1e-14 * np.sqrt(scale))


def test_an_uncertainty_held_across_many_cones_keeps_few_bounds(rng):
    # A caller may hold one ApexUncertainty for a long run (robust_margin, the NLP
    # baselines): it keeps the bounds of at most KEPT_BOUNDS cones, not of all.
    from conic_planner.model.uncertainty import KEPT_BOUNDS, robust_bound

    s = next(iter(outside_scenarios(43, 1)))
    planner = Planner(s.camera, s.background_range, WEIGHTS)
    unc = ApexUncertainty(random_covariance(rng, 1.0))
    for _ in range(KEPT_BOUNDS + 40):
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)  # new cones
        robust_bound(ConeGeometry.of(cone), unc, cone.normal)
        assert unc.kept_bounds <= KEPT_BOUNDS
