"""Shared timing helper of the benchmark scripts."""

from __future__ import annotations

import contextlib
import datetime
import io
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def median_s(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` over ``repeat`` runs, after one warm-up [s]."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def report(missed: list[str]) -> int:
    """Print the targets missed (by name) or that all were met; the exit code."""
    if missed:
        print("\ntargets missed: " + "; ".join(missed))
        return 1
    print("\nall targets met")
    return 0


#: Where ``--write-docs`` puts each benchmark's page.
RESULTS = Path(__file__).resolve().parent.parent / "docs" / "results"

#: Console annotations that stay out of the docs (targets are the console's).
TARGET = re.compile(
    r"\s*\((?:target|targets)[^)]*\)|\s*target [^,;]*(?:met|MISSED)[^;]*|\s+MISSED:.*$"
    r"|\s+≤[^\n]*(?:met|MISSED)$|\s+target$"
)


def machine() -> str:
    """The machine and library versions of this run, in one line."""
    import importlib.metadata as md

    versions = []
    for dist in ("numpy", "scipy", "cvxpy", "clarabel", "osqp", "opencv-python-headless"):
        try:
            versions.append(f"{dist} {md.version(dist)}")
        except md.PackageNotFoundError:
            continue
    return (
        f"{os.cpu_count()} cores ({platform.machine()}, {platform.system()}), "
        f"Python {platform.python_version()}, " + ", ".join(versions)
    )


def commit() -> str:
    """The repository's commit (with ``+changes`` when the tree differs from it)."""
    root = RESULTS.parent.parent
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
        ).stdout.strip()
    except OSError:
        return "unknown"
    return (head or "unknown") + (" +changes" if dirty else "")


def run_benchmark(main, script: str, title: str) -> int:
    """Run ``main()`` (the exit code); with ``--write-docs`` among the arguments, also
    write what it prints to ``docs/results/<script>.md`` under the script's
    docstring, with the command, date, machine and commit, targets left out."""
    write = "--write-docs" in sys.argv
    if write:
        sys.argv.remove("--write-docs")
    buffer = io.StringIO()

    class Tee(io.TextIOBase):
        def write(self, text):
            sys.__stdout__.write(text)
            buffer.write(text)
            return len(text)

        def flush(self):
            sys.__stdout__.flush()

    module = sys.modules["__main__"]
    with contextlib.redirect_stdout(Tee()):
        code = main()
    if write:
        lines = [TARGET.sub("", line).rstrip() for line in buffer.getvalue().splitlines()]
        lines = [line for line in lines if not line.startswith(("targets missed", "all targets"))]
        intro = (module.__doc__ or "").split("\n", 1)[1].strip()
        intro = re.sub(r"\s*Targets?:.*?(?=\n\n|\Z)", "", intro, flags=re.S)
        args = " ".join(["python", f"benchmarks/{script}", *sys.argv[1:], "--write-docs"])
        page = [
            f"# {title}",
            "",
            "Written by the benchmark itself; regenerate with:",
            "",
            "```bash",
            args,
            "```",
            "",
            f"Run on {datetime.date.today().isoformat()}, commit `{commit()}`, {machine()}.",
            "",
            intro,
            "",
            "```text",
            *lines,
            "```",
            "",
        ]
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / f"{Path(script).stem}.md").write_text("\n".join(page))
    return code
