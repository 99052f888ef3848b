"""Operator command sources: keyboard, gamepad and script, behind one interface.

Every source turns what the operator does into
:class:`~quadland.supervisor.OperatorCommand` objects; the caller polls it
once per control step and hands the commands to the supervisor::

    for command in source.poll(t):
        supervisor.submit(command)
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Protocol

from quadland.supervisor import Event, OperatorCommand

logger = logging.getLogger(__name__)

Point = tuple[float, float, float]


class CommandSource(Protocol):
    """Anything that yields operator commands."""

    def poll(self, t: float) -> list[OperatorCommand]:
        """The commands issued since the last poll, in order; t is now (s)."""
        ...

    def close(self) -> None:
        """Release the device (terminal mode, joystick)."""
        ...


def bound_command(
    event: Event, source: str, go_to_points: Sequence[Point]
) -> OperatorCommand | None:
    """The command a key or button bound to ``event`` issues.

    A go-to from a key or button flies the configured ``go_to_points`` (m, {W});
    without any, the press is ignored (and logged).
    """
    if event is Event.GO_TO_POINT:
        if not go_to_points:
            logger.warning("%s: go-to pressed but no go-to points are configured; ignored", source)
            return None
        return OperatorCommand(event, points=tuple(go_to_points), source=source)
    return OperatorCommand(event, source=source)


__all__ = ["CommandSource", "Point", "bound_command"]
