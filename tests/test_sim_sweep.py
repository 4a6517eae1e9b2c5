"""Sweeps: the same rows in-process, on a process pool and on a local dask
cluster, seed for seed."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import pytest

from conic_planner import InputError
from conic_planner.sim import SimConfig, expand, sweep

BASE = SimConfig(steps=20, policy="cone")


def configs():
    return expand(BASE, scenario=["scene-b", "random"], seed=[0, 1])


def comparable(rows):
    """The rows without the wall-clock timings (which differ run to run)."""
    return [
        {k: v for k, v in r.items() if not k.endswith(("_ms_median", "_ms_mean", "_ms_p99"))}
        for r in rows
    ]


def test_expand_makes_the_grid():
    grid = configs()
    assert len(grid) == 4
    assert {(c.scenario, c.seed) for c in grid} == {
        ("scene-b", 0),
        ("scene-b", 1),
        ("random", 0),
        ("random", 1),
    }
    with pytest.raises(InputError, match="SimConfig has no field 'colour'"):
        expand(BASE, colour=["red"])


def test_process_pool_equals_in_process():
    here = sweep(configs())
    with ProcessPoolExecutor(max_workers=2) as pool:
        there = sweep(configs(), executor=pool)
    assert comparable(there) == comparable(here)
    assert [r["seed"] for r in here] == [0, 1, 0, 1]


def test_dask_cluster_equals_in_process():
    distributed = pytest.importorskip("distributed")
    here = sweep(configs())
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        there = sweep(configs(), executor=client.get_executor())
    assert comparable(there) == comparable(here)
