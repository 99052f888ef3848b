# The default demo: a Crazyflie holding 0.75 m over the proposed landmark for
# 20 s, flown by the position controller on ground-truth feedback, camera at
# 30 Hz and IMU at 500 Hz (the `quadland bench sim` real-time-factor run).
name: hover
description: 20 s hover at 0.75 m over the landing pad
duration_s: 20
seed: 0
physics_rate_hz: 500
initial: {position_m: [0.0, 0.0, 0.75], yaw_rad: 0.0}
world:
  ground: {texture: procedural, seed: 1}
  markers:
    - {design: proposed, size_m: 0.2, position_m: [0.0, 0.0], yaw_rad: 0.0}
sensors:
  imu: {rate_hz: 500}
  camera: {camera: crazyflie_fx798t, rate_hz: 30}
wind: {mean_velocity: [0.0, 0.0, 0.0], gust_std: 0.3, gust_time_constant: 2.0}
source:
  kind: setpoints
  control_rate_hz: 100
  setpoints:
    - {t_s: 0.0, position_m: [0.0, 0.0, 0.75], yaw_rad: 0.0}
