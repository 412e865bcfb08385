"""FAILSAFE: no setpoints; DO_SET_MODE AUTO.LOITER every command_retry_s until the HEARTBEAT shows
it; a STATUSTEXT warning on entry. Latched, except after lost or invalid telemetry (the watchdog,
the FC's estimate): once IMU, attitude, position and the estimate are fresh and valid again for
watchdog.recover_s, with the vehicle armed, in the air and still in the AUTO.LOITER the companion
asked for (a pilot or the FC that chose another mode keeps the vehicle), the companion takes it
back (``recovered``, PRESTREAM), at most watchdog.max_recoveries times in a flight."""

from __future__ import annotations

from companion import types as T
from companion.config import Watchdog as WatchdogConfig
from companion.mission.fc_state import estimate_invalid, fc_in_mode, in_air_or_unknown, telemetry_fresh
from companion.mission.phase import Phase
from companion.mission.phase_machine import PhaseMachine
from companion.telemetry import TelemetryStore


class Failsafe:
    """The FAILSAFE phase's entry and handler, and the flight's recovery count."""

    def __init__(self, wd: WatchdogConfig):
        self.wd = wd
        self.recoverable = False  # this FAILSAFE is for lost/invalid telemetry
        self.fresh_since: float | None = None  # telemetry fresh and valid since
        self.recoveries = 0
        self._hb_base = 0  # HEARTBEATs received before the last AUTO.LOITER request

    def enter(self, m: PhaseMachine, now: float, reason: str, kind: str = "failsafe",
              recoverable: bool = False) -> None:
        """FAILSAFE now (``recoverable``: for lost or invalid telemetry); a ``kind`` event."""
        m.goto(now, Phase.FAILSAFE, reason)
        self.recoverable = recoverable
        self.fresh_since = None
        m.status(T.MAV_SEVERITY_WARNING, f"companion failsafe: {reason}")
        m.emit(now, kind, f"{reason}; requesting AUTO.LOITER", reason=reason)

    def step(self, m: PhaseMachine, now: float, store: TelemetryStore, mission_completed: bool) -> None:
        """AUTO.LOITER requested until the HEARTBEAT shows it, then (lost telemetry only) the recovery."""
        hb = store.heartbeat
        loiter = fc_in_mode(hb, T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
        if not m.sending_stopped:
            if loiter and m.sent and store.heartbeat_count > self._hb_base:
                m.emit(now, "failsafe", "FC in AUTO.LOITER", mode=hb.mode_name)
                m.stop_sending()  # confirmed
            elif m.due(now):
                self._hb_base = store.heartbeat_count
                m.send(now, T.cmd_set_mode(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER))
        else:
            self._recover(m, now, store, loiter, mission_completed)

    def _recover(self, m: PhaseMachine, now: float, store: TelemetryStore, loiter: bool,
                 mission_completed: bool) -> None:
        """AUTO.LOITER confirmed: take the vehicle back once the telemetry has been fresh and valid
        for recover_s and the FC still holds where we left it."""
        wd = self.wd
        if not self.recoverable or self.recoveries >= wd.max_recoveries:
            return
        ok = (loiter and store.heartbeat.armed and in_air_or_unknown(store.ext_state)
              and telemetry_fresh(now, store, wd) and not estimate_invalid(store))
        if not ok:
            self.fresh_since = None
            return
        if self.fresh_since is None:
            self.fresh_since = now
        if now - self.fresh_since < wd.recover_s:
            return
        self.recoveries += 1
        self.recoverable = False
        m.goto(now, Phase.PRESTREAM, f"telemetry fresh for {wd.recover_s:.1f} s: taking the vehicle back "
               f"({self.recoveries} of at most {wd.max_recoveries})")
        m.emit(now, "recovered", "telemetry back: the companion flies the rest of the mission from here",
               recoveries=self.recoveries, mission_completed=mission_completed)
        m.status(T.MAV_SEVERITY_NOTICE, f"companion: telemetry back, resuming ({self.recoveries})")
