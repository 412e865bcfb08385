# PX4 SIH's quadrotor (airframe 10040 sihsim_quadx), from PX4's SIH parameter defaults
# (../shared/px4-sitl/README.md; src/modules/simulation/simulator_sih/sih_params.c):
#   SIH_MASS 1.0 kg, SIH_IXX/IYY/IZZ 0.025/0.025/0.030 kg m^2,
#   SIH_T_MAX 5 N per rotor, thrust linear in the actuator output, SIH_Q_MAX 0.1 N m per rotor
#     -> k_m = Q_MAX / T_MAX = 0.02 m,
#   SIH_L_ROLL = SIH_L_PITCH 0.2 m: each rotor 0.2 m from both body axes (PX4 quad X order:
#     1 front right CCW, 2 rear left CCW, 3 front left CW, 4 rear right CW),
#   SIH_T_TAU 0.05 s (first-order thrust), SIH_KDV 1.0 N/(m/s) linear drag on the velocity (sih.cpp:
#   F = -KDV v, every axis), SIH_KDW 0.025 N m/(rad/s) rotational damping (M = -KDW omega).
# Rotor speeds are not part of SIH's model; they are chosen here (max 1000 rad/s) so that
# k_f w_max^2 = T_MAX: k_f = 5 / 1000^2 = 5e-6.
# SIH has no collision cage; a 0.5 x 0.5 x 0.2 m box around the rotors stands for one.
name: px4_sih_quadx
mass_kg: 1.0
inertia_kgm2: [0.025, 0.025, 0.030]
propeller_radius_m: 0.10
mav_type: 2             # MAV_TYPE_QUADROTOR, as SIH's HEARTBEAT
rotors:
  - {position_m: [ 0.2,  0.2, 0.0], spin: ccw, k_f: 5.0e-6, k_m: 0.02}
  - {position_m: [-0.2, -0.2, 0.0], spin: ccw, k_f: 5.0e-6, k_m: 0.02}
  - {position_m: [ 0.2, -0.2, 0.0], spin: cw,  k_f: 5.0e-6, k_m: 0.02}
  - {position_m: [-0.2,  0.2, 0.0], spin: cw,  k_f: 5.0e-6, k_m: 0.02}
motor:
  time_constant_s: 0.05
  min_speed_rad_s: 0
  max_speed_rad_s: 1000
cage:
  size_m: [0.5, 0.5, 0.2]
drag:
  body_quadratic_n_per_m2s2: [0.0, 0.0, 0.0]
  rotor_drag_n_per_m_s_per_rad_s: 0.0
  body_linear_n_per_m_s: [1.0, 1.0, 1.0]     # SIH_KDV
  angular_nm_per_rad_s: [0.025, 0.025, 0.025]  # SIH_KDW
thrust_model:
  kind: linear
# PX4's own defaults as PX4 SITL flies this airframe (read back from the running SITL with
# PARAM_REQUEST_READ; src/modules/mc_att_control/mc_att_control_params.c,
# src/modules/mc_rate_control/mc_rate_control_params.c, src/modules/sensors/vehicle_angular_velocity/
# imu_gyro_parameters.c): MC_ROLL_P/PITCH_P 6.5, MC_YAW_P 2.8, MC_YAW_WEIGHT 0.4,
# MC_ROLLRATE_P/I/D 0.15/0.2/0.003 (pitch the same), MC_YAWRATE_P/I/D 0.2/0.1/0, K 1, FF 0,
# MC_*R_INT_LIM 0.3, MC_ROLLRATE_MAX/PITCHRATE_MAX 220, MC_YAWRATE_MAX 200 deg/s,
# IMU_GYRO_CUTOFF 40 Hz, IMU_DGYRO_CUTOFF 30 Hz, MPC_TILTMAX_AIR 45 deg.
autopilot:
  att_p: [6.5, 6.5, 2.8]
  yaw_weight: 0.4
  rate_p: [0.15, 0.15, 0.2]
  rate_i: [0.2, 0.2, 0.1]
  rate_d: [0.003, 0.003, 0.0]
  rate_i_limit: [0.3, 0.3, 0.3]
  max_rate_deg_s: [220, 220, 200]
  gyro_cutoff_hz: 40
  dgyro_cutoff_hz: 30
  max_tilt_deg: 45
