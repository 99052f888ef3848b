"""AprilTag: corner convention, corner order against {L}, and pose on exact renders."""

from __future__ import annotations

import numpy as np
import pytest
from landmark_scene import render_view

from quadland.camera import crazyflie_fx798t, vrep_512
from quadland.geometry import camera_pose_in_world, euler_to_matrix, wrap_angle
from quadland.vision.apriltag import CORNER_OFFSET_PX, AprilTagDetector, shared_detector

SIZE = 0.2
BLACK_HALF = 0.4 * SIZE


def _true_corners(camera, position, attitude) -> np.ndarray:
    """Pixels of the black square's corners in pupil's order: (+,+), (−,+), (−,−), (+,−)."""
    rotation_wc, center = camera_pose_in_world(
        euler_to_matrix(*attitude), position, camera.rotation_body_camera,
        camera.translation_body_camera,
    )  # fmt: skip
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
    corners_l = np.column_stack([signs * BLACK_HALF, np.zeros(4)])
    return camera.project((corners_l - center) @ rotation_wc)


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, -135.0])
def test_pupil_corners_are_half_a_pixel_off_and_in_tag_code_order(yaw_deg: float) -> None:
    camera = vrep_512()
    position, attitude = np.array([0.01, -0.02, 0.6]), (0.0, 0.0, np.deg2rad(yaw_deg))
    image = render_view(camera, "apriltag", SIZE, position, attitude)
    tags = [d for d in shared_detector().detect(image) if d.tag_id == 0]
    assert len(tags) == 1
    truth = _true_corners(camera, position, attitude)
    offset = np.asarray(tags[0].corners) - truth
    assert np.allclose(offset.mean(axis=0), [CORNER_OFFSET_PX, CORNER_OFFSET_PX], atol=0.25)
    assert np.abs(offset).max() < 1.2  # same order as {L}'s corners


@pytest.mark.parametrize(
    "position, attitude_deg",
    [
        ([0.0, 0.0, 0.5], (0, 0, 30)),
        ([0.15, -0.1, 1.0], (10, -15, -100)),
        ([0.0, 0.3, 1.8], (-5, 12, 170)),
    ],
)
def test_apriltag_pose_on_the_distorted_camera(position, attitude_deg) -> None:
    camera = crazyflie_fx798t()
    attitude = tuple(np.deg2rad(attitude_deg))
    position = np.array(position)
    image = render_view(camera, "apriltag", SIZE, position, attitude, np.random.default_rng(2), 2.0)
    detection = AprilTagDetector(camera, SIZE).process(image, 0.0)
    assert detection.fix is not None, detection.reason
    height = position[2]
    assert np.linalg.norm(detection.fix.position[:2] - position[:2]) < 0.005 + 0.03 * height
    assert abs(detection.fix.position[2] - height) < 0.003 + 0.005 * height
    assert abs(wrap_angle(detection.fix.yaw - attitude[2])) < np.deg2rad(1.0)


def test_no_tag_gives_a_reason() -> None:
    camera = vrep_512()
    image = np.full((camera.height, camera.width), 128, dtype=np.uint8)
    detection = AprilTagDetector(camera, SIZE).process(image, 0.0)
    assert detection.fix is None and detection.reason == "no tag"
