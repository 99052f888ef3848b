"""PX4 and ArduPilot autopilots over MAVLink (pymavlink), from a companion computer.

Two modes:

* ``companion``: the autopilot flies; we read its attitude and IMU and send
  one ``LANDING_TARGET`` per landmark fix (precision landing). Commands
  from the pipeline are not sent.
* ``offboard``: we fly the vehicle with ``SET_ATTITUDE_TARGET`` from the
  §4.2 attitude + thrust command. The vehicle must be in one of the
  configured modes (PX4 ``OFFBOARD``, ArduCopter ``GUIDED``/``GUIDED_NOGPS``);
  a vehicle in any other mode is never given our controller's commands. PX4
  accepts OFFBOARD only while setpoints stream, so until it is switched the
  backend streams a level hover setpoint to it, which PX4 ignores in other modes.

Frames. MAVLink reports the attitude of a body frame x forward, y right, z
down (FRD) relative to a local North-East-Down world; quadland uses FLU and
ENU. With ``T`` swapping the world axes (NED ↔ ENU) and ``F = diag(1, −1, −1)``
flipping the body's y and z, ``R_ENU_FLU = T · R_NED_FRD · F``: roll keeps
its sign, pitch changes sign (FRD pitch up is FLU pitch negative) and
yaw_ENU = π/2 − yaw_NED. Body vectors convert with ``F``.

The landing target is sent in the form each autopilot reads
(ArduPilot ``AC_PrecLand_Companion``, PX4 ``landing_target_estimator``):

* ArduPilot: ``MAV_FRAME_BODY_FRD``, x/y/z = the pad relative to the vehicle
  in FRD, m, and distance = its norm;
* PX4: ``MAV_FRAME_LOCAL_NED``, x/y/z = the pad's position in the
  autopilot's local NED frame (the vehicle's ``LOCAL_POSITION_NED`` plus the
  offset, which is what PX4 reads as the target's absolute position);

both with ``position_valid = 1`` and the angle form too: angle_x / angle_y
= the pad's angular offset from the optical axis along the image's x (right)
and y (down) axes, rad, for autopilots that read angles. ``time_usec`` is
the capture time of the image the fix came from, µs on our clock (we answer
PX4's ``TIMESYNC`` so it can map our clock onto its own).
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from pydantic import Field
from scipy.spatial.transform import Rotation

from quadland.camera import CameraModel
from quadland.config import StrictModel
from quadland.errors import QuadlandError
from quadland.geometry import R_BC_DOWNWARD, FloatArray, euler_to_matrix, matrix_to_euler
from quadland.messages import (
    Attitude,
    AttitudeThrustCommand,
    ImuSample,
    LandmarkFix,
)
from quadland.vehicles.cameras import ThreadedCamera
from quadland.vehicles.clock import ClockOffset
from quadland.vehicles.live import LiveBackend, LiveInbox

# LANDING_TARGET's position fields are MAVLink 2 extensions: speak MAVLink 2.
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

if mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # imported earlier without MAVLINK20
    mavutil.set_dialect(mavutil.current_dialect)

logger = logging.getLogger(__name__)

mavlink = mavutil.mavlink
STANDARD_GRAVITY = 9.80665

#: World axes NED → ENU (x_E = y_N, y_N = x_E, z_U = −z_D); its own inverse.
NED_TO_ENU: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
#: Body axes FLU ↔ FRD; its own inverse.
FLU_TO_FRD: FloatArray = np.diag([1.0, -1.0, -1.0])

#: SET_ATTITUDE_TARGET type_mask: use the attitude, the body yaw rate and the thrust.
ATTITUDE_TYPE_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
)
#: Rate of the level-hover stream PX4 needs before it accepts OFFBOARD (it wants > 2 Hz).
HANDOVER_RATE_HZ = 10.0
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms even in flight.
FORCE_DISARM_MAGIC = 21196.0


class MavlinkConfig(StrictModel):
    """How to talk to the autopilot. Thrust map: throttle = hover_throttle · T / (m g)."""

    autopilot: Literal["ardupilot", "px4"] = "ardupilot"
    mode: Literal["companion", "offboard"] = "companion"
    offboard_modes: tuple[str, ...] = ("OFFBOARD", "GUIDED", "GUIDED_NOGPS")
    vehicle_mass_kg: float = Field(1.5, gt=0)
    gravity_mps2: float = Field(9.81, gt=0)
    hover_throttle: float = Field(0.5, gt=0, le=1)
    source_system: int = Field(1, ge=1, le=255)
    source_component: int = Field(mavlink.MAV_COMP_ID_ONBOARD_COMPUTER, ge=1, le=255)
    heartbeat_period_s: float = Field(1.0, gt=0)
    px4_handover_stream: bool = True
    connect_timeout_s: float = Field(5.0, gt=0)
    link_timeout_s: float = Field(3.0, gt=0)
    target_number: int = Field(0, ge=0, le=255)


# ----------------------------------------------------------- frame algebra
def swap_frames(rotation: FloatArray) -> FloatArray:
    """R_ENU_FLU from R_NED_FRD, or R_NED_FRD from R_ENU_FLU (the map is its own inverse)."""
    return NED_TO_ENU @ np.asarray(rotation, dtype=float) @ FLU_TO_FRD


def attitude_from_mavlink(t: float, roll: float, pitch: float, yaw: float) -> Attitude:
    """Our Attitude (FLU in ENU) from MAVLink ATTITUDE angles (FRD in NED), rad."""
    enu_roll, enu_pitch, enu_yaw = matrix_to_euler(swap_frames(euler_to_matrix(roll, pitch, yaw)))
    return Attitude(t=t, roll=enu_roll, pitch=enu_pitch, yaw=enu_yaw)


def quaternion_ned_frd(roll: float, pitch: float, yaw: float) -> list[float]:
    """MAVLink attitude quaternion (w, x, y, z of FRD in NED) of our roll, pitch, yaw (FLU/ENU)."""
    x, y, z, w = Rotation.from_matrix(swap_frames(euler_to_matrix(roll, pitch, yaw))).as_quat()
    return [float(w), float(x), float(y), float(z)]


def pad_offset_body_frd(fix: LandmarkFix, roll: float, pitch: float, yaw: float) -> FloatArray:
    """The pad (origin of {W}) relative to the fix's body/camera position, in FRD axes, m.

    roll, pitch, yaw: the body attitude in {W} (rad, ENU/FLU).
    """
    offset_world = -np.asarray(fix.position, dtype=float)
    return FLU_TO_FRD @ euler_to_matrix(roll, pitch, yaw).T @ offset_world


def image_angles(offset_frd: FloatArray, rotation_body_camera: FloatArray) -> tuple[float, float]:
    """(angle_x, angle_y): the pad's angles off the optical axis along image x and y, rad."""
    in_camera = np.asarray(rotation_body_camera).T @ (FLU_TO_FRD @ offset_frd)
    return (
        math.atan2(float(in_camera[0]), float(in_camera[2])),
        math.atan2(float(in_camera[1]), float(in_camera[2])),
    )


