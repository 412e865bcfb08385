"""TAKEOFF's state and judgements. NAV_TAKEOFF's param7 is an AMSL altitude and NaN param4-6 mean
"current heading/position" (navigator ``takeoff.cpp``); AUTO.TAKEOFF switches to AUTO.LOITER when
the takeoff altitude is reached (navigator): that switch, in the air, is the takeoff done (PX4
decides the tolerance)."""

from __future__ import annotations

from dataclasses import dataclass

from companion import types as T
from companion.mission.fc_state import fc_in_mode, in_air_or_unknown
from companion.telemetry import TelemetryStore

HEIGHT_WARN_M = 0.5  # a takeoff that ended further than this from the height asked is logged


@dataclass(slots=True)
class TakeoffState:
    """One takeoff attempt (from the arming on)."""

    ground_z_ned_m: float | None = None  # the vehicle's z when it armed (no home: the ground)
    started: bool = False  # the FC shows the takeoff under way
    sent_t: float | None = None  # FC time NAV_TAKEOFF was first sent
    target_m: float | None = None  # the height asked above the home (None: PX4's MIS_TAKEOFF_ALT)
    home_base: int = 0  # HOME_POSITIONs received before this takeoff (PX4 sets the home anew on arming)
    already_flying: bool = False  # armed (not by us) and in the air: no NAV_TAKEOFF


def takeoff_seen_started(store: TelemetryStore, to: TakeoffState, ack_base: int) -> bool:
    """The FC shows the takeoff started (AUTO.TAKEOFF, a landed state of TAKEOFF or IN_AIR, or an
    accepted NAV_TAKEOFF), once one was sent; at once when the vehicle was already flying."""
    if to.already_flying:
        return True
    if to.sent_t is None:
        return False
    hb, ext = store.heartbeat, store.ext_state
    ack = store.acks.get(T.MAV_CMD_NAV_TAKEOFF)
    acked = store.ack_count.get(T.MAV_CMD_NAV_TAKEOFF, 0) > ack_base
    return (fc_in_mode(hb, T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF)
            or (ext is not None and ext.landed_state in (T.MAV_LANDED_STATE_TAKEOFF, T.MAV_LANDED_STATE_IN_AIR))
            or (acked and ack is not None and ack.result == T.MAV_RESULT_ACCEPTED))


def takeoff_done(store: TelemetryStore) -> bool:
    """PX4 reports the takeoff done: AUTO.LOITER, in the air (or no EXTENDED_SYS_STATE)."""
    return in_air_or_unknown(store.ext_state) and fc_in_mode(store.heartbeat, T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)


def height_reached_m(store: TelemetryStore, to: TakeoffState, p_ned: tuple[float, float, float]) -> float:
    """The height in m of ``p_ned`` above the home (without one: above where the vehicle armed)."""
    ground = store.home.p_ned[2] if store.home is not None else (to.ground_z_ned_m or 0.0)
    return -(p_ned[2] - ground)
