"""The ``simulate`` subcommand: the closed loop and its metrics."""

from __future__ import annotations

import argparse
import sys

from conic_planner.cli.common import error, numbers, read_image

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser("simulate", help="run the closed loop and print its metrics")
    parser.add_argument(
        "--scenario",
        default="scene-b",
        help="a preset wall (scene-a, scene-b, scene-c, gradient, skyline, random)",
    )
    parser.add_argument("--background", metavar="IMAGE", help="texture the wall with this image")
    parser.add_argument("--background-width", type=float, default=1280.0, help="its width [m]")
    parser.add_argument(
        "--background-distance", type=float, default=1000.0, help="the wall's Z [m]"
    )
    parser.add_argument("--host", default="0,0,0", metavar="X,Y,Z")
    parser.add_argument("--threat", default="0,0,50", metavar="X,Y,Z")
    parser.add_argument("--threat-velocity", default="0,-2,1", metavar="VX,VY,VZ")
    parser.add_argument("--threat-radius", type=float, default=1.5, help="[m]")
    parser.add_argument("--motion", default="constant", help="constant, random, weave or evasive")
    parser.add_argument("--max-speed", type=float, default=8.0, help="per axis [m/s]")
    parser.add_argument("--max-accel", type=float, default=4.0, help="per axis [m/s²]")
    parser.add_argument("--dt", type=float, default=0.1, help="the step [s]")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--policy", default="cone", help="hover, follow, cone, cone-horizon or team (several hosts)"
    )
    parser.add_argument("--hosts", type=int, default=1, help="how many hosts fly (1-8)")
    parser.add_argument(
        "--separation", type=float, default=10.0, help="distance the hosts keep apart [m]"
    )
    parser.add_argument(
        "--faults",
        metavar="drop=P,outlier=P,delay=K,miss=P",
        help="injected faults: dropped frames, 10σ outliers, K-frame delay, missed regions",
    )
    parser.add_argument(
        "--robustness", choices=("axial", "cross_section"), default="axial", help="cone policies"
    )
    parser.add_argument(
        "--robust-cones",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="cones robust to the filter's covariance (default); --no-robust-cones: nominal",
    )
    parser.add_argument(
        "--anchor",
        default="estimate",
        metavar="{estimate,plan}",
        help="between re-plans hold the plan's background point (cone, cone-horizon) "
        "behind the latest threat estimate (default), or follow the plan as planned",
    )
    parser.add_argument("--weights", default="0.25,0.25,0.25,0.25", metavar="W1,W2,W3,W4")
    parser.add_argument("--noise", type=float, default=4.0, help="sensor noise [gray levels]")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument("--log", metavar="FILE.csv", help="write one row per step")
    parser.add_argument("--out", metavar="DIR", help="write metrics.json, log.csv and figures")
    parser.add_argument("--video", action="store_true", help="with --out: view.mp4 too")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import Background, SimConfig, simulate
    from conic_planner.sim.metrics import metrics_dict

    try:
        background = None
        if args.background is not None:
            image, code = read_image(args.background)
            if code is not None:
                return code
            if image.ndim == 3:
                image = image[:, :, 2::-1] if image.shape[2] >= 3 else image[:, :, 0]
            background = Background.from_image(
                image, args.background_width, (0.0, 0.0), args.background_distance
            )
        config = SimConfig(
            scenario=None if background is not None else args.scenario,
            background=background,
            host=tuple(numbers(args.host, (3,), "host")),
            threat=tuple(numbers(args.threat, (3,), "threat")),
            threat_velocity=tuple(numbers(args.threat_velocity, (3,), "threat-velocity")),
            threat_radius=args.threat_radius,
            motion=args.motion,
            max_speed=args.max_speed,
            max_accel=args.max_accel,
            dt=args.dt,
            steps=args.steps,
            seed=args.seed,
            policy=args.policy,
            weights=tuple(numbers(args.weights, (4,), "weights")),
            noise=args.noise,
            hosts=args.hosts,
            separation=args.separation,
            faults=args.faults,
            robustness=args.robustness,
            robust_cones=args.robust_cones,
            anchor=args.anchor,
        ).validated()
        if args.out is not None:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
    except (InputError, OSError) as exn:
        return error(str(exn))
    bar = None
    if not args.quiet and sys.stderr.isatty():
        try:
            from tqdm import tqdm

            bar = tqdm(total=config.steps, desc=f"simulate {config.policy}", file=sys.stderr)
        except ImportError:
            bar = None
    result = simulate(
        config,
        progress=(lambda k: bar.update(1)) if bar else None,
        keep_frames=bool(args.out and args.video),
    )
    if bar is not None:
        bar.close()
    metrics = metrics_dict(result.metrics)
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        m = result.metrics
        after = "-" if m.good_after[3] is None else f"{m.good_after[3]:.2f}"
        print(
            f"{config.policy} on {config.scenario or args.background}: good background "
            f"{m.good_fraction:.2f} (after 3 s {after}), detection rate "
            f"{m.detection_rate:.2f}, contrast {m.contrast:.2f}, path {m.path_length:.1f} m, "
            f"min distance {m.min_distance:.1f} m, plan p99 {m.plan_ms_p99:.1f} ms"
        )
        if config.hosts > 1:
            covered = "-" if m.covered_after[3] is None else f"{m.covered_after[3]:.2f}"
            print(
                f"{config.hosts} hosts: covered {m.covered_fraction:.2f} (after 3 s {covered}), "
                f"each {', '.join(f'{g:.2f}' for g in m.host_good_fractions)}, "
                f"min separation {m.min_separation:.1f} m"
            )
        if any(m.fault_counts.values()):
            print("faults: " + ", ".join(f"{k} {v}" for k, v in m.fault_counts.items()))
    try:
        if args.log:
            result.write_csv(args.log)
        if args.out is not None:
            (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
            result.write_csv(out / "log.csv")
            from conic_planner.plotting.loop import timeline_figure, trajectory_figure, write_video

            trajectory_figure(result, out / "trajectory.png")
            timeline_figure(result, out / "timeline.png")
            if args.video:
                write_video(result, out / "view.mp4")
    except (OSError, ImportError) as exn:
        return error(f"cannot write the outputs: {exn}")
    return 0