def normalized_thrust(thrust_n: float, config: MavlinkConfig) -> float:
    """Throttle 0–1 for a collective thrust in N (linear through the hover point)."""
    hover_n = config.vehicle_mass_kg * config.gravity_mps2
    return float(np.clip(config.hover_throttle * thrust_n / hover_n, 0.0, 1.0))


# ----------------------------------------------------------------- backend
class MavlinkBackend(LiveBackend):
    """An autopilot on a MAVLink link (``udpout:HOST:PORT``, ``udpin:…``, a serial device …)."""

    name = "mavlink"

    def __init__(
        self,
        url: str,
        config: MavlinkConfig | None = None,
        camera: ThreadedCamera | CameraModel | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config or MavlinkConfig()
        self.url = url
        self._clock = clock
        self._started = clock()
        self._inbox = LiveInbox(camera, clock)
        self._send_lock = threading.Lock()
        self._clocks: dict[str, ClockOffset] = {}
        self._attitude: Attitude | None = None
        self._local_ned: FloatArray | None = None
        self._mode: str | None = None
        self._target: tuple[int, int] | None = None
        self._last_heartbeat_in = -math.inf
        self._last_heartbeat_out = -math.inf
        self._last_handover = -math.inf
        self._highres_seen = False
        self._commanding = False
        self._warned: set[str] = set()
        self._heartbeat_seen = threading.Event()
        try:
            self._link = mavutil.mavlink_connection(
                url,
                source_system=self.config.source_system,
                source_component=self.config.source_component,
                autoreconnect=True,
            )
        except (OSError, ValueError) as error:
            raise QuadlandError(f"MAVLink link {url}: cannot open it ({error})") from None
        self._thread = threading.Thread(target=self._run, name="quadland-mavlink", daemon=True)
        self._thread.start()
        if not self._heartbeat_seen.wait(self.config.connect_timeout_s):
            self.close()
            raise QuadlandError(
                f"MAVLink link {url}: no autopilot heartbeat within "
                f"{self.config.connect_timeout_s:g} s; check the address, the baud rate and "
                "that the autopilot streams to this computer"
            )

    # ------------------------------------------------------------- status
    @property
    def flight_mode(self) -> str | None:
        """The autopilot's mode as pymavlink names it (``OFFBOARD``, ``GUIDED`` …)."""
        return self._mode

    @property
    def has_local_position(self) -> bool:
        """True once the autopilot has sent LOCAL_POSITION_NED (PX4 landing targets need it)."""
        return self._local_ned is not None

    @property
    def link_alive(self) -> bool:
        return self._clock() - self._last_heartbeat_in < self.config.link_timeout_s

    def require_offboard_mode(self) -> None:
        """Raise a QuadlandError unless the vehicle is in one of the offboard modes."""
        if self.config.mode != "offboard":
            raise QuadlandError(
                "MAVLink backend is in companion mode; set mode: offboard to fly the vehicle"
            )
        if not self.link_alive:
            raise QuadlandError(f"MAVLink link {self.url}: the autopilot stopped answering")
        if self._mode not in self.config.offboard_modes:
            raise QuadlandError(
                f"vehicle is in mode {self._mode}, not one of "
                f"{', '.join(self.config.offboard_modes)}; switch it (RC or ground station) "
                "before commanding it"
            )

    # ---------------------------------------------------------- interface
    def send(self, command: AttitudeThrustCommand) -> None:
        """SET_ATTITUDE_TARGET in offboard mode; nothing in companion mode.

        The first command raises a QuadlandError if the vehicle is not in an
        offboard mode (nothing is sent). Later, a vehicle taken out of offboard
        mode (the pilot took over) is no longer commanded.
        """
        if self.config.mode != "offboard":
            self._warn_once("companion", "companion mode: attitude commands are not sent")
            return
        if not self._commanding:
            self.require_offboard_mode()
            self._commanding = True
        if self._mode not in self.config.offboard_modes or not self.link_alive:
            self._warn_once("mode", f"vehicle left offboard control (mode {self._mode})")
            return
        self._send_attitude_target(command)

    def _send_attitude_target(self, command: AttitudeThrustCommand) -> None:
        """SET_ATTITUDE_TARGET of a command; its yaw is the vehicle's current yaw.

        Nothing is sent before the autopilot has reported its attitude (the
        setpoint's yaw would be a guess).
        """
        attitude = self._attitude
        if attitude is None:
            self._warn_once("no-attitude-cmd", "no ATTITUDE from the autopilot yet; not commanding")
            return
        yaw = attitude.yaw
        target = self._target or (1, 1)
        time_boot_ms = int((self._clock() - self._started) * 1000.0) & 0xFFFFFFFF
        self._write(
            "set_attitude_target",
            time_boot_ms,
            target[0],
            target[1],
            ATTITUDE_TYPE_MASK,
            quaternion_ned_frd(command.roll, command.pitch, yaw),
            0.0,
            0.0,
            -command.yaw_rate,  # body z is down in FRD
            normalized_thrust(command.thrust, self.config),
        )

    def _stream_handover(self, now: float) -> None:
        """PX4 enters OFFBOARD only while setpoints stream: stream a level hover until it does.

        Sent only in offboard configuration, to PX4, while the vehicle is NOT in an
        offboard mode (PX4 ignores them then); the pipeline's commands take over
        once it is. In offboard mode nothing but the pipeline's commands is sent,
        so a stalled pipeline trips PX4's own offboard-loss failsafe.
        """
        config = self.config
        if (
            config.mode != "offboard"
            or config.autopilot != "px4"
            or not config.px4_handover_stream
            or self._target is None
            or self._mode in config.offboard_modes
            or now - self._last_handover < 1.0 / HANDOVER_RATE_HZ
        ):
            return
        self._last_handover = now
        hover_n = config.vehicle_mass_kg * config.gravity_mps2
        self._send_attitude_target(AttitudeThrustCommand(now, 0.0, 0.0, 0.0, hover_n))

    def send_landing_target(self, fix: LandmarkFix) -> None:
        """One LANDING_TARGET for a landmark fix (see the module notes for the frames).

        The body attitude comes from the fix's yaw (or the autopilot's) and
        the autopilot's roll and pitch. Without an attitude yet (or, for PX4,
        a local position) the fix is skipped.
        """
        attitude = self._attitude
        if attitude is None:
            self._warn_once("no-attitude", "no ATTITUDE from the autopilot yet; fix not sent")
            return
        yaw = fix.yaw if fix.yaw is not None else attitude.yaw
        offset_frd = pad_offset_body_frd(fix, attitude.roll, attitude.pitch, yaw)
        camera = self._inbox.camera_model
        rotation_body_camera = camera.rotation_body_camera if camera else R_BC_DOWNWARD
        angle_x, angle_y = image_angles(offset_frd, rotation_body_camera)
        if self.config.autopilot == "px4":
            if self._local_ned is None:
                self._warn_once("no-local", "no LOCAL_POSITION_NED from PX4 yet; fix not sent")
                return
            # Offset in the autopilot's own NED axes, from its full attitude.
            rotation_ned_frd = swap_frames(
                euler_to_matrix(attitude.roll, attitude.pitch, attitude.yaw)
            )
            position = self._local_ned + rotation_ned_frd @ offset_frd
            frame = mavlink.MAV_FRAME_LOCAL_NED
        else:
            position = offset_frd
            frame = mavlink.MAV_FRAME_BODY_FRD
        self._write(
            "landing_target",
            round(fix.t * 1e6),
            self.config.target_number,
            frame,
            angle_x,
            angle_y,
            float(np.linalg.norm(offset_frd)),
            0.0,
            0.0,
            float(position[0]),
            float(position[1]),
            float(position[2]),
            [1.0, 0.0, 0.0, 0.0],
            mavlink.LANDING_TARGET_TYPE_VISION_FIDUCIAL,
            1,
        )

    def emergency_stop(self) -> None:
        """Force-disarm (MAV_CMD_COMPONENT_ARM_DISARM, param2 = 21196): motors stop in flight."""
        target = self._target or (1, 1)
        self._write(
            "command_long", target[0], target[1], mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0,
            0.0, FORCE_DISARM_MAGIC, 0.0, 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
        logger.warning("emergency stop: force-disarm sent to the autopilot")

    def close(self) -> None:
        self._inbox.close()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2.0)
        self._link.close()

    # ----------------------------------------------------------- receiving
    def _write(self, message: str, *fields: Any) -> None:
        """Send one message (``heartbeat`` → ``mav.heartbeat_send``); a link error is logged."""
        try:
            with self._send_lock:
                getattr(self._link.mav, f"{message}_send")(*fields)
        except OSError as error:  # a serial port unplugged, a network down
            self._warn_once("write-error", f"MAVLink link error while sending: {error}")

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            logger.warning(text)

    def _run(self) -> None:
        while not self._inbox.closed.is_set():
            now = self._clock()
            self._stream_handover(now)
            if now - self._last_heartbeat_out >= self.config.heartbeat_period_s:
                self._last_heartbeat_out = now
                self._write(
                    "heartbeat", mavlink.MAV_TYPE_ONBOARD_CONTROLLER,
                    mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE,
                )  # fmt: skip
            try:
                message = self._link.recv_match(blocking=True, timeout=0.05)
            except OSError as error:  # a serial port unplugged, a socket closed
                self._warn_once("link-error", f"MAVLink link error: {error}")
                time.sleep(0.05)
                continue
            if message is not None:
                self._handle(message, self._clock())

    def _sensed_at(self, kind: str, vehicle_time_s: float, arrival: float) -> float:
        return self._clocks.setdefault(kind, ClockOffset()).to_host(vehicle_time_s, arrival)

    def _handle(self, message: Any, arrival: float) -> None:
        kind = message.get_type()
        if kind == "HEARTBEAT":
            if message.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            if message.autopilot == mavlink.MAV_AUTOPILOT_INVALID:
                return
            self._mode = mavutil.mode_string_v10(message)
            self._target = (message.get_srcSystem(), message.get_srcComponent())
            self._last_heartbeat_in = arrival
            self._heartbeat_seen.set()
        elif kind == "ATTITUDE":
            t = self._sensed_at(kind, message.time_boot_ms * 1e-3, arrival)
            attitude = attitude_from_mavlink(t, message.roll, message.pitch, message.yaw)
            self._attitude = attitude
            self._inbox.put(attitude)
        elif kind == "HIGHRES_IMU":
            self._highres_seen = True
            t = self._sensed_at(kind, message.time_usec * 1e-6, arrival)
            gyro = [message.xgyro, message.ygyro, message.zgyro]
            accel = [message.xacc, message.yacc, message.zacc]
            self._inbox.put(ImuSample(t, FLU_TO_FRD @ gyro, FLU_TO_FRD @ accel))
        elif kind == "SCALED_IMU" and not self._highres_seen:
            t = self._sensed_at(kind, message.time_boot_ms * 1e-3, arrival)
            gyro = np.array([message.xgyro, message.ygyro, message.zgyro]) * 1e-3  # mrad/s
            accel = np.array([message.xacc, message.yacc, message.zacc]) * (
                STANDARD_GRAVITY * 1e-3  # mG
            )
            self._inbox.put(ImuSample(t, FLU_TO_FRD @ gyro, FLU_TO_FRD @ accel))
        elif kind == "LOCAL_POSITION_NED":
            self._local_ned = np.array([message.x, message.y, message.z], dtype=float)
        elif kind == "TIMESYNC" and message.tc1 == 0:
            # PX4 asks for our time: answer with it (ns) and echo its stamp.
            self._write("timesync", int(arrival * 1e9), message.ts1)
