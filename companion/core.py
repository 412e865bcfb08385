"""The companion's pure core: one synchronous step per HIGHRES_IMU sample.

``CompanionCore.step(now_fc_s, store)`` runs, in order:

1. the watchdog (once the link is up; latches),
2. the sequencer (PX4 flow; returns command descriptions and events),
3. the reference: the mission reference in MISSION/DONE, otherwise a hold of the
   current position and yaw (latched when PRESTREAM begins and again when OFFBOARD is
   requested, so the switch to OFFBOARD sees a steady setpoint where the vehicle is),
4. the contact pipeline (estimator -> detector -> contact geometry -> mode manager,
   :mod:`companion.modes.pipeline`), which may replace the reference or the command,
   hand over a blend for the controller's command (RESUME, applied here) or a new mission
   reference (RESUME -> NOMINAL: the remaining waypoints from the current position),
5. the SE(3) controller, whose output is the setpoint to stream.

No sockets, clocks, asyncio or logging I/O here: FC time and telemetry come in,
commands and diagnostics go out, and the same inputs give the same outputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.config import CompanionConfig, Mission, Vehicle
from companion.modes.pipeline import ContactPipeline, PipelineOut
from companion.estimation.kinematic_observer import KinematicObserver
from companion.mission.reference import AccelBudget, MissionReference, RefSample, hold_sample
from companion.maths.rotations import yaw_of
from companion.control.se3 import Se3Controller
from companion.mission.sequencer import GUARDED_PHASES, Phase, Sequencer
from companion.telemetry import TelemetryStore
from companion.types import AttitudeCommand, AttitudeMsg, CommandLong, Event, PositionMsg, StatusText
from companion.mission.watchdog import Watchdog

MAX_CONTROL_DT_S = 0.1  # larger gaps (dropped samples) integrate as this much
CLIMB_IF_SHORT_M = 0.3  # PX4's takeoff ended this far below the height asked: climb to it in OFFBOARD
HOLD_SETTLED_M = 0.15  # ... and start the mission once within this of that point
HOLD_SETTLED_SPEED_M_S = 0.2  # ... at most this fast (for CompanionConfig.climb_settle_s)
INTEGRATING_PHASES = frozenset({Phase.OFFBOARD, Phase.MISSION, Phase.DONE})
MISSION_WAIT_MAX_S = 5.0  # MISSION waits at most this long for the contact detection to be armed (calibration <= 3.1 s)

Vec3 = tuple[float, float, float]


@dataclass(slots=True)
class TickDiag:
    t_fc_s: float
    phase: str
    ref_p_ned: Vec3 | None = None
    ref_v_ned: Vec3 | None = None
    ref_yaw_rad: float | None = None
    segment_index: int | None = None
    meas_p_ned: Vec3 | None = None
    meas_v_ned: Vec3 | None = None
    cmd_q_ned_frd: tuple[float, float, float, float] | None = None
    thrust_norm: float | None = None
    thrust_n: float | None = None
    watchdog: str = ""
    mode: str = ""
    f_ext_frd: Vec3 | None = None
    m_ext_frd: Vec3 | None = None
    f_raw_frd: Vec3 | None = None  # N, FRD: the force block's unfiltered input (offsets subtracted)
    m_raw_frd: Vec3 | None = None  # N m, FRD: the moment filter's unfiltered input (None: it did not step)
    det_stat_f: float | None = None
    det_stat_m: float | None = None
    in_contact: bool | None = None
    est_source: str = ""
    dist_ned: Vec3 | None = None  # N, NED: the world-frame disturbance removed from f_ext (wind; None: off)


@dataclass(slots=True)
class StepOutput:
    setpoint: AttitudeCommand | None
    commands: list[CommandLong] = field(default_factory=list)
    statustexts: list[StatusText] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    diag: TickDiag | None = None
    phase: Phase = Phase.WAIT_LINK
    debug: list[tuple[str, Vec3]] = field(default_factory=list)  # DEBUG_VECT to the GCS (name, xyz)


def mission_in_local_frame(mission: Mission, ground_z_ned_m: float) -> Mission:
    """The mission with its waypoints' z moved from "above the ground at home" to the FC's local NED
    frame, where that ground is at ``ground_z_ned_m`` (PX4's EKF2 z on the ground is rarely 0)."""
    if abs(ground_z_ned_m) < 1e-3:  # the local frame's origin is on the ground (the shim): as written
        return mission
    wps = [wp.model_copy(update={"position_m": (wp.position_m[0], wp.position_m[1], wp.position_m[2] + ground_z_ned_m)})
           for wp in mission.waypoints]
    return mission.model_copy(update={"waypoints": wps})


def _contact_command(cp: PipelineOut, tracking_cmd: AttitudeCommand | None) -> AttitudeCommand | None:
    """The command to send: the contact mode's, the RESUME blend of the tracking command, or the
    tracking command; None when a mode had no safe command."""
    if cp.unsafe:
        return None
    if cp.command is not None:
        return cp.command
    if cp.blend is not None:  # RESUME: the tracking command blended in from the last SLIDE command
        return cp.blend.apply(tracking_cmd)
    return tracking_cmd


class CompanionCore:
    def __init__(self, vehicle: Vehicle, scenario_mission: Mission, cfg: CompanionConfig, *,
                 contact_handling: bool = True):
        self.vehicle = vehicle
        self.contact = ContactPipeline(vehicle, scenario_mission, cfg, contact_handling=contact_handling)
        self._last_cmd: AttitudeCommand | None = None
        self.mission = scenario_mission
        self.cfg = cfg
        self.sequencer = Sequencer(scenario_mission, cfg)
        self.watchdog = Watchdog(cfg.watchdog)
        self.controller = Se3Controller(vehicle, cfg.tracking)
        self.reference: MissionReference | None = None
        self.budget = AccelBudget.for_vehicle(vehicle, cfg.tracking)
        self._hold: RefSample | None = None  # latched hold point (PRESTREAM, OFFBOARD)
        # MISSION entered before the contact detection was armed (the command model's calibration needs the FC to fly
        # the companion's commands, so it runs in MISSION): the vehicle holds the OFFBOARD hold point and the
        # mission reference starts once the calibration is done (FC time since when it waits; None: not waiting)
        self._mission_wait_t0: float | None = None
        self._last_ctrl_t: float | None = None
        self._nan_reported = False
        self._hold_settled_t0: float | None = None
        tg = cfg.tracking
        self.kin = KinematicObserver(tg.velocity_observer_omega_rad_s) \
            if tg.velocity_source == "position" else None
        self._kin_pos_t: float | None = None
        self._segment = 0  # the mission waypoint the reference was last flying to (a recovery resumes there)
        self._segment_base = 0  # the current reference's first waypoint in the whole mission
        cage = vehicle.cage
        self._rest_height_m = float(cage.center_m[2]) + 0.5 * float(cage.size_m[2])  # cage bottom below the centre

    @property
    def phase(self) -> Phase:
        return self.sequencer.phase

    @property
    def mission_completed(self) -> bool:
        return self.sequencer.mission_completed

    def ground_z_ned(self, st: TelemetryStore) -> float:
        """The ground's z in the FC's local frame: the home (where the vehicle stood at arming) plus the
        height of its centre above the cage's bottom. 0 without a home (the local frame's own origin)."""
        h = st.home
        if h is None or not math.isfinite(h.p_ned[2]):
            return 0.0
        return h.p_ned[2] + self._rest_height_m

    @property
    def finished(self) -> bool:
        """The flight is over (landed, disarmed, or could not start): nothing more to do."""
        return self.sequencer.terminal

    def _take_contact_output(self, now: float, cp: PipelineOut, out: StepOutput, ref: RefSample) -> RefSample:
        """The contact pipeline's events, hand-back and debug vectors into ``out``; the reference to fly
        (a new mission reference after RESUME, the mode's reference in HOLD / RESUME)."""
        out.events.extend(cp.events)
        out.statustexts.extend(cp.statustexts)
        if cp.handback:
            self.sequencer.request_handback(cp.handback)
        out.debug = cp.debug
        if cp.new_reference is not None:  # RESUME -> NOMINAL: the remaining mission from here
            self.reference = cp.new_reference
            ref = self.reference.sample(now)
        if cp.ref is not None:
            ref = cp.ref
        return ref

    def step(self, now_fc_s: float, telemetry: TelemetryStore, new_imu: bool = True,
             link_lost: str = "") -> StepOutput:
        """One tick. ``new_imu=False`` is the silence path (no new IMU sample): only the
        watchdog and the sequencer run, no setpoint is produced and no controller
        state changes. ``link_lost`` (the shell's verdict that nothing at all arrives any more)
        trips the watchdog with that reason."""
        st = telemetry
        now = now_fc_s
        pos, att = st.position, st.attitude
        wd_ok, wd_reason = self._judge_watchdog(now, st, link_lost)  # 1.
        ref_finished, dist = self._mission_progress(now, pos)
        seq = self.sequencer.step(  # 2.
            now, st, watchdog_ok=wd_ok, watchdog_reason=wd_reason, ref_finished=ref_finished, dist_to_goal_m=dist,
            hold_settled_s=self._hold_settled_s(now, pos),
        )
        out = StepOutput(None, seq.commands, seq.statustexts, seq.events, TickDiag(now, seq.phase.value), seq.phase)
        out.diag.watchdog = wd_reason
        phase = seq.phase
        self._take_sequencer_events(now, st, seq.events, out)
        if new_imu:
            self._update_kinematic_observer(now, st)
        if not new_imu or not seq.stream_setpoints or pos is None or att is None:
            return out
        if self._mission_wait_t0 is not None:
            self._start_when_armed(now, st, phase, out)
        ref = self._choose_reference(now, phase, pos, att)  # 3.
        cp = self.contact.step(now, st, phase, self._last_cmd, self.reference, ref.p_ned)  # 4.
        ref = self._take_contact_output(now, cp, out, ref)
        cmd = _contact_command(cp, self._tracking_command(now, phase, pos, att, ref, cp, out))  # 5.
        out.setpoint = cmd
        self._last_cmd = cmd
        if phase is Phase.MISSION and ref.segment_index >= 0 and cp.ref is None:
            self._segment = self._segment_base + ref.segment_index  # of the whole mission
        self._fill_diag(out.diag, pos, ref, cmd)
        return out

    # ------------------------------------------------------------------ the steps of one tick

    def _judge_watchdog(self, now: float, st: TelemetryStore, link_lost: str) -> tuple[bool, str]:
        """1. The watchdog on the FC's clock, judged while the companion flies (or is about to):
        (ok, reason); ``link_lost`` trips it first."""
        if self.sequencer.phase not in GUARDED_PHASES:
            return True, ""
        if link_lost:
            self.watchdog.trip(link_lost)
        wd = self.watchdog.check(now, st.imu_fc_s, st.position_fc_s)
        return wd.ok, wd.reason

    def _mission_progress(self, now: float, pos: PositionMsg | None) -> tuple[bool, float]:
        """Mission progress for the sequencer's completion test: (reference finished, distance in m
        to its final point; inf without a reference or position)."""
        if self.reference is None or pos is None:
            return False, math.inf
        ref_finished = now - self.reference.t0_s >= self.reference.duration_s
        fp = self.reference.final_p_ned
        p = pos.p_ned
        return ref_finished, math.sqrt((p[0] - fp[0]) ** 2 + (p[1] - fp[1]) ** 2 + (p[2] - fp[2]) ** 2)

    def _hold_settled_s(self, now: float, pos: PositionMsg | None) -> float:
        """How long in s the vehicle has been at the OFFBOARD hold point and steady (tracked only
        after a short takeoff, when the sequencer waits for it); 0 otherwise."""
        if self._hold is None or pos is None or self.sequencer.climb_to_hold_m is None:
            return 0.0
        hp, p, v = self._hold.p_ned, pos.p_ned, pos.v_ned
        if (math.dist(hp, p) <= HOLD_SETTLED_M and math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
                <= HOLD_SETTLED_SPEED_M_S):
            if self._hold_settled_t0 is None:
                self._hold_settled_t0 = now
            return now - self._hold_settled_t0
        self._hold_settled_t0 = None
        return 0.0

    def _take_sequencer_events(self, now: float, st: TelemetryStore, events: list[Event], out: StepOutput) -> None:
        """The sequencer's events that change the core's state: a failsafe recovery resets the
        watchdog and the contact pipeline; entering PRESTREAM / OFFBOARD latches the hold point,
        entering MISSION starts the mission reference."""
        for ev in events:
            if ev.kind == "recovered":  # telemetry back after a failsafe: judged afresh from here
                self.watchdog.reset()
                out.events.extend(self.contact.reset_after_failsafe(now))
            if ev.kind != "phase":
                continue
            entered = ev.data.get("phase")
            if entered in (Phase.PRESTREAM.value, Phase.OFFBOARD.value) \
                    and st.position is not None and st.attitude is not None:
                self._latch_hold(now, st, entered == Phase.OFFBOARD.value, out)
            elif entered == Phase.MISSION.value:
                if self.contact.enabled and not self.contact.calibration.done and self.reference is None:
                    self._mission_wait_t0 = now
                    out.events.append(Event(now, "mission_wait", "mission held at its start until contact detection "
                                            "is armed (the command model's hover calibration)", {}))
                else:
                    self._start_mission_reference(now, st, out)

    def _start_when_armed(self, now: float, st: TelemetryStore, phase: Phase, out: StepOutput) -> None:
        """Waiting in MISSION for the contact detection: the mission reference starts once the hover calibration
        is done (at most ``MISSION_WAIT_MAX_S``: a calibration that never ends does not keep the mission from
        flying; it then flies unarmed until it does, as before). A mission flown unarmed meets obstacles blind: the
        command model's window at PX4's default 50 Hz IMU took 2 s of the mission, up to 3 m/s of it, and an
        impact in it was learned into the calibration (seed 2's r219: pressed on the wall by the wind from then on)."""
        if phase is not Phase.MISSION:
            self._mission_wait_t0 = None
            return
        waited = now - self._mission_wait_t0
        if self.contact.calibration.done or waited >= MISSION_WAIT_MAX_S:
            self._mission_wait_t0 = None
            if not self.contact.calibration.done:
                out.events.append(Event(now, "mission_wait_timeout", f"contact detection not armed after "
                                        f"{waited:.1f} s: starting the mission unarmed", {"waited_s": waited}))
            self._start_mission_reference(now, st, out)

    def _latch_hold(self, now: float, st: TelemetryStore, offboard: bool, out: StepOutput) -> None:
        """The hold point where the vehicle is. Latched again when OFFBOARD is requested: PX4's
        AUTO.LOITER may still be settling (EKF2's z moves by decimetres after a takeoff), and the
        first OFFBOARD setpoint should hold where the vehicle is, not where it was 1.2 s before."""
        pos, att = st.position, st.attitude
        p_hold = pos.p_ned
        if offboard and st.home is not None:
            # PX4 may report its takeoff done short of the height asked: on PX4 SITL its EKF2
            # height drifted up by up to 1 m with the vehicle still on the ground (SIH's
            # ground truth), and AUTO.TAKEOFF ended there. The hold is then the takeoff
            # height above the ground: under OFFBOARD the companion climbs to it (MISSION,
            # and the hover calibration, wait until it is settled there)
            z_to = self.ground_z_ned(st) - self.mission.takeoff_altitude_m
            if pos.p_ned[2] - z_to > CLIMB_IF_SHORT_M:
                self.sequencer.climb_to_hold_m = pos.p_ned[2] - z_to
                p_hold = (pos.p_ned[0], pos.p_ned[1], z_to)
                out.events.append(Event(now, "takeoff_short", f"PX4's takeoff ended "
                                        f"{pos.p_ned[2] - z_to:.2f} m short of the height asked: "
                                        "climbing to it under OFFBOARD", {"climb_m": pos.p_ned[2] - z_to}))
        self._hold = hold_sample(p_hold, yaw_of(att.q_ned_frd))
        self._hold_settled_t0 = None

    def _start_mission_reference(self, now: float, st: TelemetryStore, out: StepOutput) -> None:
        """MISSION entered: the mission reference from the hold point (or where the vehicle is), in
        the FC's local frame; after a failsafe recovery only the waypoints not yet reached."""
        pos, att = st.position, st.attitude
        hold = self._hold
        if hold is None and pos is not None and att is not None:
            hold = hold_sample(pos.p_ned, yaw_of(att.q_ned_frd))
        if hold is None:
            return
        z0 = self.ground_z_ned(st)
        local = mission_in_local_frame(self.mission, z0)
        self.contact.mission = local  # the remaining path after a contact, in the same frame
        first = 0
        if self.reference is not None:  # after a failsafe recovery: the waypoints not yet reached
            first = min(self._segment, len(local.waypoints) - 1)
            local = local.model_copy(update={"waypoints": list(local.waypoints[first:])})
        self.reference = MissionReference(local, hold.p_ned, hold.yaw_rad, now, self.budget)
        out.events.append(Event(now, "mission_start", "mission reference started",
                                {"p0_ned": list(hold.p_ned), "yaw0_rad": hold.yaw_rad,
                                 "ground_z_ned_m": z0, "duration_s": self.reference.duration_s,
                                 "first_waypoint": first,
                                 "accel_capped_segments": self.reference.capped_segments}))
        self._segment_base = first

    def _update_kinematic_observer(self, now: float, st: TelemetryStore) -> None:
        """A new IMU sample: the velocity observer predicts on it and corrects on a new position."""
        kin, pos, att = self.kin, st.position, st.attitude
        if kin is None or st.imu is None or att is None:
            return
        kin.predict(now, st.imu.acc_frd, att.q_ned_frd)
        if pos is not None and st.position_fc_s != self._kin_pos_t:
            self._kin_pos_t = st.position_fc_s
            kin.correct(st.position_fc_s, pos.p_ned, pos.v_ned)

    def _choose_reference(self, now: float, phase: Phase, pos: PositionMsg, att: AttitudeMsg) -> RefSample:
        """3. The mission reference in MISSION / DONE, the latched hold in PRESTREAM / OFFBOARD,
        otherwise a hold of the current position and yaw."""
        if phase in (Phase.MISSION, Phase.DONE) and self.reference is not None:
            return self.reference.sample(now)
        if (phase in (Phase.PRESTREAM, Phase.OFFBOARD) or self._mission_wait_t0 is not None) and self._hold is not None:
            return self._hold
        return hold_sample(pos.p_ned, yaw_of(att.q_ned_frd))

    def _tracking_command(self, now: float, phase: Phase, pos: PositionMsg, att: AttitudeMsg,
                          ref: RefSample, cp: PipelineOut, out: StepOutput) -> AttitudeCommand | None:
        """5. The SE(3) controller's command (it keeps its state in STABILIZE for a bumpless return);
        None, with one warning event, when it refuses its input (NaN)."""
        dt = 0.0 if self._last_ctrl_t is None else min(MAX_CONTROL_DT_S, max(0.0, now - self._last_ctrl_t))
        self._last_ctrl_t = now
        kin = self.kin
        try:
            v_ctrl = kin.v_ned if kin is not None and kin.ready else pos.v_ned
            return self.controller.update(dt, pos.p_ned, v_ctrl, att.q_ned_frd, ref, ext_ff_ned=self._wind_ff(),
                                          integrate=phase in INTEGRATING_PHASES and cp.command is None)
        except ValueError as e:
            if not self._nan_reported:
                out.events.append(Event(now, "warning", f"controller refused input, no setpoint: {e}"))
                self._nan_reported = True
            return None

    def _wind_ff(self) -> Vec3 | None:
        """The wind the contact pipeline learned, for the tracking controller to counteract (contact handling
        on and ``tracking.wind_feedforward``; the baseline tracks without it)."""
        if not (self.cfg.tracking.wind_feedforward and self.contact.enabled):
            return None
        return self.contact.wind_feedforward()

    def _fill_diag(self, d: TickDiag, pos: PositionMsg, ref: RefSample, cmd: AttitudeCommand | None) -> None:
        """The tick's diagnostics: contact mode, estimator and detector, reference, measurement, command."""
        d.mode = self.contact.mode
        est, det = self.contact.est, self.contact.det
        if est is not None:
            d.f_ext_frd, d.m_ext_frd, d.est_source = est.f_ext_frd, est.m_ext_frd, est.source
            d.f_raw_frd, d.m_raw_frd = est.f_raw_frd, est.m_raw_frd
        if self.contact.disturbance.active:
            d.dist_ned = self.contact.disturbance.d_ned
        if det is not None:
            d.det_stat_f, d.det_stat_m, d.in_contact = det.stat_force, det.stat_moment, det.in_contact
        d.ref_p_ned, d.ref_v_ned, d.ref_yaw_rad, d.segment_index = ref.p_ned, ref.v_ned, ref.yaw_rad, ref.segment_index
        d.meas_p_ned, d.meas_v_ned = pos.p_ned, pos.v_ned
        if cmd is not None:
            d.cmd_q_ned_frd, d.thrust_norm, d.thrust_n = cmd.q_ned_frd, cmd.thrust_norm, cmd.thrust_n
