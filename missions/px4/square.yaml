# PX4 SIH's quad: a 3 m square at 1.5 m, 1 m/s, then land.
name: px4_square
description: 3 m square at 1 m/s with PX4 SIH's quad, no obstacles.
vehicle: ../../config/px4_sih_quadx.yaml
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  end: land
  waypoints:
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 2.0}
    - {position_m: [3.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [3.0, 3.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [0.0, 3.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 2.0}
sim:
  time_limit_s: 90
  seed: 3
