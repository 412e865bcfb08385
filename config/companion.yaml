# Companion settings (all keys optional; these are the defaults).
component_id: 191         # MAV_COMP_ID_ONBOARD_COMPUTER
streams:
  highres_imu_hz: 250
  attitude_quaternion_hz: 250
  local_position_ned_hz: 50
  esc_status_hz: 250        # rotor speeds at the IMU rate for the moment observer
  extended_sys_state_hz: 5
  attitude_hz: 0            # Euler ATTITUDE unused: turned off on this link
tracking:
  kp_1_s2: [4.0, 4.0, 6.0]   # m/s^2 per m of position error
  kv_1_s: [3.5, 3.5, 4.5]    # m/s^2 per m/s of velocity error
  ki_1_s3: [0.0, 0.0, 0.8]   # m/s^2 per m s of integrated position error
  max_tilt_deg: 30
watchdog:
  imu_timeout_s: 0.1
  position_timeout_s: 0.3
# Contact modes: sections retreat, approach, slide, resume (companion.modes.slide), wall_map
# (companion.contact.wallmap), impact (companion.contact.impact), pipeline (mode-manager limits); every key is
# optional, the full lists with their defaults are in companion/config/contact.py. Angles in degrees
# (keys ending in _deg / _deg_s); gains per radian (k_adm_1_rad, yaw_k_1_rad, ...) are plain numbers.
# Relative to the vehicle file, so one file flies every airframe: _mg forces in units of the weight m g,
# _mg_cage moments in m g times the cage half-size, _cage distances in cage half-sizes.
# approach:
#   v_app_m_s: 0.15         # speed toward the wall
#   f_touch_mg: 0.0272      # estimated force along the wall normal that means touching (2 N on the X8)
#   yaw_align_deg: 4        # face this square to the wall before SLIDE
#   k_yaw_adm_rad: 14.7     # yaw admittance gain (rad per m g cage; 0.5 rad per N m on the X8)
#   timeout_s: 15
# slide:
#   v_slide_m_s: 0.40       # tangential speed along the wall
#   f_contact_mg: 0.0544    # contact force pressing into the wall (4 N on the X8)
#   psi_alpha_deg: 16       # yaw error at which the tangential motion halves
#   psi_reset_deg: 25       # yaw error that resets to APPROACH
#   max_tilt_deg: 20
# pipeline:
#   slide_timeout_s: 60     # wall end not found in this time: safe hover
