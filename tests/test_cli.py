"""``conic-planner reproduce``."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

from conic_planner import paper
from conic_planner.cli import main


def test_reproduce_prints_table_4_and_exits_zero(capsys):
    assert main(["reproduce"]) == 0
    out = capsys.readouterr().out
    assert "selection matches in 8/8 examples" in out
    for ex in paper.EXAMPLES:
        assert f"\n{ex.name} " in out
    assert "DIFFERS" not in out
    # The paper's values are printed next to ours, e.g. Ex IV cone 1.
    assert "0.300" in out and "69.6" in out


def test_reproduce_exits_non_zero_when_a_selection_differs(monkeypatch, capsys):
    # Swap Ex III's published costs: the paper would then select cone 1, we select 2.
    ex3 = paper.EXAMPLES[2]
    swapped = dataclasses.replace(ex3, costs=ex3.costs[::-1])
    monkeypatch.setattr(paper, "EXAMPLES", (swapped,))
    assert main(["reproduce"]) == 1
    captured = capsys.readouterr()
    assert "DIFFERS" in captured.out and "differs from the paper's in Ex III" in captured.err


def test_console_script_is_installed():
    proc = subprocess.run(
        [sys.executable, "-m", "conic_planner.cli", "reproduce"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    assert "selection matches in 8/8" in proc.stdout
