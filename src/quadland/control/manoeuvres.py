"""Manoeuvres (§3.3, §4.4): take-off, hover, go-to/waypoints, tracking, soft and hard land.

Each manoeuvre turns the current inputs into one attitude/thrust command and
a status (running, succeeded, failed, with a reason); the supervisor decides
what a success or a failure means. Closed-loop manoeuvres share one
:class:`~quadland.control.position.PositionController`. They never raise in
flight: without a usable estimate they fly level, slightly below hover
thrust, and let the supervisor react.

Heights are measured above the landing surface from the vehicle's resting
height (``VehicleLimits.rest_height_m``), so "height 0" means "standing on it".
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import Enum
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from quadland.control.config import (
    ControlConfig,
    SoftLandConfig,
    TouchdownConfig,
    VehicleLimits,
)
from quadland.control.position import PositionController, Setpoint
from quadland.geometry import FloatArray
from quadland.messages import AttitudeThrustCommand, ImuSample, StateEstimate


class ManoeuvreStatus(Enum):
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


@dataclass(frozen=True)
class TargetState:
    """A target moving on the ground: position (m) and velocity (m/s) in {W}, sensed at t (s)."""

    t: float
    position: FloatArray
    velocity: FloatArray


@dataclass(frozen=True)
class ControlInputs:
    """What a manoeuvre sees at one control step.

    t: now (s); dt: since the previous step (s). estimate: None when there is
    no usable state estimate. imu: the latest IMU sample, for touchdown
    detection. target: the latest estimate of a tracked ground target.
    """

    t: float
    dt: float
    estimate: StateEstimate | None
    imu: ImuSample | None = None
    target: TargetState | None = None


@dataclass(frozen=True)
class ManoeuvreStep:
    command: AttitudeThrustCommand
    status: ManoeuvreStatus = ManoeuvreStatus.RUNNING
    reason: str = ""


class Manoeuvre(Protocol):
    """One high-level capability of the vehicle.

    needs_estimate: whether it flies closed loop right now (so a poor estimate
    is a failure) or open loop (take-off ramp, thrust cut, hard land, motors off).
    """

    @property
    def needs_estimate(self) -> bool: ...

    def step(self, inputs: ControlInputs) -> ManoeuvreStep: ...


def level_command(t: float, thrust: float) -> AttitudeThrustCommand:
    """Level attitude, no yaw rate, the given thrust (N) — the open-loop manoeuvres' command."""
    return AttitudeThrustCommand(t=t, roll=0.0, pitch=0.0, yaw_rate=0.0, thrust=max(thrust, 0.0))


def height_above(position_z: float, surface_z: float, vehicle: VehicleLimits) -> float:
    """Height (m) of the vehicle above a surface at surface_z (m), zero when resting on it."""
    return position_z - surface_z - vehicle.rest_height_m


def touchdown_reason(
    imu: ImuSample | None, estimate: StateEstimate | None, height: float | None,
    config: TouchdownConfig,
) -> str | None:
    """Why the vehicle counts as landed, or None: an IMU z spike, or resting.

    imu.accel is the specific force in {B} (+g at rest); touching down adds the
    floor's deceleration on z. Resting: ``height`` (m above rest, None without
    an estimate) below the threshold while the estimate sinks slower than the
    rest speed — a height alone would cut the motors in the air.
    """
    if imu is not None and float(imu.accel[2]) > config.accel_spike_mps2:
        return (
            f"IMU z specific force {float(imu.accel[2]):.2f} m/s² above "
            f"{config.accel_spike_mps2:.2f} m/s²"
        )
    if estimate is None or height is None or height >= config.height_m:
        return None
    sink_speed = -float(estimate.velocity[2])
    if sink_speed < config.rest_speed_mps:
        return (
            f"resting: height {height:.3f} m below {config.height_m:.3f} m, "
            f"sinking at {sink_speed:.3f} m/s"
        )
    return None


def cone_radius(height: float, config: SoftLandConfig) -> float:
    """Algorithm 1's cone: R(z) = z·R_min/z_min (m), capped at r_max, never negative."""
    return float(np.clip(height * config.r_min_m / config.z_min_m, 0.0, config.r_max_m))


class MotorsOff:
    """Rest and emergency: zero thrust."""

    needs_estimate = False

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        return ManoeuvreStep(level_command(inputs.t, 0.0))


