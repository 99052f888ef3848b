"""Scripted operator: timed commands, as a user would press buttons.

A script is a YAML list; each entry has ``t`` (s since the start), ``command``
(an event name such as ``take_off`` or its Table 2 ID such as ``A1``) and
optionally ``points`` ([[x, y, z], ...] in m, {W}) and ``yaw`` (rad)::

    - {t: 0.0, command: take_off}
    - {t: 8.0, command: go_to_point, points: [[1, 0, 0.6], [1, 1, 0.6]]}
    - {t: 20.0, command: soft_land}
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from pydantic import Field, RootModel, ValidationError, field_validator

from quadland.config import StrictModel, read_yaml, validation_message
from quadland.errors import ConfigError, QuadlandError
from quadland.supervisor import Event, OperatorCommand


def event_named(name: str) -> Event:
    """The user-triggered event called ``name`` (``take_off``) or with ID ``name`` (``A1``)."""
    wanted = name.strip().lower()
    for event in Event:
        if event.user_triggered and wanted in (event.name.lower(), event.value.lower()):
            return event
    choices = ", ".join(event.name.lower() for event in Event if event.user_triggered)
    raise QuadlandError(f"unknown command '{name}'; choose one of: {choices}")


class ScriptEntry(StrictModel):
    t: float = Field(ge=0)
    command: str
    points: tuple[tuple[float, float, float], ...] = ()
    yaw: float | None = None

    @field_validator("command")
    @classmethod
    def _known(cls, value: str) -> str:
        try:
            event_named(value)
        except QuadlandError as error:
            raise ValueError(str(error)) from None
        return value


class Script(RootModel[list[ScriptEntry]]):
    pass


class ScriptSource:
    """Issues each entry's command once its time has come (t measured from ``start_t``)."""

    def __init__(self, entries: Sequence[ScriptEntry], start_t: float = 0.0) -> None:
        self.start_t = start_t
        self._due = [
            (
                entry.t,
                OperatorCommand(
                    event_named(entry.command),
                    points=entry.points,
                    yaw=entry.yaw,
                    source="script",
                ),
            )
            for entry in sorted(entries, key=lambda entry: entry.t)  # stable: ties keep order
        ]
        self._next = 0

    def poll(self, t: float) -> list[OperatorCommand]:
        issued = []
        while self._next < len(self._due) and self._due[self._next][0] <= t - self.start_t:
            issued.append(self._due[self._next][1])
            self._next += 1
        return issued

    def close(self) -> None:
        """Nothing to release."""

    @property
    def finished(self) -> bool:
        return self._next == len(self._due)


def load_script(path: str | Path, start_t: float = 0.0) -> ScriptSource:
    """Read a command script (YAML list); one-line ConfigError on any problem."""
    data = read_yaml(path)
    if not isinstance(data, list):
        raise ConfigError(f"{path}: a command script is a YAML list of {{t, command}} entries")
    try:
        entries = Script.model_validate(data).root
    except ValidationError as error:
        raise ConfigError(validation_message(error, str(path))) from None
    try:
        return ScriptSource(entries, start_t=start_t)
    except QuadlandError as error:
        raise ConfigError(f"{path}: {error}") from None
