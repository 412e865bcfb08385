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
from sitl_shim.fc.inner_loop import ThrustMap
from sitl_shim.physics.shim_math import GRAVITY_M_S2, euler_zyx, heading, quat_unit

from pymavlink import mavutil  # noqa: E402,I001  (after wire: PX4's custom mode numbers)

OFFBOARD_MIN_STREAM_S = 0.5
OFFBOARD_MAX_GAP_S = 0.5
# PX4 parameter defaults used here
MIS_TAKEOFF_ALT_M = 2.5  # navigator: default takeoff height above the current altitude
MPC_LAND_SPEED_M_S = 0.7  # mc_pos_control: descent speed of AUTO.LAND near the ground
# land_detector: touchdown to "landed" goes through ground contact, maybe landed and landed (the
# last LNDMC_TRIG_TIME 1 s); measured on the SITL (AUTO.LAND): 3-4 s from touchdown to ON_GROUND
LAND_DETECT_S = 3.0
COM_DISARM_LAND_S = 2.0  # commander: disarm this long after landing
COM_DISARM_PRFLT_S = 10.0  # commander: disarm this long after arming without take-off
LIFTOFF_HEIGHT_M = 0.15  # the simulator's "not on the ground any more" for the take-off flag
TAKEOFF_MIN_CLIMB_M = 0.2  # a takeoff target less than this above the vehicle does not spool up
EARTH_RADIUS_M = 6371000.0  # PX4 lib/geo CONSTANTS_RADIUS_OF_EARTH
UINT16_MAX = 0xFFFF
M = wire.mavlink  # pymavlink's common dialect: every MAVLink number below is its, none typed by hand
# SYS_STATUS sensors: 3D gyro, accel, mag, abs pressure, AHRS, pre-arm check passed
SYS_STATUS_PREARM = M.MAV_SYS_STATUS_PREARM_CHECK
SYS_STATUS_SENSORS = (M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
                      | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_AHRS | SYS_STATUS_PREARM)
# ESTIMATOR_STATUS flags (common.xml ESTIMATOR_STATUS_FLAGS)
ESTIMATOR_ATTITUDE, ESTIMATOR_VELOCITY_HORIZ, ESTIMATOR_VELOCITY_VERT = (
    M.ESTIMATOR_ATTITUDE, M.ESTIMATOR_VELOCITY_HORIZ, M.ESTIMATOR_VELOCITY_VERT)
ESTIMATOR_POS_HORIZ_REL, ESTIMATOR_POS_HORIZ_ABS, ESTIMATOR_POS_VERT_ABS = (
    M.ESTIMATOR_POS_HORIZ_REL, M.ESTIMATOR_POS_HORIZ_ABS, M.ESTIMATOR_POS_VERT_ABS)
ESTIMATOR_POS_VERT_AGL, ESTIMATOR_PRED_POS_HORIZ_REL, ESTIMATOR_PRED_POS_HORIZ_ABS = (
    M.ESTIMATOR_POS_VERT_AGL, M.ESTIMATOR_PRED_POS_HORIZ_REL, M.ESTIMATOR_PRED_POS_HORIZ_ABS)
ESTIMATOR_READY_FLAGS = (ESTIMATOR_ATTITUDE | ESTIMATOR_VELOCITY_HORIZ | ESTIMATOR_VELOCITY_VERT
                         | ESTIMATOR_POS_HORIZ_REL | ESTIMATOR_POS_HORIZ_ABS | ESTIMATOR_POS_VERT_ABS
                         | ESTIMATOR_POS_VERT_AGL | ESTIMATOR_PRED_POS_HORIZ_REL | ESTIMATOR_PRED_POS_HORIZ_ABS)
