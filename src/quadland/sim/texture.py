"""Planar textures for the renderer: a seeded procedural ground, user images, plain gray.

A :class:`Texture` is a grayscale image lying on a plane, centred on the
plane's origin: its columns run along +x, its rows along −y (row 0 is the
image's top edge, at +y), like a marker's frame {L} or the world's ENU
ground seen from above (image top = north). The image covers
``width_m × height_m``; a pixel is a texel of ``width_m / columns`` by
``height_m / rows`` metres.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from quadland.errors import InputDataError
from quadland.geometry import FloatArray

logger = logging.getLogger(__name__)

#: Metres per texel of the default procedural ground: fine enough that a
#: camera at 0.2 m (0.5 mm per pixel) sees texture at the texel scale.
DEFAULT_GROUND_RESOLUTION_M = 0.002

#: The coarsest noise octave of the procedural texture, texels.
_LARGEST_OCTAVE_TEXELS = 512

#: Rotated rectangles scattered on the procedural texture, per m².
_RECTANGLES_PER_M2 = 300.0

#: The smallest side, in pixels, of a texture's coarsest mipmap level.
_MIN_MIPMAP_SIDE = 8


@dataclass(frozen=True, eq=False)
class Texture:
    """A grayscale image (uint8, row 0 at +y) covering ``width_m × height_m`` of a plane."""

    image: NDArray[np.uint8]
    width_m: float
    height_m: float

    def __post_init__(self) -> None:
        if self.image.ndim != 2 or self.image.dtype != np.uint8 or min(self.image.shape) < 1:
            raise InputDataError("a texture must be a non-empty 2-D uint8 grayscale image")
        if not (self.width_m > 0 and self.height_m > 0):
            raise InputDataError(
                f"texture size {self.width_m} × {self.height_m} m must be positive"
            )
        read_only = self.image.view()  # the caller's array stays writable
        read_only.setflags(write=False)
        object.__setattr__(self, "image", read_only)

    @property
    def metres_per_pixel(self) -> tuple[float, float]:
        """Texel size (along x, along y), m."""
        rows, cols = self.image.shape
        return self.width_m / cols, self.height_m / rows

    def texel_from_plane(self) -> FloatArray:
        """3×3 affine map from plane coordinates (x, y, 1) in m to pixel coordinates (u, v, 1).

        Pixel coordinates follow OpenCV (the top-left pixel's center is (0, 0)),
        so the image's outer edges lie at u = −0.5 and u = columns − 0.5.
        """
        rows, cols = self.image.shape
        sx, sy = cols / self.width_m, rows / self.height_m
        return np.array(
            [
                [sx, 0.0, 0.5 * cols - 0.5],
                [0.0, -sy, 0.5 * rows - 0.5],
                [0.0, 0.0, 1.0],
            ]
        )

    @cached_property
    def pyramid(self) -> tuple[NDArray[np.uint8], ...]:
        """Mipmap levels by ``cv2.pyrDown``: level k has about 2⁻ᵏ the resolution.

        Pixel i of level k is centred on pixel 2ᵏ·i of level 0, so the pixel
        coordinates of level k are those of level 0 divided by 2ᵏ.
        """
        levels = [self.image]
        while min(levels[-1].shape) >= 2 * _MIN_MIPMAP_SIDE:
            levels.append(cv2.pyrDown(levels[-1]))
            levels[-1].setflags(write=False)
        return tuple(levels)


def uniform_texture(width_m: float, height_m: float, gray: int) -> Texture:
    """A plain gray rectangle (its edges are exact however few texels it has)."""
    return Texture(np.full((16, 16), gray, dtype=np.uint8), width_m, height_m)


def procedural_texture(
    width_m: float,
    height_m: float,
    seed: int,
    metres_per_pixel: float = DEFAULT_GROUND_RESOLUTION_M,
) -> Texture:
    """A seeded high-texture surface for optical flow and corner tracking.

    The image sums smooth value noise over octaves from 2 texels to about a
    metre (amplitude growing slowly with scale), adds sharp blobs cut from
    the extremes of every octave (edges at all scales),
    and scatters rotated rectangles of random gray (straight edges and
    corners) from 0.5 cm to 10 cm. The same arguments give the same image.
    """
    if not (width_m > 0 and height_m > 0 and metres_per_pixel > 0):
        raise InputDataError(
            f"procedural texture: size {width_m} × {height_m} m and resolution "
            f"{metres_per_pixel} m must be positive"
        )
    cols = max(1, round(width_m / metres_per_pixel))
    rows = max(1, round(height_m / metres_per_pixel))
    image = _procedural_image(rows, cols, metres_per_pixel, seed)
    return Texture(image, width_m, height_m)


@lru_cache(maxsize=4)
def _procedural_image(
    rows: int, cols: int, metres_per_pixel: float, seed: int
) -> NDArray[np.uint8]:
    logger.debug("generating a %d×%d procedural texture (seed %d)", cols, rows, seed)
    rng = np.random.default_rng(seed)
    field = np.zeros((rows, cols), dtype=np.float32)
    cell = 2
    while cell <= min(max(rows, cols), _LARGEST_OCTAVE_TEXELS):
        noise = _value_noise(rng, rows, cols, cell)
        cv2.scaleAdd(noise, cell**0.25, field, dst=field)
        # Sharp blobs: ±1 where the noise is extreme, 0 elsewhere.
        _, blobs = cv2.threshold(noise, 1.0, 1.0, cv2.THRESH_BINARY)
        _, low_blobs = cv2.threshold(noise, -1.0, 1.0, cv2.THRESH_BINARY_INV)
        cv2.subtract(blobs, low_blobs, dst=blobs)
        cv2.scaleAdd(blobs, 2.0 * rng.choice([-1.0, 1.0]), field, dst=field)
        cell *= 2
    sample = field[:: max(1, rows // 256), :: max(1, cols // 256)]
    low, high = np.percentile(sample, [1.0, 99.0])
    scale = 235.0 / max(float(high - low), 1e-6)
    offset = 10.0 - float(low) * scale
    image = cv2.addWeighted(field, scale, field, 0.0, offset, dtype=cv2.CV_8U)
    _scatter_rectangles(rng, image, metres_per_pixel)
    image = cv2.GaussianBlur(image, (0, 0), 0.5)
    image.setflags(write=False)
    return image


def _value_noise(rng: np.random.Generator, rows: int, cols: int, cell: int) -> NDArray[np.float32]:
    """Standard-normal values on a grid of ``cell`` texels, smoothly (bicubic) interpolated."""
    grid_rows, grid_cols = rows // cell + 2, cols // cell + 2
    grid = rng.standard_normal((grid_rows, grid_cols), dtype=np.float32)
    upsampled = cv2.resize(
        grid, (grid_cols * cell, grid_rows * cell), interpolation=cv2.INTER_CUBIC
    )
    return upsampled[cell : cell + rows, cell : cell + cols]


def _scatter_rectangles(
    rng: np.random.Generator, image: NDArray[np.uint8], metres_per_pixel: float
) -> None:
    """Draw rotated rectangles (sides 0.5–10 cm, log-uniform) of random gray, in place."""
    rows, cols = image.shape
    area_m2 = rows * cols * metres_per_pixel**2
    count = round(_RECTANGLES_PER_M2 * area_m2)
    sides_px = np.exp(rng.uniform(np.log(0.005), np.log(0.1), size=(count, 2))) / metres_per_pixel
    centers = rng.uniform([0.0, 0.0], [cols, rows], size=(count, 2))
    angles = rng.uniform(0.0, np.pi, size=count)
    grays = rng.integers(0, 256, size=count)
    for center, side, angle, gray in zip(centers, sides_px, angles, grays, strict=True):
        box = cv2.boxPoints(((center[0], center[1]), (side[0], side[1]), np.rad2deg(angle)))
        cv2.fillConvexPoly(image, np.round(box * 16).astype(np.int32), int(gray), cv2.LINE_AA, 4)


def load_grayscale_image(path: str | Path) -> NDArray[np.uint8]:
    """Read an image file as 8-bit grayscale; a missing or unreadable file is an InputDataError."""
    path = Path(path)
    if not path.is_file():
        raise InputDataError(f"image file {path}: not found; check the path")
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None or image.size == 0:
        raise InputDataError(
            f"image file {path}: cannot be read as an image; give a PNG, JPEG, BMP or TIFF file"
        )
    return image


def image_texture(path: str | Path, width_m: float, height_m: float | None = None) -> Texture:
    """A texture from an image file, ``width_m`` wide; its height keeps the image's aspect
    unless ``height_m`` is given."""
    image = load_grayscale_image(path)
    rows, cols = image.shape
    return Texture(image, width_m, height_m if height_m is not None else width_m * rows / cols)
