"""AprilTag landmark: 6-DoF pose from the four corners (pupil-apriltags, AprilTag 3).

pupil-apriltags reports corners +0.5 px in both axes from OpenCV's
pixel-center convention (it counts from the pixel's corner), so 0.5 px is
subtracted before the corners are undistorted. Its corner order is tied to
the decoded code: seen as printed (image top up), corner 0 is the black
square's top-right, then top-left, bottom-left, bottom-right, i.e. in {L}
(x right, y up) (+s/2, +s/2), (−s/2, +s/2), (−s/2, −s/2), (+s/2, −s/2) with s
the black square's side (8/10 of the marker's outer size, see
:mod:`quadland.markers`). A first pose comes from ``cv2.solvePnP`` with
``SOLVEPNP_IPPE_SQUARE`` on the undistorted, normalised corners (each the
meeting of two lines fitted to a side's sub-pixel edge); no IMU.

Four corners of a tag some 40 px across fix its tilt poorly, and a tilt
error δ moves the position by about h·δ. Since the id gives the tag's code,
every boundary between a black and a white cell is a known straight segment
in {L}: points on all of them (outer square and interior cells, a few per
cell side) are projected with the first pose, moved to the sub-pixel edge
along the predicted image normal, undistorted, and the pose is refined by
Gauss–Newton on their point-to-line distances (each point's
residual is its offset along the projected edge normal, so sliding along
an edge costs nothing). The fit's residual spread and Jacobian give the
pose's covariance, propagated to the fix's (x, y, z, yaw).

Strategy ``apriltag_imu`` keeps the tag's yaw and its center's position in
the camera but takes roll and pitch from the IMU, as strategies II–IV do.
"""

from __future__ import annotations

import time
from dataclasses import replace
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray
from pupil_apriltags import Detector

from quadland.camera import CameraModel
from quadland.geometry import FloatArray, euler_to_matrix, matrix_to_euler, skew
from quadland.markers import (
    APRILTAG_BLACK_CELLS,
    APRILTAG_FAMILY,
    APRILTAG_TOTAL_CELLS,
    apriltag_cells,
)
from quadland.messages import Attitude, LandmarkFix
from quadland.vision.contours import refine_along_normals, sample_rays
from quadland.vision.landmark import LandmarkDetection, check_frame

#: pupil-apriltags' corner offset from OpenCV's pixel-center convention, px.
CORNER_OFFSET_PX = 0.5
#: pupil corner index for each of IPPE_SQUARE's object points (−+, ++, +−, −−).
_IPPE_ORDER = (1, 0, 3, 2)
#: Edge points per side of the black square, and how far each is searched, px.
_EDGE_SAMPLES = 16
_EDGE_REACH_PX = 2.5
#: Where along each black/white cell side its edge points sit (fractions of the side).
_CELL_EDGE_FRACTIONS = (0.25, 0.5, 0.75)
#: Edge search reach as a fraction of the imaged cell side (stays off the next edge), px bounds.
_CELL_REACH_FRACTION = 0.35
_CELL_REACH_PX = (0.75, 2.0)
#: Refinement rounds (predict, find edges, fit) and the share of edge points needed.
_REFINE_ROUNDS = 2
_MIN_EDGE_FRACTION = 0.5
#: Gauss–Newton iterations per round and the step (rad, normalised units) that ends them.
_GAUSS_NEWTON_ITERATIONS = 5
_GAUSS_NEWTON_TOLERANCE = 1e-7
#: Edge-point noise below which no fit is trusted, and the noise of corners met by
#: lines fitted to a side's edge points, px.
MIN_EDGE_SIGMA_PX = 0.05
CORNER_SIGMA_PX = 0.1
#: Common shift of a frame's edges (blur, exposure) that scales the tag, px.
SCALE_EDGE_SIGMA_PX = 0.05
STRATEGY = "apriltag"
IMU_STRATEGY = "apriltag_imu"
APRILTAG_STRATEGIES = (STRATEGY, IMU_STRATEGY)


def tag_object_points(black_side_m: float) -> FloatArray:
    """IPPE_SQUARE's object points in {L}: (−s/2, s/2), (s/2, s/2), (s/2, −s/2), (−s/2, −s/2)."""
    half = black_side_m / 2.0
    return np.array(
        [[-half, half, 0.0], [half, half, 0.0], [half, -half, 0.0], [-half, -half, 0.0]]
    )


