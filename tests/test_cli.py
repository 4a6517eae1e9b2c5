"""``conic-planner reproduce``."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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


# -- conic-planner plan ------------------------------------------------------------


def test_plan_prints_the_selection_and_exits_zero(tmp_path, capsys):
    image = _write(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["plan", image, "--threat", "0,0,50", "--velocity", "0,-5,2"]) == 0
    out = capsys.readouterr().out
    assert "2 ellipse(s)" in out and "<- selected" in out


def test_plan_json_matches_the_python_api(tmp_path, capsys):
    import json

    from conic_planner import Planner, detect_ellipses

    image = _write(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["plan", image, "--threat", "0,0,50", "--velocity", "0,-5,2", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    planner = Planner(paper.CAMERA, 1000.0)
    ref = planner.plan(detect_ellipses(paper.scene_image("B")), None, [0, 0, 50], [0, -5, 2], 1.0)
    assert got["best_index"] == ref.best_index == 0
    assert got["position"] == ref.position.tolist()
    assert [c["status"] for c in got["cones"]] == ["optimal", "optimal"]


def test_plan_with_a_pose_and_a_look_at(tmp_path, capsys):
    import json

    image = _write(tmp_path / "b.png", paper.scene_image("B"))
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
    black = _write(tmp_path / "black.png", np.zeros((64, 64), np.uint8))
    assert main(["plan", black, "--threat", "0,0,50"]) == 1  # no bright region: no cone
    assert "no cone selected" in capsys.readouterr().out
    image = _write(tmp_path / "b.png", paper.scene_image("B"))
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


def test_detect_refuses_overlay_paths_it_cannot_write(tmp_path, capsys):
    image = _write(tmp_path / "b.png", paper.scene_image("B"))
    assert main(["detect", image, "--overlay", str(tmp_path / "o.xyz")]) == 2
    assert "unknown image extension .xyz" in capsys.readouterr().err
    assert main(["detect", image, "--overlay", str(tmp_path / "no" / "o.png")]) == 2
    assert "no such directory" in capsys.readouterr().err
    assert not (tmp_path / "o.xyz").exists()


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


def test_simulate_on_a_held_out_background(tmp_path, capsys):
    import csv
    import json

    import cv2

    # A wall image not among the presets: a bright disc off-centre on dark.
    image = np.full((200, 300), 20, np.uint8)
    cv2.circle(image, (200, 80), 40, 240, -1)
    path = _write(tmp_path / "wall.png", image)
    log = tmp_path / "log.csv"
    args = [
        "simulate",
        "--background",
        path,
        "--background-width",
        "1500",
        "--background-distance",
        "1000",
        "--steps",
        "60",
        "--quiet",
        "--json",
        "--log",
        str(log),
    ]
    assert main(args) == 0
    metrics = json.loads(capsys.readouterr().out)
    rows = list(csv.DictReader(open(log)))
    assert len(rows) == 60
    # Recompute the good background from the logged positions and the image alone.
    s = 1500.0 / 300
    good = []
    for r in rows:
        h = np.array([float(r["host_x"]), float(r["host_y"]), float(r["host_z"])])
        t = np.array([float(r["threat_x"]), float(r["threat_y"]), float(r["threat_z"])])
        hit = h + (1000.0 - h[2]) / (t[2] - h[2]) * (t - h)
        i, j = round(hit[0] / s + 149.5), round(hit[1] / s + 99.5)
        inside = 0 <= i < 300 and 0 <= j < 200
        good.append(inside and image[j, i] >= 128)
    assert abs(np.mean(good) - metrics["good_fraction"]) <= 0.05
    assert [int(r["good"]) for r in rows][:3] == [int(g) for g in good[:3]]


def test_simulate_writes_its_outputs_and_refuses_bad_input(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", "--steps", "15", "--quiet", "--out", str(out), "--video"]) == 0
    for name in ("metrics.json", "log.csv", "trajectory.png", "timeline.png", "view.mp4"):
        assert (out / name).stat().st_size > 0, name
    capsys.readouterr()
    for bad in (
        ["--motion", "zigzag"],
        ["--policy", "teleport"],
        ["--dt", "0"],
        ["--host", "1,2"],
        ["--background", str(tmp_path / "missing.png")],
        ["--anchor", "threat"],
    ):
        assert main(["simulate", "--steps", "3", "--quiet", *bad]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1


@pytest.mark.parametrize("anchor", ["estimate", "plan"])
def test_simulate_anchor_reaches_the_policy(anchor, capsys):
    """--anchor flies the same run as SimConfig(anchor=...) in the API."""
    import json

    from conic_planner.sim import SimConfig, simulate

    args = ["simulate", "--scenario", "scene-c", "--motion", "weave", "--steps", "30"]
    assert main([*args, "--anchor", anchor, "--quiet", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    api = simulate(SimConfig(scenario="scene-c", motion="weave", steps=30, anchor=anchor))
    assert metrics["path_length"] == pytest.approx(api.metrics.path_length, rel=1e-12)
    assert metrics["good_fraction"] == api.metrics.good_fraction


def test_sweep_writes_a_csv_of_metrics(tmp_path, capsys):
    import csv

    config = tmp_path / "sweep.toml"
    config.write_text('[base]\nsteps = 10\n[grid]\nseed = [0, 1]\npolicy = ["hover", "cone"]\n')
    out = tmp_path / "rows.csv"
    assert main(["sweep", str(config), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert [(r["seed"], r["policy"]) for r in rows] == [
        ("0", "hover"),
        ("0", "cone"),
        ("1", "hover"),
        ("1", "cone"),
    ]
    assert all(0.0 <= float(r["good_fraction"]) <= 1.0 for r in rows)
    config.write_text("[base]\ncolour = 3\n")
    assert main(["sweep", str(config), "--out", str(out)]) == 2
    assert "unknown fields ['colour']" in capsys.readouterr().err


def test_plan_with_the_options_of_issue_10_matches_the_python_api(tmp_path, capsys):
    import json

    import cv2

    from conic_planner import FlightCost, Planner, detect_ellipses

    image = _write(tmp_path / "b.png", paper.scene_image("B"))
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
    with pytest.raises(SystemExit):  # argparse's choices
        main([*args, "--robustness", "eccentric"])
