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
  kp: [4.0, 4.0, 6.0]
  kv: [3.5, 3.5, 4.5]
  ki: [0.0, 0.0, 0.8]
  max_tilt_deg: 30
watchdog:
  imu_timeout_s: 0.1
  position_timeout_s: 0.3
