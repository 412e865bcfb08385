"""Pure-core tests: reference, SE(3) controller, watchdog, sequencer, core timing."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from companion import types as T
from companion.config import CompanionConfig, Mission, TrackingGains, Waypoint, load_scenario
from companion.core import CompanionCore
from companion.mission.reference import MissionReference, hold_sample
from companion.maths.rotations import q_from_euler, q_rotate, q_to_euler, tilt_rad, wrap_pi
from companion.control.se3 import Se3Controller
from companion.mission.sequencer import Phase, stream_requests
from companion.telemetry import TelemetryStore
from companion.maths.vehicle import GRAVITY_M_S2, thrust_curve
from companion.mission.watchdog import Watchdog

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo():
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    return scenario, vehicle


# --------------------------------------------------------------------------- reference


def _wp(p, speed=1.0, yaw_deg=None, hold=0.0):
    d = {"position_m": p, "speed_m_s": speed, "hold_s": hold}
    if yaw_deg is not None:
        d["yaw_deg"] = yaw_deg
    return Waypoint.model_validate(d)


def test_reference_reaches_waypoints_with_limits(demo):
    scenario, _ = demo
    m = scenario.mission
    ref = MissionReference(m, (0.0, 0.0, -1.5), 0.0, 10.0)
    dt = 0.004
    t = 10.0
    prev = ref.sample(t)
    assert prev.p_ned == pytest.approx((0.0, 0.0, -1.5))
    reached = set()
    max_speed_seg = {}
    while True:
        t += dt
        s = ref.sample(t)
        speed = math.sqrt(sum(v * v for v in s.v_ned))
        if not s.finished:
            max_speed_seg[s.segment_index] = max(max_speed_seg.get(s.segment_index, 0.0), speed)
            assert speed <= m.waypoints[s.segment_index].speed_m_s + 1e-9
            assert math.sqrt(sum(a * a for a in s.a_ned)) <= m.max_accel_m_s2 + 1e-9
        # yaw rate bounded, and consistent with the yaw trajectory
        assert abs(s.yaw_rate) <= m.max_yaw_rate_rad_s + 1e-9
        assert abs(wrap_pi(s.yaw_rad - prev.yaw_rad)) <= m.max_yaw_rate_rad_s * dt + 1e-9
        # position continuous (no jumps)
        step = math.dist(s.p_ned, prev.p_ned)
        assert step <= 1.6 * dt + 1e-9
        for i, wp in enumerate(m.waypoints):
            if math.dist(s.p_ned, wp.position_m) < 1e-6:
                reached.add(i)
        prev = s
        if s.finished:
            break
    assert reached == {0, 1, 2}
    assert max_speed_seg[0] == pytest.approx(1.5)  # 4 m long: cruise reached
    assert s.p_ned == pytest.approx(m.waypoints[-1].position_m)
    assert s.yaw_rad == pytest.approx(0.0, abs=1e-9)
    assert t - 10.0 == pytest.approx(ref.duration_s, abs=dt)


def test_reference_triangular_hold_and_yaw_keep():
    m = Mission(max_accel_m_s2=1.0, waypoints=[_wp((0.5, 0.0, -1.0), speed=3.0, hold=2.0), _wp((0.5, 0.0, -1.0))])
    ref = MissionReference(m, (0.0, 0.0, -1.0), 0.7, 0.0)
    # short segment: peak speed sqrt(a L) = 0.707 < 3
    v_peak = max(ref.sample(t * 0.01).v_ned[0] for t in range(300))
    assert v_peak == pytest.approx(math.sqrt(0.5), rel=1e-2)
    t_move = 2 * math.sqrt(0.5)
    s = ref.sample(t_move + 1.0)  # holding at the waypoint
    assert s.p_ned == pytest.approx((0.5, 0.0, -1.0)) and not s.finished and s.segment_index == 0
    assert s.yaw_rad == pytest.approx(0.7)  # yaw None: kept
    assert ref.sample(t_move + 2.0 + 1e-6).finished  # zero-length second segment


def test_reference_yaw_takes_shortest_way():
    m = Mission(waypoints=[_wp((0.0, 0.0, -1.0), yaw_deg=170)])
    ref = MissionReference(m, (0.0, 0.0, -1.0), math.radians(-170), 0.0)
    s = ref.sample(0.1)
    assert s.yaw_rate < 0  # -170 -> 170 deg is -20 deg, not +340
    assert ref.duration_s == pytest.approx(math.radians(20) / m.max_yaw_rate_rad_s)


# --------------------------------------------------------------------------- SE(3)


def _ctrl(vehicle, **kw):
    return Se3Controller(vehicle, TrackingGains(**kw))


def test_se3_hover_level_thrust_mg(demo):
    _, vehicle = demo
    c = _ctrl(vehicle)
    ref = hold_sample((0.0, 0.0, -1.5), 0.0)
    cmd = c.update(0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), ref)
    assert cmd.q_ned_frd == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)
    assert cmd.thrust_n == pytest.approx(vehicle.mass_kg * GRAVITY_M_S2)
    assert cmd.thrust_norm == pytest.approx(vehicle.mass_kg * GRAVITY_M_S2 / thrust_curve(vehicle).max_thrust_n)
    # desired yaw is honoured while level
    cmd = c.update(0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hold_sample((0.0, 0.0, -1.5), 1.0))
    r, p, y = q_to_euler(cmd.q_ned_frd)
    assert (r, p, y) == pytest.approx((0.0, 0.0, 1.0), abs=1e-9)


def test_se3_error_north_pitches_nose_down(demo):
    _, vehicle = demo
    c = _ctrl(vehicle)
    ref = hold_sample((1.0, 0.0, -1.5), 0.0)  # reference 1 m north of the vehicle
    cmd = c.update(0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), ref)
    roll, pitch, yaw = q_to_euler(cmd.q_ned_frd)
    assert pitch < -0.05 and abs(roll) < 1e-9 and abs(yaw) < 1e-9
    thrust_dir = q_rotate(cmd.q_ned_frd, (0.0, 0.0, -1.0))  # -z_b in NED
    assert thrust_dir[0] > 0.0  # thrust leans north
    # error east -> roll right (positive roll in FRD)
    cmd = c.update(0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hold_sample((0.0, 1.0, -1.5), 0.0))
    assert q_to_euler(cmd.q_ned_frd)[0] > 0.05
    # vehicle below the reference (z too large) -> more thrust
    cmd = c.update(0.004, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hold_sample((0.0, 0.0, -1.5), 0.0))
    assert cmd.thrust_n > vehicle.mass_kg * GRAVITY_M_S2


def test_se3_limits_under_huge_errors(demo):
    _, vehicle = demo
    c = _ctrl(vehicle)
    max_tilt = c.max_tilt
    import random

    rng = random.Random(3)
    for _ in range(2000):
        p = tuple(rng.uniform(-1e4, 1e4) for _ in range(3))
        v = tuple(rng.uniform(-1e3, 1e3) for _ in range(3))
        q = q_from_euler(rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3))
        ref = hold_sample(tuple(rng.uniform(-10, 10) for _ in range(3)), rng.uniform(-10, 10))
        cmd = c.update(rng.uniform(0, 0.1), p, v, q, ref)
        assert tilt_rad(cmd.q_ned_frd) <= max_tilt + 1e-9
        assert 0.0 <= cmd.thrust_norm <= 1.0
        assert all(math.isfinite(x) for x in cmd.q_ned_frd)
        assert abs(math.sqrt(sum(x * x for x in cmd.q_ned_frd)) - 1.0) < 1e-9
    ki_lim = c.i_lim
    assert all(abs(i) <= ki_lim for i in c.integral_m_s2)


def test_se3_nan_raises(demo):
    _, vehicle = demo
    c = _ctrl(vehicle)
    ref = hold_sample((0.0, 0.0, -1.5), 0.0)
    with pytest.raises(ValueError):
        c.update(0.004, (math.nan, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), ref)
    with pytest.raises(ValueError):
        c.update(0.004, (0.0, 0.0, -1.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), hold_sample((0.0, 0.0, math.inf), 0.0))


# --------------------------------------------------------------------------- watchdog


def test_watchdog_thresholds_and_latch():
    wd = Watchdog(CompanionConfig().watchdog)
    assert wd.check(10.0, 9.95, 9.8).ok
    assert wd.check(10.0, 9.9, 9.75).ok  # exactly 100 ms / 250 ms: still ok
    s = wd.check(10.0, 9.899, 9.9)
    assert not s.ok and "IMU" in s.reason
    assert not wd.check(20.0, 20.0, 20.0).ok  # latched
    wd = Watchdog(CompanionConfig().watchdog)
    assert wd.check(10.0, 10.0, 9.71).ok
    s = wd.check(10.0, 10.0, 9.699)
    assert not s.ok and "position" in s.reason
    assert not wd.check(10.1, 10.1, 10.1).ok


# --------------------------------------------------------------------------- scripted fake FC


class ScriptedFC:
    """A kinematic stand-in for PX4 that answers the sequencer's commands.

    Attitude tracking is perfect in OFFBOARD (the commanded attitude is applied at
    once, the commanded normalized thrust through the vehicle's thrust curve), so
    closing the loop tests the sequencer, the reference and the SE(3) controller.
    """

    def __init__(self, vehicle, dt=0.004):
        self.dt = dt
        self.t_us = 5_000_000
        self.m = vehicle.mass_kg
        self.curve = thrust_curve(vehicle)
        self.p = [0.0, 0.0, 0.0]
        self.v = [0.0, 0.0, 0.0]
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.armed = False
        self.mode = (T.PX4_MAIN_POSCTL, 0)
        self.landed = T.MAV_LANDED_STATE_ON_GROUND
        self.takeoff_alt = None
        self.hb_due = self.t + 0.1  # first heartbeat a little after the first telemetry
        self.acks = []
        self.ignore_streams = False
        self.telemetry_on = True
        self.received = []
        self.home_alt_amsl_m = 489.4  # like SIH: NAV_TAKEOFF's param7 is AMSL
        self.home_z_ned_m = 0.0  # the local z of the ground (EKF2's is rarely 0)
        self.send_home = False
        self.arm_rejections = 0  # answer ARM with TEMPORARILY_REJECTED this many times
        self.estimator_flags = None  # ESTIMATOR_STATUS flags to send (None: none sent)

    @property
    def t(self):
        return self.t_us * 1e-6

    def command(self, cmd):
        self.received.append((self.t, cmd))
        if cmd.command == T.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not self.ignore_streams:
                self.acks.append(T.CommandAckMsg(cmd.command, 0, 1, 1))
            return
        if cmd.command == T.MAV_CMD_REQUEST_MESSAGE and cmd.params[0] == T.MSG_ID_HOME_POSITION:
            self.send_home = True
        elif cmd.command == T.MAV_CMD_COMPONENT_ARM_DISARM:
            if cmd.params[0] == 1.0 and self.arm_rejections > 0:
                self.arm_rejections -= 1
                self.acks.append(T.CommandAckMsg(cmd.command, T.MAV_RESULT_TEMPORARILY_REJECTED, 1, 1))
                return
            self.armed = cmd.params[0] == 1.0
            if self.armed:
                self.send_home = True  # PX4 sets the home on arming
        elif cmd.command == T.MAV_CMD_NAV_TAKEOFF and self.armed:
            # PX4 (navigator takeoff.cpp): param7 AMSL, NaN -> MIS_TAKEOFF_ALT 2.5 m above home;
            # finite param5/6 would be a target latitude/longitude
            assert math.isnan(cmd.params[4]) and math.isnan(cmd.params[5]), "NAV_TAKEOFF must keep the current position"
            alt = cmd.params[6]
            self.takeoff_alt = 2.5 if math.isnan(alt) else alt - self.home_alt_amsl_m
            self.mode = (T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF)
            self.landed = T.MAV_LANDED_STATE_TAKEOFF
        elif cmd.command == T.MAV_CMD_DO_SET_MODE:
            self.mode = (int(cmd.params[1]), int(cmd.params[2]))
        self.acks.append(T.CommandAckMsg(cmd.command, 0, 1, 1))

    def advance(self, setpoint):
        dt = self.dt
        self.t_us += int(dt * 1e6)
        if self.mode == (T.PX4_MAIN_AUTO, T.PX4_AUTO_LAND) and self.armed:
            self.v = [0.0, 0.0, 0.7]  # MPC_LAND_SPEED
            self.p[2] += 0.7 * dt
            self.landed = T.MAV_LANDED_STATE_LANDING
            if self.p[2] >= self.home_z_ned_m:
                self.p[2] = self.home_z_ned_m
                self.v = [0.0, 0.0, 0.0]
                self.armed = False  # land detector + COM_DISARM_LAND
                self.landed = T.MAV_LANDED_STATE_ON_GROUND
                self.hb_due = 0.0
        elif self.mode == (T.PX4_MAIN_AUTO, T.PX4_AUTO_TAKEOFF):
            self.v = [0.0, 0.0, -1.0]
            self.p[2] -= dt
            if self.home_z_ned_m - self.p[2] >= self.takeoff_alt:
                self.p[2] = self.home_z_ned_m - self.takeoff_alt
                self.v = [0.0, 0.0, 0.0]
                self.mode = (T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
                self.landed = T.MAV_LANDED_STATE_IN_AIR
        elif self.mode[0] == T.PX4_MAIN_OFFBOARD and setpoint is not None:
            self.q = setpoint.q_ned_frd
            thrust = self.curve.thrust_n(setpoint.thrust_norm)
            z = q_rotate(self.q, (0.0, 0.0, 1.0))
            a = [-thrust / self.m * z[i] for i in range(3)]
            a[2] += GRAVITY_M_S2
            for i in range(3):
                self.v[i] += a[i] * dt
                self.p[i] += self.v[i] * dt
        elif self.mode[0] == T.PX4_MAIN_OFFBOARD and setpoint is None:
            self.mode = (T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)  # COM_OF_LOSS failsafe (instant here)

    def feed(self, store: TelemetryStore):
        """Messages for this IMU period into the store, HIGHRES_IMU last."""
        if self.t >= self.hb_due:
            self.hb_due = self.t + 1.0
            base = T.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (T.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            store.update(T.HeartbeatMsg(self.armed, self.mode[0], self.mode[1], 4, 14, 12, base,
                                        T.px4_custom_mode(*self.mode), 1, 1))
            store.update(T.ExtSysStateMsg(self.landed))
        for a in self.acks:
            store.update(a)
        self.acks.clear()
        if self.send_home:
            self.send_home = False
            store.update(T.HomeMsg(47.397742, 8.545594, self.home_alt_amsl_m, (0.0, 0.0, self.home_z_ned_m),
                                   self.t_us * 1e-6))
        if self.estimator_flags is not None and (self.t_us // 4000) % 50 == 0:  # 5 Hz
            store.update(T.EstimatorStatusMsg(self.t_us * 1e-6, self.estimator_flags))
        if not self.telemetry_on:
            return False
        ms = self.t_us // 1000
        store.update(T.AttitudeMsg(ms * 1e-3, self.q, (0.0, 0.0, 0.0)))
        if (self.t_us // 4000) % 5 == 0:  # 50 Hz position
            store.update(T.PositionMsg(ms * 1e-3, tuple(self.p), tuple(self.v)))
        store.update(T.ImuMsg(self.t_us * 1e-6, (0.0, 0.0, -GRAVITY_M_S2), (0.0, 0.0, 0.0), self.t_us))
        return True


def _fly(vehicle, mission, cfg, fc, until, max_t=120.0, on_tick=None):
    core = CompanionCore(vehicle, mission, cfg)
    store = TelemetryStore()
    phases, events, outs = [], [], []
    while fc.t < max_t:
        fresh = fc.feed(store)
        out = core.step(fc.t if fresh else fc.t, store, new_imu=fresh)
        for c in out.commands:
            fc.command(c)
        if not phases or phases[-1] != out.phase:
            phases.append(out.phase)
        events.extend(out.events)
        outs.append(out)
        if on_tick is not None:
            on_tick(core, fc, out)
        if until(core, out):
            break
        fc.advance(out.setpoint)
    return core, phases, events, outs


def test_sequencer_full_flight_closed_loop(demo):
    scenario, vehicle = demo
    cfg = CompanionConfig()
    fc = ScriptedFC(vehicle)
    core, phases, events, outs = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.DONE)
    assert phases == [Phase.WAIT_LINK, Phase.REQUEST_STREAMS, Phase.ARM, Phase.TAKEOFF, Phase.PRESTREAM,
                      Phase.OFFBOARD, Phase.MISSION, Phase.DONE]
    kinds = [e.kind for e in events]
    assert "mission_complete" in kinds and "mission_start" in kinds
    intervals = [c for _, c in fc.received if c.command == T.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert [int(c.params[0]) for c in intervals] == [105, 31, 32, 291, 245, 241, 230, 30]
    assert intervals[0].params[1] == 4000.0 and intervals[2].params[1] == 20000.0
    takeoff = [c for _, c in fc.received if c.command == T.MAV_CMD_NAV_TAKEOFF]
    assert takeoff and takeoff[0].params[6] == pytest.approx(fc.home_alt_amsl_m + 1.5)  # AMSL
    # setpoints streamed from the moment telemetry was fresh, every tick, never in WAIT_LINK
    for o in outs:
        assert (o.setpoint is not None) == (o.phase is not Phase.WAIT_LINK)
        if o.setpoint is not None:
            assert tilt_rad(o.setpoint.q_ned_frd) <= cfg.tracking.max_tilt_rad + 1e-9
            assert 0.0 <= o.setpoint.thrust_norm <= 1.0
    # prestream lasted offboard_prestream_s before OFFBOARD was requested
    t_pre = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "PRESTREAM")
    t_off = next(e.t_fc_s for e in events if e.kind == "phase" and e.data["phase"] == "OFFBOARD")
    assert t_off - t_pre == pytest.approx(cfg.offboard_prestream_s, abs=0.005)
    assert math.dist(fc.p, scenario.mission.waypoints[-1].position_m) < scenario.mission.acceptance_radius_m
    # tracking was tight along the way (perfect attitude loop)
    err = max(math.dist(o.diag.ref_p_ned, o.diag.meas_p_ned) for o in outs if o.phase is Phase.MISSION)
    assert err < 0.3


def test_sequencer_retries_streams_and_arm(demo):
    scenario, vehicle = demo
    cfg = CompanionConfig(command_retry_s=0.5)
    fc = ScriptedFC(vehicle)
    fc.ignore_streams = True  # FC never acks SET_MESSAGE_INTERVAL
    _, phases, events, _ = _fly(vehicle, scenario.mission, cfg, fc, lambda c, o: o.phase is Phase.ARM, max_t=60)
    assert phases[-1] is Phase.ARM
    n = [c for _, c in fc.received if c.command == T.MAV_CMD_SET_MESSAGE_INTERVAL]
    n_streams = len(stream_requests(cfg))
    assert len(n) == 5 * n_streams  # MAX_TRIES each, then gives up with a warning
    assert sum(1 for e in events if e.kind == "warning") == n_streams
    gaps = [b[0] - a[0] for a, b in zip(fc.received, fc.received[1:]) if a[1] == b[1]]
    assert all(g >= 0.5 - 1e-9 for g in gaps)


def test_failsafe_on_telemetry_loss_in_mission(demo):
    scenario, vehicle = demo
    cfg = CompanionConfig()
    fc = ScriptedFC(vehicle)
    state = {}

    def on_tick(core, fc, out):
        if out.phase is Phase.MISSION and "t_cut" not in state and fc.t > 5.0 + 12.0:
            state["t_cut"] = fc.t
            fc.telemetry_on = False

    core, phases, events, outs = _fly(
        vehicle, scenario.mission, cfg, fc,
        lambda c, o: "t_cut" in state and fc.t > state["t_cut"] + 1.5, on_tick=on_tick)
    assert Phase.MISSION in phases and phases[-1] is Phase.FAILSAFE
    fs = next(e for e in events if e.kind == "failsafe")
    assert fs.t_fc_s - state["t_cut"] == pytest.approx(0.1, abs=0.01)
    loiter = [(t, c) for t, c in fc.received if c.command == T.MAV_CMD_DO_SET_MODE and c.params[1] == 4.0]
    assert loiter and loiter[0][1].params[2] == 3.0
    assert any(e.kind == "failsafe" and "AUTO.LOITER" in e.text and e.t_fc_s > fs.t_fc_s for e in events)
    assert all(o.setpoint is None for o in outs if o.phase is Phase.FAILSAFE)
    assert any(o.statustexts for o in outs if o.phase is Phase.FAILSAFE)


def test_pilot_takeover_stops_commanding(demo):
    scenario, vehicle = demo
    fc = ScriptedFC(vehicle)
    state = {}

    def on_tick(core, fc, out):
        if out.phase is Phase.MISSION and "t" not in state and fc.t > 20.0:
            state["t"] = fc.t
            fc.mode = (T.PX4_MAIN_POSCTL, 0)
            fc.hb_due = 0.0  # heartbeat next period

    core, phases, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc,
                                      lambda c, o: "t" in state and fc.t > state["t"] + 2.0, on_tick=on_tick)
    assert phases[-1] is Phase.PILOT
    n_cmds = len(fc.received)
    after = [o for o in outs if o.phase is Phase.PILOT]
    assert all(o.setpoint is None and not o.commands for o in after)
    assert any(e.kind == "pilot" for e in events)
    assert fc.mode == (T.PX4_MAIN_POSCTL, 0) and len(fc.received) == n_cmds


def test_core_deterministic(demo):
    scenario, vehicle = demo

    def run():
        fc = ScriptedFC(vehicle)
        _, _, events, outs = _fly(vehicle, scenario.mission, CompanionConfig(), fc, lambda c, o: fc.t > 15.0)
        return [(o.setpoint, o.phase) for o in outs], [e.as_dict() for e in events]

    assert run() == run()
