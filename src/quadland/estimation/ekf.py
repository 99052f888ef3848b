"""An extended Kalman filter fusing IMU, optical flow, landmark fixes and range (§5.3.3).

State (see :mod:`quadland.estimation.models`): position and velocity in {W}
(landmark at the origin), accelerometer bias in {B}, and the offset between
the landmark frame's yaw and the autopilot's yaw. The autopilot's attitude
is an input, not a state.

* **Prediction** runs once per IMU sample from the specific force:
  a = R_WB (f − b) − g e_z, with R_WB from the autopilot's roll and pitch
  and its yaw corrected by the offset. The interval from the previous
  sample to sample k is propagated with sample k's input.
* **Updates**: flow velocity in {B} (or v/d, whose Jacobian runs through the
  height), landmark position in {W} and yaw, downward range.
* **Noise**: each measurement's reported covariance, plus what it cannot
  show: a fix's yaw is compared with the autopilot's, whose error
  (``attitude_yaw_std``) adds to it; flow adds its slowly varying error
  (``flow_drift_std``, ``flow_drift_time_constant``) and fixes the error they
  share with the fixes before them (``fix_drift_std_per_m``) as white noise of
  the same long-run power, so that neither averages away in the filter.
* **Time**: every measurement is applied at the time it was *sensed*. A late
  one is inserted into the history of IMU intervals and the filter is
  re-propagated from there (:mod:`quadland.estimation.history`); one from
  the future waits for the IMU sample that covers it. The result equals the
  one the filter would have reached had every message arrived in time
  order; no lag is set by hand.
* **Gating**: an update whose innovation fails the χ² test
  (``gate_probability``) is rejected and counted. After
  ``reinit_after_rejections`` landmark fixes rejected in a row whose
  innovations agree with each other, the filter re-initialises position
  (and yaw) on the newest of them: the landmark really moved, or the
  filter was wrong.
* **Initialisation** from the first landmark fix. Before it the position is
  unknown (``unknown_position_std``); flow still updates the velocity when
  it is metric, or when a range sensor makes the height known, and the
  estimate is reported invalid.

Inputs with NaN or infinite values are refused with
:class:`EstimationInputError` before anything changes. Inside a flight loop
use :meth:`Ekf.try_predict` and :meth:`Ekf.try_update`, which log and count
refused inputs instead of raising.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from scipy.stats import chi2

from quadland.errors import InputDataError
from quadland.estimation.config import EkfConfig
from quadland.estimation.history import StateHistory
from quadland.estimation.models import (
    BIAS,
    POSITION,
    STATE_DIM,
    VELOCITY,
    YAW_OFFSET,
    body_velocity_model,
    landmark_model,
    range_model,
    rotation_zyx,
    rotation_zyx_into,
    velocity_over_height_model,
)
from quadland.geometry import FloatArray, Vector3, wrap_angle
from quadland.messages import (
    Attitude,
    FlowVelocity,
    ImuSample,
    LandmarkFix,
    RangeSample,
    StateEstimate,
)

logger = logging.getLogger(__name__)

Measurement = LandmarkFix | FlowVelocity | RangeSample
MeasurementKind = Literal["landmark", "flow", "range"]
#: queued: sensed after the newest IMU sample, waits for it; stale: older than
#: the history, dropped; skipped: not usable now (v/d with the height unknown,
#: range out of range or too tilted).
MeasurementStatus = Literal[
    "queued", "accepted", "rejected", "initialised", "reinitialised", "skipped", "stale"
]

_PRIOR_HEIGHT = 1.0
#: Shortest interval counted between two correlated measurements, s (guards a burst).
_MIN_INTERVAL = 1e-3
#: Gain entries of the height (state 2) from the body x, y rows of v/d flow.
_HORIZONTAL_FLOW_ON_HEIGHT = (2, slice(0, 2))


class EstimationInputError(InputDataError):
    """An input of the filter (IMU sample, attitude, measurement) cannot be used as given."""


@dataclass(slots=True)
class MeasurementRecord:
    """A measurement as the filter holds it; read ``status`` after :meth:`Ekf.update`.

    value: the measured vector (landmark: x, y, z in m [, yaw in rad]; flow:
    velocity in {B}, m/s, or v/d, 1/s; range: m); noise: its covariance.
    ``status`` is the latest decision: a replay after a later-arriving, older
    measurement re-evaluates it, as if every message had come in time order.
    ``mahalanobis_squared`` is the innovation's χ² value.
    """

    kind: MeasurementKind
    t: float
    value: FloatArray
    noise: FloatArray
    message: Measurement
    status: MeasurementStatus = "queued"
    mahalanobis_squared: float = math.nan


class _Rejection(NamedTuple):
    """A rejected landmark fix, remembered to test whether a run of them agrees."""

    t: float
    innovation: FloatArray
    noise: FloatArray
    velocity_covariance: FloatArray


class _Flags(NamedTuple):
    """The filter's small bookkeeping, snapshotted with each posterior for replays."""

    initialised: bool
    newest_measurement: float
    rejections: tuple[_Rejection, ...]
    #: Sensing times of the previous flow measurement and landmark fix applied, s.
    previous_flow: float = -math.inf
    previous_fix: float = -math.inf


