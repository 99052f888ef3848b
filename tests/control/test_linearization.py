"""Eq. 8 against the forward model of eq. 7, and the tilt/thrust limits."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from quadland.control.config import default_control_config
from quadland.control.linearization import (
    acceleration_from_attitude_thrust,
    attitude_thrust_for_acceleration,
    limit_acceleration,
)
from quadland.geometry import euler_to_matrix

VEHICLE = default_control_config().vehicle
M, G = VEHICLE.mass_kg, VEHICLE.gravity_mps2

angles = st.floats(-math.pi, math.pi)
small = st.floats(-2.0, 2.0)


def tilt_of(roll: float, pitch: float) -> float:
    """Angle between the body z axis and the world z axis, rad."""
    return math.acos(float(np.clip(euler_to_matrix(roll, pitch, 0.3)[2, 2], -1.0, 1.0)))


@settings(max_examples=300, deadline=None)
@given(ax=small, ay=small, az=small, yaw=angles)
def test_commanded_attitude_and_thrust_produce_the_desired_acceleration(ax, ay, az, yaw):
    desired = np.array([ax, ay, az])
    command = attitude_thrust_for_acceleration(desired, yaw, VEHICLE)
    assert not command.limited_axes.any()
    # eq. 7 written out from R = Rz Ry Rx, independent of the library's forward model
    thrust_direction = euler_to_matrix(command.roll, command.pitch, yaw) @ np.array([0, 0, 1.0])
    produced = thrust_direction * command.thrust / M - np.array([0, 0, G])
    np.testing.assert_allclose(produced, desired, atol=1e-9)
    np.testing.assert_allclose(
        acceleration_from_attitude_thrust(command.roll, command.pitch, yaw, command.thrust, M, G),
        desired,
        atol=1e-9,
    )


def test_hover_is_level_at_weight():
    command = attitude_thrust_for_acceleration(np.zeros(3), 1.0, VEHICLE)
    assert command.roll == 0.0 and command.pitch == 0.0
    assert math.isclose(command.thrust, M * G)


def test_forward_acceleration_at_zero_yaw_pitches_nose_down_in_flu():
    # x forward, z up: accelerating toward +x tilts thrust toward +x, i.e. positive pitch
    command = attitude_thrust_for_acceleration(np.array([1.0, 0, 0]), 0.0, VEHICLE)
    assert command.pitch > 0 and abs(command.roll) < 1e-12
    # toward +y (left) needs a negative roll (right wing up)
    command = attitude_thrust_for_acceleration(np.array([0, 1.0, 0]), 0.0, VEHICLE)
    assert command.roll < 0 and abs(command.pitch) < 1e-12


@settings(max_examples=200, deadline=None)
@given(ax=st.floats(-50, 50), ay=st.floats(-50, 50), az=st.floats(-50, 50), yaw=angles)
def test_limits_keep_tilt_thrust_and_direction(ax, ay, az, yaw):
    desired = np.array([ax, ay, az])
    command = attitude_thrust_for_acceleration(desired, yaw, VEHICLE)
    assert tilt_of(command.roll, command.pitch) <= VEHICLE.max_tilt_rad + 1e-9
    assert 0.0 < command.thrust <= VEHICLE.max_thrust_n + 1e-12
    achieved = command.achieved_acceleration
    assert achieved[2] + G >= VEHICLE.min_vertical_acceleration_mps2 - 1e-12
    # the command produces exactly what it reports as achieved
    np.testing.assert_allclose(
        acceleration_from_attitude_thrust(command.roll, command.pitch, yaw, command.thrust, M, G),
        achieved,
        atol=1e-9,
    )
    # horizontal direction is kept, only the length shrinks
    if np.hypot(ax, ay) > 1e-6 and np.hypot(*achieved[:2]) > 1e-9:
        cross = desired[0] * achieved[1] - desired[1] * achieved[0]
        assert abs(cross) <= 1e-9 * np.hypot(ax, ay) * np.hypot(*achieved[:2]) + 1e-12
        assert desired[:2] @ achieved[:2] > 0


def test_limit_reports_the_limited_axes():
    command = attitude_thrust_for_acceleration(np.array([30.0, 0.0, 0.0]), 0.0, VEHICLE)
    assert command.limited_axes.tolist() == [True, False, False]
    assert math.isclose(command.pitch, VEHICLE.max_tilt_rad, rel_tol=1e-9)
    falling = limit_acceleration(np.array([0.0, 0.0, -20.0]), VEHICLE)
    assert math.isclose(falling[2] + G, VEHICLE.min_vertical_acceleration_mps2)


def test_thrust_limit_takes_horizontal_before_vertical():
    max_up = VEHICLE.max_thrust_n / M - G
    command = attitude_thrust_for_acceleration(np.array([3.0, 0.0, max_up]), 0.0, VEHICLE)
    np.testing.assert_allclose(command.achieved_acceleration, [0.0, 0.0, max_up], atol=1e-9)
    assert math.isclose(command.thrust, VEHICLE.max_thrust_n)
