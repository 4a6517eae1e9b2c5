"""Does planning the perspective keep the threat against bright background?
``python benchmarks/bench_closed_loop.py [--random N] [--steps K]``

Every policy (hover, follow, cone, cone-horizon) flies the presets under constant,
random and weave motion, and hover, follow and cone fly N seeded ``random``
scenarios (random walls, threat starts and velocities). Per policy it prints
``good_fraction_after(3 s)`` (mean and worst), contrast, detection rate, path
length and the policy's planning time (p99); and the time of one loop step.

Each preset, motion and policy runs with ``--preset-seeds`` seeds (sensor noise and
the random motions' draws), and the tables give the mean and the worst.

Targets: ``cone`` ≥ 0.95 after 3 s (the mean over the seeds) on every
preset under constant motion and ≥ 0.85 under random and weave; on the random scenarios on average
≥ 0.5 above ``follow``; the limits and the stand-off held at every step of every
run; ``cone``'s detection rate above ``follow``'s on every preset where ``follow``
starts on dark background (where ``follow`` detects the threat in every frame, as on
the gradient's mid-gray dark half, no rate can be above it: ``cone``'s must be 1 too);
one step ≤ 3 ms median, and a 60 s run (600 steps) ≤ 2 s in the pipeline. Misses are
named.

``cone`` is the loop's default: cones robust to the filter's predicted covariance
(``robust_cones``, 95 %), each plan's background point held behind the filter's
latest estimate every step (``anchor="estimate"``). The ``cone`` policy again
following each plan's reference as planned (``cone/plan``); the planner's options
in the loop: with the paper's nominal cones (``cone/nominal``), with
``robustness="cross_section"`` on nominal cones (``cone/cross``), and with both
(``cone/both``), on every preset and motion and on the random scenarios, so that
the tables show what each does (no target).

Small bright regions and photographs (``--sections small``): the drawn worlds
``stars`` and ``windows`` (regions 3–10 px across at the ranges flown) and five
public-domain photographs (tests/data/photos) as walls, under constant motion, for
the ideal host (it knows the threat and the wall, benchmarks/_ideal.py), ``follow``,
``cone`` and ``cone-horizon``, with the causes of the bad steps of each world's worst
``cone`` run (:data:`~conic_planner.sim.metrics.BAD_CAUSES`). Targets: ``cone`` ≥ 0.95
on each small-region world and ≥ 0.90 on each photograph where the ideal host
reaches ≥ 0.95, and ``cone`` − ``follow`` ≥ +0.3 on average over them.

Teams and faults (``--sections teams,faults``): per preset, ``cone`` ×1, ``cone`` ×2 and
``team`` ×2 under ``constant`` and ``evasive`` motion, ``covered_fraction`` after
3 s (mean and worst over ``--seeds`` seeded threat starts, ≥ 20); and the
``cone`` policy's ``good_fraction`` after 3 s under each fault at 5, 20 and 50 %
(delay: 1, 2, 5 frames) over the same seeds. Targets: ``team`` ×2 ≥ 0.9 covered
under constant motion on every preset with two distinct bright regions in reach;
under evasive motion ``team`` ×2 ≥ ``cone`` ×2 + 0.1 on average; with 20 % dropped
frames or 5 % outliers ``cone`` keeps ≥ 0.9 of its fault-free good fraction.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from _timing import report, run_benchmark

from conic_planner.sim import PRESETS, Background, SimConfig, simulate

MISSED: list[str] = []

#: The cone policy under the planner's options (SimConfig fields), and ``team/1``: the
#: team policy with one host, which is the cone policy with the team's damping of
#: region switches (its current region costs ``switch_cost`` less at a re-plan).
VARIANTS = {
    "cone": {},
    "cone/plan": {"anchor": "plan"},
    "cone/nominal": {"robust_cones": False},
    "cone/cross": {"robustness": "cross_section", "robust_cones": False},
    "cone/both": {"robustness": "cross_section"},
    "team/1": {"policy": "team"},
}


def check_limits(result) -> bool:
    cfg, log = result.config, result.log
    v = np.array([[r["host_vx"], r["host_vy"], r["host_vz"]] for r in log])
    a = np.array([[r["accel_x"], r["accel_y"], r["accel_z"]] for r in log])
    p = np.array([[r["host_x"], r["host_y"], r["host_z"]] for r in log])
    t = np.array([[r["threat_x"], r["threat_y"], r["threat_z"]] for r in log])
    return bool(
        np.abs(v).max() <= cfg.max_speed + 1e-9
        and np.abs(a).max() <= cfg.max_accel + 1e-9
        and np.linalg.norm(p - t, axis=1).min() >= cfg.min_standoff
    )


#: Presets with two distinct bright regions within reach (the team target's).
TWO_REGIONS = ("scene-a", "scene-b", "scene-c", "skyline")


def seeded_starts(count: int):
    """``count`` seeded threat starts and velocities (the same for every policy)."""
    rng = np.random.default_rng(11)
    for k in range(count):
        threat = (
            float(rng.uniform(-10, 10)),
            float(rng.uniform(-10, 10)),
            float(rng.uniform(40, 80)),
        )
        yield k, threat, tuple(float(x) for x in rng.normal(0, 2.0, 3))


def teams(steps: int, seeds: int) -> None:
    print(f"\nTeams: covered after 3 s over {seeds} seeded threat starts")
    runs = (("cone", 1), ("cone", 2), ("team", 2))
    head = "".join(f"{p} x{n}".rjust(16) for p, n in runs)
    print(f"  {'preset':<10}{'motion':<10}{head}   (mean / worst)")
    evasive_gain = []
    presets = [p for p in PRESETS if p not in ("random", *SMALL)]
    for preset in presets:
        for motion in ("constant", "evasive"):
            cells = {}
            for policy, n in runs:
                covered = []
                for k, threat, velocity in seeded_starts(seeds):
                    config = SimConfig(
                        scenario=preset,
                        motion=motion,
                        policy=policy,
                        hosts=n,
                        seed=k,
                        steps=steps,
                        threat=threat,
                        threat_velocity=velocity,
                    )
                    covered.append(simulate(config).metrics.covered_fraction_after(3))
                cells[policy, n] = (float(np.mean(covered)), float(np.min(covered)))
            line = "".join(f"{m:9.2f} /{w:5.2f}" for m, w in cells.values())
            mark = ""
            if motion == "constant" and preset in TWO_REGIONS and cells["team", 2][0] < 0.9:
                mark = "  MISSED: team x2 < 0.9"
                MISSED.append(f"team x2 on {preset}/constant: {cells['team', 2][0]:.2f} < 0.9")
            if motion == "evasive":
                evasive_gain.append(cells["team", 2][0] - cells["cone", 2][0])
            print(f"  {preset:<10}{motion:<10}{line}{mark}")
    gain = float(np.mean(evasive_gain))
    if gain < 0.1:
        MISSED.append(f"team x2 − cone x2 under evasive motion: {gain:+.2f} < +0.1")
    print(f"  evasive motion, team x2 − cone x2, mean over presets: {gain:+.2f} (target ≥ +0.1)")


def faults(steps: int, seeds: int) -> None:
    rates = {
        "drop": (0.05, 0.2, 0.5),
        "outlier": (0.05, 0.2, 0.5),
        "delay": (1, 2, 5),
        "miss": (0.05, 0.2, 0.5),
    }
    presets = [p for p in PRESETS if p not in ("random", *SMALL)]
    starts = list(seeded_starts(max(4, seeds // len(presets))))
    runs = len(starts) * len(presets)
    print(
        f"\nFaults: cone policy, good after 3 s, mean over {runs} runs "
        f"({len(starts)} seeded starts x {len(presets)} presets)"
    )

    def good(fault: str | None) -> float:
        out = []
        for preset in presets:
            for k, threat, velocity in starts:
                config = SimConfig(
                    scenario=preset,
                    seed=k,
                    steps=steps,
                    threat=threat,
                    threat_velocity=velocity,
                    faults=fault,
                )
                out.append(simulate(config).metrics.good_fraction_after(3))
        return float(np.mean(out))

    clean = good(None)
    print(f"  fault-free: {clean:.2f}")
    print(f"  {'fault':<10}" + "".join(f"{'rate ' + str(i + 1):>16}" for i in range(3)))
    for name, values in rates.items():
        cells = []
        for value in values:
            g = good(f"{name}={value}")
            cells.append(f"{value:>6} {g:5.2f} ({g / clean:4.2f}x)")
            if (name, value) in (("drop", 0.2), ("outlier", 0.05)) and g < 0.9 * clean:
                MISSED.append(f"cone under {name}={value}: {g / clean:.2f} of fault-free < 0.9")
        print(f"  {name:<10}" + "".join(f"{c:>16}" for c in cells))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--random", type=int, default=20, help="random scenarios (the target asks for ≥ 50)"
    )
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument(
        "--seeds", type=int, default=20, help="seeds of the teams and faults tables (≥ 20)"
    )
    parser.add_argument(
        "--preset-seeds", type=int, default=5, help="seeds of each preset run (1, 2, …)"
    )
    parser.add_argument(
        "--sections",
        default="presets,options,random,small,teams,faults",
        help="comma-separated: presets, options, random, small, teams, faults",
    )
    args = parser.parse_args()
    sections = set(args.sections.split(","))
    if "teams" in sections:
        teams(args.steps, args.seeds)
    if "faults" in sections:
        faults(args.steps, args.seeds)
    if "small" in sections:
        small_regions(args.steps, range(1, args.preset_seeds + 1))
    presets = [p for p in PRESETS if p not in ("random", *SMALL)]
    policies = ("hover", "follow", "cone", "cone-horizon")
    step_ms, limits_ok = [], True
    seeds = range(1, args.preset_seeds + 1)
    if "presets" in sections:
        print(
            f"Presets, {args.steps} steps of 0.1 s, seeds 1–{args.preset_seeds}; good background "
            "after 3 s per policy, mean (worst) over the seeds:"
        )
        print(
            f"  {'preset':<10}{'motion':<10}"
            + "".join(f"{p:>14}" for p in policies)
            + "   detection cone / follow"
        )
        for preset in presets:
            for motion in ("constant", "random", "weave"):
                cells, det = [], {}
                for policy in policies:
                    good, rates, start_good = [], [], False
                    for seed in seeds:
                        r = simulate(
                            SimConfig(
                                scenario=preset,
                                motion=motion,
                                policy=policy,
                                steps=args.steps,
                                seed=seed,
                            )
                        )
                        limits_ok &= check_limits(r)
                        m = r.metrics
                        good.append(m.good_fraction_after(3))
                        rates.append(m.detection_rate)
                        start_good |= bool(r.log[0]["good"])
                        if policy == "cone":
                            step_ms.append(
                                (
                                    m.render_ms_median,
                                    m.detect_ms_median,
                                    m.filter_ms_median,
                                    m.plan_ms_median,
                                    m.step_ms_median,
                                    m.step_ms_mean,
                                )
                            )
                    cells.append((float(np.mean(good)), float(np.min(good))))
                    det[policy] = (float(np.mean(rates)), start_good)
                mark = ""
                got = cells[policies.index("cone")][0]
                target = 0.95 if motion == "constant" else 0.85
                if got < target:
                    mark += "  MISSED: cone"
                    MISSED.append(f"cone on {preset}/{motion}: {got:.2f} < {target}")
                if not det["follow"][1]:  # follow starts on dark background
                    if det["follow"][0] < 1.0 and det["cone"][0] <= det["follow"][0]:
                        mark += "  MISSED: detection"
                        MISSED.append(f"detection cone ≤ follow on {preset}/{motion}")
                    elif det["follow"][0] >= 1.0 and det["cone"][0] < 1.0:
                        mark += "  MISSED: detection"
                        MISSED.append(f"detection cone < follow = 1 on {preset}/{motion}")
                    elif det["follow"][0] >= 1.0:
                        # No rate is above 1: follow found the threat in every frame
                        # (the gradient's dark half is mid-gray), so "above" cannot
                        # hold; cone's must be 1 too.
                        mark += "  (at the ceiling: follow detects every frame)"
                print(
                    f"  {preset:<10}{motion:<10}"
                    + "".join(f"{m:8.2f} ({w:.2f})" for m, w in cells)
                    + f"   {det['cone'][0]:.2f} / {det['follow'][0]:.2f}{mark}"
                )
    if "options" in sections:
        print(
            "\nThe planner's options, policy cone, good background after 3 s, mean (worst) over "
            f"seeds 1–{args.preset_seeds}:"
        )
        print(f"  {'preset':<10}{'motion':<10}" + "".join(f"{v:>14}" for v in VARIANTS))
        for preset in presets:
            for motion in ("constant", "random", "weave"):
                cells = []
                for options in VARIANTS.values():
                    good = []
                    for seed in seeds:
                        config = SimConfig(
                            scenario=preset, motion=motion, steps=args.steps, seed=seed
                        )
                        r = simulate(replace(config, **options))
                        limits_ok &= check_limits(r)
                        good.append(r.metrics.good_fraction_after(3))
                    cells.append((float(np.mean(good)), float(np.min(good))))
                print(
                    f"  {preset:<10}{motion:<10}" + "".join(f"{m:8.2f} ({w:.2f})" for m, w in cells)
                )
    if "random" in sections:
        rng = np.random.default_rng(7)
        table = {p: [] for p in ("hover", "follow", "cone", *list(VARIANTS)[1:])}
        for k in range(args.random):
            speed = rng.normal(0, 2.0, 3)
            threat = (
                float(rng.uniform(-10, 10)),
                float(rng.uniform(-10, 10)),
                float(rng.uniform(40, 80)),
            )
            for policy in table:
                config = SimConfig(
                    scenario="random",
                    seed=100 + k,
                    policy=policy.split("/")[0],
                    threat=threat,
                    threat_velocity=tuple(speed),
                    steps=args.steps,
                )
                r = simulate(replace(config, **VARIANTS.get(policy, {})))
                limits_ok &= check_limits(r)
                table[policy].append(r.metrics)
        print(f"\n{args.random} seeded random scenarios:")
        print(
            f"  {'policy':<12}{'good@3s mean':>14}{'worst':>8}{'contrast':>10}{'detect':>8}"
            f"{'path m':>9}{'plan p99 ms':>13}"
        )
        for policy, ms in table.items():
            g = [m.good_fraction_after(3) for m in ms]
            contrast = np.mean([m.contrast for m in ms])
            detect = np.mean([m.detection_rate for m in ms])
            path = np.mean([m.path_length for m in ms])
            p99 = np.max([m.plan_ms_p99 for m in ms])
            print(
                f"  {policy:<12}{np.mean(g):14.2f}{np.min(g):8.2f}"
                f"{contrast:10.2f}{detect:8.2f}{path:9.1f}{p99:13.1f}"
            )
        gain = np.mean([m.good_fraction_after(3) for m in table["cone"]]) - np.mean(
            [m.good_fraction_after(3) for m in table["follow"]]
        )
        if gain < 0.5:
            MISSED.append(f"cone − follow on random scenarios: {gain:.2f} < 0.5")
        print(f"  cone − follow, good after 3 s, mean: {gain:+.2f} (target ≥ +0.5)")
    if not limits_ok:
        MISSED.append("limits or stand-off violated")
    print(f"  limits and stand-off held at every step of every run: {limits_ok}")
    if step_ms:
        parts = np.median(np.array(step_ms), axis=0)
        step, mean = float(parts[-2]), float(parts[-1])
        if step > 3.0:
            MISSED.append(f"one step {step:.1f} ms > 3 ms")
        print(
            f"\none step of the pipeline at 256², cone policy, median over the preset runs "
            f"of each run's median: the step {step:.2f} ms (target ≤ 3 ms); its parts' own "
            f"medians render {parts[0]:.2f}, detect {parts[1]:.2f}, filter {parts[2]:.2f}, "
            f"plan and MPC {parts[3]:.2f} ms (medians, so they need not add up to the step's)"
        )
        print(
            f"  the mean step (re-plans and their detection included; median over the "
            f"runs): {mean:.2f} ms"
        )
        minute()
    return report(MISSED)


#: The photographs flown as walls (tests/data/photos, with their sources and licences).
PHOTOS = ("hubble_deep_field.jpg", "rocket.jpg", "camera.png", "coins.png", "astronaut.png")
#: The drawn worlds of small bright regions (3–10 px across at the ranges flown).
SMALL = ("stars", "windows")


def photo_wall(name: str):
    """The photograph ``name`` as a 1,280 m wall at Z = 1,000 m (as the CLI's
    ``--background``)."""
    import cv2

    path = Path(__file__).resolve().parent.parent / "tests" / "data" / "photos" / name
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    return Background.from_image(image, 1280.0, (0.0, 0.0), 1000.0)


def small_regions(steps: int, seeds: range) -> None:
    """Small-region worlds and photographs against the ideal host (benchmarks/_ideal.py),
    constant motion: good after 3 s, mean (worst); the bad steps' causes of each
    world's worst ``cone`` run."""
    from _ideal import ideal_good

    print(
        f"\nSmall bright regions and photographs, constant motion, {steps} steps, seeds "
        f"{seeds.start}–{seeds.stop - 1}; good after 3 s, mean (worst); the ideal host knows "
        "the threat and the wall (benchmarks/_ideal.py):"
    )
    policies = ("ideal", "follow", "cone", "cone-horizon")
    print(
        f"  {'world':<24}" + "".join(f"{p:>14}" for p in policies) + "   worst cone run's bad steps"
    )
    gains = []
    for world in (*SMALL, *PHOTOS):
        where = (
            {"scenario": world}
            if world in SMALL
            else {"scenario": None, "background": photo_wall(world)}
        )
        cells, worst = {}, None
        for policy in policies:
            good = []
            for seed in seeds:
                config = SimConfig(
                    **where, policy="hover" if policy == "ideal" else policy, steps=steps, seed=seed
                )
                if policy == "ideal":
                    good.append(ideal_good(config))
                    continue
                r = simulate(config)
                g = r.metrics.good_fraction_after(3)
                good.append(g)
                if policy == "cone" and (worst is None or g < worst[0]):
                    worst = (g, {k: v for k, v in r.metrics.bad_causes.items() if v})
            cells[policy] = (float(np.mean(good)), float(np.min(good)))
        gains.append(cells["cone"][0] - cells["follow"][0])
        mark = ""
        target = 0.95 if world in SMALL else 0.90
        if cells["ideal"][0] >= 0.95 and cells["cone"][0] < target:
            mark = f"  MISSED: cone < {target}"
            MISSED.append(
                f"cone on {world}: {cells['cone'][0]:.2f} < {target} "
                f"(ideal {cells['ideal'][0]:.2f})"
            )
        causes = ", ".join(f"{k} {v}" for k, v in worst[1].items()) or "none"
        print(
            f"  {world:<24}"
            + "".join(f"{m:8.2f} ({w:.2f})" for m, w in cells.values())
            + f"   {causes}{mark}"
        )
    gain = float(np.mean(gains))
    print(f"  cone − follow, mean over these worlds: {gain:+.2f} (target ≥ +0.3)")
    if gain < 0.3:
        MISSED.append(f"cone − follow on small regions and photographs: {gain:.2f} < 0.3")