# EKF2's convergence as the SITL showed it (ESTIMATOR_STATUS at 1 Hz, arming tried every second):
# flags 0 at boot, 36 (VELOCITY_VERT | POS_VERT_ABS) from about 1 s, 101 (+ ATTITUDE, POS_VERT_AGL)
# about 3 s before arming is allowed, 895 (all of ESTIMATOR_READY_FLAGS) up to about 1 s before it
ESTIMATOR_STAGES = ((1.0, ESTIMATOR_VELOCITY_VERT | ESTIMATOR_POS_VERT_ABS),
                    (-3.0, ESTIMATOR_ATTITUDE | ESTIMATOR_VELOCITY_VERT | ESTIMATOR_POS_VERT_ABS | ESTIMATOR_POS_VERT_AGL),
                    (-1.0, ESTIMATOR_READY_FLAGS))  # (time after boot, or before ready if negative; flags)

# PX4 modes (src/modules/commander/px4_custom_mode.h), pymavlink's numbers (mavutil)
PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_POSCTL, PX4_MAIN_AUTO = (
    mavutil.PX4_CUSTOM_MAIN_MODE_MANUAL, mavutil.PX4_CUSTOM_MAIN_MODE_ALTCTL, mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL,
    mavutil.PX4_CUSTOM_MAIN_MODE_AUTO)
PX4_MAIN_ACRO, PX4_MAIN_OFFBOARD, PX4_MAIN_STABILIZED = (
    mavutil.PX4_CUSTOM_MAIN_MODE_ACRO, mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD, mavutil.PX4_CUSTOM_MAIN_MODE_STABILIZED)
PX4_AUTO_READY, PX4_AUTO_TAKEOFF, PX4_AUTO_LOITER, PX4_AUTO_MISSION = (
    mavutil.PX4_CUSTOM_SUB_MODE_AUTO_READY, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_TAKEOFF,
    mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION)
PX4_AUTO_RTL, PX4_AUTO_LAND = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_RTL, mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LAND
_MAIN_NAMES = {PX4_MAIN_MANUAL: "MANUAL", PX4_MAIN_ALTCTL: "ALTCTL", PX4_MAIN_POSCTL: "POSCTL", PX4_MAIN_AUTO: "AUTO",
               PX4_MAIN_ACRO: "ACRO", PX4_MAIN_OFFBOARD: "OFFBOARD", PX4_MAIN_STABILIZED: "STABILIZED"}
_AUTO_NAMES = {PX4_AUTO_READY: "READY", PX4_AUTO_TAKEOFF: "TAKEOFF", PX4_AUTO_LOITER: "LOITER",
               PX4_AUTO_MISSION: "MISSION", PX4_AUTO_RTL: "RTL", PX4_AUTO_LAND: "LAND"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of PX4's ``union px4_custom_mode``: main mode in bits 16-23, sub in 24-31."""
    return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)


def px4_mode_name(main: int, sub: int = 0) -> str:
    name = _MAIN_NAMES.get(main, f"MAIN{main}")
    return f"AUTO.{_AUTO_NAMES.get(sub, f'SUB{sub}')}" if main == PX4_MAIN_AUTO else name


# MAVLink constants used here (pymavlink's common dialect)
MAV_AUTOPILOT_PX4 = M.MAV_AUTOPILOT_PX4
MAV_STATE_STANDBY = M.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = M.MAV_STATE_ACTIVE
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MAV_MODE_FLAG_AUTO = M.MAV_MODE_FLAG_AUTO_ENABLED
MAV_MODE_FLAG_GUIDED = M.MAV_MODE_FLAG_GUIDED_ENABLED
MAV_MODE_FLAG_STABILIZE = M.MAV_MODE_FLAG_STABILIZE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED
MAV_RESULT_ACCEPTED = M.MAV_RESULT_ACCEPTED
MAV_RESULT_TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
MAV_RESULT_DENIED = M.MAV_RESULT_DENIED
MAV_RESULT_UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
MAV_RESULT_FAILED = M.MAV_RESULT_FAILED
MAV_LANDED_STATE_ON_GROUND = M.MAV_LANDED_STATE_ON_GROUND
MAV_LANDED_STATE_IN_AIR = M.MAV_LANDED_STATE_IN_AIR
MAV_LANDED_STATE_TAKEOFF = M.MAV_LANDED_STATE_TAKEOFF
MAV_LANDED_STATE_LANDING = M.MAV_LANDED_STATE_LANDING
MAV_VTOL_STATE_MC = M.MAV_VTOL_STATE_MC
MAV_SEVERITY_CRITICAL = M.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_WARNING = M.MAV_SEVERITY_WARNING
MAV_SEVERITY_INFO = M.MAV_SEVERITY_INFO
MAV_CMD_NAV_LAND = M.MAV_CMD_NAV_LAND
MAV_CMD_NAV_TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
MAV_CMD_DO_SET_MODE = M.MAV_CMD_DO_SET_MODE
MAV_CMD_COMPONENT_ARM_DISARM = M.MAV_CMD_COMPONENT_ARM_DISARM
MAV_CMD_SET_MESSAGE_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL
MAV_CMD_REQUEST_MESSAGE = M.MAV_CMD_REQUEST_MESSAGE
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
ATT_IGNORE_ROLL_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
ATT_IGNORE_PITCH_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
ATT_IGNORE_YAW_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
ATT_IGNORE_THRUST = M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
ATT_IGNORE_ATTITUDE = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE

