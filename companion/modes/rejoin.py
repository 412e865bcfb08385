"""Rejoin planning for RESUME: where the vehicle goes after the wall end, and the remaining mission. Pure.

Two stages (DESIGN.md 7), after a slide a third before them (stage 0: a cage size on along the wall line, so
the cage's trailing half is past the wall's end too): first straight across the wall line until the whole cage is beyond a wall
up to ``pipeline.resume_wall_thickness_m`` thick (so the way to the path cannot clip the wall end),
then to the closest point of the mission path beyond the wall line, moved ``pipeline.resume_ahead_m``
along it. Once there, :meth:`RejoinPlanner.remaining_reference` is the new mission reference from the
current position through the waypoints not yet flown.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from companion.config import Mission, PipelineConfig
from companion.contact.wallmap import WallMap
from companion.mission.reference import AccelBudget, MissionReference, RefSample, hold_sample
from companion.maths.vectors import clamp
from companion.modes.shaper import Vec2, Vec3

PATH_SAMPLE_STEP_M = 0.05  # the mission path is searched for a rejoin point beyond the wall at most this apart
CLEAR_POINT_TOL_FACTOR = 2.0  # stage 1 -> 2 within this many rejoin_tol_m of the clear point

def closest_point_on_path(p_ned: Sequence[float], mission: MissionReference, from_segment: int = 0,
                          ahead_m: float = 0.0) -> tuple[Vec3, int]:
    """Closest point of the mission's remaining path (segments ``from_segment`` on) to ``p_ned``,
    moved ``ahead_m`` further along the path (within its segment): the rejoin point and its segment."""
    best_a, best_i, best_d = 0.0, -1, math.inf
    for i in range(max(0, from_segment), len(mission.segments)):
        sg = mission.segments[i]
        st, u = sg.start, sg.unit
        a = clamp((p_ned[0] - st[0]) * u[0] + (p_ned[1] - st[1]) * u[1] + (p_ned[2] - st[2]) * u[2], 0.0, sg.length)
        dd = math.dist(p_ned, (st[0] + a * u[0], st[1] + a * u[1], st[2] + a * u[2]))
        if dd < best_d - 1e-12:
            best_a, best_i, best_d = a, i, dd
    if best_i < 0:
        return mission.final_p_ned, len(mission.segments)
    sg = mission.segments[best_i]
    a = clamp(best_a + ahead_m, 0.0, sg.length)
    return (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2]), best_i


class RejoinPlanner:
    """The rejoin target of RESUME (``stage`` 1: clear of the wall, 2: on the path) and the mission
    reference RESUME hands back to NOMINAL."""

    def __init__(self, wallmap: WallMap, face_half_m: float, pcfg: PipelineConfig, rejoin_tol_m: float):
        self.wallmap = wallmap
        self.face_half_m = face_half_m
        self.pcfg = pcfg
        self.rejoin_tol_m = rejoin_tol_m
        self.stage = 0
        self.segment = 0  # the rejoin point's segment of the reference RESUME started from
        self.rejoin: RefSample | None = None
        self.rejoin_ned: Vec3 | None = None  # stage 2: the rejoin point on the path
        self._clear: RefSample | None = None  # stage 1's target
        self._mission: Mission | None = None
        self._mission_ref: MissionReference | None = None

    def start(self, p_ned: Vec3, yaw: float, n_fallback: Vec2, z_hold: float, mission: Mission,
              mission_ref: MissionReference, slide_u: Vec2 | None = None) -> Vec3:
        """Stage 1: the point straight across the wall line (``n_fallback`` without a line) beyond its
        assumed thickness, at the SLIDE altitude ``z_hold``, and a cage size further along the sliding
        direction ``slide_u`` when given (the wall end was passed by the face's edge: crossing the line
        straight from there clips the end with the cage's rear half)."""
        # the reference being flown holds the waypoints its segments index (after an earlier contact,
        # the remaining ones: not the whole mission's)
        self._mission, self._mission_ref = getattr(mission_ref, "mission", None) or mission, mission_ref
        line = self.wallmap.line()
        n = line.n_xy if line is not None else n_fallback
        d = line.signed_distance(p_ned) if line is not None else 0.0
        go = max(0.0, d + 2.0 * self.face_half_m + self.pcfg.resume_wall_thickness_m)
        ahead = 2.0 * self.face_half_m if slide_u is not None else 0.0
        u = slide_u if slide_u is not None else (0.0, 0.0)
        along = (p_ned[0] + ahead * u[0], p_ned[1] + ahead * u[1], z_hold)
        clear = (along[0] - go * n[0], along[1] - go * n[1], z_hold)
        self._clear = hold_sample(clear, yaw)
        # stage 0 (with a sliding direction): first a cage size on along the wall line, then across it: crossing
        # at once from where the face passed the end swept the cage's trailing half into the wall's end
        self.stage = 0 if slide_u is not None else 1
        self.rejoin = hold_sample(along, yaw) if self.stage == 0 else self._clear
        self.rejoin_ned = None
        return clear

    def target(self, p_ned: Vec3, yaw: float) -> tuple[RefSample, bool]:
        """The current target; True when this sample moved it to the path (stage 1 -> 2, close to the
        clear point): the waypoint's yaw, else the current yaw."""
        if self.stage == 0 and math.dist(p_ned, self.rejoin.p_ned) < CLEAR_POINT_TOL_FACTOR * self.rejoin_tol_m:
            self.stage, self.rejoin = 1, self._clear
            return self.rejoin, True  # a new target, not yet the path (rejoin_ned stays None)
        if self.stage == 1 and math.dist(p_ned, self.rejoin.p_ned) < CLEAR_POINT_TOL_FACTOR * self.rejoin_tol_m:
            point, seg = self.rejoin_point(p_ned, self._mission_ref)
            self.segment = seg
            wps = self._mission.waypoints
            wp_yaw = wps[min(seg, len(wps) - 1)].yaw_rad
            self.rejoin = hold_sample(point, yaw if wp_yaw is None else wp_yaw, seg)
            self.rejoin_ned = point
            self.stage = 2
            return self.rejoin, True
        return self.rejoin, False

    def rejoin_point(self, p_ned, mission_ref: MissionReference) -> tuple[Vec3, int]:
        """The closest point of the mission path *beyond the obstacle* (a cage half size plus the
        assumed wall thickness behind the mapped wall line, path sampled every 5 cm), moved
        ``pipeline.resume_ahead_m`` along its segment; without a wall line or such a point, the
        closest point of the whole path (:func:`closest_point_on_path`)."""
        line = self.wallmap.line()
        fallback = closest_point_on_path(p_ned, mission_ref, 0, self.pcfg.resume_ahead_m)
        if line is None:
            return fallback
        d_clear = -(self.face_half_m + self.pcfg.resume_wall_thickness_m)
        best: tuple[float, int, float] | None = None
        for i, sg in enumerate(mission_ref.segments):
            k_max = max(1, math.ceil(sg.length / PATH_SAMPLE_STEP_M))
            for k in range(k_max + 1):
                a = sg.length * k / k_max
                pt = (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2])
                if line.signed_distance(pt) > d_clear:
                    continue
                dd = math.dist(p_ned, pt)
                if best is None or dd < best[0]:
                    best = (dd, i, a)
        if best is None:
            return fallback
        _, i, a = best
        sg = mission_ref.segments[i]
        a = min(a + self.pcfg.resume_ahead_m, sg.length)
        return (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2]), i

    def remaining_reference(self, now: float, p_ned: Vec3, yaw: float, mission: Mission,
                            budget: AccelBudget) -> tuple[MissionReference, int]:
        """The mission reference from ``p_ned`` through the waypoints from the rejoin segment on, and
        how many waypoints that is."""
        mission = self._mission or mission
        wps = mission.waypoints[min(self.segment, len(mission.waypoints) - 1):]
        remaining = mission.model_copy(update={"waypoints": list(wps)})
        return MissionReference(remaining, p_ned, yaw, now, budget), len(wps)
