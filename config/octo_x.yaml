# Planar octorotor in "x" layout (rotors at 22.5 + k*45 deg), alternating spin, 0.45 m arms
# so that eight 0.13 m propellers do not overlap. Same mass and rotors as the thesis vehicle.
name: octo_x
mass_kg: 7.5
inertia_kgm2: [0.30, 0.30, 0.55]
propeller_radius_m: 0.13
mav_type: 14
rotors:
  - {position_m: [ 0.4157,  0.1722, 0.0], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [ 0.1722,  0.4157, 0.0], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [-0.1722,  0.4157, 0.0], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [-0.4157,  0.1722, 0.0], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [-0.4157, -0.1722, 0.0], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [-0.1722, -0.4157, 0.0], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [ 0.1722, -0.4157, 0.0], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}
  - {position_m: [ 0.4157, -0.1722, 0.0], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}
motor:
  time_constant_s: 0.03
  min_speed_rad_s: 600
  max_speed_rad_s: 5650
cage:
  size_m: [1.3, 1.3, 0.4]
drag:
  body_quadratic_n_per_m2s2: [0.15, 0.15, 0.3]
  rotor_drag_n_per_m_s_per_rad_s: 2.0e-5
# Inner loop in PX4's units (normalized torque), derived like x8_coaxial.yaml's from the former
# angular-acceleration defaults (18 / 6 / 0.25, yaw 8 / 2, limit 3 rad/s^2): 110.4 rad/s^2 per
# unit in roll/pitch, 18.7 in yaw.
autopilot:
  rate_p: [0.163, 0.163, 0.427]
  rate_i: [0.0543, 0.0543, 0.107]
  rate_d: [0.00226, 0.00226, 0.0]
  rate_i_limit: [0.0272, 0.0272, 0.160]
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
