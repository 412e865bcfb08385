"""The companion's PX4 flow (companion.mission.sequencer through the core) against a scripted PX4 that
answers the way PX4 SITL was measured to (../shared/px4-sitl/README.md): arming rejected until
EKF2 converged, NAV_TAKEOFF in AMSL, a local z on the ground that is not 0, disarm after landing,
ESTIMATOR_STATUS validity."""

from __future__ import annotations

import math

import pytest

from companion import types as T
from companion.config import CompanionConfig, load_scenario
from companion.mission.sequencer import Phase
from test_companion_core import ROOT, ScriptedFC, _fly


@pytest.fixture(scope="module")
def demo():
    return load_scenario(ROOT / "missions" / "demo.yaml")


def _cmds(fc, command):
    return [(t, c) for t, c in fc.received if c.command == command]


def test_arm_retried_with_bounded_back_off(demo):
    scenario, vehicle = demo
    cfg = CompanionConfig(command_retry_s=0.5, arm_retry_max_s=2.0)
    fc = ScriptedFC(vehicle)
    fc.arm_rejections = 5
    _, phases, events, _ = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.TAKEOFF, max_t=60)
    assert phases[-1] is Phase.TAKEOFF
    arms = [t for t, _ in _cmds(fc, T.MAV_CMD_COMPONENT_ARM_DISARM)]
    assert len(arms) == 6
    gaps = [b - a for a, b in zip(arms, arms[1:])]
    # doubling from command_retry_s, capped at arm_retry_max_s
    assert gaps == pytest.approx([0.5, 1.0, 2.0, 2.0, 2.0], abs=0.01)
    assert sum(1 for e in events if e.kind == "arm_rejected") == 5


def test_arm_gives_up_after_its_timeout(demo):
    scenario, vehicle = demo
    cfg = CompanionConfig(arm_timeout_s=10.0)
    fc = ScriptedFC(vehicle)
    fc.arm_rejections = 1000
    core, phases, events, outs = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: c.finished, max_t=60)
    assert phases[-1] is Phase.FAILED and core.finished
    t_arm = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "ARM")
    t_fail = next(e.t_fc_s for e in events if e.kind == "failed")
    assert t_fail - t_arm == pytest.approx(10.0, abs=0.01)
    assert outs[-1].setpoint is None and any("not armed" in s.text for s in outs[-1].statustexts)


def test_no_arming_before_the_estimator_is_valid(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    fc.estimator_flags = T.ESTIMATOR_ATTITUDE  # EKF2 not converged: no position yet

    def on_tick(core, fc, out):
        if fc.t > 12.0:
            fc.estimator_flags = T.ESTIMATOR_FLIGHT_FLAGS

    _, phases, events, _ = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                lambda c, o: o.phase is Phase.TAKEOFF, on_tick=on_tick, max_t=60)
    arms = _cmds(fc, T.MAV_CMD_COMPONENT_ARM_DISARM)
    assert arms and arms[0][0] > 12.0
    assert not any("ESTIMATOR_STATUS" in e.text for e in events)


def test_estimator_invalid_in_flight_fails_safe(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    fc.estimator_flags = T.ESTIMATOR_FLIGHT_FLAGS
    state = {}

    def on_tick(core, fc, out):
        if out.phase is Phase.MISSION and "t" not in state and fc.t > 20.0:
            state["t"] = fc.t
            fc.estimator_flags = T.ESTIMATOR_FLIGHT_FLAGS & ~T.ESTIMATOR_POS_HORIZ_REL

    _, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                   lambda c, o: "t" in state and fc.t > state["t"] + 1.0, on_tick=on_tick)
    assert phases[-1] is Phase.FAILSAFE
    fs = next(e for e in events if e.kind == "failsafe")
    assert "horizontal position" in fs.text and fs.t_fc_s - state["t"] < 0.25
    assert all(o.setpoint is None for o in outs if o.phase is Phase.FAILSAFE)


