"""Start-up time: ``python benchmarks/bench_startup.py``.

Times, side by side in this one run (median of repeated fresh interpreters),
``python -c "import numpy"``, ``python -c "import conic_planner"`` and
``conic-planner --help``. Targets: ``import conic_planner`` ≤ 0.4 s and
``conic-planner --help`` ≤ 0.5 s on this machine.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from _timing import run_benchmark


def median_run(cmd: list[str], repeat: int = 7) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main() -> int:
    script = str(Path(sys.executable).with_name("conic-planner"))
    rows = [
        ("python -c 'import numpy'", [sys.executable, "-c", "import numpy"], None),
        ("python -c 'import conic_planner'", [sys.executable, "-c", "import conic_planner"], 0.4),
        ("conic-planner --help", [script, "--help"], 0.5),
    ]
    missed = []
    for name, cmd, target in rows:
        t = median_run(cmd)
        mark = ""
        if target is not None:
            mark = f"(target ≤ {target:g} s: " + ("met)" if t <= target else f"MISSED: {name})")
            if t > target:
                missed.append(name)
        print(f"  {name:<36}{t:7.3f} s  {mark}")
    print("targets missed: " + "; ".join(missed) if missed else "all targets met")
    return 1 if missed else 0


if __name__ == "__main__":
    raise SystemExit(run_benchmark(main, "bench_startup.py", "Start-up"))
