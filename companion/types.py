"""The plain types the companion's layers share, and the MAVLink semantics the pure core needs.

Nothing here imports pymavlink or touches the environment (pymavlink's import sets MAVLINK20):
the flight core (:mod:`companion.core` and everything it calls) reads these names, the codec
(:mod:`companion.io.codec`) fills them from the wire and encodes them to it.

- decoded telemetry (:class:`ImuMsg` ... :class:`TimesyncMsg`, the union :data:`Telemetry`): SI
  units and FC times in seconds (``t_fc_s``); rotor speeds in rad/s, never rpm;
- outgoing descriptions (:class:`CommandLong`, :class:`StatusText`, :class:`AttitudeCommand`) and
  builders for the commands the sequencer sends (``cmd_*``);
- :class:`Event`, the record every layer appends to ``events.jsonl``;
- MAVLink numbers the core compares or sends (message ids, commands, results, severities, landed
  states, estimator flags) and PX4's custom modes. They are typed here as numbers so the core does
  not need pymavlink; ``tests/test_types.py`` checks each one against pymavlink's value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# --------------------------------------------------------------------------- MAVLink numbers (common.xml)

# message ids (stream requests, REQUEST_MESSAGE)
MSG_ID_HEARTBEAT = 0
MSG_ID_ATTITUDE = 30
MSG_ID_ATTITUDE_QUATERNION = 31
MSG_ID_LOCAL_POSITION_NED = 32
MSG_ID_COMMAND_LONG = 76
MSG_ID_COMMAND_ACK = 77
MSG_ID_SET_ATTITUDE_TARGET = 82
MSG_ID_HIGHRES_IMU = 105
MSG_ID_TIMESYNC = 111
MSG_ID_ESTIMATOR_STATUS = 230
MSG_ID_VIBRATION = 241
MSG_ID_HOME_POSITION = 242
MSG_ID_EXTENDED_SYS_STATE = 245
MSG_ID_STATUSTEXT = 253
MSG_ID_ESC_STATUS = 291  # not in pymavlink 2.4.50's common; companion.io.mavlink_ext defines it

# MAV_CMD
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512

# MAV_MODE_FLAG
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

# MAV_AUTOPILOT, MAV_COMPONENT
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12
MAV_COMP_ID_AUTOPILOT1 = 1

# MAV_RESULT
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4
MAV_RESULT_IN_PROGRESS = 5

# ESTIMATOR_STATUS_FLAGS (ESTIMATOR_STATUS.flags)
ESTIMATOR_ATTITUDE = 1
ESTIMATOR_VELOCITY_HORIZ = 2
ESTIMATOR_VELOCITY_VERT = 4
ESTIMATOR_POS_HORIZ_REL = 8
ESTIMATOR_POS_HORIZ_ABS = 16
ESTIMATOR_POS_VERT_ABS = 32
ESTIMATOR_POS_VERT_AGL = 64
ESTIMATOR_CONST_POS_MODE = 128
ESTIMATOR_GPS_GLITCH = 1024
ESTIMATOR_ACCEL_ERROR = 2048
# what the companion flies on: attitude, velocity and a local position (relative is enough indoors)
ESTIMATOR_FLIGHT_FLAGS = (ESTIMATOR_ATTITUDE | ESTIMATOR_VELOCITY_HORIZ | ESTIMATOR_VELOCITY_VERT
                          | ESTIMATOR_POS_HORIZ_REL | ESTIMATOR_POS_VERT_ABS)

# MAV_LANDED_STATE
MAV_LANDED_STATE_UNDEFINED = 0
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2
MAV_LANDED_STATE_TAKEOFF = 3
MAV_LANDED_STATE_LANDING = 4

# MAV_SEVERITY
MAV_SEVERITY_EMERGENCY = 0
MAV_SEVERITY_ALERT = 1
MAV_SEVERITY_CRITICAL = 2
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
MAV_SEVERITY_DEBUG = 7

STATUSTEXT_MAX_CHARS = 50  # STATUSTEXT.text is char[50]

# --------------------------------------------------------------------------- PX4 custom modes (px4_custom_mode.h)

PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7

PX4_AUTO_READY = 1
PX4_AUTO_TAKEOFF = 2
PX4_AUTO_LOITER = 3
PX4_AUTO_MISSION = 4
PX4_AUTO_RTL = 5
PX4_AUTO_LAND = 6

_PX4_MAIN_NAMES = {
    PX4_MAIN_MANUAL: "MANUAL",
    PX4_MAIN_ALTCTL: "ALTCTL",
    PX4_MAIN_POSCTL: "POSCTL",
    PX4_MAIN_AUTO: "AUTO",
    PX4_MAIN_ACRO: "ACRO",
    PX4_MAIN_OFFBOARD: "OFFBOARD",
    PX4_MAIN_STABILIZED: "STABILIZED",
}
_PX4_AUTO_NAMES = {
    PX4_AUTO_READY: "READY",
    PX4_AUTO_TAKEOFF: "TAKEOFF",
    PX4_AUTO_LOITER: "LOITER",
    PX4_AUTO_MISSION: "MISSION",
    PX4_AUTO_RTL: "RTL",
    PX4_AUTO_LAND: "LAND",
}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode for a PX4 main/sub mode: main in bits 16-23, sub in 24-31."""
    return ((int(main) & 0xFF) << 16) | ((int(sub) & 0xFF) << 24)