def test_takeoff_amsl_from_the_home_set_at_arming_and_mission_z_from_home(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    fc.home_z_ned_m = fc.p[2] = 0.4  # EKF2's local z on the ground
    core, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                      lambda c, o: o.phase is Phase.DONE)
    (_, tko), = _cmds(fc, T.MAV_CMD_NAV_TAKEOFF)
    assert tko.params[6] == pytest.approx(fc.home_alt_amsl_m + scenario.mission.takeoff_altitude_m)
    assert all(math.isnan(v) for v in tko.params[3:6])  # yaw, latitude, longitude: current
    # waypoints are heights above the ground at home (the home is the vehicle's centre standing there,
    # the cage's bottom below it): the vehicle ends 0.4 m lower in the local frame than without offset
    cage = vehicle.cage
    rest = cage.center_m[2] + 0.5 * cage.size_m[2]
    wp = scenario.mission.waypoints[-1].position_m
    assert fc.p[2] == pytest.approx(wp[2] + 0.4 + rest, abs=0.05)
    start = next(e for e in events if e.kind == "mission_start")
    assert start.data["ground_z_ned_m"] == pytest.approx(0.4 + rest)


def test_takeoff_without_home_lets_px4_choose_the_altitude(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    fc.command_orig = fc.command

    def no_home(cmd):
        fc.command_orig(cmd)
        fc.send_home = False

    fc.command = no_home
    cfg = CompanionConfig(home_wait_s=2.0)
    _, phases, events, _ = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.PRESTREAM)
    (t, tko), = _cmds(fc, T.MAV_CMD_NAV_TAKEOFF)
    assert math.isnan(tko.params[6])  # PX4 then takes MIS_TAKEOFF_ALT
    assert any("HOME_POSITION" in e.text for e in events if e.kind == "warning")
    t_to = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "TAKEOFF")
    assert t - t_to == pytest.approx(2.0, abs=0.02)
    # PX4 used 2.5 m, not the 1.5 m the mission asked: its report of the takeoff is what counts
    assert phases[-1] is Phase.PRESTREAM and fc.p[2] == pytest.approx(-2.5)


