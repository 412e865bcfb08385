# Demo: take off, fly an L-shaped free-flight mission, come back. No obstacles yet.
name: demo
description: Free-flight L path at 1.5 m altitude with a yaw change.
vehicle: ../config/x8_coaxial.yaml
world:
  floor: {friction: 0.8}
  walls:
    - {name: far_wall, position_m: [12.0, 0.0], yaw_deg: 90, length_m: 8.0, height_m: 3.0, thickness_m: 0.2}
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  waypoints:
    - {position_m: [4.0, 0.0, -1.5], speed_m_s: 1.5, yaw_deg: 0}
    - {position_m: [4.0, 3.0, -1.5], speed_m_s: 1.0, yaw_deg: 45, hold_s: 1.0}
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.5, yaw_deg: 0}
sim:
  physics_hz: 1000
  inner_loop_hz: 500
  imu_hz: 250
  time_limit_s: 60
  seed: 1
