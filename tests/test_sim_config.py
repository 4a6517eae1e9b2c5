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
        ("dt", 0.0, r"config.dt must lie in \[1e-06, 10000\] s"),
        ("dt", 1e6, r"config.dt must lie in"),
        ("max_accel", 1e12, r"config.max_accel must be ≤ 100000"),
        ("threat", (0, 0, 1e9), r"config.threat must have components of magnitude ≤ 1e\+07"),
        ("threat_velocity", (1e5, 0, 0), r"config.threat_velocity must have components"),
        ("host", (0, 0, 50), r"config.host must lie outside the threat"),
        ("threat_radius", 1e6, r"config.threat_radius must lie in \[0.001, 100\] m"),
        ("steps", 10_000_000, r"config.steps must be at most 100,000"),
        ("scenario", "nope", r"config.scenario must be one of"),
        ("hosts", 9, r"config.hosts must be at most 8"),
        ("min_standoff", -1.0, r"config.min_standoff must lie in"),
        ("steps", 0, r"config.steps must be a whole number ≥ 1"),
        ("host", (0, 0), r"config.host must have shape"),
        ("weights", (1, 2), r"weights must be four numbers"),
        ("robustness", "eccentric", r"config.robustness must be one of"),
        ("flight_cost", (1, -1, 1), r"FlightCost.climb must lie in"),
        ("robust_cones", "yes", r"config.robust_cones must be True or False"),
        ("confidence", 1.0, r"config.confidence must lie in"),
        ("anchor", "threat", r"config.anchor must be one of \('estimate', 'plan'\)"),
        ("min_area", -1.0, r"config.min_area must lie in \[0, 65536\] px²"),
        ("min_area", "big", r"config.min_area must be"),
        ("transit_weight", -0.1, r"config.transit_weight must lie in \[0, 1000\] J/s"),
        ("switch_cost", 1.5, r"config.switch_cost must lie in \[0, 1\]"),
        ("covariance_horizon", float("inf"), r"config.covariance_horizon must be finite"),
        ("covariance_horizon", -1.0, r"config.covariance_horizon must lie in \[0, 1000\] s"),
    ],
)
def test_bad_configs_name_the_field(field, value, match):
    with pytest.raises(InputError, match=match):
        simulate(SimConfig(**{field: value}))


def test_validated_converts_once_into_the_loops_types():
    # Lists become tuples of floats; weights, flight cost and faults their classes,
    # with the values given (the loop reads these and converts nothing again).
    from conic_planner import FlightCost, Weights
    from conic_planner.sim import Faults

    cfg = SimConfig(
        host=[1, 2, 3],
        weights=[1, 0, 0, 0],
        flight_cost=(1.0, 3.0, 0.5),
        faults="drop=0.25,delay=2",
    ).validated()
    assert cfg.host == (1.0, 2.0, 3.0) and all(type(v) is float for v in cfg.host)
    assert isinstance(cfg.weights, Weights) and tuple(cfg.weights) == (1.0, 0.0, 0.0, 0.0)
    assert isinstance(cfg.flight_cost, FlightCost)
    assert (cfg.flight_cost.lateral, cfg.flight_cost.climb, cfg.flight_cost.descend) == (1, 3, 0.5)
    assert isinstance(cfg.faults, Faults) and (cfg.faults.drop, cfg.faults.delay) == (0.25, 2)
    assert cfg.validated() == cfg  # idempotent
