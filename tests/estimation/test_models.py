"""Measurement models: values from first principles, Jacobians against finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from quadland.estimation.models import (
    STATE_DIM,
    YAW_OFFSET,
    body_velocity_model,
    landmark_model,
    range_model,
    rotation_zyx_into,
    velocity_over_height_model,
)
from quadland.geometry import euler_to_matrix

ROLL, PITCH, AUTOPILOT_YAW = 0.12, -0.2, 0.9
LEVER = np.array([0.04, -0.01, -0.03])


def rotation_of(state: np.ndarray) -> np.ndarray:
    return euler_to_matrix(ROLL, PITCH, AUTOPILOT_YAW + state[YAW_OFFSET])


MODELS = {
    "landmark with yaw": lambda x: landmark_model(x, rotation_of(x), AUTOPILOT_YAW, LEVER, True),
    "landmark without yaw": lambda x: landmark_model(
        x, rotation_of(x), AUTOPILOT_YAW, LEVER, False
    ),
    "body velocity": lambda x: body_velocity_model(x, rotation_of(x)),
    "velocity over height": lambda x: velocity_over_height_model(x, rotation_of(x)),
    "range": lambda x: range_model(x, rotation_of(x)),
}


@pytest.mark.parametrize("name", MODELS)
def test_jacobian_matches_finite_differences(name):
    model = MODELS[name]
    state = np.array([0.3, -0.4, 1.3, 0.2, -0.35, 0.1, 0.05, -0.02, 0.1, 0.25])
    _, jacobian = model(state)
    numeric = np.zeros_like(jacobian)
    step = 1e-6
    for i in range(STATE_DIM):
        delta = np.zeros(STATE_DIM)
        delta[i] = step
        numeric[:, i] = (model(state + delta)[0] - model(state - delta)[0]) / (2 * step)
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_values_are_the_physical_quantities():
    state = np.array([0.3, -0.4, 1.3, 0.2, -0.35, 0.1, 0.0, 0.0, 0.0, 0.25])
    rotation = rotation_of(state)
    velocity_body = rotation.T @ state[3:6]
    np.testing.assert_allclose(body_velocity_model(state, rotation)[0], velocity_body)
    np.testing.assert_allclose(velocity_over_height_model(state, rotation)[0], velocity_body / 1.3)
    # The range ray p − s·z_B meets the floor where p_z − s (z_B)_z = 0.
    distance = range_model(state, rotation)[0][0]
    assert state[2] - distance * rotation[2, 2] == pytest.approx(0.0)
    value, _ = landmark_model(state, rotation, AUTOPILOT_YAW, LEVER, True)
    np.testing.assert_allclose(value[:3], state[:3] + rotation @ LEVER)
    assert value[3] == pytest.approx(AUTOPILOT_YAW + 0.25)


@pytest.mark.parametrize("angles", [(0.0, 0.0, 0.0), (0.3, -0.7, 2.5), (-1.2, 1.0, -3.0)])
def test_fast_rotation_equals_the_geometry_module(angles):
    np.testing.assert_allclose(
        rotation_zyx_into(np.empty((3, 3)), *angles), euler_to_matrix(*angles), atol=1e-15
    )