def px4_decode_mode(custom_mode: int) -> tuple[int, int]:
    """(main, sub) from HEARTBEAT.custom_mode."""
    c = int(custom_mode)
    return (c >> 16) & 0xFF, (c >> 24) & 0xFF


def px4_mode_name(main: int, sub: int = 0) -> str:
    """"OFFBOARD", "AUTO.LOITER", "POSCTL" ...; unknown values as "MAIN3" / "AUTO.SUB9"."""
    name = _PX4_MAIN_NAMES.get(main, f"MAIN{main}")
    if main == PX4_MAIN_AUTO:
        return f"AUTO.{_PX4_AUTO_NAMES.get(sub, f'SUB{sub}')}"
    return name


# --------------------------------------------------------------------------- decoded telemetry (SI, FC time in s)


@dataclass(frozen=True, slots=True)
class ImuMsg:
    """HIGHRES_IMU. ``wire_time_usec`` is the FC's stamp as sent, kept only for the codec to echo in
    the tick's setpoint (the lockstep contract); compute with ``t_fc_s``."""

    t_fc_s: float  # FC boot time, s
    acc_frd: Vec3  # specific force, body FRD, m/s^2
    gyro_frd: Vec3  # body rates, FRD, rad/s
    wire_time_usec: int = 0


@dataclass(frozen=True, slots=True)
class AttitudeMsg:
    """ATTITUDE_QUATERNION."""

    t_fc_s: float  # FC boot time, s
    q_ned_frd: Quat  # (w, x, y, z), body FRD -> world NED
    omega_frd: Vec3  # rad/s


@dataclass(frozen=True, slots=True)
class PositionMsg:
    """LOCAL_POSITION_NED."""

    t_fc_s: float  # FC boot time, s
    p_ned: Vec3  # m
    v_ned: Vec3  # m/s


@dataclass(frozen=True, slots=True)
class EscMsg:
    """ESC_STATUS: one batch of four ESCs; rotor speeds unsigned (the wire's rpm sign dropped)."""

    t_fc_s: float  # FC boot time, s
    index: int  # first ESC of this batch of four
    rotor_speed_rad_s: tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class VibrationMsg:
    """VIBRATION: cumulative accelerometer clipping counts of up to three IMUs (PX4: summed over
    each accelerometer's axes)."""

    t_fc_s: float  # FC boot time, s
    clipping: tuple[int, int, int]


@dataclass(frozen=True, slots=True)
class HeartbeatMsg:
    armed: bool
    main: int  # PX4 main mode (only meaningful for autopilot == MAV_AUTOPILOT_PX4)
    sub: int
    system_status: int
    type: int
    autopilot: int
    base_mode: int = 0
    custom_mode: int = 0
    src_system: int = 0
    src_component: int = 0

    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.main, self.sub)


@dataclass(frozen=True, slots=True)
class ExtSysStateMsg:
    landed_state: int  # MAV_LANDED_STATE_*
    vtol_state: int = 0


@dataclass(frozen=True, slots=True)
class CommandAckMsg:
    command: int  # MAV_CMD_*
    result: int  # MAV_RESULT_*
    src_system: int = 0
    src_component: int = 0


@dataclass(frozen=True, slots=True)
class StatusTextMsg:
    severity: int  # MAV_SEVERITY_*
    text: str
    src_system: int = 0
    src_component: int = 0


@dataclass(frozen=True, slots=True)
class HomeMsg:
    """HOME_POSITION: the home's geodetic position (altitude AMSL, what NAV_TAKEOFF's param7 is in on
    PX4) and its position in the local NED frame (``p_ned``: where the ground is in that frame)."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    p_ned: Vec3  # m
    t_fc_s: float = 0.0  # FC boot time, s (0 when the FC does not stamp it)


@dataclass(frozen=True, slots=True)
class EstimatorStatusMsg:
    """ESTIMATOR_STATUS: which of the FC's estimates are valid (``flags``, ESTIMATOR_* bits)."""

    t_fc_s: float  # FC boot time, s
    flags: int

    def valid_for_flight(self) -> bool:
        f = self.flags
        return (f & ESTIMATOR_FLIGHT_FLAGS) == ESTIMATOR_FLIGHT_FLAGS and not f & (ESTIMATOR_GPS_GLITCH
                                                                                  | ESTIMATOR_ACCEL_ERROR)

    def missing(self) -> list[str]:
        names = {ESTIMATOR_ATTITUDE: "attitude", ESTIMATOR_VELOCITY_HORIZ: "horizontal velocity",
                 ESTIMATOR_VELOCITY_VERT: "vertical velocity", ESTIMATOR_POS_HORIZ_REL: "horizontal position",
                 ESTIMATOR_POS_VERT_ABS: "vertical position"}
        out = [n for bit, n in names.items() if not self.flags & bit]
        if self.flags & ESTIMATOR_GPS_GLITCH:
            out.append("GPS glitch")
        if self.flags & ESTIMATOR_ACCEL_ERROR:
            out.append("accelerometer error")
        return out


