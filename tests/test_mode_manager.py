"""The contact mode manager's table (companion.modes.manager / transitions) without a simulation.

The laws are replaced by scripted fakes (a status per mode), so each test checks one row of the
table: the transition, its events and its texts, the escalations, the time limits and the policies.
No wall-clock timing: FC time is synthetic.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion.config import CompanionConfig, Mission, Waypoint, load_vehicle
from companion.types import AttitudeCommand
from companion.maths.vehicle import GRAVITY_M_S2, thrust_curve
from companion.mission.reference import MissionReference
from companion.modes.interface import ContactMode, ModeInputs, ModeOutput, ModeStatus, PipelineOut
from companion.modes.manager import ModeManager
from companion.modes.resume import ResumeDiag
from companion.modes.slide import SlideDiag
from companion.modes.transitions import LIMITS, MAX_RETREAT_CONTACTS, TRANSITIONS, Act

ROOT = Path(__file__).resolve().parents[1]
VEH = load_vehicle(ROOT / "config/x8_coaxial.yaml")
CFG = CompanionConfig()
W = VEH.mass_kg * GRAVITY_M_S2
M, S = ContactMode, ModeStatus
DT = 0.004
P = (0.0, 0.0, -1.5)
Q0 = (1.0, 0.0, 0.0, 0.0)
V0 = (0.0, 0.0, 0.0)
LAST = AttitudeCommand(Q0, thrust_curve(VEH).normalized(W), W, 0.0)  # the core's previous command


def mission(policy: str = "slide") -> Mission:
    return Mission(contact_policy=policy, waypoints=[Waypoint(position_m=(0.0, 0.0, -1.5), speed_m_s=1.0),
                                                     Waypoint(position_m=(6.0, 0.0, -1.5), speed_m_s=1.0)])


class FakeMode:
    """A mode whose update returns a scripted status (and a command unless NO_COMMAND)."""

    def __init__(self, name: str, diag=None):
        self.name = name
        self.status = S.RUNNING
        self.can_start = True
        self.cmd = AttitudeCommand(Q0, 0.5, W, 0.0)
        self.diag = diag
        self.activations: list[tuple] = []
        self.updates: list[float] = []
        self.n, self.face, self.yaw_target, self.sum_w = (-1.0, 0.0), "+x", 0.0, 7.0
        self.u = (0.0, 1.0)  # SLIDE's sliding direction
        self.s, self.reversals = 1, 0  # APPROACH's sliding direction and its stall reversals

    def activate(self, now, state, last_cmd, *args) -> bool:
        self.activations.append((now, last_cmd, args))
        return self.can_start

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        self.updates.append(now)
        cmd = None if self.status is S.NO_COMMAND or self.name in ("resume", "hold") else self.cmd
        return ModeOutput(cmd, None, self.status, self.diag)

    def wall_normal(self):
        return self.n

    def wall_yaw(self):
        return 0.0


def manager(policy: str = "slide") -> tuple[ModeManager, dict[str, FakeMode]]:
    mgr = ModeManager(VEH, mission(policy), CFG)
    fakes = {"stabilizer": FakeMode("stabilizer"), "retreat": FakeMode("retreat"), "approach": FakeMode("approach"),
             "slide": FakeMode("slide", SlideDiag(e_psi=math.radians(40.0))), "resume": FakeMode("resume", ResumeDiag())}
    for k, f in fakes.items():
        setattr(mgr, k, f)
    mgr.modes.update({M.STABILIZE: fakes["stabilizer"], M.RETREAT: fakes["retreat"], M.APPROACH: fakes["approach"],
                      M.SLIDE: fakes["slide"], M.RESUME: fakes["resume"]})
    mgr.contact_normal = (-1.0, 0.0, 0.0)
    mgr.contact_point = (0.4, 0.0, -1.5)
    return mgr, fakes


def ref() -> MissionReference:
    return MissionReference(mission(), P, 0.0, 0.0)


def step(mgr: ModeManager, now: float, onset: bool = False, mission_ref: MissionReference | None = None,
         channel: str | None = None) -> PipelineOut:
    out = PipelineOut()
    mgr.step(now, ModeInputs(DT, P, V0, Q0, V0, None, None, LAST), onset, mission_ref, out, channel)
    return out


def kinds(out: PipelineOut) -> list[str]:
    return [e.kind for e in out.events]


def mode_texts(out: PipelineOut) -> list[str]:
    return [e.text for e in out.events if e.kind == "mode"]


def escalations(out: PipelineOut) -> list[str]:
    return [e.text for e in out.events if e.kind == "escalation"]


def drive_to(mgr: ModeManager, fakes: dict[str, FakeMode], target: ContactMode, t: float = 1.0) -> float:
    """From NOMINAL through the slide sequence to ``target`` (each step one sample); returns the time."""
    chain = [(M.STABILIZE, "stabilizer"), (M.RETREAT, "retreat"), (M.APPROACH, "approach"), (M.SLIDE, "slide"),
             (M.RESUME, "resume")]
    step(mgr, t, onset=True, mission_ref=ref())
    for mode, name in chain:
        if mgr.mode == target:
            return t
        assert mgr.mode == mode
        fakes[name].status = S.DONE
        t += DT
        step(mgr, t, mission_ref=ref())
        fakes[name].status = S.RUNNING
        if mode == M.SLIDE:
            pass
    assert mgr.mode == target
    return t


# --------------------------------------------------------------------------- names and table
def test_mode_names_are_the_logged_strings() -> None:
    assert [m.value for m in M] == ["NOMINAL", "STABILIZE", "RETREAT", "APPROACH", "SLIDE", "RESUME", "HOLD"]
    assert f"{M.SLIDE} -> {M.RESUME}" == "SLIDE -> RESUME" and M.HOLD == "HOLD"


def test_every_escalation_row_goes_to_hold() -> None:
    for (mode, status), rule in TRANSITIONS.items():
        if rule.act is Act.ESCALATE:
            assert rule.to == M.HOLD and status is not S.DONE and mode != M.HOLD


# --------------------------------------------------------------------------- NOMINAL / STABILIZE
def test_nominal_stays_without_contact() -> None:
    mgr, f = manager()
    out = step(mgr, 1.0)
    assert mgr.mode == M.NOMINAL and out.events == [] and out.command is None and not f["stabilizer"].updates


def test_contact_in_nominal_starts_stabilize_bumpless_and_runs_it_at_once() -> None:
    mgr, f = manager()
    out = step(mgr, 1.0, onset=True)
    assert mgr.mode == M.STABILIZE and mode_texts(out) == ["NOMINAL -> STABILIZE: contact confirmed"]
    assert f["stabilizer"].activations[0][1] is LAST  # activated with the previous command
    assert f["stabilizer"].updates == [1.0] and out.command is f["stabilizer"].cmd


def test_stabilize_without_safe_command_sends_nothing() -> None:
    mgr, f = manager()
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.NO_COMMAND
    out = step(mgr, 1.004)
    assert out.unsafe and out.command is None and mgr.mode == M.STABILIZE and out.events == []


def test_stabilize_that_never_settles_escalates_after_its_limit() -> None:
    mgr, f = manager()
    step(mgr, 1.0, onset=True)
    limit = CFG.pipeline.stabilize_timeout_s
    out = step(mgr, 1.0 + limit)  # not over yet (strictly greater)
    assert mgr.mode == M.STABILIZE and out.events == []
    out = step(mgr, 1.0 + limit + DT)
    assert mgr.mode == M.HOLD
    assert escalations(out) == [f"STABILIZE: stabilize: not stable after {limit:.0f} s: safe hover"]


def test_policy_hold_hovers_after_stabilize() -> None:
    mgr, f = manager("hold")
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.DONE
    out = step(mgr, 1.5)
    assert mgr.mode == M.HOLD and out.handback is None and out.command is None and out.ref is not None
    assert mode_texts(out) == ["STABILIZE -> HOLD: stable: tilt and rates within bounds"]
    assert not f["retreat"].activations


def test_policy_abort_hands_back_after_stabilize() -> None:
    mgr, f = manager("abort")
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.DONE
    out = step(mgr, 1.5)
    assert mgr.mode == M.HOLD and out.handback == "contact policy abort" and kinds(out) == ["abort", "mode"]


def test_policy_slide_retreats_after_stabilize_in_the_same_sample() -> None:
    mgr, f = manager("slide")
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.DONE
    out = step(mgr, 1.5)
    assert mgr.mode == M.RETREAT and f["retreat"].updates == [1.5]
    assert out.command is f["retreat"].cmd and f["retreat"].activations[0][1] is f["stabilizer"].cmd
    ev = next(e for e in out.events if e.kind == "mode")
    assert ev.data["mode"] == "RETREAT" and ev.data["normal_ned"] == [-1.0, 0.0, 0.0]


def test_policy_slide_without_normal_holds() -> None:
    mgr, f = manager("slide")
    mgr.contact_normal = None
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.DONE
    out = step(mgr, 1.5)
    assert mgr.mode == M.HOLD and escalations(out) == ["no usable contact normal: hold"]
    assert out.statustexts == []  # a hold as after the hold policy, not an escalation STATUSTEXT


def test_retreat_that_cannot_start_holds() -> None:
    mgr, f = manager("slide")
    f["retreat"].can_start = False
    step(mgr, 1.0, onset=True)
    f["stabilizer"].status = S.DONE
    out = step(mgr, 1.5)
    assert mgr.mode == M.HOLD and escalations(out) == ["retreat could not start: hold"]


# --------------------------------------------------------------------------- RETREAT
@pytest.mark.parametrize("status, text", [(S.STUCK, "retreat stuck"), (S.TIMEOUT, "retreat timeout"),
                                          (S.FAILED, "retreat failed"), (S.NO_COMMAND, "retreat no command")])
def test_retreat_escalations(status: ModeStatus, text: str) -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    f["retreat"].status = status
    out = step(mgr, t + DT)
    assert mgr.mode == M.HOLD and escalations(out) == [f"RETREAT: {text}: safe hover"]
    assert out.statustexts[0].text == f"contact: {text[:30]}, hold" and out.command is None
    assert out.events[-1].data == {"mode": "HOLD", "prev": "RETREAT"}


def test_retreat_done_approaches_in_the_same_sample() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    f["retreat"].status = S.DONE
    out = step(mgr, t + DT)
    assert mgr.mode == M.APPROACH and f["approach"].updates == [t + DT] and out.command is f["approach"].cmd
    assert mode_texts(out) == ["RETREAT -> APPROACH: retreat done: clear of the obstacle, face square"]
    assert out.events[0].data["direction"] == 1  # final waypoint straight behind the wall: the +1 tie-break


def test_contact_while_retreating_is_a_fresh_episode_at_most_twice() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    assert MAX_RETREAT_CONTACTS == 2
    for k in (1, 2):  # two restarts per episode
        assert mgr.takes_fresh_contact()
        t += DT
        out = step(mgr, t, onset=True)
        assert mgr.mode == M.STABILIZE and out.events[0].data["retreat_contacts"] == k
        assert mode_texts(out)[0] == "RETREAT -> STABILIZE: contact while retreating: the contact normal is taken afresh"
        f["stabilizer"].status = S.DONE
        t += DT
        step(mgr, t)
        f["stabilizer"].status = S.RUNNING
        assert mgr.mode == M.RETREAT
    assert not mgr.takes_fresh_contact()
    out = step(mgr, t + DT, onset=True)  # a third one: RETREAT goes on
    assert mgr.mode == M.RETREAT and out.events == []


def test_a_moment_only_touch_while_retreating_does_not_restart_it() -> None:
    """A light re-touch seen by the moment channel alone gives no force direction for a new normal:
    RETREAT goes on with the episode's normal (sweep m_w90_v15_i30_L_y45 seed 1 took a 20 deg wrong
    normal from one and ran out of time squaring up); a force-channel contact still restarts it."""
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    assert not mgr.takes_fresh_contact("moment")
    out = step(mgr, t + DT, onset=True, channel="moment")
    assert mgr.mode == M.RETREAT and out.events == [] and mgr.retreat_contacts == 0
    for ch in ("force", "both"):
        assert mgr.takes_fresh_contact(ch)
    out = step(mgr, t + 2 * DT, onset=True, channel="both")
    assert mgr.mode == M.STABILIZE and mgr.retreat_contacts == 1
    # the first contact of an episode starts it whatever the channel
    mgr2, f2 = manager()
    assert mgr2.takes_fresh_contact("moment")


def test_contact_in_other_modes_changes_nothing() -> None:
    for target in (M.APPROACH, M.SLIDE):
        mgr, f = manager()
        t = drive_to(mgr, f, target)
        assert not mgr.takes_fresh_contact()
        out = step(mgr, t + DT, onset=True, mission_ref=ref())
        assert mgr.mode == target and [e for e in out.events if e.kind == "mode"] == []


def test_a_new_episode_after_nominal_resets_the_retreat_count() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    step(mgr, t + DT, onset=True)
    assert mgr.retreat_contacts == 1
    out = PipelineOut()
    mgr.reset_after_failsafe(t + 2 * DT, out)
    step(mgr, t + 3 * DT, onset=True)
    assert mgr.retreat_contacts == 0 and mgr.mode == M.STABILIZE


# --------------------------------------------------------------------------- APPROACH
def test_approach_timeout_after_the_pipeline_limit_only_goes_around() -> None:
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.APPROACH)
    limit = CFG.pipeline.approach_timeout_s
    out = step(mgr, t0 + limit, mission_ref=ref())  # not over yet (strictly greater)
    assert mgr.mode == M.APPROACH and out.events == []
    out = step(mgr, t0 + limit + DT, mission_ref=ref())
    assert mgr.mode == M.NOMINAL and out.new_reference is not None and mgr.detours == 1
    assert mode_texts(out) == [f"APPROACH -> NOMINAL: approach: not ready to slide after {limit:.0f} s: going around"]


def test_approach_timeout_without_a_mission_reference_holds() -> None:
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.APPROACH)
    limit = CFG.pipeline.approach_timeout_s
    out = step(mgr, t0 + limit + DT)
    assert mgr.mode == M.HOLD
    assert escalations(out) == [f"APPROACH: approach: not ready to slide after {limit:.0f} s: going around: "
                                "no mission reference: safe hover"]


def test_no_wall_along_the_normal_goes_around_the_contact_point() -> None:
    """APPROACH found nothing along n = -x from the contact at (0.4, 0): the detour backs off along n to the
    clearance (half the cage's diagonal plus the margin), steps aside toward the goal (+y side? the goal is
    straight behind: +t), passes the contact plane and flies the rest of the mission from there."""
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    f["approach"].status = S.NO_CONTACT
    out = step(mgr, t + DT, mission_ref=ref())
    assert mgr.mode == M.NOMINAL and mode_texts(out) == ["APPROACH -> NOMINAL: approach: no wall along the normal: "
                                                         "going around"]
    ev = next(e for e in out.events if e.kind == "mode")
    c = mgr.detour_clearance_m
    assert c == pytest.approx(0.5 * math.hypot(*VEH.cage.size_m[:2]) + CFG.pipeline.detour_margin_m)
    # the fake approach's normal is (-1, 0): from the obstacle toward the vehicle is -x
    back, side, passed = ev.data["back_off_ned"], ev.data["sidestep_ned"], ev.data["pass_ned"]
    assert back[0] == pytest.approx(0.4 - c) and back[2] == mgr.z_hold
    lateral = max(CFG.pipeline.detour_radius_m, 2 * c)
    assert abs(side[1]) == pytest.approx(lateral) and side[0] == pytest.approx(back[0])
    assert passed[0] == pytest.approx(0.4 + c + CFG.pipeline.resume_wall_thickness_m) and passed[1] == side[1]
    wps = out.new_reference.mission.waypoints
    assert [tuple(w.position_m) for w in wps[:3]] == [tuple(back), tuple(side), tuple(passed)]
    assert tuple(wps[-1].position_m) == (6.0, 0.0, -1.5)  # then the rest of the mission
    assert all(w.speed_m_s == CFG.pipeline.detour_speed_m_s for w in wps[:3])


def test_an_obstacle_that_slipped_past_the_face_is_gone_around_from_where_the_vehicle_is() -> None:
    """APPROACH passed (the vehicle at P beyond its obstacle's plane): the detour has no back-off leg (its first
    point is P) and ignores no contact on one: a contact right away is a new episode."""
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    f["approach"].status = S.PASSED
    out = step(mgr, t + DT, mission_ref=ref())
    assert mgr.mode == M.NOMINAL and mgr.detours == 1
    assert mode_texts(out) == ["APPROACH -> NOMINAL: approach: the obstacle slipped past the face: going around"]
    ev = next(e for e in out.events if e.kind == "mode")
    assert ev.data["back_off_ned"] == pytest.approx([P[0], P[1], mgr.z_hold])
    assert mgr._backoff is None and mgr.takes_fresh_contact("force", P, t + 2 * DT)


def test_detours_are_limited_per_mission() -> None:
    mgr, f = manager()
    for k in range(CFG.pipeline.max_detours):
        t = drive_to(mgr, f, M.APPROACH, t=1.0 + 10.0 * k)
        f["approach"].status = S.NO_CONTACT
        step(mgr, t + DT, mission_ref=ref())
        f["approach"].status = S.RUNNING
        assert mgr.mode == M.NOMINAL and mgr.detours == k + 1
        mgr._backoff = None  # its back-off leg flown (the fakes stay at P)
    t = drive_to(mgr, f, M.APPROACH, t=100.0)
    f["approach"].status = S.NO_CONTACT
    out = step(mgr, t + DT, mission_ref=ref())
    assert mgr.mode == M.HOLD and escalations(out)[0].endswith("no detour left: safe hover")


def test_slide_blocked_reverses_once_then_goes_around() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    mgr.wallmap.init_prior((-1.0, 0.0), (0.4, 0.0), 1.0, t)  # the fakes do not map: a wall line x = 0.4
    f["slide"].status = S.BLOCKED
    out = step(mgr, t + DT, mission_ref=ref())
    assert mgr.mode == M.SLIDE and mgr.reversed
    assert mode_texts(out) == ["SLIDE -> SLIDE: slide blocked: reversing along the wall"]
    assert "wall_map" in kinds(out)
    t_xy = mgr.wallmap.line().t_xy  # (0, -1) for n = (-1, 0); the fake slid along u = (0, 1)
    d = f["slide"].activations[-1][2][1]
    assert (d * t_xy[0], d * t_xy[1]) == pytest.approx((0.0, -1.0))  # now against u
    out = step(mgr, t + 2 * DT, mission_ref=ref())
    assert mgr.mode == M.NOMINAL and out.new_reference is not None
    assert mode_texts(out) == ["SLIDE -> NOMINAL: slide blocked both ways: going around"]
    ev = next(e for e in out.events if e.kind == "mode")
    assert ev.data["contact_point_ned"][:2] == pytest.approx([0.4, 0.0])


def test_contact_while_resuming_is_a_new_episode() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RESUME)
    mgr.reversed = True
    assert mgr.takes_fresh_contact("moment")
    out = step(mgr, t + DT, onset=True, mission_ref=ref())
    assert mgr.mode == M.STABILIZE and not mgr.reversed
    assert mode_texts(out)[0] == "RESUME -> STABILIZE: contact while resuming: a new episode"


def test_approach_timeout_wins_over_ready() -> None:
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.APPROACH)
    f["approach"].status = S.DONE
    step(mgr, t0 + CFG.pipeline.approach_timeout_s + DT)
    assert mgr.mode == M.HOLD


@pytest.mark.parametrize("status, text", [(S.FAILED, "approach: failed"),
                                          (S.NO_COMMAND, "approach: no command")])
def test_approach_escalations(status: ModeStatus, text: str) -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    f["approach"].status = status
    out = step(mgr, t + CFG.pipeline.approach_timeout_s + 1.0)  # its own reason wins over the limit
    assert mgr.mode == M.HOLD and escalations(out) == [f"APPROACH: {text}: safe hover"]


def test_approach_ready_slides_in_the_same_sample() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    f["approach"].status = S.DONE
    out = step(mgr, t + DT)
    assert mgr.mode == M.SLIDE and f["slide"].updates == [t + DT]
    assert mode_texts(out) == ["APPROACH -> SLIDE: approach ready: sum w dt 7.00 s"]
    assert kinds(out) == ["mode", "slide_diag"]


def test_slide_direction_is_chosen_again_on_the_wall_approach_found() -> None:
    """RETREAT's normal (the impact's) is 40 deg off: along its tangent the goal (6, 0) lies on the -1 side.
    APPROACH found the wall 80 deg turned from it; SLIDE slides toward the goal along that wall."""
    mgr, f = manager()
    a = math.radians(40.0)
    f["retreat"].n = (-math.cos(a), math.sin(a))
    f["approach"].n = (-math.cos(a), -math.sin(a))
    t = drive_to(mgr, f, M.APPROACH)
    assert mgr.direction == -1  # along (-n_y, n_x) of RETREAT's normal
    f["approach"].status = S.DONE
    step(mgr, t + DT)
    assert mgr.mode == M.SLIDE and mgr.direction == 1
    line, direction = f["slide"].activations[-1][2][:2]
    u = (direction * line.t_xy[0], direction * line.t_xy[1])
    goal = mission().waypoints[-1].position_m
    assert u[0] * (goal[0] - P[0]) + u[1] * (goal[1] - P[1]) > 0.0  # toward the goal along the found wall


def test_approach_that_cannot_start_escalates_from_retreat() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    f["approach"].can_start = False
    f["retreat"].status = S.DONE
    out = step(mgr, t + DT)
    assert mgr.mode == M.HOLD and escalations(out) == ["RETREAT: approach could not start: safe hover"]


# --------------------------------------------------------------------------- SLIDE
def test_slide_time_limit_escalates_and_logs_the_map() -> None:
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.SLIDE)
    limit = CFG.pipeline.slide_timeout_s
    assert limit == 60.0
    step(mgr, t0 + limit)
    assert mgr.mode == M.SLIDE
    out = step(mgr, t0 + limit + DT)
    assert mgr.mode == M.HOLD and kinds(out) == ["wall_map", "escalation", "mode"]
    assert out.events[0].data["reason"] == "escalation"
    assert escalations(out) == ["SLIDE: slide: wall end not found in time: safe hover"]


def test_slide_without_command_escalates() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    f["slide"].status = S.NO_COMMAND
    out = step(mgr, t + DT)
    assert mgr.mode == M.HOLD and escalations(out) == ["SLIDE: slide: no command: safe hover"]


def test_slide_reset_goes_back_to_approach_next_sample() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    n_updates = len(f["approach"].updates)
    f["slide"].status = S.RESET
    mgr.next_slide_diag = math.inf
    out = step(mgr, t + DT)
    assert mgr.mode == M.APPROACH and len(f["approach"].updates) == n_updates  # APPROACH runs from the next sample
    assert kinds(out) == ["wall_map", "mode"] and out.events[0].data["reason"] == "reset"
    assert mode_texts(out) == ["SLIDE -> APPROACH: yaw deviation 40 deg: wall estimate reset"]
    assert out.command is f["slide"].cmd and f["approach"].activations[-1][1] is f["slide"].cmd


def test_slide_diag_every_half_second() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    n = 0
    for k in range(1, 251):  # 1 s more
        n += kinds(step(mgr, t + k * DT)).count("slide_diag")
    assert n == 2


def test_wall_passed_resumes_in_the_same_sample() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    f["slide"].status = S.DONE
    out = step(mgr, t + DT, mission_ref=ref())
    assert mgr.mode == M.RESUME and f["resume"].updates == [t + DT]
    assert kinds(out)[:2] == ["wall_map", "mode"] and out.events[0].data["reason"] == "passed"
    assert mode_texts(out) == ["SLIDE -> RESUME: wall passed"] and "clear_ned" in out.events[1].data
    assert out.command is f["slide"].cmd  # the first RESUME sample still flies the last SLIDE command


def test_wall_passed_without_mission_reference_escalates() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.SLIDE)
    f["slide"].status = S.DONE
    out = step(mgr, t + DT, mission_ref=None)
    assert mgr.mode == M.HOLD and [e.data.get("reason") for e in out.events if e.kind == "wall_map"] == [
        "passed", "escalation"]
    assert escalations(out) == ["SLIDE: no mission reference to resume: safe hover"]


# --------------------------------------------------------------------------- RESUME
def test_resume_timeout_is_checked_before_the_update() -> None:
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.RESUME)
    limit = CFG.pipeline.resume_timeout_s
    n = len(f["resume"].updates)
    step(mgr, t0 + limit)
    assert mgr.mode == M.RESUME and len(f["resume"].updates) == n + 1
    out = step(mgr, t0 + limit + DT)
    assert mgr.mode == M.HOLD and len(f["resume"].updates) == n + 1
    assert escalations(out) == [f"RESUME: resume: path not rejoined after {limit:.0f} s: safe hover"]


def test_resume_limit_restarts_clear_of_the_wall_with_the_way_to_the_rejoin_point() -> None:
    """Clear of the wall 10 s into RESUME, the rejoin point 4 m away: the limit runs from there, plus
    4 m at resume.v_rejoin_m_s."""
    mgr, f = manager()
    t0 = drive_to(mgr, f, M.RESUME)
    f["resume"].diag = ResumeDiag(rejoin_ned=(P[0] + 4.0, P[1], P[2]), rejoin_segment=1)
    t1 = t0 + 10.0
    out = step(mgr, t1)
    assert "resume" in kinds(out)
    f["resume"].diag = ResumeDiag()
    limit = CFG.pipeline.resume_timeout_s + 4.0 / CFG.resume.v_rejoin_m_s
    step(mgr, t1 + limit - DT)
    assert mgr.mode == M.RESUME
    out = step(mgr, t1 + limit + DT)
    assert mgr.mode == M.HOLD
    assert escalations(out) == [f"RESUME: resume: path not rejoined after {10.0 + limit:.0f} s: safe hover"]


def test_resume_done_flies_the_remaining_mission() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RESUME)
    mgr.rejoin.segment = 0
    f["resume"].status = S.DONE
    out = step(mgr, t + DT)
    assert mgr.mode == M.NOMINAL and out.new_reference is not None
    assert mode_texts(out) == ["RESUME -> NOMINAL: rejoined the mission path"]
    assert out.events[0].data["waypoints_left"] == 2


# --------------------------------------------------------------------------- HOLD
def test_hold_hands_back_once_after_its_limit() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    f["retreat"].status = S.STUCK
    out = step(mgr, t)
    hold_ref = out.ref
    limit = CFG.pipeline.hold_timeout_s
    out = step(mgr, t + limit)
    assert out.handback is None and out.ref is hold_ref
    out = step(mgr, t + limit + DT)
    assert out.handback == f"safe hover for {limit:.0f} s" and kinds(out) == ["escalation"]
    assert escalations(out)[0].startswith("HOLD: safe hover for 30 s (mission not resumed)")
    out = step(mgr, t + limit + 2 * DT)
    assert out.handback is None and out.events == [] and out.ref is hold_ref


def test_failsafe_reset_returns_to_nominal_and_rearms_the_hand_back() -> None:
    mgr, f = manager()
    t = drive_to(mgr, f, M.RETREAT)
    f["retreat"].status = S.STUCK
    step(mgr, t)
    step(mgr, t + CFG.pipeline.hold_timeout_s + DT)
    assert mgr.handed_back
    out = PipelineOut()
    mgr.reset_after_failsafe(t + 40.0, out)
    assert mgr.mode == M.NOMINAL and not mgr.handed_back
    assert mode_texts(out) == ["HOLD -> NOMINAL: telemetry failsafe recovered: the contact handling starts afresh"]
    out = PipelineOut()
    mgr.reset_after_failsafe(t + 41.0, out)
    assert out.events == []  # already NOMINAL


def test_limits_cover_the_documented_modes() -> None:
    assert {m: lim.cfg_field for m, lim in LIMITS.items()} == {
        M.STABILIZE: "stabilize_timeout_s", M.APPROACH: "approach_timeout_s", M.SLIDE: "slide_timeout_s", M.RESUME: "resume_timeout_s",
        M.HOLD: "hold_timeout_s"}


# --------------------------------------------------------------------------- policies of the units
def test_the_heading_before_the_episodes_contact_breaks_a_near_tie_of_the_slide_direction() -> None:
    """The final waypoint 2.6 m behind the wall (normal (-1, 0), t = (0, -1)) and 0.3 m along +y (7 deg off straight
    behind): without a heading the target's side (-1); flown toward -y before the contact, the way the path headed
    (+1). The heading is the free-flight velocity of the sample before the onset, kept for the episode."""
    mgr, _ = manager()
    mgr.mission = Mission(waypoints=[Waypoint(position_m=(P[0] + 2.6, P[1] + 0.3, -1.5), speed_m_s=1.0)])
    assert mgr.heading_xy is None and mgr.slide_direction(P, (-1.0, 0.0)) == -1
    out = PipelineOut()
    mgr.step(1.0, ModeInputs(DT, P, (0.8, -0.6, 0.0), Q0, V0, None, None, LAST), False, ref(), out)
    out = PipelineOut()
    mgr.step(1.0 + DT, ModeInputs(DT, P, (0.0, 0.0, 0.0), Q0, V0, None, None, LAST), True, ref(), out, "force")
    assert mgr.mode == M.STABILIZE and mgr.heading_xy == pytest.approx((0.8, -0.6))
    assert mgr.slide_direction(P, (-1.0, 0.0)) == 1
    step(mgr, 1.0 + 2 * DT, mission_ref=ref())  # a contact mode: the heading stays the episode's
    assert mgr.heading_xy == pytest.approx((0.8, -0.6))


@pytest.mark.parametrize("final_y, expected", [(3.0, -1), (-3.0, 1), (0.05, 1)])
def test_slide_direction_toward_the_final_waypoint(final_y: float, expected: int) -> None:
    mgr, _ = manager()
    mgr.mission = Mission(waypoints=[Waypoint(position_m=(5.0, final_y, -1.5), speed_m_s=1.0)])
    # wall normal (-1, 0): t = (0, -1); +y is direction -1; within 0.1 m: the +1 tie-break
    assert mgr.slide_direction(P, (-1.0, 0.0)) == expected


def test_resume_is_done_only_after_a_fully_blended_command_was_sent() -> None:
    from companion.mission.reference import hold_sample
    from companion.modes.resume import Resume
    from companion.modes.shaper import KinState
    r = Resume(VEH, CFG.resume)
    r.activate(0.0, KinState(P, V0, Q0), LAST)
    target = hold_sample(P, 0.0)
    inp = ModeInputs(DT, P, V0, Q0, V0, target=target)
    out = r.update(2.0 * CFG.resume.t_blend_s, inp)  # blended, at the target
    assert out.status is S.RUNNING and out.blend.b == 1.0 and out.reference is target
    out = r.update(2.0 * CFG.resume.t_blend_s + DT, ModeInputs(DT, P, V0, Q0, V0, last_cmd=None, target=target))
    assert out.status is S.RUNNING  # that sample sent nothing (no safe tracking command)
    out = r.update(2.0 * CFG.resume.t_blend_s + 2 * DT, ModeInputs(DT, P, V0, Q0, V0, last_cmd=LAST, target=target))
    assert out.status is S.DONE


def test_resume_blend_rejects_a_non_finite_tracking_command() -> None:
    from companion.modes.resume import ResumeBlend
    bl = ResumeBlend(1.0, 0.0, 0.5, (0.0, 0.0, -W), W, 0.0, thrust_curve(VEH))
    assert bl.apply(None) is None
    nan_cmd = AttitudeCommand((math.nan, 0.0, 0.0, 0.0), 0.5, W, 0.0)
    assert bl.apply(nan_cmd) is None
    assert ResumeBlend(1.0, 0.0, 1.0, (0.0, 0.0, -W), W, 0.0, thrust_curve(VEH)).apply(nan_cmd) is None
    mid = bl.apply(LAST)
    assert mid is not None and mid.thrust_n == pytest.approx(W)
    assert ResumeBlend(1.0, 0.0, 1.0, (0.0, 0.0, -W), W, 0.0, thrust_curve(VEH)).apply(LAST) is LAST


def _store():  # -> TelemetryStore, with one sample of IMU, attitude and position
    from companion.types import AttitudeMsg, ImuMsg, PositionMsg
    from companion.telemetry import TelemetryStore
    st = TelemetryStore()
    st.imu, st.imu_fc_s = ImuMsg(1.0, (0.0, 0.0, -GRAVITY_M_S2), V0), 1.0
    st.attitude, st.attitude_fc_s = AttitudeMsg(1.0, Q0, V0), 1.0
    st.position, st.position_fc_s = PositionMsg(1.0, P, V0), 1.0
    return st


class _Onset:
    onset, ended, in_contact, channel = True, False, True, "force"
    stat_force = stat_moment = 0.0


@pytest.mark.parametrize("handling", [False, True])
def test_baseline_controller_never_steps_the_manager(handling: bool) -> None:
    """``--controller baseline``: estimator and detector run and log, the modes never (kept tracking)."""
    from companion.mission.sequencer import Phase
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG, contact_handling=handling)
    called = []
    pl.manager.step = lambda *a, **k: called.append(a)  # type: ignore[method-assign]
    pl.calibration.state = "done"
    pl.detector.update = lambda est, jump=False, held=False: _Onset()  # type: ignore[method-assign]
    out = pl.step(1.0, _store(), Phase.MISSION, LAST)
    assert "contact" in kinds(out)  # detected and logged either way
    assert (len(called) == 1) is handling and pl.mode == M.NOMINAL


def test_no_modes_before_the_hover_calibration() -> None:
    from companion.mission.sequencer import Phase
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG)
    called = []
    pl.manager.step = lambda *a, **k: called.append(a)  # type: ignore[method-assign]
    pl.step(1.0, _store(), Phase.MISSION, LAST)  # calibration not done: no detector, no modes
    assert called == [] and pl.det is None


def test_command_model_calibration_starts_after_the_mission_settle_time() -> None:
    from companion.mission.sequencer import Phase
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG)
    started = []
    pl.estimator.calibration_start = lambda now: started.append(now)  # type: ignore[method-assign]
    st = _store()
    for k in range(40):  # no ESC telemetry: the command model, from the mission start
        pl.step(1.0 + k * DT, st, Phase.MISSION, LAST)
    assert pl.calibration.state == "running" and len(started) == 1
    assert 0.1 <= started[0] - 1.0 < 0.1 + 2 * DT  # 0.1 s (5 / K_f) after the mission start


class _Det:
    def __init__(self, in_contact: bool = False):
        self.in_contact = in_contact


def test_the_wind_is_learned_only_from_free_flight_and_never_from_an_impacts_first_samples() -> None:
    """The world-frame disturbance learns a NOMINAL, out-of-contact sample only after a delay; a confirmed
    contact (or a contact mode) drops the samples still waiting, so the first samples of an impact, before
    its confirmation, are never learned (issue 14: an impact's 250 N moved the wind estimate by 2 N and
    kept APPROACH from getting ready)."""
    from companion.estimation.wrench import WrenchEstimate
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG)
    pl.disturbance.start((0.0, 0.0, 0.0))
    z = (0.0, 0.0, 0.0)

    def feed(t: float, fx: float, det: _Det) -> None:
        pl._raw_est = WrenchEstimate(t, (fx, 0.0, 0.0), z, (fx, 0.0, 0.0), z, z, 73.5, "esc", True, True)
        pl._learn_disturbance(0.004, det, Q0)

    feed(1.000, -250.0, _Det())  # the impact's first sample: not yet a contact
    feed(1.004, -250.0, _Det(in_contact=True))  # confirmed: the waiting samples are dropped
    for k in range(50):  # the contact goes on
        feed(1.008 + 0.004 * k, -250.0, _Det(in_contact=True))
    pl.manager.mode = ContactMode.STABILIZE
    feed(1.3, -5.0, _Det())  # a contact mode: nothing learned either
    pl.manager.mode = ContactMode.NOMINAL
    feed(1.5, -1.0, _Det())
    assert pl.disturbance.d_ned == (0.0, 0.0, 0.0)  # nothing learned yet: the quiet sample waits its delay
    feed(1.5 + CFG.estimator.disturbance_delay_s, -1.0, _Det())
    assert -1.0 < pl.disturbance.d_ned[0] < 0.0  # now learned: free flight only


def test_command_calibration_at_50_hz_runs_on_until_it_has_its_samples() -> None:
    """PX4's default 50 Hz HIGHRES_IMU: the 0.5 s command window holds 25 samples, fewer than
    min_calibration_samples (100): it runs on until it has them (2 s), not failing at 0.5 s."""
    from companion.mission.sequencer import Phase
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG, imu_rate_hz=50.0)
    st = _store()
    dt, t, ends = 0.02, 1.0, []
    while t < 6.0 and pl.calibration.state != "done":
        t += dt
        st.imu = type(st.imu)(t, (0.0, 0.0, -GRAVITY_M_S2), V0)
        st.imu_fc_s = st.attitude_fc_s = st.position_fc_s = t
        out = pl.step(t, st, Phase.MISSION, LAST)
        ends += [e for e in out.events if e.kind == "calibration"]
    assert len(ends) == 1 and ends[0].data["ok"], ends
    assert ends[0].data["samples"] >= CFG.estimator.min_calibration_samples
    assert 1.0 + 0.1 + 1.9 < t < 1.0 + 0.1 + CFG.estimator.calibration_extend_max_s + 0.05


def test_the_wind_feedforward_is_horizontal_and_deadbanded() -> None:
    from companion.modes.pipeline import ContactPipeline
    pl = ContactPipeline(VEH, mission(), CFG)
    assert pl.wind_feedforward() is None  # nothing learned yet
    db = CFG.estimator.disturbance_ff_deadband_mg * W
    pl.disturbance.start((0.5 * db, 0.0, 3.0))
    assert pl.wind_feedforward() == (0.0, 0.0, 0.0)  # a bias-sized disturbance: not counteracted
    pl.disturbance.start((3.0 * db, 4.0 * db, 2.0))
    ff = pl.wind_feedforward()
    assert ff == pytest.approx((3.0 * db * 0.8, 4.0 * db * 0.8, 0.0))  # |d| - deadband along d, no vertical
    pl.disturbance.start((math.nan, 0.0, 0.0))
    assert pl.wind_feedforward() == (0.0, 0.0, 0.0)


def test_the_wind_is_learned_while_retreating_but_not_while_approaching_or_sliding() -> None:
    from companion.estimation.wrench import WrenchEstimate
    from companion.modes.pipeline import ContactPipeline
    z = (0.0, 0.0, 0.0)
    for mode, learns in ((ContactMode.RETREAT, True), (ContactMode.APPROACH, False), (ContactMode.SLIDE, False),
                         (ContactMode.STABILIZE, False)):
        pl = ContactPipeline(VEH, mission(), CFG)
        pl.disturbance.start(z)
        pl.manager.mode = mode
        for k in range(100):
            pl._raw_est = WrenchEstimate(1.0 + 0.004 * k, (-1.0, 0.0, 0.0), z, (-1.0, 0.0, 0.0), z, z, 73.5, "esc", True, True)
            pl._learn_disturbance(0.004, _Det(), Q0)
        assert (pl.disturbance.d_ned[0] < -0.1) is learns, mode


def test_a_contact_on_the_detours_back_off_leg_is_the_obstacle_left_behind() -> None:
    """APPROACH timed out pressing on the wall (x = 0.4): the detour backs off along -x; a contact onset
    before the vehicle is its clearance out does not start a new episode, one after it does."""
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    out = step(mgr, t + CFG.pipeline.approach_timeout_s + DT, mission_ref=ref())
    assert mgr.mode == M.NOMINAL and mgr.detours == 1
    c = mgr.detour_clearance_m
    near = (0.4 - 0.5 * c, 0.0, -1.5)
    out = PipelineOut()
    mgr.step(t + 21.0, ModeInputs(DT, near, V0, Q0, V0, None, None, LAST), True, ref(), out, "force")
    assert mgr.mode == M.NOMINAL and not mgr.takes_fresh_contact("force", near)
    far = (0.4 - c, 0.0, -1.5)
    assert mgr.takes_fresh_contact("force", far)
    out = PipelineOut()
    mgr.step(t + 22.0, ModeInputs(DT, far, V0, Q0, V0, None, None, LAST), True, ref(), out, "force")
    assert mgr.mode == M.STABILIZE and mgr._backoff is None  # the leg is over for good


def test_the_detours_back_off_rule_expires_after_twice_the_legs_time() -> None:
    """Held short of the clearance (by a second wall behind): after 2 c / v_detour a contact is a new
    episode again, not ignored while the tracking controller presses on."""
    mgr, f = manager()
    t = drive_to(mgr, f, M.APPROACH)
    t1 = t + CFG.pipeline.approach_timeout_s + DT
    step(mgr, t1, mission_ref=ref())
    assert mgr.mode == M.NOMINAL
    c = mgr.detour_clearance_m
    near = (0.4 - 0.5 * c, 0.0, -1.5)
    t_end = t1 + 2.0 * c / CFG.pipeline.detour_speed_m_s
    assert not mgr.takes_fresh_contact("force", near, t_end - 0.1)
    assert mgr.takes_fresh_contact("force", near, t_end + 0.1)
    out = PipelineOut()
    mgr.step(t_end + 0.2, ModeInputs(DT, near, V0, Q0, V0, None, None, LAST), True, ref(), out, "force")
    assert mgr.mode == M.STABILIZE


def test_contact_modes_floor_the_detector_with_the_held_disturbances_noise() -> None:
    """In free flight the detector's horizontal floor is margin x the residual's std; in a mode that holds the
    disturbance (APPROACH here), margin x sigma_contact_h (the gusts it no longer follows), at once on the mode
    change; back in free flight, the residual's again once the learning has had its settle time."""
    from companion.modes.pipeline import NOISE_SETTLE_TAUS, ContactPipeline
    from companion.modes.interface import PipelineOut
    pl = ContactPipeline(VEH, mission(), CFG)
    from companion.estimation.wrench import CalibrationResult
    z = (0.0, 0.0, 0.0)
    cov = ((1e-4, 0.0, 0.0), (0.0, 1e-4, 0.0), (0.0, 0.0, 1e-4))
    pl.detector.set_noise(CalibrationResult(True, "ok", 250, 200, 0.0, 1.0, 250.0, z, z, z, z, cov, cov, 1.0, 1.0,
                                            (30.0,) * 3, (30.0,) * 3))  # a good hover calibration, quiet
    d = pl.disturbance
    d.start((0.0, 0.0, 0.0), (4.0, 4.0, 0.01))  # residual std 2 N horizontal (above the X8's fixed 1.5 N floor)
    d.var_d_h = 4.0  # the disturbance itself varied by 2 N
    k = CFG.detector.flight_noise_margin
    pl._update_noise(1.0, PipelineOut())
    assert pl.detector.flight_floor_n[0] == pytest.approx(k * 2.0)
    pl.manager.mode = M.APPROACH
    pl._update_noise(1.004, PipelineOut())  # at once, not at the next period
    assert pl.detector.flight_floor_n[0] == pytest.approx(k * d.sigma_contact_h()) == pytest.approx(k * math.sqrt(12.0))
    pl.manager.mode = M.NOMINAL
    pl._update_noise(1.008, PipelineOut())  # back: the held disturbance is stale for the settle time
    settle = NOISE_SETTLE_TAUS * CFG.estimator.disturbance_tau_s + CFG.estimator.disturbance_delay_s
    t = 1.008
    while t < 1.008 + settle - DT:
        assert pl.detector.flight_floor_n[0] == pytest.approx(k * math.sqrt(12.0)), t
        t += DT
        pl._update_noise(t, PipelineOut())
    pl._update_noise(1.008 + settle + DT, PipelineOut())
    assert pl.detector.flight_floor_n[0] == pytest.approx(k * 2.0)


