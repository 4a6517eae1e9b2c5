"""The ``simulate`` subcommand: the closed loop and its metrics."""

from __future__ import annotations

import argparse

from conic_planner.cli.common import (
    Progress,
    add_limit_options,
    check_output,
    error,
    load_image,
    numbers,
    vector,
)

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = [
    "add_output_options",
    "add_parser",
    "add_planner_options",
    "add_policy_options",
    "config_from",
    "planner_fields",
    "run",
    "xyz_text",
]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    from conic_planner.sim.config import MAX_STEPS, SimConfig
    from conic_planner.sim.world import MOTIONS, PRESETS

    d = SimConfig()
    parser = sub.add_parser(
        "simulate",
        help="run the closed loop and print its metrics",
        description="Fly the closed loop (render, detect, filter, plan, MPC) against a "
        "simulated wall and print its metrics.",
    )
    parser.add_argument("--scenario", default=d.scenario, choices=PRESETS, help="the preset wall")
    parser.add_argument("--background", metavar="IMAGE", help="texture the wall with this image")
    parser.add_argument(
        "--background-width", type=float, default=1280.0, help="the textured wall's width [m]"
    )
    parser.add_argument(
        "--background-distance", type=float, default=1000.0, help="the textured wall's Z [m]"
    )
    vector(parser, "--host", default=xyz_text(d.host), metavar="X,Y,Z", help="host start [m]")
    vector(parser, "--threat", default=xyz_text(d.threat), metavar="X,Y,Z", help="threat start [m]")
    vector(
        parser,
        "--threat-velocity",
        default=xyz_text(d.threat_velocity),
        metavar="VX,VY,VZ",
        help="threat velocity [m/s]",
    )
    parser.add_argument(
        "--threat-radius",
        type=float,
        default=d.threat_radius,
        help="the threat sphere's radius [m]",
    )
    parser.add_argument("--motion", default=d.motion, choices=MOTIONS, help="the threat's motion")
    add_limit_options(parser, d)
    parser.add_argument("--dt", type=float, default=d.dt, help="the loop's step [s]")
    parser.add_argument(
        "--steps", type=int, default=d.steps, help=f"how many steps (at most {MAX_STEPS:,})"
    )
    parser.add_argument(
        "--seed", type=int, default=d.seed, help="seeds the wall, the motion and the noise"
    )
    add_policy_options(parser, d)
    add_output_options(parser)
    parser.set_defaults(func=run)


def add_policy_options(parser, d) -> None:
    """The options of the policy and its planner (``d``: the default SimConfig)."""
    from conic_planner.sim.config import MAX_HOSTS, POLICIES

    parser.add_argument(
        "--policy",
        default=d.policy,
        choices=POLICIES,
        help="what flies the host (team: several hosts share the regions)",
    )
    parser.add_argument(
        "--hosts", type=int, default=d.hosts, help=f"how many hosts fly (1-{MAX_HOSTS})"
    )
    parser.add_argument(
        "--separation", type=float, default=d.separation, help="distance the hosts keep apart [m]"
    )
    parser.add_argument(
        "--faults",
        metavar="drop=P,outlier=P,delay=K,miss=P",
        help="injected faults: dropped frames, 10σ outliers, K-frame delay, missed regions",
    )
    add_planner_options(parser, d)
    parser.add_argument(
        "--noise", type=float, default=d.noise, help="sensor noise σ [gray levels, 0-255]"
    )


def add_planner_options(parser, d) -> None:
    """The cone policy's planner and choices (``d``: the default SimConfig), for
    ``simulate`` and ``fly`` alike (:func:`planner_fields`)."""
    parser.add_argument(
        "--robustness",
        choices=("axial", "cross_section"),
        default=d.robustness,
        help="the cone policies' robustness term",
    )
    parser.add_argument(
        "--robust-cones",
        action=argparse.BooleanOptionalAction,
        default=d.robust_cones,
        help="cones robust to the filter's covariance; --no-robust-cones: the nominal cones",
    )
    parser.add_argument(
        "--anchor",
        default=d.anchor,
        choices=("estimate", "plan"),
        help="between re-plans hold the plan's background point behind the latest threat "
        "estimate (estimate), or follow the plan as planned (plan)",
    )
    parser.add_argument(
        "--transit",
        default=d.transit,
        choices=("line_of_sight", "straight"),
        help="how the cone policy flies to a far plan: along the line of sight that keeps "
        "the threat in front of the plan's region, or straight to the planned position",
    )
    add_choice_options(parser, d)
    vector(
        parser,
        "--weights",
        default=",".join(f"{w:g}" for w in d.weights),
        metavar="W1,W2,W3,W4",
        help="weights of eq. (8) for the cone policies",
    )


