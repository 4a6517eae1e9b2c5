"""The host the loop flies: a vehicle interface, and the simulator's double
integrator that implements it.

The closed loop reads each host's state from a :class:`Vehicle` and sends it the
MPC's first step; anything that speaks this interface can be flown by the same
loop (the simulator's :class:`DoubleIntegrator` is one such vehicle).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from conic_planner.exceptions import InputError
from conic_planner.validation import (
    MAX_ACCEL,
    MAX_COORDINATE,
    MAX_HOST_SPEED,
    as_positive,
    as_vector,
)

__all__ = ["DoubleIntegrator", "Setpoint", "Vehicle", "first_step"]


@dataclass(frozen=True)
class Setpoint:
    """What the loop sends a vehicle each step, in the planner's world frame.

    Attributes:
        acceleration: The MPC's first acceleration [m/s²].
        velocity: The velocity it gives one step ahead [m/s], or None.
        position: The position it gives one step ahead [m], or None.
    """

    acceleration: NDArray[np.float64]
    velocity: NDArray[np.float64] | None = None
    position: NDArray[np.float64] | None = None


class Vehicle(Protocol):
    """A host: its state in the planner's world frame, and a setpoint to follow."""

    @property
    def position(self) -> NDArray[np.float64]:
        """The host's position [m]."""
        ...

    @property
    def velocity(self) -> NDArray[np.float64]:
        """The host's velocity [m/s]."""
        ...

    @property
    def attitude(self) -> tuple[float, float, float] | None:
        """The body's roll, pitch and yaw [rad] (NED, as ``ATTITUDE`` gives them), or
        None for a point mass."""
        ...

    @property
    def gimbal(self) -> tuple[float, float, float, float] | None:
        """The gimbal's attitude quaternion (w, x, y, z), or None when it reports none
        (the loop then takes the camera to point where it was told)."""
        ...

    @property
    def time(self) -> float:
        """The vehicle's clock [s] since the loop connected to it."""
        ...

    def command(self, setpoint: Setpoint) -> None:
        """Follow ``setpoint`` from now on."""
        ...

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds pass (a simulated vehicle moves; a real one's clock
        runs by itself, and the loop waits instead)."""
        ...


#: A vehicle with a gimbal of its own may also have ``point_at(target)`` (world frame
#: [m]), which the loop calls each step with the filter's estimate of the threat.


class DoubleIntegrator:
    """The simulator's host: ``p ← p + ΔT v + ½ΔT² a``, ``v ← clip(v + ΔT a)``, with
    the acceleration clipped to ±``max_accel`` and the velocity to ±``max_speed``
    per axis (the limits the MPC plans with).

    Args:
        position: The start [m].
        max_speed: Per-axis speed limit [m/s].
        max_accel: Per-axis acceleration limit [m/s²].
    """

    def __init__(self, position, max_speed: float, max_accel: float) -> None:
        self.p = as_vector("position", position, 3, InputError, MAX_COORDINATE).copy()
        self.v = np.zeros(3)
        self.max_speed = as_positive("max_speed", max_speed, InputError, MAX_HOST_SPEED)
        self.max_accel = as_positive("max_accel", max_accel, InputError, MAX_ACCEL)
        self.a = np.zeros(3)
        self.t = 0.0

    @property
    def position(self) -> NDArray[np.float64]:
        return self.p

    @property
    def velocity(self) -> NDArray[np.float64]:
        return self.v

    #: A point mass with a perfect gimbal: no body attitude, no gimbal report.
    attitude = None
    gimbal = None

    @property
    def time(self) -> float:
        """The simulated time [s]: the sum of the steps advanced."""
        return self.t

    def command(self, setpoint: Setpoint) -> None:
        a = np.asarray(setpoint.acceleration, dtype=float)
        if a.shape != (3,) or not np.all(np.isfinite(a)):
            raise InputError(f"a setpoint's acceleration must be 3 finite numbers, got {a!r}")
        self.a = np.clip(a, -self.max_accel, self.max_accel)

    def advance(self, dt: float) -> None:
        dt = as_positive("dt", dt)
        self.t += dt
        self.p = self.p + dt * self.v + 0.5 * dt**2 * self.a
        self.v = np.clip(self.v + dt * self.a, -self.max_speed, self.max_speed)


def first_step(p, v, a, dt: float, max_speed: float) -> Setpoint:
    """The setpoint of one step of ΔT [s] from position ``p`` [m] and velocity ``v``
    [m/s] under the acceleration ``a`` [m/s²] (already within the limits): the
    double integrator's ``v₁ = clip(v + ΔT a, ±max_speed)`` and
    ``p₁ = p + ΔT v + ½ΔT² a``, the state the MPC plans one step ahead."""
    a = np.asarray(a, dtype=float)
    velocity = np.clip(v + dt * a, -max_speed, max_speed)
    return Setpoint(a, velocity, p + dt * v + 0.5 * dt * dt * a)