@dataclass(frozen=True)
class EstimateQuality:
    """The verdict on an estimate, with the reasons (thresholds: :class:`QualityConfig`).

    measurement_age: time since the newest accepted aiding measurement was
    sensed, s (inf before any).
    """

    valid: bool
    initialised: bool
    position_variance_ok: bool
    height_ok: bool
    fresh: bool
    measurement_age: float


class Ekf:
    """The filter; feed it with :meth:`predict` (IMU rate) and :meth:`update` (any order)."""

    def __init__(self, config: EkfConfig | None = None) -> None:
        self.config = config or EkfConfig()
        cfg = self.config
        self._gates = {dof: float(chi2.ppf(cfg.gate_probability, dof)) for dof in range(1, 7)}
        self._lever = np.array(cfg.camera_translation_body, dtype=float)
        self._x = np.zeros(STATE_DIM)
        self._x[2] = _PRIOR_HEIGHT
        variances = np.empty(STATE_DIM)
        variances[POSITION] = cfg.unknown_position_std**2
        variances[VELOCITY] = cfg.initial_velocity_std**2
        variances[BIAS] = cfg.initial_accel_bias_std**2
        variances[YAW_OFFSET] = cfg.initial_yaw_offset_std**2
        self._P = np.diag(variances)
        self._flags = _Flags(initialised=False, newest_measurement=-math.inf, rejections=())
        self._t = math.nan
        self._history: StateHistory[MeasurementRecord, _Flags] = StateHistory(
            cfg.history_samples, STATE_DIM
        )
        self._pending: list[MeasurementRecord] = []
        self._counts: Counter[str] = Counter()
        # Preallocated work arrays of the prediction.
        self._F = np.eye(STATE_DIM)
        self._Q = np.zeros((STATE_DIM, STATE_DIM))
        self._q_dt = math.nan
        self._work = np.empty((STATE_DIM, STATE_DIM))
        self._input_attitude = (0.0, 0.0, 0.0)

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Time of the current estimate (the newest IMU sample), s; NaN before any."""
        return self._t

    @property
    def initialised(self) -> bool:
        return self._flags.initialised

    @property
    def state(self) -> FloatArray:
        """A copy of the state vector (see :mod:`quadland.estimation.models`)."""
        return self._x.copy()

    @property
    def covariance(self) -> FloatArray:
        """A copy of the 10×10 state covariance."""
        return self._P.copy()

    @property
    def counts(self) -> dict[str, int]:
        """How many measurements hold each decision, as ``"<kind>.<status>"``, and
        ``"refused"`` for inputs the try_* methods turned down."""
        return {key: count for key, count in self._counts.items() if count}

    def quality(self) -> EstimateQuality:
        """Whether the supervisor may trust the current estimate, and why not."""
        thresholds = self.config.quality
        variances = np.diag(self._P)[POSITION]
        age = self._t - self._flags.newest_measurement if self._flags.initialised else math.inf
        position_ok = bool(np.all(variances < thresholds.max_position_variance))
        height_ok = bool(self._x[2] - thresholds.min_height_sigmas * math.sqrt(variances[2]) > 0)
        fresh = bool(age <= thresholds.max_measurement_age)
        initialised = self._flags.initialised
        return EstimateQuality(
            valid=initialised and position_ok and height_ok and fresh,
            initialised=initialised,
            position_variance_ok=position_ok,
            height_ok=height_ok,
            fresh=fresh,
            measurement_age=float(age),
        )

    def estimate(self) -> StateEstimate:
        """The current estimate: p, v in {W}, the attitude with yaw in {W}, 6×6 covariance."""
        roll, pitch, yaw = self._input_attitude
        attitude = Attitude(
            t=self._t,
            roll=roll,
            pitch=pitch,
            yaw=float(wrap_angle(yaw + self._x[YAW_OFFSET])),
        )
        return StateEstimate(
            t=self._t,
            position=self._x[POSITION].copy(),
            velocity=self._x[VELOCITY].copy(),
            attitude=attitude,
            covariance=self._P[:6, :6].copy(),
            valid=self.quality().valid,
        )

    # ----------------------------------------------------------------- inputs
    def predict(self, imu: ImuSample, attitude: Attitude) -> None:
        """Propagate to ``imu.t`` with this sample's specific force and the autopilot attitude.

        Raises :class:`EstimationInputError` for non-finite values or a time
        not after the previous sample's; the state is then unchanged.
        """
        t, accel, attitude_input = _checked_imu(imu, attitude, self._t)
        history = self._history
        first = history.count == 0
        if first:
            history.set_base(t, self._x, self._P, self._flags)
        index = history.append(t, accel, attitude_input)
        due = bisect.bisect_right(self._pending, t, key=_record_time)
        for record in self._pending[:due]:
            if first and record.t < t:
                self._decide(record, "stale")
            else:
                history.measurements[index % history.capacity].append(record)
        del self._pending[:due]
        self._run_interval(index)
        self._t = t
        self._input_attitude = attitude_input

    def update(self, measurement: Measurement) -> MeasurementRecord:
        """Apply a measurement at the time it was sensed; returns its record.

        Raises :class:`EstimationInputError` for a malformed measurement
        (non-finite values, wrong shapes, a covariance that is not positive
        definite); the state is then unchanged.
        """
        record = _make_record(measurement, self.config)
        if self._history.count == 0 or record.t > self._t:
            bisect.insort_right(self._pending, record, key=_record_time)
            return record
        index = self._history.find_interval(record.t)
        if index is None:
            logger.debug(
                "%s sensed at %.3f s is older than the history; dropped", record.kind, record.t
            )
            self._decide(record, "stale")
            return record
        slot_records = self._history.measurements[index % self._history.capacity]
        bisect.insort_right(slot_records, record, key=_record_time)
        self._replay(index)
        return record

    def try_predict(self, imu: ImuSample, attitude: Attitude) -> bool:
        """:meth:`predict` that logs and counts a refused input instead of raising."""
        try:
            self.predict(imu, attitude)
        except EstimationInputError as error:
            self._refuse(error)
            return False
        return True

    def try_update(self, measurement: Measurement) -> MeasurementRecord | None:
        """:meth:`update` that logs and counts a refused measurement (returns None)."""
        try:
            return self.update(measurement)
        except EstimationInputError as error:
            self._refuse(error)
            return None

    def _refuse(self, error: EstimationInputError) -> None:
        self._counts["refused"] += 1
        logger.warning("EKF input refused: %s", error)

    # ------------------------------------------------------------- time line
    def _replay(self, index: int) -> None:
        """Re-run intervals ``index`` … newest from the posterior before ``index``."""
        state, covariance, flags = self._history.restore_before(index)
        np.copyto(self._x, state)
        np.copyto(self._P, covariance)
        assert flags is not None
        self._flags = flags
        for k in range(index, self._history.count):
            self._run_interval(k)

    def _run_interval(self, index: int) -> None:
        """Propagate interval ``index`` from the live state, applying its measurements in order."""
        history = self._history
        slot = index % history.capacity
        accel = history.accel[slot]
        roll, pitch, yaw = history.attitude[slot]
        t = history.start_time(index)
        for record in history.measurements[slot]:
            if record.t > t:
                self._propagate(record.t - t, accel, roll, pitch, yaw)
                t = record.t
            self._apply(record, roll, pitch, yaw)
        end = history.end_time(index)
        if end > t:
            self._propagate(end - t, accel, roll, pitch, yaw)
        history.store(index, self._x, self._P, self._flags)

    # ------------------------------------------------------------- prediction
    def _propagate(self, dt: float, accel: Vector3, roll: float, pitch: float, yaw: float) -> None:
        """Propagate x and P by dt, s, with the specific force ``accel`` in {B}, m/s², and
        the autopilot attitude, rad (constant over dt).

        The 3-vector arithmetic runs on Python floats (numpy's per-call overhead
        exceeds the work at this size); F is identity but for the entries set here.
        """
        x, P, F = self._x, self._P, self._F
        px, py, pz, vx, vy, vz, bx, by, bz, yaw_offset = x.tolist()
        rotation = rotation_zyx(roll, pitch, yaw + yaw_offset)
        fx, fy, fz = accel[0] - bx, accel[1] - by, accel[2] - bz
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rotation
        wx = r00 * fx + r01 * fy + r02 * fz
        wy = r10 * fx + r11 * fy + r12 * fz
        wz = r20 * fx + r21 * fy + r22 * fz
        az = wz - self.config.gravity
        h = 0.5 * dt * dt
        x[:6] = (
            px + (vx * dt + wx * h),
            py + (vy * dt + wy * h),
            pz + (vz * dt + az * h),
            vx + wx * dt,
            vy + wy * dt,
            vz + az * dt,
        )
        F[0, 3] = F[1, 4] = F[2, 5] = dt
        F[0, 6], F[0, 7], F[0, 8], F[0, 9] = -h * r00, -h * r01, -h * r02, -h * wy
        F[1, 6], F[1, 7], F[1, 8], F[1, 9] = -h * r10, -h * r11, -h * r12, h * wx
        F[2, 6], F[2, 7], F[2, 8] = -h * r20, -h * r21, -h * r22
        F[3, 6], F[3, 7], F[3, 8], F[3, 9] = -dt * r00, -dt * r01, -dt * r02, -dt * wy
        F[4, 6], F[4, 7], F[4, 8], F[4, 9] = -dt * r10, -dt * r11, -dt * r12, dt * wx
        F[5, 6], F[5, 7], F[5, 8] = -dt * r20, -dt * r21, -dt * r22
        if dt != self._q_dt:
            self._set_process_noise(dt)
        np.dot(F, P, out=self._work)
        np.dot(self._work, F.T, out=P)
        np.add(P, self._Q, out=P)

    def _set_process_noise(self, dt: float) -> None:
        """Q of white specific-force noise (exact for constant R), bias and yaw random walks."""
        cfg, Q = self.config, self._Q
        q_accel = cfg.accel_noise_density**2
        Q[0, 0] = Q[1, 1] = Q[2, 2] = q_accel * dt**3 / 3.0
        Q[0, 3] = Q[1, 4] = Q[2, 5] = Q[3, 0] = Q[4, 1] = Q[5, 2] = q_accel * dt**2 / 2.0
        Q[3, 3] = Q[4, 4] = Q[5, 5] = q_accel * dt
        Q[6, 6] = Q[7, 7] = Q[8, 8] = cfg.accel_bias_random_walk**2 * dt
        Q[YAW_OFFSET, YAW_OFFSET] = cfg.yaw_offset_random_walk**2 * dt
        self._q_dt = dt

    # ---------------------------------------------------------------- updates
    def _apply(self, record: MeasurementRecord, roll: float, pitch: float, yaw: float) -> None:
        rotation = rotation_zyx_into(np.empty((3, 3)), roll, pitch, yaw + self._x[YAW_OFFSET])
        if record.kind == "landmark":
            self._apply_landmark(record, rotation, roll, pitch, yaw)
            return
        frozen_gain = None
        noise = record.noise
        if record.kind == "flow":
            message = record.message
            assert isinstance(message, FlowVelocity)
            if message.velocity is not None:
                predicted, jacobian = body_velocity_model(self._x, rotation)
            elif self._height_known():
                predicted, jacobian = velocity_over_height_model(self._x, rotation)
                if not self.config.flow_corrects_height:
                    frozen_gain = _HORIZONTAL_FLOW_ON_HEIGHT
            else:
                self._decide(record, "skipped")
                return
            noise = noise + self._flow_drift(record.t, message.velocity is not None)
            self._flags = self._flags._replace(previous_flow=record.t)
        else:
            if (
                not math.isfinite(record.value[0])
                or rotation[2, 2] < self.config.min_range_cos_tilt
            ):
                self._decide(record, "skipped")
                return
            predicted, jacobian = range_model(self._x, rotation)
        accepted = self._kalman_update(
            record, record.value - predicted, jacobian, frozen_gain, noise
        )
        self._decide(record, "accepted" if accepted else "rejected")

    def _flow_drift(self, t: float, metric: bool) -> FloatArray:
        """Noise (3×3) for the flow's slowly varying error, for a flow sensed at t, s:
        σ² times :func:`_white_equivalent` of Δt since the previous flow applied.
        A velocity (``metric``, not v/d) scales it by the height².
        """
        cfg = self.config
        factor = _white_equivalent(cfg.flow_drift_time_constant, t - self._flags.previous_flow)
        scale = max(float(self._x[2]), cfg.min_flow_height) ** 2 if metric else 1.0
        return np.diag(np.square(cfg.flow_drift_std) * (factor * scale))

    def _fix_drift(self, t: float, dof: int) -> FloatArray:
        """Noise (dof × dof) for what a fix sensed at t, s, shares with the previous ones:
        h·σ (``fix_drift_std_per_m``) correlated over ``fix_drift_time_constant``. The
        fix's own covariance counts it once, as if white; the rest of its
        white-equivalent power (:func:`_white_equivalent`) is added on x, y and z.
        """
        cfg = self.config
        factor = _white_equivalent(cfg.fix_drift_time_constant, t - self._flags.previous_fix)
        height = max(float(self._x[2]), 0.0)
        noise = np.zeros((dof, dof))
        noise[:3, :3] = np.diag(np.square(np.multiply(cfg.fix_drift_std_per_m, height)))
        return noise * max(factor - 1.0, 0.0)

    def _height_known(self) -> bool:
        height, variance = self._x[2], self._P[2, 2]
        cfg = self.config
        return bool(
            height > cfg.min_flow_height
            and math.sqrt(variance) < cfg.max_flow_height_relative_std * height
        )

    def _apply_landmark(
        self,
        record: MeasurementRecord,
        rotation: FloatArray,
        roll: float,
        pitch: float,
        autopilot_yaw: float,
    ) -> None:
        drift = self._fix_drift(record.t, record.value.shape[0])
        self._flags = self._flags._replace(previous_fix=record.t)
        if not self._flags.initialised:
            self._reset_on_fix(record, roll, pitch, autopilot_yaw)
            self._decide(record, "initialised")
            return
        with_yaw = record.value.shape[0] == 4
        predicted, jacobian = landmark_model(
            self._x, rotation, autopilot_yaw, self._lever, with_yaw
        )
        innovation = record.value - predicted
        if with_yaw:
            innovation[3] = wrap_angle(innovation[3])
        if self._kalman_update(record, innovation, jacobian, noise=record.noise + drift):
            self._flags = self._flags._replace(rejections=())
            self._decide(record, "accepted")
            return
        rejection = _Rejection(
            record.t, innovation, record.noise, self._P[VELOCITY, VELOCITY].copy()
        )
        run = (*self._flags.rejections, rejection)[-self.config.reinit_after_rejections :]
        self._flags = self._flags._replace(rejections=run)
        if len(run) == self.config.reinit_after_rejections and self._consistent(run):
            logger.info("%d consistent landmark fixes rejected in a row: re-initialising", len(run))
            self._reset_on_fix(record, roll, pitch, autopilot_yaw)
            self._decide(record, "reinitialised")
        else:
            self._decide(record, "rejected")

    def _consistent(self, run: tuple[_Rejection, ...]) -> bool:
        """Whether each rejected fix's innovation agrees with the newest one's.

        The difference of two innovations is tested against both fixes' noise
        plus the drift the velocity uncertainty allows between them.
        """
        newest = run[-1]
        for earlier in run[:-1]:
            dof = min(earlier.innovation.shape[0], newest.innovation.shape[0])
            difference = newest.innovation[:dof] - earlier.innovation[:dof]
            if dof == 4:
                difference[3] = wrap_angle(difference[3])
            covariance = newest.noise[:dof, :dof] + earlier.noise[:dof, :dof]
            covariance[:3, :3] += newest.velocity_covariance * (newest.t - earlier.t) ** 2
            if not difference @ np.linalg.solve(covariance, difference) <= self._gates[dof]:
                return False
        return True

    def _reset_on_fix(
        self, record: MeasurementRecord, roll: float, pitch: float, autopilot_yaw: float
    ) -> None:
        """Set position (and yaw) to a fix, with the fix's covariance and no correlations."""
        x, P = self._x, self._P
        if record.value.shape[0] == 4:
            x[YAW_OFFSET] = wrap_angle(record.value[3] - autopilot_yaw)
            P[YAW_OFFSET, :] = 0.0
            P[:, YAW_OFFSET] = 0.0
            P[YAW_OFFSET, YAW_OFFSET] = record.noise[3, 3]
        rotation = rotation_zyx_into(np.empty((3, 3)), roll, pitch, autopilot_yaw + x[YAW_OFFSET])
        x[POSITION] = record.value[:3] - rotation @ self._lever
        P[POSITION, :] = 0.0
        P[:, POSITION] = 0.0
        P[POSITION, POSITION] = record.noise[:3, :3]
        newest = max(self._flags.newest_measurement, record.t)
        self._flags = self._flags._replace(
            initialised=True, newest_measurement=newest, rejections=()
        )

    def _kalman_update(
        self,
        record: MeasurementRecord,
        innovation: FloatArray,
        jacobian: FloatArray,
        frozen_gain: tuple[int, slice] | None = None,
        noise: FloatArray | None = None,
    ) -> bool:
        """Gate the innovation (χ²) and, if it passes, update with the Joseph form.

        ``noise``: the measurement noise to use, if not the record's own.

        ``frozen_gain`` (state index, measurement rows): those rows must not
        correct that state (Schmidt–Kalman "consider"): its uncertainty still
        enters the innovation covariance, its gain there is zero, and the
        Joseph form keeps the covariance right for the gain used.
        """
        noise = record.noise if noise is None else noise
        P = self._P
        PHt = P @ jacobian.T
        S = jacobian @ PHt + noise
        S_inv = np.linalg.inv(S)
        distance2 = float(innovation @ S_inv @ innovation)
        record.mahalanobis_squared = distance2
        if not distance2 <= self._gates[innovation.shape[0]]:
            return False
        gain = PHt @ S_inv
        if frozen_gain is not None:
            gain[frozen_gain] = 0.0
        self._x += gain @ innovation
        self._x[YAW_OFFSET] = wrap_angle(self._x[YAW_OFFSET])
        i_kh = np.eye(STATE_DIM) - gain @ jacobian
        updated = i_kh @ P @ i_kh.T + gain @ noise @ gain.T
        np.add(updated, updated.T, out=P)
        P *= 0.5
        self._flags = self._flags._replace(
            newest_measurement=max(self._flags.newest_measurement, record.t)
        )
        return True

    def _decide(self, record: MeasurementRecord, status: MeasurementStatus) -> None:
        """Set a record's status and keep the counters a tally of the latest decisions."""
        if record.status != "queued":
            self._counts[f"{record.kind}.{record.status}"] -= 1
        record.status = status
        self._counts[f"{record.kind}.{status}"] += 1


