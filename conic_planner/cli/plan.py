"""The ``plan`` subcommand: detect an image's bright regions and plan the host position."""

from __future__ import annotations

import argparse
import sys

from conic_planner.cli.common import (
    add_detection_options,
    detect_in,
    error,
    numbers,
    read_depth,
    read_image,
    vector,
    xyz,
)
from conic_planner.planning.planner import DEFAULT_MIN_STANDOFF

# The heavy libraries (OpenCV, cvxpy) are imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["add_model_options", "add_parser", "camera_from", "result_json", "result_table", "run"]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser(
        "plan",
        help="detect the bright regions of an image and plan the host position (exit 1: no cone)",
    )
    parser.add_argument("image", help="the camera frame (PNG or JPEG, 8-bit gray or colour)")
    vector(
        parser,
        "--camera",
        default="1,50,50,128,128",
        metavar="F,SX,SY,OX,OY[,SKEW]",
        help="intrinsics of eq. (6): f, pixel scales [px/unit], principal point [px] "
        "(the paper's Table 2 camera; a calibrated camera is 1,fx,fy,cx,cy with the "
        "image's own size)",
    )
    vector(
        parser,
        "--pose",
        metavar="YAW,PITCH,X,Y,Z | R11,...,R33,X,Y,Z",
        help="camera pose: yaw and pitch [deg] of a level camera and its position [m], "
        "or the world-to-camera rotation (9, row-major) and position (default R = I at 0)",
    )
    vector(parser, "--look-at", metavar="X,Y,Z", help="turn the (level) camera to this point [m]")
    vector(parser, "--host", metavar="X,Y,Z", help="host position [m] (default the camera's)")
    vector(parser, "--threat", metavar="X,Y,Z", required=True, help="threat position Xt [m]")
    vector(
        parser, "--velocity", metavar="VX,VY,VZ", default="0,0,0", help="threat velocity vt [m/s]"
    )
    add_model_options(parser)
    parser.set_defaults(func=run)


def add_model_options(parser) -> None:
    """The options of the planner's model and of detection."""
    parser.add_argument("--dt", type=float, default=1.0, help="prediction step ΔT of eq. (12) [s]")
    vector(
        parser,
        "--weights",
        default="0.25,0.25,0.25,0.25",
        metavar="W1,W2,W3,W4",
        help="weights of eq. (8): proximity, robustness, rate, visibility (each ≥ 0)",
    )
    parser.add_argument(
        "--background-range",
        type=float,
        default=1000.0,
        help="λ, the background's depth along the optical axis [m]",
    )
    parser.add_argument(
        "--min-standoff",
        type=float,
        default=DEFAULT_MIN_STANDOFF,
        help="σ, the least distance kept from the predicted threat [m]",
    )
    add_detection_options(parser)
    parser.add_argument(
        "--robustness",
        choices=("axial", "cross_section"),
        default="axial",
        help="eq. (10) (axial) or the cross-section clearance",
    )
    vector(
        parser,
        "--flight-cost",
        metavar="L,C,D",
        help="lateral, climb and descend factors of the proximity term (up is world -Y)",
    )
    parser.add_argument(
        "--depth-image",
        metavar="DEPTH",
        help="per-region background range: .npy of metres, or 16-bit PNG/TIFF of millimetres "
        "(0 = no depth), the size of IMAGE; each region's λ is its median depth",
    )
    vector(
        parser,
        "--threat-sigma",
        metavar="S | SX,SY,SZ",
        help="standard deviation of the threat position [m], > 0: plans robust to it",
    )
    parser.add_argument(
        "--confidence", type=float, default=0.95, help="of the robust cones, in (0, 1)"
    )
    parser.add_argument("--json", action="store_true", help="print the plan as JSON")


def camera_from(args):
    """The camera of ``conic-planner plan``: intrinsics, then pose or look-at."""
    import math

    import numpy as np

    from conic_planner.geometry.camera import Camera

    f, sx, sy, ox, oy, *skew = numbers(args.camera, (5, 6), "camera")
    cam = Camera(f, sx, sy, ox, oy, skew[0] if skew else 0.0)
    if args.pose is not None:
        pose = numbers(args.pose, (5, 12), "pose")
        if len(pose) == 12:
            cam = cam.with_pose(R=np.reshape(pose[:9], (3, 3)), position=pose[9:])
        else:  # yaw, pitch [degrees], then the position: a level camera (§II.A)
            yaw, pitch = math.radians(pose[0]), math.radians(pose[1])
            axis = [
                math.sin(yaw) * math.cos(pitch),
                -math.sin(pitch),
                math.cos(yaw) * math.cos(pitch),
            ]
            cam = cam.with_pose(position=pose[2:])
            cam = cam.looking_at(cam.position + np.array(axis))
    if args.look_at is not None:
        cam = cam.looking_at(numbers(args.look_at, (3,), "look-at"))
    return cam


