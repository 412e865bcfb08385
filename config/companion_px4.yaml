# Companion settings for PX4 with EKF2 (PX4 SITL/SIH; GNSS-aided vehicles):
#   companion run SCENARIO --config config/companion_px4.yaml
# EKF2's velocity wanders apart from its own position: on PX4 SIH, against SIH's ground truth,
# 0.17-0.27 m/s per horizontal axis with a 2.5 s correlation time, while the rate of its position is
# within 0.06-0.10 m/s of the truth (tests/px4_estimate_error.py). The position loop therefore feeds back
# the rate of the FC's position (companion.estimation.kinematic_observer) instead of the FC's velocity.
# SIH's quad has a strong linear drag (SIH_KDV 1 N per m/s on 1 kg: 1 m/s^2 at 1 m/s, which the position
# loop alone leaves as a 0.2-0.3 m lag behind the reference): the position loop feeds forward the vehicle
# file's drag at the reference velocity (body_linear_n_per_m_s in config/px4_sih_quadx.yaml). On PX4 SITL,
# 2 runs each: square rms 0.14-0.18 m instead of 0.17-0.20 m, aggressive 0.26-0.27 m instead of 0.54-1.06 m
# (tests/bench_px4.py --missions). Use it on a vehicle whose drag in the vehicle file was measured.
tracking:
  velocity_source: position
  drag_feedforward: true
