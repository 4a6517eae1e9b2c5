"""The ``conic-planner`` command as installed: its console script and a start-up
that loads no heavy module."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_console_script_is_installed():
    # The entry point of pyproject.toml, installed next to this interpreter.
    script = Path(sys.executable).with_name("conic-planner")
    assert script.exists(), f"{script} is missing: install the package (pip install -e .)"
    proc = subprocess.run([str(script), "reproduce"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "selection matches in 8/8" in proc.stdout


# -- conic-planner plan ------------------------------------------------------------


def test_start_up_loads_no_heavy_module():
    code = (
        "import sys, conic_planner; "
        "print(sorted(m for m in ('cv2', 'cvxpy', 'scipy', 'matplotlib') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    # Detection loads OpenCV, not cvxpy.
    code = (
        "import sys, numpy as np, conic_planner as c; "
        "c.detect_ellipses(np.zeros((8, 8), np.uint8)); "
        "print('cv2' in sys.modules, 'cvxpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "False"]


# -- conic-planner simulate --------------------------------------------------------
