# Thesis full mission (issue 4): a straight path north blocked by a finite wall.
# impact -> STABILIZE -> RETREAT -> APPROACH -> SLIDE (online wall map) -> wall passed -> RESUME
# -> NOMINAL to the final waypoint.
# The path runs north along east = 0 at 1 m/s. The wall (3 m long, yaw 90: across the path, face
# at 4.0 m north) spans east -1.0 .. +2.0 m: its west end is 1 m to the side of the path. The final
# waypoint is 4 m beyond the wall. Nothing tells the vehicle which end is closer (the waypoint is
# straight behind the wall): the pipeline's tie-break slides along +t = (-n_e, n_n) = west here
# (contact_pipeline._slide_direction).
name: thesis_full_mission
description: "Straight path north at 1 m/s blocked by a 3 m wall whose west end is 1 m from the path; slide around it and finish 4 m beyond."
vehicle: ../config/x8_coaxial.yaml
world:
  floor: {friction: 0.8}
  walls:
    - {name: wall, position_m: [4.1, 0.5], yaw_deg: 90, length_m: 3, height_m: 3, thickness_m: 0.2, friction: 0.4, restitution: 0.1}
start: {position_m: [0.0, 0.0], yaw_deg: 0}
mission:
  takeoff_altitude_m: 1.5
  max_accel_m_s2: 2.0
  contact_policy: slide
  waypoints:
    - {position_m: [8.2, 0.0, -1.5], speed_m_s: 1.0, yaw_deg: 0}  # 4 m beyond the wall
sim:
  time_limit_s: 60
  seed: 1
