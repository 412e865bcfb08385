"""Generate the contact scenarios in this folder (the YAML files are committed; rerun after a change).

    python missions/contact/generate.py            # rewrites missions/contact/*.yaml

Geometry: the vehicle starts landed at (0, 0), takes off to the waypoint altitude and flies north
along the east = 0 line at the commanded speed toward a wall whose face normal makes the
*incidence angle* theta with the flight direction (0 = perpendicular, 80 = near-parallel graze).
The wall's length axis has yaw 90 + theta deg, its face passes through the flight line at
(X_face, 0), and the wall is placed so that the cage point that leads toward the face (the whole
front face at theta = 0 with yaw 0, the front-right corner otherwise, the front corner at yaw 45)
touches it when the centre of mass has flown ``v^2 / (2 a) + RUNUP_M + 0.5 s * v`` north: the
reference reaches the commanded speed and then holds it for at least 2 m before the impact (the
tracking loop's speed transient settles in that time). The wall extends
3 m beyond the flight line in the direction the vehicle slides, and well behind the contact
point, so the cage hits the face and not an end. The single waypoint lies beyond the wall, far
enough that the reference would only start braking after the impact: the mission cannot
complete; the contact controller stabilizes and holds. The time limit is EXTRA_S after the
expected impact.

Walls have friction 0.4 and restitution 0.1 (WALL) unless a case says otherwise: the surface family
(``impact_v10_i{30,60}_{slick,grippy,bouncy}``: 1.0 m/s, incidence 30 and 60 deg, vehicle yaw 0) flies
the same geometry on other surfaces (SURFACES: name -> friction, restitution), so the impact-normal
refinement is not judged on a single friction angle and restitution only.
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent
ACCEL = 2.0  # mission.max_accel_m_s2
RUNUP_M = 2.0  # at full speed before the impact (>= 1 m), plus RUNUP_S_PER_M_S * v: the tracking loop settles
RUNUP_S_PER_M_S = 0.5
ALT_D = -1.5  # waypoint altitude (NED down)
HALF = 0.4  # cage half-size (0.8 x 0.8 x 0.4 m)
MISSION_START_S = 14.0  # PX4-like start: EKF ready 5-8 s after boot, arm, take-off, prestream with the hover calibration
EXTRA_S = 7.0  # simulated time after the expected impact
WALL = {"height_m": 3.0, "thickness_m": 0.2, "friction": 0.4, "restitution": 0.1}
MIN_CLEARANCE_M = 1.3  # start position to the wall (cage half-diagonal is 0.57 m)
VEHICLE = "../../config/x8_coaxial.yaml"  # relative to the scenario file

GRID_SPEEDS = (0.5, 1.0, 1.5, 2.0)
GRID_INCIDENCES = (0, 30, 60, 80)

# surface family: name -> (friction, restitution); flown at SURFACE_SPEED x SURFACE_INCIDENCES, vehicle yaw 0
SURFACES = {"slick": (0.15, 0.1), "grippy": (0.8, 0.1), "bouncy": (0.4, 0.4)}
SURFACE_SPEED = 1.0
SURFACE_INCIDENCES = (30, 60)


def _fmt(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) > 5e-4 else "0"


def _corners(yaw_deg: float, half: float = HALF) -> list[tuple[float, float]]:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return [(c * x - s * y, s * x + c * y) for x in (-half, half) for y in (-half, half)]


def min_clearance(half: float) -> float:
    """Start position to the wall: MIN_CLEARANCE_M for the X8's cage, more for a larger one
    (the cage's half-diagonal plus the X8's margin)."""
    return max(MIN_CLEARANCE_M, half * math.sqrt(2.0) + (MIN_CLEARANCE_M - HALF * math.sqrt(2.0)))


def _seg_dist(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    dx, dy = bx - ax, by - ay
    u = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - ax - u * dx, py - ay - u * dy)


def surface_text(surface: str, friction: float, restitution: float) -> str:
    return f"{surface} wall (friction {friction:g}, restitution {restitution:g})"


def wall_case(name: str, v: float, theta_deg: float, yaw_deg: float = 0.0, description: str = "", *,
              friction: float = WALL["friction"], restitution: float = WALL["restitution"], surface: str = "",
              half: float = HALF, vehicle: str = VEHICLE) -> str:
    th = math.radians(theta_deg)
    n = (-math.cos(th), -math.sin(th))  # face normal, from the wall toward the vehicle
    axis = (-math.sin(th), math.cos(th))  # wall length axis (yaw 90 + theta)
    corners = _corners(yaw_deg, half)
    m = min(cx * n[0] + cy * n[1] for cx, cy in corners)  # leading cage point's offset along n (< 0)
    lead = min(corners, key=lambda c: (c[0] * n[0] + c[1] * n[1], -(c[0] * axis[0] + c[1] * axis[1])))
    d_acc = v * v / (2 * ACCEL)
    shift = 0.0
    while True:
        x_contact = d_acc + RUNUP_M + RUNUP_S_PER_M_S * v + shift  # CoM north at first touch
        x_face = x_contact - m / math.cos(th)
        s_contact = (x_contact + lead[0] - x_face) * axis[0] + lead[1] * axis[1]
        s_min, s_max = -3.0, max(3.0, s_contact + 1.5)
        a = (x_face + s_min * axis[0], s_min * axis[1])
        b = (x_face + s_max * axis[0], s_max * axis[1])
        if _seg_dist(0.0, 0.0, *a, *b) >= min_clearance(half):
            break
        shift += 0.25
    s_c = 0.5 * (s_min + s_max)
    cx = x_face + s_c * axis[0] - n[0] * WALL["thickness_m"] / 2
    cy = s_c * axis[1] - n[1] * WALL["thickness_m"] / 2
    x_final = max(x_contact + d_acc + 1.0, x_face + 1.0)
    t_impact = MISSION_START_S + v / ACCEL + (x_contact - d_acc) / v
    limit = math.ceil(t_impact + EXTRA_S)
    desc = description or (f"Impact at {v:g} m/s, incidence {theta_deg:g} deg (0 = perpendicular), vehicle yaw "
                           f"{yaw_deg:g} deg" + (f", on a {surface_text(surface, friction, restitution)}" if surface
                                                 else "") + ".")
    desc += f" Expected first touch near t = {t_impact:.1f} s with the CoM at {x_contact:.2f} m north."
    return f"""# Generated by missions/contact/generate.py: do not edit by hand, rerun it.
