"""Planner speed, measured side by side: ``python benchmarks/bench_planner.py``.

Targets (issue #4), all on the same inputs in this one run:

- Ex V (Scene B, 2 cones, rate term active): ``Planner.plan`` at least 30x faster
  than building and solving the cvxpy problem per call, and at least 10x faster
  than single-start SLSQP from the axis point (the paper's fmincon way);
- growth of ``plan()`` with 1, 2, 8, 32 and 128 cones;
- overhead: ``plan()`` wall time over Clarabel's own reported solve time, ≤ 2.5.

It also prints how often the NLP baselines fail or stop at a worse point than
the SOCP on random instances (``--nlp-trials``, default 200).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from _timing import median_s

from conic_planner import Ellipse, Planner, paper
from conic_planner.baselines import plan_nlp, solve_cone_nlp
from conic_planner.model import ConeModel


def cvxpy_per_call(planner, ellipses, host, threat, velocity, dt):
    """What a user without the fast path writes: build each cone's cvxpy problem
    (DCP check included) and solve it with Clarabel, on every call."""
    out = []
    for cone in planner.cones(ellipses, threat, velocity, dt):
        model = ConeModel(ConeModel.needs_rate(cone, velocity, planner.weights))
        model.update(cone, host, threat, velocity, planner.weights, planner.refs)
        model.problem.solve(solver="CLARABEL")
        out.append(model.problem.value)
    return out


def cvxpy_resolve(planner, ellipses, host, threat, velocity, dt):
    """cvxpy's own DPP re-solve: parameters updated, ``Problem.solve`` per cone."""
    out = []
    for cone in planner.cones(ellipses, threat, velocity, dt):
        problem = planner.model(cone, host, threat, velocity)
        problem.solve(solver="CLARABEL")
        out.append(problem.value)
    return out


