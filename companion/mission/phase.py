"""The sequencer's phases, the phase sets the core and the modes test, and one step's output.

See :mod:`companion.mission.sequencer` for the transitions."""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from companion.types import CommandLong, Event, StatusText


class Phase(str, Enum):
    WAIT_LINK = "WAIT_LINK"
    REQUEST_STREAMS = "REQUEST_STREAMS"
    ARM = "ARM"
    TAKEOFF = "TAKEOFF"
    PRESTREAM = "PRESTREAM"
    OFFBOARD = "OFFBOARD"
    MISSION = "MISSION"
    DONE = "DONE"
    LAND = "LAND"
    LANDED = "LANDED"
    FAILSAFE = "FAILSAFE"
    PILOT = "PILOT"
    DISARMED = "DISARMED"
    FAILED = "FAILED"


SETPOINT_PHASES = frozenset(
    {Phase.REQUEST_STREAMS, Phase.ARM, Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION, Phase.DONE}
)
# the watchdog and the FC's estimate validity are judged in these (the vehicle is, or is about to
# be, flown by the companion); before arming a gap only delays the arming
GUARDED_PHASES = frozenset({Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION, Phase.DONE})
# the vehicle is in the air under the companion's setpoints (or about to be): a disarm here is unexpected
AIRBORNE_PHASES = frozenset({Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION, Phase.DONE, Phase.LAND})
TERMINAL_PHASES = frozenset({Phase.LANDED, Phase.DISARMED, Phase.FAILED})


@dataclass(slots=True)
class SeqOutput:
    """One sequencer step's output: descriptions and events, never bytes."""

    phase: Phase
    commands: list[CommandLong]
    statustexts: list[StatusText]
    events: list[Event]
    entered: Phase | None  # the phase entered on this step, if any

    @property
    def stream_setpoints(self) -> bool:
        return self.phase in SETPOINT_PHASES