class TakeOff:
    """Open-loop thrust ramp from a fraction of hover thrust.

    Succeeds once a usable estimate puts the vehicle above ``success_height_m``;
    fails after ``timeout_s``.
    """

    needs_estimate = False

    def __init__(self, config: ControlConfig, start_t: float, surface_z: float = 0.0) -> None:
        self.config = config
        self.start_t = start_t
        self.surface_z = surface_z

    def thrust(self, t: float) -> float:
        """Ramp thrust (N) at time t (s)."""
        take_off = self.config.manoeuvres.take_off
        fraction = take_off.initial_fraction + take_off.ramp_per_s * max(t - self.start_t, 0.0)
        return self.config.vehicle.hover_thrust_n * min(fraction, take_off.max_fraction)

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        take_off = self.config.manoeuvres.take_off
        command = level_command(inputs.t, self.thrust(inputs.t))
        elapsed = inputs.t - self.start_t
        if inputs.estimate is not None:
            height = height_above(
                float(inputs.estimate.position[2]), self.surface_z, self.config.vehicle
            )
            if height > take_off.success_height_m:
                return ManoeuvreStep(
                    command,
                    ManoeuvreStatus.SUCCEEDED,
                    f"estimate available at height {height:.2f} m after {elapsed:.2f} s",
                )
        if elapsed > take_off.timeout_s:
            return ManoeuvreStep(
                command, ManoeuvreStatus.FAILED, f"not airborne after {take_off.timeout_s:.1f} s"
            )
        return ManoeuvreStep(command)


class _ClosedLoop:
    """Shared by the closed-loop manoeuvres: the controller and the blind fallback."""

    needs_estimate = True

    def __init__(self, controller: PositionController, blind_thrust_fraction: float) -> None:
        self.controller = controller
        self.blind_thrust_fraction = blind_thrust_fraction

    def blind_step(self, inputs: ControlInputs) -> ManoeuvreStep:
        """No usable estimate: fly level a little below the last thrust (sink slowly)."""
        thrust = self.blind_thrust_fraction * self.controller.last_thrust
        return ManoeuvreStep(level_command(inputs.t, thrust))

    def fly_to(
        self, inputs: ControlInputs, estimate: StateEstimate, setpoint: Setpoint
    ) -> AttitudeThrustCommand:
        """The closed-loop command toward a set-point."""
        return self.controller.command(inputs.t, inputs.dt, estimate, setpoint)


class Hover(_ClosedLoop):
    """Hold a point (m, {W}) and a yaw (rad)."""

    def __init__(
        self,
        controller: PositionController,
        blind_thrust_fraction: float,
        point: ArrayLike,
        yaw: float,
    ) -> None:
        super().__init__(controller, blind_thrust_fraction)
        self.setpoint = Setpoint(position=np.asarray(point, dtype=float).reshape(3), yaw=yaw)

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        if inputs.estimate is None:
            return self.blind_step(inputs)
        return ManoeuvreStep(self.fly_to(inputs, inputs.estimate, self.setpoint))


class GoTo(_ClosedLoop):
    """Fly through waypoints (m, {W}); the next one is taken within ``tolerance`` (m).

    Succeeds on reaching the last one (and keeps holding it).
    """

    def __init__(
        self,
        controller: PositionController,
        blind_thrust_fraction: float,
        waypoints: ArrayLike,
        yaw: float,
        tolerance: float,
    ) -> None:
        super().__init__(controller, blind_thrust_fraction)
        self.waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 3)
        self.yaw = yaw
        self.tolerance = tolerance
        self.index = 0

    @property
    def current(self) -> FloatArray:
        """The waypoint being flown to (m, {W})."""
        return self.waypoints[self.index]

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        estimate = inputs.estimate
        if estimate is None:
            return self.blind_step(inputs)
        position = np.asarray(estimate.position, dtype=float)
        arrived = np.linalg.norm(self.current - position) < self.tolerance
        last = self.index == len(self.waypoints) - 1
        if arrived and not last:
            self.index += 1
        command = self.fly_to(inputs, estimate, Setpoint(position=self.current, yaw=self.yaw))
        if arrived and last:
            return ManoeuvreStep(
                command,
                ManoeuvreStatus.SUCCEEDED,
                f"within {self.tolerance:.2f} m of the last of {len(self.waypoints)} waypoints",
            )
        return ManoeuvreStep(command)


class Track(_ClosedLoop):
    """Follow a ground target at a fixed height (m), its velocity as feed-forward.

    Fails when no target estimate newer than ``lost_after`` (s) is given.
    """

    def __init__(
        self,
        controller: PositionController,
        blind_thrust_fraction: float,
        height_z: float,
        yaw: float,
        lost_after: float,
    ) -> None:
        super().__init__(controller, blind_thrust_fraction)
        self.height_z = height_z
        self.yaw = yaw
        self.lost_after = lost_after

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        estimate, target = inputs.estimate, inputs.target
        if estimate is None:
            return self.blind_step(inputs)
        if target is None or inputs.t - target.t > self.lost_after:
            hold = Setpoint(
                position=np.array([estimate.position[0], estimate.position[1], self.height_z]),
                yaw=self.yaw,
            )
            age = "none seen" if target is None else f"last seen {inputs.t - target.t:.2f} s ago"
            return ManoeuvreStep(
                self.fly_to(inputs, estimate, hold), ManoeuvreStatus.FAILED, f"target lost ({age})"
            )
        target_position = np.asarray(target.position, dtype=float)
        target_velocity = np.asarray(target.velocity, dtype=float)
        setpoint = Setpoint(
            position=np.array([target_position[0], target_position[1], self.height_z]),
            yaw=self.yaw,
            velocity=np.array([target_velocity[0], target_velocity[1], 0.0]),
        )
        return ManoeuvreStep(self.fly_to(inputs, estimate, setpoint))


