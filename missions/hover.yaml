# Take off, hold a point for 8 s, step 1 m north, hold. Used to measure hover error and
# for the lockstep determinism test.
name: hover
description: Hover and a 1 m step, no obstacles.
vehicle: ../config/x8_coaxial.yaml
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  waypoints:
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 8.0}
    - {position_m: [1.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 2.0}
sim:
  time_limit_s: 40
  seed: 3
