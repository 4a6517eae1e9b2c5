"""Planner speed, measured side by side: ``python benchmarks/bench_planner.py``.

Every ratio is measured in this one run, on the same inputs, through the public
API and this script's own helpers. Targets:

- Ex V (Scene B, 2 cones, rate term active): ``Planner.plan`` at least 30x faster
  than building and solving the cvxpy problem per call, and at least 10x faster
  than single-start SLSQP from the axis point (the paper's fmincon way);
- a new camera pose on every call costs at most 1.15x a fixed pose;
- ``plan()`` over the time inside Clarabel's calls: ≤ 1.6 for 1–2 cones and ≤ 1.3
  for 8, 32 and 128 cones;
- beside it, Clarabel alone on this script's own lean formulation of the same
  cones (written here from the model's equations, one fresh solver per cone).

It also prints how often the NLP baselines fail or stop at a worse point than
the SOCP on random instances (``--nlp-trials``, default 200), and what two
Clarabel settings change.
"""

from __future__ import annotations

import argparse
import math
import time

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp
from _timing import median_s, report, run_benchmark

from conic_planner import ConeModel, Ellipse, Planner, paper, scenarios
from conic_planner.fixtures.baselines import plan_nlp, solve_cone_nlp
from conic_planner.socp.solvers import clarabel_settings

MISSED: list[str] = []


def verdict(name: str, ok: bool) -> str:
    if not ok:
        MISSED.append(name)
    return "met" if ok else f"MISSED: {name}"


def cvxpy_per_call(planner, ellipses, host, threat, velocity, dt):
    """What a user without the fast path writes: build each cone's cvxpy problem
    (DCP check included) and solve it with Clarabel, on every call."""
    out = []
    for cone in planner.cones(ellipses, threat, velocity, dt):
        model = ConeModel(planner.rate_term_present(cone, velocity))
        model.update(cone, host, threat, velocity, planner.weights, planner.refs)
        model.problem.solve(solver=cp.CLARABEL)
        out.append(model.problem.value)
    return out


def cvxpy_resolve(problems):
    """cvxpy's own DPP re-solve of problems already built (``Problem.solve``)."""
    return [p.solve(solver=cp.CLARABEL) for p in problems]


def lean_clarabel(planner, ellipses, host, threat, velocity, dt, settings=None):
    """Clarabel alone on this script's own lean formulation of each cone's SOCP,
    written from the docs' model: variables (X, t, r, ρ), the cone
    ‖H(X − X̂t)‖ ≤ −nᵀ(X − X̂t), the stand-off nᵀ(X − X̂t) ≤ −σ, ‖X − Xh‖ ≤ t,
    ‖X − Xt‖ ≤ r and ρ(1 − r/λ) ≥ 1; a fresh solver per cone, set-up included.
    Returns (wall time of Clarabel's set-up and solve, summed [s], objectives)."""
    w, refs = planner.weights, planner.refs
    total, objectives = 0.0, []
    for cone in planner.cones(ellipses, threat, velocity, dt):
        n, a, H = cone.normal, cone.apex, cone.soc_matrix
        speed = float(np.linalg.norm(np.cross(n, velocity)))
        rate = w.rate * speed > 0
        nv = 6 if rate else 4
        q = np.zeros(nv)
        q[:3] = w.robustness * cone.equivalent_radius / refs.r_ref * cone.axial_gradient
        q[3] = w.proximity / refs.d_ref
        A, b = [], []
        A.append(np.r_[n, np.zeros(nv - 3)])
        b.append(n @ a - planner.min_standoff)  # nonneg
        A.append(np.r_[0, 0, 0, -1, np.zeros(nv - 4)])
        b.append(0.0)
        for i in range(3):
            A.append(np.r_[-np.eye(3)[i], np.zeros(nv - 3)])
            b.append(-host[i])
        A.append(np.r_[n, np.zeros(nv - 3)])
        b.append(n @ a)
        for i in range(2):
            A.append(np.r_[-H[i], np.zeros(nv - 3)])
            b.append(-H[i] @ a)
        cones = [clarabel.NonnegativeConeT(1), clarabel.SecondOrderConeT(4)]
        cones.append(clarabel.SecondOrderConeT(3))
        if rate:
            lam = cone.background_range
            q[5] = w.rate * speed / refs.v_ref
            A.append(np.r_[0, 0, 0, 0, -1, 0])
            b.append(0.0)
            for i in range(3):
                A.append(np.r_[-np.eye(3)[i], 0, 0, 0])
                b.append(-threat[i])
            A += [np.r_[0, 0, 0, 0, 1 / lam, -1], np.zeros(6), np.r_[0, 0, 0, 0, -1 / lam, -1]]
            b += [1.0, 2.0, -1.0]
            cones += [clarabel.SecondOrderConeT(4), clarabel.SecondOrderConeT(3)]
        s = settings or clarabel_settings()
        A, b, P = sp.csc_matrix(np.array(A)), np.array(b), sp.csc_matrix((nv, nv))
        t0 = time.perf_counter()
        sol = clarabel.DefaultSolver(P, q, A, b, cones, s).solve()
        total += time.perf_counter() - t0
        objectives.append(sol.obj_val)
    return total, objectives