def run(args: argparse.Namespace) -> int:
    import json

    from conic_planner.exceptions import InputError
    from conic_planner.planning.planner import Planner

    image, code = read_image(args.image)
    if code is not None:
        return code
    try:
        camera = camera_from(args)
        threat = numbers(args.threat, (3,), "threat")
        velocity = numbers(args.velocity, (3,), "velocity")
        weights = numbers(args.weights, (4,), "weights")
        host = None if args.host is None else numbers(args.host, (3,), "host")
        flight = None
        if args.flight_cost is not None:
            flight = numbers(args.flight_cost, (3,), "flight-cost")
        covariance = None
        if args.threat_sigma is not None:
            sigma = numbers(args.threat_sigma, (1, 3), "threat-sigma")
            if min(sigma) <= 0.0:
                raise InputError(f"--threat-sigma must be > 0 m, got {args.threat_sigma!r}")
            covariance = [[0.0] * 3 for _ in range(3)]
            for i in range(3):
                covariance[i][i] = (sigma[i] if len(sigma) == 3 else sigma[0]) ** 2
        planner = Planner(
            camera,
            args.background_range,
            weights,
            min_standoff=args.min_standoff,
            robustness=args.robustness,
            flight_cost=flight,
        )
    except InputError as exn:
        return error(str(exn))
    height, width = image.shape[:2]
    if abs(2.0 * camera.ox - width) > 0.1 * width or abs(2.0 * camera.oy - height) > 0.1 * height:
        print(
            f"note: the camera's principal point ({camera.ox:g}, {camera.oy:g}) px is far from "
            f"the centre of this {width}x{height} image; pass --camera 1,fx,fy,cx,cy for the "
            "camera that took it",
            file=sys.stderr,
        )
    depth = None
    if args.depth_image is not None:
        depth, code = read_depth(args.depth_image)
        if code is not None:
            return code
    ellipses, code = detect_in(args, image)
    if code is not None:
        return code
    try:
        result = planner.plan(
            ellipses,
            host,
            threat,
            velocity,
            args.dt,
            background_ranges=depth,
            threat_covariance=covariance,
            confidence=args.confidence,
        )
    except InputError as exn:
        return error(str(exn))
    if args.json:
        print(json.dumps(result_json(result, ellipses), indent=2))
    else:
        print(result_table(result, ellipses, args.image))
    return 0 if result.best is not None else 1


def result_json(result, ellipses) -> dict:
    import dataclasses

    def cone(plan):
        return {
            "index": plan.index,
            "ellipse": dataclasses.asdict(ellipses[plan.index]),
            "status": plan.status,
            "cost": plan.cost,
            "position": None if plan.position is None else plan.position.tolist(),
            "terms": None if plan.terms is None else plan.terms._asdict(),
            "inside": plan.inside,
            "method": plan.method,
            "verified": plan.verified,
            "background_range": None if plan.cone is None else plan.cone.background_range,
            "robust_margin": plan.robust_margin,
            "message": plan.message,
        }

    return {
        "status": result.status,
        "best_index": result.best_index,
        "position": None if result.position is None else result.position.tolist(),
        "predicted_threat": result.predicted_threat.tolist(),
        "message": result.message,
        "cones": [cone(p) for p in result.cones],
    }


def result_table(result, ellipses, image) -> str:
    lines = [
        f"{len(ellipses)} ellipse(s) in {image}; predicted threat {xyz(result.predicted_threat)} m"
    ]
    lines.append(f"{'#':>3} {'xc':>8} {'yc':>8} {'status':<14} {'J':>8}  {'X [m]':<28}")
    for p in result.cones:
        e = ellipses[p.index]
        J = f"{p.cost:8.4f}" if p.found else f"{'-':>8}"
        X = xyz(p.position) if p.found else "-"
        mark = "  <- selected" if p.index == result.best_index else ""
        lines.append(f"{p.index + 1:>3} {e.xc:8.2f} {e.yc:8.2f} {p.status:<14} {J}  {X:<28}{mark}")
    if result.best is None:
        lines.append(f"no cone selected: {result.message}")
    return "\n".join(lines)
