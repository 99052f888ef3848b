"""Camera calibration from chessboard views (OpenCV), to a :class:`CameraModel`.

Each view is searched for the board's inner corners
(``cv2.findChessboardCorners``, refined by ``cv2.cornerSubPix``); the views
that show the whole board go to ``cv2.calibrateCamera`` with the plumb-bob
model (k1, k2, p1, p2 and, optionally, k3). The result is the camera model
(mounted downward, as every quadland camera by default) and the RMS
reprojection error in pixels, overall and per view, so a bad view can be
spotted and removed.
"""

from __future__ import annotations

import glob
import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from quadland.camera import CameraModel
from quadland.errors import InputDataError
from quadland.geometry import FloatArray
from quadland.vehicles.cameras import to_grayscale

logger = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm")
#: Fewer views than this cannot separate intrinsics from distortion reliably.
MIN_VIEWS = 3
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
_CALIBRATION_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, 200, 1e-12)


@dataclass(frozen=True)
class ChessboardView:
    """The inner corners found in one image: (N, 2) pixels, row by row."""

    name: str
    corners: FloatArray


@dataclass(frozen=True)
class CalibrationResult:
    """A calibrated camera and how well it explains the views.

    rms_px: RMS reprojection error over all corners, px. view_rms_px: per
    used view, px. used / rejected: view names (rejected = board not found).
    """

    camera: CameraModel
    rms_px: float
    view_rms_px: dict[str, float]
    used: tuple[str, ...]
    rejected: tuple[str, ...]


def board_points(inner_corners: tuple[int, int], square_m: float) -> FloatArray:
    """Board-frame 3-D positions (N, 3), m, of the inner corners, in OpenCV's order."""
    columns, rows = inner_corners
    grid = np.mgrid[0:columns, 0:rows].T.reshape(-1, 2).astype(float) * square_m
    return np.column_stack([grid, np.zeros(len(grid))])


def find_chessboard(
    image: np.ndarray, inner_corners: tuple[int, int], name: str = "image"
) -> ChessboardView | None:
    """The board's inner corners (sub-pixel), or None when the whole board is not seen."""
    gray = to_grayscale(image, name)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(gray, inner_corners, flags=flags)
    if not found:
        return None
    refined = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), _SUBPIX_CRITERIA)
    return ChessboardView(name, refined.reshape(-1, 2).astype(float))


def calibrate(
    views: Iterable[ChessboardView],
    image_size: tuple[int, int],
    inner_corners: tuple[int, int],
    square_m: float,
    name: str = "camera",
    fit_k3: bool = False,
    rejected: Iterable[str] = (),
) -> CalibrationResult:
    """Calibrate from detected views; ``image_size`` is (width, height) in pixels."""
    views = list(views)
    if len(views) < MIN_VIEWS:
        raise InputDataError(
            f"calibration: the {inner_corners[0]}×{inner_corners[1]} board was found in "
            f"{len(views)} view(s); need at least {MIN_VIEWS} (10–20 recommended): check "
            "--board (inner corners) and show the whole board"
        )
    board = board_points(inner_corners, square_m).astype(np.float32)
    object_points = [board for _ in views]
    image_points = [v.corners.astype(np.float32).reshape(-1, 1, 2) for v in views]
    flags = 0 if fit_k3 else cv2.CALIB_FIX_K3
    rms, matrix, coefficients, rotations, translations = cv2.calibrateCamera(
        object_points, image_points, image_size, None, None, flags=flags,
        criteria=_CALIBRATION_CRITERIA,
    )  # fmt: skip
    coefficients = np.asarray(coefficients, dtype=float).ravel()
    camera = CameraModel(
        width=int(image_size[0]), height=int(image_size[1]),
        fx=float(matrix[0, 0]), fy=float(matrix[1, 1]),
        cx=float(matrix[0, 2]), cy=float(matrix[1, 2]),
        distortion=tuple(float(c) for c in (list(coefficients) + [0.0] * 5)[:5]),  # type: ignore[arg-type]
        name=name,
    )  # fmt: skip
    view_rms = {}
    for view, rotation, translation in zip(views, rotations, translations, strict=True):
        projected, _ = cv2.projectPoints(board, rotation, translation, matrix, coefficients)
        residual = projected.reshape(-1, 2) - view.corners
        view_rms[view.name] = float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))
    logger.info("calibrated %s from %d views: RMS %.3f px", name, len(views), rms)
    return CalibrationResult(
        camera=camera,
        rms_px=float(rms),
        view_rms_px=view_rms,
        used=tuple(v.name for v in views),
        rejected=tuple(rejected),
    )


def calibrate_images(
    images: Iterable[tuple[str, np.ndarray]],
    inner_corners: tuple[int, int],
    square_m: float,
    name: str = "camera",
    fit_k3: bool = False,
) -> CalibrationResult:
    """Find the board in each (name, image) and calibrate from the views where it was found."""
    views: list[ChessboardView] = []
    rejected: list[str] = []
    size: tuple[int, int] | None = None
    for image_name, image in images:
        image_size = (int(image.shape[1]), int(image.shape[0]))
        if size is None:
            size = image_size
        elif image_size != size:
            raise InputDataError(
                f"calibration: {image_name} is {image_size[0]}×{image_size[1]}, the first "
                f"image {size[0]}×{size[1]}; calibrate one camera resolution at a time"
            )
        view = find_chessboard(image, inner_corners, image_name)
        if view is None:
            rejected.append(image_name)
        else:
            views.append(view)
    if size is None:
        raise InputDataError("calibration: no images; give a folder or glob of chessboard images")
    return calibrate(views, size, inner_corners, square_m, name, fit_k3, rejected)


def read_images(spec: str | Path) -> list[tuple[str, np.ndarray]]:
    """(name, grayscale image) of a folder's images, or of the files matching a glob."""
    path = Path(spec)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    else:
        files = sorted(Path(p) for p in glob.glob(str(spec)))
    if not files:
        raise InputDataError(
            f"calibration: no images at {spec}; give a folder or a glob such as 'calib/*.png'"
        )
    images = []
    for file in files:
        image = cv2.imread(str(file), cv2.IMREAD_GRAYSCALE)
        if image is None:
            raise InputDataError(f"calibration: cannot read {file} as an image")
        images.append((file.name, image))
    return images
