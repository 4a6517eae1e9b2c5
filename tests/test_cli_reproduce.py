"""``conic-planner reproduce``: Table 4 side by side, from Table 3 and from images."""

from __future__ import annotations

import dataclasses

from conic_planner import paper
from conic_planner.cli import main


def test_reproduce_prints_table_4_and_exits_zero(capsys):
    assert main(["reproduce"]) == 0
    out = capsys.readouterr().out
    assert "selection matches in 8/8 examples" in out
    for ex in paper.EXAMPLES:
        assert f"\n{ex.name} " in out
    assert "DIFFERS" not in out
    # The paper's values are printed next to the planner's, e.g. Ex IV cone 1.
    assert "0.300" in out and "69.6" in out


def test_reproduce_exits_non_zero_when_a_selection_differs(monkeypatch, capsys):
    # Swap Ex III's published costs: the paper would then select cone 1, the planner selects 2.
    ex3 = paper.EXAMPLES[2]
    swapped = dataclasses.replace(ex3, costs=ex3.costs[::-1])
    monkeypatch.setattr(paper, "EXAMPLES", (swapped,))
    assert main(["reproduce"]) == 1
    captured = capsys.readouterr()
    assert "DIFFERS" in captured.out and "differs from the paper's in Ex III" in captured.err


def test_reproduce_from_images(capsys):
    assert main(["reproduce", "--from-images"]) == 0
    out = capsys.readouterr().out
    assert "from the rendered scene images" in out
    assert "selection matches in 8/8 examples" in out
    assert "C2: detected ( 192.00,  130.00,  42.0" in out
