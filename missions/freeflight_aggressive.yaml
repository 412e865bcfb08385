# Aggressive free flight for false-alarm measurement: accelerations to 5 m/s^2, speeds to 3 m/s,
# yaw rates to 90 deg/s, altitude changes, gusty wind. No obstacle within 10 m of the path (the far
# wall only gives the scene an obstacle). Any confirmed contact detection here is a false positive.
# About 60 s of mission (plus ~14 s for the EKF to be ready, take-off and calibration): 10 seeds give 10 minutes of flight.
name: freeflight_aggressive
description: Fast figure of segments at 3 m/s with 5 m/s^2 accelerations, 90 deg/s yaw changes and 1 m/s gusty wind.
vehicle: ../config/x8_coaxial.yaml
world:
  floor: {friction: 0.8}
  walls:
    - {name: far_wall, position_m: [25.0, 0.0], yaw_deg: 90, length_m: 10.0, height_m: 3.0, thickness_m: 0.2}
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  acceptance_radius_m: 0.4
  max_accel_m_s2: 5.0
  max_yaw_rate_deg_s: 90
  waypoints:
    - {position_m: [8.0, 0.0, -1.5], speed_m_s: 3.0, yaw_deg: 0}
    - {position_m: [8.0, 6.0, -2.0], speed_m_s: 3.0, yaw_deg: 90}
    - {position_m: [2.0, 6.0, -2.5], speed_m_s: 3.0, yaw_deg: 180}
    - {position_m: [2.0, -4.0, -1.5], speed_m_s: 3.0, yaw_deg: -90}
    - {position_m: [10.0, -4.0, -2.0], speed_m_s: 3.0, yaw_deg: 0}
    - {position_m: [4.0, 2.0, -1.5], speed_m_s: 3.0, yaw_deg: 135}
    - {position_m: [10.0, 8.0, -2.5], speed_m_s: 3.0, yaw_deg: 45}
    - {position_m: [0.0, 8.0, -2.0], speed_m_s: 3.0, yaw_deg: -135}
    - {position_m: [0.0, -2.0, -1.5], speed_m_s: 3.0, yaw_deg: 90}
    - {position_m: [6.0, -6.0, -2.0], speed_m_s: 3.0, yaw_deg: -45}
    - {position_m: [6.0, 3.0, -1.5], speed_m_s: 2.0, yaw_deg: 180}
    - {position_m: [11.0, 3.0, -2.5], speed_m_s: 3.0, yaw_deg: 0}
    - {position_m: [3.0, -3.0, -1.5], speed_m_s: 3.0, yaw_deg: -90}
    - {position_m: [3.0, 5.0, -2.0], speed_m_s: 3.0, yaw_deg: 90}
    - {position_m: [9.0, 0.0, -1.5], speed_m_s: 3.0, yaw_deg: 0}
    - {position_m: [9.0, 0.0, -2.5], speed_m_s: 1.5, yaw_deg: 180}
    - {position_m: [1.0, 0.0, -1.5], speed_m_s: 3.0, yaw_deg: 0}
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 1.0, yaw_deg: 0, hold_s: 1.0}
sim:
  time_limit_s: 90
  seed: 1
  wind: {mean_ned_m_s: [0.8, 0.6, 0.0], gust_std_m_s: 1.0, gust_tau_s: 2.0}
