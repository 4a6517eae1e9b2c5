"""The planner's options: what each costs in time, and how conservative the robust
cone is. ``python benchmarks/bench_options.py``

1. ``Planner.plan`` under each option beside the default path, on the same random
   scenarios in this one run (median wall time per plan, and the ratio). The
   options go through a general Clarabel standard form (one solver set up per
   cone), the default through the lean updated one; there is no speed target.
2. The robust condition's conservatism. For a point X on a cone's axis and a
   covariance Σ, the largest scale s such that X stays in the cone of every apex
   of the ellipsoid ``{e : eᵀ(s²Σ)⁻¹e ≤ κ²}`` is found twice by bisection: by the
   bound (:func:`conic_planner.planning.extended.robust_margin` ≥ 0) and by ray casting
   through 2,000 apexes on the ellipsoid's surface (the truth, to sampling). The
   ratio bound/truth is ≤ 1 (a sufficient condition) and says how much of the
   admissible uncertainty the bound gives away.
"""

from __future__ import annotations

import numpy as np
from _timing import median_s, run_benchmark

from conic_planner import ApexUncertainty, FlightCost, Planner, scenarios
from conic_planner.model.uncertainty import robust_margin

WEIGHTS = (0.4, 0.3, 0.2, 0.1)


def timing() -> None:
    rng = np.random.default_rng(1)
    cases = [scenarios.random_scenario(rng, n_ellipses=4) for _ in range(10)]
    variants = {
        "default (eq. (9), (10))": ({}, {}),
        "robustness='cross_section'": ({"robustness": "cross_section"}, {}),
        "flight_cost=(1, 3, 0.5)": ({"flight_cost": FlightCost(1, 3, 0.5)}, {}),
        "background_ranges (4 λ_i)": ({}, {"ranges": True}),
        "threat_covariance": ({}, {"cov": True}),
    }
    print("Planner.plan, 4 cones, 10 random scenarios, median per plan:")
    base = None
    for name, (ctor, call) in variants.items():
        times = []
        for s in cases:
            planner = Planner(s.camera, s.background_range, WEIGHTS, **ctor)
            kw = {}
            if call.get("ranges"):
                kw["background_ranges"] = [s.background_range * f for f in (0.9, 1.0, 1.1, 1.2)]
            if call.get("cov"):
                depth = float(s.camera.optical_axis @ (s.threat - s.camera.position))
                kw["threat_covariance"] = (0.01 * depth) ** 2 * np.eye(3)
            times.append(median_s(lambda p=planner, s=s, kw=kw: p.plan(*s.plan_args(), **kw), 30))
        t = float(np.median(times))
        base = base or t
        print(f"  {name:<30}{t * 1e3:8.3f} ms  {t / base:6.2f}x default")


def largest_scale(ok, hi=1.0) -> float:
    """The largest s in (0, hi·2^k] with ok(s), by doubling then bisection."""
    lo = 0.0
    while ok(hi) and hi < 1e6:
        lo, hi = hi, 2 * hi
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def conservatism(count: int = 40) -> None:
    rng = np.random.default_rng(3)
    ratios = []
    while len(ratios) < count:
        s = scenarios.random_scenario(rng)
        planner = Planner(s.camera, s.background_range)
        (cone,) = planner.cones(s.ellipses, s.threat, s.threat_velocity, s.dt)
        A = rng.normal(size=(3, 3))
        cov = A @ A.T / 3 + 0.05 * np.eye(3)
        X = cone.apex + rng.uniform(0.3, 3.0) * (cone.apex - cone.center)  # on the axis
        z = rng.normal(size=(2000, 3))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        w, V = np.linalg.eigh(cov)
        surface = ApexUncertainty(cov).kappa * z @ (V @ np.diag(np.sqrt(w)) @ V.T).T
        n = s.camera.R[2]

        def truth(scale, X=X, cone=cone, surface=surface, n=n, s=s):
            apexes = cone.apex + scale * surface
            depth_X = n @ (X - s.camera.position)
            depth_a = (apexes - s.camera.position) @ n
            if np.any(depth_a <= depth_X):
                return False
            t = (s.background_range - depth_X) / (depth_a - depth_X)
            P = X + t[:, None] * (apexes - X)
            u = (P - cone.center) @ np.linalg.pinv(cone.directrix).T
            return bool(np.all(np.linalg.norm(u, axis=1) <= 1.0))

        def bound(scale, X=X, cone=cone, cov=cov):
            return robust_margin(X, cone, ApexUncertainty(scale**2 * cov)) >= 0.0

        s_true = largest_scale(truth)
        if s_true <= 0:
            continue
        ratios.append(largest_scale(bound, s_true) / s_true)
    r = np.array(ratios)
    print(
        f"\nRobust cone, {count} random poses and covariances, X on the axis:"
        f"\n  admissible uncertainty scale, bound / ray casting: median {np.median(r):.2f}, "
        f"worst {r.min():.2f}, best {r.max():.2f} (≤ 1: the bound is sufficient)"
    )
    if r.max() > 1.0 + 1e-6:
        print("  MISSED: the bound admitted more than ray casting allows")


def main() -> int:
    timing()
    conservatism()
    return 0


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_options.py", "Options of the model"))
