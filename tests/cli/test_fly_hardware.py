"""`quadland fly --vehicle NAME`: pre-flight checks gate every motor command."""

from __future__ import annotations

import time
from pathlib import Path
from typing import ClassVar

import cv2
import numpy as np
import pytest

from quadland.camera import crazyflie_fx798t, save_camera
from quadland.cli import main
from quadland.messages import Attitude, AttitudeThrustCommand, ImuSample
from quadland.vehicles import base
from quadland.vehicles.base import VehicleBackend


class BenchVehicle(VehicleBackend):
    """A vehicle on the bench: at rest, streaming attitude and IMU, recording commands."""

    name = "bench"
    commands: ClassVar[list[AttitudeThrustCommand]] = []

    def __init__(self, camera, uri: str | None = None) -> None:
        self._camera_reader = camera
        self._start = time.monotonic()
        self._next = self._start

    @property
    def camera(self):
        return self._camera_reader.camera

    def now(self) -> float:
        return time.monotonic()

    def poll(self, until: float) -> list:
        while time.monotonic() < until:
            time.sleep(0.001)
        messages: list = []
        while self._next <= until:
            messages.append(Attitude(self._next, 0.0, 0.0, 0.0))
            messages.append(ImuSample(self._next, np.zeros(3), np.array([0.0, 0.0, 9.81])))
            self._next += 0.01
        return messages + list(self._camera_reader.drain())

    def send(self, command: AttitudeThrustCommand) -> None:
        BenchVehicle.commands.append(command)

    def emergency_stop(self) -> None:
        BenchVehicle.commands.append(AttitudeThrustCommand(self.now(), 0.0, 0.0, 0.0, 0.0))


@pytest.fixture()
def files(tmp_path: Path) -> dict[str, Path]:
    camera = crazyflie_fx798t()
    calibration = save_camera(camera, tmp_path / "cam.yaml")
    mission = tmp_path / "mission.yaml"
    mission.write_text("- {t: 5.0, command: take_off}\n")
    video = tmp_path / "ground.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, camera.size, False)
    rng = np.random.default_rng(0)
    for _ in range(60):
        writer.write(rng.integers(0, 255, (camera.height, camera.width), dtype=np.uint8))
    writer.release()
    return {"calibration": calibration, "mission": mission, "video": video}


def fly(*extra: str) -> int:
    return main(["fly", "--vehicle", "bench", *extra])


def test_nothing_is_armed_without_a_calibration(files, monkeypatch, capsys) -> None:
    monkeypatch.setitem(base.BACKENDS, "bench", f"{__name__}:BenchVehicle")
    BenchVehicle.commands = []
    assert fly("--mission", str(files["mission"]), "--camera", str(files["video"])) == 2
    captured = capsys.readouterr()
    assert "pre-flight check failed, nothing armed" in captured.err
    assert "camera calibration" in captured.out  # the check list is printed
    assert BenchVehicle.commands == []


def test_nothing_is_armed_without_a_camera(files, monkeypatch, capsys) -> None:
    monkeypatch.setitem(base.BACKENDS, "bench", f"{__name__}:BenchVehicle")
    BenchVehicle.commands = []
    code = fly("--calibration", str(files["calibration"]), "--mission", str(files["mission"]),
               "--camera", str(files["calibration"].parent / "none.avi"))  # fmt: skip
    assert code == 2
    assert "camera" in capsys.readouterr().err
    assert BenchVehicle.commands == []


def test_checks_pass_then_the_loop_commands_the_vehicle(files, monkeypatch, capsys) -> None:
    monkeypatch.setitem(base.BACKENDS, "bench", f"{__name__}:BenchVehicle")
    BenchVehicle.commands = []
    code = fly("--calibration", str(files["calibration"]), "--mission", str(files["mission"]),
               "--camera", str(files["video"]), "--duration", "0.5")  # fmt: skip
    assert code == 0, capsys.readouterr().err
    out = capsys.readouterr().out
    assert "attitude and IMU streams" in out and "flight ended in state rest" in out
    # 100 Hz control for 0.5 s, motors off at rest: the mission's take-off is at 5 s.
    assert 40 <= len(BenchVehicle.commands) <= 51
    assert all(command.thrust == 0.0 for command in BenchVehicle.commands)
