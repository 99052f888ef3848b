"""Process and measurement models of the EKF (§5.3.3), as pure functions on numpy arrays.

State x (10): position p in {W} (m, 0:3), velocity v in {W} (m/s, 3:6),
accelerometer bias b in {B} (m/s², 6:9) and the yaw offset δψ (rad, 9) of
the landmark frame against the autopilot's yaw: the body attitude in {W} is
R_WB = Rz(ψ_autopilot + δψ) Ry(θ) Rx(φ) with the autopilot's roll φ, pitch
θ and yaw ψ.

Each measurement model returns the predicted measurement h(x) and its
Jacobian H = ∂h/∂x (rows: measurement components, columns: state).
"""

from __future__ import annotations

import math

import numpy as np

from quadland.geometry import FloatArray

STATE_DIM = 10
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
BIAS = slice(6, 9)
YAW_OFFSET = 9


Rows = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]


def rotation_zyx(roll: float, pitch: float, yaw: float) -> Rows:
    """The rows of R = Rz(yaw) Ry(pitch) Rx(roll) (body → world, rad), as Python floats.

    The same matrix as :func:`quadland.geometry.euler_to_matrix`, without
    scipy's per-call overhead: the filter evaluates it on every IMU sample.
    """
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def rotation_zyx_into(out: FloatArray, roll: float, pitch: float, yaw: float) -> FloatArray:
    """Write :func:`rotation_zyx` (body → world, rad) into ``out`` (3×3); returns ``out``."""
    out[...] = rotation_zyx(roll, pitch, yaw)
    return out


def z_cross(vector: FloatArray) -> FloatArray:
    """e_z × vector: the derivative of Rz(δψ)·vector with respect to δψ at the current δψ."""
    return np.array([-vector[1], vector[0], 0.0])


def landmark_model(
    state: FloatArray,
    rotation_world_body: FloatArray,
    autopilot_yaw: float,
    lever_body: FloatArray,
    with_yaw: bool,
) -> tuple[FloatArray, FloatArray]:
    """A landmark fix: the position of a point at ``lever_body`` (m, in {B}) in {W}, and yaw.

    h = p + R_WB·lever (m) and, ``with_yaw``, ψ_autopilot + δψ (rad).
    """
    lever_world = rotation_world_body @ lever_body
    rows = 4 if with_yaw else 3
    predicted = np.empty(rows)
    predicted[:3] = state[POSITION] + lever_world
    jacobian = np.zeros((rows, STATE_DIM))
    jacobian[0, 0] = jacobian[1, 1] = jacobian[2, 2] = 1.0
    jacobian[:3, YAW_OFFSET] = z_cross(lever_world)
    if with_yaw:
        predicted[3] = autopilot_yaw + state[YAW_OFFSET]
        jacobian[3, YAW_OFFSET] = 1.0
    return predicted, jacobian


def body_velocity_model(
    state: FloatArray, rotation_world_body: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Velocity in {B} (m/s): h = R_WBᵀ v."""
    rotation_t = rotation_world_body.T
    velocity = state[VELOCITY]
    jacobian = np.zeros((3, STATE_DIM))
    jacobian[:, VELOCITY] = rotation_t
    jacobian[:, YAW_OFFSET] = -rotation_t @ z_cross(velocity)
    return rotation_t @ velocity, jacobian


def velocity_over_height_model(
    state: FloatArray, rotation_world_body: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Velocity in {B} over the height above the ground plane z = 0 (1/s): h = R_WBᵀ v / z.

    The continuous homography gives v/d with d the camera's distance to the
    ground plane, which is the height z for a camera at the body's center.
    """
    height = state[2]
    velocity_body, jacobian = body_velocity_model(state, rotation_world_body)
    jacobian /= height
    jacobian[:, 2] = -velocity_body / height**2
    return velocity_body / height, jacobian


def range_model(
    state: FloatArray, rotation_world_body: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Distance along −z_B to the ground plane z = 0 (m): h = z / (R_WB)₂₂."""
    cos_tilt = rotation_world_body[2, 2]
    jacobian = np.zeros((1, STATE_DIM))
    jacobian[0, 2] = 1.0 / cos_tilt
    return np.array([state[2] / cos_tilt]), jacobian
