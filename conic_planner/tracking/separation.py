"""Several hosts kept apart: a control barrier on each pair's accelerations."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["separate"]


def separate(positions, velocities, accels, distance: float, max_speed: float, max_accel: float):
    """The hosts' accelerations, corrected to keep them ``distance`` [m] apart.

    A control barrier on each pair: with ``h = ‖Δp‖ − distance`` and ``ḣ``,
    ``ḧ + 2k ḣ + k² h ≥ 0`` (a critically damped approach) is linear in the pair's
    relative acceleration along the line of centres; where the nominal
    accelerations break it, half the missing relative acceleration is added to
    each host, along that line. Three passes over the pairs, then the per-axis
    limits. The rate ``k = a/(√3 v)`` (a, v the per-axis limits) keeps the braking
    it asks for, at most ``k`` times the closing speed (≤ 2√3 v), within the
    relative acceleration the limits allow along any line (≥ 2a), so hosts that
    start at least ``distance`` apart and at rest stay so. Returns the corrected
    accelerations (N, 3) [m/s²]."""
    a = np.array(accels, dtype=float)
    n = len(a)
    if n < 2 or distance <= 0.0:
        return a
    p = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    k = max_accel / (math.sqrt(3.0) * max_speed)
    for _ in range(3):
        for i in range(n):
            for j in range(i + 1, n):
                dp, dv = p[i] - p[j], v[i] - v[j]
                r = float(np.linalg.norm(dp))
                if r < 1e-9:
                    dp, r = np.array([1.0, 0.0, 0.0]), 1e-9
                u = dp / r
                hd = float(u @ dv)
                curvature = (float(dv @ dv) - hd * hd) / r
                need = -2.0 * k * hd - k * k * (r - distance) - curvature
                have = float(u @ (a[i] - a[j]))
                if have < need:
                    a[i] += 0.5 * (need - have) * u
                    a[j] -= 0.5 * (need - have) * u
    return np.clip(a, -max_accel, max_accel)