def test_disarm_before_takeoff_rearms_then_gives_up(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    orig = fc.command

    def never_takes_off(cmd):
        if cmd.command == T.MAV_CMD_NAV_TAKEOFF:
            fc.received.append((fc.t, cmd))
            fc.armed = False  # PX4's COM_DISARM_PRFLT, compressed
            fc.hb_due = 0.0
            return
        orig(cmd)

    fc.command = never_takes_off
    core, phases, events, _ = _fly(vehicle, scenario.mission, CompanionConfig(max_arm_attempts=3), fc,
                                   lambda c, o: c.finished, max_t=80)
    assert phases[-1] is Phase.FAILED
    assert len(_cmds(fc, T.MAV_CMD_COMPONENT_ARM_DISARM)) == 3


def test_disarm_in_flight_is_noticed_and_the_companion_stops(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    state = {}

    def on_tick(core, fc, out):
        if out.phase is Phase.MISSION and "t" not in state and fc.t > 20.0:
            state["t"] = fc.t
            fc.armed = False
            fc.hb_due = 0.0

    core, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                      lambda c, o: c.finished, on_tick=on_tick, max_t=40)
    assert phases[-1] is Phase.DISARMED and core.finished
    d = next(e for e in events if e.kind == "disarmed")
    assert d.t_fc_s - state["t"] < 0.02
    assert all(o.setpoint is None and not o.commands for o in outs if o.phase is Phase.DISARMED)


def test_mission_end_land_waits_for_landed_and_disarmed(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    core, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc, lambda c, o: c.finished)
    assert phases[-4:] == [Phase.MISSION, Phase.DONE, Phase.LAND, Phase.LANDED]
    assert core.mission_completed and not fc.armed and fc.p[2] == pytest.approx(0.0)
    lands = _cmds(fc, T.MAV_CMD_DO_SET_MODE)
    assert (lands[-1][1].params[1], lands[-1][1].params[2]) == (T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND)
    assert all(o.setpoint is None for o in outs if o.phase in (Phase.LAND, Phase.LANDED))


def test_mission_end_hold_stays_in_offboard(demo):
    scenario, vehicle = demo
    mission = scenario.mission.model_copy(update={"end": "hold"})
    fc = ScriptedFC(vehicle)
    state = {}

    def on_tick(core, fc, out):
        if out.phase is Phase.DONE and "t" not in state:
            state["t"] = fc.t

    core, phases, _, outs = _fly(vehicle, mission, CompanionConfig(), fc,
                                 lambda c, o: "t" in state and fc.t > state["t"] + 5.0, on_tick=on_tick)
    assert phases[-1] is Phase.DONE and not core.finished
    assert outs[-1].setpoint is not None and fc.mode[0] == T.PX4_MAIN_OFFBOARD


def test_short_takeoff_climbs_under_offboard_before_the_mission(demo):
    """PX4 SITL reported its takeoff done with EKF2's height 0.5-0.7 m up while the vehicle sat on the
    ground: the companion climbs to the takeoff height itself and starts the mission once steady."""
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    orig = fc.advance

    def short_takeoff(setpoint):
        if fc.mode == (T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF) and -fc.p[2] >= 0.5:
            fc.mode, fc.landed, fc.v = (T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER), T.MAV_LANDED_STATE_IN_AIR, [0.0, 0.0, 0.0]
            fc.hb_due = 0.0
        orig(setpoint)

    fc.advance = short_takeoff
    cfg = CompanionConfig()
    core, phases, events, outs = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.MISSION)
    short = next(e for e in events if e.kind == "takeoff_short")
    rest = vehicle.cage.center_m[2] + 0.5 * vehicle.cage.size_m[2]
    # the scripted FC's home is its ground-level point: the ground is taken `rest` below it
    assert short.data["climb_m"] == pytest.approx(1.5 - rest - 0.5, abs=0.05)
    t_off = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "OFFBOARD")
    t_mis = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "MISSION")
    assert t_mis - t_off > cfg.climb_settle_s  # waited for the climb and the settle
    assert -fc.p[2] == pytest.approx(1.5 - rest, abs=0.15)  # at the takeoff height above that ground


def test_normal_takeoff_does_not_wait_in_offboard(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    _, _, events, _ = _fly(vehicle, scenario.mission, CompanionConfig(), fc, lambda c, o: o.phase is Phase.MISSION)
    assert not any(e.kind == "takeoff_short" for e in events)


def _dropping(fc, command: int, n: int):
    """The first ``n`` commands ``command`` are lost on the way (the FC never sees them)."""
    orig, left = fc.command, {"n": n}

    def lossy(cmd):
        if cmd.command == command and left["n"] > 0:
            left["n"] -= 1
            return
        orig(cmd)

    fc.command = lossy


@pytest.mark.parametrize("command", [T.MAV_CMD_NAV_TAKEOFF, T.MAV_CMD_DO_SET_MODE])
def test_a_lost_takeoff_or_mode_change_is_resent(demo, command):
    """A NAV_TAKEOFF or DO_SET_MODE lost on the way (two in a row) is resent every command_retry_s until
    the FC shows it took effect, and the flight goes on."""
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    _dropping(fc, command, 2)
    sent = []
    core, phases, events, _ = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                   lambda c, o: o.phase is Phase.MISSION, max_t=60,
                                   on_tick=lambda c, f, o: sent.extend((f.t, x) for x in o.commands if x.command == command))
    assert phases[-1] is Phase.MISSION, phases
    assert len(sent) >= 3
    gaps = [b[0] - a[0] for a, b in zip(sent, sent[1:])][:2]
    assert all(g == pytest.approx(CompanionConfig().command_retry_s, abs=0.01) for g in gaps), gaps


