"""Flight sequencing for a PX4 vehicle (pure state machine driven by FC time).

    WAIT_LINK -> REQUEST_STREAMS -> ARM -> TAKEOFF -> PRESTREAM -> OFFBOARD -> MISSION -> DONE
    DONE -> LAND -> LANDED                     (mission.end: land; hold stays in DONE)
    TAKEOFF .. DONE -> FAILSAFE                (watchdog tripped, FC estimate invalid, a timeout)
    FAILSAFE -> PRESTREAM                      (telemetry back and steady: recovered)
    MISSION / DONE  -> PILOT                   (the FC left OFFBOARD without being asked)
    PRESTREAM .. LAND -> DISARMED              (the FC disarmed in the air)
    ARM, TAKEOFF    -> FAILED                  (could not arm / take off; the vehicle is on the ground)

LANDED, DISARMED, FAILED are terminal: ``companion run`` exits on them. PILOT is latched and
FAILSAFE latched but for a telemetry recovery (below): no setpoints, the vehicle is the FC's.

What PX4 does and where (read before imitating it) is told in the units that judge it:
:mod:`~companion.mission.arming` (EKF2 and the arming checks), :mod:`~companion.mission.takeoff`
(NAV_TAKEOFF, AUTO.TAKEOFF -> AUTO.LOITER), :mod:`~companion.mission.landing` (AUTO.LAND);
OFFBOARD needs a setpoint stream first (commander), the vehicle disarms itself after
COM_DISARM_PRFLT (10 s) armed on the ground.

- WAIT_LINK: a HEARTBEAT from the autopilot component and fresh IMU, attitude and position.
- REQUEST_STREAMS: one command at a time (:mod:`~companion.mission.streams`), each counted as
  answered by the next COMMAND_ACK for it (a rejected stream is logged, not fatal), re-sent after
  command_retry_s, given up (warning event) after MAX_TRIES.
- ARM: once the FC's estimate is valid (or unreported for estimator_wait_s) and telemetry is
  fresh: ARM_DISARM, re-sent with a doubling back-off while the FC rejects it; FAILED after
  arm_timeout_s.
- TAKEOFF: NAV_TAKEOFF with param7 = HOME_POSITION altitude (AMSL) + mission.takeoff_altitude_m
  (no HOME_POSITION within home_wait_s: NaN, PX4 takes MIS_TAKEOFF_ALT), re-sent until the FC
  shows the takeoff started; done when PX4 reports it (AUTO.LOITER in the air; the height
  reached is logged against the one asked). FAILSAFE after takeoff_timeout_s. A disarm on the
  ground goes back to ARM, at most max_arm_attempts times, then FAILED.
- PRESTREAM: offboard_prestream_s of setpoints (PX4 refuses OFFBOARD otherwise; the
  core streams setpoints in SETPOINT_PHASES).
- OFFBOARD: DO_SET_MODE OFFBOARD every command_retry_s until the HEARTBEAT shows it; FAILSAFE
  after offboard_timeout_s.
- MISSION: the core tracks the reference; complete when the reference is finished and the
  vehicle has stayed within acceptance_radius_m of the last waypoint for mission_settle_s ->
  DONE (holds the last waypoint in OFFBOARD), then with mission.end ``land`` -> LAND.
- LAND: AUTO.LAND until LANDED (:mod:`~companion.mission.landing`).
- FAILSAFE: AUTO.LOITER; latched but for a recovery after lost or invalid telemetry
  (:mod:`~companion.mission.failsafe`): PRESTREAM -> OFFBOARD -> MISSION on the rest of the mission.
- PILOT (latched): no setpoints, no commands: do not fight the pilot / the FC.
- The armed state comes from the HEARTBEAT only; position and attitude are used only while the
  FC's ESTIMATOR_STATUS says they are valid (a loss in the air is a FAILSAFE).

Outputs are descriptions (:class:`~companion.io.codec.CommandLong`,
:class:`~companion.io.codec.StatusText`) and :class:`Event` records, never bytes.
"""

from __future__ import annotations

import math

from companion import types as T
from companion.config import CompanionConfig, Mission
from companion.mission.arming import ARM_UNREPORTED, ARM_WAIT, arm_back_off_s, arm_estimator_gate
from companion.mission.failsafe import Failsafe
from companion.mission.fc_state import estimate_invalid, rejected, telemetry_fresh
from companion.mission.landing import Landing
from companion.mission.phase import (AIRBORNE_PHASES, GUARDED_PHASES, SETPOINT_PHASES, TERMINAL_PHASES, Phase,
                                     SeqOutput)