def planner_fields(args: argparse.Namespace) -> dict:
    """The :class:`~conic_planner.sim.SimConfig` fields of :func:`add_planner_options`."""
    return {
        "weights": tuple(numbers(args.weights, (4,), "weights")),
        "robustness": args.robustness,
        "robust_cones": args.robust_cones,
        "anchor": args.anchor,
        "transit": args.transit,
        "transit_weight": args.transit_weight,
        "switch_cost": args.switch_cost,
        "covariance_horizon": args.covariance_horizon,
    }


def add_output_options(parser) -> None:
    """What the run writes and prints."""
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument("--log", metavar="FILE.csv", help="write one row per step")
    parser.add_argument("--out", metavar="DIR", help="write metrics.json, log.csv and figures")
    parser.add_argument("--video", action="store_true", help="with --out: view.mp4 too")
    parser.add_argument("--quiet", action="store_true", help="no progress output")


def xyz_text(values) -> str:
    """``(0.0, -2.0, 1.0)`` as the command line's ``0,-2,1``."""
    return ",".join(f"{v:g}" for v in values)


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import simulate
    from conic_planner.sim.metrics import metrics_dict

    if args.video and args.out is None:
        return error("--video needs --out DIR (the video is written there)")
    problem = check_output(args.log, "the log")
    if problem is not None:
        return error(problem)
    if args.out is not None and Path(args.out).exists() and not Path(args.out).is_dir():
        return error(f"cannot write the outputs to {args.out}: it is a file, not a directory")
    try:
        config = config_from(args)
        if args.out is not None:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
    except (InputError, OSError) as exn:
        return error(str(exn))
    with Progress(config.steps, f"simulate {config.policy}", quiet=args.quiet) as progress:
        result = simulate(config, progress=progress.step, keep_frames=bool(args.out and args.video))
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
        if config.hosts > 1:  # one host has no separation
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


def config_from(args: argparse.Namespace):
    """The validated :class:`~conic_planner.sim.SimConfig` of the command line, or
    InputError (a background image that cannot be read: ImageError)."""
    from conic_planner.sim import Background, SimConfig

    background = None
    if args.background is not None:
        image = load_image(args.background)
        if image.ndim == 3:
            image = image[:, :, 2::-1] if image.shape[2] >= 3 else image[:, :, 0]
        background = Background.from_image(
            image, args.background_width, (0.0, 0.0), args.background_distance
        )
    return SimConfig(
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
        noise=args.noise,
        hosts=args.hosts,
        separation=args.separation,
        faults=args.faults,
        **planner_fields(args),
    ).validated()


def add_choice_options(parser, d) -> None:
    """The cone policy's choice between regions and its robust cones' horizon
    (``d``: the default SimConfig)."""
    for flag, metavar, text in (
        (
            "--transit-weight",
            "J_PER_S",
            "the cone policy's price of a second of transit when it chooses between regions",
        ),
        (
            "--switch-cost",
            "SHARE",
            "the share of its cost (J and transit) by which the cone policy discounts the "
            "region it flies to (0-1)",
        ),
        (
            "--covariance-horizon",
            "S",
            "how far ahead [s] the robust cones take the filter's covariance; unset: the "
            "re-plan interval and the frame's age (ΔT with --anchor plan and for cone-horizon)",
        ),
    ):
        default = getattr(d, flag[2:].replace("-", "_"))
        parser.add_argument(flag, type=float, default=default, metavar=metavar, help=text)