name: {name}
description: "{desc}"
vehicle: {vehicle}
world:
  floor: {{friction: 0.8}}
  walls:
    - {{name: wall, position_m: [{_fmt(cx)}, {_fmt(cy)}], yaw_deg: {_fmt(90 + theta_deg)}, length_m: {_fmt(s_max - s_min)}, height_m: {_fmt(WALL['height_m'])}, thickness_m: {_fmt(WALL['thickness_m'])}, friction: {friction}, restitution: {restitution}}}
start: {{position_m: [0.0, 0.0], yaw_deg: {_fmt(yaw_deg)}}}
mission:
  takeoff_altitude_m: 1.5
  max_accel_m_s2: {ACCEL}
  contact_policy: hold
  waypoints:
    - {{position_m: [{_fmt(x_final)}, 0.0, {ALT_D}], speed_m_s: {v:g}, yaw_deg: {_fmt(yaw_deg)}}}  # beyond the wall
sim:
  time_limit_s: {limit}
  seed: 1
"""


def pole_case(name: str, v: float, offset_m: float, radius_m: float = 0.05, half: float = HALF,
              vehicle: str = VEHICLE) -> str:
    d_acc = v * v / (2 * ACCEL)
    x_contact = d_acc + RUNUP_M + RUNUP_S_PER_M_S * v
    x_pole = x_contact + half + radius_m
    x_final = x_contact + d_acc + 1.5
    t_impact = MISSION_START_S + v / ACCEL + (x_contact - d_acc) / v
    limit = math.ceil(t_impact + EXTRA_S)
    return f"""# Generated by missions/contact/generate.py: do not edit by hand, rerun it.
