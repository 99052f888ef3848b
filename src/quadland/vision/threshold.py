"""Partitioned adaptive threshold (thesis Algorithm 2).

The image (or region of interest) is split into n×n blocks; each block is
thresholded at its own mean intensity minus C, dark pixels becoming
foreground. It adapts to uneven lighting like OpenCV's adaptive threshold
but costs one mean per block instead of one per pixel. The original used
n = roi_width/250 + 2 while searching, n = 2 once locked, and C = 20.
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
) -> NDArray[np.uint8]:
    """Binary image (255 = foreground: gray ≤ block mean − offset, else 0).

    ``blocks`` is n, the number of blocks per side (clipped so a block has at
    least one pixel). ``valid`` (same shape, optional) marks the pixels that
    may be foreground and count toward the means; the rest (e.g. beyond the
    lens fold) are background.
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
    per_pixel = np.repeat(
        np.repeat(thresholds, np.diff(row_edges), axis=0), np.diff(col_edges), axis=1
    )
    foreground = values <= per_pixel
    if valid is not None:
        foreground &= valid
    return foreground.astype(np.uint8) * np.uint8(255)
