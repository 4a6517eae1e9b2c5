"""A run's configuration: bad fields are named."""

from __future__ import annotations

import pytest

from conic_planner import InputError
from conic_planner.sim import SimConfig, simulate


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("motion", "zigzag", r"config.motion must be one of"),
        ("policy", "teleport", r"config.policy must be one of"),
        ("dt", 0.0, r"config.dt must be > 0"),
        ("steps", 0, r"config.steps must be a whole number ≥ 1"),
        ("host", (0, 0), r"config.host must have shape"),
        ("weights", (1, 2), r"weights must be four numbers"),
        ("robustness", "eccentric", r"config.robustness must be one of"),
        ("flight_cost", (1, -1, 1), r"FlightCost.climb must lie in"),
        ("robust_cones", "yes", r"config.robust_cones must be True or False"),
        ("confidence", 1.0, r"config.confidence must lie in"),
        ("anchor", "threat", r"config.anchor must be one of \('estimate', 'plan'\)"),
    ],
)
def test_bad_configs_name_the_field(field, value, match):
    with pytest.raises(InputError, match=match):
        simulate(SimConfig(**{field: value}))
