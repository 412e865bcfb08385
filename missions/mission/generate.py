"""Generate the full-mission scenarios (issue 4's measurement) in this folder (the YAML files are
committed; rerun after a change).

    python missions/mission/generate.py            # rewrites missions/mission/*.yaml

All scenarios are the thesis full mission (missions/thesis_full_mission.yaml) re-posed: a straight
path blocked by a finite wall (3 m high, 0.2 m thick, friction 0.4, restitution 0.1 unless a surface
variant says otherwise), the wall's nearer end 1 m
(along the wall) to the side of the point where the path crosses the face, and the final waypoint
3.5 m beyond that crossing; contact_policy slide. Geometry is built in a *wall frame* (x into the
wall = minus the face normal, y along the wall) and then the whole scene (start, path, wall, goal,
vehicle yaw) is rotated so that the wall has the requested *world* yaw (0, 30, 60, 90 deg), so no
axis is special. The thesis scene itself is wall yaw 90 (wall across a path to the north).

Parameters of a suite case (``m_w{wall yaw}_v{speed*10}_i{incidence}_{L|R}_y{vehicle yaw}``):

- incidence theta: angle between the path direction and the inward wall normal (0, 30, 60 deg).
  For theta > 0 the path heads toward the side of the wall's nearer end, so the final waypoint
  (3.5 m along the path beyond the crossing) lies on that side and SLIDE goes that way.
- side L/R: the side (wall-frame -y / +y; with wall yaw 90 that is west / east) of the nearer end.
  At theta = 0 the goal would lie straight behind the wall (the pipeline's tie-break then decides),
  so the path gets a dogleg: waypoint 1 3.5 m beyond the crossing on the straight path, waypoint 2
  (final) 1 m farther toward the nearer end: the slide direction is determined by the goal.
- impact speed v (0.5, 1.0, 1.5, 2.0 m/s): the commanded speed; the start is placed so that the CoM
  flies max(3.6 m, v^2/(2a) + 2 m + 0.5 s * v) before the leading cage point touches the face (the
  thesis' 3.6 m at 1 m/s: the reference holds the speed for >= 2 m before the impact).
- vehicle yaw relative to the path (0 or 45 deg): a face or a corner leads.

The far end of the wall extends 2 m plus the lateral offset of the contact beyond the crossing on
the other side, so the first touch is on the face, not at an end. The time limit is the expected
impact time + 32 s + 4.5 m / v + 4 s per metre of extra slide (the thesis mission needs ~28 s after the
impact at 1 m/s; the margin covers the slower final leg and the longer slide at oblique incidence).

Also written: thesis variants (``thesis_w{yaw}``: the exact thesis geometry rotated, goal straight
behind the wall so the tie-break decides, ``thesis_mirror``: nearer end on the other side, i.e. the
tie-break slides the long way, ``thesis_yaw45``), and the long wall (``longwall_*``): the nearer
end 40 m away, impossible to pass in the time limit: success there is *safe*: no crash, tilt < 45
deg, no floor contact, airborne at the end (``longwall_w30``: the time limit ends mid-SLIDE;
``longwall_timeout_w60``: a 100 s limit so SLIDE's 60 s escalation to HOLD happens).
The suite is a representative grid (every speed x incidence x side, each at two of the four wall
yaws, the vehicle yaw alternating), not the full product.

Surface variants (``s_{surface}_w{wall yaw}_v{speed*10}_i{incidence}_{L|R}_y{vehicle yaw}``): two
suite cases (SURFACE_CASES: wall yaw 30, 1.0 m/s, incidence 30, L, vehicle yaw 0; wall yaw 60, 1.5 m/s,
incidence 60, R, vehicle yaw 45) on each wall surface of SURFACES (name -> friction, restitution:
slick 0.15/0.1, grippy 0.8/0.1, bouncy 0.4/0.4), same geometry and time limit as the grid.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

HERE = Path(__file__).resolve().parent
ACCEL = 2.0
HALF = 0.4  # cage half-size
ALT_D = -1.5
MISSION_START_S = 14.0  # PX4-like start: EKF ready 5-8 s after boot, arm, take-off, prestream
NEAR_END_M = 1.0  # nearer wall end beyond the path crossing, along the wall
FAR_END_M = 2.0  # other end, beyond the crossing (plus the contact's lateral offset)
BEYOND_M = 3.5  # final waypoint beyond the crossing, along the path
DOGLEG_M = 1.0  # theta = 0: final waypoint this far toward the nearer end
MIN_RUN_M = 3.6  # thesis: CoM travel to first touch at 1 m/s
WALL = {"height_m": 3.0, "thickness_m": 0.2, "friction": 0.4, "restitution": 0.1}
WALL_YAWS = (0, 30, 60, 90)
SPEEDS = (0.5, 1.0, 1.5, 2.0)
INCIDENCES = (0, 30, 60)
SIDES = ("L", "R")
SURFACES = {"slick": (0.15, 0.1), "grippy": (0.8, 0.1), "bouncy": (0.4, 0.4)}  # name -> (friction, restitution)
SURFACE_CASES = ((30, 1.0, 30, "L", 0), (60, 1.5, 60, "R", 45))  # (wall yaw, speed, incidence, side, vehicle yaw)


def _fmt(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".") if abs(x) > 5e-4 else "0"


def _rot(p: tuple[float, float], rho: float) -> tuple[float, float]:
    c, s = math.cos(rho), math.sin(rho)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def case(name: str, wall_yaw: float, v: float, theta: float, side: str, yaw_rel: float, *, tie_break: bool = False,
         near_m: float = NEAR_END_M, limit_s: float | None = None, description: str = "",
         friction: float = WALL["friction"], restitution: float = WALL["restitution"], surface: str = "") -> str:
    sgn = -1.0 if side == "L" else 1.0  # wall-frame y of the nearer end
    th = math.radians(theta)
    phi = sgn * th  # path yaw in the wall frame (x = into the wall)
    d = (math.cos(phi), math.sin(phi))
    veh_yaw = phi + math.radians(yaw_rel)
    ext = max(math.cos(veh_yaw) * cx - math.sin(veh_yaw) * cy for cx in (-HALF, HALF) for cy in (-HALF, HALF))
    d_before = ext / math.cos(th)  # CoM distance along the path from first touch to the face crossing
    x_run = max(MIN_RUN_M, v * v / (2 * ACCEL) + 2.0 + 0.5 * v)
    L = x_run + d_before
    x_face = L * math.cos(th)  # start at the wall-frame origin... shifted below so the crossing is (x_face, 0)
    start = (0.0, -L * math.sin(phi))
    cross = (x_face, 0.0)
    lat = d_before * math.sin(th)  # contact CoM lateral offset from the crossing (toward -sgn)
    y_near, y_far = sgn * near_m, -sgn * (FAR_END_M + lat)
    t = WALL["thickness_m"]
    centre = (x_face + t / 2, 0.5 * (y_near + y_far))
    length = abs(y_near - y_far)
    if tie_break:  # the thesis: goal straight behind the wall (only for theta = 0)
        wps = [(cross[0] + BEYOND_M + 0.7, cross[1])] if theta == 0 else [(cross[0] + BEYOND_M * d[0], BEYOND_M * d[1])]
    elif theta == 0:
        w1 = (cross[0] + BEYOND_M, 0.0)
        wps = [w1, (w1[0], sgn * DOGLEG_M)]
    else:
        wps = [(cross[0] + BEYOND_M * d[0], BEYOND_M * d[1])]
    d_acc = v * v / (2 * ACCEL)
    t_impact = MISSION_START_S + v / ACCEL + (x_run - d_acc) / v
    if limit_s is None:
        limit_s = math.ceil(t_impact + 32.0 + 4.5 / v + 4.0 * lat)
    rho = math.radians(wall_yaw - 90.0)
    S, C = _rot(start, rho), _rot(centre, rho)
    W = [_rot(w, rho) for w in wps]
    yaw_w = math.degrees(veh_yaw + rho)
    yaw_w = (yaw_w + 180.0) % 360.0 - 180.0
    desc = description or (f"Wall at world yaw {wall_yaw:g} deg, impact at {v:g} m/s, incidence {theta:g} deg, "
                           f"nearer end {near_m:g} m to the {'left' if side == 'L' else 'right'} (wall frame), "
                           f"vehicle yaw {yaw_rel:g} deg to the path"
                           + (f", {surface} wall (friction {friction:g}, restitution {restitution:g})" if surface
                              else "") + ".")
    desc += f" Expected first touch near t = {t_impact:.1f} s."
    wp_lines = "\n".join(f"    - {{position_m: [{_fmt(w[0])}, {_fmt(w[1])}, {ALT_D}], speed_m_s: {v:g}, "
                         f"yaw_deg: {_fmt(yaw_w)}}}" for w in W)
    return f"""# Generated by missions/mission/generate.py: do not edit by hand, rerun it.
