"""The ``sweep`` subcommand: a grid of closed-loop runs, their metrics as CSV."""

from __future__ import annotations

import argparse

from conic_planner.cli.common import Progress, check_output, error

# The library (NumPy, Clarabel, OpenCV, cvxpy) is imported inside the functions that
# use it, so that `conic-planner --help` and argument errors answer at once.
__all__ = ["EXAMPLE", "SCHEDULER_TIMEOUT", "add_parser", "read_grid", "run"]

#: Seconds to wait for a dask scheduler before giving up.
SCHEDULER_TIMEOUT = 10.0

#: The config file's format, shown by ``sweep --help``.
EXAMPLE = """\
The config is TOML: [base] sets SimConfig fields for every run, [grid] gives each
swept field a list of values; the runs are every combination. A scalar in [grid]
is one value. Vectors are lists ([0, 0, 50]).

  # grid.toml: 2 policies x 3 seeds = 6 runs, written to grid.csv
  [base]
  steps = 200
  scenario = "skyline"
  threat_velocity = [0, -2, 1]

  [grid]
  policy = ["follow", "cone"]
  seed = [0, 1, 2]
"""


def add_parser(sub) -> None:
    """Add the subcommand to ``sub`` (argparse's subparsers)."""
    parser = sub.add_parser(
        "sweep",
        help="run a grid of closed-loop runs and write a CSV of metrics",
        description="Run every combination of a grid of closed-loop configs and write "
        "one CSV row of metrics per run.",
        epilog=EXAMPLE,
    )
    parser.add_argument("config", help="a TOML file: [base] SimConfig fields, [grid] values")
    parser.add_argument("--workers", type=int, default=1, help="local worker processes (≥ 1)")
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a dask.distributed scheduler (tcp://host:port) to run on instead",
    )
    parser.add_argument(
        "--out", metavar="FILE.csv", help="where the CSV goes (default: the config's name, .csv)"
    )
    parser.add_argument("--force", action="store_true", help="overwrite an existing --out")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    parser.set_defaults(func=run)


def read_grid(path) -> list:
    """The configs of the sweep file at ``path`` (see :data:`EXAMPLE`), or
    InputError naming the field or section that is wrong."""
    import tomllib

    from conic_planner.exceptions import InputError
    from conic_planner.sim import SimConfig, expand

    try:
        spec = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exn:
        raise InputError(f"not valid TOML: {exn}") from exn
    unknown_sections = set(spec) - {"base", "grid"}
    if unknown_sections:
        raise InputError(f"unknown sections {sorted(unknown_sections)}: use [base] and [grid]")
    fields = set(SimConfig.__dataclass_fields__) - {"background"}

    def value(v):
        return tuple(v) if isinstance(v, list) else v

    base = {k: value(v) for k, v in spec.get("base", {}).items()}
    grid = {}
    for name, values in spec.get("grid", {}).items():
        if not isinstance(values, list):
            values = [values]  # a scalar is one value
        if not values:
            raise InputError(f"[grid] {name} is an empty list: give it at least one value")
        grid[name] = [value(v) for v in values]
    for section, keys in (("base", base), ("grid", grid)):
        unknown = sorted(set(keys) - fields)
        if unknown:
            raise InputError(
                f"[{section}] has unknown fields {unknown}; SimConfig's are {sorted(fields)}"
            )
    try:
        configs = expand(SimConfig(**base), **grid)
    except TypeError as exn:
        raise InputError(str(exn)) from exn
    for c in configs:
        c.validated()
    return configs


def run(args: argparse.Namespace) -> int:
    import csv
    from pathlib import Path

    from conic_planner.exceptions import InputError
    from conic_planner.sim import sweep

    path = Path(args.config)
    if not path.is_file():
        return error(f"cannot read {path}: no such file")
    if args.workers < 1:
        return error(f"--workers must be at least 1, got {args.workers}")
    out = Path(args.out) if args.out is not None else path.with_suffix(".csv")
    problem = check_output(str(out), "the CSV", force=args.force)
    if problem is not None:
        return error(problem)
    try:
        configs = read_grid(path)
    except InputError as exn:
        return error(f"{path}: {exn}")
    executor, client = None, None
    try:
        if args.scheduler:
            try:
                from distributed import Client
            except ImportError:
                return error(
                    '--scheduler needs dask.distributed: pip install "conic-planner[distributed]"'
                )
            try:
                client = Client(args.scheduler, timeout=SCHEDULER_TIMEOUT)
            except (OSError, TimeoutError, ValueError) as exn:
                return error(
                    f"cannot reach the scheduler {args.scheduler} within "
                    f"{SCHEDULER_TIMEOUT:g} s ({type(exn).__name__})"
                )
            executor = client.get_executor()
        elif args.workers > 1:
            from concurrent.futures import ProcessPoolExecutor

            executor = ProcessPoolExecutor(max_workers=args.workers)
        with Progress(len(configs), "sweep", args.quiet, "runs") as progress:
            rows = sweep(configs, executor=executor, progress=progress.step)
    except InputError as exn:
        return error(str(exn))
    finally:
        if client is not None:
            client.close()
        elif executor is not None:
            executor.shutdown()
    try:
        with open(out, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    except OSError as exn:
        return error(f"cannot write {out}: {exn}")
    print(f"{len(rows)} runs written to {out}")
    return 0
