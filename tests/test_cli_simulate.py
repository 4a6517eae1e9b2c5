"""``conic-planner simulate``: runs on held-out walls, its outputs, its options."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import write_image

from conic_planner.cli import main
from conic_planner.sim import log_columns


def test_simulate_cli_flies_a_team_with_faults(tmp_path, capsys):
    import json

    from conic_planner.cli import main

    log = tmp_path / "log.csv"
    args = ["simulate", "--hosts", "2", "--policy", "team", "--motion", "evasive", "--steps", "40"]
    args += ["--faults", "drop=0.2,outlier=0.1", "--quiet", "--json", "--log", str(log)]
    assert main(args) == 0
    metrics = json.loads(capsys.readouterr().out)
    assert 0.0 <= metrics["covered_fraction"] <= 1.0
    assert len(metrics["host_good_fractions"]) == 2
    assert metrics["min_separation"] >= 10.0
    assert metrics["fault_counts"]["drop"] > 0
    header = log.read_text().splitlines()[0].split(",")
    assert tuple(header) == log_columns(2)
    for bad in (["--hosts", "0"], ["--faults", "lag=2"], ["--policy", "swarm"]):
        assert main(["simulate", "--steps", "5", "--quiet", *bad]) == 2
        assert capsys.readouterr().err.startswith("error: ")


def test_simulate_on_a_held_out_background(tmp_path, capsys):
    import csv
    import json

    import cv2

    # A wall image not among the presets: a bright disc off-centre on dark.
    image = np.full((200, 300), 20, np.uint8)
    cv2.circle(image, (200, 80), 40, 240, -1)
    path = write_image(tmp_path / "wall.png", image)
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
    rows = list(csv.DictReader(log.open()))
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
        ["--switch-cost", "2"],
        ["--transit-weight", "-1"],
        ["--covariance-horizon", "nan"],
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


@pytest.mark.parametrize(
    ("flag", "field", "value"),
    [
        ("--transit-weight", "transit_weight", 1.0),
        ("--switch-cost", "switch_cost", 0.0),
        ("--covariance-horizon", "covariance_horizon", 1.0),
    ],
)
def test_simulate_region_choice_options_reach_the_policy(flag, field, value, capsys):
    """Each flag flies the same run as its SimConfig field in the API, and a run
    other than the default one (Scene B under weave, where each of these values
    changes the region or the plans the cone policy flies)."""
    import json

    from conic_planner.sim import SimConfig, simulate

    base = {"scenario": "scene-b", "motion": "weave", "steps": 40, "seed": 1}
    args = ["simulate", "--scenario", "scene-b", "--motion", "weave", "--steps", "40"]
    assert main([*args, "--seed", "1", flag, str(value), "--quiet", "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    api = simulate(SimConfig(**base, **{field: value}))
    default = simulate(SimConfig(**base))
    assert metrics["path_length"] == pytest.approx(api.metrics.path_length, rel=1e-12)
    assert api.metrics.path_length != default.metrics.path_length
