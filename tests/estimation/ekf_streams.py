"""Synthetic sensor streams for the EKF tests: exact IMU readings of a known motion."""

from __future__ import annotations

import numpy as np

from quadland.geometry import FloatArray, euler_to_matrix
from quadland.messages import Attitude, ImuSample, LandmarkFix

GRAVITY = 9.81


def imu_reading(
    t: float,
    acceleration_world: FloatArray,
    roll: float,
    pitch: float,
    yaw: float,
    bias_body: FloatArray | None = None,
) -> tuple[ImuSample, Attitude]:
    """The exact specific force (plus a body-frame bias) of an acceleration, and the attitude."""
    rotation = euler_to_matrix(roll, pitch, yaw)
    force = rotation.T @ (np.asarray(acceleration_world) + np.array([0.0, 0.0, GRAVITY]))
    if bias_body is not None:
        force = force + bias_body
    return ImuSample(t=t, gyro=np.zeros(3), accel=force), Attitude(t, roll, pitch, yaw)


def fix(
    t: float, position: FloatArray, std: float = 0.01, yaw: float | None = None, yaw_std=0.01
) -> LandmarkFix:
    """A landmark fix of the body at ``position`` with an isotropic σ (m) and yaw σ (rad)."""
    covariance = np.diag([std**2, std**2, std**2, yaw_std**2])
    return LandmarkFix(
        t=t,
        position=np.asarray(position, dtype=float),
        yaw=yaw,
        covariance=covariance,
        strategy="test",
    )
