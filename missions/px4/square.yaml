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
  # PX4 SIH's EKF2 estimate wanders (GNSS-aided): in 3 flights of missions/px4 on PX4 SITL its local
  # position minus SIH's ground truth (ULog) had a per-axis std of 0.08-0.28 m horizontally and
  # 0.22-0.30 m vertically, correlation time 2-7 s. The shim gives its FC estimate that error, so
  # the same mission measures the same way here and on PX4 SITL (tests/bench_px4.py)
  sensors:
    # EKF2 on PX4 SIH against its ground truth, 7 flights (tests/px4_estimate_error.py): position 0.27 m
    # per horizontal axis, 0.33 m vertical; velocity 0.25 / 0.20 m/s; velocity error 1/e lag 3.1 s
    position_error: {horizontal_std_m: 0.27, vertical_std_m: 0.33, tau_s: 3.1, horizontal_velocity_std_m_s: 0.25, vertical_velocity_std_m_s: 0.20}
  time_limit_s: 90
  seed: 3