# --------------------------------------------------------------- validation
def _record_time(record: MeasurementRecord) -> float:
    return record.t


def _checked_time(t: float, what: str) -> float:
    if not math.isfinite(t):
        raise EstimationInputError(f"{what}: time {t} is not finite; give the sensing time in s")
    return float(t)


def _checked_array(value: object, shape: tuple[int, ...], what: str) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.shape != shape:
        raise EstimationInputError(f"{what}: expected shape {shape}, got {array.shape}")
    if not all(map(math.isfinite, array.ravel().tolist())):
        raise EstimationInputError(f"{what}: contains NaN or inf; the input was refused")
    return array


def _checked_covariance(value: object, size: int, what: str) -> FloatArray:
    covariance = _checked_array(value, (size, size), what)
    if not np.allclose(covariance, covariance.T, rtol=1e-6, atol=1e-12):
        raise EstimationInputError(f"{what}: covariance is not symmetric")
    try:
        np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        raise EstimationInputError(f"{what}: covariance is not positive definite") from None
    return covariance


def _checked_imu(
    imu: ImuSample, attitude: Attitude, previous_t: float
) -> tuple[float, Vector3, Vector3]:
    """(t, s; specific force in {B}, m/s²; roll, pitch, yaw, rad) of a usable IMU input."""
    t = _checked_time(imu.t, "IMU sample")
    if t <= previous_t:
        raise EstimationInputError(
            f"IMU sample at t={t:.6f} s is not after the previous one ({previous_t:.6f} s); "
            "feed IMU samples in time order"
        )
    accel = _checked_array(imu.accel, (3,), f"IMU sample at t={t:.6f} s: accel")
    angles = (float(attitude.roll), float(attitude.pitch), float(attitude.yaw))
    if not all(map(math.isfinite, angles)):
        raise EstimationInputError(
            f"attitude at t={attitude.t} s: roll/pitch/yaw {angles} not finite; input refused"
        )
    ax, ay, az = accel.tolist()
    return t, (ax, ay, az), angles


