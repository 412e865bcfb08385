"""The sequencer's small units (companion.mission.arming, fc_state, takeoff, landing, failsafe) on
their own; the whole flow is tested through the core in test_px4_flow.py and test_companion_core.py."""

from __future__ import annotations

import pytest

from companion import types as T
from companion.config import CompanionConfig
from companion.mission.arming import ARM_GO, ARM_UNREPORTED, ARM_WAIT, arm_back_off_s, arm_estimator_gate
from companion.mission.failsafe import Failsafe
from companion.mission.fc_state import fc_in_mode, in_air_or_unknown, on_ground_or_unknown, rejected
from companion.mission.landing import Landing
from companion.mission.phase import Phase
from companion.mission.phase_machine import PhaseMachine
from companion.mission.takeoff import TakeoffState, takeoff_done, takeoff_seen_started
from companion.telemetry import TelemetryStore


def _hb(main: int, sub: int = 0, armed: bool = True) -> T.HeartbeatMsg:
    return T.HeartbeatMsg(armed=armed, main=main, sub=sub, system_status=4, type=2, autopilot=T.MAV_AUTOPILOT_PX4)


def _store(*msgs) -> TelemetryStore:
    st = TelemetryStore()
    for m in msgs:
        st.update(m)
    return st


def test_arm_back_off_doubles_up_to_its_cap():
    assert [arm_back_off_s(0.5, 2.0, n) for n in (-1, 0, 1, 2, 3)] == [0.5, 0.5, 1.0, 2.0, 2.0]


def test_arm_estimator_gate():
    assert arm_estimator_gate(_store(), 1.0, 5.0) == ARM_WAIT  # may still come
    assert arm_estimator_gate(_store(), 5.0, 5.0) == ARM_UNREPORTED
    bad = T.EstimatorStatusMsg(1.0, T.ESTIMATOR_ATTITUDE)
    good = T.EstimatorStatusMsg(1.0, T.ESTIMATOR_FLIGHT_FLAGS)
    assert arm_estimator_gate(_store(bad), 9.0, 5.0) == ARM_WAIT
    assert arm_estimator_gate(_store(good), 0.0, 5.0) == ARM_GO


def test_fc_state_judgements():
    assert fc_in_mode(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER), T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
    assert not fc_in_mode(None, T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
    assert in_air_or_unknown(None) and on_ground_or_unknown(None)
    assert not in_air_or_unknown(T.ExtSysStateMsg(0.0, T.MAV_LANDED_STATE_ON_GROUND))
    assert rejected(T.MAV_RESULT_TEMPORARILY_REJECTED) and not rejected(T.MAV_RESULT_ACCEPTED)


def test_takeoff_judgements():
    to = TakeoffState()
    st = _store(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF))
    assert not takeoff_seen_started(st, to, 0)  # nothing sent yet
    to.sent_t = 1.0
    assert takeoff_seen_started(st, to, 0)
    assert takeoff_seen_started(_store(), TakeoffState(already_flying=True), 0)
    assert takeoff_done(_store(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)))
    assert not takeoff_done(_store(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF)))


def _machine(now: float = 0.0) -> PhaseMachine:
    m = PhaseMachine(0.5)
    m.begin(now)
    return m


def test_landing_sends_auto_land_then_lands_on_disarm():
    m, land = _machine(), Landing(30.0)
    land.step(m, 0.0, _store(_hb(T.PX4_MAIN_OFFBOARD)))
    assert [c.command for c in m._out.commands] == [T.MAV_CMD_DO_SET_MODE]
    land.step(m, 0.1, _store(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND)))
    assert land.confirmed
    m.begin(5.0)
    land.step(m, 5.0, _store(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND, armed=False)))
    assert m.phase is Phase.LANDED and m._out.entered is Phase.LANDED


def test_failsafe_requests_loiter_until_confirmed():
    cfg = CompanionConfig()
    m, fs = _machine(), Failsafe(cfg.watchdog)
    fs.enter(m, 0.0, "IMU stale", recoverable=True)
    assert m.phase is Phase.FAILSAFE and fs.recoverable
    st = _store(_hb(T.PX4_MAIN_OFFBOARD))
    fs.step(m, 0.0, st, False)
    assert m.sent and not m.sending_stopped
    st.update(_hb(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER))  # a HEARTBEAT after the request shows it
    fs.step(m, 0.2, st, False)
    assert m.sending_stopped and fs.recoveries == 0


@pytest.mark.parametrize("tries", [0, 3])
def test_send_clock(tries):
    m = _machine()
    for k in range(tries):
        m.send(float(k), T.cmd_arm(True))
    assert m.sent == (tries > 0)
    assert m.due(10.0)
