"""``conic-planner detect``: the table, JSON and overlay; bad files and paths."""

from __future__ import annotations

import numpy as np
from inputs import write_image

from conic_planner import paper
from conic_planner.cli import main


def test_detect_prints_table_json_and_overlay(tmp_path, capsys):
    import json

    import cv2

    png = write_image(tmp_path / "b.png", paper.scene_image("B"))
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
    jpg = write_image(tmp_path / "c.jpg", cv2.cvtColor(paper.scene_image("C"), cv2.COLOR_GRAY2BGR))
    assert main(["detect", jpg, "--json"]) == 0
    assert len(json.loads(capsys.readouterr().out)) == 2


def test_detect_reports_bad_files(tmp_path, capsys):

    cases = {str(tmp_path / "missing.png"): "no such file", str(tmp_path): "is a directory"}
    (tmp_path / "text.png").write_text("not a png")
    cases[str(tmp_path / "text.png")] = "cannot decode"
    (tmp_path / "empty.jpg").write_bytes(b"")
    cases[str(tmp_path / "empty.jpg")] = "cannot decode"
    for path, message in cases.items():
        assert main(["detect", path]) == 2
        assert message in capsys.readouterr().err


def test_a_16_bit_image_is_read_as_its_8_bit_levels(tmp_path, capsys):
    # A 16-bit PNG of Scene B (levels × 257) gives the ellipses of the 8-bit image.
    import json

    scene = paper.scene_image("B")
    eight = write_image(tmp_path / "b8.png", scene)
    deep = write_image(tmp_path / "b16.png", scene.astype(np.uint16) * 257)
    assert main(["detect", eight, "--json"]) == 0
    want = json.loads(capsys.readouterr().out)
    assert main(["detect", deep, "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == want and len(want) == 2


def test_detect_refuses_overlay_paths_it_cannot_write(tmp_path, capsys):
    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["detect", image, "--overlay", str(tmp_path / "o.xyz")]) == 2
    assert "unknown image extension .xyz" in capsys.readouterr().err
    assert main(["detect", image, "--overlay", str(tmp_path / "no" / "o.png")]) == 2
    assert "no such directory" in capsys.readouterr().err
    assert not (tmp_path / "o.xyz").exists()
