"""The flight cost: eq. (9)'s distance when isotropic, its distance against NumPy,
climbing dearer than descending, and its direction checked."""

from __future__ import annotations

import numpy as np
import pytest
from inputs import WEIGHTS, outside_scenarios

from conic_planner import (
    FlightCost,
    InputError,
    Planner,
    paper,
)


def test_isotropic_flight_cost_is_eq_9_exactly():
    """FlightCost(1, 1, 1) is the paper's model: the same plans as the default,
    Table 4's selections included."""
    for ex in paper.EXAMPLES:
        args = (ex.ellipses, paper.HOST, paper.THREAT, ex.threat_velocity, ex.dt)
        a = Planner(paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights).plan(*args)
        b = Planner(
            paper.CAMERA, paper.BACKGROUND_RANGE, ex.weights, flight_cost=FlightCost()
        ).plan(*args)
        assert a.best_index == b.best_index
        for p, q in zip(a.cones, b.cones, strict=True):
            assert p.status == q.status
            if p.found:
                np.testing.assert_array_equal(p.position, q.position)


def test_flight_cost_distance_against_numpy(rng):
    for _ in range(200):
        lat, climb, desc = rng.uniform(0, 5, 3)
        up = rng.normal(size=3)
        fc = FlightCost(lat, climb, desc, up=up)
        delta = rng.normal(0, 10, 3)
        u = up / np.linalg.norm(up)
        vertical = delta @ u
        horiz = delta - vertical * u
        rise = climb * vertical if vertical > 0 else -desc * vertical
        assert fc.distance(delta) == pytest.approx(np.hypot(lat * np.linalg.norm(horiz), rise))
    assert FlightCost().distance([3.0, 4.0, 12.0]) == pytest.approx(13.0)


def test_flight_cost_makes_climbing_dearer():
    """A dearer climb never plans a higher position than the default (same cone)."""
    for s in outside_scenarios(5, 8):
        up = np.array([0.0, -1.0, 0.0])
        base = Planner(s.camera, s.background_range, WEIGHTS).plan(*s.plan_args()).cones[0]
        dear = (
            Planner(s.camera, s.background_range, WEIGHTS, flight_cost=FlightCost(climb=10.0))
            .plan(*s.plan_args())
            .cones[0]
        )
        rise_dear = max((dear.position - s.host) @ up, 0.0)
        assert rise_dear <= max((base.position - s.host) @ up, 0.0) + 1e-6


def test_flight_cost_up_must_be_a_direction():
    with pytest.raises(InputError):
        FlightCost(up=(0, 0, 0))
    with pytest.raises(InputError):
        FlightCost.coerce(3.0)
