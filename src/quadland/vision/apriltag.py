"""AprilTag landmark: 6-DoF pose from the four corners (pupil-apriltags, AprilTag 3).

pupil-apriltags reports corners +0.5 px in both axes from OpenCV's
pixel-center convention (it counts from the pixel's corner), so 0.5 px is
subtracted before the corners are undistorted. Its corner order is tied to
the decoded code: seen as printed (image top up), corner 0 is the black
square's top-right, then top-left, bottom-left, bottom-right, i.e. in {L}
(x right, y up) (+s/2, +s/2), (−s/2, +s/2), (−s/2, −s/2), (+s/2, −s/2) with s
the black square's side (8/10 of the marker's outer size, see
:mod:`quadland.markers`). The pose comes from ``cv2.solvePnP`` with
``SOLVEPNP_IPPE_SQUARE`` on the undistorted, normalised corners; no IMU.
"""

from __future__ import annotations

import time
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray
from pupil_apriltags import Detector

from quadland.camera import CameraModel
from quadland.geometry import FloatArray, matrix_to_euler
from quadland.markers import APRILTAG_BLACK_CELLS, APRILTAG_FAMILY, APRILTAG_TOTAL_CELLS
from quadland.messages import Attitude, LandmarkFix
from quadland.vision.landmark import LandmarkDetection, check_frame
from quadland.vision.landmark_pose import fix_covariance

#: pupil-apriltags' corner offset from OpenCV's pixel-center convention, px.
CORNER_OFFSET_PX = 0.5
#: pupil corner index for each of IPPE_SQUARE's object points (−+, ++, +−, −−).
_IPPE_ORDER = (1, 0, 3, 2)
STRATEGY = "apriltag"


def tag_object_points(black_side_m: float) -> FloatArray:
    """IPPE_SQUARE's object points in {L}: (−s/2, s/2), (s/2, s/2), (s/2, −s/2), (−s/2, −s/2)."""
    half = black_side_m / 2.0
    return np.array(
        [[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]]
    )


@lru_cache(maxsize=4)
def shared_detector(quad_decimate: float = 2.0, threads: int = 1) -> Detector:
    """One pupil-apriltags detector per setting, kept for the process' life.

    Creating and freeing many detectors has been seen to corrupt the heap
    (pupil-labs/apriltags issues #34 and #39), so they are shared instead.
    A detector must not be used from two threads at once.
    """
    return Detector(families=APRILTAG_FAMILY, nthreads=threads, quad_decimate=quad_decimate)


class AprilTagDetector:
    """Detects one tag36h11 id and gives the body's pose in {L}; same interface as
    :class:`~quadland.vision.landmark.LandmarkDetector`."""

    def __init__(
        self,
        camera: CameraModel,
        size_m: float,
        tag_id: int = 0,
        quad_decimate: float = 2.0,
        threads: int = 1,
    ) -> None:
        self.camera = camera
        self.tag_id = int(tag_id)
        self.black_side_m = size_m * APRILTAG_BLACK_CELLS / APRILTAG_TOTAL_CELLS
        self._object_points = tag_object_points(self.black_side_m)
        self._detector = shared_detector(quad_decimate, threads)

    def reset(self) -> None:
        """No track is kept; present for the common detector interface."""

    @property
    def locked(self) -> bool:
        return False

    def process(
        self, image: NDArray[np.uint8], t: float, attitude: Attitude | None = None
    ) -> LandmarkDetection:
        """Detect the tag in one frame (sensed at t, s); ``attitude`` is not used."""
        start = time.perf_counter()
        frame = check_frame(image, self.camera)
        detection = self._detect(frame, t)
        elapsed = (time.perf_counter() - start) * 1e3
        return LandmarkDetection(
            detection.t,
            detection.fix,
            detection.reason,
            detection.center_px,
            detection.corners_px,
            detection.size_px,
            elapsed,
        )

    def _detect(self, frame: NDArray[np.uint8], t: float) -> LandmarkDetection:
        tags = [d for d in self._detector.detect(frame) if d.tag_id == self.tag_id]
        if not tags:
            return LandmarkDetection(t, None, "no tag")
        tag = max(tags, key=lambda d: d.decision_margin)
        corners = np.asarray(tag.corners, dtype=float) - CORNER_OFFSET_PX
        if not np.all(self.camera.valid_pixels(corners)):
            return LandmarkDetection(t, None, "tag corner beyond the lens' valid disc")
        normalized = self.camera.undistort_points(corners)
        if not np.all(np.isfinite(normalized)):
            return LandmarkDetection(t, None, "tag corner beyond the lens' valid disc")
        ok, rvec, tvec = cv2.solvePnP(
            self._object_points,
            normalized[list(_IPPE_ORDER)].reshape(-1, 1, 2),
            np.eye(3),
            None,
            flags=cv2.SOLVEPNP_IPPE_SQUARE,
        )
        if not ok:
            return LandmarkDetection(t, None, "PnP failed")
        rotation_cl, _ = cv2.Rodrigues(rvec)
        rotation_lc = rotation_cl.T
        camera_l = -rotation_lc @ tvec.ravel()
        rotation_lb = rotation_lc @ self.camera.rotation_body_camera.T
        position = camera_l - rotation_lb @ self.camera.translation_body_camera
        _, _, yaw = matrix_to_euler(rotation_lb)
        side_px = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        height = float(camera_l[2])
        covariance = fix_covariance(abs(height), side_px * np.sqrt(2.0), 1.0, tilt_sigma_rad=0.0)
        fix = LandmarkFix(t=t, position=position, yaw=yaw, covariance=covariance, strategy=STRATEGY)
        return LandmarkDetection(
            t,
            fix,
            "",
            np.asarray(tag.center, dtype=float) - CORNER_OFFSET_PX,
            corners,
            side_px * np.sqrt(2.0),
        )