def ex_v(repeat: int) -> bool:
    ex = paper.EXAMPLES[4]
    args = (ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights)
    result = planner.plan(*args)
    assert all(c.terms.rate > 0 for c in result.cones), "Ex V must exercise the rate term"
    t_plan = median_s(lambda: planner.plan(*args), repeat)
    solver = float(
        np.median([sum(c.solver_time for c in planner.plan(*args).cones) for _ in range(repeat)])
    )
    t_build = median_s(lambda: cvxpy_per_call(planner, *args), max(10, repeat // 20))
    t_resolve = median_s(lambda: cvxpy_resolve(planner, *args), max(10, repeat // 10))
    t_slsqp = median_s(lambda: plan_nlp(planner, *args, method="SLSQP"), max(10, repeat // 20))
    t_trust = median_s(lambda: plan_nlp(planner, *args, method="trust-constr"), 5)
    print("Ex V (Scene B, 2 cones, rate term active), median wall time per plan:")
    rows = [
        ("Planner.plan (compiled Clarabel path)", t_plan, None),
        ("cvxpy: build + solve per call", t_build, 30.0),
        ("cvxpy: DPP re-solve (Problem.solve)", t_resolve, None),
        ("SLSQP, single start from the axis point", t_slsqp, 10.0),
        ("trust-constr, single start", t_trust, None),
    ]
    ok = True
    for name, t, target in rows:
        ratio = t / t_plan
        mark = (
            ""
            if target is None
            else f"  (target ≥ {target:g}x: {'met' if ratio >= target else 'MISSED'})"
        )
        ok &= target is None or ratio >= target
        print(f"  {name:<42}{t * 1e3:9.3f} ms  {ratio:8.1f}x plan(){mark}")
    overhead = t_plan / solver
    ok &= overhead <= 2.5
    fresh = fresh_clarabel_time(planner, *args, repeat=max(20, repeat // 10))
    verdict = "met" if overhead <= 2.5 else "MISSED"
    print(f"  time inside Clarabel (update + solve, 2 cones){solver * 1e3:8.3f} ms")
    print(f"  Clarabel's own solve_time, fresh solver/cone{fresh * 1e3:9.3f} ms")
    print(f"  plan() / time inside Clarabel = {overhead:.2f} (target ≤ 2.5: {verdict})")
    return ok


def fresh_clarabel_time(planner, ellipses, host, threat, velocity, dt, repeat):
    """Clarabel's own reported ``solve_time`` for the same data on a new solver per
    cone (it is only trustworthy without ``update()``: Clarabel.rs#233)."""
    import clarabel

    from conic_planner.costs import rate_speed

    speed = rate_speed(planner.camera.optical_axis, velocity)
    totals = []
    for _ in range(repeat):
        total = 0.0
        for cone in planner.cones(ellipses, threat, velocity, dt):
            compiled = planner._model_for(speed)
            values = compiled.model.values(
                cone, host, threat, velocity, planner.weights, planner.refs, speed
            )
            q, a_data, b = compiled._data(values)
            A = compiled._map.A_pattern.copy()
            A.data = a_data
            solver = clarabel.DefaultSolver(
                compiled._P, q, A, b, list(compiled._map.cones), compiled.settings
            )
            total += solver.solve().solve_time
        totals.append(total)
    return float(np.median(totals))


def growth(repeat: int) -> bool:
    rng = np.random.default_rng(0)
    pool = [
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
    planner = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, (0.25, 0.25, 0.25, 0.25))
    print("\nGrowth with the number of cones (Ex V's threat motion, random ellipses):")
    print(f"  {'cones':>5} {'plan()':>11} {'per cone':>10} {'Clarabel':>11} {'plan/Clarabel':>14}")
    print("  (Clarabel: time inside Clarabel's update + solve, summed over the cones)")
    ok = True
    for n in (1, 2, 8, 32, 128):
        ell = pool[:n]
        args = (ell, paper.HOST, paper.THREAT, (0, -5, 2), 1.0)
        reps = max(5, repeat // n)
        t = median_s(lambda args=args: planner.plan(*args), reps)
        solver = float(
            np.median([sum(c.solver_time for c in planner.plan(*args).cones) for _ in range(reps)])
        )
        ok &= t / solver <= 2.5
        ms = (t * 1e3, t / n * 1e3, solver * 1e3)
        print(f"  {n:>5} {ms[0]:9.3f}ms {ms[1]:8.3f}ms {ms[2]:9.3f}ms {t / solver:13.2f}")
    return ok


def nlp_statistics(trials: int) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from conftest import random_scenario  # the tests' random non-identity poses

    configs = [("SLSQP", 1), ("SLSQP", 8), ("trust-constr", 1)]
    counts = {c: {"agree": 0, "worse": 0, "failed": 0, "better": 0} for c in configs}
    shortfall = dict.fromkeys(configs, 0.0)  # the largest J_nlp − J_socp seen
    n = 0
    for seed in range(trials):
        rng = np.random.default_rng(7000 + seed)
        s = random_scenario(rng)
        w = rng.dirichlet([1, 1, 1, 1])
        planner = Planner(s.camera, s.lam, (w[0] + 0.2, w[1], w[2], w[3]))
        plan = planner.plan([s.ellipse], s.host, s.threat, s.velocity, s.dt).cones[0]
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
                s.velocity,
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
        worst = shortfall[(method, starts)]
        print(f"  {method + f', {starts} start(s)':<26}{runs:>6}{cells}  {worst:.3g}")
    print("  agree: |J_nlp − J_socp| ≤ 1e-5; worse: J_nlp > J_socp + 1e-5 (stopped early);")
    print("  failed: no converged point; better: J_nlp < J_socp − 1e-6 (never expected).")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=400)
    parser.add_argument("--nlp-trials", type=int, default=200)
    args = parser.parse_args()
    ok = ex_v(args.repeat)
    ok &= growth(args.repeat)
    if args.nlp_trials:
        nlp_statistics(args.nlp_trials)
    print("\nall targets met" if ok else "\na target was missed")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