@lru_cache(maxsize=32)
def cell_edge_model(tag_id: int, marker_size_m: float) -> tuple[FloatArray, FloatArray]:
    """Points (N, 3) on every black/white cell boundary of the tag, in {L} (m, z = 0),
    and the boundary's in-plane unit normal (N, 3) at each.

    Cell (r, c) of :func:`~quadland.markers.apriltag_cells` (row 0 the printed
    top) spans x ∈ [c − n/2, c + 1 − n/2]·u, y ∈ [n/2 − r − 1, n/2 − r]·u with u
    the cell side and n the cells across (quiet zone included).
    """
    white = apriltag_cells(tag_id) > 127
    cells = white.shape[0]
    unit = marker_size_m / cells
    fractions = np.asarray(_CELL_EDGE_FRACTIONS)
    points, normals = [], []
    rows, cols = np.nonzero(white[:, 1:] != white[:, :-1])  # vertical sides
    for r, c in zip(rows, cols, strict=True):
        x = np.full(len(fractions), c + 1 - cells / 2.0)
        y = cells / 2.0 - r - 1 + fractions
        points.append(np.column_stack([x, y]))
        normals.append(np.tile([1.0, 0.0], (len(fractions), 1)))
    rows, cols = np.nonzero(white[1:, :] != white[:-1, :])  # horizontal sides
    for r, c in zip(rows, cols, strict=True):
        x = c - cells / 2.0 + fractions
        y = np.full(len(fractions), cells / 2.0 - r - 1)
        points.append(np.column_stack([x, y]))
        normals.append(np.tile([0.0, 1.0], (len(fractions), 1)))
    plane = np.concatenate(points) * unit
    zeros = np.zeros((len(plane), 1))
    return np.hstack([plane, zeros]), np.hstack([np.concatenate(normals), zeros])


