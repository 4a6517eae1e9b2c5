"""``conic-planner plan``: the selection, JSON equal to the Python API's, poses,
options and exit codes."""

from __future__ import annotations

import numpy as np
from inputs import write_image

from conic_planner import paper
from conic_planner.cli import main


def test_plan_prints_the_selection_and_exits_zero(tmp_path, capsys):
    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["plan", image, "--threat", "0,0,50", "--velocity", "0,-5,2"]) == 0
    out = capsys.readouterr().out
    assert "2 ellipse(s)" in out and "<- selected" in out


def test_plan_json_matches_the_python_api(tmp_path, capsys):
    import json

    from conic_planner import Planner, detect_ellipses

    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["plan", image, "--threat", "0,0,50", "--velocity", "0,-5,2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    planner = Planner(paper.CAMERA, 1000.0)
    ref = planner.plan(detect_ellipses(paper.scene_image("B")), None, [0, 0, 50], [0, -5, 2], 1.0)
    assert got["best_index"] == ref.best_index == 0
    assert got["position"] == ref.position.tolist()
    assert [c["status"] for c in got["cones"]] == ["optimal", "optimal"]


def test_plan_with_a_pose_and_a_look_at(tmp_path, capsys):
    import json

    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    # A level camera at (5, 0, 0) turned to the threat: the same as the Python API.
    args = ["plan", image, "--threat", "0,0,50", "--pose", "0,0,5,0,0", "--look-at", "0,0,50"]
    assert main([*args, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    from conic_planner import Planner, detect_ellipses

    cam = paper.CAMERA.with_pose(position=[5, 0, 0]).looking_at([0, 0, 50])
    ref = Planner(cam, 1000.0).plan(
        detect_ellipses(paper.scene_image("B")), None, [0, 0, 50], [0, 0, 0], 1.0
    )
    assert got["position"] == ref.position.tolist()
    # Twelve numbers: the rotation row-major, then the position.
    R = ",".join(str(v) for v in np.eye(3).ravel())
    assert main(["plan", image, "--threat", "0,0,50", "--pose", R + ",0,0,0"]) == 0


def test_plan_exit_codes(tmp_path, capsys):
    black = write_image(tmp_path / "black.png", np.zeros((64, 64), np.uint8))
    assert main(["plan", black, "--threat", "0,0,50"]) == 1  # no bright region: no cone
    assert "no cone selected" in capsys.readouterr().out
    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    for bad in (
        ["--threat", "0,0,-50"],  # behind the camera
        ["--threat", "0,0"],
        ["--threat", "0,0,50", "--camera", "1,2"],
        ["--threat", "0,0,50", "--weights", "a,b,c,d"],
        ["--threat", "0,0,50", "--background-range", "-1"],
        ["--threat", "0,0,50", "--look-at", "0,0,0"],  # at the camera
    ):
        assert main(["plan", image, *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1
    assert main(["plan", str(tmp_path / "missing.png"), "--threat", "0,0,50"]) == 2


def test_plan_with_the_options_matches_the_python_api(tmp_path, capsys):
    import json

    import cv2

    from conic_planner import FlightCost, Planner, detect_ellipses

    image = write_image(tmp_path / "b.png", paper.scene_image("B"))
    # Depth in metres (.npy): the left half at 900 m, the right at 1100 m.
    depth_mm = np.full((256, 256), 60000, np.uint16)  # 60 m (uint16 holds ≤ 65.535 m)
    depth_mm[:3, :3] = 0  # no depth there: skipped
    depth_png = str(tmp_path / "depth.png")
    cv2.imwrite(depth_png, depth_mm)
    depth_npy = str(tmp_path / "depth.npy")
    depth_m = np.where(np.arange(256)[None, :] < 128, 900.0, 1100.0) * np.ones((256, 1))
    np.save(depth_npy, depth_m)
    args = ["plan", image, "--threat", "0,0,50", "--velocity", "0,-5,2", "--json"]
    opts = ["--robustness", "cross_section", "--flight-cost", "1,3,0.5", "--threat-sigma", "0.5"]
    assert main([*args, *opts, "--depth-image", depth_npy]) == 0
    got = json.loads(capsys.readouterr().out)
    planner = Planner(
        paper.CAMERA, 1000.0, robustness="cross_section", flight_cost=FlightCost(1, 3, 0.5)
    )
    ref = planner.plan(
        detect_ellipses(paper.scene_image("B")),
        None,
        [0, 0, 50],
        [0, -5, 2],
        1.0,
        background_ranges=depth_m,
        threat_covariance=0.25 * np.eye(3),
    )
    assert got["best_index"] == ref.best_index
    assert got["position"] == ref.position.tolist()
    assert [c["background_range"] for c in got["cones"]] == [
        c.cone.background_range for c in ref.cones
    ]
    assert all(c["robust_margin"] >= 0 for c in got["cones"] if c["status"] == "optimal")
    # Millimetres in a 16-bit PNG: 60 m everywhere, beyond the threat at 50 m.
    assert main([*args, "--depth-image", depth_png]) in (0, 1)
    got = json.loads(capsys.readouterr().out)
    assert {c["background_range"] for c in got["cones"] if c["background_range"]} == {60.0}
    for bad in (
        ["--flight-cost", "1,2"],
        ["--flight-cost", "1,-2,1"],
        ["--threat-sigma", "a"],
        ["--confidence", "1.5", "--threat-sigma", "1"],
        ["--depth-image", str(tmp_path / "none.npy")],
        ["--depth-image", str(tmp_path / "b.png.missing")],
    ):
        assert main([*args, *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1
    assert main([*args, "--robustness", "eccentric"]) == 2  # argparse's choices
