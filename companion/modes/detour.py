"""DETOUR: around an obstacle the slide sequence could not follow, on a new mission reference. Pure.

When APPROACH finds no wall along the contact normal (a thin pole hit off the face, a branch), is
not ready to slide in time (a corner, a wall it cannot square up to), or SLIDE is blocked both ways,
the mode manager flies around the contact point instead of hovering: a mission reference through

1. **back off**: straight out along the contact normal ``n`` until the vehicle centre is
   ``clearance`` from the contact point's plane (the cage's half-diagonal plus
   ``pipeline.detour_margin_m``), at the contact altitude;
2. **sidestep**: along the tangent toward the remaining path (the side of the mission's final
   waypoint; straight behind: ``+t``, the slide's tie-break) to ``max(detour_radius_m, 2 clearance)``
   beside the contact point;
3. **pass**: along ``-n`` until the cage is beyond the contact point's plane by ``clearance``
   plus ``pipeline.resume_wall_thickness_m``;

then the waypoints of the reference being flown from the segment closest to the pass point on
(the rest of the mission). From beyond the obstacle's plane (APPROACH ``passed``: it slipped past the face)
there is no back-off (it would go back by the obstacle, out of contact, with a contact on it ignored: a small
quad backing out under a branch it had slipped under was flipped by it): the sidestep starts where the vehicle
is, to the side of the contact point it is already on. The legs fly at ``pipeline.detour_speed_m_s``. The reference is flown
by the tracking controller in NOMINAL, so a contact on the way (a longer wall than the sidestep
clears) starts a new episode from its own point and normal.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.config import Mission, Waypoint
from companion.mission.reference import MissionReference
from companion.modes.rejoin import closest_point_on_path
from companion.modes.shaper import Vec2, Vec3
from companion.modes.slide import slide_direction


SIDE_TIE_M = 0.05  # beyond the obstacle, this close to the contact point along t: the goal's side


def detour_side(n_xy: Vec2, contact_xy: Sequence[float], goal_xy: Sequence[float]) -> int:
    """+1 / -1 along ``t = (-n_y, n_x)``: the side of the contact point the goal lies on (tie: +1)."""
    return slide_direction((-n_xy[1], n_xy[0]), contact_xy, goal_xy)


def detour_points(p_ned: Vec3, contact_xy: Sequence[float], n_xy: Vec2, side: int, z: float, clearance_m: float,
                  radius_m: float, beyond_m: float, back_off: bool = True) -> tuple[Vec3, Vec3, Vec3]:
    """The back-off, sidestep and pass points (NED, m) around ``contact_xy`` with unit normal ``n_xy``
    (from the obstacle toward the vehicle), on the ``side`` (+1 / -1 along ``(-n_y, n_x)``). ``back_off``
    False: the back-off point is where the vehicle is (the sidestep at its own depth along ``n``)."""
    nx, ny = n_xy
    tx, ty = -ny * side, nx * side
    cx, cy = float(contact_xy[0]), float(contact_xy[1])
    rel_n = nx * (p_ned[0] - cx) + ny * (p_ned[1] - cy)
    rel_t = tx * (p_ned[0] - cx) + ty * (p_ned[1] - cy)
    out_n = max(rel_n, clearance_m) if back_off else rel_n
    lateral = max(rel_t, radius_m, 2.0 * clearance_m)
    back = (cx + out_n * nx + rel_t * tx, cy + out_n * ny + rel_t * ty, z)
    side_pt = (cx + out_n * nx + lateral * tx, cy + out_n * ny + lateral * ty, z)
    passed = (cx - beyond_m * nx + lateral * tx, cy - beyond_m * ny + lateral * ty, z)
    return back, side_pt, passed


def detour_mission(mission_ref: MissionReference, fallback: Mission, p_ned: Vec3, contact_xy: Sequence[float],
                   n_xy: Vec2, z: float, clearance_m: float, radius_m: float, beyond_m: float,
                   speed_m_s: float, beyond_obstacle: bool = False) -> tuple[Mission, tuple[Vec3, Vec3, Vec3], int]:
    """The detour's mission: the three legs, then the waypoints of ``mission_ref``'s mission (``fallback``
    for a reference that does not carry one) from the segment closest to the pass point on. Returns the
    mission, the three points and the index of the first mission waypoint kept. ``beyond_obstacle``: the
    vehicle is past the obstacle's plane: no back-off, the side the vehicle is on (the goal's on a tie)."""
    mission = getattr(mission_ref, "mission", None) or fallback
    goal = mission.waypoints[-1].position_m
    side = detour_side(n_xy, contact_xy, goal)
    if beyond_obstacle:
        rel_t = -n_xy[1] * (p_ned[0] - contact_xy[0]) + n_xy[0] * (p_ned[1] - contact_xy[1])
        if abs(rel_t) > SIDE_TIE_M:
            side = 1 if rel_t > 0.0 else -1
    pts = detour_points(p_ned, contact_xy, n_xy, side, z, clearance_m, radius_m, beyond_m, not beyond_obstacle)
    _, seg = closest_point_on_path(pts[2], mission_ref)
    first = min(seg, len(mission.waypoints) - 1)
    legs = [Waypoint(position_m=pt, speed_m_s=speed_m_s) for pt in pts]
    return mission.model_copy(update={"waypoints": legs + list(mission.waypoints[first:])}), pts, first


def cage_half_diagonal_m(size_m: Sequence[float]) -> float:
    """Half the cage's horizontal diagonal (m): how far its corner reaches from the centre."""
    return 0.5 * math.hypot(float(size_m[0]), float(size_m[1]))
