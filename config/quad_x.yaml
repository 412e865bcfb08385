# Generic 1.6 kg quadrotor in PX4 "x" layout (motor 1 front right CCW, 2 rear left CCW,
# 3 front left CW, 4 rear right CW), 0.20 m arms at 45 deg.
#   hover: w = sqrt(1.6 * 9.80665 / (4 * 8.5e-6)) = 679 rad/s; max 1000 rad/s -> T/W 2.2
name: quad_x
mass_kg: 1.6
inertia_kgm2: [0.021, 0.021, 0.037]
propeller_radius_m: 0.12
mav_type: 2             # MAV_TYPE_QUADROTOR
rotors:
  - {position_m: [ 0.1414,  0.1414, 0.0], spin: ccw, k_f: 8.5e-6, k_m: 0.016}
  - {position_m: [-0.1414, -0.1414, 0.0], spin: ccw, k_f: 8.5e-6, k_m: 0.016}
  - {position_m: [ 0.1414, -0.1414, 0.0], spin: cw,  k_f: 8.5e-6, k_m: 0.016}
  - {position_m: [-0.1414,  0.1414, 0.0], spin: cw,  k_f: 8.5e-6, k_m: 0.016}
motor:
  time_constant_s: 0.02
  min_speed_rad_s: 100
  max_speed_rad_s: 1000
cage:
  size_m: [0.5, 0.5, 0.2]
drag:
  body_quadratic_n_per_m2s2: [0.03, 0.03, 0.05]
  rotor_drag_n_per_m_s_per_rad_s: 1.5e-4
thrust_model:
  kind: linear
# Inner loop in PX4's units (normalized torque), derived like x8_coaxial.yaml's from the former
# angular-acceleration defaults (18 / 6 / 0.25, yaw 8 / 2, limit 3 rad/s^2): 161.9 rad/s^2 per
# unit in roll/pitch, 14.7 in yaw.
autopilot:
  rate_p: [0.111, 0.111, 0.544]
  rate_i: [0.0371, 0.0371, 0.136]
  rate_d: [0.00154, 0.00154, 0.0]
  rate_i_limit: [0.0185, 0.0185, 0.204]
hold:
  pos_p: 1.2              # the shim's former AUTO position-hold gains, kept for this vehicle
  pos_p_z: 1.2
  vel_p: 3.0
  vel_p_z: 3.0
  vel_i: 0.5
  vel_i_z: 0.5
  vel_d: 0.0
  max_speed_m_s: 2.0
  takeoff_speed_m_s: 1.0
