"""``conic-planner reproduce``."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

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
    # The entry point of pyproject.toml, installed next to this interpreter.
    script = Path(sys.executable).with_name("conic-planner")
    assert script.exists(), f"{script} is missing: install the package (pip install -e .)"
    proc = subprocess.run([str(script), "reproduce"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "selection matches in 8/8" in proc.stdout


def test_reproduce_from_images(capsys):
    assert main(["reproduce", "--from-images"]) == 0
    out = capsys.readouterr().out
    assert "from the rendered scene images" in out
    assert "selection matches in 8/8 examples" in out
    assert "C2: detected ( 192.00,  130.00,  42.0" in out


def _write(path, image):
    import cv2

    assert cv2.imwrite(str(path), image)
    return str(path)


def test_detect_prints_table_json_and_overlay(tmp_path, capsys):
    import json

    import cv2

    png = _write(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["detect", png]) == 0
    out = capsys.readouterr().out
    assert "2 ellipse(s)" in out and "146.00" in out and "-85.00" in out
    overlay = tmp_path / "out.png"
    assert main(["detect", png, "--json", "--threshold", "100", "--overlay", str(overlay)]) == 0
    found = json.loads(capsys.readouterr().out)
    assert [round(e["xc"]) for e in found] == [82, 146]
    drawn = cv2.imread(str(overlay))
    assert drawn.shape == (256, 256, 3)
    assert (drawn[:, :, 2] > drawn[:, :, 0] + 100).sum() > 100  # red outlines drawn
    # A colour JPEG works too (OpenCV reads it as BGR).
    jpg = _write(tmp_path / "c.jpg", cv2.cvtColor(paper.scene_image("C"), cv2.COLOR_GRAY2BGR))
    assert main(["detect", jpg, "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 2


def test_detect_reports_bad_files(tmp_path, capsys):
    import numpy as np

    deep = _write(tmp_path / "deep.png", np.zeros((8, 8), np.uint16))
    cases = {str(tmp_path / "missing.png"): "no such file", deep: "unsupported image dtype uint16"}
    (tmp_path / "text.png").write_text("not a png")
    cases[str(tmp_path / "text.png")] = "cannot decode"
    (tmp_path / "empty.jpg").write_bytes(b"")
    cases[str(tmp_path / "empty.jpg")] = "cannot decode"
    for path, message in cases.items():
        assert main(["detect", path]) == 2
        assert message in capsys.readouterr().err