def test_the_learned_noise_floor_starts_at_the_fixed_floor_and_falls_only_as_calm_flight_shows() -> None:
    """Issue 14's light touches: the floors start at the fixed floor (noise_floor_mg, 1.5 N on the X8) even after
    a quiet hover (0.02 N: the learning itself starts from the hover's std), which counts as a learned std for the
    first flight_noise_hold_s (60 s); the floors follow the largest std of the last 60 s, so they fall only after
    a minute of calm flight, and then the horizontal ones go as low as noise_floor_min_mg (0.37 N on the X8),
    the vertical one stays."""
    from types import SimpleNamespace
    from companion.estimation.wrench import WrenchEstimate
    from companion.modes.pipeline import ContactPipeline
    from companion.modes.interface import PipelineOut
    from tests.test_detector import _cal
    pl = ContactPipeline(VEH, mission(), CFG)
    det = pl.detector
    z = (0.0, 0.0, 0.0)
    s2 = 0.02 ** 2
    pl.estimator.calibration = SimpleNamespace(ok=True, force_cov=((s2, 0.0, 0.0), (0.0, s2, 0.0), (0.0, 0.0, s2)))
    pl.estimator.release_horizontal_offset = lambda: z  # type: ignore[method-assign]
    det.set_noise(_cal(sig_f=0.02, sig_m=0.002))
    est = lambda t, fx: WrenchEstimate(t, (fx, 0.0, 0.0), z, (fx, 0.0, 0.0), z, z, 73.5, "esc", True, True)  # noqa: E731
    pl._contact_force(est(0.0, 0.0), Q0)  # the first sample after the calibration starts the disturbance
    k = CFG.detector.flight_noise_margin
    assert pl.disturbance.sigma_hv()[0] == pytest.approx(0.02)  # the learning starts from the hover's
    assert k > 0.0
    out = PipelineOut()
    state = {"t": 0.0, "sign": 1.0}

    def fly(until: float, amp: float) -> None:  # free flight with a +-amp N residual on north, floors every second
        while state["t"] < until:
            state["t"] += DT
            state["sign"] = -state["sign"]
            pl._raw_est = est(state["t"], amp * state["sign"])
            pl._learn_disturbance(DT, _Det(), Q0)
            pl._update_noise(state["t"], out)

    pl._flight_noise(0.0, out)
    assert max(det.flight_floor_n) == pytest.approx(det.noise_floor_n)  # the mission starts at the fixed floor
    fly(50.0, 0.05)  # calm, but within the hold of the start: the floors stay
    assert det.flight_floor_n == pytest.approx((det.noise_floor_n,) * 3, rel=1e-3)
    fly(150.0, 0.05)  # a minute and more of calm flight: horizontal down to the lower bound, vertical kept
    assert det.flight_floor_n == pytest.approx((det.noise_floor_min_n, det.noise_floor_min_n, det.noise_floor_n))
    fly(170.0, 1.0)  # a gusty stretch: the floors rise at once ...
    high = det.flight_floor_n[0]
    assert high > 2.0 * det.noise_floor_min_n
    fly(200.0, 0.05)  # ... and a lull of 30 s does not bring them down
    assert det.flight_floor_n[0] >= 0.95 * high
    fly(300.0, 0.05)  # only once the gusty stretch is older than the hold
    assert det.flight_floor_n[0] == pytest.approx(det.noise_floor_min_n)
    assert sum(e.kind == "flight_noise" for e in out.events) >= 3  # logged with the false-alarm rate they imply


