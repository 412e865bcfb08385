# A flight plan for `companion run` on a real or SITL autopilot: a vehicle and a mission, no world.
#   companion run missions/flight/px4_hover.yaml --listen 127.0.0.1:14540 --config config/companion_px4.yaml
# Waypoints: north and east in the FC's local frame (PX4: metres from its EKF origin, usually where it
# booted), down from the ground at home (negative is up).
name: px4_hover
description: Hover at 1.5 m for 8 s, a 1 m step north, hover 2 s, land. PX4 SIH quad.
vehicle: ../../config/px4_sih_quadx.yaml
mission:
  takeoff_altitude_m: 1.5
  end: land
  waypoints:
    - {position_m: [0.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 8.0}
    - {position_m: [1.0, 0.0, -1.5], speed_m_s: 0.5, hold_s: 2.0}
