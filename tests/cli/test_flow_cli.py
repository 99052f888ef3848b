"""``quadland flow`` on a recording of a level camera translating over a texture."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from quadland.camera import vrep_512
from quadland.cli.flow import estimate_recording, register
from quadland.errors import InputDataError

#: Image shift per frame (px) of a camera at 1 m moving along its x axis, and the frame rate.
SHIFT_PX = 3
RATE_HZ = 30.0


def write_recording(folder: Path, frames: int = 6, height: str = "1.0") -> Path:
    """A 512×512 camera (f = 305 px) at 1 m sliding along +x_C: the scene shifts left."""
    rng = np.random.default_rng(0)
    texture = cv2.GaussianBlur(rng.uniform(0, 255, (600, 700)).astype(np.float32), (0, 0), 2.0)
    texture = cv2.normalize(texture, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    lines = ["t,image,gx,gy,gz,height"]
    for k in range(frames):
        name = f"frame_{k:03d}.png"
        cv2.imwrite(str(folder / name), texture[40:552, 20 + SHIFT_PX * k : 532 + SHIFT_PX * k])
        lines.append(f"{k / RATE_HZ},{name},0,0,0,{height}")
    path = folder / "frames.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_cli_writes_one_record_per_frame_with_the_right_velocity(tmp_path: Path) -> None:
    frames = write_recording(tmp_path)
    app = typer.Typer()
    register(app)

    @app.callback()
    def _root() -> None:  # a group, so that the command keeps its name
        pass

    out = tmp_path / "out.json"
    result = CliRunner().invoke(
        app, ["flow", str(frames), "--camera", "vrep_512", "--json", str(out)]
    )
    assert result.exit_code == 0, result.output
    records = json.loads(out.read_text())["frames"]
    assert len(records) == 6
    assert records[0]["velocity"] is None and "first frame" in records[0]["reason"]
    # Camera moving along +x_C = body right (−y_B) at SHIFT · h / f · rate.
    speed = SHIFT_PX / vrep_512().fx * RATE_HZ
    for record in records[1:]:
        np.testing.assert_allclose(record["velocity"], [0.0, -speed, 0.0], atol=0.01)
        assert record["n_inliers"] >= 40
        assert np.array(record["covariance"]).shape == (3, 3)
        assert record["t_estimate"] == pytest.approx(record["t"] - 0.5 / RATE_HZ)


def test_without_height_only_velocity_over_height(tmp_path: Path) -> None:
    records = estimate_recording(write_recording(tmp_path, 3, height=""), vrep_512())
    assert records[2]["velocity"] is None and "no height" in records[2]["reason"]
    speed = SHIFT_PX / vrep_512().fx * RATE_HZ
    np.testing.assert_allclose(records[2]["velocity_over_height"], [0, -speed, 0], atol=0.01)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,image,gx,gy\n0,a.png,0,0\n", "missing column"),
        ("t,image,gx,gy,gz,height\n0,a.png,0,zero,0,1\n", "line 2: column 'gy'"),
        ("t,image,gx,gy,gz,height\n0,a.png,0,0,0,-1\n", "must be positive"),
        ("t,image,gx,gy,gz,height\n", "no frames"),
        ("t,image,gx,gy,gz,height\n0,missing.png,0,0,0,1\n", "cannot read the image"),
    ],
)
def test_bad_recordings_give_one_clear_error(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "frames.csv"
    path.write_text(content)
    with pytest.raises(InputDataError, match=message):
        estimate_recording(path, vrep_512())


def test_wrong_camera_for_the_images_is_a_clear_error(tmp_path: Path) -> None:
    from quadland.camera import crazyflie_fx798t

    with pytest.raises(InputDataError, match="does not match camera"):
        estimate_recording(write_recording(tmp_path, 2), crazyflie_fx798t())


def test_config_file_and_lowpass_flag(tmp_path: Path) -> None:
    from quadland.errors import ConfigError

    frames = write_recording(tmp_path, 3)
    app = typer.Typer()
    register(app)

    @app.callback()
    def _root() -> None:
        pass

    good = tmp_path / "flow.yaml"
    good.write_text("max_features: 60\nmin_features: 30\n")
    runner = CliRunner()
    result = runner.invoke(
        app, ["flow", str(frames), "--camera", "vrep_512", "--config", str(good)]
    )
    assert result.exit_code == 0, result.output
    assert "3 frames, 2 with an estimate" in result.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("max_feature: 60\n")
    result = runner.invoke(app, ["flow", str(frames), "--camera", "vrep_512", "--config", str(bad)])
    assert isinstance(result.exception, ConfigError)
    assert "unknown key 'max_feature'" in str(result.exception)
    result = runner.invoke(app, ["flow", str(frames), "--camera", "vrep_512", "--lowpass", "-1"])
    assert isinstance(result.exception, InputDataError)