class SoftLand(_ClosedLoop):
    """Algorithm 1, descend and correct, then an open-loop thrust cut and touchdown.

    The height set-point starts at the current height and falls at
    v_desc only while the horizontal error is inside the cone R(z); outside it
    the descent pauses (counted in ``pauses``). At z ≤ z_min the thrust is cut
    to a fraction of the last closed-loop thrust, falling at a set rate (open
    loop; roll and pitch keep holding the site) until a touchdown is detected,
    which is the success.
    """

    def __init__(
        self,
        controller: PositionController,
        config: ControlConfig,
        site: ArrayLike,
        yaw: float,
    ) -> None:
        super().__init__(controller, config.manoeuvres.hard_land_thrust_fraction)
        self.config = config
        self.site = np.asarray(site, dtype=float).reshape(3)
        self.yaw = yaw
        self.height_setpoint: float | None = None
        self.descending = False
        self.pauses = 0
        self.cut_t: float | None = None
        self.cut_thrust = 0.0

    @property
    def needs_estimate(self) -> bool:  # type: ignore[override]
        """Closed loop until the thrust is cut."""
        return self.cut_t is None

    def _height(self, estimate: StateEstimate | None) -> float | None:
        if estimate is None:
            return None
        return height_above(float(estimate.position[2]), float(self.site[2]), self.config.vehicle)

    def _cut_command(self, inputs: ControlInputs) -> AttitudeThrustCommand:
        """Open-loop thrust; roll and pitch still hold the site horizontally when an
        estimate is available (level otherwise)."""
        soft_land = self.config.manoeuvres.soft_land
        assert self.cut_t is not None
        elapsed = inputs.t - self.cut_t
        fraction = max(soft_land.cut_thrust_fraction - soft_land.cut_ramp_per_s * elapsed, 0.0)
        thrust = self.cut_thrust * fraction
        if inputs.estimate is None:
            return level_command(inputs.t, thrust)
        hold = np.array([self.site[0], self.site[1], inputs.estimate.position[2]])
        attitude = self.fly_to(inputs, inputs.estimate, Setpoint(position=hold, yaw=self.yaw))
        return replace(attitude, thrust=thrust)

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        estimate = inputs.estimate
        height = self._height(estimate)
        landed = touchdown_reason(
            inputs.imu, inputs.estimate, height, self.config.manoeuvres.touchdown
        )
        if landed is not None:
            return ManoeuvreStep(level_command(inputs.t, 0.0), ManoeuvreStatus.SUCCEEDED, landed)
        if self.cut_t is not None:
            return ManoeuvreStep(self._cut_command(inputs))
        if estimate is None or height is None:
            return self.blind_step(inputs)
        soft_land = self.config.manoeuvres.soft_land
        if height <= soft_land.z_min_m:
            self.cut_t = inputs.t
            self.cut_thrust = self.controller.last_thrust
            return ManoeuvreStep(self._cut_command(inputs))
        if self.height_setpoint is None:
            self.height_setpoint = height
        horizontal_error = float(np.hypot(*(self.site[:2] - estimate.position[:2])))
        inside = horizontal_error <= cone_radius(height, soft_land)
        if inside:
            self.height_setpoint -= soft_land.descent_speed_mps * inputs.dt
        elif self.descending:
            self.pauses += 1
        self.descending = inside
        goal = self.site + np.array([0.0, 0.0, self.config.vehicle.rest_height_m])
        goal[2] += self.height_setpoint
        return ManoeuvreStep(self.fly_to(inputs, estimate, Setpoint(position=goal, yaw=self.yaw)))


class HardLand:
    """Open-loop descent at a fraction of hover thrust, level, until touchdown."""

    needs_estimate = False

    def __init__(self, config: ControlConfig, surface_z: float = 0.0) -> None:
        self.config = config
        self.surface_z = surface_z

    def step(self, inputs: ControlInputs) -> ManoeuvreStep:
        vehicle = self.config.vehicle
        height = (
            None
            if inputs.estimate is None
            else height_above(float(inputs.estimate.position[2]), self.surface_z, vehicle)
        )
        landed = touchdown_reason(
            inputs.imu, inputs.estimate, height, self.config.manoeuvres.touchdown
        )
        if landed is not None:
            return ManoeuvreStep(level_command(inputs.t, 0.0), ManoeuvreStatus.SUCCEEDED, landed)
        thrust = self.config.manoeuvres.hard_land_thrust_fraction * vehicle.hover_thrust_n
        return ManoeuvreStep(level_command(inputs.t, thrust))

