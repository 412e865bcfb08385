"""The contact mode manager: walks the tables of :mod:`companion.modes.transitions`. Pure.

Modes (:class:`~companion.modes.interface.ContactMode`) and their laws: STABILIZE and HOLD
(:mod:`companion.modes.stabilize`), RETREAT, APPROACH, SLIDE, RESUME (:mod:`companion.modes.retreat`,
``approach``, ``slide``, ``resume``). By ``mission.contact_policy`` after STABILIZE:

- ``hold``: HOLD (hover where STABILIZE ended);
- ``abort``: an ``abort`` event and a hand-back (the companion stops commanding and requests the FC's
  hold mode, AUTO.LOITER, until it is confirmed); HOLD meanwhile;
- ``slide`` (thesis full mission, DESIGN.md 7): RETREAT (from the detection's contact point along its
  planar normal) -> APPROACH (the face RETREAT chose, sliding direction toward the remaining path)
  -> SLIDE (online wall map, :mod:`companion.modes.wallfeed`) -> wall passed -> RESUME (rejoin,
  :mod:`companion.modes.rejoin`) -> NOMINAL on a new mission reference through the remaining
  waypoints. SLIDE's reset goes back to APPROACH with a fresh wall map.

Every mode is activated with the previous command (bumpless); the wall map is logged as a
``wall_map`` event when the wall is passed, when it is reset and when SLIDE escalates.
"""

from __future__ import annotations

import math

from companion.config import CompanionConfig, Mission, Vehicle
from companion.contact.wallmap import WallMap
from companion.types import AttitudeCommand
from companion.maths.rotations import yaw_of
from companion.maths.vehicle import thrust_curve
from companion.mission.reference import AccelBudget, MissionReference
from companion.modes import events
from companion.modes.approach import Approach
from companion.modes.detour import cage_half_diagonal_m, detour_mission
from companion.modes.interface import ContactMode, ModeInputs, ModeOutput, ModeStatus, PipelineOut
from companion.modes.rejoin import RejoinPlanner
from companion.modes.resume import Resume
from companion.modes.retreat import Retreat
from companion.modes.shaper import KinState, Vec2
from companion.modes.slide import Slide, slide_direction
from companion.modes.stabilize import Hold, Stabilizer
from companion.modes.transitions import (AFTER_STABILIZE, FAILURES, HANDBACK_POLICIES, LIMITS, MAX_RETREAT_CONTACTS,
                                         ON_CONTACT, ORDER, RETREAT_IGNORED_CHANNELS, TRANSITIONS, Act, Rule)
from companion.modes.wallfeed import WallMapFeeder

M = ContactMode
SLIDE_DIAG_PERIOD_S = 0.5  # the slide_diag event at most this often (FC time)
DETOUR_BACKOFF_TOL_M = 0.1  # the detour's back-off leg is over this close to its clearance
STABILIZE_STRICT_FRAC = 0.5  # STABILIZE's exit test is the thesis's for this fraction of pipeline.stabilize_timeout_s
HEADING_MIN_SPEED_M_S = 0.1  # slower than this before a contact, the vehicle had no heading (hovering)
_RANK = {m: i for i, m in enumerate(ORDER)}


