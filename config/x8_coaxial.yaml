# Thesis vehicle (thesis Table 1.1, section 3.1.2; DESIGN.md section 3): coaxial X8 in "+" layout.
# Four arms on +x, +y, -x, -y (FRD), 0.20 m long; an upper and a lower rotor per arm, spinning
# in opposite directions. Thrust f = k_f w^2, reaction torque k_m f.
#   hover: w = sqrt(7.5 * 9.80665 / (8 * 5.7658e-7)) = 3994 rad/s per rotor
#   max speed 5650 rad/s -> 147.2 N total, thrust-to-weight 2.0
# Inertia is not in the thesis: 4.5 kg core box 0.3 x 0.3 x 0.2 m, eight 0.25 kg motors at 0.20 m,
# 1 kg cage frame on a 0.8 x 0.8 x 0.4 m box:  Jxx = Jyy ~ 0.05 + 0.04 + 0.08 = 0.17,
# Jzz ~ 0.07 + 0.08 + 0.11 = 0.26 kg m^2 (rounded up for battery and wiring).
name: x8_coaxial
mass_kg: 7.5
inertia_kgm2: [0.18, 0.18, 0.28]
propeller_radius_m: 0.13
mav_type: 14            # MAV_TYPE_OCTOROTOR
rotors:
  - {position_m: [ 0.20,  0.00, -0.05], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}   # front upper
  - {position_m: [ 0.20,  0.00,  0.05], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}   # front lower
  - {position_m: [ 0.00,  0.20, -0.05], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}   # right upper
  - {position_m: [ 0.00,  0.20,  0.05], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}   # right lower
  - {position_m: [-0.20,  0.00, -0.05], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}   # back upper
  - {position_m: [-0.20,  0.00,  0.05], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}   # back lower
  - {position_m: [ 0.00, -0.20, -0.05], spin: cw,  k_f: 5.7658e-7, k_m: 0.07}   # left upper
  - {position_m: [ 0.00, -0.20,  0.05], spin: ccw, k_f: 5.7658e-7, k_m: 0.07}   # left lower
motor:
  time_constant_s: 0.03   # first-order, a few tens of ms for a 0.26 m propeller
  min_speed_rad_s: 600    # armed idle
  max_speed_rad_s: 5650
cage:
  size_m: [0.8, 0.8, 0.4]
  center_m: [0.0, 0.0, 0.0]
drag:
  body_quadratic_n_per_m2s2: [0.12, 0.12, 0.20]   # 0.5 rho Cd A of an open cage
  rotor_drag_n_per_m_s_per_rad_s: 2.0e-5          # ~2 N at 3 m/s in hover
thrust_model:
  kind: linear            # PX4 with a linearized thrust curve: T = u * max_thrust
# Inner loop in PX4's units (normalized torque, see companion/config.py AttitudeGains). The rate
# gains keep the closed-loop bandwidth of the former angular-acceleration gains (rate P 18 / I 6 /
# D 0.25 rad/s^2 per rad/s, yaw 8 / 2, integrator limit 3 rad/s^2): normalized gain = former gain
# * J / (torque per unit command), with PX4's allocator normalization giving 14.72 N m per unit
# in roll/pitch (J 0.18) and 10.31 N m in yaw (J 0.28): 81.8 and 36.8 rad/s^2 per unit.
autopilot:
  att_p: [6.5, 6.5, 2.8]
  yaw_weight: 0.4
  rate_p: [0.220, 0.220, 0.217]
  rate_i: [0.0733, 0.0733, 0.0543]
  rate_d: [0.00306, 0.00306, 0.0]
  rate_i_limit: [0.0367, 0.0367, 0.0815]
  max_rate_deg_s: [220, 220, 200]
  max_tilt_deg: 45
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
