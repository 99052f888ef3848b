"""Controller parameter files: the shipped default, and one-line errors for bad files."""

from __future__ import annotations

import math

import pytest
import yaml

from quadland.control.config import default_control_config, load_control_config
from quadland.errors import ConfigError


def shipped() -> dict:
    return default_control_config().model_dump()


def test_default_is_a_crazyflie():
    config = default_control_config()
    assert math.isclose(config.vehicle.hover_thrust_n, 0.032 * 9.81)
    assert config.manoeuvres.take_off.timeout_s == 5.0
    assert config.manoeuvres.touchdown.accel_spike_mps2 == 12.75
    assert config.manoeuvres.hard_land_thrust_fraction == 0.85
    assert config.manoeuvres.landing.fallback == "land_in_place"


def test_a_copied_and_edited_file_is_read(tmp_path):
    data = shipped()
    data["vehicle"]["mass_kg"] = 0.04
    path = tmp_path / "heavier.yaml"
    path.write_text(yaml.safe_dump(data))
    assert load_control_config(path).vehicle.mass_kg == 0.04


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["position"]["x"].update(kq=1.0), "unknown key 'position.x.kq'"),
        (lambda d: d["vehicle"].update(max_thrust_n=0.2), "cannot lift"),
        (lambda d: d["manoeuvres"].pop("soft_land"), "missing required key 'manoeuvres.soft_land'"),
        (lambda d: d["position"]["z"].update(kp=-1), "'position.z.kp'"),
        (
            lambda d: d["manoeuvres"]["landing"].update(retry_height_m=0.1),
            "retry_height_m 0.1 m must be above blind_below_m",
        ),
        (
            lambda d: d["manoeuvres"]["landing"].update(fallback="pray"),
            "'manoeuvres.landing.fallback'",
        ),
    ],
)
def test_bad_files_give_one_line_errors(tmp_path, edit, message):
    data = shipped()
    edit(data)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=message) as caught:
        load_control_config(path)
    assert "\n" not in str(caught.value)


def test_unknown_shipped_vehicle():
    with pytest.raises(ConfigError, match="choose one of: crazyflie"):
        default_control_config("bebop")
