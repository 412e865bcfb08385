# The thesis suite flown without ESC telemetry (the companion turns the ESC_STATUS stream off, so
# nothing arrives, as on PX4 SIH or any PX4 with PWM ESCs): missions/suites/thesis.yaml with
# companion_config: config/esc/no_esc.yaml. Hand-written copy; keep its scenario list in step.
name: thesis_noesc
description: "Thesis cases: the four contact cases (perpendicular, yawed 45 deg, oblique 45 deg, graze) over seeds 1-5 and the full-mission protocol (missions/thesis_full_mission.yaml, 20 trials, seeds 1-20), contact vs baseline on the same seeds."
seeds: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20]
controller: contact
companion_config: ../../config/esc/no_esc.yaml
scenarios:
  - {path: ../contact/thesis_perpendicular.yaml, params: {family: thesis_contact, obstacle: wall, speed_m_s: 1.5, incidence_deg: 0.0, vehicle_yaw_deg: 0.0, wall_yaw_deg: 90.0, policy: hold}, seeds: [1, 2, 3, 4, 5], success: recovered}
  - {path: ../contact/thesis_perpendicular_yaw45.yaml, params: {family: thesis_contact, obstacle: wall, speed_m_s: 1.5, incidence_deg: 0.0, vehicle_yaw_deg: 45.0, wall_yaw_deg: 90.0, policy: hold}, seeds: [1, 2, 3, 4, 5], success: recovered}
  - {path: ../contact/thesis_oblique.yaml, params: {family: thesis_contact, obstacle: wall, speed_m_s: 1.5, incidence_deg: 45.0, vehicle_yaw_deg: 0.0, wall_yaw_deg: 135.0, policy: hold}, seeds: [1, 2, 3, 4, 5], success: recovered}
  - {path: ../contact/thesis_graze.yaml, params: {family: thesis_contact, obstacle: wall, speed_m_s: 1.0, incidence_deg: 80.0, vehicle_yaw_deg: -25.0, wall_yaw_deg: 170.0, policy: hold}, seeds: [1, 2, 3, 4, 5], success: recovered}
  - {path: ../thesis_full_mission.yaml, params: {family: thesis_mission, obstacle: wall, speed_m_s: 1.0, incidence_deg: 0.0, vehicle_yaw_deg: 0.0, wall_yaw_deg: 90.0, direction: L, goal: tie_break, policy: slide}}