# messages that command the FC: a sender's first one makes it the client when none is configured
COMMAND_TYPES = frozenset({"COMMAND_LONG", "COMMAND_INT", "SET_ATTITUDE_TARGET", "SET_MODE",
                           "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT", "MANUAL_CONTROL",
                           "PARAM_SET", "SETUP_SIGNING", "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_SET_CURRENT"})
MAV_AUTOPILOT_INVALID = M.MAV_AUTOPILOT_INVALID
MAV_TYPE_GCS, MAV_TYPE_ONBOARD_CONTROLLER = M.MAV_TYPE_GCS, M.MAV_TYPE_ONBOARD_CONTROLLER

MSG_HEARTBEAT = M.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = M.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = M.MAVLINK_MSG_ID_ATTITUDE
MSG_ATTITUDE_QUATERNION = M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
MSG_LOCAL_POSITION_NED = M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GLOBAL_POSITION_INT = M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_SET_ATTITUDE_TARGET = M.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
MSG_HIGHRES_IMU = M.MAVLINK_MSG_ID_HIGHRES_IMU
MSG_TIMESYNC = M.MAVLINK_MSG_ID_TIMESYNC
MSG_AUTOPILOT_VERSION = M.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ESTIMATOR_STATUS = M.MAVLINK_MSG_ID_ESTIMATOR_STATUS
MSG_VIBRATION = M.MAVLINK_MSG_ID_VIBRATION
MSG_HOME_POSITION = M.MAVLINK_MSG_ID_HOME_POSITION
MSG_EXTENDED_SYS_STATE = M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_ESC_INFO = wire.ESC_INFO.msg_id  # not in pymavlink 2.4.50: the shim's own definition (wire.py)
MSG_ESC_STATUS = wire.ESC_STATUS.msg_id
ESC_MSGS = (MSG_ESC_INFO, MSG_ESC_STATUS)
ESC_10HZ_MIN_INTERVAL_S = 0.1  # sim.esc_telemetry "10hz": UART ESC telemetry

# PX4 "onboard" link defaults (Hz), mavlink_main.cpp streams_mode_onboard; HEARTBEAT fixed at 1 Hz.
# ../shared/px4-sitl/README.md measured these on the real SITL, except GLOBAL_POSITION_INT and
# ESTIMATOR_STATUS (source only) and ESC_* (SIH has no ESC telemetry).
DEFAULT_RATES_HZ = {
    MSG_TIMESYNC: 10.0,
    MSG_HIGHRES_IMU: 50.0,
    MSG_LOCAL_POSITION_NED: 30.0,
    MSG_ATTITUDE: 100.0,
    MSG_ESC_INFO: 10.0,
    MSG_ESC_STATUS: 10.0,
    MSG_ATTITUDE_QUATERNION: 50.0,
    MSG_ESTIMATOR_STATUS: 1.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_GLOBAL_POSITION_INT: 50.0,
    MSG_HOME_POSITION: 0.5,
    MSG_SYS_STATUS: 5.0,
    MSG_VIBRATION: 0.5,
}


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
class _Stream:
    interval_s: float
    next_t: float = 0.0


