"""A test double of the vehicle: eq. 7 with an instant attitude loop and a hard floor.

Closed form, no dependence on quadland.sim: the controllers are tested against
the model they were derived from; the simulator's richer dynamics are the
benchmark's business.
"""

from __future__ import annotations

import numpy as np

from quadland.control.config import VehicleLimits
from quadland.geometry import euler_to_matrix
from quadland.messages import Attitude, AttitudeThrustCommand, ImuSample, StateEstimate


class PointMass:
    def __init__(self, vehicle: VehicleLimits, position=(0.0, 0.0, 0.0), yaw: float = 0.0):
        self.vehicle = vehicle
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(3)
        self.yaw = yaw
        self.roll = self.pitch = 0.0
        self.specific_force_world = np.array([0.0, 0.0, vehicle.gravity_mps2])
        self.touchdown_speed: float | None = None
        self.airborne = False

    def step(self, command: AttitudeThrustCommand, dt: float, push=(0.0, 0.0, 0.0)) -> None:
        """Advance dt (s) under a command and an extra world acceleration ``push`` (m/s²)."""
        g = self.vehicle.gravity_mps2
        self.roll, self.pitch = command.roll, command.pitch
        rotation = euler_to_matrix(self.roll, self.pitch, self.yaw)
        thrust = float(np.clip(command.thrust, 0.0, self.vehicle.max_thrust_n))
        acceleration = rotation[:, 2] * thrust / self.vehicle.mass_kg + np.asarray(push)
        acceleration[2] -= g
        velocity_before = self.velocity.copy()
        self.velocity = self.velocity + acceleration * dt
        self.position = self.position + self.velocity * dt
        self.yaw += command.yaw_rate * dt
        floor = self.vehicle.rest_height_m
        if self.position[2] <= floor:
            if self.airborne:  # the vertical speed (m/s) of the latest contact after a flight
                self.touchdown_speed = float(-self.velocity[2])
                self.airborne = False
            self.position[2] = floor
            self.velocity = np.zeros(3)
        else:
            self.airborne = True
        self.specific_force_world = (self.velocity - velocity_before) / dt + np.array([0, 0, g])

    def estimate(self, t: float, sigma: float = 1e-3) -> StateEstimate:
        return StateEstimate(
            t=t,
            position=self.position.copy(),
            velocity=self.velocity.copy(),
            attitude=Attitude(t=t, roll=self.roll, pitch=self.pitch, yaw=self.yaw),
            covariance=np.eye(6) * sigma**2,
            valid=True,
        )

    def imu(self, t: float) -> ImuSample:
        rotation = euler_to_matrix(self.roll, self.pitch, self.yaw)
        return ImuSample(t=t, gyro=np.zeros(3), accel=rotation.T @ self.specific_force_world)
