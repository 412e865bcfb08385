"""PX4-like flight-controller behaviour over MAVLink: estimator, modes, commands, streams.

No sockets and no clocks here: :class:`Px4Endpoint` consumes decoded messages with the sim
time and produces packed MAVLink bytes; the runner moves them. It decides what the
simulated FC controls each inner-loop tick (:meth:`control_target`). It imports nothing
from the companion but the configuration schemas: MAVLink through :mod:`sitl_shim.fc.wire`,
rotations through :mod:`sitl_shim.physics.shim_math`, its own thrust mapping and PX4 mode layout.

Frames. Positions given to the endpoint are the simulator's (ground truth, or the sensor
model's noisy copy of it): NED, origin on the ground below the start. The FC's own frame
(EKF2's local frame) differs by a z offset that drifts (``sim.estimator``): what the FC
reports (LOCAL_POSITION_NED, HOME_POSITION, GLOBAL_POSITION_INT) and what its own position
controller holds are in that frame; :meth:`control_target` turns its setpoints back into
the simulator's frame for the runner's controllers (a pure translation, so controlling
either frame is the same).

Behaviour modelled on PX4 (PX4-Autopilot main of 2024-07, the build in ../shared/px4-sitl;
../shared/REFERENCE-mavlink.md):
- HEARTBEAT as autopilot PX4 (12); custom_mode main << 16 | sub << 24
  (src/modules/commander/px4_custom_mode.h).
- The onboard link's default stream rates (src/modules/mavlink/mavlink_main.cpp,
  ``streams_mode_onboard``); MAV_CMD_SET_MESSAGE_INTERVAL (511) up to the IMU rate;
  MAV_CMD_REQUEST_MESSAGE (512). TIMESYNC: requests answered (tc1 = FC time in ns, ts1
  echoed) and the FC's own requests sent at 10 Hz (src/modules/mavlink/mavlink_timesync.cpp).
- Estimator readiness: ARM is TEMPORARILY_REJECTED with "Preflight Fail: ekf2 missing data"
  until EKF2 has converged (commander/HealthAndArmingChecks/checks/estimatorCheck.cpp);
  ESTIMATOR_STATUS.flags grow in the stages the SITL showed, complete just before arming is
  allowed; GLOBAL_POSITION_INT only once ready. Home exists from boot (as on the SITL) and
  is set again at arming.
- MAV_CMD_NAV_TAKEOFF (22): param7 AMSL (NaN: current altitude + MIS_TAKEOFF_ALT 2.5 m),
  below the current altitude: "Already higher than takeoff altitude" and no climb (the SITL
  stays in AUTO.TAKEOFF on the ground until COM_DISARM_PRFLT disarms it); disarmed: ACCEPTED,
  no mode change (as the SITL);
  param5/param6 latitude/longitude (NaN: here), param4 yaw in degrees (NaN: current heading)
  (src/modules/navigator/takeoff.cpp ``set_takeoff_position``, navigator_main.cpp).
- Landing: DO_SET_MODE AUTO.LAND or MAV_CMD_NAV_LAND (21): descent at MPC_LAND_SPEED
  0.7 m/s, landed ``LAND_DETECT_S`` after touchdown (src/modules/land_detector), disarm
  COM_DISARM_LAND 2 s after landing, COM_DISARM_PRFLT 10 s after arming without take-off
  (src/modules/commander/Commander.cpp ``checkForAutoDisarm`` / ``disarm``).
- OFFBOARD is refused until SET_ATTITUDE_TARGET has streamed for ``OFFBOARD_MIN_STREAM_S``
  with no gap above 0.5 s; in OFFBOARD, no setpoint for ``setpoint_loss_timeout_s``
  (COM_OF_LOSS_T) falls back to AUTO.LOITER (hold) with a STATUSTEXT.
- ESC telemetry per ``sim.esc_telemetry`` (full / 10hz / off; PX4 SIH sends none but ACKs).

Trust (README "Trust on the link"). Messages are taken only from the client's (system, component):
``allowed_senders`` if given (``--allow-sender``; component 0 means any component of that system),
else the first sender of a command-class message (COMMAND_LONG/INT, SET_ATTITUDE_TARGET, SET_MODE,
SET_POSITION_TARGET_*, ...) or of a GCS / onboard-controller HEARTBEAT, fixed from then on. The
rest is dropped and counted by source (``foreign_senders``). With ``signing`` (:class:`wire.Signing`)
every frame must be correctly signed first (drops counted by reason) and everything sent is signed.
:meth:`admit` is the frame-level gate the runner calls first, :meth:`is_client` tells it whether a
datagram's sender may become the telemetry destination.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

from scenario_schema import SimOptions, Vehicle

from sitl_shim.fc import wire  # first: it sets MAVLINK20 before pymavlink is imported
from sitl_shim.fc.commands import CommandHandling, _int  # noqa: F401 (_int re-exported)
from sitl_shim.fc.inner_loop import ThrustMap
from sitl_shim.fc.px4_defs import (  # noqa: F401 (re-exported: the endpoint's names as before the split)
    ATT_IGNORE_ATTITUDE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_ROLL_RATE, ATT_IGNORE_THRUST, ATT_IGNORE_YAW_RATE, COMMAND_TYPES,
    COM_DISARM_LAND_S, COM_DISARM_PRFLT_S, DEFAULT_RATES_HZ, EARTH_RADIUS_M, ESC_10HZ_MIN_INTERVAL_S, ESC_MSGS,
    ESTIMATOR_ATTITUDE, ESTIMATOR_POS_HORIZ_ABS, ESTIMATOR_POS_HORIZ_REL, ESTIMATOR_POS_VERT_ABS, ESTIMATOR_POS_VERT_AGL,
    ESTIMATOR_PRED_POS_HORIZ_ABS, ESTIMATOR_PRED_POS_HORIZ_REL, ESTIMATOR_READY_FLAGS, ESTIMATOR_STAGES,
    ESTIMATOR_VELOCITY_HORIZ, ESTIMATOR_VELOCITY_VERT, LAND_DETECT_S, LIFTOFF_HEIGHT_M, M, MAV_AUTOPILOT_INVALID,
    MAV_AUTOPILOT_PX4, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_REQUEST_MESSAGE, MAV_CMD_SET_MESSAGE_INTERVAL, MAV_LANDED_STATE_IN_AIR,
    MAV_LANDED_STATE_LANDING, MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_TAKEOFF, MAV_MODE_FLAG_AUTO,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_GUIDED, MAV_MODE_FLAG_SAFETY_ARMED, MAV_MODE_FLAG_STABILIZE,
    MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_FAILED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_UNSUPPORTED,
    MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING, MAV_STATE_ACTIVE, MAV_STATE_STANDBY, MAV_TYPE_GCS,
    MAV_TYPE_ONBOARD_CONTROLLER, MAV_VTOL_STATE_MC, MIS_TAKEOFF_ALT_M, MPC_LAND_SPEED_M_S, MSG_ATTITUDE,
    MSG_ATTITUDE_QUATERNION, MSG_AUTOPILOT_VERSION, MSG_ESC_INFO, MSG_ESC_STATUS, MSG_ESTIMATOR_STATUS,
    MSG_EXTENDED_SYS_STATE, MSG_GLOBAL_POSITION_INT, MSG_HEARTBEAT, MSG_HIGHRES_IMU, MSG_HOME_POSITION,
    MSG_LOCAL_POSITION_NED, MSG_SET_ATTITUDE_TARGET, MSG_SYS_STATUS, MSG_TIMESYNC, MSG_VIBRATION, OFFBOARD_MAX_GAP_S,
    OFFBOARD_MIN_STREAM_S, PX4_AUTO_LAND, PX4_AUTO_LOITER, PX4_AUTO_MISSION, PX4_AUTO_READY, PX4_AUTO_RTL, PX4_AUTO_TAKEOFF,
    PX4_MAIN_ACRO, PX4_MAIN_ALTCTL, PX4_MAIN_AUTO, PX4_MAIN_MANUAL, PX4_MAIN_OFFBOARD, PX4_MAIN_POSCTL, PX4_MAIN_STABILIZED,
    SYS_STATUS_PREARM, SYS_STATUS_SENSORS, TAKEOFF_MIN_CLIMB_M, UINT16_MAX, _AUTO_NAMES, _MAIN_NAMES, px4_custom_mode,
    px4_mode_name,
)
from sitl_shim.fc.streams import Telemetry, _cm_s, _Stream  # noqa: F401 (_cm_s re-exported)
from sitl_shim.fc.supervision import Supervision
from sitl_shim.physics.shim_math import GRAVITY_M_S2, euler_zyx, heading, quat_unit  # noqa: F401 (re-exported)

from pymavlink import mavutil  # noqa: E402,F401,I001  (after wire; re-exported)


@dataclass
class Setpoint:
    q_ned_frd: tuple[float, float, float, float] | None
    rates_frd: tuple[float, float, float] | None
    yaw_rate_ff: float
    thrust_n: float  # newtons through the shim's ThrustMap (sitl_shim.fc.inner_loop, the one conversion point)
    t_s: float
    tag_ms: int
    thrust_norm: float = 0.0  # SET_ATTITUDE_TARGET's normalized thrust, clipped to [0, 1]


@dataclass(frozen=True)
class ControlTarget:
    """What the FC's controllers do this tick (positions in the simulator's frame)."""

    kind: str  # "off" (disarmed), "idle" (armed on ground), "position", "attitude"
    p_sp_ned: tuple[float, float, float] | None = None
    yaw_sp: float = 0.0
    setpoint: Setpoint | None = None


@dataclass
class Home:
    p_fc_ned: tuple[float, float, float]  # in the FC's local frame
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    yaw: float


@dataclass
class Px4Endpoint(CommandHandling, Supervision, Telemetry):
    vehicle: Vehicle
    sim: SimOptions
    system_id: int = 1
    component_id: int = 1
    seed: int = 0
    armed: bool = False
    main_mode: int = PX4_MAIN_AUTO
    sub_mode: int = PX4_AUTO_LOITER
    landed: bool = True
    statustext_log: list[tuple[float, int, str]] = field(default_factory=list)
    client_seen: bool = False
    # (system, component) pairs whose messages are taken; None: the first commanding sender (module doc)
    allowed_senders: frozenset[tuple[int, int]] | None = None
    signing: wire.Signing | None = None

    def __post_init__(self) -> None:
        self.link = wire.Link(self.system_id, self.component_id, self.signing)
        self.foreign_senders: dict[tuple[int, int], int] = {}  # (sysid, compid) -> frames dropped
        self.mav = self.link.mav
        self.thrust_map = ThrustMap(self.vehicle)  # the inner loop's: one thrust mapping in the shim
        self.max_rate_hz = float(self.sim.imu_hz)
        self._streams = {mid: _Stream(self._clamp_interval(mid, 1.0 / hz)) for mid, hz in DEFAULT_RATES_HZ.items()}
        self._hb = _Stream(1.0)
        self.setpoint: Setpoint | None = None
        self._stream_start_t: float | None = None
        # FC-frame setpoints of the AUTO modes
        self._hold_p: tuple[float, float, float] | None = None
        self._hold_yaw = 0.0
        self._takeoff_p: tuple[float, float, float] | None = None
        self._takeoff_yaw = 0.0
        self._land_xy: tuple[float, float] | None = None
        self._land_z_sp = 0.0
        self._land_t = 0.0
        self.home: Home | None = None
        self._out: list[bytes] = []
        self._once: list[int] = []
        self.last_tag_ms = -1
        self.esc_counter = 0
        self._esc_connection = 1 if self.sim.esc_telemetry == "10hz" else 5
        # the simulated EKF2, drawn from the seed
        est = self.sim.estimator
        rng = random.Random(f"bumpfly-estimator-{self.seed}")
        self.ready_after_s = rng.uniform(*est.ready_after_s)
        self.z_offset0_m = rng.uniform(*est.z_offset_m)
        self.z_drift_m_s = rng.uniform(-est.z_drift_max_m_s, est.z_drift_max_m_s)
        self.estimator_ready = False  # arming allowed, global position valid
        self.estimator_flags = 0
        # commander / land detector state
        self.t_armed = 0.0
        self.taken_off = False  # since arming (Commander's _have_taken_off_since_arming)
        self._ground_since: float | None = None
        self._landed_since: float | None = None
        h = self.sim.home
        self._lat0, self._lon0, self._alt0 = h.latitude_deg, h.longitude_deg, h.altitude_amsl_m
        self._cos_lat0 = math.cos(math.radians(self._lat0))

    # ------------------------------------------------------------------ estimator frame
    def z_offset_m(self, t_s: float) -> float:
        """The FC's local z minus the simulator's at sim time ``t_s``."""
        return self.z_offset0_m + self.z_drift_m_s * t_s

    def to_fc(self, p_ned, t_s: float) -> tuple[float, float, float]:
        return (p_ned[0], p_ned[1], p_ned[2] + self.z_offset_m(t_s))

    def to_sim(self, p_fc, t_s: float) -> tuple[float, float, float]:
        return (p_fc[0], p_fc[1], p_fc[2] - self.z_offset_m(t_s))

    def global_of(self, p_fc) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) of an FC-frame position: flat earth about the origin."""
        lat = self._lat0 + math.degrees(p_fc[0] / EARTH_RADIUS_M)
        lon = self._lon0 + math.degrees(p_fc[1] / (EARTH_RADIUS_M * self._cos_lat0))
        return lat, lon, self._alt0 - p_fc[2]

    def local_of(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(north, east) in metres of a latitude/longitude: the inverse of :meth:`global_of`."""
        return (math.radians(lat_deg - self._lat0) * EARTH_RADIUS_M,
                math.radians(lon_deg - self._lon0) * EARTH_RADIUS_M * self._cos_lat0)

    def _flags_at(self, t_s: float) -> int:
        """ESTIMATOR_STATUS.flags before the estimator is ready: the latest stage begun by ``t_s``."""
        flags, begun = 0, -math.inf
        for at, f in ESTIMATOR_STAGES:
            t_stage = at if at >= 0.0 else self.ready_after_s + at
            if begun <= t_stage <= t_s:
                flags, begun = f, t_stage
        return flags

    def _set_home(self, p_ned, yaw: float, t_s: float) -> None:
        p_fc = self.to_fc(p_ned, t_s)
        lat, lon, alt = self.global_of(p_fc)
        self.home = Home(p_fc, lat, lon, alt, yaw)
        self._once.append(MSG_HOME_POSITION)

    # ------------------------------------------------------------------ state
    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.main_mode, self.sub_mode)

    @property
    def custom_mode(self) -> int:
        return px4_custom_mode(self.main_mode, self.sub_mode)

    def _set_mode(self, main: int, sub: int, t_s: float, p_ned, yaw: float) -> None:
        """Switch mode; ``p_ned`` is the simulator-frame position at the switch."""
        p_fc = self.to_fc(p_ned, t_s)
        if (main, sub) == (PX4_MAIN_AUTO, PX4_AUTO_LOITER):
            self._hold_p = p_fc
            self._hold_yaw = yaw
        elif (main, sub) == (PX4_MAIN_AUTO, PX4_AUTO_LAND):
            self._land_xy = (p_fc[0], p_fc[1])
            self._land_z_sp = p_fc[2]
            self._land_t = t_s
            self._hold_yaw = yaw
        self.main_mode, self.sub_mode = main, sub

    def _is(self, main: int, sub: int | None = None) -> bool:
        return self.main_mode == main and (sub is None or self.sub_mode == sub)

    def statustext(self, t_s: float, severity: int, text: str) -> None:
        self.statustext_log.append((t_s, severity, text))
        self._out.append(self.link.pack(self.mav.statustext_encode(severity, text[:50].encode())))

    # ------------------------------------------------------------------ input
    def _allowed(self, src: tuple[int, int]) -> bool:
        a = self.allowed_senders
        return src in a or (src[0], 0) in a

    def admit(self, frame: bytes) -> bool:
        """Frame-level gate before any decoding: the signature (when signing) and, once the client
        is known, the sender. False: dropped (counted)."""
        if self.signing is not None and self.signing.verify(frame) is not None:
            return False
        if self.allowed_senders is not None:
            src = _frame_src(frame)
            if src is not None and not self._allowed(src):
                self.foreign_senders[src] = self.foreign_senders.get(src, 0) + 1
                return False
        return True

    def is_client(self, frame: bytes) -> bool:
        """True if ``frame`` (admitted) came from the client: its datagram's address may receive telemetry."""
        src = _frame_src(frame)
        return src is not None and self.allowed_senders is not None and self._allowed(src)

    def _sender_ok(self, src: tuple[int, int], learn: bool) -> bool:
        if self.allowed_senders is None:
            if not learn:
                return True  # nobody is the client yet: harmless traffic (TIMESYNC, STATUSTEXT) is served
            self.allowed_senders = frozenset({src})
            self.statustext_log.append((0.0, MAV_SEVERITY_INFO, f"[shim] commands taken from {src[0]}:{src[1]} only"))
        if self._allowed(src):
            return True
        self.foreign_senders[src] = self.foreign_senders.get(src, 0) + 1
        return False

    def link_stats(self) -> dict:
        d = {"allowed_senders": sorted(f"{s}:{c}" for s, c in (self.allowed_senders or ())),
             # the 32 busiest; all of them in foreign_frames / foreign_sender_count
             "foreign_senders": {f"{s}:{c}": n for (s, c), n in sorted(
                 sorted(self.foreign_senders.items(), key=lambda kv: -kv[1])[:32])},
             "foreign_sender_count": len(self.foreign_senders),
             "foreign_frames": sum(self.foreign_senders.values()),
             "signing": self.signing is not None}
        if self.signing is not None:
            d["signed_accepted"] = self.signing.accepted
            d["signature_rejected"] = dict(sorted(self.signing.dropped.items()))
        return d

    def handle(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """Process one decoded message from a client at sim time ``t_s`` (``p_ned`` simulator frame)."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        learn = mtype in COMMAND_TYPES or (mtype == "HEARTBEAT" and msg.autopilot == MAV_AUTOPILOT_INVALID
                                           and msg.type in (MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER))
        if not self._sender_ok((msg.get_srcSystem(), msg.get_srcComponent()), learn):
            return
        if self.allowed_senders is not None:
            self.client_seen = True
        if mtype == "SET_ATTITUDE_TARGET":
            if msg.target_system in (0, self.system_id):
                self._on_setpoint(msg, t_s)
        elif mtype == "COMMAND_LONG":
            if msg.target_system in (0, self.system_id) and msg.target_component in (0, self.component_id):
                self._on_command(msg, t_s, p_ned, yaw)
        elif mtype == "TIMESYNC":
            if msg.tc1 == 0:  # a request: answer with our time, echo theirs (mavlink_timesync.cpp)
                self._out.append(self.link.pack(self.mav.timesync_encode(int(t_s * 1e9), msg.ts1)))
        elif mtype == "STATUSTEXT":
            self.statustext_log.append((t_s, msg.severity, f"[{msg.get_srcComponent()}] {msg.text}"))

    def _on_setpoint(self, msg, t_s: float) -> None:
        self.attitude_target(t_s, msg.time_boot_ms, msg.type_mask, tuple(msg.q),
                             (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), msg.thrust)

    def handle_frame(self, frame: bytes, t_s: float) -> bool:
        """Fast path for SET_ATTITUDE_TARGET (once per IMU sample in lockstep): True if ``frame``
        was one and has been handled; False to hand it to pymavlink."""
        if wire.frame_id(frame, self.signing is not None) != MSG_SET_ATTITUDE_TARGET:
            return False
        v = wire.unpack_frame(frame, wire.SET_ATTITUDE_TARGET)
        if v is None:
            return False
        if not self._sender_ok((frame[5], frame[6]), True):
            return True
        # wire order: time_boot_ms, q[4], roll, pitch, yaw rate, thrust, target_system, target_component, type_mask
        self.client_seen = True
        if v[9] in (0, self.system_id):
            self.attitude_target(t_s, v[0], v[11], (v[1], v[2], v[3], v[4]), (v[5], v[6], v[7]), v[8])
        return True

    def attitude_target(self, t_s: float, time_boot_ms: int, type_mask: int, q_wxyz, rates_frd, thrust: float) -> None:
        """A SET_ATTITUDE_TARGET addressed to us, as PX4 interprets it."""
        tm = type_mask
        if not all(math.isfinite(v) for v in (*q_wxyz, *rates_frd, thrust)):
            self.statustext(t_s, MAV_SEVERITY_WARNING, "SET_ATTITUDE_TARGET with NaN ignored")
            return
        q = None
        if not tm & ATT_IGNORE_ATTITUDE:
            try:
                q = quat_unit(q_wxyz)
            except ValueError:
                return
        rates = None
        if q is None:
            rates = (0.0 if tm & ATT_IGNORE_ROLL_RATE else rates_frd[0],
                     0.0 if tm & ATT_IGNORE_PITCH_RATE else rates_frd[1],
                     0.0 if tm & ATT_IGNORE_YAW_RATE else rates_frd[2])
        yaw_ff = 0.0 if (tm & ATT_IGNORE_YAW_RATE or q is None) else rates_frd[2]
        prev = self.setpoint
        if tm & ATT_IGNORE_THRUST and prev:
            thrust_norm, thrust_n = prev.thrust_norm, prev.thrust_n
        else:
            thrust_norm = min(1.0, max(0.0, float(thrust)))
            thrust_n = self.thrust_map.collective_newtons(thrust_norm)
        if prev is None or t_s - prev.t_s > OFFBOARD_MAX_GAP_S:
            self._stream_start_t = t_s
        self.setpoint = Setpoint(q, rates, yaw_ff, thrust_n, t_s, time_boot_ms, thrust_norm)
        self.last_tag_ms = time_boot_ms

    # ------------------------------------------------------------------ control
    def control_target(self, p_ned, yaw: float, t_s: float = 0.0) -> ControlTarget:
        """This tick's control target; positions in the simulator's frame at sim time ``t_s``."""
        if not self.armed:
            return ControlTarget("off")
        if self._is(PX4_MAIN_OFFBOARD) and self.setpoint is not None:
            return ControlTarget("attitude", setpoint=self.setpoint)
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) and self._takeoff_p is not None:
            tp = self.to_sim(self._takeoff_p, t_s)
            if self.landed and tp[2] > p_ned[2] - TAKEOFF_MIN_CLIMB_M:
                return ControlTarget("idle")  # nothing to climb to: stays on the ground
            return ControlTarget("position", p_sp_ned=tp, yaw_sp=self._takeoff_yaw)
        if self.landed:
            return ControlTarget("idle")
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_LAND) and self._land_xy is not None:
            p_sp = (self._land_xy[0], self._land_xy[1], self._land_z_sp)
            return ControlTarget("position", p_sp_ned=self.to_sim(p_sp, t_s), yaw_sp=self._hold_yaw)
        hold = self.to_sim(self._hold_p, t_s) if self._hold_p is not None else tuple(p_ned)
        return ControlTarget("position", p_sp_ned=hold, yaw_sp=self._hold_yaw)

    def landed_state(self) -> int:
        """EXTENDED_SYS_STATE.landed_state (mavlink streams/EXTENDED_SYS_STATE.hpp)."""
        if self.landed:
            return MAV_LANDED_STATE_ON_GROUND
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF):
            return MAV_LANDED_STATE_TAKEOFF
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_LAND):
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR


def _frame_src(frame: bytes) -> tuple[int, int] | None:
    """(system, component) in a MAVLink 2 or 1 frame's header; None for bytes that start no frame."""
    n = len(frame)
    if n >= 7 and frame[0] == 0xFD:
        return frame[5], frame[6]
    if n >= 5 and frame[0] == 0xFE:
        return frame[3], frame[4]
    return None
