"""Mission path reference: straight segments with trapezoidal speed profiles.

Starting at ``p0_ned`` (where OFFBOARD begins), the reference runs a straight segment
to each waypoint in turn. On each segment the speed ramps up at
``mission.max_accel_m_s2`` (or less where the vehicle's tilt limit and drag allow less:
:class:`AccelBudget`) to the waypoint's ``speed_m_s`` (or less on short
segments: triangular profile) and back down to rest at the waypoint. Yaw moves from
the previous yaw toward the waypoint's ``yaw_rad`` (shortest way; ``None`` keeps the
current yaw) at exactly ``mission.max_yaw_rate_rad_s`` from the segment start until it
arrives. A segment lasts until both position and yaw have arrived, then the
waypoint's ``hold_s``. After the last segment the reference holds the last waypoint
and reports ``finished``.

Pure and deterministic: segments are precomputed; :meth:`MissionReference.sample`
is a bisection plus a few float operations.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

from companion.config import Mission, TrackingGains, Vehicle
from companion.maths.rotations import wrap_pi
from companion.maths.vehicle import GRAVITY_M_S2, DragPerMass, drag_per_mass

Vec3 = tuple[float, float, float]
_ZERO: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class RefSample:
    p_ned: Vec3
    v_ned: Vec3
    a_ned: Vec3
    yaw_rad: float
    yaw_rate: float  # rad/s
    segment_index: int  # -1 before start is impossible; len(segments) when finished
    finished: bool


def hold_sample(p_ned: Vec3, yaw_rad: float, segment_index: int = -1, finished: bool = False) -> RefSample:
    """A reference that holds a point and a heading."""
    return RefSample(p_ned, _ZERO, _ZERO, yaw_rad, 0.0, segment_index, finished)


@dataclass(frozen=True, slots=True)
class AccelBudget:
    """The acceleration a segment may ask of the vehicle: with the vehicle file's drag at the segment's
    speed, the horizontal acceleration keeps the tilt within ``tilt_rad`` (the tracking tilt limit times
    ``tracking.reference_tilt_fraction``: the rest is left to the feedback). A mission that asks for more
    (a fast, draggy vehicle) gets a slower ramp instead of a reference the vehicle cannot follow; never
    less than ``min_fraction`` of the mission's own acceleration (a speed whose drag alone exceeds the
    budget keeps that much)."""

    tilt_rad: float
    drag: DragPerMass
    min_fraction: float = 0.25

    @classmethod
    def for_vehicle(cls, vehicle: Vehicle, gains: TrackingGains) -> AccelBudget:
        return cls(float(gains.max_tilt_rad) * float(gains.reference_tilt_fraction), drag_per_mass(vehicle))

    def accel_m_s2(self, unit: Vec3, speed_m_s: float, accel_m_s2: float) -> float:
        uh = math.sqrt(unit[0] * unit[0] + unit[1] * unit[1])
        if uh <= 1e-9:
            return accel_m_s2
        budget = GRAVITY_M_S2 * math.tan(self.tilt_rad) - self.drag.horizontal_m_s2(speed_m_s * unit[0],
                                                                                   speed_m_s * unit[1])
        cap = budget / uh
        if cap >= accel_m_s2:
            return accel_m_s2
        return max(cap, self.min_fraction * accel_m_s2)


@dataclass(frozen=True, slots=True)
class _Segment:
    t_start: float  # relative to t0
    start: Vec3
    unit: Vec3  # direction (zero for a zero-length segment)
    length: float
    v_peak: float
    accel: float
    t_acc: float  # duration of the acceleration (= deceleration) phase
    t_cruise: float
    t_move: float  # position motion duration
    yaw_start: float
    yaw_delta: float  # signed, |yaw_delta| <= pi
    yaw_rate: float  # signed constant rate while turning
    t_yaw: float
    t_end: float  # relative to t0, after hold

    def distance(self, tau: float) -> tuple[float, float, float]:
        """(s, v, a) along the segment at time tau since segment start."""
        if tau >= self.t_move or self.length <= 0.0:
            return self.length, 0.0, 0.0
        a = self.accel
        if tau < self.t_acc:
            return 0.5 * a * tau * tau, a * tau, a
        d_acc = 0.5 * a * self.t_acc * self.t_acc
        tc = tau - self.t_acc
        if tc < self.t_cruise:
            return d_acc + self.v_peak * tc, self.v_peak, 0.0
        td = tc - self.t_cruise
        return d_acc + self.v_peak * self.t_cruise + self.v_peak * td - 0.5 * a * td * td, self.v_peak - a * td, -a


class MissionReference:
    def __init__(self, mission: Mission, p0_ned: Vec3, yaw0_rad: float, t0_s: float,
                 budget: AccelBudget | None = None):
        self.mission = mission  # the waypoints this reference flies (after a contact: the remaining ones)
        self.t0_s = float(t0_s)
        self.p0_ned = (float(p0_ned[0]), float(p0_ned[1]), float(p0_ned[2]))
        self.yaw0_rad = float(yaw0_rad)
        acc_mission = float(mission.max_accel_m_s2)
        self.capped_segments = 0  # segments whose acceleration the budget lowered
        yaw_rate_max = float(mission.max_yaw_rate_rad_s)
        segs: list[_Segment] = []
        t = 0.0
        start = self.p0_ned
        yaw = wrap_pi(self.yaw0_rad)
        for wp in mission.waypoints:
            end = (float(wp.position_m[0]), float(wp.position_m[1]), float(wp.position_m[2]))
            d = (end[0] - start[0], end[1] - start[1], end[2] - start[2])
            length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
            if length > 1e-9:
                unit = (d[0] / length, d[1] / length, d[2] / length)
                acc = acc_mission if budget is None else budget.accel_m_s2(unit, float(wp.speed_m_s), acc_mission)
                self.capped_segments += acc < acc_mission
                v_peak = min(float(wp.speed_m_s), math.sqrt(acc * length))
                t_acc = v_peak / acc
                t_cruise = max(0.0, (length - v_peak * t_acc) / v_peak)
                t_move = 2.0 * t_acc + t_cruise
            else:
                acc = acc_mission
                unit, length, v_peak, t_acc, t_cruise, t_move = _ZERO, 0.0, 0.0, 0.0, 0.0, 0.0
            if wp.yaw_rad is None:
                dyaw = 0.0
            else:
                dyaw = wrap_pi(float(wp.yaw_rad) - yaw)
            t_yaw = abs(dyaw) / yaw_rate_max if yaw_rate_max > 0 else 0.0
            rate = math.copysign(yaw_rate_max, dyaw) if dyaw != 0.0 else 0.0
            dur = max(t_move, t_yaw) + float(wp.hold_s)
            segs.append(_Segment(t, start, unit, length, v_peak, acc, t_acc, t_cruise, t_move, yaw, dyaw, rate, t_yaw, t + dur))
            t += dur
            start = end
            yaw = wrap_pi(yaw + dyaw)
        self.segments: tuple[_Segment, ...] = tuple(segs)
        self._starts = [s.t_start for s in segs]
        self.duration_s = t
        self.final_p_ned: Vec3 = start
        self.final_yaw_rad = yaw

    def sample(self, t_s: float) -> RefSample:
        tau = t_s - self.t0_s
        if tau >= self.duration_s:
            return RefSample(self.final_p_ned, _ZERO, _ZERO, self.final_yaw_rad, 0.0, len(self.segments), True)
        if tau < 0.0:
            tau = 0.0
        i = bisect.bisect_right(self._starts, tau) - 1
        if i < 0:
            i = 0
        sg = self.segments[i]
        ts = tau - sg.t_start
        s, v, a = sg.distance(ts)
        ux, uy, uz = sg.unit
        p = (sg.start[0] + ux * s, sg.start[1] + uy * s, sg.start[2] + uz * s)
        if ts < sg.t_yaw:
            yaw = wrap_pi(sg.yaw_start + sg.yaw_rate * ts)
            yaw_rate = sg.yaw_rate
        else:
            yaw = wrap_pi(sg.yaw_start + sg.yaw_delta)
            yaw_rate = 0.0
        return RefSample(p, (ux * v, uy * v, uz * v), (ux * a, uy * a, uz * a), yaw, yaw_rate, i, False)