@dataclass
class Home:
    p_fc_ned: tuple[float, float, float]  # in the FC's local frame
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    yaw: float


@dataclass
class Px4Endpoint:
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

    def _ack(self, cmd: int, result: int) -> None:
        self._out.append(self.link.pack(self.mav.command_ack_encode(cmd, result, 0, 0, 0, 0)))

    def _stream_ok(self, t_s: float) -> bool:
        sp = self.setpoint
        return (sp is not None and self._stream_start_t is not None and t_s - sp.t_s <= OFFBOARD_MAX_GAP_S
                and t_s - self._stream_start_t >= OFFBOARD_MIN_STREAM_S)

    def _clamp_interval(self, mid: int, interval_s: float) -> float:
        interval_s = max(interval_s, 1.0 / self.max_rate_hz)
        if mid in ESC_MSGS:
            if self.sim.esc_telemetry == "off":
                return math.inf
            if self.sim.esc_telemetry == "10hz":
                interval_s = max(interval_s, ESC_10HZ_MIN_INTERVAL_S)
        return interval_s

    def _on_command(self, msg, t_s: float, p_ned, yaw: float) -> None:
        cmd = msg.command
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            self._on_arm(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_NAV_TAKEOFF:
            self._on_takeoff(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_NAV_LAND:
            if not self.estimator_ready:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND, t_s, p_ned, yaw)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        elif cmd == MAV_CMD_DO_SET_MODE:
            self._on_set_mode(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            self._on_message_interval(msg, t_s)
        elif cmd == MAV_CMD_REQUEST_MESSAGE:
            self._on_request_message(msg)
        elif cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._once.append(MSG_AUTOPILOT_VERSION)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_set_mode(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """MAV_CMD_DO_SET_MODE: OFFBOARD (with a setpoint stream), AUTO.LOITER and AUTO.LAND."""
        cmd = msg.command
        main, sub = _int(msg.param2), _int(msg.param3)
        if not _int(msg.param1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
        elif main == PX4_MAIN_OFFBOARD:
            if self._stream_ok(t_s):
                self._set_mode(main, 0, t_s, p_ned, yaw)
                self._ack(cmd, MAV_RESULT_ACCEPTED)
            else:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                self.statustext(t_s, MAV_SEVERITY_WARNING, "Offboard refused: no setpoint stream")
        elif main == PX4_MAIN_AUTO and sub in (PX4_AUTO_LOITER, PX4_AUTO_LAND):
            if sub == PX4_AUTO_LAND and not self.estimator_ready:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._set_mode(main, sub, t_s, p_ned, yaw)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_message_interval(self, msg, t_s: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: 0 the default rate, negative off, else the interval in us."""
        cmd = msg.command
        mid, interval_us = _int(msg.param1, -1), msg.param2
        if mid not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        if interval_us == 0:
            self._streams[mid] = _Stream(self._clamp_interval(mid, 1.0 / DEFAULT_RATES_HZ[mid]), t_s)
        elif interval_us < 0:
            self._streams[mid] = _Stream(math.inf, math.inf)
        else:
            self._streams[mid] = _Stream(self._clamp_interval(mid, interval_us * 1e-6), t_s)
        self._ack(cmd, MAV_RESULT_ACCEPTED)  # also for ESC telemetry that never comes (PX4 SIH)

    def _on_request_message(self, msg) -> None:
        """MAV_CMD_REQUEST_MESSAGE: the message goes out once with the next outgoing()."""
        cmd = msg.command
        mid = _int(msg.param1, -1)
        if mid == MSG_HOME_POSITION and self.home is None:
            self._ack(cmd, MAV_RESULT_DENIED)  # mavlink_receiver.cpp: the stream sent nothing
        elif mid in ESC_MSGS and self.sim.esc_telemetry == "off":
            self._ack(cmd, MAV_RESULT_DENIED)
        elif mid in DEFAULT_RATES_HZ or mid in (MSG_AUTOPILOT_VERSION, MSG_HEARTBEAT):
            self._once.append(mid)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_arm(self, msg, t_s: float, p_ned, yaw: float) -> None:
        cmd = msg.command
        if msg.param1 >= 0.5:
            if not self.armed:
                if not self.estimator_ready:
                    # HealthAndArmingChecks/checks/estimatorCheck.cpp; commander answers TEMPORARILY_REJECTED
                    self.statustext(t_s, MAV_SEVERITY_CRITICAL, "Preflight Fail: ekf2 missing data")
                    self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                    return
                self.armed = True
                self.t_armed = t_s
                self.taken_off = False
                self._landed_since = t_s
                self._set_home(p_ned, yaw, t_s)  # commander sets home at arming
                if not self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) and not self._is(PX4_MAIN_OFFBOARD):
                    self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                self.statustext(t_s, MAV_SEVERITY_INFO, "Armed by external command")
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        elif self.landed or _int(msg.param2) == 21196:
            if self.armed:
                self._disarm(t_s, "external command")
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_DENIED)

    def _disarm(self, t_s: float, reason: str) -> None:
        """Commander::disarm: "Disarmed by <arm_disarm_reason_str>"."""
        self.armed = False
        self.landed = True
        self._ground_since = self._landed_since = None
        self.statustext(t_s, MAV_SEVERITY_INFO, f"Disarmed by {reason}")

    def _on_takeoff(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """navigator takeoff.cpp set_takeoff_position(), as the AUTO.TAKEOFF mode it starts."""
        cmd = msg.command
        if not self.estimator_ready:
            self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)  # mode requirements (position) not met
            return
        p_fc = self.to_fc(p_ned, t_s)
        cur_alt = self.global_of(p_fc)[2]
        if math.isfinite(msg.param7):
            alt = msg.param7
        else:
            alt = cur_alt + MIS_TAKEOFF_ALT_M
            self.statustext(t_s, MAV_SEVERITY_INFO, f"Using default takeoff altitude: {MIS_TAKEOFF_ALT_M:.1f} m")
        if alt < cur_alt:
            alt = cur_alt
            self.statustext(t_s, MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
        if math.isfinite(msg.param5) and math.isfinite(msg.param6):
            north, east = self.local_of(msg.param5, msg.param6)
        else:
            north, east = p_fc[0], p_fc[1]
        self._takeoff_p = (north, east, self._alt0 - alt)
        self._takeoff_yaw = math.radians(msg.param4) if math.isfinite(msg.param4) else yaw
        if self.armed:  # disarmed: ACCEPTED, and the SITL stays in its mode
            self.main_mode, self.sub_mode = PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF
        self._ack(cmd, MAV_RESULT_ACCEPTED)

    # ------------------------------------------------------------------ supervision
    def supervise(self, t_s: float, p_ned, v_ned, yaw: float, on_ground: bool, height_m: float = 0.0) -> None:
        """What the FC does by itself (called each IMU period): estimator, failsafes, mode
        completion, land detector, auto-disarm. ``on_ground``: resting on the floor;
        ``height_m``: height of the vehicle's bottom above the floor (simulator's truth)."""
        if self.home is None:
            self._set_home(p_ned, yaw, t_s)  # the SITL has a home (and answers REQUEST_MESSAGE 242) from boot
        if not self.estimator_ready:
            self.estimator_flags = self._flags_at(t_s)
            if t_s >= self.ready_after_s:
                self.estimator_ready = True
                self.estimator_flags = ESTIMATOR_READY_FLAGS
                self.statustext(t_s, MAV_SEVERITY_INFO, "Ready for takeoff!")
        p_fc = self.to_fc(p_ned, t_s)
        if self.armed and self._is(PX4_MAIN_OFFBOARD):
            sp = self.setpoint
            if sp is None or t_s - sp.t_s > self.sim.setpoint_loss_timeout_s:
                self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                self.statustext(t_s, 3, "Offboard setpoints lost: failsafe HOLD")
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) and self._takeoff_p is not None:
            tp = self._takeoff_p
            done = abs(p_fc[2] - tp[2]) < 0.1 and abs(v_ned[2]) < 0.3
            if done and not self.landed and math.hypot(p_fc[0] - tp[0], p_fc[1] - tp[1]) < 1.0:
                # takeoff.cpp: item reached -> mode completed, commander switches to Hold (on the
                # ground, "Already higher than takeoff altitude", the SITL stays in AUTO.TAKEOFF)
                self.main_mode, self.sub_mode = PX4_MAIN_AUTO, PX4_AUTO_LOITER
                self._hold_p, self._hold_yaw = tp, self._takeoff_yaw
        if self._is(PX4_MAIN_AUTO, PX4_AUTO_LAND) and self._land_xy is not None:
            dt = max(0.0, t_s - self._land_t)
            self._land_t = t_s
            # the descent setpoint moves at MPC_LAND_SPEED, never more than 1 m ahead of the vehicle
            self._land_z_sp = min(self._land_z_sp + MPC_LAND_SPEED_M_S * dt, p_fc[2] + 1.0)
        self._land_detector(t_s, on_ground, height_m)
        if self.armed:
            self._auto_disarm(t_s)

    def _land_detector(self, t_s: float, on_ground: bool, height_m: float) -> None:
        """land_detector (MC): landed after LAND_DETECT_S on the ground (in OFFBOARD with low thrust)."""
        if not self.armed:
            self.landed = True
            self._ground_since = None
            return
        if self.landed:
            if height_m > LIFTOFF_HEIGHT_M:
                self.landed = False
                self.taken_off = True
                self._ground_since = self._landed_since = None
            return
        low_thrust = True
        if self._is(PX4_MAIN_OFFBOARD) and self.setpoint is not None:
            low_thrust = self.setpoint.thrust_n < 0.3 * self.vehicle.mass_kg * GRAVITY_M_S2
        if on_ground and low_thrust:
            if self._ground_since is None:
                self._ground_since = t_s
            if t_s - self._ground_since >= LAND_DETECT_S:
                self.landed = True
                self._landed_since = t_s
        else:
            self._ground_since = None

    def _auto_disarm(self, t_s: float) -> None:
        """Commander::checkForAutoDisarm with COM_DISARM_LAND and COM_DISARM_PRFLT."""
        if self.taken_off:
            if self.landed and self._landed_since is not None and t_s - self._landed_since >= COM_DISARM_LAND_S:
                self._disarm(t_s, "landing")
        elif t_s - self.t_armed >= COM_DISARM_PRFLT_S:
            self._disarm(t_s, "auto preflight disarming")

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

    # ------------------------------------------------------------------ output
    def _due(self, stream: _Stream, t_s: float) -> bool:
        if t_s + 1e-9 >= stream.next_t:
            stream.next_t = max(stream.next_t + stream.interval_s, t_s + 0.5 * stream.interval_s)
            return True
        return False

    def heartbeat_bytes(self) -> bytes:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        if self.main_mode in (PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD):
            base |= MAV_MODE_FLAG_GUIDED | (MAV_MODE_FLAG_AUTO if self.main_mode == PX4_MAIN_AUTO else 0)
        status = MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
        return self.link.pack(self.mav.heartbeat_encode(self.vehicle.mav_type, MAV_AUTOPILOT_PX4, base,
                                                        self.custom_mode, status, 3))

    def outgoing(self, t_s: float, imu, att, pos, esc_rpm, battery_v: float, accel_clipping: int = 0) -> list[bytes]:
        """Packed messages due at sim time ``t_s``: queued replies first, HIGHRES_IMU last.

        ``imu`` is an ImuSample, ``att`` (q_ned_frd, omega_frd), ``pos`` (p_ned, v_ned) in the
        simulator's frame (reported in the FC's), ``esc_rpm`` a tuple of ints, ``accel_clipping``
        the accelerometer's cumulative clipping count (summed over its axes, as PX4 fills
        VIBRATION.clipping_0).
        """
        out, self._out = self._out, []
        t_ms = int(round(t_s * 1000.0))
        t_us = imu.time_usec
        once = set(self._once) if self._once else ()
        self._once = []
        self._out_status(out, t_s, t_us, once, battery_v)
        self._out_state(out, t_s, t_ms, once, att, pos)
        self._out_esc(out, t_s, t_us, once, esc_rpm, battery_v)
        st = self._streams
        due = self._due
        if due(st[MSG_VIBRATION], t_s) or MSG_VIBRATION in once:
            # vibration levels are not modelled (0); one accelerometer
            out.append(self.link.pack(self.mav.vibration_encode(t_us, 0.0, 0.0, 0.0, int(accel_clipping), 0, 0)))
        if due(st[MSG_HIGHRES_IMU], t_s) or MSG_HIGHRES_IMU in once:
            a, g = imu.acc_frd, imu.gyro_frd
            out.append(self.link.fast(wire.HIGHRES_IMU, t_us, a[0], a[1], a[2], g[0], g[1], g[2],
                                      0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 25.0, 0b111111, 0))
        return out

    def _out_status(self, out: list[bytes], t_s: float, t_us: int, once, battery_v: float) -> None:
        """outgoing(): HEARTBEAT, TIMESYNC, AUTOPILOT_VERSION, HOME_POSITION, SYS_STATUS,
        ESTIMATOR_STATUS, EXTENDED_SYS_STATE, those due."""
        mav, link = self.mav, self.link
        fast = link.fast
        st = self._streams
        due = self._due
        if due(self._hb, t_s) or MSG_HEARTBEAT in once:
            out.append(self.heartbeat_bytes())
        if due(st[MSG_TIMESYNC], t_s) or MSG_TIMESYNC in once:
            # the FC's own request (tc1 = 0, ts1 = its time in ns): mavlink_timesync.cpp
            out.append(fast(wire.TIMESYNC, 0, int(t_s * 1e9)))
        if MSG_AUTOPILOT_VERSION in once:
            out.append(link.pack(mav.autopilot_version_encode(
                0b1110_1100_1111, 0x010F0000, 0x010F0000, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8,
                0x26AC, 0x0011, 0x5348494D, list(b"bumpfly-sitl-shim\0\0")[:18])))
        home = self.home
        if (due(st[MSG_HOME_POSITION], t_s) or MSG_HOME_POSITION in once) and home is not None:
            hp = home.p_fc_ned
            out.append(link.pack(mav.home_position_encode(
                int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)), int(round(home.alt_amsl_m * 1000)),
                hp[0], hp[1], hp[2], [math.cos(0.5 * home.yaw), 0.0, 0.0, math.sin(0.5 * home.yaw)],
                0.0, 0.0, 0.0, t_us)))
        if due(st[MSG_SYS_STATUS], t_s) or MSG_SYS_STATUS in once:
            health = SYS_STATUS_SENSORS if self.estimator_ready else SYS_STATUS_SENSORS & ~SYS_STATUS_PREARM
            out.append(link.pack(mav.sys_status_encode(SYS_STATUS_SENSORS, SYS_STATUS_SENSORS, health, 200,
                                                       int(battery_v * 1000), -1, -1, 0, 0, 0, 0, 0, 0)))
        if due(st[MSG_ESTIMATOR_STATUS], t_s) or MSG_ESTIMATOR_STATUS in once:
            out.append(fast(wire.ESTIMATOR_STATUS, t_us, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.05, 0.05,
                            self.estimator_flags))
        if due(st[MSG_EXTENDED_SYS_STATE], t_s) or MSG_EXTENDED_SYS_STATE in once:
            out.append(link.pack(mav.extended_sys_state_encode(MAV_VTOL_STATE_MC, self.landed_state())))

    def _out_state(self, out: list[bytes], t_s: float, t_ms: int, once, att, pos) -> None:
        """outgoing(): ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, those due."""
        fast = self.link.fast
        st = self._streams
        due = self._due
        q, w = att
        if due(st[MSG_ATTITUDE], t_s) or MSG_ATTITUDE in once:
            r, p, y = euler_zyx(q)
            out.append(fast(wire.ATTITUDE, t_ms, r, p, y, w[0], w[1], w[2]))
        if due(st[MSG_ATTITUDE_QUATERNION], t_s) or MSG_ATTITUDE_QUATERNION in once:
            out.append(fast(wire.ATTITUDE_QUATERNION, t_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                            0.0, 0.0, 0.0, 0.0))
        lpn = due(st[MSG_LOCAL_POSITION_NED], t_s) or MSG_LOCAL_POSITION_NED in once
        gpi = (due(st[MSG_GLOBAL_POSITION_INT], t_s) or MSG_GLOBAL_POSITION_INT in once) and self.estimator_ready
        if lpn or gpi:
            v = pos[1]
            p = self.to_fc(pos[0], t_s)
            if lpn:
                out.append(fast(wire.LOCAL_POSITION_NED, t_ms, p[0], p[1], p[2], v[0], v[1], v[2]))
            if gpi:
                home = self.home
                lat, lon, alt = self.global_of(p)
                rel = alt - home.alt_amsl_m if home is not None else 0.0
                hdg = int(round(math.degrees(heading(q)) * 100.0)) % 36000
                out.append(fast(wire.GLOBAL_POSITION_INT, t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                int(round(alt * 1000.0)), int(round(rel * 1000.0)), _cm_s(v[0]), _cm_s(v[1]),
                                _cm_s(v[2]), hdg))

    def _out_esc(self, out: list[bytes], t_s: float, t_us: int, once, esc_rpm, battery_v: float) -> None:
        """outgoing(): ESC_STATUS and ESC_INFO (one message per four ESCs), those due."""
        fast = self.link.fast
        st = self._streams
        due = self._due
        n = len(esc_rpm)
        if due(st[MSG_ESC_STATUS], t_s) or MSG_ESC_STATUS in once:
            self.esc_counter = (self.esc_counter + 1) & 0xFFFF
            for i0 in range(0, n, 4):
                rpm = list(esc_rpm[i0:i0 + 4]) + [0] * max(0, i0 + 4 - n)
                volt = [battery_v if i0 + k < n else 0.0 for k in range(4)]
                out.append(fast(wire.ESC_STATUS, t_us, *rpm, *volt, 0.0, 0.0, 0.0, 0.0, i0))
        if due(st[MSG_ESC_INFO], t_s) or MSG_ESC_INFO in once:
            for i0 in range(0, n, 4):
                online = sum(1 << k for k in range(4) if i0 + k < n)
                # time_usec, error_count[4], counter, failure_flags[4], temperature[4] (cdegC), index,
                # count, connection_type (ESC_CONNECTION_TYPE: 5 DSHOT for "full", 1 SERIAL for "10hz"), info
                out.append(fast(wire.ESC_INFO, t_us, 0, 0, 0, 0, self.esc_counter, 0, 0, 0, 0,
                                3500, 3500, 3500, 3500, i0, n, self._esc_connection, online))

    def highres_imu_due_next(self, t_s: float) -> bool:
        """True when the next call to :meth:`outgoing` at ``t_s`` will include HIGHRES_IMU."""
        return t_s + 1e-9 >= self._streams[MSG_HIGHRES_IMU].next_t


def _frame_src(frame: bytes) -> tuple[int, int] | None:
    """(system, component) in a MAVLink 2 or 1 frame's header; None for bytes that start no frame."""
    n = len(frame)
    if n >= 7 and frame[0] == 0xFD:
        return frame[5], frame[6]
    if n >= 5 and frame[0] == 0xFE:
        return frame[3], frame[4]
    return None


def _cm_s(v: float) -> int:
    """m/s to GLOBAL_POSITION_INT's int16 cm/s, saturated."""
    return max(-32767, min(32767, int(round(v * 100.0))))


def _int(x: float, default: int = 0) -> int:
    """COMMAND_LONG parameter as int; NaN (MAVSDK fills unused parameters with it) gives ``default``."""
    return int(x) if math.isfinite(x) else default
