"""Configuration of the EKF (§5.3.3): noise model, gating, history and quality thresholds.

Defaults suit a Crazyflie-class vehicle whose IMU is shaken by its propellers
and whose autopilot attitude is good to a fraction of a degree; adapt them in
YAML (:func:`quadland.config.load_yaml_model`), not in code.
"""

from __future__ import annotations

from pydantic import Field

from quadland.config import StrictModel


class QualityConfig(StrictModel):
    """When the supervisor may trust the estimate (thesis code: variances < 1, z − σz > 0, 0.1 s).

    The estimate is valid when the filter has been initialised from a
    landmark fix, each position variance is below ``max_position_variance``,
    ``z − min_height_sigmas·σz > 0`` and the newest accepted aiding
    measurement (flow, landmark or range) was sensed at most
    ``max_measurement_age`` before the estimate's time.
    """

    max_position_variance: float = Field(1.0, gt=0.0, description="m²")
    min_height_sigmas: float = Field(1.0, ge=0.0, description="σ multiples of margin above 0")
    max_measurement_age: float = Field(0.1, gt=0.0, description="s")


class EkfConfig(StrictModel):
    """Noise model and behaviour of :class:`quadland.estimation.ekf.Ekf`.

    Process noise is given as continuous-time densities: ``accel_noise_density``
    is the white noise on the specific force (m/s²/√Hz; covers sensor noise,
    vibration and autopilot attitude error), ``accel_bias_random_walk`` the
    drift of the body-frame accelerometer bias (m/s³/√Hz) and
    ``yaw_offset_random_walk`` the drift of the autopilot's yaw against the
    landmark frame (rad/√s).
    """

    gravity: float = Field(9.81, gt=0.0, description="m/s²")
    accel_noise_density: float = Field(0.05, gt=0.0, description="m/s²/√Hz")
    accel_bias_random_walk: float = Field(1e-3, ge=0.0, description="m/s³/√Hz")
    yaw_offset_random_walk: float = Field(1e-3, ge=0.0, description="rad/√s")

    unknown_position_std: float = Field(
        10.0, gt=0.0, description="prior σ of each position axis before the first fix, m"
    )
    initial_velocity_std: float = Field(0.5, gt=0.0, description="m/s")
    initial_accel_bias_std: float = Field(0.2, ge=0.0, description="m/s²")
    initial_yaw_offset_std: float = Field(
        0.3, ge=0.0, description="prior σ of landmark yaw − autopilot yaw, rad"
    )

    gate_probability: float = Field(
        0.999, gt=0.0, lt=1.0, description="χ² gate: probability an in-distribution value passes"
    )
    reinit_after_rejections: int = Field(
        5, ge=2, description="consecutive, mutually consistent rejected fixes that re-initialise"
    )
    history_samples: int = Field(
        512, ge=2, description="IMU samples of history kept for late measurements"
    )
    camera_translation_body: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="camera optical center in {B}, m (fixes 'of' camera)"
    )
    min_flow_height: float = Field(
        0.05, gt=0.0, description="v/d flow is used only above this estimated height, m"
    )
    max_flow_height_relative_std: float = Field(
        0.5, gt=0.0, description="v/d flow is used only while σz/z is below this"
    )
    landmark_covariance_scale: float = Field(
        1.0, gt=0.0, description="factor on the covariance a landmark fix reports"
    )
    flow_covariance_scale: float = Field(
        1.0, gt=0.0, description="factor on the covariance a flow measurement reports"
    )
    flow_drift_std: tuple[float, float, float] = Field(
        (1e-4, 1e-4, 3e-4),
        description="σ of the flow's slowly varying error per body axis (v/d, 1/s), which "
        "its per-frame covariance cannot show; measured on the simulator's renders at "
        "0.3 m/s. Counted as the white noise of the same long-run power: σ²(1 + ρ)/(1 − ρ), "
        "ρ = exp(−Δt/τ), for measurements Δt apart (≈ 2σ²τ/Δt)",
    )
    flow_drift_time_constant: float = Field(
        3.0, gt=0.0, description="correlation time of that error, s"
    )
    fix_drift_std_per_m: tuple[float, float, float] = Field(
        (0.002, 0.002, 0.001),
        description="σ per metre of height of the part of a fix's (x, y, z) error that "
        "persists across fixes: on x, y the autopilot's tilt error an IMU-aided fix "
        "inherits (rad), on z the marker's apparent scale (blur, exposure). A fix's own "
        "covariance counts it once, as if white",
    )
    fix_drift_time_constant: float = Field(
        0.3, gt=0.0, description="correlation time of that error, s"
    )
    attitude_yaw_std: float = Field(
        0.005,
        ge=0.0,
        description="σ of the autopilot yaw's short-term error, rad: a fix's yaw is "
        "compared with it (plus the estimated offset), so it adds to the fix's own",
    )
    range_std: float = Field(0.02, gt=0.0, description="σ of one range reading, m")
    flow_corrects_height: bool = Field(
        False,
        description="let the horizontal rows of v/d flow correct the height (scale seen "
        "through the IMU's accelerations). Off, those rows only count the height's "
        "uncertainty (Schmidt 'consider'): the EKF's linearisation over-trusts that weak "
        "information and drifts overconfidently. The vertical row always corrects it.",
    )
    min_range_cos_tilt: float = Field(
        0.5, gt=0.0, le=1.0, description="range readings at larger tilts are ignored"
    )
    quality: QualityConfig = QualityConfig()
