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
  # PX4 SIH's EKF2 estimate wanders (GNSS-aided), its velocity apart from its position. The shim gives
  # its FC estimate that error, so the same mission measures the same way here and on PX4 SITL
  # (tests/bench_px4.py)
  sensors:
    # EKF2 on PX4 SIH against its ground truth, 7 flights (tests/px4_estimate_error.py --detrend):
    # position 0.12 / 0.18 / 0.22 m (x / y / z), velocity 0.17 / 0.27 / 0.14 m/s, 1/e lags 1.4-7 s,
    # median 2.5 s, each after removing a linear trend per flight (z drifts 0.01-0.03 m/s: left alone)
    position_error: {horizontal_std_m: 0.16, vertical_std_m: 0.22, tau_s: 2.5, horizontal_velocity_std_m_s: 0.22, vertical_velocity_std_m_s: 0.14}
  time_limit_s: 90
  seed: 3
