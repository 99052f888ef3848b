"""IMU, attitude output and range sensor: error statistics and geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadland.config import model_from_data
from quadland.errors import ConfigError
from quadland.geometry import euler_to_matrix
from quadland.messages import AttitudeThrustCommand, GroundTruth
from quadland.sim.dynamics import GRAVITY, Quadrotor
from quadland.sim.imu import Imu, ImuConfig, RangeSensorConfig

#: An IMU without any error.
PERFECT = ImuConfig(
    gyro_noise_density=0.0,
    accel_noise_density=0.0,
    gyro_bias_random_walk=0.0,
    accel_bias_random_walk=0.0,
    roll_pitch_noise_std=0.0,
    yaw_noise_std=0.0,
)


def truth_at(
    position=(0.0, 0.0, 1.0), rotation=None, angular_velocity=(0.0, 0.0, 0.0), t: float = 0.0
) -> GroundTruth:
    return GroundTruth(
        t=t,
        position=np.array(position, dtype=float),
        velocity=np.zeros(3),
        acceleration=np.zeros(3),
        rotation=np.eye(3) if rotation is None else rotation,
        angular_velocity=np.array(angular_velocity, dtype=float),
    )


def readings(imu: Imu, count: int, truth: GroundTruth, specific_force) -> np.ndarray:
    """count × 6 array of (gyro, accel) readings of a constant truth at the IMU rate."""
    period = imu.config.period
    rows = []
    for k in range(count):
        sample = imu.sample(truth, np.asarray(specific_force, dtype=float), k * period)
        rows.append([*sample.gyro, *sample.accel])
    return np.array(rows)


def test_a_perfect_imu_reads_the_truth() -> None:
    imu = Imu(PERFECT, np.random.default_rng(0))
    truth = truth_at(angular_velocity=(0.1, -0.2, 0.3))
    sample = imu.sample(truth, np.array([0.5, -0.4, 9.0]), 1.25)
    assert sample.t == 1.25
    np.testing.assert_array_equal(sample.gyro, [0.1, -0.2, 0.3])
    np.testing.assert_array_equal(sample.accel, [0.5, -0.4, 9.0])


def test_resting_on_the_ground_the_accelerometer_reads_plus_g_on_z() -> None:
    vehicle = Quadrotor(position=(0.0, 0.0, 0.0))
    imu = Imu(PERFECT, np.random.default_rng(0))
    for _ in range(500):
        vehicle.step(AttitudeThrustCommand(0.0, 0.0, 0.0, 0.0, 0.0), 0.002)
        sample = imu.sample(vehicle.ground_truth(), vehicle.specific_force_body(), vehicle.t)
        np.testing.assert_allclose(sample.accel, [0.0, 0.0, GRAVITY], atol=1e-9)
        np.testing.assert_allclose(sample.gyro, 0.0, atol=1e-12)


def test_white_noise_std_matches_density_times_sqrt_rate() -> None:
    config = ImuConfig(
        rate_hz=400.0,
        gyro_noise_density=2e-4,
        accel_noise_density=3e-3,
        gyro_bias_random_walk=0.0,
        accel_bias_random_walk=0.0,
        gyro_initial_bias=(0.01, -0.02, 0.0),
        accel_initial_bias=(0.0, 0.1, -0.05),
    )
    imu = Imu(config, np.random.default_rng(1))
    data = readings(imu, 20000, truth_at(), [0.0, 0.0, GRAVITY])
    gyro_std = 2e-4 * math.sqrt(400.0)
    accel_std = 3e-3 * math.sqrt(400.0)
    np.testing.assert_allclose(data[:, :3].std(axis=0), gyro_std, rtol=0.03)
    np.testing.assert_allclose(data[:, 3:].std(axis=0), accel_std, rtol=0.03)
    # Means: truth + initial bias, within 4 standard errors.
    np.testing.assert_allclose(
        data[:, :3].mean(axis=0), [0.01, -0.02, 0.0], atol=4 * gyro_std / 141
    )
    np.testing.assert_allclose(
        data[:, 3:].mean(axis=0), [0.0, 0.1, GRAVITY - 0.05], atol=4 * accel_std / 141
    )
    # White: consecutive readings uncorrelated.
    centred = data[:, 0] - data[:, 0].mean()
    assert abs(np.corrcoef(centred[:-1], centred[1:])[0, 1]) < 0.03


def test_bias_random_walk_spreads_as_sqrt_time() -> None:
    walk = 3e-3
    config = ImuConfig(
        gyro_noise_density=0.0,
        accel_noise_density=0.0,
        gyro_bias_random_walk=walk,
        accel_bias_random_walk=2 * walk,
    )
    checkpoints = [100, 400, 1600]  # samples: 0.2, 0.8, 3.2 s at 500 Hz
    biases = []
    for seed in range(200):
        data = readings(Imu(config, np.random.default_rng(seed)), 1600, truth_at(), [0, 0, 0])
        biases.append(data[[c - 1 for c in checkpoints]])
    biases = np.array(biases)  # seeds × checkpoints × 6
    spread = biases.std(axis=0)
    for row, samples in enumerate(checkpoints):
        elapsed = samples * config.period
        np.testing.assert_allclose(spread[row, :3], walk * math.sqrt(elapsed), rtol=0.15)
        np.testing.assert_allclose(spread[row, 3:], 2 * walk * math.sqrt(elapsed), rtol=0.15)


def test_same_seed_gives_identical_samples_and_another_seed_does_not() -> None:
    config = ImuConfig(range_sensor=RangeSensorConfig(enabled=True))
    truth = truth_at(rotation=euler_to_matrix(0.1, -0.2, 0.3), angular_velocity=(0.1, 0.2, 0.3))

    def record(seed: int) -> np.ndarray:
        imu = Imu(config, np.random.default_rng(seed))
        values = []
        for k in range(3000):
            t = k * config.period
            sample = imu.sample(truth, np.array([0.0, 0.0, GRAVITY]), t)
            attitude = imu.attitude(truth, t)
            reading = imu.range(truth, t)
            distance = reading.distance if reading is not None else -1.0
            values.append([*sample.gyro, *sample.accel, attitude.roll, attitude.yaw, distance])
        return np.array(values)

    first = record(7)
    np.testing.assert_array_equal(first, record(7))
    assert not np.allclose(first, record(8))


def test_attitude_output_is_truth_plus_bias_plus_correlated_noise() -> None:
    rotation = euler_to_matrix(0.2, -0.3, 3.1)
    exact = Imu(PERFECT, np.random.default_rng(0)).attitude(truth_at(rotation=rotation), 0.5)
    assert (exact.t, exact.roll, exact.pitch, exact.yaw) == pytest.approx((0.5, 0.2, -0.3, 3.1))
    biased = PERFECT.model_copy(update={"attitude_bias": (0.01, -0.02, 0.1)})
    attitude = Imu(biased, np.random.default_rng(0)).attitude(truth_at(rotation=rotation), 0.0)
    assert attitude.roll == pytest.approx(0.21)
    assert attitude.pitch == pytest.approx(-0.32)
    assert attitude.yaw == pytest.approx(3.2 - 2 * math.pi)  # wrapped to [−π, π)

    config = ImuConfig(
        roll_pitch_noise_std=0.01, yaw_noise_std=0.03, attitude_noise_time_constant=0.1
    )
    imu = Imu(config, np.random.default_rng(3))
    level = truth_at()
    dt = 0.01
    errors = np.array(
        [[(a := imu.attitude(level, k * dt)).roll, a.pitch, a.yaw] for k in range(100_000)]
    )
    np.testing.assert_allclose(errors.std(axis=0), [0.01, 0.01, 0.03], rtol=0.05)
    lag = round(0.1 / dt)
    correlation = np.corrcoef(errors[:-lag, 0], errors[lag:, 0])[0, 1]
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.03)


def test_range_sensor_measures_along_minus_z_body_at_its_rate() -> None:
    config = PERFECT.model_copy(
        update={"range_sensor": RangeSensorConfig(enabled=True, noise_std=0.0, rate_hz=50.0)}
    )
    imu = Imu(config, np.random.default_rng(0))
    tilted = euler_to_matrix(0.3, -0.2, 1.0)
    truth = truth_at(position=(0.5, 0.2, 1.5), rotation=tilted)
    # Called at every 500 Hz IMU sample for 1 s: a reading every 10th call.
    readings_due = [imu.range(truth, k / 500.0) for k in range(500)]
    taken = [reading for reading in readings_due if reading is not None]
    assert len(taken) == 50
    assert readings_due[0] is not None and readings_due[10] is not None
    expected = 1.5 / (math.cos(0.3) * math.cos(-0.2))
    assert taken[0].distance == pytest.approx(expected, rel=1e-12)
    far = Imu(config, np.random.default_rng(0)).range(truth_at(position=(0, 0, 4.5)), 0.0)
    assert far is not None and math.isnan(far.distance)
    upside_down = euler_to_matrix(math.pi, 0.0, 0.0)
    flipped = Imu(config, np.random.default_rng(0)).range(truth_at(rotation=upside_down), 0.0)
    assert flipped is not None and math.isnan(flipped.distance)


def test_range_noise_and_disabled_sensor() -> None:
    assert Imu(ImuConfig(), np.random.default_rng(0)).range(truth_at(), 0.0) is None
    config = ImuConfig(range_sensor=RangeSensorConfig(enabled=True, noise_std=0.01, rate_hz=100))
    imu = Imu(config, np.random.default_rng(0))
    distances = [imu.range(truth_at(position=(0, 0, 2.0)), k * 0.01).distance for k in range(5000)]
    assert np.mean(distances) == pytest.approx(2.0, abs=4 * 0.01 / 70)
    assert np.std(distances) == pytest.approx(0.01, rel=0.05)


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"rate_hz": -500}, "'rate_hz'"),
        ({"rate_hz": 0}, "'rate_hz'"),
        ({"gyro_noise_density": -1e-4}, "'gyro_noise_density'"),
        ({"accel_bias_random_walk": -1.0}, "'accel_bias_random_walk'"),
        ({"yaw_noise_std": -0.1}, "'yaw_noise_std'"),
        ({"range_sensor": {"rate_hz": -10}}, "'range_sensor.rate_hz'"),
        ({"range_sensor": {"min_range": 5.0}}, "min_range"),
        ({"magnetometer": True}, "unknown key 'magnetometer'"),
    ],
)
def test_bad_imu_configuration_is_one_config_error(data: dict, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment) as error:
        model_from_data(data, ImuConfig, "imu.yaml")
    assert "\n" not in str(error.value)
