"""The contact mode manager's transitions, escalations and policies as tables (walked by
:class:`companion.modes.manager.ModeManager`).

Per IMU sample the manager

1. applies :data:`ON_CONTACT` on a confirmed contact onset (a first contact, also while resuming
   or on a detour, which fly on the tracking controller; a contact while retreating, at most
   :data:`MAX_RETREAT_CONTACTS` per episode, restarts STABILIZE from it);
2. runs the current mode: a :data:`LIMITS` entry checked ``before`` the update gives TIMEOUT
   without running it; otherwise the mode's :class:`~companion.modes.interface.ModeStatus`, turned
   into TIMEOUT by an ``after`` limit unless it already says why the mode failed;
3. looks up ``(mode, status)`` in :data:`TRANSITIONS` (no row: stay). A mode entered further down
   :data:`ORDER` runs in the same sample (STABILIZE -> RETREAT -> APPROACH -> SLIDE -> RESUME), so
   the hand-over is bumpless; entering HOLD (every escalation) ends the sample.

Every transition is a ``mode`` event; every escalation an ``escalation`` event, a STATUSTEXT and the
safe hover (HOLD). Texts are formatted with ``str.format`` from the fields the manager passes
(``limit_s``, ``sum_w``, ``e_psi_deg``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from companion.modes.interface import ContactMode as M
from companion.modes.interface import ModeStatus as S


class Act(Enum):
    ENTER = "enter"  # activate ``to`` (its entry may fail and escalate)
    ESCALATE = "escalate"  # safe hover in HOLD with an escalation event
    POLICY = "policy"  # after STABILIZE: by mission.contact_policy (:data:`AFTER_STABILIZE`)
    UNSAFE = "unsafe"  # no safe command: send nothing (the FC's setpoint-loss failsafe)
    HANDBACK = "handback"  # stop commanding, hand the vehicle to the FC's hold mode (once)
    DETOUR = "detour"  # fly around the contact point on a new mission reference (NOMINAL; companion.modes.detour)
    REVERSE = "reverse"  # SLIDE the other way along the same wall (once per episode; then DETOUR)


@dataclass(frozen=True, slots=True)
class Rule:
    act: Act
    to: M | None = None
    why: str = ""  # the mode event's reason, or the escalation's text
    log_map: str | None = None  # log the wall map first, with this reason


@dataclass(frozen=True, slots=True)
class Limit:
    """A manager time limit on a mode (from its entry), a ``pipeline.*`` config field."""

    cfg_field: str
    before: bool  # checked before the mode's update (the update does not run)


def _esc(why: str) -> Rule:
    return Rule(Act.ESCALATE, M.HOLD, why)


MAX_RETREAT_CONTACTS = 2  # contacts met while retreating that restart it; more: nothing (RETREAT goes on)
RETREAT_IGNORED_CHANNELS = frozenset({"moment"})  # detections that do not restart RETREAT (no force direction)

ORDER = (M.NOMINAL, M.STABILIZE, M.RETREAT, M.APPROACH, M.SLIDE, M.RESUME, M.HOLD)

ON_CONTACT: dict[M, Rule] = {
    M.NOMINAL: Rule(Act.ENTER, M.STABILIZE, "contact confirmed"),
    # rejoining the path ran into something (the wall's far side, a second obstacle): a new episode from it
    M.RESUME: Rule(Act.ENTER, M.STABILIZE, "contact while resuming: a new episode"),
    # backing off along the normal ran into something: that normal was wrong (an impact seen through
    # lost samples, a corner) or there is a second obstacle; this contact's own point and normal replace it
    M.RETREAT: Rule(Act.ENTER, M.STABILIZE, "contact while retreating: the contact normal is taken afresh"),
}

LIMITS: dict[M, Limit] = {
    M.STABILIZE: Limit("stabilize_timeout_s", before=False),
    M.APPROACH: Limit("approach_timeout_s", before=False),
    M.SLIDE: Limit("slide_timeout_s", before=False),
    M.RESUME: Limit("resume_timeout_s", before=True),
    M.HOLD: Limit("hold_timeout_s", before=False),
}
# statuses an ``after`` limit does not override (they already say why the mode failed)
FAILURES = frozenset({S.NO_COMMAND, S.NO_CONTACT, S.FAILED, S.STUCK, S.TIMEOUT})

STABLE = "stable: tilt and rates within bounds"
TRANSITIONS: dict[tuple[M, S], Rule] = {
    (M.STABILIZE, S.DONE): Rule(Act.POLICY, None, STABLE),
    (M.STABILIZE, S.NO_COMMAND): Rule(Act.UNSAFE),
    (M.STABILIZE, S.TIMEOUT): _esc("stabilize: not stable after {limit_s:.0f} s"),
    (M.RETREAT, S.DONE): Rule(Act.ENTER, M.APPROACH, "retreat done: clear of the obstacle, face square"),
    (M.RETREAT, S.NO_COMMAND): _esc("retreat no command"),
    (M.RETREAT, S.STUCK): _esc("retreat stuck"),
    (M.RETREAT, S.TIMEOUT): _esc("retreat timeout"),
    (M.RETREAT, S.FAILED): _esc("retreat failed"),
    (M.APPROACH, S.DONE): Rule(Act.ENTER, M.SLIDE, "approach ready: sum w dt {sum_w:.2f} s"),
    (M.APPROACH, S.NO_COMMAND): _esc("approach: no command"),
    # no wall along the normal (a pole hit off the face, a branch), or none the vehicle can square up to and
    # slide on in time (a corner): around the contact point
    (M.APPROACH, S.NO_CONTACT): Rule(Act.DETOUR, None, "approach: no wall along the normal: going around"),
    # the obstacle slipped past the face (a pole, a wall end) and the vehicle is beyond its plane, nothing pushing
    # on it: around it too (the mission path still runs through it)
    (M.APPROACH, S.PASSED): Rule(Act.DETOUR, None, "approach: the obstacle slipped past the face: going around"),
    (M.APPROACH, S.FAILED): _esc("approach: failed"),
    (M.APPROACH, S.TIMEOUT): Rule(Act.DETOUR, None, "approach: not ready to slide after {limit_s:.0f} s: going around"),
    (M.SLIDE, S.DONE): Rule(Act.ENTER, M.RESUME, "wall passed", log_map="passed"),
    (M.SLIDE, S.RESET): Rule(Act.ENTER, M.APPROACH, "yaw deviation {e_psi_deg:.0f} deg: wall estimate reset",
                             log_map="reset"),
    (M.SLIDE, S.NO_COMMAND): _esc("slide: no command"),
    # no progress along the wall (a corner ahead, a wall end reached the wrong way): the other way, then around
    (M.SLIDE, S.BLOCKED): Rule(Act.REVERSE, None, "slide blocked: reversing along the wall", log_map="blocked"),
    (M.SLIDE, S.TIMEOUT): _esc("slide: wall end not found in time"),
    (M.RESUME, S.DONE): Rule(Act.ENTER, M.NOMINAL, "rejoined the mission path"),
    (M.RESUME, S.TIMEOUT): _esc("resume: path not rejoined after {limit_s:.0f} s"),
    (M.HOLD, S.TIMEOUT): Rule(Act.HANDBACK, None, "safe hover for {limit_s:.0f} s"),
}

# after STABILIZE, by mission.contact_policy (anything else: HOLD)
AFTER_STABILIZE: dict[str, M] = {"slide": M.RETREAT, "hold": M.HOLD, "abort": M.HOLD}
HANDBACK_POLICIES: dict[str, str] = {"abort": "contact policy abort"}  # policy -> hand-back reason
