"""The ``fly`` subcommand: the tracking loop on a PX4 or ArduPilot vehicle over MAVLink."""

from __future__ import annotations

import argparse

from conic_planner.cli.common import Progress, check_output, error, vector

# pymavlink, NumPy and the loop are imported inside run(), so that `--help` and
# argument errors answer at once.
__all__ = ["EXIT_NO_VEHICLE", "STREAM_BEFORE_MODE", "add_parser", "run"]

#: The exit code when the vehicle does not answer (no heartbeat within --wait, or
#: the mode command refused).
EXIT_NO_VEHICLE = 3
#: Seconds of setpoints streamed before the mode is requested (PX4 refuses offboard
#: without a setpoint stream).
STREAM_BEFORE_MODE = 1.5


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser(
        "fly",
        help="fly the tracking loop on a PX4 or ArduPilot vehicle over MAVLink",
        description="Connect to a vehicle over MAVLink, stream setpoints, request offboard "
        "(PX4) or guided (ArduPilot), and fly the cone policy; the frames are drawn by the "
        "renderer from the vehicle's reported pose (software in the loop). It arms and takes "
        "off only with --arm.",
    )
    parser.add_argument(
        "--connect",
        required=True,
        metavar="URL",
        help="a pymavlink connection string: udpin:0.0.0.0:14540, udpout:HOST:PORT, "
        "tcp:HOST:PORT, or a serial device",
    )
    parser.add_argument("--baud", type=int, default=57600, help="a serial link's baud rate")
    parser.add_argument(
        "--camera",
        default="sim:scene-b",
        metavar="sim:PRESET",
        help="where frames come from: sim:PRESET draws them from the vehicle's pose",
    )
    vector(parser, "--threat", default="0,0,50", metavar="X,Y,Z", help="simulated threat [m]")
    vector(
        parser,
        "--threat-velocity",
        default="0,-2,1",
        metavar="VX,VY,VZ",
        help="simulated threat's velocity [m/s]",
    )
    parser.add_argument("--duration", type=float, default=30.0, help="how long to fly [s]")
    parser.add_argument("--rate", type=float, default=10.0, help="the loop's rate [Hz]")
    parser.add_argument(
        "--policy", default="cone", choices=("hover", "follow", "cone"), help="what flies"
    )
    parser.add_argument(
        "--wait", type=float, default=10.0, help="seconds to wait for the vehicle's heartbeat"
    )
    parser.add_argument(
        "--arm",
        action="store_true",
        help="arm the vehicle and take off to --takeoff-altitude before flying (otherwise "
        "arm and take off from the ground station first: fly never does it unasked)",
    )
    parser.add_argument(
        "--takeoff-altitude",
        type=float,
        default=10.0,
        help="with --arm: the climb above the connect position, by position setpoints [m]",
    )
    parser.add_argument("--log", metavar="FILE.csv", help="write one row per step")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from conic_planner.cli.common import numbers
    from conic_planner.exceptions import InputError
    from conic_planner.sim import Loop, SimConfig
    from conic_planner.sim.metrics import metrics_dict
    from conic_planner.sim.world import PRESETS

    if not args.camera.startswith("sim:") or args.camera[4:] not in PRESETS:
        return error(
            f"--camera must be sim:PRESET with PRESET one of {PRESETS}, got {args.camera!r}"
        )
    if not 0.5 <= args.rate <= 100.0:
        return error(f"--rate must lie in [0.5, 100] Hz, got {args.rate:g}")
    if not 0.0 < args.takeoff_altitude <= 1000.0:
        return error(f"--takeoff-altitude must lie in (0, 1000] m, got {args.takeoff_altitude:g}")
    if not 0.0 < args.duration <= 3600.0:
        return error(f"--duration must lie in (0, 3600] s, got {args.duration:g}")
    problem = check_output(args.log, "the log")
    if problem is not None:
        return error(problem)
    try:
        cfg = SimConfig(
            scenario=args.camera[4:],
            threat=tuple(numbers(args.threat, (3,), "threat")),
            threat_velocity=tuple(numbers(args.threat_velocity, (3,), "threat-velocity")),
            dt=1.0 / args.rate,
            steps=max(1, round(args.duration * args.rate)),
            policy=args.policy,
        ).validated()
    except InputError as exn:
        return error(str(exn))
    try:
        from conic_planner.mavlink import MavlinkVehicle, VehicleError
    except ImportError:
        return error('fly needs pymavlink: pip install "conic-planner[mavlink]"')
    try:
        vehicle = MavlinkVehicle(args.connect, cfg.host, args.wait, args.baud)
    except VehicleError as exn:
        print(f"error: {exn}", file=sys.stderr)
        return EXIT_NO_VEHICLE
    except (InputError, OSError) as exn:
        return error(f"cannot open {args.connect}: {exn}")
    try:
        vehicle.hold(STREAM_BEFORE_MODE, args.rate)
        if not vehicle.set_mode():
            print("error: the vehicle refused offboard/guided mode", file=sys.stderr)
            return EXIT_NO_VEHICLE
        if args.arm:
            if not vehicle.arm():
                print("error: the vehicle refused to arm", file=sys.stderr)
                return EXIT_NO_VEHICLE
            if not vehicle.take_off(args.takeoff_altitude, args.rate):
                print("error: the take-off did not reach its altitude in 30 s", file=sys.stderr)
                return EXIT_NO_VEHICLE
        loop = Loop(cfg, vehicles=[vehicle])
        first = len(vehicle.sent)
        with Progress(cfg.steps, f"fly {cfg.policy}", quiet=args.quiet) as progress:
            while not loop.done:
                loop.step()
                progress.step()
        sent = vehicle.sent[first : first + cfg.steps]
        vehicle.hold(0.2, args.rate)  # stop: zero acceleration and velocity
        result = loop.result()
    finally:
        vehicle.close()
    if args.log:
        write_log(args.log, result, vehicle, sent)
    metrics = metrics_dict(result.metrics)
    if args.json:
        print(json.dumps(metrics, indent=2))
    else:
        m = result.metrics
        print(
            f"{cfg.policy} on {args.camera}: good background {m.good_fraction:.2f}, "
            f"path {m.path_length:.1f} m, min distance {m.min_distance:.1f} m"
        )
    return 0


def write_log(path, result, vehicle, sent) -> None:
    """The loop's log with each step's position in local NED (``ned_x``, ``ned_y``,
    ``ned_z``) and the setpoint sent (``sp_ax``, ``sp_ay``, ``sp_az``: its NED
    acceleration [m/s²])."""
    import csv

    from conic_planner.mavlink import world_to_ned
    from conic_planner.sim.metrics import log_columns

    columns = [*log_columns(1), "ned_x", "ned_y", "ned_z", "sp_ax", "sp_ay", "sp_az"]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row, setpoint in zip(result.log, sent, strict=True):
            host = [row["host_x"], row["host_y"], row["host_z"]]
            ned = world_to_ned(host, vehicle.ned0, vehicle.start)
            a = setpoint[4]
            extra = dict(zip(columns[-6:], [*ned, *a], strict=True))
            writer.writerow({**row, **extra})
