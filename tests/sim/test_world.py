"""World configuration, textures and platform motion against closed-form answers."""

from __future__ import annotations

import itertools
from pathlib import Path

import cv2
import numpy as np
import pytest

from quadland.config import model_from_data
from quadland.errors import ConfigError, InputDataError
from quadland.sim.texture import Texture, image_texture, procedural_texture
from quadland.sim.world import World, WorldConfig, yaw_matrix


def marker_file(folder: Path, name: str = "marker.png", shape: tuple[int, int] = (40, 40)) -> str:
    path = folder / name
    assert cv2.imwrite(str(path), np.zeros(shape, np.uint8))
    return str(path)


def world_with_platform(motion: dict, yaw: float = 0.4) -> World:
    config = {
        "ground": {"extent_m": 1.0},
        "platform": {"position_m": [1.0, -0.5], "yaw_rad": yaw, "height_m": 0.25},
    }
    config["platform"]["motion"] = motion
    return World(model_from_data(config, WorldConfig, "world.yaml"))


# ------------------------------------------------------------------ motion
def test_static_platform_stays_at_its_start_pose() -> None:
    world = world_with_platform({"kind": "static"})
    for t in (0.0, 3.0):
        position, yaw = world.platform_pose(t)
        np.testing.assert_allclose(position, [1.0, -0.5, 0.25])
        assert yaw == pytest.approx(0.4)


def test_linear_platform_moves_at_its_velocity() -> None:
    world = world_with_platform({"kind": "linear", "velocity_mps": [0.3, -0.2]})
    position, yaw = world.platform_pose(2.5)
    np.testing.assert_allclose(position, [1.0 + 0.75, -0.5 - 0.5, 0.25])
    assert yaw == pytest.approx(0.4)


@pytest.mark.parametrize("rate", [0.5, -0.8])
def test_circling_platform_starts_at_its_pose_and_drives_forward_on_the_circle(
    rate: float,
) -> None:
    radius, yaw0 = 1.5, 0.4
    world = world_with_platform({"kind": "circle", "radius_m": radius, "angular_rate_radps": rate})
    start, start_yaw = world.platform_pose(0.0)
    np.testing.assert_allclose(start, [1.0, -0.5, 0.25], atol=1e-12)
    assert start_yaw == pytest.approx(yaw0)
    # Left of the heading for counter-clockwise motion, right for clockwise.
    side = np.sign(rate)
    center = start[:2] + side * radius * np.array([-np.sin(yaw0), np.cos(yaw0)])
    times = np.linspace(0.0, 6.0, 13)
    positions = np.array([world.platform_pose(t)[0] for t in times])
    np.testing.assert_allclose(np.linalg.norm(positions[:, :2] - center, axis=1), radius)
    # Speed r·|ω| along the heading, which turns at ω (after t = 0: before it, the
    # platform waits at its start pose).
    step = 1e-5
    for t in times[1:]:
        (after, _), (before, _) = world.platform_pose(t + step), world.platform_pose(t - step)
        velocity = (after - before)[:2] / (2 * step)
        _, yaw = world.platform_pose(t)
        assert yaw == pytest.approx(yaw0 + rate * t)
        np.testing.assert_allclose(
            velocity, radius * abs(rate) * np.array([np.cos(yaw), np.sin(yaw)]), atol=1e-6
        )


def test_marker_pose_composes_platform_and_marker_offsets(tmp_path: Path) -> None:
    marker = {
        "image": marker_file(tmp_path),
        "size_m": 0.1,
        "position_m": [0.1, 0.05],
        "yaw_rad": 0.3,
        "surface": "platform",
    }
    ground_marker = {"image": marker_file(tmp_path), "size_m": 0.2, "position_m": [2.0, 1.0]}
    config = {
        "ground": {"extent_m": 1.0},
        "markers": [marker, ground_marker],
        "platform": {
            "position_m": [1.0, 0.0],
            "yaw_rad": np.pi / 2,
            "height_m": 0.3,
            "motion": {"kind": "linear", "velocity_mps": [0.0, 1.0]},
        },
    }
    world = World(model_from_data(config, WorldConfig, "world.yaml"))
    rotation, position = world.marker_pose(0, 2.0)
    # Platform at (1, 2, 0.3) facing +y: its x axis is +y_W, its y axis −x_W.
    np.testing.assert_allclose(position, [1.0 - 0.05, 2.0 + 0.1, 0.3], atol=1e-12)
    np.testing.assert_allclose(rotation, yaw_matrix(np.pi / 2 + 0.3), atol=1e-12)
    rotation, position = world.marker_pose(1, 2.0)
    np.testing.assert_allclose(position, [2.0, 1.0, 0.0])
    np.testing.assert_allclose(rotation, np.eye(3))


# ----------------------------------------------------------------- textures
def test_image_paths_resolve_against_the_base_directory(tmp_path: Path) -> None:
    marker_file(tmp_path, "tall.png", shape=(60, 30))
    config = {"ground": {"extent_m": 1.0}, "markers": [{"image": "tall.png", "size_m": 0.2}]}
    world = World(model_from_data(config, WorldConfig, "w.yaml"), base_dir=tmp_path)
    texture = world.markers[0].texture
    assert texture.width_m == pytest.approx(0.2)
    assert texture.height_m == pytest.approx(0.4)  # the image's aspect is kept


