"""A run's metrics and log columns, recomputed from the logged positions and the
wall's texture, independently of the loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import good_from_log, texture_behind

from conic_planner.sim import (
    LOG_COLUMNS,
    log_columns,
    preset,
)
from conic_planner.sim.config import FOCAL_PX


def test_log_has_one_set_of_columns_per_host(team_runs):
    r = team_runs["team", "constant"]
    assert tuple(r.log[0]) == log_columns(2)
    assert {"host0_x", "host1_z", "good1", "region0", "covered"} <= set(r.log[0])
    assert log_columns(1)[1] == "host_x"


def test_coverage_separation_and_standoff_recomputed_from_the_log(team_runs):
    wall = preset("scene-b", seed=2, focal_px=FOCAL_PX)
    for r in team_runs.values():
        cfg = r.config
        covered = []
        for row in r.log:
            threat = np.array([row["threat_x"], row["threat_y"], row["threat_z"]])
            hosts = [np.array([row[f"host{i}_{c}"] for c in "xyz"]) for i in range(2)]
            seen = [texture_behind(wall, h, threat) for h in hosts]
            covered.append(any(x >= cfg.threshold for x in seen if not math.isnan(x)))
            # Separation and stand-off, from the positions alone.
            assert np.linalg.norm(hosts[0] - hosts[1]) >= cfg.separation
            for h in hosts:
                assert np.linalg.norm(h - threat) >= cfg.min_standoff
        # Nearest-texel against the loop's bilinear reading: they may differ on a
        # step whose ray grazes a region's rim; 5 % of the steps allowed.
        assert abs(np.mean(covered) - r.metrics.covered_fraction) <= 0.05
        assert r.metrics.min_separation >= cfg.separation


def test_log_has_the_columns_and_one_row_per_step(runs):
    for result in runs.values():
        assert len(result.log) == 80
        assert tuple(result.log[0]) == LOG_COLUMNS


def test_good_background_recomputed_from_the_log(runs):
    wall = preset("scene-b", focal_px=FOCAL_PX)
    for result in runs.values():
        good, values = good_from_log(result.log, wall, 128.0)
        logged = np.array([r["good"] for r in result.log], bool)
        # The loop samples the texture bilinearly, this check at the nearest pixel:
        # they can differ only where the texture crosses the threshold between
        # neighbouring pixels.
        disagree = good != logged
        assert np.all(np.abs(values[disagree] - 128.0) < 128.0)  # only on edges
        assert disagree.mean() <= 0.05
        assert result.metrics.good_fraction == pytest.approx(logged.mean())
