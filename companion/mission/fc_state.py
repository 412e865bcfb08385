"""Pure judgements of the FC's state from its latest telemetry (the sequencer's tests of what PX4
reports: its mode, landed state, estimate validity, command results, telemetry freshness)."""

from __future__ import annotations

from companion import types as T
from companion.config import Watchdog as WatchdogConfig
from companion.telemetry import TelemetryStore


def fc_in_mode(hb: T.HeartbeatMsg | None, main: int, sub: int) -> bool:
    """The HEARTBEAT shows PX4 main mode ``main`` and sub mode ``sub``."""
    return hb is not None and hb.main == main and hb.sub == sub


def in_air_or_unknown(ext: T.ExtSysStateMsg | None) -> bool:
    """EXTENDED_SYS_STATE says in the air, or was never sent."""
    return ext is None or ext.landed_state == T.MAV_LANDED_STATE_IN_AIR


def on_ground_or_unknown(ext: T.ExtSysStateMsg | None) -> bool:
    """EXTENDED_SYS_STATE says on the ground (or undefined), or was never sent."""
    return ext is None or ext.landed_state in (T.MAV_LANDED_STATE_ON_GROUND, T.MAV_LANDED_STATE_UNDEFINED)


def rejected(result: int) -> bool:
    """A COMMAND_ACK result that refuses the command (an ARM to retry later)."""
    return result in (T.MAV_RESULT_TEMPORARILY_REJECTED, T.MAV_RESULT_DENIED, T.MAV_RESULT_FAILED,
                      T.MAV_RESULT_UNSUPPORTED)


def estimate_invalid(store: TelemetryStore) -> str:
    """Why the FC's own estimate may not be flown on ("" when it may: valid, or never reported)."""
    est = store.estimator
    if est is None or est.valid_for_flight():
        return ""
    return "FC estimate invalid: " + ", ".join(est.missing())


def telemetry_fresh(now_fc_s: float, store: TelemetryStore, wd: WatchdogConfig) -> bool:
    """IMU, attitude and position have arrived and are within the watchdog's timeouts (FC time)."""
    return (
        store.imu_fc_s is not None
        and store.attitude_fc_s is not None
        and store.position_fc_s is not None
        and now_fc_s - store.imu_fc_s <= wd.imu_timeout_s
        and now_fc_s - store.attitude_fc_s <= wd.imu_timeout_s
        and now_fc_s - store.position_fc_s <= wd.position_timeout_s
    )