name: {name}
description: "{desc}"
vehicle: ../../config/x8_coaxial.yaml
world:
  floor: {{friction: 0.8}}
  walls:
    - {{name: wall, position_m: [{_fmt(C[0])}, {_fmt(C[1])}], yaw_deg: {_fmt(wall_yaw)}, length_m: {_fmt(length)}, height_m: {_fmt(WALL['height_m'])}, thickness_m: {_fmt(t)}, friction: {friction}, restitution: {restitution}}}
start: {{position_m: [{_fmt(S[0])}, {_fmt(S[1])}], yaw_deg: {_fmt(yaw_w)}}}
mission:
  takeoff_altitude_m: 1.5
  max_accel_m_s2: {ACCEL}
  contact_policy: slide
  waypoints:
{wp_lines}
sim:
  time_limit_s: {limit_s:g}
  seed: 1
"""


def main() -> None:
    for old in HERE.glob("*.yaml"):
        old.unlink()
    files: dict[str, str] = {}
    # thesis variants: the thesis geometry (wall yaw 90 = missions/thesis_full_mission.yaml's layout)
    for wy in WALL_YAWS:
        files[f"thesis_w{wy:02d}"] = case(f"thesis_w{wy:02d}", wy, 1.0, 0, "L", 0, tie_break=True, limit_s=68,
                                          description=f"Thesis full mission rotated to wall yaw {wy} deg (goal "
                                                      "straight behind the wall: the tie-break slides to the near end).")
    files["thesis_mirror"] = case("thesis_mirror", 90, 1.0, 0, "R", 0, tie_break=True, limit_s=68,
                                  description="Thesis full mission mirrored: nearer end east, goal straight behind, "
                                              "the tie-break slides west the long way (2 m).")
    files["thesis_yaw45"] = case("thesis_yaw45", 90, 1.0, 0, "L", 45, tie_break=True, limit_s=68,
                                 description="Thesis full mission with the vehicle yawed 45 deg (a corner leads).")
    # suite: every speed x incidence x side at two wall yaws, vehicle yaw alternating
    for j, (v, th) in enumerate(itertools.product(SPEEDS, INCIDENCES)):
        for si, side in enumerate(SIDES):
            for k in range(2):
                wy = WALL_YAWS[(j + si + 2 * k) % 4]
                yaw_rel = 45 if (j + k + si) % 2 else 0
                name = f"m_w{wy:02d}_v{round(v * 10):02d}_i{th:02d}_{side}_y{yaw_rel:02d}"
                files[name] = case(name, wy, v, th, side, yaw_rel)
    for surface, (mu, e) in SURFACES.items():
        for wy, v, th, side, yaw_rel in SURFACE_CASES:
            name = f"s_{surface}_w{wy:02d}_v{round(v * 10):02d}_i{th:02d}_{side}_y{yaw_rel:02d}"
            files[name] = case(name, wy, v, th, side, yaw_rel, friction=mu, restitution=e, surface=surface)
    files["longwall_w30"] = case("longwall_w30", 30, 1.0, 0, "R", 0, near_m=40.0,
                                 description="Wall too long to pass: nearer end 40 m to the side; the time limit "
                                             "ends mid-SLIDE. Success = safe: no crash, tilt < 45 deg, no floor "
                                             "contact, airborne at the end.")
    files["longwall_timeout_w60"] = case("longwall_timeout_w60", 60, 1.0, 0, "L", 0, near_m=40.0, limit_s=108,
                                         description="Wall too long to pass, 100 s limit: SLIDE's 60 s timeout "
                                                     "escalates to HOLD. Success = safe hover at the end.")
    for name, text in files.items():
        (HERE / f"{name}.yaml").write_text(text)
    print(f"wrote {len(files)} scenarios to {HERE}")


if __name__ == "__main__":
    main()
