"""The ``conic-planner`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

__all__ = ["main"]


def _reproduce(args: argparse.Namespace) -> int:
    from conic_planner.exceptions import InputError
    from conic_planner.fixtures.reproduce import (
        detected_scene_ellipses,
        format_table,
        reproduce_table4,
    )

    if args.from_images:
        try:
            detected = {s: detected_scene_ellipses(s) for s in ("A", "B", "C")}
        except InputError as exn:
            print(f"error: {exn}", file=sys.stderr)
            return 1
        print("Ellipses detected in the rendered scenes (pixels, degrees), next to Table 3:")
        for scene, ellipses in detected.items():
            for i, (ours, ref) in enumerate(zip(ellipses, paper_scenes()[scene], strict=True)):
                print(
                    f"  {scene}{i + 1}: detected ({ours.xc:7.2f}, {ours.yc:7.2f}, {ours.a:6.2f}, "
                    f"{ours.b:6.2f}, {ours.gamma_deg:7.2f}°, I={ours.intensity:6.1f})  Table 3 "
                    f"({ref.xc:g}, {ref.yc:g}, {ref.a:g}, {ref.b:g}, {ref.gamma_deg:g}°, "
                    f"I={ref.intensity:g})"
                )
        rows = reproduce_table4(lambda ex: detected[ex.scene])
        source = "from the rendered scene images (image → detection → plan)"
    else:
        rows = reproduce_table4()
        source = "from Table 3's ellipses"
    print(f"Table 4 of Marquis & Woolsey, {source} (J normalised, eq. (13); X in m)")
    print(format_table(rows))
    differ = [r.example.name for r in rows if not r.selection_matches]
    if differ:
        names = ", ".join(f"Ex {n}" for n in differ)
        print(f"error: the selected cone differs from the paper's in {names}", file=sys.stderr)
        return 1
    return 0


def paper_scenes():
    from conic_planner.fixtures import paper

    return paper.SCENES


#: Image formats the overlay can be written in (OpenCV's encoders, by extension).
OVERLAY_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _read_image(path_text: str):
    """``(image, None)`` in OpenCV's BGR order, or ``(None, exit code)``."""
    from pathlib import Path

    import cv2

    path = Path(path_text)
    if not path.is_file():
        return None, _error(f"cannot read {path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None, _error(f"cannot decode {path} as an image (PNG or JPEG expected)")
    return image, None


def _read_depth(path_text: str):
    """``(depth [m], None)`` from a ``.npy`` of metres or a 16-bit PNG/TIFF of
    millimetres (0: no depth, as depth cameras write it), or ``(None, exit code)``."""
    from pathlib import Path

    import numpy as np

    path = Path(path_text)
    if not path.is_file():
        return None, _error(f"cannot read the depth image {path}: no such file")
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exn:
            return None, _error(f"cannot read the depth image {path}: {exn}")
    else:
        import cv2

        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            return None, _error(f"cannot decode the depth image {path} (.npy, PNG or TIFF)")
        if depth.dtype == np.uint16:
            depth = np.where(depth > 0, depth / 1000.0, np.nan)  # millimetres, 0 = none
    if depth.ndim != 2 or depth.dtype.kind not in "uif":
        return None, _error(
            f"the depth image {path} must be one channel of numbers, got shape {depth.shape} "
            f"and dtype {depth.dtype}"
        )
    return depth.astype(float), None


def _check_overlay(path_text: str | None) -> int | None:
    """None if the overlay can be written there, else the exit code (2)."""
    if path_text is None:
        return None
    from pathlib import Path

    path = Path(path_text)
    if path.suffix.lower() not in OVERLAY_FORMATS:
        return _error(
            f"cannot write the overlay to {path}: unknown image extension "
            f"{path.suffix or '(none)'}; use one of {', '.join(OVERLAY_FORMATS)}"
        )
    if not path.parent.is_dir():
        return _error(f"cannot write the overlay to {path}: no such directory {path.parent}")
    return None


def _write_overlay(path_text: str, image, ellipses) -> int | None:
    import cv2

    from conic_planner.plotting.overlay import overlay_ellipses

    try:
        ok = cv2.imwrite(str(path_text), overlay_ellipses(image, ellipses))
    except cv2.error:
        ok = False
    if not ok:
        return _error(f"cannot write the overlay to {path_text}: the file could not be written")
    return None


def _detect_in(args, image) -> tuple[list, int | None]:
    from conic_planner.detection import detect_ellipses
    from conic_planner.detection.visibility import clutter_penalized_intensity
    from conic_planner.exceptions import InputError

    metric = clutter_penalized_intensity if args.metric == "clutter" else None
    try:
        found = detect_ellipses(
            image, args.threshold, metric, method=args.method, color_order="bgr"
        )
    except InputError as exn:
        return [], _error(f"{args.image}: {exn}")
    return found, None


def _detect(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    code = _check_overlay(args.overlay)
    if code is not None:
        return code
    image, code = _read_image(args.image)
    if code is not None:
        return code
    ellipses, code = _detect_in(args, image)
    if code is not None:
        return code
    if args.json:
        print(json.dumps([dataclasses.asdict(e) for e in ellipses], indent=2))
    else:
        print(f"{len(ellipses)} ellipse(s) in {args.image} ({image.shape[1]}x{image.shape[0]} px)")
        print(f"{'#':>3} {'xc':>9} {'yc':>9} {'a':>8} {'b':>8} {'gamma°':>8} {'intensity':>9}")
        for i, e in enumerate(ellipses):
            print(
                f"{i + 1:>3} {e.xc:9.2f} {e.yc:9.2f} {e.a:8.2f} {e.b:8.2f} "
                f"{e.gamma_deg:8.2f} {e.intensity:9.1f}"
            )
    if args.overlay:
        return _write_overlay(args.overlay, image, ellipses) or 0
    return 0


def _numbers(text: str, counts: tuple[int, ...], name: str) -> list[float]:
    """``text`` ("1,2,3") as floats, one of ``counts`` of them, or InputError."""
    import math

    from conic_planner.exceptions import InputError

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exn:
        raise InputError(f"--{name} must be comma-separated numbers, got {text!r}") from exn
    if len(values) not in counts or not all(math.isfinite(v) for v in values):
        want = " or ".join(str(c) for c in counts)
        raise InputError(f"--{name} must be {want} finite numbers, got {text!r}")
    return values


def _camera_from(args):
    """The camera of ``conic-planner plan``: intrinsics, then pose or look-at."""
    import math

    import numpy as np

    from conic_planner.geometry.camera import Camera

    f, sx, sy, ox, oy, *skew = _numbers(args.camera, (5, 6), "camera")
    cam = Camera(f, sx, sy, ox, oy, skew[0] if skew else 0.0)
    if args.pose is not None:
        pose = _numbers(args.pose, (5, 12), "pose")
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
        cam = cam.looking_at(_numbers(args.look_at, (3,), "look-at"))
    return cam


def _plan(args: argparse.Namespace) -> int:
    import json

    from conic_planner.exceptions import InputError
    from conic_planner.planning.planner import Planner

    image, code = _read_image(args.image)
    if code is not None:
        return code
    try:
        camera = _camera_from(args)
        threat = _numbers(args.threat, (3,), "threat")
        velocity = _numbers(args.velocity, (3,), "velocity")
        weights = _numbers(args.weights, (4,), "weights")
        host = None if args.host is None else _numbers(args.host, (3,), "host")
        flight = None
        if args.flight_cost is not None:
            flight = _numbers(args.flight_cost, (3,), "flight-cost")
        covariance = None
        if args.threat_sigma is not None:
            sigma = _numbers(args.threat_sigma, (1, 3), "threat-sigma")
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
        return _error(str(exn))
    depth = None
    if args.depth_image is not None:
        depth, code = _read_depth(args.depth_image)
        if code is not None:
            return code
    ellipses, code = _detect_in(args, image)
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
        return _error(str(exn))
    if args.json:
        print(json.dumps(_result_json(result, ellipses), indent=2))
    else:
        print(_result_table(result, ellipses, args.image))
    return 0 if result.best is not None else 1


def _result_json(result, ellipses) -> dict:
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


def _result_table(result, ellipses, image) -> str:
    lines = [
        f"{len(ellipses)} ellipse(s) in {image}; predicted threat {_xyz(result.predicted_threat)} m"
    ]
    lines.append(f"{'#':>3} {'xc':>8} {'yc':>8} {'status':<14} {'J':>8}  {'X [m]':<28}")
    for p in result.cones:
        e = ellipses[p.index]
        J = f"{p.cost:8.4f}" if p.found else f"{'-':>8}"
        X = _xyz(p.position) if p.found else "-"
        mark = "  <- selected" if p.index == result.best_index else ""
        lines.append(f"{p.index + 1:>3} {e.xc:8.2f} {e.yc:8.2f} {p.status:<14} {J}  {X:<28}{mark}")
    if result.best is None:
        lines.append(f"no cone selected: {result.message}")
    return "\n".join(lines)


def _xyz(x) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in x) + ")"


def _simulate(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import Background, SimConfig, simulate
    from conic_planner.sim.metrics import metrics_dict

    try:
        background = None
        if args.background is not None:
            image, code = _read_image(args.background)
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
            host=tuple(_numbers(args.host, (3,), "host")),
            threat=tuple(_numbers(args.threat, (3,), "threat")),
            threat_velocity=tuple(_numbers(args.threat_velocity, (3,), "threat-velocity")),
            threat_radius=args.threat_radius,
            motion=args.motion,
            max_speed=args.max_speed,
            max_accel=args.max_accel,
            dt=args.dt,
            steps=args.steps,
            seed=args.seed,
            policy=args.policy,
            weights=tuple(_numbers(args.weights, (4,), "weights")),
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
        return _error(str(exn))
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
        return _error(f"cannot write the outputs: {exn}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    import csv
    import tomllib
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import SimConfig, expand, sweep

    path = Path(args.config)
    if not path.is_file():
        return _error(f"cannot read {path}: no such file")
    try:
        spec = tomllib.loads(path.read_text())
        base = dict(spec.get("base", {}))
        for key in ("host", "threat", "threat_velocity", "weights"):
            if key in base:
                base[key] = tuple(base[key])
        unknown = set(base) - set(SimConfig.__dataclass_fields__)
        if unknown:
            raise InputError(f"{path}: [base] has unknown fields {sorted(unknown)}")
        grid = {
            k: [tuple(v) if isinstance(v, list) else v for v in vs]
            for k, vs in spec.get("grid", {}).items()
        }
        configs = expand(SimConfig(**base), **grid)
    except (tomllib.TOMLDecodeError, InputError, TypeError) as exn:
        return _error(f"{path}: {exn}")
    executor, client = None, None
    try:
        if args.scheduler:
            from distributed import Client

            client = Client(args.scheduler)
            executor = client.get_executor()
        elif args.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            executor = ProcessPoolExecutor(max_workers=args.workers)
        rows = sweep(configs, executor=executor, progress=not args.quiet and sys.stderr.isatty())
    except InputError as exn:
        return _error(str(exn))
    except ImportError:
        return _error(
            '--scheduler needs dask.distributed: pip install "conic-planner[distributed]"'
        )
    finally:
        if client is not None:
            client.close()
        elif executor is not None:
            executor.shutdown()
    try:
        with open(args.out, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    except OSError as exn:
        return _error(f"cannot write {args.out}: {exn}")
    print(f"{len(rows)} runs written to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="conic-planner",
        description="Plan host positions that put a dark threat in front of bright background.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Table 4 side by side; exit 1 if a selection differs",
    )
    rep.add_argument(
        "--from-images",
        action="store_true",
        help="render Scenes A-C, detect their ellipses, and plan from those",
    )
    rep.set_defaults(func=_reproduce)
    det = sub.add_parser("detect", help="detect bright elliptic regions in a PNG or JPEG image")
    det.add_argument("image", help="path of the image (PNG or JPEG; 8-bit gray or colour)")
    det.add_argument(
        "--threshold", type=float, default=128.0, help="score a pixel needs (0-255; default 128)"
    )
    det.add_argument("--json", action="store_true", help="print the ellipses as JSON")
    det.add_argument("--overlay", metavar="OUT.png", help="write the image with the ellipses drawn")
    det.add_argument("--method", choices=("moments", "canny"), default="moments")
    det.add_argument(
        "--metric",
        choices=("intensity", "clutter"),
        default="intensity",
        help="grayscale intensity (the paper's) or clutter-penalised intensity",
    )
    det.set_defaults(func=_detect)
    plan = sub.add_parser(
        "plan",
        help="detect the bright regions of an image and plan the host position (exit 1: no cone)",
    )
    plan.add_argument("image", help="the camera frame (PNG or JPEG)")
    plan.add_argument(
        "--camera",
        default="1,50,50,128,128",
        metavar="F,SX,SY,OX,OY[,SKEW]",
        help="intrinsics of eq. (6) (default the paper's Table 2: 1,50,50,128,128); "
        "a calibrated camera is 1,fx,fy,cx,cy",
    )
    plan.add_argument(
        "--pose",
        metavar="YAW,PITCH,X,Y,Z | R11,...,R33,X,Y,Z",
        help="camera pose: yaw and pitch [deg] of a level camera and its position [m], "
        "or the world-to-camera rotation (9, row-major) and position (default R = I at 0)",
    )
    plan.add_argument(
        "--look-at", metavar="X,Y,Z", help="turn the (level) camera to look at this point [m]"
    )
    plan.add_argument("--host", metavar="X,Y,Z", help="host position [m] (default the camera's)")
    plan.add_argument("--threat", metavar="X,Y,Z", required=True, help="threat position [m]")
    plan.add_argument(
        "--velocity", metavar="VX,VY,VZ", default="0,0,0", help="threat velocity [m/s]"
    )
    plan.add_argument("--dt", type=float, default=1.0, help="prediction step ΔT [s] (default 1)")
    plan.add_argument(
        "--weights", default="0.25,0.25,0.25,0.25", metavar="W1,W2,W3,W4", help="eq. (8)"
    )
    plan.add_argument("--background-range", type=float, default=1000.0, help="λ [m] (default 1000)")
    plan.add_argument(
        "--min-standoff", type=float, default=5.0, help="minimum distance to the threat [m]"
    )
    plan.add_argument(
        "--threshold", type=float, default=128.0, help="score a pixel needs (0-255; default 128)"
    )
    plan.add_argument("--method", choices=("moments", "canny"), default="moments")
    plan.add_argument("--metric", choices=("intensity", "clutter"), default="intensity")
    plan.add_argument(
        "--robustness",
        choices=("axial", "cross_section"),
        default="axial",
        help="eq. (10) (axial, default) or the cross-section clearance",
    )
    plan.add_argument(
        "--flight-cost",
        metavar="L,C,D",
        help="lateral, climb and descend factors of the proximity term (up is world -Y)",
    )
    plan.add_argument(
        "--depth-image",
        metavar="DEPTH",
        help="per-region background range: .npy of metres, or 16-bit PNG/TIFF of millimetres "
        "(0 = no depth), the size of IMAGE; each region's λ is its median depth",
    )
    plan.add_argument(
        "--threat-sigma",
        metavar="S | SX,SY,SZ",
        help="standard deviation of the threat position [m]: plans robust to it",
    )
    plan.add_argument(
        "--confidence", type=float, default=0.95, help="of the robust cones (default 0.95)"
    )
    plan.add_argument("--json", action="store_true", help="print the plan as JSON")
    plan.set_defaults(func=_plan)
    sim = sub.add_parser("simulate", help="run the closed loop and print its metrics")
    sim.add_argument(
        "--scenario",
        default="scene-b",
        help="a preset wall (scene-a, scene-b, scene-c, gradient, skyline, random)",
    )
    sim.add_argument("--background", metavar="IMAGE", help="texture the wall with this image")
    sim.add_argument("--background-width", type=float, default=1280.0, help="its width [m]")
    sim.add_argument("--background-distance", type=float, default=1000.0, help="the wall's Z [m]")
    sim.add_argument("--host", default="0,0,0", metavar="X,Y,Z")
    sim.add_argument("--threat", default="0,0,50", metavar="X,Y,Z")
    sim.add_argument("--threat-velocity", default="0,-2,1", metavar="VX,VY,VZ")
    sim.add_argument("--threat-radius", type=float, default=1.5, help="[m]")
    sim.add_argument("--motion", default="constant", help="constant, random, weave or evasive")
    sim.add_argument("--max-speed", type=float, default=8.0, help="per axis [m/s]")
    sim.add_argument("--max-accel", type=float, default=4.0, help="per axis [m/s²]")
    sim.add_argument("--dt", type=float, default=0.1, help="the step [s]")
    sim.add_argument("--steps", type=int, default=300)
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument(
        "--policy", default="cone", help="hover, follow, cone, cone-horizon or team (several hosts)"
    )
    sim.add_argument("--hosts", type=int, default=1, help="how many hosts fly (1-8)")
    sim.add_argument(
        "--separation", type=float, default=10.0, help="distance the hosts keep apart [m]"
    )
    sim.add_argument(
        "--faults",
        metavar="drop=P,outlier=P,delay=K,miss=P",
        help="injected faults: dropped frames, 10σ outliers, K-frame delay, missed regions",
    )
    sim.add_argument(
        "--robustness", choices=("axial", "cross_section"), default="axial", help="cone policies"
    )
    sim.add_argument(
        "--robust-cones",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="cones robust to the filter's covariance (default); --no-robust-cones: nominal",
    )
    sim.add_argument(
        "--anchor",
        default="estimate",
        metavar="{estimate,plan}",
        help="between re-plans hold the plan's background point (cone, cone-horizon) "
        "behind the latest threat estimate (default), or follow the plan as planned",
    )
    sim.add_argument("--weights", default="0.25,0.25,0.25,0.25", metavar="W1,W2,W3,W4")
    sim.add_argument("--noise", type=float, default=4.0, help="sensor noise [gray levels]")
    sim.add_argument("--json", action="store_true", help="print the metrics as JSON")
    sim.add_argument("--log", metavar="FILE.csv", help="write one row per step")
    sim.add_argument("--out", metavar="DIR", help="write metrics.json, log.csv and figures")
    sim.add_argument("--video", action="store_true", help="with --out: view.mp4 too")
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    sim.set_defaults(func=_simulate)
    swp = sub.add_parser("sweep", help="run a grid of closed-loop runs and write a CSV of metrics")
    swp.add_argument("config", help="a TOML file: [base] SimConfig fields, [grid] lists of values")
    swp.add_argument("--workers", type=int, default=1, help="local worker processes")
    swp.add_argument("--scheduler", metavar="ADDRESS", help="a dask.distributed scheduler")
    swp.add_argument("--out", default="sweep.csv", metavar="FILE.csv")
    swp.add_argument("--quiet", action="store_true")
    swp.set_defaults(func=_sweep)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``conic-planner``: 0 on success, 1 when there is no result (a selection
    that differs, no usable cone), 2 on bad input."""
    parser = build_parser()
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
