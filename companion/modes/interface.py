"""The one interface every contact mode implements, and what the mode manager hands the core.

A mode is a small class with

* ``activate(now, state, last_cmd, ...) -> bool``: start from the vehicle state and the previous
  command (bumpless hand-over); False: the mode cannot start (the manager escalates);
* ``update(now, inputs: ModeInputs) -> ModeOutput``: one IMU sample.

``ModeOutput.status`` is one :class:`ModeStatus` for every mode (the manager's transition table in
:mod:`companion.modes.transitions` is keyed by it); the mode's finer state ("approaching",
"touching", ...) stays in its ``diag``. Mode names are :class:`ContactMode`, a ``StrEnum`` whose
values are the strings logged in ``events.jsonl`` and ``ticks.csv``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, StrEnum
from typing import TYPE_CHECKING, Any

from companion.types import AttitudeCommand
from companion.mission.reference import MissionReference, RefSample
from companion.types import Event
from companion.types import StatusText

if TYPE_CHECKING:
    from companion.contact.wall_line import WallLine
    from companion.estimation.wrench import WrenchEstimate
    from companion.modes.resume import ResumeBlend

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class ContactMode(StrEnum):
    """The contact mode manager's modes (values: the logged names)."""

    NOMINAL = "NOMINAL"
    STABILIZE = "STABILIZE"
    RETREAT = "RETREAT"
    APPROACH = "APPROACH"
    SLIDE = "SLIDE"
    RESUME = "RESUME"
    HOLD = "HOLD"


class ModeStatus(Enum):
    """What a mode's update says to the manager. Values: the words used in escalation texts."""

    RUNNING = "running"
    DONE = "done"  # the mode reached its goal (stable, retreated, ready, wall passed, rejoined)
    NO_COMMAND = "no command"  # no safe command (non-finite input or output)
    STUCK = "stuck"  # RETREAT: no progress for stuck_time_s
    TIMEOUT = "timeout"  # the mode's own or the manager's time limit
    FAILED = "failed"
    NO_CONTACT = "no_contact"  # APPROACH: no wall met
    PASSED = "passed"  # APPROACH: the obstacle slipped past the face (a pole, a wall end): the vehicle is beyond it
    RESET = "reset_to_approach"  # SLIDE: yaw deviation too large, the wall estimate is reset
    BLOCKED = "blocked"  # SLIDE: no progress along the wall for slide.stall_s (a corner, a wall end the wrong way)


@dataclass(frozen=True, slots=True)
class ModeInputs:
    """One IMU sample as the modes see it (world NED, body FRD)."""

    dt: float  # s since the previous sample
    p_ned: Vec3
    v_ned: Vec3
    q_ned_frd: Quat
    omega_frd: Vec3
    est: WrenchEstimate | None = None  # the external wrench estimate
    wall: WallLine | None = None  # SLIDE: the online wall line
    last_cmd: AttitudeCommand | None = None  # the command sent at the previous sample
    target: RefSample | None = None  # RESUME: the rejoin target
    dist_ned: Vec3 = (0.0, 0.0, 0.0)  # N: the world-frame disturbance (wind) the contact modes counteract
    # N: the horizontal force std a contact mode sees in free air (the free-flight residual and the gusts the
    # held disturbance no longer follows: WorldDisturbance.sigma_contact_h); the force thresholds keep above it
    f_noise_n: float = 0.0


@dataclass(slots=True)
class ModeOutput:
    """A mode's answer for one sample."""

    command: AttitudeCommand | None = None  # replaces the tracking controller's output
    reference: RefSample | None = None  # replaces the mission reference (tracking controller flies it)
    status: ModeStatus = ModeStatus.RUNNING
    diag: Any = None  # the mode's diagnostics dataclass
    blend: ResumeBlend | None = None  # RESUME: blend the tracking command with this


@dataclass(slots=True)
class PipelineOut:
    """What the contact pipeline hands the core for one sample."""

    ref: RefSample | None = None  # replaces the mission reference (HOLD, RESUME)
    command: AttitudeCommand | None = None  # replaces the tracking controller's output (STABILIZE ... SLIDE)
    unsafe: bool = False  # a mode had no safe command: send nothing
    events: list[Event] = field(default_factory=list)
    statustexts: list[StatusText] = field(default_factory=list)
    debug: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)
    blend: ResumeBlend | None = None  # RESUME: the core sends blend.apply(tracking command)
    new_reference: MissionReference | None = None  # RESUME -> NOMINAL: the core flies this from now on
    handback: str | None = None  # stop commanding, hand the vehicle to the FC's hold mode (reason)
