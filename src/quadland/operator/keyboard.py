"""Keyboard operator: one key per command, read without blocking from a terminal.

Default keys: ``t`` take off, ``l`` soft land, ``r`` restart, ``h`` hover,
``g`` go to the configured points, ``f`` follow (track) the target, space
emergency, ``x`` hard land. On a terminal the source switches it to cbreak
mode (keys arrive without Enter) and restores it on :meth:`close`.
"""

from __future__ import annotations

import os
import select
import sys
from collections.abc import Mapping, Sequence
from typing import TextIO

from quadland.operator import Point, bound_command
from quadland.supervisor import Event, OperatorCommand

DEFAULT_KEYS: dict[str, Event] = {
    "t": Event.TAKE_OFF,
    "l": Event.SOFT_LAND,
    "r": Event.RESTART,
    "h": Event.HOVER,
    "g": Event.GO_TO_POINT,
    "f": Event.TRACK,
    " ": Event.EMERGENCY,
    "x": Event.HARD_LAND,
}


class KeyboardSource:
    """Commands from key presses on ``stream`` (standard input by default)."""

    def __init__(
        self,
        stream: TextIO | None = None,
        keys: Mapping[str, Event] = DEFAULT_KEYS,
        go_to_points: Sequence[Point] = (),
    ) -> None:
        self.keys = dict(keys)
        self.go_to_points = tuple(go_to_points)
        self._fd: int | None = (stream or sys.stdin).fileno()
        self._saved_mode: list | None = None
        if os.isatty(self._fd):
            import termios
            import tty

            self._saved_mode = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)

    def commands_for(self, text: str) -> list[OperatorCommand]:
        """The commands typed keys stand for, in order (unbound keys are ignored)."""
        commands = []
        for key in text:
            event = self.keys.get(key.lower())
            if event is not None:
                command = bound_command(event, "keyboard", self.go_to_points)
                if command is not None:
                    commands.append(command)
        return commands

    def poll(self, t: float) -> list[OperatorCommand]:
        text = ""
        while self._fd is not None and select.select([self._fd], [], [], 0.0)[0]:
            data = os.read(self._fd, 64)
            if not data:  # end of input: nothing more will come
                self._fd = None
                break
            text += data.decode("utf-8", errors="ignore")
        return self.commands_for(text)

    def close(self) -> None:
        if self._saved_mode is not None and self._fd is not None:
            import termios

            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved_mode)
            self._saved_mode = None
