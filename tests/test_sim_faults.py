"""Injected faults: parsed and refused as text, counted in the metrics and the log,
and never a raise in the loop."""

from __future__ import annotations

import pytest

from conic_planner import InputError
from conic_planner.sim import Faults, SimConfig, simulate


def test_faults_parse_and_refuse_bad_text():
    assert Faults.parse("drop=0.2,outlier=0.05,delay=2,miss=0.1") == Faults(0.2, 0.05, 2, 0.1)
    assert Faults.parse(None) == Faults() and not Faults().any
    for bad in ("drop", "drop=x", "lag=2", "drop=2", "delay=-1", "delay=0.5"):
        with pytest.raises(InputError):
            Faults.parse(bad)


def test_each_fault_is_counted_in_the_metrics_and_the_log():
    cfg = SimConfig(scenario="scene-b", steps=60, faults="drop=0.2,outlier=0.2,delay=2,miss=0.3")
    r = simulate(cfg)
    counts = r.metrics.fault_counts
    tags = [row["faults"] for row in r.log]
    assert counts["drop"] == sum("drop" in t for t in tags) > 0
    assert counts["outlier"] == sum("outlier" in t for t in tags) > 0
    assert counts["delay"] == 2 == sum(t.startswith("delay;") or t == "delay" for t in tags)
    missed = sum(int(part.split("=")[1]) for t in tags for part in t.split(";") if "miss=" in part)
    assert counts["miss"] == missed > 0
    # The gate rejects the 10σ outliers (the chi-square gate at 0.9999: 4.6σ).
    assert counts["rejected"] >= 0.8 * counts["outlier"]
    assert all("no frame" in row["reason"] for row in r.log if "drop" in row["faults"])


def test_the_loop_never_raises_under_heavy_faults():
    for faults in ("drop=0.9", "outlier=0.9", "delay=20", "miss=1"):
        r = simulate(SimConfig(scenario="random", steps=40, faults=faults, seed=3))
        assert len(r.log) == 40


def test_dropped_frames_cost_little():
    """With 20 % of the frames dropped the cone policy keeps most of its good
    background (the filter predicts through the gaps, the plan is held)."""
    base = simulate(SimConfig(scenario="scene-a", steps=100, seed=1)).metrics
    drop = simulate(SimConfig(scenario="scene-a", steps=100, seed=1, faults="drop=0.2")).metrics
    assert drop.good_fraction_after(3) >= 0.9 * base.good_fraction_after(3)
