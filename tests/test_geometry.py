"""Rotation conventions (eq. 6) and rigid transforms against closed forms and scipy."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quadland.geometry import (
    R_BC_DOWNWARD,
    camera_pose_in_world,
    euler_to_matrix,
    invert_transform,
    make_transform,
    matrix_to_euler,
    skew,
    wrap_angle,
)

angles = st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3)


def eq6(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The thesis' eq. 6 written out element by element."""
    cf, sf = np.cos(roll), np.sin(roll)
    ct, st_ = np.cos(pitch), np.sin(pitch)
    cp, sp = np.cos(yaw), np.sin(yaw)
    return np.array(
        [
            [cp * ct, cp * st_ * sf - sp * cf, cp * st_ * cf + sp * sf],
            [sp * ct, sp * st_ * sf + cp * cf, sp * st_ * cf - cp * sf],
            [-st_, ct * sf, ct * cf],
        ]
    )


@given(angles, angles, st.floats(-np.pi, np.pi))
def test_euler_matches_eq6_and_scipy(roll: float, pitch: float, yaw: float) -> None:
    rotation = euler_to_matrix(roll, pitch, yaw)
    np.testing.assert_allclose(rotation, eq6(roll, pitch, yaw), atol=1e-12)
    rz = Rotation.from_euler("z", yaw).as_matrix()
    ry = Rotation.from_euler("y", pitch).as_matrix()
    rx = Rotation.from_euler("x", roll).as_matrix()
    np.testing.assert_allclose(rotation, rz @ ry @ rx, atol=1e-12)
    np.testing.assert_allclose(matrix_to_euler(rotation), (roll, pitch, yaw), atol=1e-9)


def test_positive_pitch_tilts_thrust_forward() -> None:
    # Thrust along z_B; a positive pitch must tip it toward +x_W (eq. 7a with ψ = φ = 0).
    thrust_direction = euler_to_matrix(0.0, 0.2, 0.0) @ np.array([0.0, 0.0, 1.0])
    assert thrust_direction[0] == pytest.approx(np.sin(0.2))
    # A positive roll tips it toward −y_W (eq. 7b).
    thrust_direction = euler_to_matrix(0.2, 0.0, 0.0) @ np.array([0.0, 0.0, 1.0])
    assert thrust_direction[1] == pytest.approx(-np.sin(0.2))


def test_wrap_angle() -> None:
    assert wrap_angle(3 * np.pi / 2) == pytest.approx(-np.pi / 2)
    assert wrap_angle(-3 * np.pi / 2) == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(wrap_angle(np.array([0.1, 2 * np.pi + 0.1])), [0.1, 0.1])


def test_skew_is_cross_product() -> None:
    v, w = np.array([1.0, -2.0, 3.0]), np.array([0.5, 4.0, -1.0])
    np.testing.assert_allclose(skew(v) @ w, np.cross(v, w))


def test_transform_inverse() -> None:
    transform = make_transform(euler_to_matrix(0.1, -0.3, 2.0), [1.0, 2.0, -3.0])
    np.testing.assert_allclose(invert_transform(transform) @ transform, np.eye(4), atol=1e-12)


def test_downward_camera_mounting() -> None:
    # Level body facing +x_W: the optical axis points down and the image top is ahead.
    rotation_wc, position_wc = camera_pose_in_world(np.eye(3), [0, 0, 1], R_BC_DOWNWARD, [0, 0, 0])
    optical_axis, image_down, image_right = rotation_wc[:, 2], rotation_wc[:, 1], rotation_wc[:, 0]
    np.testing.assert_allclose(optical_axis, [0, 0, -1])
    np.testing.assert_allclose(image_down, [-1, 0, 0])  # image down = body back
    np.testing.assert_allclose(image_right, [0, -1, 0])  # image right = body right
    assert np.linalg.det(R_BC_DOWNWARD) == pytest.approx(1.0)
    np.testing.assert_allclose(position_wc, [0, 0, 1])
