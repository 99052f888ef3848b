"""A ring buffer of IMU intervals, so that late measurements are applied when they were sensed.

Interval k runs from the time of sample k−1 to the time t_k of sample k and
is propagated with sample k's input (specific force and autopilot
attitude). Each slot keeps that input, the measurements applied inside the
interval (sorted by sensing time), and the filter's posterior at t_k
(state, covariance and the filter's small immutable bookkeeping, ``flags``).
The slot that is overwritten when the buffer is full becomes the *base*:
the posterior just before the oldest interval, from which a replay starts.

Slots are addressed by their logical index k (0 for the first sample ever),
stored at k mod capacity; all arrays are allocated once. Times and inputs
are kept as Python floats: the filter reads them on every propagation.
"""

from __future__ import annotations

import bisect
import math
from typing import Generic, TypeVar

import numpy as np

from quadland.geometry import FloatArray, Vector3

RecordT = TypeVar("RecordT")
FlagsT = TypeVar("FlagsT")


class StateHistory(Generic[RecordT, FlagsT]):
    """Inputs, measurements and posteriors of the last ``capacity`` IMU intervals."""

    def __init__(self, capacity: int, state_dim: int) -> None:
        self.capacity = capacity
        self.times: list[float] = [math.nan] * capacity
        #: Specific force in {B}, m/s², and autopilot (roll, pitch, yaw), rad, per slot.
        self.accel: list[Vector3] = [(math.nan,) * 3] * capacity
        self.attitude: list[Vector3] = [(math.nan,) * 3] * capacity
        self.states = np.empty((capacity, state_dim))
        self.covariances = np.empty((capacity, state_dim, state_dim))
        self.flags: list[FlagsT | None] = [None] * capacity
        self.measurements: list[list[RecordT]] = [[] for _ in range(capacity)]
        self.count = 0
        self.base_time = 0.0
        self.base_state = np.empty(state_dim)
        self.base_covariance = np.empty((state_dim, state_dim))
        self.base_flags: FlagsT | None = None

    @property
    def oldest(self) -> int:
        """Logical index of the oldest interval still held."""
        return max(0, self.count - self.capacity)

    def set_base(
        self, time: float, state: FloatArray, covariance: FloatArray, flags: FlagsT
    ) -> None:
        """The state the first interval starts from (at the first IMU sample's time)."""
        self.base_time = time
        self.base_state[...] = state
        self.base_covariance[...] = covariance
        self.base_flags = flags

    def append(self, time: float, accel: Vector3, attitude: Vector3) -> int:
        """Open interval ``count`` ending at ``time`` with its input; returns its logical index."""
        slot = self.count % self.capacity
        if self.count >= self.capacity:
            self.base_time = self.times[slot]
            self.base_state[...] = self.states[slot]
            self.base_covariance[...] = self.covariances[slot]
            self.base_flags = self.flags[slot]
        self.times[slot] = time
        self.accel[slot] = accel
        self.attitude[slot] = attitude
        self.measurements[slot] = []
        self.count += 1
        return self.count - 1

    def store(self, index: int, state: FloatArray, covariance: FloatArray, flags: FlagsT) -> None:
        """Record the posterior at the end of interval ``index``."""
        slot = index % self.capacity
        self.states[slot] = state
        self.covariances[slot] = covariance
        self.flags[slot] = flags

    def start_time(self, index: int) -> float:
        """Time interval ``index`` starts at (the previous sample's time, or the base's)."""
        if index == self.oldest:
            return self.base_time
        return self.times[(index - 1) % self.capacity]

    def end_time(self, index: int) -> float:
        return self.times[index % self.capacity]

    def find_interval(self, time: float) -> int | None:
        """The interval (start, end] holding ``time``; None when it is older than the history.

        A time equal to the base's time belongs to the oldest interval (at its start).
        """
        if self.count == 0 or time < self.base_time or time > self.end_time(self.count - 1):
            return None
        return (
            bisect.bisect_left(range(self.oldest, self.count), time, key=self.end_time)
            + self.oldest
        )

    def restore_before(self, index: int) -> tuple[FloatArray, FloatArray, FlagsT | None]:
        """(state, covariance, flags) at the start of interval ``index`` (views, not copies)."""
        if index == self.oldest:
            return self.base_state, self.base_covariance, self.base_flags
        slot = (index - 1) % self.capacity
        return self.states[slot], self.covariances[slot], self.flags[slot]
