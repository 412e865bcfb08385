# Companion settings that ask for PX4's own onboard-link default rates (../shared/px4-sitl/README.md:
# HIGHRES_IMU 50 Hz, ATTITUDE_QUATERNION 50 Hz, LOCAL_POSITION_NED 30 Hz) with 10 Hz ESC telemetry, as a
# vehicle gives when the companion's rate requests are refused or ignored (issue 14: sparse telemetry).
streams:
  highres_imu_hz: 50
  attitude_quaternion_hz: 50
  local_position_ned_hz: 30
  esc_status_hz: 10
