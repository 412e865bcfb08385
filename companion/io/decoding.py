"""MAVLink to typed telemetry: message ids, the wire's units and their conversions, :func:`decode`.

Part of the codec (:mod:`companion.io.codec`, which re-exports every name here). Every unit and
time conversion of telemetry happens here and in the fast path (:mod:`companion.io.framing`):
FC times become seconds, rotor speeds rad/s, HOME_POSITION's integers degrees and metres.

MAVLink 2 is forced (``MAVLINK20=1`` before pymavlink is imported) and the ``common`` dialect is
used; MAVLink numbers come from pymavlink, not typed by hand. pymavlink 2.4.50's ``common`` lacks
ESC_INFO/ESC_STATUS, which PX4 sends for ESC telemetry; :mod:`companion.io.mavlink_ext` adds them
(upstream layout and CRC extra) and is imported here; :func:`esc_status_message` builds one.
"""

from __future__ import annotations

import math
import os
from typing import Any, Sequence

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.io import mavlink_ext  # noqa: E402,F401  (registers ESC_INFO / ESC_STATUS in the common dialect)
from companion.io.mavlink_ext import MAVLink_esc_status_message  # noqa: E402
from companion.types import (  # noqa: E402
    AttitudeMsg,
    CommandAckMsg,
    EscMsg,
    EstimatorStatusMsg,
    ExtSysStateMsg,
    HeartbeatMsg,
    HomeMsg,
    ImuMsg,
    PositionMsg,
    StatusTextMsg,
    Telemetry,
    TimesyncMsg,
    VibrationMsg,
    px4_decode_mode,
)

# --------------------------------------------------------------------------- ids and constants (pymavlink's)

MSG_ID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
MSG_ID_HIGHRES_IMU = mavlink.MAVLINK_MSG_ID_HIGHRES_IMU
MSG_ID_ATTITUDE_QUATERNION = mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
MSG_ID_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_ID_EXTENDED_SYS_STATE = mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_ID_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
MSG_ID_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
MSG_ID_ESC_STATUS = MAVLink_esc_status_message.id
MSG_ID_VIBRATION = mavlink.MAVLINK_MSG_ID_VIBRATION
MSG_ID_HOME_POSITION = mavlink.MAVLINK_MSG_ID_HOME_POSITION
MSG_ID_ESTIMATOR_STATUS = mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS
MSG_ID_TIMESYNC = mavlink.MAVLINK_MSG_ID_TIMESYNC

# SET_ATTITUDE_TARGET type_mask bits
ATT_IGNORE_ROLL_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
ATT_IGNORE_PITCH_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
ATT_IGNORE_YAW_RATE = mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE

STATUSTEXT_MAX_CHARS = 50  # STATUSTEXT.text is char[50]
NAMED_VALUE_MAX_CHARS = 10  # DEBUG_VECT / NAMED_VALUE_FLOAT name is char[10]

# unit and time conversions of the wire's integers (applied here only)
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
USEC_TO_S = 1e-6
MSEC_TO_S = 1e-3



# --------------------------------------------------------------------------- ESC_STATUS (291)


def esc_status_message(
    time_usec: int,
    index: int,
    rpm: Sequence[int],
    voltage: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    current: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
) -> MAVLink_esc_status_message:
    """An ESC_STATUS message object (for an FC/simulator side); ``msg.pack(mav)`` gives bytes."""
    if len(rpm) != 4 or len(voltage) != 4 or len(current) != 4:
        raise ValueError("ESC_STATUS carries exactly 4 ESCs")
    return MAVLink_esc_status_message(int(index), int(time_usec), [int(r) for r in rpm], list(voltage), list(current))


# --------------------------------------------------------------------------- typed telemetry




def _src(msg: Any) -> tuple[int, int]:
    try:
        return int(msg.get_srcSystem()), int(msg.get_srcComponent())
    except Exception:  # a message built locally, never on the wire
        return 0, 0


def imu_msg(time_usec: int, acc_frd: tuple[float, float, float], gyro_frd: tuple[float, float, float]) -> ImuMsg:
    """HIGHRES_IMU's values as the core sees them (FC time in s; the wire stamp kept to echo)."""
    return ImuMsg(time_usec * USEC_TO_S, acc_frd, gyro_frd, time_usec)


def esc_msg(time_usec: int, index: int, rpm: Sequence[int]) -> EscMsg:
    """ESC_STATUS's values as the core sees them: FC time in s, unsigned rotor speeds in rad/s."""
    return EscMsg(time_usec * USEC_TO_S, index, tuple(abs(r) * RPM_TO_RAD_S for r in rpm))