from companion.mission.phase_machine import PhaseMachine
from companion.mission.streams import MAX_TRIES, setup_commands, stream_requests
from companion.mission.takeoff import (HEIGHT_WARN_M, TakeoffState, height_reached_m, takeoff_done,
                                       takeoff_seen_started)
from companion.telemetry import TelemetryStore
from companion.types import CommandLong

__all__ = ["AIRBORNE_PHASES", "GUARDED_PHASES", "MAX_TRIES", "SETPOINT_PHASES", "TERMINAL_PHASES", "Phase",
           "SeqOutput", "Sequencer", "setup_commands", "stream_requests"]


class Sequencer(PhaseMachine):
    """The PX4 flow above: one :meth:`step` per tick, a handler per phase."""

    def __init__(self, mission: Mission, cfg: CompanionConfig):
        super().__init__(cfg.command_retry_s)
        self.mission = mission
        self.cfg = cfg
        self._setup = setup_commands(cfg)
        self._setup_k = 0
        self._ack_base = 0
        self._handback: str | None = None
        self._takeoff = TakeoffState()
        self._settle_t0: float | None = None
        self._arm_attempts = 0
        self._armed_by_us = False
        self._arm_t0: float | None = None
        self._landing = Landing(cfg.land_timeout_s)
        self.mission_completed = False  # DONE was reached (the vehicle may have landed since)
        self.climb_to_hold_m: float | None = None  # set by the core when PX4's takeoff ended short
        self._failsafe_unit = Failsafe(cfg.watchdog)
        # this step's judgements by the core (see step)
        self._ref_finished = False
        self._dist_to_goal_m = math.inf
        self._hold_settled_s = 0.0
        self._handlers = {
            Phase.WAIT_LINK: self._wait_link_step, Phase.REQUEST_STREAMS: self._setup_step,
            Phase.ARM: self._arm_step, Phase.TAKEOFF: self._takeoff_step, Phase.PRESTREAM: self._prestream_step,
            Phase.OFFBOARD: self._offboard_step, Phase.MISSION: self._mission_step, Phase.DONE: self._mission_step,
            Phase.LAND: self._land_step, Phase.FAILSAFE: self._failsafe_step,
        }  # PILOT, LANDED, DISARMED, FAILED: nothing, by design

    # ------------------------------------------------------------------ API

    def request_handback(self, reason: str) -> None:
        """Stop commanding and hand the vehicle to the FC's hold mode at the next step (latched,
        like the watchdog's FAILSAFE), e.g. for the ``abort`` contact policy."""
        self._handback = reason

    @property
    def recoveries(self) -> int:
        """Failsafe recoveries in this flight (at most watchdog.max_recoveries)."""
        return self._failsafe_unit.recoveries

    @property
    def terminal(self) -> bool:
        return self.phase in TERMINAL_PHASES

    def estimate_invalid(self, store: TelemetryStore) -> str:
        """Why the FC's own estimate may not be flown on ("" when it may: valid, or never reported)."""
        return estimate_invalid(store)

    def step(
        self,
        now: float,
        store: TelemetryStore,
        *,
        watchdog_ok: bool = True,
        watchdog_reason: str = "",
        ref_finished: bool = False,
        dist_to_goal_m: float = math.inf,
        hold_settled_s: float = 0.0,
    ) -> SeqOutput:
        """One tick on FC time: the guards (watchdog, estimate, hand-back, an unexpected disarm),
        then the current phase's handler. ``hold_settled_s``: how long the vehicle has been at the
        OFFBOARD hold point (the core's judgement); used only when the core raised that point
        (:attr:`climb_to_hold_m`)."""
        out = self.begin(now)
        self._ref_finished, self._dist_to_goal_m, self._hold_settled_s = ref_finished, dist_to_goal_m, hold_settled_s
        if self.phase in GUARDED_PHASES:
            self._guard(now, store, watchdog_ok, watchdog_reason)
        self._check_disarmed(now, store.heartbeat)
        handler = self._handlers.get(self.phase)
        if handler is not None:
            handler(now, store)
        return out

    # ------------------------------------------------------------------ guards

    def _fresh(self, now: float, store: TelemetryStore) -> bool:
        return telemetry_fresh(now, store, self.cfg.watchdog)

    def _failsafe(self, now: float, reason: str, kind: str = "failsafe", recoverable: bool = False) -> None:
        self._failsafe_unit.enter(self, now, reason, kind, recoverable)

    def _guard(self, now: float, store: TelemetryStore, watchdog_ok: bool, watchdog_reason: str) -> None:
        """In GUARDED_PHASES: FAILSAFE on the watchdog, an invalid FC estimate (both recoverable) or a
        hand-back request (latched)."""
        invalid = estimate_invalid(store)
        if not watchdog_ok:
            self._failsafe(now, watchdog_reason, recoverable=True)
        elif invalid:
            self._failsafe(now, invalid, recoverable=True)
        elif self._handback:
            reason, self._handback = self._handback, None
            self.goto(now, Phase.FAILSAFE, reason)  # same latched hand-back: no setpoints, AUTO.LOITER
            self.status(T.MAV_SEVERITY_WARNING, f"companion: {reason}")
            self.emit(now, "handback", f"{reason}; requesting AUTO.LOITER", reason=reason)

    def _check_disarmed(self, now: float, hb: T.HeartbeatMsg | None) -> None:
        """DISARMED when the FC disarms in the air (but while landing) or in FAILSAFE / PILOT."""
        if (self.phase in AIRBORNE_PHASES or self.phase in (Phase.FAILSAFE, Phase.PILOT)) and hb is not None \
                and not hb.armed and self.phase is not Phase.LAND:
            prev = self.phase
            self.goto(now, Phase.DISARMED, f"the FC disarmed (was {prev.value})")
            self.status(T.MAV_SEVERITY_WARNING, "companion: vehicle disarmed, stopping")
            self.emit(now, "disarmed", f"the FC reports disarmed in {prev.value}; the companion stops", prev=prev.value)

    # ------------------------------------------------------------------ phases

    def _wait_link_step(self, now: float, store: TelemetryStore) -> None:
        hb = store.heartbeat
        if hb is not None and self._fresh(now, store):
            self.goto(now, Phase.REQUEST_STREAMS, f"FC {hb.mode_name}, armed={hb.armed}")
            self._setup_step(now, store)

    def _setup_step(self, now: float, store: TelemetryStore) -> None:
        if self._setup_k < len(self._setup):
            cmd = self._setup[self._setup_k]
            acks = store.ack_count.get(cmd.command, 0)
            if self._last_send is not None:
                if acks > self._ack_base:
                    ack = store.acks.get(cmd.command)
                    if ack is not None and ack.result != T.MAV_RESULT_ACCEPTED:
                        self.emit(now, "warning", f"{cmd.label} answered {ack.result}", command=cmd.command,
                                   param1=cmd.params[0], result=ack.result)
                    self._next_setup_command()
                elif self.due(now) and self._tries >= MAX_TRIES:
                    self.emit(now, "warning", f"no ack for {cmd.label} after {MAX_TRIES} tries; going on",
                               command=cmd.command, param1=cmd.params[0])
                    self._next_setup_command()
        if self._setup_k >= len(self._setup):
            self.goto(now, Phase.ARM, "streams requested")
            self._arm_t0 = now
            self._arm_step(now, store)
            return
        if self.due(now):
            cmd = self._setup[self._setup_k]
            self._ack_base = store.ack_count.get(cmd.command, 0)
            self.send(now, cmd)

    def _next_setup_command(self) -> None:
        self._setup_k += 1
        self._last_send = self._next_send = None
        self._tries = 0

    def _arm_step(self, now: float, store: TelemetryStore) -> None:
        hb = store.heartbeat
        if hb is not None and hb.armed:
            self._armed_by_us = self._last_send is not None
            self.goto(now, Phase.TAKEOFF, "armed")
            self._takeoff_enter(now, store)
            self._takeoff_step(now, store)
            return
        t_arm0 = self._arm_t0 if self._arm_t0 is not None else self.phase_t0
        if now - t_arm0 > self.cfg.arm_timeout_s:
            self.fail(now, f"not armed in {self.cfg.arm_timeout_s:.0f} s")
            return
        self._take_arm_ack(now, store)
        if not self._fresh(now, store):
            return  # arm only on live telemetry
        gate = arm_estimator_gate(store, now - (self.phase_t0 or now), self.cfg.estimator_wait_s)
        if gate == ARM_WAIT:
            return  # the FC may still report its estimator's state, or EKF2 is not ready (PX4 would reject)
        if gate == ARM_UNREPORTED:
            self.warn_once(now, "no_estimator", "no ESTIMATOR_STATUS from the FC: arming on its own checks")
        if self.due(now):
            self._ack_base = store.ack_count.get(T.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            self.send(now, T.cmd_arm(True), next_in_s=arm_back_off_s(self.retry_s, self.cfg.arm_retry_max_s,
                                                                      self._tries))

    def _take_arm_ack(self, now: float, store: TelemetryStore) -> None:
        """An answer to the last ARM: a rejection doubles the wait before the next one."""
        ack = store.acks.get(T.MAV_CMD_COMPONENT_ARM_DISARM)
        if self._last_send is not None and store.ack_count.get(T.MAV_CMD_COMPONENT_ARM_DISARM, 0) > self._ack_base:
            self._ack_base = store.ack_count.get(T.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            if ack is not None and rejected(ack.result):
                back_off = arm_back_off_s(self.retry_s, self.cfg.arm_retry_max_s, self._tries - 1)
                self._next_send = self._last_send + back_off
                self.emit(now, "arm_rejected", f"ARM answered {ack.result}; next try in {back_off:.1f} s",
                           result=ack.result, retry_in_s=back_off)

    def _takeoff_enter(self, now: float, store: TelemetryStore) -> None:
        ext = store.ext_state
        self._arm_attempts += 1
        # armed (not by us) and in the air already: the companion started on a flying vehicle, no
        # NAV_TAKEOFF. After our own ARM the vehicle is on the ground whatever a stale
        # EXTENDED_SYS_STATE says
        self._takeoff = TakeoffState(
            ground_z_ned_m=store.position.p_ned[2] if store.position is not None else 0.0,
            home_base=store.home_count,
            already_flying=(not self._armed_by_us and ext is not None and ext.landed_state == T.MAV_LANDED_STATE_IN_AIR))
        self._ack_base = store.ack_count.get(T.MAV_CMD_NAV_TAKEOFF, 0)
        self._next_send = None
        self._out.commands.append(T.cmd_request_message(T.MSG_ID_HOME_POSITION))

    def _takeoff_cmd(self, now: float, store: TelemetryStore) -> CommandLong | None:
        """NAV_TAKEOFF to the home's AMSL altitude + the takeoff height; None while waiting for the home."""
        # PX4 sets the home anew on arming (commander ``HomePosition.cpp``): use one sent after it
        home = store.home if store.home_count > self._takeoff.home_base else None
        alt = self.mission.takeoff_altitude_m
        if home is not None and math.isfinite(home.alt_amsl_m):
            self._takeoff.target_m = alt
            return T.cmd_takeoff(home.alt_amsl_m + alt)
        if now - (self.phase_t0 or now) < self.cfg.home_wait_s:
            if self._last_send is not None and now - self._last_send >= self.retry_s:  # ask again
                self._out.commands.append(T.cmd_request_message(T.MSG_ID_HOME_POSITION))
                self._last_send = now
            elif self._last_send is None:
                self._last_send = now
            return None
        self.warn_once(now, "no_home", "no HOME_POSITION: NAV_TAKEOFF without an altitude (PX4 takes MIS_TAKEOFF_ALT)")
        self._takeoff.target_m = None
        return T.cmd_takeoff(math.nan)

    def _takeoff_step(self, now: float, store: TelemetryStore) -> None:
        hb, pos, to = store.heartbeat, store.position, self._takeoff
        if hb is not None and not hb.armed:  # heartbeats arrive in order: this one is newer than "armed"
            if self._arm_attempts >= self.cfg.max_arm_attempts:
                self.fail(now, f"disarmed by the FC before take-off {self._arm_attempts} times")
            else:
                self.goto(now, Phase.ARM, "disarmed during takeoff")
                self._arm_t0 = now
            return
        if now - (self.phase_t0 or now) > self.cfg.takeoff_timeout_s:
            self._failsafe(now, f"takeoff not complete in {self.cfg.takeoff_timeout_s:.0f} s", "handback")
            return
        if not to.started:
            if takeoff_seen_started(store, to, self._ack_base):
                to.started = True
                self.emit(now, "takeoff", "takeoff started", target_height_m=to.target_m)
            elif self.due(now):
                cmd = self._takeoff_cmd(now, store)
                if cmd is not None:
                    self._ack_base = store.ack_count.get(T.MAV_CMD_NAV_TAKEOFF, 0)
                    if to.sent_t is None:
                        to.sent_t = now
                    self.send(now, cmd)
                return
        if to.started and pos is not None and hb is not None and takeoff_done(store):
            self._takeoff_done(now, height_reached_m(store, to, pos.p_ned), to.target_m)

    def _takeoff_done(self, now: float, height: float, asked: float | None) -> None:
        self.goto(now, Phase.PRESTREAM, f"the FC reports the takeoff done, at {height:.2f} m in AUTO.LOITER")
        self.emit(now, "takeoff_done", "takeoff complete (the FC's AUTO.LOITER)", height_m=height, asked_m=asked)
        if asked is not None and abs(height - asked) > HEIGHT_WARN_M:
            self.emit(now, "warning", f"takeoff ended at {height:.2f} m, asked {asked:.2f} m "
                       "(PX4 may have used MIS_TAKEOFF_ALT); the mission starts from here",
                       height_m=height, asked_m=asked)

    def _prestream_step(self, now: float, store: TelemetryStore) -> None:
        if now - self.phase_t0 >= self.cfg.offboard_prestream_s:
            self.goto(now, Phase.OFFBOARD, f"{self.cfg.offboard_prestream_s:.1f} s of setpoints streamed")
            self.send(now, T.cmd_set_mode(T.PX4_MAIN_OFFBOARD))

    def _offboard_step(self, now: float, store: TelemetryStore) -> None:
        hb = store.heartbeat
        granted = hb is not None and hb.main == T.PX4_MAIN_OFFBOARD
        if granted and self.climb_to_hold_m is not None and self._hold_settled_s < self.cfg.climb_settle_s \
                and now - self.phase_t0 <= self.cfg.offboard_timeout_s:
            pass  # PX4's takeoff ended short: climbing to the takeoff height under OFFBOARD first
        elif granted:
            self.goto(now, Phase.MISSION, "FC in OFFBOARD" + (
                f", climbed {self.climb_to_hold_m:.2f} m to the takeoff height" if self.climb_to_hold_m else ""))
        elif now - self.phase_t0 > self.cfg.offboard_timeout_s:
            self._failsafe(now, f"OFFBOARD not granted in {self.cfg.offboard_timeout_s:.0f} s", "handback")
        elif self.due(now):
            self.send(now, T.cmd_set_mode(T.PX4_MAIN_OFFBOARD))

    def _mission_step(self, now: float, store: TelemetryStore) -> None:
        """MISSION and DONE: PILOT when the FC leaves OFFBOARD; MISSION -> DONE once settled at the
        end, DONE -> LAND for mission.end ``land``."""
        hb = store.heartbeat
        if hb is not None and hb.main != T.PX4_MAIN_OFFBOARD:
            name = hb.mode_name
            self.goto(now, Phase.PILOT, f"FC switched to {name}")
            self.status(T.MAV_SEVERITY_NOTICE, f"companion: FC left OFFBOARD ({name}), standing by")
            self.emit(now, "pilot", f"FC left OFFBOARD for {name} without a request; companion stops commanding", mode=name)
        elif self.phase is Phase.MISSION:
            self._mission_settle(now)
        elif self.mission.end == "land":
            self.goto(now, Phase.LAND, "mission end: land")
            self.send(now, T.cmd_set_mode(T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND))

    def _mission_settle(self, now: float) -> None:
        """DONE once the reference is finished and the vehicle has stayed within acceptance_radius_m
        of the last waypoint for mission_settle_s."""
        dist_to_goal_m = self._dist_to_goal_m
        if self._ref_finished and dist_to_goal_m <= self.mission.acceptance_radius_m:
            if self._settle_t0 is None:
                self._settle_t0 = now
            if now - self._settle_t0 >= self.cfg.mission_settle_s:
                self.goto(now, Phase.DONE, "mission complete")
                self.mission_completed = True
                self.emit(now, "mission_complete", "reference finished and vehicle settled at the last waypoint",
                           dist_m=dist_to_goal_m)
                self.status(T.MAV_SEVERITY_INFO, "companion: mission complete")
        else:
            self._settle_t0 = None

    def _land_step(self, now: float, store: TelemetryStore) -> None:
        self._landing.step(self, now, store)

    def _failsafe_step(self, now: float, store: TelemetryStore) -> None:
        self._failsafe_unit.step(self, now, store, self.mission_completed)
