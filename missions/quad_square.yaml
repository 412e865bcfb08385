# The generic quadrotor flying a 3 m square: the companion is not tied to the thesis vehicle.
name: quad_square
description: Quad X, 3 m square at 2 m altitude with yaw along the path.
vehicle: ../config/quad_x.yaml
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 2.0
  waypoints:
    - {position_m: [3.0, 0.0, -2.0], speed_m_s: 1.5, yaw_deg: 0}
    - {position_m: [3.0, 3.0, -2.0], speed_m_s: 1.5, yaw_deg: 90}
    - {position_m: [0.0, 3.0, -2.0], speed_m_s: 1.5, yaw_deg: 180}
    - {position_m: [0.0, 0.0, -2.0], speed_m_s: 1.5, yaw_deg: -90}
sim:
  time_limit_s: 50
  seed: 5