def _white_equivalent(time_constant: float, interval: float) -> float:
    """(1 + ρ)/(1 − ρ), ρ = exp(−Δt/τ): the factor on σ² that gives white noise, sampled
    Δt apart, the long-run power of a first-order error (σ, correlation time τ) sampled
    alike. About 2τ/Δt for close samples, 1 for independent ones (Δt ≫ τ, or none
    before: Δt = ∞); Δt is at least _MIN_INTERVAL."""
    correlation = math.exp(-max(interval, _MIN_INTERVAL) / time_constant)
    return (1.0 + correlation) / (1.0 - correlation)


def _make_record(measurement: Measurement, config: EkfConfig) -> MeasurementRecord:
    """Validate a measurement and turn it into a record (value and noise arrays).

    The noise is the reported covariance times the configured scale.
    """
    if isinstance(measurement, LandmarkFix):
        what = f"landmark fix at t={measurement.t} s"
        t = _checked_time(measurement.t, what)
        position = _checked_array(measurement.position, (3,), f"{what}: position")
        covariance = _checked_array(measurement.covariance, (4, 4), f"{what}: covariance")
        if measurement.of not in ("body", "camera"):
            raise EstimationInputError(f"{what}: 'of' is {measurement.of!r}; use body or camera")
        if measurement.yaw is None:
            noise = _checked_covariance(covariance[:3, :3], 3, what)
            return MeasurementRecord(
                "landmark", t, position, noise * config.landmark_covariance_scale, measurement
            )
        if not math.isfinite(measurement.yaw):
            raise EstimationInputError(f"{what}: yaw is not finite; the fix was refused")
        value = np.append(position, measurement.yaw)
        noise = _checked_covariance(covariance, 4, what) * config.landmark_covariance_scale
        noise[3, 3] += config.attitude_yaw_std**2
        return MeasurementRecord("landmark", t, value, noise, measurement)
    if isinstance(measurement, FlowVelocity):
        what = f"flow velocity at t={measurement.t} s"
        t = _checked_time(measurement.t, what)
        observed = (
            measurement.velocity
            if measurement.velocity is not None
            else measurement.velocity_over_height
        )
        value = _checked_array(observed, (3,), what)
        noise = _checked_covariance(measurement.covariance, 3, what) * config.flow_covariance_scale
        return MeasurementRecord("flow", t, value, noise, measurement)
    if isinstance(measurement, RangeSample):
        what = f"range sample at t={measurement.t} s"
        t = _checked_time(measurement.t, what)
        distance = float(measurement.distance)
        if not (math.isnan(distance) or (math.isfinite(distance) and distance > 0.0)):
            raise EstimationInputError(
                f"{what}: distance {distance} m must be positive (NaN means out of range)"
            )
        return MeasurementRecord(
            "range", t, np.array([distance]), np.array([[config.range_std**2]]), measurement
        )
    raise EstimationInputError(
        f"the EKF takes LandmarkFix, FlowVelocity or RangeSample, not {type(measurement).__name__}"
    )
