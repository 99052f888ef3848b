"""False positives: frames of marker-like clutter (letters, rings, squares, other tags)."""

from __future__ import annotations

import numpy as np
import pytest
from landmark_scene import attitude_message, render_view

from quadland.bench.landmarks import CLUTTER_EXTENT_M, TABLE5_STRATEGIES, clutter_texture
from quadland.camera import crazyflie_fx798t
from quadland.vision.strategies import STRATEGIES, make_detector

CAMERA = crazyflie_fx798t()
FRAMES = 25


@pytest.fixture(scope="module")
def clutter_frames():
    rng = np.random.default_rng(7)
    ground = clutter_texture(rng)
    frames = []
    for _ in range(FRAMES):
        attitude = (*rng.uniform(-0.3, 0.3, 2), rng.uniform(-np.pi, np.pi))
        position = np.array([*rng.uniform(-1.5, 1.5, 2), rng.uniform(0.4, 2.0)])
        image = render_view(
            CAMERA, None, 0.2, position, attitude, rng, 2.0,
            ground_extent_m=CLUTTER_EXTENT_M, ground=ground,
        )  # fmt: skip
        frames.append((image, attitude))
    return frames


@pytest.mark.parametrize("strategy", TABLE5_STRATEGIES)
def test_no_fix_on_clutter(strategy: str, clutter_frames) -> None:
    detector = make_detector(CAMERA, STRATEGIES[strategy], 0.2, strategy)
    fixes = 0
    for k, (image, attitude) in enumerate(clutter_frames):
        detector.reset()
        fixes += detector.process(image, 0.1 * k, attitude_message(0.1 * k, attitude)).detected
    assert fixes == 0


def test_clutter_texture_is_seeded() -> None:
    first = clutter_texture(np.random.default_rng(3), 600)
    again = clutter_texture(np.random.default_rng(3), 600)
    other = clutter_texture(np.random.default_rng(4), 600)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
