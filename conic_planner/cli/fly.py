"""The ``fly`` subcommand: the tracking loop on a PX4 or ArduPilot vehicle over MAVLink,
on simulated frames or a real camera, with the fail-safe of docs/flying.md."""

from __future__ import annotations

import argparse

from conic_planner.cli.common import Progress, add_limit_options, check_output, error, vector
from conic_planner.cli.simulate import add_planner_options, planner_fields

# pymavlink, NumPy and the loop are imported inside run(), so that `--help` and
# argument errors answer at once.
__all__ = [
    "END_HOLD",
    "EXIT_NO_VEHICLE",
    "FAILSAFE_HOLD",
    "STREAM_BEFORE_MODE",
    "add_parser",
    "fly",
    "run",
    "write_log",
]

#: The exit code when the vehicle does not answer (no heartbeat within --wait, or
#: the mode command refused).
EXIT_NO_VEHICLE = 3
#: Seconds of setpoints streamed before the mode is requested (PX4 refuses offboard
#: without a setpoint stream).
STREAM_BEFORE_MODE = 1.5
#: Seconds of hold setpoints after a loss (then exit 3: the detection's 0.5–1.5 s,
#: a step and this stay within 3 s of the loss).
FAILSAFE_HOLD = 1.0
#: Seconds of hold setpoints at the end of --duration and on SIGINT or SIGTERM.
END_HOLD = 0.5


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    from conic_planner.sim.config import SimConfig

    d = SimConfig()
    parser = sub.add_parser(
        "fly",
        help="fly the tracking loop on a PX4 or ArduPilot vehicle over MAVLink",
        description="Connect to a vehicle over MAVLink, stream setpoints, request offboard "
        "(PX4) or guided (ArduPilot), and fly the cone policy on frames drawn by the renderer "
        "from the vehicle's reported pose (software in the loop) or read from a real camera; "
        "on a lost position, heartbeat or camera it holds and exits 3. It arms and takes "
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
    add_camera_options(parser)
    vector(parser, "--threat", default="0,0,50", metavar="X,Y,Z", help="simulated threat [m]")
    vector(
        parser,
        "--threat-velocity",
        default="0,-2,1",
        metavar="VX,VY,VZ",
        help="simulated threat's velocity [m/s]",
    )
    parser.add_argument("--duration", type=float, default=30.0, help="how long to fly [s]")
    add_limit_options(parser, d, " in every setpoint")
    parser.add_argument("--rate", type=float, default=10.0, help="the loop's rate [Hz]")
    parser.add_argument(
        "--policy", default="cone", choices=("hover", "follow", "cone"), help="what flies"
    )
    add_planner_options(parser, d)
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


def add_camera_options(parser) -> None:
    """``--camera`` and what a real camera needs: ``--intrinsics``, ``--threat-range``
    and ``--background-range``."""
    from conic_planner.onboard import DEFAULT_BACKGROUND_RANGE

    parser.add_argument(
        "--camera",
        default="sim:scene-b",
        metavar="sim:PRESET|DEVICE|FILE|URL",
        help="where frames come from: sim:PRESET draws them from the vehicle's pose "
        "(software in the loop); a device index, video file or stream URL is read by "
        "cv2.VideoCapture (needs --intrinsics)",
    )
    vector(
        parser,
        "--intrinsics",
        metavar="FX,FY,CX,CY",
        help="a real camera's focal lengths and principal point [pixels]",
    )
    parser.add_argument(
        "--threat-range",
        type=float,
        metavar="M",
        help="a real camera: the threat's range [m]; default the vehicle's DISTANCE_SENSOR",
    )
    parser.add_argument(
        "--background-range",
        type=float,
        default=DEFAULT_BACKGROUND_RANGE,
        metavar="M",
        help="a real camera: the background's range along the optical axis, λ [m]",
    )


def run(args: argparse.Namespace) -> int:
    import json

    from conic_planner.exceptions import InputError

    problem = check_arguments(args)
    if problem:
        return error(problem)
    try:
        cfg = fly_config(args)
        intrinsics = None if args.camera.startswith("sim:") else camera_intrinsics(args)
    except InputError as exn:
        return error(str(exn))
    try:
        from conic_planner.mavlink import MavlinkVehicle, VehicleError
    except ImportError:
        return error('fly needs pymavlink: pip install "conic-planner[mavlink]"')
    frames = None
    if intrinsics is not None:
        from conic_planner.onboard import VideoFrames

        try:
            frames = VideoFrames(args.camera)
        except InputError as exn:
            return error(str(exn))
    try:
        vehicle = MavlinkVehicle(args.connect, cfg.host, args.wait, args.baud)
    except VehicleError as exn:
        return error(str(exn), EXIT_NO_VEHICLE)
    except (InputError, OSError) as exn:
        return error(f"cannot open {args.connect}: {exn}")
    try:
        code = prepare(vehicle, args)
        if code:
            return code
        loop = make_loop(cfg, vehicle, frames, intrinsics, args)
        code, sent = fly(loop, vehicle, frames, args)
    finally:
        vehicle.close()
        if frames is not None:
            frames.close()
    if not loop.log:
        return code
    if args.log:
        write_log(args.log, loop.log, vehicle, sent)
    metrics = fly_metrics(loop)
    if args.json:
        print(json.dumps(metrics, indent=2))
    elif frames is None:
        print(
            f"{cfg.policy} on {args.camera}: good background {metrics['good_fraction']:.2f}, "
            f"path {metrics['path_length']:.1f} m, min distance {metrics['min_distance']:.1f} m"
        )
    else:
        print(
            f"{cfg.policy} on {args.camera}: threat found in "
            f"{metrics['threat_found_fraction']:.2f} of {metrics['steps']} steps, "
            f"path {metrics['path_length']:.1f} m"
        )
    return code


def check_arguments(args) -> str:
    """The first problem with the arguments, or "" (before anything connects)."""
    from conic_planner.sim.world import PRESETS

    if args.camera.startswith("sim:") and args.camera[4:] not in PRESETS:
        return f"--camera sim:PRESET takes PRESET one of {PRESETS}, got {args.camera!r}"
    if not args.camera.startswith("sim:") and args.intrinsics is None:
        return "--camera DEVICE|FILE|URL needs --intrinsics fx,fy,cx,cy"
    if not 0.5 <= args.rate <= 100.0:
        return f"--rate must lie in [0.5, 100] Hz, got {args.rate:g}"
    if not 0.0 < args.takeoff_altitude <= 1000.0:
        return f"--takeoff-altitude must lie in (0, 1000] m, got {args.takeoff_altitude:g}"
    if not 0.0 < args.duration <= 3600.0:
        return f"--duration must lie in (0, 3600] s, got {args.duration:g}"
    if args.threat_range is not None and not 0.1 <= args.threat_range <= 1e7:
        return f"--threat-range must lie in [0.1, 1e7] m, got {args.threat_range:g}"
    if not 1.0 <= args.background_range <= 1e7:
        return f"--background-range must lie in [1, 1e7] m, got {args.background_range:g}"
    return check_output(args.log, "the log") or ""


def fly_config(args):
    """The loop's :class:`~conic_planner.sim.SimConfig` of the arguments."""
    from conic_planner.cli.common import numbers
    from conic_planner.sim import SimConfig

    preset = args.camera[4:] if args.camera.startswith("sim:") else "scene-b"
    return SimConfig(
        scenario=preset,
        threat=tuple(numbers(args.threat, (3,), "threat")),
        threat_velocity=tuple(numbers(args.threat_velocity, (3,), "threat-velocity")),
        dt=1.0 / args.rate,
        steps=max(1, round(args.duration * args.rate)),
        policy=args.policy,
        max_speed=args.max_speed,
        max_accel=args.max_accel,
        **planner_fields(args),
    ).validated()


def camera_intrinsics(args):
    """The real camera's :class:`~conic_planner.Camera` of ``--intrinsics``."""
    from conic_planner.cli.common import numbers
    from conic_planner.onboard import intrinsics_camera

    return intrinsics_camera(*numbers(args.intrinsics, (4,), "intrinsics"))


def prepare(vehicle, args) -> int:
    """Stream setpoints, ask for the mode, and arm and take off with ``--arm``;
    0, or :data:`EXIT_NO_VEHICLE` (one line on stderr) when the vehicle refuses."""
    vehicle.hold(STREAM_BEFORE_MODE, args.rate)
    if not vehicle.set_mode():
        return error("the vehicle refused offboard/guided mode", EXIT_NO_VEHICLE)
    if args.arm:
        if not vehicle.arm():
            return error("the vehicle refused to arm", EXIT_NO_VEHICLE)
        if not vehicle.take_off(args.takeoff_altitude, args.rate):
            return error("the take-off did not reach its altitude in 30 s", EXIT_NO_VEHICLE)
    return 0


def make_loop(cfg, vehicle, frames, intrinsics, args):
    """The simulator's loop on the vehicle (``sim:`` frames), or the onboard loop
    on the real camera."""
    if frames is None:
        from conic_planner.sim import Loop

        return Loop(cfg, vehicles=[vehicle])
    from conic_planner.onboard import OnboardLoop

    return OnboardLoop(vehicle, frames, intrinsics, cfg, args.threat_range, args.background_range)


def fly(loop, vehicle, frames, args) -> tuple[int, list]:
    """Run ``loop`` until its end, a signal or a loss; then the hold setpoint.
    ``(exit code, the setpoints the steps sent)``: 0 at the end or on SIGINT or
    SIGTERM, :data:`EXIT_NO_VEHICLE` after a loss (logged on stderr)."""
    import signal
    import sys
    import threading

    caught: list[str] = []
    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, lambda n, _f: caught.append(signal.Signals(n).name))
    first, code = len(vehicle.sent), 0
    try:
        with Progress(loop.config.steps, f"fly {loop.config.policy}", quiet=args.quiet) as bar:
            while not loop.done and not caught:
                loss = vehicle.loss() or (frames.loss() if frames is not None else "")
                if loss:
                    code = error(f"fail-safe: {loss}; holding position", EXIT_NO_VEHICLE)
                    break
                loop.step()
                bar.step()
        sent = vehicle.sent[first : first + len(loop.log)]
        vehicle.hold(FAILSAFE_HOLD if code else END_HOLD, args.rate)
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
    if caught:
        print(f"{caught[0]}: holding position and stopping", file=sys.stderr)
    return code, sent


