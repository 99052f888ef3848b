"""Partitioned adaptive threshold (thesis Algorithm 2).

The image (or region of interest) is split into n×n blocks; each block is
thresholded at its own mean intensity minus C, dark pixels becoming
foreground. It adapts to uneven lighting like OpenCV's adaptive threshold
but costs one mean per block instead of one per pixel. The original used
n = roi_width/250 + 2 while searching, n = 2 once locked, and C = 20.

One addition to Algorithm 2: a block's threshold is never below the middle
of its darkest and brightest pixels. Low over the pad, a block can be mostly
the marker's black ink; its mean is then near black, mean − C falls below the
ink and the marker would break into speckle. With a bright pixel in the block
(the paper) the midpoint keeps the ink foreground.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: Offset below the block mean, gray levels (thesis: 20).
DEFAULT_OFFSET = 20.0
#: Blocks per side once locked on a target (thesis: 2).
LOCKED_BLOCKS = 2


def search_blocks(width: int) -> int:
    """Blocks per side while searching: width/250 + 2 (thesis), width in px."""
    return int(width) // 250 + 2


def _block_edges(length: int, blocks: int) -> NDArray[np.intp]:
    return np.linspace(0, length, blocks + 1).round().astype(np.intp)


def partitioned_threshold(
    gray: NDArray[np.uint8],
    blocks: int,
    offset: float = DEFAULT_OFFSET,
    valid: NDArray[np.bool_] | None = None,
    midpoint_floor: bool = True,
) -> NDArray[np.uint8]:
    """Binary image (255 = foreground: gray ≤ block mean − offset, else 0).

    ``blocks`` is n, the number of blocks per side (clipped so a block has at
    least one pixel). ``valid`` (same shape, optional) marks the pixels that
    may be foreground and count toward the means; the rest (e.g. beyond the
    lens fold) are background. ``midpoint_floor`` raises a block's threshold
    to at least (darkest + brightest)/2 of its valid pixels (see above).
    """
    gray = np.asarray(gray)
    rows, cols = gray.shape
    blocks = int(max(1, min(blocks, rows, cols)))
    row_edges, col_edges = _block_edges(rows, blocks), _block_edges(cols, blocks)
    values = gray.astype(np.float32)
    weights = np.ones_like(values) if valid is None else valid.astype(np.float32)
    sums = np.add.reduceat(np.add.reduceat(values * weights, row_edges[:-1], 0), col_edges[:-1], 1)
    counts = np.add.reduceat(np.add.reduceat(weights, row_edges[:-1], 0), col_edges[:-1], 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        # A block with no valid pixel gets threshold −inf: nothing there is foreground.
        thresholds = np.where(counts > 0, sums / np.maximum(counts, 1.0) - offset, -np.inf)
    if midpoint_floor:
        darkest = np.where(weights > 0, values, np.inf)
        brightest = np.where(weights > 0, values, -np.inf)
        low = np.minimum.reduceat(
            np.minimum.reduceat(darkest, row_edges[:-1], 0), col_edges[:-1], 1
        )
        high = np.maximum.reduceat(
            np.maximum.reduceat(brightest, row_edges[:-1], 0), col_edges[:-1], 1
        )
        with np.errstate(invalid="ignore"):
            midpoint = np.where(counts > 0, 0.5 * (low + high), -np.inf)
        thresholds = np.maximum(thresholds, midpoint)
    per_pixel = np.repeat(
        np.repeat(thresholds, np.diff(row_edges), axis=0), np.diff(col_edges), axis=1
    )
    foreground = values <= per_pixel
    if valid is not None:
        foreground &= valid
    return foreground.astype(np.uint8) * np.uint8(255)
