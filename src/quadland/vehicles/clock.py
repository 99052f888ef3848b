"""Mapping a vehicle's own clock onto the run's monotonic clock.

A vehicle stamps its data on its own clock (a Crazyflie's milliseconds since
boot, an autopilot's microseconds since boot). The host receives each message
some unknown, varying latency later. The offset host − vehicle is estimated as
the smallest difference seen so far (the least-delayed message), which is the
usual one-way estimate when the two clocks run at the same rate. A vehicle
clock that jumps back (the vehicle rebooted) restarts the estimate.
"""

from __future__ import annotations

import math


class ClockOffset:
    """Running minimum of ``host_time − vehicle_time``, s."""

    #: A vehicle clock running back by more than this (s) means the vehicle restarted.
    RESTART_JUMP_S = 1.0

    def __init__(self) -> None:
        self._offset = math.inf
        self._last_vehicle_time = -math.inf

    def to_host(self, vehicle_time_s: float, host_arrival_s: float) -> float:
        """The host time (s) at which a message stamped ``vehicle_time_s`` was sensed.

        ``host_arrival_s`` is when it arrived; the result is never later than that.
        """
        if vehicle_time_s < self._last_vehicle_time - self.RESTART_JUMP_S:
            self._offset = math.inf
        self._last_vehicle_time = vehicle_time_s
        self._offset = min(self._offset, host_arrival_s - vehicle_time_s)
        return vehicle_time_s + self._offset
