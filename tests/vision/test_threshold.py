"""Partitioned adaptive threshold (Algorithm 2) against hand-computed block means."""

from __future__ import annotations

import numpy as np

from quadland.vision.threshold import partitioned_threshold, search_blocks


def test_each_block_uses_its_own_mean_minus_offset() -> None:
    rng = np.random.default_rng(0)
    image = rng.integers(0, 256, (12, 16)).astype(np.uint8)
    image[:, 8:] //= 3  # the right blocks are darker
    binary = partitioned_threshold(image, 2, offset=20.0, midpoint_floor=False)
    for rows in (slice(0, 6), slice(6, 12)):
        for cols in (slice(0, 8), slice(8, 16)):
            block = image[rows, cols].astype(float)
            expected = block <= block.mean() - 20.0
            assert np.array_equal(binary[rows, cols] == 255, expected)


def test_invalid_pixels_are_background_and_left_out_of_the_means() -> None:
    rng = np.random.default_rng(1)
    image = rng.integers(100, 160, (20, 20)).astype(np.uint8)
    image[:, :5] = 0  # the lens' dark rim
    valid = np.ones_like(image, dtype=bool)
    valid[:, :5] = False
    binary = partitioned_threshold(image, 1, valid=valid, midpoint_floor=False)
    assert not binary[:, :5].any()
    textured = image[:, 5:].astype(float)
    assert np.array_equal(binary[:, 5:] == 255, textured <= textured.mean() - 20.0)


def test_midpoint_floor_keeps_a_mostly_dark_block_foreground() -> None:
    image = np.full((10, 10), 40, dtype=np.uint8)
    image[0, :] = 230  # a strip of paper: mean 59, mean − 20 = 39 is below the ink
    plain = partitioned_threshold(image, 1, midpoint_floor=False)
    floored = partitioned_threshold(image, 1)
    assert not plain[1:].any()
    assert floored[1:].all() and not floored[0].any()


def test_search_blocks_follow_the_thesis_rule() -> None:
    assert search_blocks(720) == 4
    assert search_blocks(100) == 2
    assert search_blocks(1280) == 7


def test_strided_views_threshold_like_their_copies() -> None:
    # The detector passes a window of the frame (rows apart) and a downsampled,
    # strided view of the valid mask; the result is that of plain arrays.
    rng = np.random.default_rng(2)
    frame = rng.integers(0, 256, (60, 80)).astype(np.uint8)
    valid_frame = rng.random((120, 160)) > 0.1
    window = frame[7:47, 11:61]
    valid = valid_frame[1:81:2, 3:103:2]
    binary = partitioned_threshold(window, 2, valid=valid, midpoint_floor=False)
    copied = partitioned_threshold(window.copy(), 2, valid=valid.copy(), midpoint_floor=False)
    assert np.array_equal(binary, copied)
    assert not binary[~valid].any()
    for rows in (slice(0, 20), slice(20, 40)):
        for cols in (slice(0, 25), slice(25, 50)):
            block, mask = window[rows, cols].astype(float), valid[rows, cols]
            expected = mask & (block <= block[mask].mean() - 20.0)
            assert np.array_equal(binary[rows, cols] == 255, expected)