def test_texel_map_puts_the_image_edges_at_the_texture_extent() -> None:
    texture = Texture(np.zeros((30, 40), np.uint8), width_m=2.0, height_m=1.5)
    corners = np.array([[-1.0, 0.75, 1.0], [1.0, -0.75, 1.0], [0.0, 0.0, 1.0]])
    texels = corners @ texture.texel_from_plane().T
    # Top-left plane corner (−x, +y) is the image's outer top-left corner (−0.5, −0.5).
    np.testing.assert_allclose(texels[:, :2], [[-0.5, -0.5], [39.5, 29.5], [19.5, 14.5]])


def test_pyramid_levels_halve_the_resolution() -> None:
    texture = procedural_texture(1.0, 1.0, seed=1, metres_per_pixel=0.004)
    sides = [level.shape[0] for level in texture.pyramid]
    assert sides[0] == 250 and sides[1] == 125 and sides[-1] >= 8
    assert all(a == (b + 1) // 2 for b, a in itertools.pairwise(sides))


def test_procedural_texture_is_seeded_and_rich() -> None:
    first = procedural_texture(2.0, 2.0, seed=3).image
    again = procedural_texture(2.0, 2.0, seed=3).image
    other = procedural_texture(2.0, 2.0, seed=4).image
    assert first.shape == (1000, 1000)
    assert np.array_equal(first, again) and not np.array_equal(first, other)
    assert first.std() > 40  # strong contrast
    # Texture at every scale: a 20 cm patch, and the same patch 4× coarser, both have corners.
    for patch in (first[:100, :100], cv2.resize(first[:400, :400], (100, 100), cv2.INTER_AREA)):
        corners = cv2.goodFeaturesToTrack(patch, 40, 0.05, 5)
        assert corners is not None and len(corners) >= 20


# -------------------------------------------------------------- bad input
def test_unreadable_marker_image_names_the_file(tmp_path: Path) -> None:
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not an image at all")
    config = model_from_data(
        {"markers": [{"image": "broken.png", "size_m": 0.1}]}, WorldConfig, "w.yaml"
    )
    with pytest.raises(InputDataError, match=r"broken\.png"):
        World(config, base_dir=tmp_path)
    with pytest.raises(InputDataError, match=r"missing\.png"):
        image_texture(tmp_path / "missing.png", 1.0)


def test_unreadable_ground_image_names_the_file(tmp_path: Path) -> None:
    config = model_from_data({"ground": {"texture": "nope.jpg"}}, WorldConfig, "w.yaml")
    with pytest.raises(InputDataError, match=r"nope\.jpg"):
        World(config, base_dir=tmp_path)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"markers": [{"image": "m.png", "size_m": -0.1}]}, "size_m"),
        ({"ground": {"extent_m": 0}}, "extent_m"),
        ({"platform": {"size_m": [0.5, -1]}}, "size_m"),
        ({"platform": {"height_m": -0.2}}, "height_m"),
        (
            {"platform": {"motion": {"kind": "circle", "radius_m": -1, "angular_rate_radps": 1}}},
            "radius_m",
        ),
        ({"markers": [{"size_m": 0.1}]}, "exactly one"),
        ({"markers": [{"image": "m.png", "design": "h", "size_m": 0.1}]}, "exactly one"),
        ({"markers": [{"image": "m.png", "size_m": 0.1, "surface": "platform"}]}, "no 'platform'"),
        ({"markers": [{"image": "m.png", "size_m": 0.1, "colour": "red"}]}, "unknown key"),
        ({"platform": {"motion": {"kind": "teleport"}}}, "motion"),
        ({"ground": {"extent_m": 100.0}}, "resolution_m"),
        ({"platform": {"size_m": [30.0, 1.0], "texture": "procedural"}}, "texels"),
    ],
)
def test_invalid_world_configs_are_one_line_config_errors(data: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as error:
        model_from_data(data, WorldConfig, "scenario.yaml")
    assert "scenario.yaml" in str(error.value) and "\n" not in str(error.value)


def test_unknown_marker_design_is_a_config_error() -> None:
    config = model_from_data(
        {"markers": [{"design": "no-such-design", "size_m": 0.1}]}, WorldConfig, "w.yaml"
    )
    with pytest.raises(ConfigError, match="no-such-design"):
        World(config)


def test_marker_surface_reads_from_yaml() -> None:
    import yaml

    from quadland.config import model_from_data
    from quadland.sim.world import WorldConfig

    text = (
        "platform: {size_m: [0.5, 0.5], height_m: 0.3}\n"
        "markers: [{design: circle, size_m: 0.2, surface: platform}]\n"
    )
    config = model_from_data(yaml.safe_load(text), WorldConfig, "world")
    assert config.markers[0].surface == "platform"


def test_linear_platform_waits_then_speeds_up_then_cruises() -> None:
    from quadland.sim.world import LinearMotion

    motion = LinearMotion(kind="linear", velocity_mps=(0.5, 0.0), start_s=2.0,
                          acceleration_mps2=0.5)  # fmt: skip
    np.testing.assert_allclose(motion.displacement(1.0), [0.0, 0.0])
    np.testing.assert_allclose(motion.displacement(2.5), [0.5 * 0.5 * 0.25, 0.0])  # ½at²
    # After the 1 s ramp it cruises: 0.25 m covered in the ramp, then 0.5 m/s.
    np.testing.assert_allclose(motion.displacement(5.0), [0.25 + 0.5 * 2.0, 0.0])
    at_once = LinearMotion(kind="linear", velocity_mps=(0.0, -1.0), start_s=1.0)
    np.testing.assert_allclose(at_once.displacement(3.0), [0.0, -2.0])
