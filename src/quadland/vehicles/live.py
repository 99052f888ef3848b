"""What every live backend shares: an inbox filled by link threads, and a camera."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from quadland.camera import CameraModel
from quadland.vehicles.base import SensorMessage, VehicleBackend
from quadland.vehicles.cameras import ThreadedCamera


class LiveInbox:
    """Sensor messages from a link thread plus frames from a live camera, drained by ``poll``.

    ``camera``: a running :class:`ThreadedCamera` (its frames are merged in),
    a bare :class:`CameraModel` (frames come from elsewhere) or None.
    """

    def __init__(
        self,
        camera: ThreadedCamera | CameraModel | None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.clock = clock
        self.camera_reader = camera if isinstance(camera, ThreadedCamera) else None
        self.camera_model = camera.camera if isinstance(camera, ThreadedCamera) else camera
        self.closed = threading.Event()
        self._lock = threading.Lock()
        self._messages: list[SensorMessage] = []

    def put(self, message: SensorMessage) -> None:
        with self._lock:
            self._messages.append(message)

    def poll(self, until: float) -> list[SensorMessage]:
        """Wait until ``until`` on the clock (or close), then everything received, by time."""
        while not self.closed.is_set() and (remaining := until - self.clock()) > 0:
            time.sleep(min(0.002, remaining))
        with self._lock:
            messages, self._messages = self._messages, []
        if self.camera_reader is not None:
            messages.extend(self.camera_reader.drain())
        return sorted(messages, key=lambda m: m.t)

    def close(self) -> None:
        self.closed.set()
        if self.camera_reader is not None:
            self.camera_reader.close()


class LiveBackend(VehicleBackend):
    """A backend fed by link threads: messages and camera frames arrive in ``_inbox``.

    Subclasses set ``self._inbox`` (a :class:`LiveInbox`) and ``self._clock``.
    """

    _inbox: LiveInbox
    _clock: Callable[[], float]

    @property
    def camera(self) -> CameraModel | None:
        return self._inbox.camera_model

    def now(self) -> float:
        return self._clock()

    def poll(self, until: float) -> list[SensorMessage]:
        return self._inbox.poll(until)
