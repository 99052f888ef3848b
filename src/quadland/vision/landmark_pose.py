"""Pose of the body from a landmark seen in the level camera (thesis eq. 12).

Inputs are points in *pad view* coordinates (see :mod:`quadland.vision.contours`):
a pad point p (m, in {L}) appears at w = Rz(−ψ)·p/h + w₀, where h is the
camera's height above the pad and ψ the body's yaw in {L}. So the marker's
center gives w₀, its size the height (h = D/D_w, the thesis' h = f·D/D_pixels
in normalised units) and its in-plane angle the yaw. Then the camera sits at
c = −R_LV·h·[q₀, 1] with R_LV = Rz(ψ)·R_BC_DOWNWARD and q₀ the level-normalised
center, and the body at c − R_LB·t_BC.
"""

from __future__ import annotations

import cv2
import numpy as np

from quadland.geometry import R_BC_DOWNWARD, FloatArray, wrap_angle
from quadland.vision.contours import pad_view_to_level, rotation_zyx

#: Coordinates are scaled by this before cv2's float32 fitting routines.
_FIT_SCALE = 1000.0


def yaw_from_up_direction(angle_of_up: float) -> float:
    """Body yaw ψ in {L} from the pad-view angle β of the marker's +y_L axis: ψ = π/2 − β."""
    return float(wrap_angle(np.pi / 2.0 - angle_of_up))


def camera_position(center_pad_view: FloatArray, height: float, yaw: float) -> FloatArray:
    """Camera optical center in {L}, m, from the marker center in pad view, height and yaw."""
    level = pad_view_to_level(np.asarray(center_pad_view, dtype=float).reshape(1, 2))[0]
    rotation_lv = rotation_zyx(0.0, 0.0, yaw) @ R_BC_DOWNWARD
    return -rotation_lv @ (height * np.array([level[0], level[1], 1.0]))


def body_position(
    camera_in_landmark: FloatArray,
    roll: float,
    pitch: float,
    yaw: float,
    translation_body_camera: FloatArray,
) -> FloatArray:
    """Body origin in {L}, m: the camera's position minus its lever arm R_LB·t_BC."""
    return camera_in_landmark - rotation_zyx(roll, pitch, yaw) @ translation_body_camera


def fit_circle(points: FloatArray) -> tuple[FloatArray, float, float]:
    """Ellipse fit of pad-view points: (center (2,), semi-major, semi-minor)."""
    scaled = (np.asarray(points, dtype=np.float64) * _FIT_SCALE).astype(np.float32)
    (cx, cy), (axis_a, axis_b), _ = cv2.fitEllipseDirect(scaled)
    major, minor = max(axis_a, axis_b) / 2.0, min(axis_a, axis_b) / 2.0
    return np.array([cx, cy]) / _FIT_SCALE, major / _FIT_SCALE, minor / _FIT_SCALE


def box_up_direction(points: FloatArray, up_hint: FloatArray) -> tuple[FloatArray, float]:
    """Center and up-angle of a boxed shape (the modified H) from its pad-view outline.

    The minimum-area rectangle gives the center and the angle modulo 90°;
    ``up_hint`` (a rough pad-view vector toward the marker's +y_L, e.g. the
    area centroid's offset from the box center) picks the right quadrant.
    """
    scaled = (np.asarray(points, dtype=np.float64) * _FIT_SCALE).astype(np.float32)
    (cx, cy), _, angle_deg = cv2.minAreaRect(scaled)
    hint = float(np.arctan2(up_hint[1], up_hint[0]))
    side = np.deg2rad(angle_deg)
    candidates = side + np.arange(4) * (np.pi / 2.0)
    best = candidates[np.argmin(np.abs(wrap_angle(candidates - hint)))]
    return np.array([cx, cy]) / _FIT_SCALE, float(wrap_angle(best))


def fix_covariance(
    height: float,
    size_px: float,
    blur_px: float,
    tilt_sigma_rad: float,
    pixel_sigma: float = 0.3,
) -> FloatArray:
    """4×4 covariance over (x, y, z, yaw), m² and rad², of one landmark fix.

    A fix is as good as its edges: with edge noise ``pixel_sigma`` (px) grown
    by the blur width ``blur_px`` (a sharp edge is ≈ 1 px wide) on a marker
    ``size_px`` across, the relative size error is σ/size, so z grows with
    h·σ/size (∝ h² at a fixed marker); horizontal error grows with h through
    the attitude error ``tilt_sigma_rad`` and the center's pixel error; yaw
    error is σ over the marker's radius.
    """
    edge_sigma = pixel_sigma * max(1.0, blur_px)
    size_px = max(size_px, 1.0)
    relative = edge_sigma / size_px
    sigma_xy = height * np.hypot(tilt_sigma_rad, relative) + 0.001
    sigma_z = height * relative + 0.001
    sigma_yaw = 2.0 * relative + 0.002
    return np.diag([sigma_xy**2, sigma_xy**2, sigma_z**2, sigma_yaw**2])
