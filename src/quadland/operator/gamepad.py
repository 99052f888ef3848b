"""Gamepad operator through pygame's joystick API (optional extra ``quadland[gamepad]``).

Default mapping for a Logitech F310 in XInput mode (pygame button numbers):
START take off, A soft land, BACK restart, X hover, Y go to the configured
points, B track, RB emergency, LB hard land. (The thesis' Fig. 7 is an image
not carried by its text; this mapping is ours — change it with ``buttons``.)
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import ModuleType
from typing import Any

from quadland.errors import QuadlandError
from quadland.operator import Point, bound_command
from quadland.supervisor import Event, OperatorCommand

F310_BUTTONS: dict[int, Event] = {
    7: Event.TAKE_OFF,  # START
    0: Event.SOFT_LAND,  # A
    6: Event.RESTART,  # BACK
    2: Event.HOVER,  # X
    3: Event.GO_TO_POINT,  # Y
    1: Event.TRACK,  # B
    5: Event.EMERGENCY,  # RB
    4: Event.HARD_LAND,  # LB
}


def _import_pygame() -> ModuleType:
    try:
        import pygame
    except ImportError:
        raise QuadlandError(
            "gamepad support needs pygame: pip install 'quadland[gamepad]', or use the keyboard"
        ) from None
    return pygame


class GamepadSource:
    """Commands from the buttons of joystick number ``index``.

    ``pygame_module`` replaces pygame (for tests or another joystick library
    with the same API).
    """

    def __init__(
        self,
        index: int = 0,
        buttons: Mapping[int, Event] = F310_BUTTONS,
        go_to_points: Sequence[Point] = (),
        pygame_module: Any = None,
    ) -> None:
        self.buttons = dict(buttons)
        self.go_to_points = tuple(go_to_points)
        self._pygame = pygame_module or _import_pygame()
        self._pygame.init()
        self._pygame.joystick.init()
        count = self._pygame.joystick.get_count()
        if index >= count:
            raise QuadlandError(
                f"no gamepad number {index} ({count} connected); plug one in or use the keyboard"
            )
        self._joystick = self._pygame.joystick.Joystick(index)
        self._joystick.init()
        self._instance_id = self._joystick.get_instance_id()

    def poll(self, t: float) -> list[OperatorCommand]:
        commands = []
        for event in self._pygame.event.get(self._pygame.JOYBUTTONDOWN):
            if getattr(event, "instance_id", self._instance_id) != self._instance_id:
                continue
            bound = self.buttons.get(event.button)
            command = None if bound is None else bound_command(bound, "gamepad", self.go_to_points)
            if command is not None:
                commands.append(command)
        return commands

    def close(self) -> None:
        self._joystick.quit()