@pytest.mark.parametrize("landed_state", ["in_air", "on_ground", "none"])
def test_the_flight_before_the_calibration_seeds_the_first_noise_floors_when_airborne(landed_state: str) -> None:
    """A 1 Hz gust on body x during PX4's takeoff and hold, then the command-model calibration's window in a lull:
    the first free-flight noise (and so the floors) comes from the seconds in the air, not the lull; on the ground
    (or without EXTENDED_SYS_STATE) the window's alone, as before."""
    from companion.mission.sequencer import Phase
    from companion.modes.pipeline import ContactPipeline
    from companion.types import ExtSysStateMsg, MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_ON_GROUND
    pl = ContactPipeline(VEH, mission(), CFG)
    st = _store()
    if landed_state != "none":
        st.update(ExtSysStateMsg(MAV_LANDED_STATE_IN_AIR if landed_state == "in_air" else MAV_LANDED_STATE_ON_GROUND, 0))
    m, amp, t = VEH.mass_kg, 6.0, 1.0  # N: well above the X8's fixed floor (1.5 N, i.e. 1.0 N of std)
    events = []
    for phase, seconds, gust in ((Phase.TAKEOFF, 4.0, True), (Phase.OFFBOARD, 1.0, True), (Phase.MISSION, 1.5, False)):
        for _ in range(int(seconds / DT)):
            t += DT
            ax = amp / m * math.sin(2.0 * math.pi * t) if gust else 0.0
            st.imu = type(st.imu)(t, (ax, 0.0, -GRAVITY_M_S2), V0)
            st.imu_fc_s = st.attitude_fc_s = st.position_fc_s = t
            events += pl.step(t, st, phase, LAST).events
    noise = [e for e in events if e.kind == "flight_noise"]
    pre = [e for e in events if e.kind == "preflight_noise"]
    assert noise, [e.kind for e in events]
    if landed_state == "in_air":
        assert len(pre) == 1 and pre[0].data["duration_s"] > 3.0
        assert noise[0].data["sigma_horizontal_n"] > 0.4 * amp  # the gust's share: 0.45 amp per axis
    else:  # the window's noise is nil: the fixed floor's std holds
        assert pre == [] and noise[0].data["sigma_horizontal_n"] == pytest.approx(pl.detector.noise_floor_n / CFG.detector.flight_noise_margin)


