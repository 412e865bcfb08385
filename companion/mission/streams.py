"""REQUEST_STREAMS' commands: the stream intervals the companion asks the FC for, then HOME_POSITION."""

from __future__ import annotations

from companion import types as T
from companion.config import CompanionConfig
from companion.types import CommandLong

MAX_TRIES = 5  # sends of one setup command without an ack before going on


def stream_requests(cfg: CompanionConfig) -> list[tuple[int, float]]:
    """(message id, rate in Hz) of each stream to request, in order."""
    s = cfg.streams
    return [
        (T.MSG_ID_HIGHRES_IMU, s.highres_imu_hz),
        (T.MSG_ID_ATTITUDE_QUATERNION, s.attitude_quaternion_hz),
        (T.MSG_ID_LOCAL_POSITION_NED, s.local_position_ned_hz),
        (T.MSG_ID_ESC_STATUS, s.esc_status_hz),
        (T.MSG_ID_EXTENDED_SYS_STATE, s.extended_sys_state_hz),
        (T.MSG_ID_VIBRATION, s.vibration_hz),
        (T.MSG_ID_ESTIMATOR_STATUS, s.estimator_status_hz),
        (T.MSG_ID_ATTITUDE, s.attitude_hz),
    ]


def setup_commands(cfg: CompanionConfig) -> list[CommandLong]:
    """REQUEST_STREAMS' commands, in order: the stream intervals, then HOME_POSITION once."""
    cmds = [T.cmd_set_message_interval(mid, hz) for mid, hz in stream_requests(cfg)]
    cmds.append(T.cmd_request_message(T.MSG_ID_HOME_POSITION))
    return cmds
