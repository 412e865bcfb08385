"""Flight sequencing for a PX4 vehicle (pure state machine driven by FC time).

    WAIT_LINK -> REQUEST_STREAMS -> ARM -> TAKEOFF -> PRESTREAM -> OFFBOARD -> MISSION -> DONE
    any phase after WAIT_LINK -> FAILSAFE   (watchdog tripped)
    MISSION / DONE            -> PILOT      (the FC left OFFBOARD without being asked)

- WAIT_LINK: a HEARTBEAT from the autopilot component and fresh IMU, attitude and
  position (within the watchdog timeouts).
- REQUEST_STREAMS: one SET_MESSAGE_INTERVAL at a time (HIGHRES_IMU,
  ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ESC_STATUS, EXTENDED_SYS_STATE at
  CompanionConfig.streams rates); a request counts as answered by the next
  COMMAND_ACK for command 511 (any result: a rejected stream is logged, not fatal);
  re-sent after command_retry_s, given up (warning event) after MAX_TRIES.
- ARM: ARM_DISARM every command_retry_s until the HEARTBEAT shows armed.
- TAKEOFF: NAV_TAKEOFF to mission.takeoff_altitude_m (relative to the ground z
  recorded on entering TAKEOFF) every command_retry_s until the FC shows the takeoff
  started (AUTO.TAKEOFF, landed state TAKEOFF/IN_AIR, or an accepted ack); then wait for
  in air (if EXTENDED_SYS_STATE is known) and AUTO.LOITER and altitude within 0.15 m.
  A disarm on the way goes back to ARM.
- PRESTREAM: offboard_prestream_s of setpoints (PX4 refuses OFFBOARD otherwise; the
  core streams setpoints in every phase except WAIT_LINK, FAILSAFE and PILOT).
- OFFBOARD: DO_SET_MODE OFFBOARD every command_retry_s until the HEARTBEAT shows it.
- MISSION: the core tracks the reference; complete when the reference is finished
  and the vehicle has stayed within acceptance_radius_m of the last waypoint for
  mission_settle_s -> DONE (keeps holding the last waypoint in OFFBOARD).
- FAILSAFE (latched): no setpoints; DO_SET_MODE AUTO.LOITER every command_retry_s
  until the HEARTBEAT shows it; a STATUSTEXT warning on entry.
- PILOT (latched): no setpoints, no commands: do not fight the pilot / the FC.

Outputs are descriptions (:class:`~companion.codec.CommandLong`,
:class:`~companion.codec.StatusText`) and :class:`Event` records, never bytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from . import codec as C
from .codec import CommandLong, StatusText
from .config import CompanionConfig, Mission
from .telemetry import TelemetryStore

MAX_TRIES = 5
TAKEOFF_ALT_TOLERANCE_M = 0.15


class Phase(str, Enum):
    WAIT_LINK = "WAIT_LINK"
    REQUEST_STREAMS = "REQUEST_STREAMS"
    ARM = "ARM"
    TAKEOFF = "TAKEOFF"
    PRESTREAM = "PRESTREAM"
    OFFBOARD = "OFFBOARD"
    MISSION = "MISSION"
    DONE = "DONE"
    FAILSAFE = "FAILSAFE"
    PILOT = "PILOT"


SETPOINT_PHASES = frozenset(
    {Phase.REQUEST_STREAMS, Phase.ARM, Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION, Phase.DONE}
)


@dataclass(frozen=True, slots=True)
class Event:
    t_fc_s: float
    kind: str  # "phase", "command", "failsafe", "pilot", "mission_complete", "warning", ...
    text: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"t_fc_s": self.t_fc_s, "kind": self.kind, "text": self.text, **self.data}


@dataclass(slots=True)
class SeqOutput:
    phase: Phase
    commands: list[CommandLong]
    statustexts: list[StatusText]
    events: list[Event]
    entered: Phase | None  # the phase entered on this step, if any

    @property
    def stream_setpoints(self) -> bool:
        return self.phase in SETPOINT_PHASES


def stream_requests(cfg: CompanionConfig) -> list[tuple[int, float]]:
    s = cfg.streams
    return [
        (C.MSG_ID_HIGHRES_IMU, s.highres_imu_hz),
        (C.MSG_ID_ATTITUDE_QUATERNION, s.attitude_quaternion_hz),
        (C.MSG_ID_LOCAL_POSITION_NED, s.local_position_ned_hz),
        (C.MSG_ID_ESC_STATUS, s.esc_status_hz),
        (C.MSG_ID_EXTENDED_SYS_STATE, s.extended_sys_state_hz),
        (C.MSG_ID_VIBRATION, s.vibration_hz),
        (C.MSG_ID_ATTITUDE, s.attitude_hz),
    ]


class Sequencer:
    def __init__(self, mission: Mission, cfg: CompanionConfig):
        self.mission = mission
        self.cfg = cfg
        self.retry_s = float(cfg.command_retry_s)
        self.phase = Phase.WAIT_LINK
        self.phase_t0: float | None = None
        self._streams = stream_requests(cfg)
        self._stream_k = 0
        self._last_send: float | None = None  # FC time of the last (re)send in this phase
        self._tries = 0
        self._ack_base = 0
        self._hb_base = 0
        self._ground_z: float | None = None
        self._handback: str | None = None
        self._takeoff_started = False
        self._settle_t0: float | None = None
        self._out: SeqOutput | None = None

    # ------------------------------------------------------------------ helpers

    def _emit(self, now: float, kind: str, text: str, **data: Any) -> None:
        assert self._out is not None
        self._out.events.append(Event(now, kind, text, data))

    def _goto(self, now: float, phase: Phase, why: str = "") -> None:
        assert self._out is not None
        old = self.phase
        self.phase = phase
        self.phase_t0 = now
        self._last_send = None
        self._tries = 0
        self._out.phase = phase
        self._out.entered = phase
        self._emit(now, "phase", f"{old.value} -> {phase.value}" + (f": {why}" if why else ""), phase=phase.value, prev=old.value)

    def _send(self, now: float, cmd: CommandLong) -> None:
        assert self._out is not None
        self._out.commands.append(cmd)
        self._last_send = now
        self._tries += 1
        self._emit(now, "command", cmd.label, command=cmd.command, params=list(cmd.params), attempt=self._tries)

    def _due(self, now: float) -> bool:
        return self._last_send is None or now - self._last_send >= self.retry_s

    def _fresh(self, now: float, store: TelemetryStore) -> bool:
        wd = self.cfg.watchdog
        return (
            store.imu_fc_s is not None
            and store.attitude_fc_s is not None
            and store.position_fc_s is not None
            and now - store.imu_fc_s <= wd.imu_timeout_s
            and now - store.attitude_fc_s <= wd.imu_timeout_s
            and now - store.position_fc_s <= wd.position_timeout_s
        )

    # ------------------------------------------------------------------ API

    def request_handback(self, reason: str) -> None:
        """Stop commanding and hand the vehicle to the FC's hold mode at the next step (latched,
        like the watchdog's FAILSAFE), e.g. for the ``abort`` contact policy."""
        self._handback = reason

    def step(
        self,
        now: float,
        store: TelemetryStore,
        *,
        watchdog_ok: bool = True,
        watchdog_reason: str = "",
        ref_finished: bool = False,
        dist_to_goal_m: float = math.inf,
    ) -> SeqOutput:
        out = self._out = SeqOutput(self.phase, [], [], [], None)
        if self.phase_t0 is None:
            self.phase_t0 = now
        hb = store.heartbeat

        if not watchdog_ok and self.phase not in (Phase.WAIT_LINK, Phase.FAILSAFE):
            self._goto(now, Phase.FAILSAFE, watchdog_reason)
            out.statustexts.append(StatusText(C.MAV_SEVERITY_WARNING, f"companion failsafe: {watchdog_reason}"[:50]))
            self._emit(now, "failsafe", f"watchdog: {watchdog_reason}; requesting AUTO.LOITER", reason=watchdog_reason)
        elif self._handback and self.phase not in (Phase.WAIT_LINK, Phase.FAILSAFE, Phase.PILOT):
            reason, self._handback = self._handback, None
            self._goto(now, Phase.FAILSAFE, reason)  # same latched hand-back: no setpoints, AUTO.LOITER
            out.statustexts.append(StatusText(C.MAV_SEVERITY_WARNING, f"companion: {reason}"[:50]))
            self._emit(now, "handback", f"{reason}; requesting AUTO.LOITER", reason=reason)

        ph = self.phase
        if ph is Phase.WAIT_LINK:
            if hb is not None and self._fresh(now, store):
                self._goto(now, Phase.REQUEST_STREAMS, f"FC {hb.mode_name}, armed={hb.armed}")
                self._stream_step(now, store)
        elif ph is Phase.REQUEST_STREAMS:
            self._stream_step(now, store)
        elif ph is Phase.ARM:
            if hb is not None and hb.armed:
                self._goto(now, Phase.TAKEOFF, "armed")
                self._takeoff_enter(now, store)
                self._takeoff_step(now, store)
            elif self._due(now):
                self._send(now, C.cmd_arm(True))
        elif ph is Phase.TAKEOFF:
            self._takeoff_step(now, store)
        elif ph is Phase.PRESTREAM:
            if now - self.phase_t0 >= self.cfg.offboard_prestream_s:
                self._goto(now, Phase.OFFBOARD, f"{self.cfg.offboard_prestream_s:.1f} s of setpoints streamed")
                self._send(now, C.cmd_set_mode(C.PX4_MAIN_OFFBOARD))
        elif ph is Phase.OFFBOARD:
            if hb is not None and hb.main == C.PX4_MAIN_OFFBOARD:
                self._goto(now, Phase.MISSION, "FC in OFFBOARD")
            elif self._due(now):
                self._send(now, C.cmd_set_mode(C.PX4_MAIN_OFFBOARD))
        elif ph in (Phase.MISSION, Phase.DONE):
            if hb is not None and hb.main != C.PX4_MAIN_OFFBOARD:
                name = hb.mode_name
                self._goto(now, Phase.PILOT, f"FC switched to {name}")
                out.statustexts.append(StatusText(C.MAV_SEVERITY_NOTICE, f"companion: FC left OFFBOARD ({name}), standing by"[:50]))
                self._emit(now, "pilot", f"FC left OFFBOARD for {name} without a request; companion stops commanding", mode=name)
            elif ph is Phase.MISSION:
                if ref_finished and dist_to_goal_m <= self.mission.acceptance_radius_m:
                    if self._settle_t0 is None:
                        self._settle_t0 = now
                    if now - self._settle_t0 >= self.cfg.mission_settle_s:
                        self._goto(now, Phase.DONE, "mission complete")
                        self._emit(now, "mission_complete", "reference finished and vehicle settled at the last waypoint",
                                   dist_m=dist_to_goal_m)
                        out.statustexts.append(StatusText(C.MAV_SEVERITY_INFO, "companion: mission complete"))
                else:
                    self._settle_t0 = None
        elif ph is Phase.FAILSAFE and self._tries >= 0:
            loiter = hb is not None and hb.main == C.PX4_MAIN_AUTO and hb.sub == C.PX4_AUTO_LOITER
            if loiter and self._last_send is not None and store.heartbeat_count > self._hb_base:
                self._emit(now, "failsafe", "FC in AUTO.LOITER", mode=hb.mode_name)
                self._tries = -1  # confirmed: stop sending
            elif self._due(now):
                self._hb_base = store.heartbeat_count
                self._send(now, C.cmd_set_mode(C.PX4_MAIN_AUTO, C.PX4_AUTO_LOITER))
        # PILOT: nothing, by design
        return out

    # ------------------------------------------------------------------ phases

    def _stream_step(self, now: float, store: TelemetryStore) -> None:
        acks = store.ack_count.get(C.MAV_CMD_SET_MESSAGE_INTERVAL, 0)
        if self._last_send is not None:
            if acks > self._ack_base:
                ack = store.acks.get(C.MAV_CMD_SET_MESSAGE_INTERVAL)
                mid = self._streams[self._stream_k][0]
                if ack is not None and ack.result != C.MAV_RESULT_ACCEPTED:
                    self._emit(now, "warning", f"stream {mid} interval request answered {ack.result}", msg_id=mid, result=ack.result)
                self._stream_k += 1
                self._last_send = None
                self._tries = 0
            elif self._due(now) and self._tries >= MAX_TRIES:
                mid = self._streams[self._stream_k][0]
                self._emit(now, "warning", f"no ack for stream {mid} interval after {MAX_TRIES} tries; going on", msg_id=mid)
                self._stream_k += 1
                self._last_send = None
                self._tries = 0
        if self._stream_k >= len(self._streams):
            self._goto(now, Phase.ARM, "stream intervals requested")
            hb = store.heartbeat
            if hb is not None and hb.armed:
                self._goto(now, Phase.TAKEOFF, "already armed")
                self._takeoff_enter(now, store)
                self._takeoff_step(now, store)
            else:
                self._send(now, C.cmd_arm(True))
            return
        if self._due(now):
            mid, hz = self._streams[self._stream_k]
            self._ack_base = acks
            self._send(now, C.cmd_set_message_interval(mid, hz))

    def _takeoff_enter(self, now: float, store: TelemetryStore) -> None:
        self._ground_z = store.position.p_ned[2] if store.position is not None else 0.0
        self._takeoff_started = False

    def _takeoff_step(self, now: float, store: TelemetryStore) -> None:
        hb, ext, pos = store.heartbeat, store.ext_state, store.position
        if hb is not None and not hb.armed:  # heartbeats arrive in order: this one is newer than "armed"
            self._goto(now, Phase.ARM, "disarmed during takeoff")
            return
        alt = self.mission.takeoff_altitude_m
        if not self._takeoff_started:
            ack = store.acks.get(C.MAV_CMD_NAV_TAKEOFF)
            started = (hb is not None and hb.main == C.PX4_MAIN_AUTO and hb.sub in (C.PX4_AUTO_TAKEOFF, C.PX4_AUTO_LOITER)
                       and self._last_send is not None)
            started = started or (ext is not None and ext.landed_state in (C.MAV_LANDED_STATE_TAKEOFF, C.MAV_LANDED_STATE_IN_AIR))
            started = started or (self._last_send is not None and ack is not None and ack.result == C.MAV_RESULT_ACCEPTED)
            if started:
                self._takeoff_started = True
                self._emit(now, "takeoff", "takeoff started")
            elif self._due(now):
                self._send(now, C.cmd_takeoff(alt))
                return
        if self._takeoff_started and pos is not None and hb is not None:
            height = -(pos.p_ned[2] - (self._ground_z or 0.0))
            in_air = ext is None or ext.landed_state == C.MAV_LANDED_STATE_IN_AIR
            loiter = hb.main == C.PX4_MAIN_AUTO and hb.sub == C.PX4_AUTO_LOITER
            if in_air and loiter and abs(height - alt) <= TAKEOFF_ALT_TOLERANCE_M:
                self._goto(now, Phase.PRESTREAM, f"at {height:.2f} m in AUTO.LOITER")
