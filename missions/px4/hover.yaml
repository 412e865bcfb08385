# PX4 SIH's quad (config/px4_sih_quadx.yaml): take off, hold a point for 8 s, step 1 m north,
# hold, land. For `companion run` against PX4 SITL (tests/test_px4_sitl.py) and the same flight in
# the shim (`companion sim`).
name: px4_hover
description: Hover and a 1 m step with PX4 SIH's quad, no obstacles.
vehicle: ../../config/px4_sih_quadx.yaml
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  end: land
  waypoints:
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 8.0}
    - {position_m: [1.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 2.0}
sim:
  time_limit_s: 60
  seed: 3
