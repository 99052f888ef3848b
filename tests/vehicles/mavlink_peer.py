"""A pymavlink endpoint playing an autopilot on loopback UDP, for the MAVLink tests."""

from __future__ import annotations

import threading
import time

from quadland.vehicles.mavlink import mavlink, mavutil

PX4_OFFBOARD = 6 << 16  # PX4 custom_mode: main mode in bits 16–23
PX4_POSCTL = 3 << 16
ARDUCOPTER_LOITER = 5
ARDUCOPTER_GUIDED_NOGPS = 20


class FakeAutopilot:
    """A pymavlink endpoint that plays an autopilot: heartbeats, streams, and a message log."""

    def __init__(self, autopilot: int, custom_mode: int) -> None:
        self.link = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1
        )
        self.port = self.link.port.getsockname()[1]
        self.autopilot, self.custom_mode = autopilot, custom_mode
        self.received: list = []
        #: (roll, pitch, yaw) NED, rad: streamed as ATTITUDE with every heartbeat when set.
        self.attitude: tuple[float, float, float] | None = None
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        last = 0.0
        while not self.stop.is_set():
            if self.link.clients and time.monotonic() - last > 0.05:
                last = time.monotonic()
                base = (
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
                )
                with self.lock:
                    self.link.mav.heartbeat_send(
                        mavlink.MAV_TYPE_QUADROTOR,
                        self.autopilot,
                        base,
                        self.custom_mode,
                        mavlink.MAV_STATE_ACTIVE,
                    )
                    if self.attitude is not None:
                        boot_ms = int(time.monotonic() * 1000) & 0xFFFFFFFF
                        self.link.mav.attitude_send(boot_ms, *self.attitude, 0.0, 0.0, 0.0)
            message = self.link.recv_match(blocking=True, timeout=0.01)
            if message is not None and message.get_type() != "BAD_DATA":
                with self.lock:
                    self.received.append(message)

    def send(self, name: str, *args: object) -> None:
        with self.lock:
            getattr(self.link.mav, f"{name}_send")(*args)

    def wait_for(self, kind: str, timeout: float = 2.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                found = [m for m in self.received if m.get_type() == kind]
            if found:
                return found[-1]
            time.sleep(0.005)
        return None

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2)
        self.link.close()
