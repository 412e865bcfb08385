# Small 1.2 kg quadrotor in PX4 "x" layout (motor 1 front right CCW, 2 rear left CCW, 3 front left
# CW, 4 rear right CW), 0.16 m arms at 45 deg, 7-inch propellers, in a 0.5 x 0.5 x 0.2 m cage
# (issue 14: the contact handling must work on a vehicle a sixth of the thesis X8's mass).
#   max thrust per rotor 7.36 N at 1200 rad/s (k_f = 7.355 / 1200^2), thrust-to-weight 2.5;
#   hover: w = sqrt(1.2 * 9.80665 / (4 * 5.107e-6)) = 759 rad/s
name: small_quad
mass_kg: 1.2
inertia_kgm2: [0.011, 0.011, 0.019]
propeller_radius_m: 0.09
mav_type: 2             # MAV_TYPE_QUADROTOR
rotors:
  - {position_m: [ 0.1131,  0.1131, 0.0], spin: ccw, k_f: 5.107e-6, k_m: 0.015}
  - {position_m: [-0.1131, -0.1131, 0.0], spin: ccw, k_f: 5.107e-6, k_m: 0.015}
  - {position_m: [ 0.1131, -0.1131, 0.0], spin: cw,  k_f: 5.107e-6, k_m: 0.015}
  - {position_m: [-0.1131,  0.1131, 0.0], spin: cw,  k_f: 5.107e-6, k_m: 0.015}
motor:
  time_constant_s: 0.018
  min_speed_rad_s: 100
  max_speed_rad_s: 1200
cage:
  size_m: [0.5, 0.5, 0.2]
drag:
  body_quadratic_n_per_m2s2: [0.025, 0.025, 0.04]
  rotor_drag_n_per_m_s_per_rad_s: 1.2e-4
thrust_model:
  kind: linear
# Inner loop in PX4's units (normalized torque), derived like quad_x.yaml's from the same
# angular-acceleration targets (rate P 18 / I 6 / D 0.25, yaw 8 / 2, integrator limit 3 rad/s^2):
# roll/pitch torque per unit 4 * 7.355 N * 0.1131 m * cos 45 = 2.353 N m -> 213.9 rad/s^2 per unit
# (J 0.011); yaw 4 * 7.355 N * 0.015 m = 0.441 N m -> 23.2 rad/s^2 per unit (J 0.019).
autopilot:
  rate_p: [0.0842, 0.0842, 0.345]
  rate_i: [0.0281, 0.0281, 0.0862]
  rate_d: [0.00117, 0.00117, 0.0]
  rate_i_limit: [0.0140, 0.0140, 0.129]
hold:
  pos_p: 1.2
  pos_p_z: 1.2
  vel_p: 3.0
  vel_p_z: 3.0
  vel_i: 0.5
  vel_i_z: 0.5
  vel_d: 0.0
  max_speed_m_s: 2.0
  takeoff_speed_m_s: 1.0
