# The default demo (`quadland fly`): a Crazyflie resting on the landing pad
# takes off, hovers, flies a small square of waypoints, comes back and lands
# on the proposed landmark, using only its downward camera and IMU (landmark
# fixes + optical flow + EKF + supervisor), with light wind gusts.
name: demo
description: take off, waypoints, land on the proposed landmark (camera + IMU only)
duration_s: 26
seed: 0
physics_rate_hz: 500
initial: {position_m: [0.0, 0.0, 0.0], yaw_rad: 0.0}
world:
  ground: {texture: procedural, seed: 1}
  markers:
    - {design: proposed, size_m: 0.2, position_m: [0.0, 0.0], yaw_rad: 0.0}
sensors:
  imu: {rate_hz: 500}
  camera: {camera: crazyflie_fx798t, rate_hz: 30, latency_s: 0.02}
wind: {mean_velocity: [0.0, 0.0, 0.0], gust_std: 0.3, gust_time_constant: 2.0}
source:
  kind: pipeline
  pipeline:
    landmark_design: proposed
    landmark_size_m: 0.2
    control_rate_hz: 100
    perception_latency_s: 0.03
  mission:
    - {t: 0.5, command: take_off}
    - {t: 7.0, command: go_to_point, points: [[0.3, 0.0, 0.8], [0.3, 0.3, 0.8], [0.0, 0.3, 0.8], [0.0, 0.0, 0.8]]}
    - {t: 17.0, command: soft_land}