def test_the_vertical_share_of_the_preflight_noise_follows_the_vehicles_vertical_drag() -> None:
    """The pre-flight learning sees the horizontal force only; the vertical floor's seed is it times the vehicle's
    vertical over horizontal linear gust drag, squared: PX4 SIH's quad (1 N/(m/s) on every axis) 1, the X8 (rotor and
    quadratic body drag only, nothing linear vertically) 0."""
    from pathlib import Path
    from companion.config import load_vehicle
    from companion.modes.pipeline import ContactPipeline
    sih = load_vehicle(Path(__file__).resolve().parents[1] / "config" / "px4_sih_quadx.yaml")
    assert ContactPipeline(sih, mission(), CFG)._gust_v_per_h2 == pytest.approx(1.0)
    assert ContactPipeline(VEH, mission(), CFG)._gust_v_per_h2 == 0.0


def test_an_approach_stall_reversal_is_logged() -> None:
    """APPROACH reversing its sliding direction (a stalled touch) gives an approach_reversal event, once."""
    mgr, f = manager()
    mgr.mode = M.APPROACH
    step(mgr, 1.0)
    assert "approach_reversal" not in kinds(step(mgr, 1.0 + DT))
    f["approach"].s, f["approach"].reversals = -1, 1
    real_update = f["approach"].update

    def reversing(now, inp):
        mo = real_update(now, inp)
        f["approach"].reversals, f["approach"].s = 2, 1
        return mo
    f["approach"].update = reversing
    out = step(mgr, 1.0 + 2 * DT)
    ev = [e for e in out.events if e.kind == "approach_reversal"]
    assert len(ev) == 1 and ev[0].data == {"direction": 1, "reversals": 2}
    assert "approach_reversal" not in kinds(step(mgr, 1.0 + 3 * DT))