def test_a_mode_change_never_taken_times_out_into_a_handback(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    orig = fc.command
    fc.command = lambda cmd: None if (cmd.command == T.MAV_CMD_DO_SET_MODE and cmd.params[1] == T.PX4_MAIN_OFFBOARD) \
        else orig(cmd)
    cfg = CompanionConfig(offboard_timeout_s=3.0)
    core, phases, events, _ = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.FAILSAFE, max_t=60)
    assert phases[-1] is Phase.FAILSAFE
    ho = next(e for e in events if e.kind == "handback")
    entered = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "OFFBOARD")
    assert ho.t_fc_s - entered == pytest.approx(3.0, abs=0.01)


def _outage(fc, t_off: float, length_s: float):
    def on_tick(core, f, out):
        f.telemetry_on = not (t_off <= f.t < t_off + length_s)
    return on_tick


def test_telemetry_loss_in_flight_then_recovery_resumes_the_rest_of_the_mission(demo):
    """IMU, attitude and position stop for 0.5 s in MISSION: FAILSAFE (AUTO.LOITER, no setpoints); once
    they are back and fresh for recover_s with the FC in that AUTO.LOITER, the companion takes the vehicle
    back and flies the waypoints not yet reached to the end of the mission."""
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    start = {}

    def on_tick(core, f, out):
        if out.phase is Phase.MISSION and "t" not in start:
            start["t"] = f.t
        if "t" in start:
            f.telemetry_on = not (start["t"] + 6.0 <= f.t < start["t"] + 6.5)

    core, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                      lambda c, o: o.phase is Phase.DONE, on_tick=on_tick, max_t=120)
    kinds = [e.kind for e in events]
    assert phases[-6:] == [Phase.MISSION, Phase.FAILSAFE, Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION, Phase.DONE]
    fs = next(e for e in events if e.kind == "failsafe")
    assert "IMU stale" in fs.text and fs.t_fc_s - (start["t"] + 6.0) <= 0.105
    rec = next(e for e in events if e.kind == "recovered")
    assert rec.t_fc_s - (start["t"] + 6.5) >= CompanionConfig().watchdog.recover_s
    assert all(o.setpoint is None for o in outs if o.phase is Phase.FAILSAFE)
    starts = [e for e in events if e.kind == "mission_start"]
    assert len(starts) == 2 and starts[1].data["first_waypoint"] >= 1  # 6 s in: past the first waypoint
    assert kinds.count("mission_complete") == 1


def test_no_recovery_when_someone_else_took_the_vehicle(demo):
    """During the FAILSAFE the FC (or a pilot) leaves the AUTO.LOITER the companion asked for: the
    companion never takes the vehicle back; with max_recoveries 0 the failsafe latches as well."""
    scenario, vehicle = demo
    for cfg, pilot in ((CompanionConfig(), True), (CompanionConfig.model_validate({"watchdog": {"max_recoveries": 0}}), False)):
        fc = ScriptedFC(vehicle)
        st = {}

        def on_tick(core, f, out, st=st, pilot=pilot):
            if out.phase is Phase.MISSION and "t" not in st:
                st["t"] = f.t
            if "t" in st:
                f.telemetry_on = not (st["t"] + 3.0 <= f.t < st["t"] + 3.5)
                if pilot and f.t >= st["t"] + 4.0 and f.mode != (T.PX4_MAIN_POSCTL, 0):
                    f.mode = (T.PX4_MAIN_POSCTL, 0)
                    f.hb_due = 0.0

        core, phases, events, outs = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: False, on_tick=on_tick,
                                          max_t=40)
        assert phases[-1] is Phase.FAILSAFE and "recovered" not in [e.kind for e in events]
        assert all(o.setpoint is None for o in outs if o.phase is Phase.FAILSAFE)


def test_a_gap_before_arming_only_delays_the_arming(demo):
    """The watchdog is not judged before the vehicle is armed: a telemetry gap on the ground delays the
    arming, it never fails the run."""
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    core, phases, events, _ = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                   lambda c, o: o.phase is Phase.MISSION, on_tick=_outage(fc, 5.2, 2.0), max_t=60)
    assert phases[-1] is Phase.MISSION and Phase.FAILSAFE not in phases
