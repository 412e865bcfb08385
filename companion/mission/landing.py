"""LAND: no setpoints; DO_SET_MODE AUTO.LAND until the HEARTBEAT shows it; LANDED once the FC is
disarmed (PX4's land detector, COM_DISARM_LAND), "landed and disarmed" when it also reports
ON_GROUND; PILOT when the FC leaves AUTO.LAND without being asked; one warning after land_timeout_s."""

from __future__ import annotations

from companion import types as T
from companion.mission.fc_state import fc_in_mode, on_ground_or_unknown
from companion.mission.phase import Phase
from companion.mission.phase_machine import PhaseMachine
from companion.telemetry import TelemetryStore


class Landing:
    """The LAND phase's handler and its state (once per flight: LAND leads only to terminal phases or PILOT)."""

    def __init__(self, land_timeout_s: float):
        self.land_timeout_s = land_timeout_s
        self.confirmed = False  # the HEARTBEAT has shown AUTO.LAND
        self.warned = False

    def step(self, m: PhaseMachine, now: float, store: TelemetryStore) -> None:
        """One LAND tick on the phase machine ``m``."""
        hb = store.heartbeat
        if hb is not None and not hb.armed:
            on_ground = on_ground_or_unknown(store.ext_state)
            m.goto(now, Phase.LANDED, "landed and disarmed" if on_ground else "disarmed")
            m.emit(now, "landed", "the FC landed and disarmed")
            m.status(T.MAV_SEVERITY_INFO, "companion: landed")
            return
        if fc_in_mode(hb, T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND):
            self.confirmed = True
        elif self.confirmed and hb is not None:  # left AUTO.LAND without us: the pilot's
            m.goto(now, Phase.PILOT, f"FC switched to {hb.mode_name} while landing")
            m.emit(now, "pilot", f"FC left AUTO.LAND for {hb.mode_name}; companion stands by", mode=hb.mode_name)
            return
        elif m.due(now):
            m.send(now, T.cmd_set_mode(T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND))
        if not self.warned and now - (m.phase_t0 or now) > self.land_timeout_s:
            self.warned = True
            m.emit(now, "warning", f"not landed {self.land_timeout_s:.0f} s after AUTO.LAND")