class ModeManager:
    """The current contact mode, its laws and the table walk; fed one :class:`ModeInputs` per sample."""

    def __init__(self, vehicle: Vehicle, mission: Mission, cfg: CompanionConfig):
        self.vehicle, self.mission, self.cfg, self.pcfg = vehicle, mission, cfg, cfg.pipeline
        # the thesis's exit test for the first half of the timeout, then the relaxed one (Stabilizer.stable)
        self.stabilizer = Stabilizer(vehicle, cfg.stabilize, thrust_curve(vehicle),
                                     relax_after_s=STABILIZE_STRICT_FRAC * cfg.pipeline.stabilize_timeout_s)
        curve = self.stabilizer.curve
        self.face_half_m = 0.5 * float(vehicle.cage.size_m[0])
        self.wallmap = WallMap(cfg.wall_map)
        self.retreat = Retreat(vehicle, cfg.retreat, curve)
        self.approach = Approach(vehicle, cfg.approach, curve, math.atan(cfg.impact.mu_max))
        self.feeder = WallMapFeeder(self.wallmap, self.face_half_m, cfg.approach, cfg.pipeline, self.approach.f_touch_n)
        self.slide = Slide(vehicle, cfg.slide, curve)
        self.budget = AccelBudget.for_vehicle(vehicle, cfg.tracking)
        self.rejoin = RejoinPlanner(self.wallmap, self.face_half_m, cfg.pipeline, cfg.resume.rejoin_tol_m)
        self.resume = Resume(vehicle, cfg.resume, curve, self.rejoin)
        self.hold = Hold()
        self.modes = {M.STABILIZE: self.stabilizer, M.RETREAT: self.retreat, M.APPROACH: self.approach,
                      M.SLIDE: self.slide, M.RESUME: self.resume, M.HOLD: self.hold}
        self.mode = M.NOMINAL
        self.t_mode = 0.0  # FC time the current mode was entered
        self.limit_extra_s = 0.0  # added to the current mode's time limit (RESUME: the way to the rejoin point)
        self.handed_back = False  # HOLD's hand-back requested (once)
        self.retreat_contacts = 0  # contacts met while retreating in this episode
        self.contact_point: tuple[float, float, float] | None = None  # the episode's contact (pipeline)
        self.contact_normal: tuple[float, float, float] | None = None
        self.z_hold = 0.0
        self.direction = 1
        self.next_slide_diag = -math.inf
        self.reversed = False  # SLIDE reversed once in this episode
        # the unit horizontal velocity the vehicle had in free flight (NOMINAL, RESUME) just before the episode's
        # contact, None below HEADING_MIN_SPEED_M_S: the path's way along a wall whose far side the goal is
        # straight behind (slide_direction's tie-break)
        self.heading_xy: Vec2 | None = None
        self._v_free_xy: Vec2 = (0.0, 0.0)
        self.detours = 0  # detours started in this mission
        self._backoff: tuple | None = None  # the detour's first leg: (contact point xy, normal xy, clearance m, end s)
        self.detour_clearance_m = cage_half_diagonal_m(vehicle.cage.size_m) + cfg.pipeline.detour_margin_m

    def takes_fresh_contact(self, channel: str | None = None, p_ned=None, now: float | None = None) -> bool:
        """A contact onset now starts (or restarts) an episode: its point and normal are the ones used.
        While retreating only a contact the force channel saw restarts it (``channel`` "force" or
        "both"; None: not known, taken as force): a moment-only detection (a light re-touch of the same
        obstacle, the cage turning against it) gives no usable force direction for a new normal."""
        if self.mode in (M.NOMINAL, M.RESUME):  # held on a back-off leg: by something else (the obstacle left
            return channel == "held" or not self.backing_off(p_ned, now)  # behind pushes the way it goes)
        return (self.mode == M.RETREAT and self.retreat_contacts < MAX_RETREAT_CONTACTS
                and channel not in RETREAT_IGNORED_CHANNELS)

    # ------------------------------------------------------------------ the table walk
    def step(self, now: float, inp: ModeInputs, onset: bool, mission_ref: MissionReference | None,
             out: PipelineOut, onset_channel: str | None = None) -> None:
        state = KinState(inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd)
        if not onset and self.mode in (M.NOMINAL, M.RESUME):
            self._v_free_xy = (inp.v_ned[0], inp.v_ned[1])
        if onset and self.takes_fresh_contact(onset_channel, inp.p_ned, now):
            rule = ON_CONTACT[self.mode]
            if self.mode == M.RETREAT:
                self.retreat_contacts += 1
                self._set_mode(now, M.STABILIZE, out, rule.why, {"retreat_contacts": self.retreat_contacts})
            else:
                self._set_mode(now, M.STABILIZE, out, rule.why)
                self.retreat_contacts = 0
                self.reversed = False
                vx, vy = self._v_free_xy
                sp = math.hypot(vx, vy)
                self.heading_xy = (vx / sp, vy / sp) if sp >= HEADING_MIN_SPEED_M_S else None
            self.stabilizer.activate(now, state, inp.last_cmd)
        while self.mode != M.NOMINAL:
            mode = self.mode
            mo = self._run(now, mode, inp, out)
            if mo.command is not None:
                out.command = mo.command
            if mo.reference is not None:
                out.ref = mo.reference
            if mo.blend is not None:
                out.blend = mo.blend
            rule = TRANSITIONS.get((mode, mo.status))
            if rule is None or not self._apply(now, rule, mo, state, out, mission_ref):
                return
            if self.mode == M.HOLD or _RANK[self.mode] <= _RANK[mode]:
                return

    def _run(self, now: float, mode: ContactMode, inp: ModeInputs, out: PipelineOut) -> ModeOutput:
        """The mode's update with the manager's time limit and per-mode side work."""
        limit = LIMITS.get(mode)
        over = limit is not None and now - self.t_mode > getattr(self.pcfg, limit.cfg_field) + self.limit_extra_s
        if over and limit.before:
            return ModeOutput(status=ModeStatus.TIMEOUT)
        if mode == M.SLIDE:
            self.feeder.feed(now, inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd, inp.est, self.slide.face,
                             inp.f_noise_n)
            inp = ModeInputs(inp.dt, inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd, inp.est,
                             self.wallmap.line(), inp.last_cmd, dist_ned=inp.dist_ned, f_noise_n=inp.f_noise_n)
        rev = self.approach.reversals
        mo = self.modes[mode].update(now, inp)
        if mode == M.APPROACH and self.approach.reversals != rev:  # a stalled touch turned the sliding direction
            events.approach_reversal(out, now, self.approach.s, self.approach.reversals)
        if over and mo.status not in FAILURES:
            mo.status = ModeStatus.TIMEOUT
        if mode == M.SLIDE and mo.status not in (ModeStatus.NO_COMMAND, ModeStatus.TIMEOUT) \
                and now >= self.next_slide_diag:
            self.next_slide_diag = now + SLIDE_DIAG_PERIOD_S
            events.slide_diag(out, now, mo.diag, self.wallmap.line(), self.wallmap.n_points)
        elif mode == M.RESUME and mo.diag is not None and mo.diag.rejoin_ned is not None:
            events.rejoin(out, now, mo.diag.rejoin_ned, mo.diag.rejoin_segment)
            # clear of the wall: the limit restarts, with the way to the rejoin point at RESUME's speed on top
            # (after a long slide the path can be metres away)
            self.limit_extra_s = (now - self.t_mode) + math.dist(inp.p_ned, mo.diag.rejoin_ned) / self.cfg.resume.v_rejoin_m_s
        return mo

    def _apply(self, now: float, rule: Rule, mo: ModeOutput, state: KinState, out: PipelineOut,
               mission_ref: MissionReference | None) -> bool:
        """One table row; True when a new mode was entered (it may run in this sample too)."""
        fields = {"limit_s": self._limit_s(), "sum_w": self.approach.sum_w,
                  "e_psi_deg": math.degrees(mo.diag.e_psi) if self.mode == M.SLIDE else 0.0}
        why = rule.why.format(**fields)
        if rule.act is Act.UNSAFE:
            out.unsafe = True
            return False
        if rule.act is Act.HANDBACK:
            if not self.handed_back:
                self.handed_back = True
                events.hold_timeout(out, now, self.pcfg.hold_timeout_s)
                out.handback = why
            return False
        if rule.act is Act.ESCALATE:
            self.escalate(now, state, out, why)
            return False
        if rule.log_map is not None:
            self.feeder.log(now, out, rule.log_map)
        if rule.act is Act.POLICY:
            return self._after_stabilize(now, state, mo.command, out)
        if rule.act is Act.DETOUR:
            return self._detour(now, state, out, why, mission_ref, beyond=mo.status == ModeStatus.PASSED)
        if rule.act is Act.REVERSE:
            return self._reverse_slide(now, state, mo.command, out, why, mission_ref)
        return self._enter(now, rule.to, state, mo.command, out, why, mission_ref)

    def _limit_s(self) -> float:
        limit = LIMITS.get(self.mode)
        return getattr(self.pcfg, limit.cfg_field) + self.limit_extra_s if limit is not None else 0.0

    # ------------------------------------------------------------------ entries
    def _after_stabilize(self, now: float, state: KinState, cmd: AttitudeCommand | None, out: PipelineOut) -> bool:
        policy = self.mission.contact_policy
        if AFTER_STABILIZE.get(policy) == M.RETREAT and self._enter_retreat(now, state, cmd, out):
            return True
        if policy in HANDBACK_POLICIES:
            events.abort(out, now)
            out.handback = HANDBACK_POLICIES[policy]
        self.to_hold(now, state, out, "stable: tilt and rates within bounds")
        return False

    def _enter(self, now: float, to: ContactMode, state: KinState, cmd: AttitudeCommand | None, out: PipelineOut,
               why: str, mission_ref: MissionReference | None) -> bool:
        if to == M.APPROACH:
            if self.mode == M.RETREAT:
                return self._enter_approach(now, state, cmd, out, self.retreat.n, self.retreat.face, why)
            line = self.wallmap.line()
            n = line.n_xy if line is not None else self.approach.n
            return self._enter_approach(now, state, cmd, out, n, self.slide.face, why)
        if to == M.SLIDE:
            return self._enter_slide(now, state, cmd, out, why)
        if to == M.RESUME:
            return self._enter_resume(now, state, cmd, out, mission_ref, why)
        return self._finish_resume(now, state, out, why)

    def _enter_retreat(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut) -> bool:
        p = state.p_ned
        point = self.contact_point
        n = self.contact_normal
        if n is None:
            events.start_failed(out, now, "no usable contact normal: hold")
            return False
        if point is None:  # no contact point: the cage face centre toward the obstacle
            point = (p[0] - self.face_half_m * n[0], p[1] - self.face_half_m * n[1], p[2])
        self.z_hold = p[2]
        if not self.retreat.activate(now, state, prev, point, n, self.z_hold):
            events.start_failed(out, now, "retreat could not start: hold")
            return False
        self._set_mode(now, M.RETREAT, out, "stable: tilt and rates within bounds", {
            "contact_point_ned": list(point), "normal_ned": list(n), "face": self.retreat.face,
            "yaw_target_deg": math.degrees(self.retreat.yaw_target)})
        return True

    def slide_direction(self, p_ned, n_xy) -> int:
        """+1 / -1 along t = (-n_y, n_x) toward the remaining mission path (the final waypoint), by
        :func:`companion.modes.slide.slide_direction` (a waypoint within 20 deg of straight behind the wall: the way
        the vehicle was heading before the episode's contact; without a heading, straight behind: +1)."""
        return slide_direction((-n_xy[1], n_xy[0]), p_ned, self.mission.waypoints[-1].position_m, self.heading_xy)

    def _enter_approach(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut,
                        n_xy, face: str, why: str) -> bool:
        self.direction = self.slide_direction(state.p_ned, n_xy)
        cp = self.contact_point if self.mode == M.RETREAT else None  # after RETREAT: the way back to that point
        if not self.approach.activate(now, state, prev, n_xy, self.direction, face, self.z_hold,
                                      None if cp is None else (cp[0], cp[1])):
            self.escalate(now, state, out, "approach could not start")
            return False
        self._set_mode(now, M.APPROACH, out, why, {"normal_ned": [n_xy[0], n_xy[1], 0.0], "face": face,
                                                   "direction": self.direction})
        return True

    def _enter_slide(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut,
                     why: str) -> bool:
        ap = self.approach
        n = ap.wall_normal()
        p = state.p_ned
        # toward the remaining path along the wall APPROACH found (the impact normal it started from can be tens
        # of degrees off, and with it the side chosen then); away from it once SLIDE was reversed in this episode
        self.direction = -self.slide_direction(p, n) if self.reversed else self.slide_direction(p, n)
        line, point = self.feeder.start(now, p, n, self.direction)
        # self.direction is along the approach's tangent (-n_y, n_x); SLIDE's along the line's own tangent
        same_tangent = line is not None and (line.t_xy[0] * -n[1] + line.t_xy[1] * n[0]) >= 0.0
        if line is None or not self.slide.activate(now, state, prev, line, self.direction * (1 if same_tangent else -1),
                                                   ap.face, self.z_hold):
            self.escalate(now, state, out, "slide could not start")
            return False
        self._set_mode(now, M.SLIDE, out, why, {
            "wall_yaw_deg": math.degrees(ap.wall_yaw()) if ap.wall_yaw() is not None else None,
            "normal_ned": [n[0], n[1], 0.0], "point_ned": [point[0], point[1], p[2]], "direction": self.direction})
        return True

    def _enter_resume(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut,
                      mission_ref: MissionReference | None, why: str) -> bool:
        if mission_ref is None:
            self.escalate(now, state, out, "no mission reference to resume")
            return False
        clear = self.rejoin.start(state.p_ned, yaw_of(state.q_ned_frd), self.approach.n, self.z_hold,
                                  self.mission, mission_ref, self.slide.u if self.mode == M.SLIDE else None)
        self.resume.activate(now, state, prev)
        self._set_mode(now, M.RESUME, out, why, {"clear_ned": list(clear)})
        return True

    def _finish_resume(self, now: float, state: KinState, out: PipelineOut, why: str) -> bool:
        ref, n_wps = self.rejoin.remaining_reference(now, state.p_ned, yaw_of(state.q_ned_frd), self.mission,
                                                     self.budget)
        out.new_reference = ref
        self._set_mode(now, M.NOMINAL, out, why, {"waypoints_left": n_wps, "duration_s": ref.duration_s})
        return True

    def backing_off(self, p_ned, now: float | None = None) -> bool:
        """On a detour's first leg, still short of the clearance from the obstacle it goes around, and for no
        longer than twice that leg takes at the detour speed: a contact there is that obstacle's, left behind
        (a detour after APPROACH timed out pressing on it starts in contact), not a new episode. Past the
        clearance or the time, the leg is over for good (a vehicle held short of it by something else must
        not press on into it with the tracking controller: 48 deg of tilt against a second wall)."""
        bo = self._backoff
        if bo is None or p_ned is None:
            return False
        (cx, cy), (nx, ny), c, t_end = bo
        if (nx * (p_ned[0] - cx) + ny * (p_ned[1] - cy) >= c - DETOUR_BACKOFF_TOL_M
                or (now is not None and now > t_end)):
            self._backoff = None
            return False
        return True

    def _reverse_slide(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut, why: str,
                       mission_ref: MissionReference | None) -> bool:
        """SLIDE blocked: the other way along the same wall line, once per episode; blocked again: around."""
        line = self.wallmap.line()
        if self.reversed or line is None:
            return self._detour(now, state, out, "slide blocked both ways: going around", mission_ref)
        u = self.slide.u
        direction = -1 if u[0] * line.t_xy[0] + u[1] * line.t_xy[1] >= 0.0 else 1  # against u, along the line's t
        if not self.slide.activate(now, state, prev, line, direction, self.slide.face, self.z_hold):
            return self._detour(now, state, out, "slide could not reverse: going around", mission_ref)
        self.reversed = True
        self.direction = -self.direction
        self.wallmap.set_direction(direction)
        self._set_mode(now, M.SLIDE, out, why, {"direction": self.direction, "u_ned": [self.slide.u[0], self.slide.u[1], 0.0]})
        return False  # SLIDE again: it runs from the next sample

    def _detour(self, now: float, state: KinState, out: PipelineOut, why: str,
                mission_ref: MissionReference | None, beyond: bool = False) -> bool:
        """Around the contact point on a new mission reference (:mod:`companion.modes.detour`), flown in NOMINAL;
        the safe hover without a reference, a normal, or detours left. ``beyond``: the vehicle is past the
        obstacle's plane (APPROACH passed): no back-off leg, and so no contact ignored on one."""
        pc = self.pcfg
        if mission_ref is None or self.detours >= pc.max_detours:
            self.escalate(now, state, out, f"{why}: no detour left" if mission_ref is not None else
                          f"{why}: no mission reference")
            return False
        p = state.p_ned
        if self.mode == M.SLIDE and self.wallmap.line() is not None:  # the wall where the vehicle touches it
            line = self.wallmap.line()
            n = line.n_xy
            d = line.signed_distance(p)
            point = (p[0] - d * n[0], p[1] - d * n[1])
        else:
            n = self.approach.n if self.mode == M.APPROACH else None
            cn = self.contact_normal
            if n is None and cn is not None and math.hypot(cn[0], cn[1]) > 0.0:
                h = math.hypot(cn[0], cn[1])
                n = (cn[0] / h, cn[1] / h)
            if n is None:
                self.escalate(now, state, out, f"{why}: no contact normal")
                return False
            cp = self.contact_point
            point = (cp[0], cp[1]) if cp is not None else (p[0] - self.face_half_m * n[0], p[1] - self.face_half_m * n[1])
        c = self.detour_clearance_m
        mission, pts, first = detour_mission(mission_ref, self.mission, p, point, n, self.z_hold, c, pc.detour_radius_m,
                                             c + pc.resume_wall_thickness_m, pc.detour_speed_m_s, beyond)
        self.detours += 1
        self._backoff = None if beyond else ((point[0], point[1]), (n[0], n[1]), c, now + 2.0 * c / pc.detour_speed_m_s)
        ref = MissionReference(mission, p, yaw_of(state.q_ned_frd), now, self.budget)
        out.new_reference = ref
        self._set_mode(now, M.NOMINAL, out, why, {
            "detour": self.detours, "contact_point_ned": [point[0], point[1], self.z_hold], "normal_ned": [n[0], n[1], 0.0],
            "back_off_ned": list(pts[0]), "sidestep_ned": list(pts[1]), "pass_ned": list(pts[2]),
            "first_waypoint": first, "duration_s": ref.duration_s})
        return True

    # ------------------------------------------------------------------ hold, escalation, reset
    def to_hold(self, now: float, state: KinState, out: PipelineOut, why: str) -> None:
        self.hold.activate(now, state)
        self._set_mode(now, M.HOLD, out, why)
        out.command = None
        out.ref = self.hold.ref

    def escalate(self, now: float, state: KinState, out: PipelineOut, why: str) -> None:
        """Safe hover in HOLD (SLIDE logs its wall map first)."""
        if self.mode == M.SLIDE:
            self.feeder.log(now, out, "escalation")
        events.escalation(out, now, self.mode, why)
        self.to_hold(now, state, out, why)

    def reset_after_failsafe(self, now: float, out: PipelineOut) -> None:
        """Back to NOMINAL after a telemetry failsafe (the FC held the vehicle meanwhile)."""
        self.handed_back = False
        if self.mode != M.NOMINAL:
            self._set_mode(now, M.NOMINAL, out, "telemetry failsafe recovered: the contact handling starts afresh")

    def _set_mode(self, now: float, mode: ContactMode, out: PipelineOut, why: str, data: dict | None = None) -> None:
        events.mode_change(out, now, self.mode, mode, why, data)
        self.mode = mode
        self.t_mode = now
        self.limit_extra_s = 0.0