def minute() -> None:
    """The target "a 60 s run at 10 Hz takes ≤ 2 s": one Scene B run of 600
    steps, its pipeline (the logged step times) and its wall time (the metrics,
    the log and the first plans' one-time model checks included); beside it the
    same run with every frame rendered in turn (no render thread), whose log is the
    same but for the times."""
    config = SimConfig(scenario="scene-b", policy="cone", steps=600, seed=1)
    out = {}
    for threaded in (True, False):
        t0 = time.perf_counter()
        r = simulate(config, render_thread=threaded)
        wall = time.perf_counter() - t0
        steps = [row["step_ms"] for row in r.log]
        out[threaded] = (1e-3 * sum(steps), float(np.median(steps)), wall)
    pipeline, median, wall = out[True]
    if pipeline > 2.0:
        MISSED.append(f"a 60 s run's pipeline {pipeline:.2f} s > 2 s")
    print(
        f"  a 60 s run (scene-b, cone, 600 steps of 0.1 s): pipeline {pipeline:.2f} s "
        f"(target ≤ 2 s), median step {median:.2f} ms, wall {wall:.2f} s with the metrics "
        f"and the log"
    )
    pipeline, median, wall = out[False]
    print(
        f"    the same, rendered in turn: pipeline {pipeline:.2f} s, median step "
        f"{median:.2f} ms, wall {wall:.2f} s (the render thread: "
        f"{out[False][0] / out[True][0]:.2f}x the pipeline, "
        f"{out[False][2] / out[True][2]:.2f}x the wall time)"
    )


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_closed_loop.py", "Closed loop"))