def fly_metrics(loop) -> dict:
    """``simulate``'s metrics with a simulated camera; the onboard loop's otherwise."""
    if hasattr(loop, "metrics"):
        return loop.metrics()
    from conic_planner.sim.metrics import metrics_dict

    return metrics_dict(loop.result().metrics)


def write_log(path, log, vehicle, sent) -> None:
    """The loop's log with each step's position in local NED (``ned_x``, ``ned_y``,
    ``ned_z``), the vehicle's ``time_boot_ms`` of the ``LOCAL_POSITION_NED`` it came
    from (``ned_time_ms``), and the setpoint sent, in local NED: its position
    (``sp_x`` …), velocity (``sp_vx`` …) and acceleration (``sp_ax`` …)."""
    import csv

    from conic_planner.mavlink import world_to_ned

    extra = ["ned_x", "ned_y", "ned_z", "ned_time_ms"]
    extra += [f"sp_{k}{c}" for k in ("", "v", "a") for c in "xyz"]
    columns = [*log[0], *extra]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row, setpoint in zip(log, sent, strict=True):
            host = [row["host_x"], row["host_y"], row["host_z"]]
            ned = world_to_ned(host, vehicle.ned0, vehicle.start)
            values = [*ned, setpoint[5], *setpoint[2], *setpoint[3], *setpoint[4]]
            writer.writerow({**row, **dict(zip(extra, values, strict=True))})
