# Companion settings for PX4 with EKF2 (PX4 SITL/SIH; GNSS-aided vehicles):
#   companion run SCENARIO --config config/companion_px4.yaml
# EKF2's velocity wanders apart from its own position: on PX4 SIH, against SIH's ground truth,
# 0.17-0.27 m/s per horizontal axis with a 2.5 s correlation time, while the rate of its position is
# within 0.06-0.10 m/s of the truth (tests/px4_estimate_error.py). The position loop therefore feeds back
# the rate of the FC's position (companion.kinematic_observer) instead of the FC's velocity.
tracking:
  velocity_source: position