def ex_v(repeat: int) -> None:
    ex = paper.EXAMPLES[4]
    args = (ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    result = planner.plan(*args)
    assert all(c.terms.rate > 0 for c in result.cones), "Ex V must exercise the rate term"
    t_plan = median_s(lambda: planner.plan(*args), repeat)
    clarabel_time = float(
        np.median([sum(c.clarabel_time for c in planner.plan(*args).cones) for _ in range(repeat)])
    )
    problems = [
        planner.model(c.cone, paper.HOST, paper.THREAT, ex.threat_velocity) for c in result.cones
    ]
    t_build = median_s(lambda: cvxpy_per_call(planner, *args), max(10, repeat // 20))
    t_resolve = median_s(lambda: cvxpy_resolve(problems), max(10, repeat // 10))
    t_slsqp = median_s(lambda: plan_nlp(planner, *args, method="SLSQP"), max(10, repeat // 20))
    t_trust = median_s(lambda: plan_nlp(planner, *args, method="trust-constr"), 5)
    print("Ex V (Scene B, 2 cones, rate term active), median wall time per plan:")
    rows = [
        ("Planner.plan (Clarabel, standard form)", t_plan, None),
        ("cvxpy: build + solve per call", t_build, 30.0),
        ("cvxpy: DPP re-solve (Problem.solve)", t_resolve, None),
        ("SLSQP, single start from the axis point", t_slsqp, 10.0),
        ("trust-constr, single start", t_trust, None),
    ]
    for name, t, target in rows:
        ratio = t / t_plan
        mark = (
            "" if target is None else f"  (target ≥ {target:g}x: {verdict(name, ratio >= target)})"
        )
        print(f"  {name:<42}{t * 1e3:9.3f} ms  {ratio:8.1f}x plan(){mark}")
    lean = np.median([lean_clarabel(planner, *args)[0] for _ in range(max(20, repeat // 10))])
    print(f"  time inside Clarabel's calls (plan(), update + solve){clarabel_time * 1e3:8.3f} ms")
    print(f"  Clarabel alone, lean formulation, fresh solver/cone {lean * 1e3:8.3f} ms")
    ratio = t_plan / clarabel_time
    mark = verdict("Ex V plan/Clarabel", ratio <= 1.6)
    print(f"  plan() / time inside Clarabel = {ratio:.2f} (target ≤ 1.6: {mark})")


def pose_per_call(repeat: int) -> None:
    rng = np.random.default_rng(5)
    s = scenarios.random_scenario(rng, n_ellipses=2)
    planner = Planner(s.camera, s.background_range, (0.4, 0.2, 0.2, 0.2))
    # Small rotations of the camera about its own centre keep the threat in view.
    cams = []
    for _ in range(64):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0, 0.01)
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        dR = np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
        cams.append(s.camera.with_pose(R=dR @ s.camera.R))
    fixed = median_s(lambda: planner.plan(*s.plan_args()), repeat)
    it = iter(range(10**9))
    per_call = median_s(lambda: planner.plan(*s.plan_args(), camera=cams[next(it) % 64]), repeat)
    ratio = per_call / fixed
    print("\nCamera pose per call (2 cones, random pose; 64 poses in turn):")
    print(
        f"  fixed pose {fixed * 1e3:.3f} ms, a new pose every call {per_call * 1e3:.3f} ms:"
        f" {ratio:.2f}x (target ≤ 1.15x: {verdict('pose per call', ratio <= 1.15)})"
    )


def pool_of_ellipses():
    rng = np.random.default_rng(0)
    return [
        Ellipse(
            rng.uniform(20, 236),
            rng.uniform(20, 236),
            a,
            rng.uniform(5, a),
            rng.uniform(-90, 90),
            rng.uniform(150, 255),
        )
        for a in rng.uniform(8, 40, 128)
    ]


def growth(repeat: int, settings=None, label="default settings") -> dict:
    pool = pool_of_ellipses()
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, clarabel_settings=settings)
    print(f"\nGrowth with the number of cones (Ex V's threat motion, random ellipses; {label}):")
    head = ("cones", "plan()", "per cone", "Clarabel", "lean", "plan/Clarabel")
    print("  " + " ".join(f"{h:>{w}}" for h, w in zip(head, (5, 10, 9, 10, 10, 14), strict=True)))
    print("  (Clarabel: inside plan()'s update + solve calls; lean: this script's own formulation,")
    print("   a fresh Clarabel solver per cone, its set-up + solve)")
    out = {}
    for n in (1, 2, 8, 32, 128):
        args = (pool[:n], paper.HOST, paper.THREAT, (0, -5, 2), 1.0)
        reps = max(10, repeat // n)
        t = median_s(lambda args=args: planner.plan(*args), reps)
        inside = float(
            np.median(
                [sum(c.clarabel_time for c in planner.plan(*args).cones) for _ in range(reps)]
            )
        )
        lean = float(
            np.median(
                [
                    lean_clarabel(planner, *args, settings=settings)[0]
                    for _ in range(max(3, reps // 4))
                ]
            )
        )
        target = 1.6 if n <= 2 else 1.3
        ratio = t / inside
        out[n] = (t, inside)
        line = (
            f"  {n:>5} {t * 1e3:8.3f}ms {t / n * 1e3:7.3f}ms {inside * 1e3:8.3f}ms"
            f" {lean * 1e3:8.3f}ms {ratio:13.2f}"
        )
        if settings is None:  # the targets are for the default settings
            mark = verdict(f"plan/Clarabel, {n} cones", ratio <= target)
            line += f"  (target ≤ {target:g}: {mark})"
        print(line)
    return out


def nlp_statistics(trials: int) -> None:
    configs = [("SLSQP", 1), ("SLSQP", 8), ("trust-constr", 1)]
    counts = {c: {"agree": 0, "worse": 0, "failed": 0, "better": 0} for c in configs}
    shortfall = dict.fromkeys(configs, 0.0)  # the largest J_nlp − J_socp seen
    n = 0
    for seed in range(trials):
        rng = np.random.default_rng(7000 + seed)
        s = scenarios.random_scenario(rng)
        w = rng.dirichlet([1, 1, 1, 1])
        planner = Planner(s.camera, s.background_range, (w[0] + 0.2, w[1], w[2], w[3]))
        plan = planner.plan(*s.plan_args()).cones[0]
        if not plan.found or plan.inside:
            continue
        n += 1
        for method, starts in configs:
            if method == "trust-constr" and seed % 4:
                continue  # a quarter of the trials: trust-constr is slow
            nlp = solve_cone_nlp(
                planner,
                plan.cone,
                s.host,
                s.threat,
                s.threat_velocity,
                method=method,
                starts=starts,
                seed=seed,
            )
            c = counts[(method, starts)]
            if not nlp.found:
                c["failed"] += 1
            elif nlp.cost < plan.cost - 1e-6:
                c["better"] += 1
            elif nlp.cost > plan.cost + 1e-5:
                c["worse"] += 1
                shortfall[(method, starts)] = max(shortfall[(method, starts)], nlp.cost - plan.cost)
            else:
                c["agree"] += 1
    print(f"\nNLP baselines against the SOCP on {n} random instances (random poses, intrinsics,")
    print("ellipses, threat motion and weights; hosts outside the cone):")
    head = "".join(f"{h:>8}" for h in ("agree", "worse", "failed", "better"))
    print(f"  {'baseline':<26}{'runs':>6}{head}  largest shortfall in J")
    for (method, starts), c in counts.items():
        runs = sum(c.values())
        cells = "".join(f"{c[k]:>8}" for k in ("agree", "worse", "failed", "better"))
        name = f"{method}, {starts} start(s)"
        print(f"  {name:<26}{runs:>6}{cells}  {shortfall[(method, starts)]:.3g}")
    print("  agree: |J_nlp − J_socp| ≤ 1e-5; worse: J_nlp > J_socp + 1e-5 (stopped early);")
    print("  failed: no converged point; better: J_nlp < J_socp − 1e-6 (never expected).")
    if any(c["better"] for c in counts.values()):
        MISSED.append("an NLP beat the SOCP")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=400)
    parser.add_argument("--nlp-trials", type=int, default=200)
    args = parser.parse_args()
    ex_v(args.repeat)
    pose_per_call(args.repeat)
    base = growth(args.repeat)
    for name in ("iterative_refinement_enable", "equilibrate_enable"):
        alt = growth(args.repeat // 2, clarabel_settings(**{name: False}), f"{name}=False")
        change = [alt[n][1] / base[n][1] for n in (1, 8, 128)]
        print(
            f"  time inside Clarabel with {name}=False: "
            + ", ".join(f"{c:.2f}x" for c in change)
            + " of the default (1, 8, 128 cones)"
        )
    if args.nlp_trials:
        nlp_statistics(args.nlp_trials)
    return report(MISSED)


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_planner.py", "Planner speed"))
