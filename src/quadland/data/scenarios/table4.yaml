# The thesis' Table 4 "aggressive landing" run (§6.2.1.1): the camera is moved
# directly (no dynamics): z = 1.2 + sin(2πft), roll = pitch = −20°·cos(2πft),
# yaw = 2πft, T = 10 s, over the proposed landmark and an AprilTag.
name: table4
description: Table 4 kinematic camera trajectory for the perception benchmarks
duration_s: 10
seed: 0
world:
  ground: {texture: procedural, seed: 1}
  markers:
    - {design: proposed, size_m: 0.2, position_m: [0.0, 0.0], yaw_rad: 0.0}
sensors:
  imu: {rate_hz: 500}
  camera: {camera: crazyflie_fx798t, rate_hz: 30}
source:
  kind: kinematic
  trajectory: table4
  period_s: 10
  mean_height_m: 1.2
  height_amplitude_m: 1.0
  tilt_rad: 0.3490658503988659
