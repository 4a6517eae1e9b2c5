"""The host as a vehicle (``conic_planner.sim.vehicle``): the simulator's double
integrator, and the loop flying a vehicle of the user's."""

from __future__ import annotations

import numpy as np
import pytest

from conic_planner import InputError
from conic_planner.sim import Loop, SimConfig
from conic_planner.sim.vehicle import DoubleIntegrator, Setpoint


def test_the_double_integrator_is_constant_acceleration_kinematics_within_its_limits():
    # Against the closed form p(t) = p0 + v0 t + ½ a t², v = v0 + a t, step by step,
    # until the speed limit binds; then the velocity is held at the limit (per axis).
    rng = np.random.default_rng(4)
    for _ in range(20):
        p0, a = rng.normal(0, 50, 3), rng.uniform(-3.9, 3.9, 3)
        car = DoubleIntegrator(p0, 8.0, 4.0)
        car.command(Setpoint(a))
        dt, n = 0.1, 15
        for _ in range(n):
            car.advance(dt)
        t = dt * n
        np.testing.assert_allclose(car.velocity, a * t, rtol=1e-12)
        np.testing.assert_allclose(car.position, p0 + 0.5 * a * t * t, rtol=1e-12, atol=1e-9)
        car.command(Setpoint(np.array([40.0, -40.0, 0.0])))  # clipped to ±4 m/s²
        for _ in range(40):
            car.advance(dt)
        np.testing.assert_array_equal(car.velocity[:2], [8.0, -8.0])
    with pytest.raises(InputError, match="3 finite numbers"):
        car.command(Setpoint(np.array([np.nan, 0.0, 0.0])))
    with pytest.raises(InputError):
        DoubleIntegrator([0, 0], 8.0, 4.0)


class Recorder(DoubleIntegrator):
    """A user's vehicle: the simulator's, recording each setpoint it is sent."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.sent = []

    def command(self, setpoint: Setpoint) -> None:
        self.sent.append(setpoint.acceleration.copy())
        super().command(setpoint)


def test_the_loop_flies_the_vehicles_it_is_given():
    # The same run as with the loop's own double integrators, every setpoint sent
    # to the given vehicle, whose positions are the log's.
    cfg = SimConfig(steps=15)
    own = Loop(cfg).run()
    vehicle = Recorder(cfg.host, cfg.max_speed, cfg.max_accel)
    given = Loop(cfg, vehicles=[vehicle]).run()
    assert len(vehicle.sent) == 15
    for a, b in zip(own.log, given.log, strict=True):
        assert (a["host_x"], a["host_y"], a["host_z"]) == (b["host_x"], b["host_y"], b["host_z"])
    np.testing.assert_array_equal(vehicle.sent[-1], [given.log[-1][f"accel_{c}"] for c in "xyz"])
    with pytest.raises(InputError, match="one per host"):
        Loop(cfg, vehicles=[vehicle, vehicle])


def test_the_double_integrator_keeps_time_and_has_no_attitude():
    from conic_planner.sim import DoubleIntegrator

    v = DoubleIntegrator((0.0, 0.0, 0.0), 5.0, 2.0)
    assert v.time == 0.0 and v.attitude is None and v.gimbal is None
    for _ in range(7):
        v.advance(0.1)
    assert v.time == pytest.approx(0.7)
