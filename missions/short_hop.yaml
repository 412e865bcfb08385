# Take off, a 1 m hop north, land: the shortest whole flight (arm, take off, OFFBOARD, mission,
# land), for tests that must fly all of it (tests/test_fuzz.py).
name: short_hop
description: Take off, hop 1 m north, hold 1 s, land. No obstacles.
vehicle: ../config/x8_coaxial.yaml
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  waypoints:
    - {position_m: [1.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 1.0}
sim:
  time_limit_s: 40
  seed: 5