name: {name}
description: "Vertical pole (radius {radius_m} m) hit by the front cage face {offset_m} m right of centre at {v:g} m/s: force and yaw moment. Expected first touch near t = {t_impact:.1f} s."
vehicle: {vehicle}
world:
  floor: {{friction: 0.8}}
  cylinders:
    - {{name: pole, position_m: [{_fmt(x_pole)}, {_fmt(offset_m)}, -1.5], radius_m: {radius_m}, length_m: 3.0, axis: vertical, friction: 0.4, restitution: 0.1}}
start: {{position_m: [0.0, 0.0], yaw_deg: 0}}
mission:
  takeoff_altitude_m: 1.5
  max_accel_m_s2: {ACCEL}
  contact_policy: hold
  waypoints:
    - {{position_m: [{_fmt(x_final)}, 0.0, {ALT_D}], speed_m_s: {v:g}, yaw_deg: 0}}  # beyond the pole
sim:
  time_limit_s: {limit}
  seed: 1
"""


# Graze: with the nose turned away from the wall the *rear* corner leads, so the friction on it adds
# to the normal force's yaw moment (lever ~0.48 m per newton at mu 0.4) instead of cancelling it, as it
# does at a leading front corner (~0.14 m per newton): the contact shows mainly in the yaw moment.
GRAZE_YAW_DEG = -25.0

# thesis cases (DESIGN.md 8): name -> (speed m/s, incidence deg, vehicle yaw deg, description)
THESIS = {
    "thesis_perpendicular": (1.5, 0, 0, "Perpendicular impact, a cage face square to the wall (force channel)."),
    "thesis_perpendicular_yaw45": (1.5, 0, 45, "Perpendicular impact with the vehicle yawed 45 deg: a cage "
                                   "corner leads and the force passes near the CoM (force channel)."),
    "thesis_oblique": (1.5, 45, 0, "Oblique impact, incidence 45 deg: the front-right cage corner hits."),
    "thesis_graze": (1.0, 80, GRAZE_YAW_DEG, "Near-parallel graze, incidence 80 deg, the vehicle crabbing with its "
                     "nose 15 deg away from the wall (yaw -25 deg, wall tangent -10 deg): the rear-right cage corner "
                     "brushes the wall, where the normal force and the friction both turn the vehicle: shows mainly "
                     "in yaw moment."),
}


def cases(half: float = HALF, vehicle: str = VEHICLE, pole_offset_m: float = 0.25) -> dict[str, str]:
    """Every scenario of this folder (name -> text) for a vehicle file (path relative to the scenario)
    whose square cage has half-size ``half`` (missions/vehicles/generate.py writes them for the other
    vehicles); the pole is hit ``pole_offset_m`` right of the cage centre."""
    files: dict[str, str] = {}
    for name, (v, th, yaw, desc) in THESIS.items():
        files[name] = wall_case(name, v, th, yaw, desc, half=half, vehicle=vehicle)
    for v in GRID_SPEEDS:
        for th in GRID_INCIDENCES:
            name = f"impact_v{round(v * 10):02d}_i{th:02d}"
            files[name] = wall_case(name, v, th, half=half, vehicle=vehicle)
    for surface, (mu, e) in SURFACES.items():
        for th in SURFACE_INCIDENCES:
            name = f"impact_v{round(SURFACE_SPEED * 10):02d}_i{th:02d}_{surface}"
            files[name] = wall_case(name, SURFACE_SPEED, th, friction=mu, restitution=e, surface=surface, half=half,
                                    vehicle=vehicle)
    files["pole_offcentre"] = pole_case("pole_offcentre", 1.0, pole_offset_m, half=half, vehicle=vehicle)
    return files


def main() -> None:
    files = cases()
    for name, text in files.items():
        (HERE / f"{name}.yaml").write_text(text)
    print(f"wrote {len(files)} scenarios to {HERE}")

if __name__ == "__main__":
    main()
