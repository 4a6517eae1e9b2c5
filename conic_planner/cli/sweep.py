"""The ``sweep`` subcommand: a grid of closed-loop runs, their metrics as CSV."""

from __future__ import annotations

import argparse
import sys

from conic_planner.cli.common import error

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser(
        "sweep", help="run a grid of closed-loop runs and write a CSV of metrics"
    )
    parser.add_argument(
        "config", help="a TOML file: [base] SimConfig fields, [grid] lists of values"
    )
    parser.add_argument("--workers", type=int, default=1, help="local worker processes")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="a dask.distributed scheduler")
    parser.add_argument("--out", default="sweep.csv", metavar="FILE.csv")
    parser.add_argument("--quiet", action="store_true")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import csv
    import tomllib
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import SimConfig, expand, sweep

    path = Path(args.config)
    if not path.is_file():
        return error(f"cannot read {path}: no such file")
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
        return error(f"{path}: {exn}")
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
        return error(str(exn))
    except ImportError:
        return error('--scheduler needs dask.distributed: pip install "conic-planner[distributed]"')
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
        return error(f"cannot write {args.out}: {exn}")
    print(f"{len(rows)} runs written to {args.out}")
    return 0
