# Landing on a moving platform: a flat pad (a cart's top at floor level)
# carrying the proposed landmark starts driving at t = 5 s, speeding up at
# 0.5 m/s² to 0.5 m/s. The vehicle holds its hover point in the landmark's
# frame, so it follows the pad, and lands on it while it moves.
#
# A moving pad changes three onboard settings: optical flow is off (it
# measures motion over the ground, not over the pad), the landmark detector
# runs on every frame, and the filter allows for the pad's unmodelled
# acceleration (accel_noise_density).
name: moving
description: land on a pad driving at 0.5 m/s
duration_s: 16
seed: 0
physics_rate_hz: 500
initial: {position_m: [0.0, 0.0, 0.0], yaw_rad: 0.0}
world:
  ground: {texture: procedural, seed: 1}
  platform:
    size_m: [0.6, 0.6]
    height_m: 0.0
    texture: gray
    gray: 110
    motion: {kind: linear, velocity_mps: [0.5, 0.0], start_s: 5.0, acceleration_mps2: 0.5}
  markers:
    - {design: proposed, size_m: 0.2, surface: platform}
sensors:
  imu: {rate_hz: 500}
  camera: {camera: crazyflie_fx798t, rate_hz: 30, latency_s: 0.02}
wind: {mean_velocity: [0.0, 0.0, 0.0], gust_std: 0.3, gust_time_constant: 2.0}
source:
  kind: pipeline
  pipeline:
    landmark_design: proposed
    landmark_size_m: 0.2
    landmark_rate_hz: 30
    flow_enabled: false
    ekf: {accel_noise_density: 0.5}
  mission:
    - {t: 0.5, command: take_off}
    - {t: 8.0, command: soft_land}
