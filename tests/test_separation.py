"""The multi-host control barrier: hosts that start apart stay apart."""

from __future__ import annotations

import math

import numpy as np

from conic_planner.tracking.separation import separate


def test_separation_filter_keeps_two_hosts_apart():
    """Two hosts flown straight at each other at full speed stop short of the
    separation (the barrier, not the policies, keeps them apart)."""
    p = np.array([[-30.0, 0.0, 0.0], [30.0, 0.0, 0.0]])
    v = np.array([[8.0, 0.0, 0.0], [-8.0, 0.0, 0.0]])
    dt, a_max, d = 0.1, 4.0, 10.0
    closest = math.inf
    for _ in range(200):
        a = separate(p, v, np.array([[4.0, 0, 0], [-4.0, 0, 0]]), d, 8.0, a_max)
        assert np.all(np.abs(a) <= a_max)
        p = p + dt * v + 0.5 * dt * dt * a
        v = np.clip(v + dt * a, -8.0, 8.0)
        closest = min(closest, float(np.linalg.norm(p[0] - p[1])))
    assert closest >= d