def _d_imu(msg: Any) -> Telemetry:
    return imu_msg(
        int(msg.time_usec),
        (float(msg.xacc), float(msg.yacc), float(msg.zacc)),
        (float(msg.xgyro), float(msg.ygyro), float(msg.zgyro)),
    )


def _d_att(msg: Any) -> Telemetry:
    return AttitudeMsg(
        int(msg.time_boot_ms) * MSEC_TO_S,
        (float(msg.q1), float(msg.q2), float(msg.q3), float(msg.q4)),
        (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed)),
    )


def _d_pos(msg: Any) -> Telemetry:
    return PositionMsg(
        int(msg.time_boot_ms) * MSEC_TO_S,
        (float(msg.x), float(msg.y), float(msg.z)),
        (float(msg.vx), float(msg.vy), float(msg.vz)),
    )


def _d_esc(msg: Any) -> Telemetry:
    r = msg.rpm
    return esc_msg(int(msg.time_usec), int(msg.index), (int(r[0]), int(r[1]), int(r[2]), int(r[3])))


def _d_heartbeat(msg: Any) -> Telemetry:
    main, sub = px4_decode_mode(msg.custom_mode)
    s, c = _src(msg)
    return HeartbeatMsg(
        armed=bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
        main=main,
        sub=sub,
        system_status=int(msg.system_status),
        type=int(msg.type),
        autopilot=int(msg.autopilot),
        base_mode=int(msg.base_mode),
        custom_mode=int(msg.custom_mode),
        src_system=s,
        src_component=c,
    )


def _d_vibration(msg: Any) -> Telemetry:
    return VibrationMsg(int(msg.time_usec) * USEC_TO_S, (int(msg.clipping_0), int(msg.clipping_1), int(msg.clipping_2)))


def _d_ext_sys_state(msg: Any) -> Telemetry:
    return ExtSysStateMsg(int(msg.landed_state), int(msg.vtol_state))


def _d_home(msg: Any) -> Telemetry:
    return HomeMsg(msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3,
                   (float(msg.x), float(msg.y), float(msg.z)),
                   int(getattr(msg, "time_usec", 0) or 0) * USEC_TO_S)


def _d_estimator_status(msg: Any) -> Telemetry:
    return EstimatorStatusMsg(int(msg.time_usec) * USEC_TO_S, int(msg.flags))


def _d_timesync(msg: Any) -> Telemetry:
    return TimesyncMsg(int(msg.tc1), int(msg.ts1))


def _d_command_ack(msg: Any) -> Telemetry:
    s, c = _src(msg)
    return CommandAckMsg(int(msg.command), int(msg.result), s, c)


def _d_statustext(msg: Any) -> Telemetry:
    text = msg.text
    if isinstance(text, (bytes, bytearray)):
        text = text.decode("utf-8", errors="replace")
    s, c = _src(msg)
    return StatusTextMsg(int(msg.severity), str(text).rstrip("\x00"), s, c)


# msg id -> its decoder (messages not listed are ignored)
_DECODERS: dict[int, Any] = {
    MSG_ID_HIGHRES_IMU: _d_imu,
    MSG_ID_ATTITUDE_QUATERNION: _d_att,
    MSG_ID_LOCAL_POSITION_NED: _d_pos,
    MSG_ID_ESC_STATUS: _d_esc,
    MSG_ID_HEARTBEAT: _d_heartbeat,
    MSG_ID_VIBRATION: _d_vibration,
    MSG_ID_EXTENDED_SYS_STATE: _d_ext_sys_state,
    MSG_ID_HOME_POSITION: _d_home,
    MSG_ID_ESTIMATOR_STATUS: _d_estimator_status,
    MSG_ID_TIMESYNC: _d_timesync,
    MSG_ID_COMMAND_ACK: _d_command_ack,
    MSG_ID_STATUSTEXT: _d_statustext,
}


def decode(msg: Any) -> Telemetry | None:
    """Typed telemetry from a pymavlink message; None for messages the companion ignores."""
    fn = _DECODERS.get(msg.get_msgId())
    return fn(msg) if fn is not None else None


# MAV_TYPE values that are not a vehicle: their HEARTBEAT never identifies the FC
NON_VEHICLE_MAV_TYPES = frozenset(getattr(mavlink, f"MAV_TYPE_{name}") for name in (
    "GCS", "ONBOARD_CONTROLLER", "GIMBAL", "ADSB", "CAMERA", "CHARGING_STATION", "FLARM", "SERVO", "ODID", "BATTERY",
    "PARACHUTE", "LOG", "OSD", "IMU", "GPS", "WINCH", "ILLUMINATOR"))