def _edge_residuals(
    rotation: FloatArray,
    translation: FloatArray,
    points: FloatArray,
    measured: FloatArray,
    normals: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Point-to-line residuals (N,) of model points (N, 3) in {L} under the pose
    (R, t: {L} → normalised camera), and their Jacobian (N, 6) over (ω, δt).

    The residual of a point is n·(π(R·X + t) − m) for its measured point m (N, 2,
    normalised) and edge normal n (N, 2). A step perturbs the rotation on the
    left (R ← exp(ω̂)·R), whose Jacobian is −[R·X]× at ω = 0.
    """
    rotated = points @ rotation.T
    camera = rotated + translation
    inverse_depth = 1.0 / camera[:, 2]
    projected = camera[:, :2] * inverse_depth[:, None]
    residual = np.einsum("ij,ij->i", projected - measured, normals)
    # ∂r/∂P = (n_u, n_v, −n·π) / z
    d_point = (
        np.column_stack([normals, -np.einsum("ij,ij->i", normals, projected)])
        * inverse_depth[:, None]
    )
    x, y, z = rotated.T
    a, b, c = d_point.T
    jacobian = np.column_stack(  # −(d_point·[RX]×) = RX × d_point, then ∂r/∂t = d_point
        [y * c - z * b, z * a - x * c, x * b - y * a, a, b, c]
    )
    return residual, jacobian


def fit_pose_to_edges(
    rotation: FloatArray,
    translation: FloatArray,
    points: FloatArray,
    measured: FloatArray,
    normals: FloatArray,
    min_sigma: float = 0.0,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Gauss–Newton on point-to-line distances (see :func:`_edge_residuals`): the pose
    that puts each model point on the image edge through its measured point, and
    that pose's 6×6 covariance over (ω, δt) in normalised units, from the
    residuals' own spread, s²·(JᵀJ)⁻¹ (s at least ``min_sigma``, normalised).
    """
    for _ in range(_GAUSS_NEWTON_ITERATIONS):
        residual, jacobian = _edge_residuals(rotation, translation, points, measured, normals)
        try:
            step = np.linalg.solve(jacobian.T @ jacobian, -(jacobian.T @ residual))
        except np.linalg.LinAlgError:
            break
        rotation = cv2.Rodrigues(step[:3])[0] @ rotation
        translation = translation + step[3:]
        if np.linalg.norm(step) < _GAUSS_NEWTON_TOLERANCE:
            break
    residual, jacobian = _edge_residuals(rotation, translation, points, measured, normals)
    return rotation, translation, pose_covariance(residual, jacobian, min_sigma)


def pose_covariance(residual: FloatArray, jacobian: FloatArray, min_sigma: float) -> FloatArray:
    """s²·(JᵀJ)⁻¹ over (ω, δt) with s² = Σr²/(N − 6), s at least ``min_sigma``
    (normalised units); infinite where the pose is not determined."""
    dof = len(residual) - 6
    information = jacobian.T @ jacobian
    if np.linalg.cond(information) > 1e12:
        return np.full((6, 6), np.inf)
    variance = float(residual @ residual) / dof if dof > 0 else 0.0
    return max(variance, min_sigma**2) * np.linalg.inv(information)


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
    :class:`~quadland.vision.landmark.LandmarkDetector`.

    ``strategy``: ``"apriltag"`` (6-DoF from the tag alone, as the thesis ran
    it) or ``"apriltag_imu"``: the tag's yaw and its center's position in the
    camera, with roll and pitch from the IMU attitude (error σ
    ``tilt_sigma_rad``), like strategies II–IV; a tag some 40 px across
    fixes its own tilt several times worse than an autopilot does.
    """

    def __init__(
        self,
        camera: CameraModel,
        size_m: float,
        tag_id: int = 0,
        quad_decimate: float = 2.0,
        threads: int = 1,
        strategy: str = STRATEGY,
        tilt_sigma_rad: float = 0.01,
    ) -> None:
        if strategy not in APRILTAG_STRATEGIES:
            raise ValueError(f"AprilTag strategy must be one of {APRILTAG_STRATEGIES}")
        self.camera = camera
        self.tag_id = int(tag_id)
        self.strategy = strategy
        self.uses_imu = strategy == IMU_STRATEGY
        self.tilt_sigma_rad = float(tilt_sigma_rad)
        self.black_side_m = size_m * APRILTAG_BLACK_CELLS / APRILTAG_TOTAL_CELLS
        self._object_points = tag_object_points(self.black_side_m)
        self._edge_points, self._edge_normals = cell_edge_model(self.tag_id, size_m)
        self._cell_m = size_m / APRILTAG_TOTAL_CELLS
        self._detector = shared_detector(quad_decimate, threads)
        self._rays = camera.pixel_rays().astype(np.float32)
        self._focal_px = float(np.sqrt(camera.fx * camera.fy))
        self._min_sigma = MIN_EDGE_SIGMA_PX / self._focal_px

    def reset(self) -> None:
        """No track is kept; present for the common detector interface."""

    @property
    def locked(self) -> bool:
        return False

    def process(
        self, image: NDArray[np.uint8], t: float, attitude: Attitude | None = None
    ) -> LandmarkDetection:
        """Detect the tag in one frame (sensed at t, s); ``attitude`` (the IMU's
        at t) is used by ``apriltag_imu`` only."""
        start = time.perf_counter()
        frame = check_frame(image, self.camera)
        if self.uses_imu and attitude is None:
            detection = LandmarkDetection(t, None, "strategy needs the IMU attitude")
        else:
            detection = self._detect(frame, t, attitude)
        elapsed = (time.perf_counter() - start) * 1e3
        return replace(detection, processing_ms=elapsed)

    def _refined_corners(self, frame: NDArray[np.uint8], corners: FloatArray) -> FloatArray:
        """Undistorted normalised corners (4, 2) from lines fitted to the black square's edges.

        Points along each side are moved to the sub-pixel edge, undistorted
        (where the sides are straight) and fitted with a line; adjacent lines
        meet at the corners. This removes the library's bias from fitting
        straight lines to the lens-curved edges, and averages the noise.
        """
        fractions = np.linspace(0.12, 0.88, _EDGE_SAMPLES)
        lines = []
        for k in range(4):
            start, end = corners[k], corners[(k + 1) % 4]
            side = end - start
            length = float(np.linalg.norm(side))
            if length < 4.0:
                return np.full((4, 2), np.nan)
            points = start + fractions[:, None] * side
            normal = np.array([-side[1], side[0]]) / length
            refined, _ = refine_along_normals(
                frame, points, np.repeat(normal[None, :], len(points), axis=0), _EDGE_REACH_PX
            )
            normalized = sample_rays(self._rays, refined)
            normalized = normalized[np.isfinite(normalized).all(axis=1)]
            if len(normalized) < _EDGE_SAMPLES // 2:
                return np.full((4, 2), np.nan)
            center = normalized.mean(axis=0)
            _, _, vt = np.linalg.svd(normalized - center)
            lines.append(np.array([vt[1, 0], vt[1, 1], -vt[1] @ center]))  # a x + b y + c = 0
        refined_corners = np.empty((4, 2))
        for k in range(4):
            point = np.cross(lines[k - 1], lines[k])
            refined_corners[k] = point[:2] / point[2] if abs(point[2]) > 1e-12 else np.nan
        return refined_corners

    def _refine_on_cell_edges(
        self, frame: NDArray[np.uint8], rvec: FloatArray, tvec: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """The PnP pose (rvec, tvec of {L} in the normalised camera) refined on every
        black/white cell boundary, with its covariance (see :func:`fit_pose_to_edges`);
        the given pose and None where too few edges are found."""
        covariance = None
        offset = 0.25 * self._cell_m * self._edge_normals
        count = len(self._edge_points)
        model = np.concatenate(
            [self._edge_points, self._edge_points + offset, self._edge_points - offset]
        )
        for _ in range(_REFINE_ROUNDS):
            rotation, _ = cv2.Rodrigues(rvec)
            camera_points = model @ rotation.T + tvec
            if np.any(camera_points[:, 2] <= 0):
                break
            normalized = camera_points[:, :2] / camera_points[:, 2:3]
            pixels = self.camera.normalized_to_pixels(self.camera.distort_normalized(normalized))
            on_edge, ahead, behind = np.split(pixels, 3)
            across = ahead - behind  # half a cell across the edge, px
            cell_px = 2.0 * np.linalg.norm(across, axis=1)
            usable = np.isfinite(sample_rays(self._rays, on_edge)).all(axis=1) & (cell_px > 0)
            if usable.mean() < _MIN_EDGE_FRACTION:
                break
            reach = float(
                np.clip(_CELL_REACH_FRACTION * np.median(cell_px[usable]), *_CELL_REACH_PX)
            )
            normals_px = across[usable] / (cell_px[usable, None] / 2.0)
            refined, _ = refine_along_normals(frame, on_edge[usable], normals_px, reach)
            measured = sample_rays(self._rays, refined)
            found = np.isfinite(measured).all(axis=1)
            if found.sum() < _MIN_EDGE_FRACTION * count:
                break
            predicted = (normalized[count : 2 * count] - normalized[2 * count :])[usable]
            normals = predicted / np.linalg.norm(predicted, axis=1, keepdims=True)
            rotation, translation, fitted_covariance = fit_pose_to_edges(
                rotation,
                tvec,
                self._edge_points[usable][found],
                measured[found],
                normals[found],
                self._min_sigma,
            )
            if not (np.all(np.isfinite(rotation)) and np.all(np.isfinite(translation))):
                break
            rvec, tvec = cv2.Rodrigues(rotation)[0].ravel(), translation
            # The points on one cell side share that edge's blur and noise: count
            # them as one measurement, not len(_CELL_EDGE_FRACTIONS).
            covariance = fitted_covariance * len(_CELL_EDGE_FRACTIONS)
        return rvec, tvec, covariance

    def _corner_covariance(
        self, rotation_cl: FloatArray, tvec: FloatArray, normalized: FloatArray
    ) -> FloatArray:
        """Pose covariance (ω, δt) from the four corners alone (each two line residuals)."""
        points = np.repeat(self._object_points, 2, axis=0)
        measured = np.repeat(normalized[list(_IPPE_ORDER)], 2, axis=0)
        normals = np.tile([[1.0, 0.0], [0.0, 1.0]], (4, 1))
        residual, jacobian = _edge_residuals(rotation_cl, tvec, points, measured, normals)
        return pose_covariance(residual, jacobian, CORNER_SIGMA_PX / self._focal_px)

    def _detect(
        self, frame: NDArray[np.uint8], t: float, attitude: Attitude | None
    ) -> LandmarkDetection:
        tags = [d for d in self._detector.detect(frame) if d.tag_id == self.tag_id]
        if not tags:
            return LandmarkDetection(t, None, "no tag")
        tag = max(tags, key=lambda d: d.decision_margin)
        corners = np.asarray(tag.corners, dtype=float) - CORNER_OFFSET_PX
        if not np.all(self.camera.valid_pixels(corners)):
            return LandmarkDetection(t, None, "tag corner beyond the lens' valid disc")
        normalized = self._refined_corners(frame, corners)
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
        rvec, tvec, pose_cov = self._refine_on_cell_edges(frame, rvec.ravel(), tvec.ravel())
        rotation_cl, _ = cv2.Rodrigues(rvec)
        if pose_cov is None:
            pose_cov = self._corner_covariance(rotation_cl, tvec, normalized)
        position, yaw, covariance = self._body_pose(rotation_cl.T, tvec, pose_cov, attitude)
        if not np.all(np.isfinite(covariance)):
            return LandmarkDetection(t, None, "tag pose not determined")
        side_px = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        # Blur shifts every edge of a frame alike, which the residuals cannot see: the
        # tag's scale, hence its distance, carries that error on top.
        covariance[2, 2] += (float(tvec[2]) * SCALE_EDGE_SIGMA_PX / side_px) ** 2
        fix = LandmarkFix(
            t=t, position=position, yaw=yaw, covariance=covariance, strategy=self.strategy
        )
        return LandmarkDetection(
            t,
            fix,
            "",
            np.asarray(tag.center, dtype=float) - CORNER_OFFSET_PX,
            corners,
            side_px * np.sqrt(2.0),
        )

    def _body_pose(
        self,
        rotation_lc: FloatArray,
        tvec: FloatArray,
        pose_cov: FloatArray,
        attitude: Attitude | None,
    ) -> tuple[FloatArray, float, FloatArray]:
        """Body position (m) and yaw (rad) in {L} and their 4×4 covariance, from the
        tag's pose in the camera (R_LC, t = {L}'s origin in {C}) and its covariance.

        The pose perturbation (ω, δt) moves the body by −R_LC·([t + ℓ]×·ω + δt)
        (ℓ = R_CB·t_BC, the lever arm in {C}) and its yaw by −g·R_LC·ω with
        g = (tan θ cos ψ, tan θ sin ψ, 1), the ZYX yaw's rate per {L} rotation.
        With the IMU, the tilt is the IMU's: p = −R_LB·q, q = R_BC·t + t_BC; a
        tilt error φ in {L} moves it by −[p]×·φ.
        """
        lever_c = self.camera.rotation_body_camera.T @ self.camera.translation_body_camera
        rotation_lb = rotation_lc @ self.camera.rotation_body_camera.T
        _, pitch, yaw = matrix_to_euler(rotation_lb)
        yaw_rate = np.array([np.tan(pitch) * np.cos(yaw), np.tan(pitch) * np.sin(yaw), 1.0])
        yaw_jacobian = -yaw_rate @ rotation_lc
        yaw_variance = float(yaw_jacobian @ pose_cov[:3, :3] @ yaw_jacobian)
        covariance = np.empty((4, 4))
        if attitude is not None and self.uses_imu:
            rotation_lb = euler_to_matrix(float(attitude.roll), float(attitude.pitch), yaw)
            rotation_lc = rotation_lb @ self.camera.rotation_body_camera
            position = -rotation_lb @ (
                self.camera.rotation_body_camera @ tvec + self.camera.translation_body_camera
            )
            tilt_yaw = -skew(position)
            angles = np.diag([self.tilt_sigma_rad**2, self.tilt_sigma_rad**2, yaw_variance])
            covariance[:3, :3] = (
                rotation_lc @ pose_cov[3:, 3:] @ rotation_lc.T + tilt_yaw @ angles @ tilt_yaw.T
            )
            covariance[:3, 3] = covariance[3, :3] = tilt_yaw[:, 2] * yaw_variance
        else:
            position = -rotation_lc @ (tvec + lever_c)
            jacobian = -rotation_lc @ np.hstack([skew(tvec + lever_c), np.eye(3)])
            covariance[:3, :3] = jacobian @ pose_cov @ jacobian.T
            covariance[:3, 3] = covariance[3, :3] = jacobian @ pose_cov[:, :3] @ yaw_jacobian
        covariance[3, 3] = yaw_variance
        return position, yaw, covariance
