# A flight plan for `companion run`: a 3 m square at 1 m/s, then land (see px4_hover.yaml).
name: px4_square
description: 3 m square at 1 m/s with PX4 SIH's quad, then land.
vehicle: ../../config/px4_sih_quadx.yaml
mission:
  takeoff_altitude_m: 1.5
  end: land
  waypoints:
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 2.0}
    - {position_m: [3.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [3.0, 3.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [0.0, 3.0, -1.5], speed_m_s: 1.0, hold_s: 1.0}
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.0, hold_s: 2.0}