@dataclass(frozen=True, slots=True)
class TimesyncMsg:
    """TIMESYNC: ``tc1 == 0`` is a request (answer with our time in tc1, ts1 echoed); both in ns of
    their sender's clock, passed through untouched."""

    tc1: int
    ts1: int


Telemetry = (ImuMsg | AttitudeMsg | PositionMsg | EscMsg | HeartbeatMsg | ExtSysStateMsg | CommandAckMsg | StatusTextMsg
             | VibrationMsg | HomeMsg | EstimatorStatusMsg | TimesyncMsg)

# --------------------------------------------------------------------------- outgoing descriptions


@dataclass(frozen=True, slots=True)
class AttitudeCommand:
    """The controller's output, the setpoint to stream (SET_ATTITUDE_TARGET)."""

    q_ned_frd: Quat  # desired attitude, (w, x, y, z), body FRD -> world NED
    thrust_norm: float  # [0, 1]
    thrust_n: float  # the thrust asked for before normalization, N
    yaw_rate_ff: float  # rad/s, reference yaw rate (feed-forward; not sent yet)


@dataclass(frozen=True, slots=True)
class CommandLong:
    """A COMMAND_LONG to send (a description, not bytes); ``label`` is for logs."""

    command: int  # MAV_CMD_*
    params: tuple[float, float, float, float, float, float, float]
    label: str = ""
    # parameter indices (0-based) where NaN is meaningful ("unset": current position, heading);
    # NaN anywhere else is refused by the codec
    nan_ok: frozenset[int] = frozenset()


@dataclass(frozen=True, slots=True)
class StatusText:
    """A STATUSTEXT to send (text cut to STATUSTEXT_MAX_CHARS by the codec)."""

    severity: int  # MAV_SEVERITY_*
    text: str


@dataclass(frozen=True, slots=True)
class Event:
    """One line of ``events.jsonl``: what happened at FC time ``t_fc_s`` (s)."""

    t_fc_s: float
    kind: str  # "phase", "command", "failsafe", "pilot", "mission_complete", "warning", ...
    text: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"t_fc_s": self.t_fc_s, "kind": self.kind, "text": self.text, **self.data}


def cmd_arm(arm: bool = True, force: bool = False) -> CommandLong:
    return CommandLong(
        MAV_CMD_COMPONENT_ARM_DISARM,
        (1.0 if arm else 0.0, 21196.0 if force else 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        "ARM" if arm else "DISARM",
    )


def cmd_takeoff(altitude_amsl_m: float) -> CommandLong:
    """MAV_CMD_NAV_TAKEOFF as PX4 reads it (navigator ``takeoff.cpp``, commander ``Commander.cpp``):
    param7 is the target altitude **AMSL** (home altitude + height), param5/param6 the target
    latitude/longitude and param4 the yaw, where NaN means "current position / heading". Any finite
    param5/param6, 0.0 included, is a target: 0/0 would send the vehicle toward latitude 0,
    longitude 0. ``altitude_amsl_m`` NaN lets PX4 use MIS_TAKEOFF_ALT above home."""
    nan = math.nan
    return CommandLong(MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, nan, nan, nan, float(altitude_amsl_m)), "TAKEOFF",
                       nan_ok=frozenset({3, 4, 5, 6}))


def cmd_request_message(message_id: int) -> CommandLong:
    """MAV_CMD_REQUEST_MESSAGE: send ``message_id`` once (e.g. HOME_POSITION)."""
    return CommandLong(MAV_CMD_REQUEST_MESSAGE, (float(message_id), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
                       f"REQUEST_MESSAGE {message_id}")


def cmd_set_mode(main: int, sub: int = 0) -> CommandLong:
    """MAV_CMD_DO_SET_MODE with base mode CUSTOM_MODE_ENABLED, param2 main, param3 sub (PX4)."""
    return CommandLong(
        MAV_CMD_DO_SET_MODE,
        (float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub), 0.0, 0.0, 0.0, 0.0),
        f"SET_MODE {px4_mode_name(main, sub)}",
    )


def cmd_set_message_interval(message_id: int, rate_hz: float) -> CommandLong:
    """MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval in microseconds."""
    interval_us = float(round(1e6 / rate_hz)) if rate_hz > 0 else -1.0
    return CommandLong(
        MAV_CMD_SET_MESSAGE_INTERVAL,
        (float(message_id), interval_us, 0.0, 0.0, 0.0, 0.0, 0.0),
        f"SET_MESSAGE_INTERVAL {message_id}",
    )
