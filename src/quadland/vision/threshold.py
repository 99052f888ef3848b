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

import itertools
import math
from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

#: Offset below the block mean, gray levels (thesis: 20).
DEFAULT_OFFSET = 20.0
#: Blocks per side once locked on a target (thesis: 2).
LOCKED_BLOCKS = 2


def search_blocks(width: int) -> int:
    """Blocks per side while searching: width/250 + 2 (thesis), width in px."""
    return int(width) // 250 + 2


@lru_cache(maxsize=256)
def _block_spans(length: int, blocks: int) -> tuple[tuple[int, int], ...]:
    """(start, stop) of each of ``blocks`` near-equal spans of ``length`` pixels."""
    step = length / blocks  # np.linspace(0, length, blocks + 1).round(), in Python floats
    edges = [round(i * step) for i in range(blocks)] + [length]
    return tuple(itertools.pairwise(edges))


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
    gray = np.asarray(gray, dtype=np.uint8)
    if gray.strides[1] != 1:
        gray = np.ascontiguousarray(gray)  # cv2 takes rows apart, not strided columns
    rows, cols = gray.shape
    blocks = int(max(1, min(blocks, rows, cols)))
    # The valid pixels as a 0/1 mask (cv2 takes any nonzero), None if all are.
    mask = None
    if valid is not None and not valid.all():
        mask = np.ascontiguousarray(valid, dtype=bool).view(np.uint8)
    binary = np.zeros((rows, cols), dtype=np.uint8)
    for r0, r1 in _block_spans(rows, blocks):
        for c0, c1 in _block_spans(cols, blocks):
            block = gray[r0:r1, c0:c1]
            if mask is None:
                # cv2.mean's own arithmetic (sum × 1/count), without its mask handling.
                mean = cv2.sumElems(block)[0] * (1.0 / block.size)
                block_mask = None
            else:
                block_mask = mask[r0:r1, c0:c1]
                if not cv2.countNonZero(block_mask):
                    continue  # no valid pixel: nothing here is foreground
                mean = cv2.mean(block, block_mask)[0]
            threshold = mean - offset
            if midpoint_floor:
                low, high, _, _ = cv2.minMaxLoc(block, block_mask)
                threshold = max(threshold, 0.5 * (low + high))
            # gray ≤ threshold ⇔ gray < floor(threshold) + 1 for integer gray levels.
            limit = math.floor(threshold) + 1.0
            if limit > 0:
                out = binary[r0:r1, c0:c1]
                cv2.threshold(block, limit - 0.5, 255, cv2.THRESH_BINARY_INV, dst=out)
    return binary if mask is None else cv2.bitwise_and(binary, binary, mask=mask)
