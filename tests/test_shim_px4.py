"""The shim behaves like PX4 at the MAVLink level (issue 11), driven by raw pymavlink messages.

Each test names the PX4 source it follows (PX4-Autopilot main of 2024-07, the build in
../shared/px4-sitl, whose README.md has what was measured on it). Most tests drive
:class:`Px4Endpoint` directly (no sockets); the flight tests run the whole shim
(:class:`ShimRunner`) over UDP in lockstep with a minimal pymavlink client.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.io import mavlink_ext  # noqa: E402,F401  (decodes ESC_INFO / ESC_STATUS: an independent layout)
from companion.config import EstimatorModel, load_scenario, load_vehicle  # noqa: E402
from sitl_shim.fc.endpoint import ESTIMATOR_READY_FLAGS, Px4Endpoint  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NAN = float("nan")
P0 = (0.0, 0.0, -0.2)  # on the floor (the vehicle's centre 0.2 m up)
V0 = (0.0, 0.0, 0.0)
HOME_LAT, HOME_LON, HOME_ALT = 47.397742, 8.545594, 489.4  # PX4 SIH's defaults
CLIENT = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
# PX4 modes (px4_custom_mode.h), written out here on purpose
AUTO, OFFBOARD, TAKEOFF, LOITER, LAND = 4, 6, 2, 3, 6
ON_GROUND, IN_AIR, LS_TAKEOFF, LANDING = 1, 2, 3, 4


def make_ep(*, ready_s: float = 0.0, z_offset: float = 0.0, drift: float = 0.0, seed: int = 0,
            esc: str = "full", mission: str = "missions/demo.yaml", requests: str = "honour") -> Px4Endpoint:
    scenario, vehicle = load_scenario(ROOT / mission)
    est = EstimatorModel(ready_after_s=(ready_s, ready_s), z_offset_m=(z_offset, z_offset), z_drift_max_m_s=drift)
    return Px4Endpoint(vehicle, scenario.sim.model_copy(update={"estimator": est, "esc_telemetry": esc,
                                                               "stream_requests": requests}), seed=seed)


def decode(packets: list[bytes]) -> list:
    parser = mavlink.MAVLink(None)
    out = []
    for b in packets:
        out += parser.parse_buffer(b) or []
    return out


class Bench:
    """Drives an endpoint like the runner does: each IMU period outgoing() then supervise()."""

    def __init__(self, ep: Px4Endpoint, dt: float = 0.004) -> None:
        self.ep, self.dt, self.t = ep, dt, 0.0
        self.p, self.v, self.yaw = P0, V0, 0.0
        self.on_ground, self.height = True, 0.0
        self.msgs: list[tuple[float, object]] = []

    def tick(self) -> list:
        ep, t = self.ep, self.t
        imu = SimpleNamespace(time_usec=int(round(t * 1e6)), acc_frd=(0.0, 0.0, -9.81), gyro_frd=(0.0, 0.0, 0.0))
        q = (math.cos(self.yaw / 2), 0.0, 0.0, math.sin(self.yaw / 2))
        out = decode(ep.outgoing(t, imu, (q, (0.0, 0.0, 0.0)), (self.p, self.v), (4000,) * 4, 16.0))
        ep.supervise(t, self.p, self.v, self.yaw, self.on_ground, self.height)
        self.msgs += [(t, m) for m in out]
        self.t = round(t + self.dt, 9)
        return out

    def run(self, seconds: float) -> None:
        for _ in range(round(seconds / self.dt)):
            self.tick()

    def send(self, msg) -> list:
        """A client message (raw MAVLink bytes through pymavlink's parser); the replies it caused."""
        self.ep.handle(decode([msg.pack(CLIENT)])[0], self.t, self.p, self.yaw)
        out = decode(self.ep._out)
        self.ep._out.clear()
        self.msgs += [(self.t, m) for m in out]
        return out

    def cmd(self, command: int, *params: float) -> int:
        p = list(params) + [0.0] * (7 - len(params))
        acks = [m for m in self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
                if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert len(acks) == 1, f"expected one COMMAND_ACK for {command}"
        return acks[0].result

    def of(self, mtype: str, since: float = -1.0) -> list:
        return [m for t, m in self.msgs if m.get_type() == mtype and t >= since]

    def texts(self) -> list[str]:
        return [m.text for m in self.of("STATUSTEXT")]


def ready_bench(**kw) -> Bench:
    b = Bench(make_ep(**kw))
    b.run(0.1)
    assert b.ep.estimator_ready
    return b


# --------------------------------------------------------------------------- NAV_TAKEOFF (navigator takeoff.cpp)


def test_takeoff_altitude_is_amsl_and_a_low_one_stays_on_the_ground() -> None:
    """A relative 1.5 (what a companion reading param7 as height sends) is far below the
    home's 489.4 m AMSL: PX4 ACKs, says "Already higher than takeoff altitude", does not climb,
    and stays in AUTO.TAKEOFF on the ground (as the SITL did) until it disarms itself."""
    b = ready_bench()
    assert b.cmd(400, 1) == 0
    assert b.cmd(22, 0, 0, 0, NAN, NAN, NAN, 1.5) == 0
    assert "Already higher than takeoff altitude" in b.texts()
    b.run(1.0)
    assert (b.ep.main_mode, b.ep.sub_mode) == (AUTO, TAKEOFF)
    assert b.ep.control_target(b.p, 0.0, b.t).kind == "idle"
    assert b.of("EXTENDED_SYS_STATE")[-1].landed_state == ON_GROUND
    b.run(9.5)
    assert not b.ep.armed and "Disarmed by auto preflight disarming" in b.texts()


def test_takeoff_while_disarmed_is_accepted_without_a_mode_change() -> None:
    b = ready_bench()
    assert b.cmd(22, 0, 0, 0, NAN, NAN, NAN, NAN) == 0
    assert (b.ep.main_mode, b.ep.sub_mode) == (AUTO, LOITER) and not b.ep.armed


def test_takeoff_to_amsl_altitude_and_nan_defaults() -> None:
    b = ready_bench()
    b.yaw = 0.7
    assert b.cmd(400, 1) == 0
    home = b.ep.home
    assert home.alt_amsl_m == pytest.approx(HOME_ALT - P0[2])
    assert b.cmd(22, 0, 0, 0, NAN, NAN, NAN, home.alt_amsl_m + 3.0) == 0  # 3 m above home
    assert (b.ep.main_mode, b.ep.sub_mode) == (AUTO, TAKEOFF)
    tgt = b.ep.control_target(b.p, b.yaw, b.t)
    assert tgt.kind == "position"
    assert tgt.p_sp_ned == pytest.approx((P0[0], P0[1], P0[2] - 3.0), abs=1e-3)  # NaN lat/lon: here
    assert tgt.yaw_sp == pytest.approx(0.7)  # NaN yaw: current heading
    # NaN altitude: MIS_TAKEOFF_ALT (2.5 m) above the current altitude, with PX4's message
    assert b.cmd(22, 0, 0, 0, 90.0, NAN, NAN, NAN) == 0
    assert any(t.startswith("Using default takeoff altitude") for t in b.texts())
    tgt = b.ep.control_target(b.p, b.yaw, b.t)
    assert tgt.p_sp_ned[2] == pytest.approx(P0[2] - 2.5, abs=1e-3)
    assert tgt.yaw_sp == pytest.approx(math.pi / 2)  # param4 in degrees


def test_takeoff_latitude_longitude_zero_heads_for_null_island() -> None:
    """Finite param5/param6 are the target's latitude/longitude: 0.0/0.0 is ~5,270 km south-west."""
    b = ready_bench()
    assert b.cmd(400, 1) == 0
    assert b.cmd(22, 0, 0, 0, NAN, 0.0, 0.0, b.ep.home.alt_amsl_m + 2.0) == 0
    n, e, _ = b.ep.control_target(b.p, 0.0, b.t).p_sp_ned
    assert n == pytest.approx(-math.radians(HOME_LAT) * 6371e3, rel=1e-6)
    assert e == pytest.approx(-math.radians(HOME_LON) * 6371e3 * math.cos(math.radians(HOME_LAT)), rel=1e-6)
    # a target 10 m north-east of home, by latitude/longitude
    lat = HOME_LAT + math.degrees(10.0 / 6371e3)
    lon = HOME_LON + math.degrees(10.0 / (6371e3 * math.cos(math.radians(HOME_LAT))))
    assert b.cmd(22, 0, 0, 0, NAN, lat, lon, b.ep.home.alt_amsl_m + 2.0) == 0
    n, e, _ = b.ep.control_target(b.p, 0.0, b.t).p_sp_ned
    # COMMAND_LONG parameters are float32: latitude 47.4 deg resolves to 3.8e-6 deg = 0.42 m
    assert (n, e) == pytest.approx((10.0, 10.0), abs=0.5)


# --------------------------------------------------------------------------- home, global position


def test_home_position_amsl_streamed_and_on_request() -> None:
    b = Bench(make_ep(ready_s=1.0, z_offset=0.3))
    assert b.ep.home is None
    assert b.cmd(512, 242) == 2  # no home (mavlink_receiver: nothing sent -> DENIED)
    b.run(1.1)
    assert b.of("HOME_POSITION"), "a home from boot, as on the SITL"
    assert b.cmd(400, 1) == 0
    t_arm = b.t
    b.run(4.2)
    homes = b.of("HOME_POSITION", since=t_arm)
    assert 2 <= len(homes) <= 4  # 0.5 Hz (plus the one at arming)
    h = homes[-1]
    assert (h.latitude, h.longitude) == (round(HOME_LAT * 1e7), round(HOME_LON * 1e7))
    z_local = P0[2] + 0.3
    assert h.z == pytest.approx(z_local, abs=1e-4)
    assert h.altitude == round((HOME_ALT - z_local) * 1000)
    lpn = b.of("LOCAL_POSITION_NED", since=t_arm)
    assert lpn[0].z == pytest.approx(h.z, abs=1e-4)  # home z = local z at arming
    out = b.send(mavlink.MAVLink_command_long_message(1, 1, 512, 0, 242, 0, 0, 0, 0, 0, 0))
    assert out[0].get_type() == "COMMAND_ACK" and out[0].result == 0
    t_req = b.t
    b.tick()
    assert b.of("HOME_POSITION", since=t_req)
    # GLOBAL_POSITION_INT at the onboard default, consistent with home
    gpi = b.of("GLOBAL_POSITION_INT", since=t_arm)
    assert len(gpi) == pytest.approx(50 * 4.2, abs=3)
    assert gpi[-1].alt == h.altitude and gpi[-1].relative_alt == 0
    b.p = (P0[0], P0[1], -2.2)
    b.run(0.05)
    g = b.of("GLOBAL_POSITION_INT")[-1]
    assert g.relative_alt == pytest.approx(2000, abs=1) and g.alt == pytest.approx(h.altitude + 2000, abs=1)


# --------------------------------------------------------------------------- estimator readiness


def test_arming_denied_until_the_estimator_is_ready() -> None:
    """estimatorCheck.cpp: "Preflight Fail: ekf2 missing data", TEMPORARILY_REJECTED; the flags grow
    in the SITL's stages (0, 36, 101, 895), complete 1 s before arming is allowed."""
    b = Bench(make_ep(ready_s=6.0))
    b.run(1.0)
    assert b.cmd(400, 1) == 1  # TEMPORARILY_REJECTED
    assert "Preflight Fail: ekf2 missing data" in b.texts() and not b.ep.armed
    assert not b.of("GLOBAL_POSITION_INT")  # no global position yet
    b.run(1.5)
    assert [m.flags for m in b.of("ESTIMATOR_STATUS")] == [0, 0, 36]  # 1 Hz; VEL_VERT | POS_VERT_ABS from 1 s
    b.run(2.0)
    assert b.of("ESTIMATOR_STATUS")[-1].flags == 101  # from 3 s before ready: + ATTITUDE, POS_VERT_AGL
    b.run(1.0)
    assert b.ep.estimator_flags == ESTIMATOR_READY_FLAGS  # from 1 s before ready (sent at 6.0 s)
    assert b.t < 6.0 and b.cmd(400, 1) == 1
    assert not b.of("GLOBAL_POSITION_INT")
    b.run(0.6)
    assert b.cmd(400, 1) == 0 and b.ep.armed
    assert len(b.of("ESTIMATOR_STATUS")) == 7  # 1 Hz (onboard default) over 6.1 s
    assert ESTIMATOR_READY_FLAGS == 1 | 2 | 4 | 8 | 16 | 32 | 64 | 256 | 512 == 895  # as the SITL sends
    assert "Ready for takeoff!" in b.texts()
    assert b.of("GLOBAL_POSITION_INT")


def test_ready_time_and_z_offset_drawn_from_the_seed() -> None:
    scenario, vehicle = load_scenario(ROOT / "missions/demo.yaml")
    a, a2, c = (Px4Endpoint(vehicle, scenario.sim, seed=s) for s in (1, 1, 2))
    est = scenario.sim.estimator
    assert (a.ready_after_s, a.z_offset0_m, a.z_drift_m_s) == (a2.ready_after_s, a2.z_offset0_m, a2.z_drift_m_s)
    assert (a.ready_after_s, a.z_offset0_m) != (c.ready_after_s, c.z_offset0_m)
    assert est.ready_after_s[0] <= a.ready_after_s <= est.ready_after_s[1] and est.ready_after_s[0] >= 3.0
    assert abs(a.z_offset0_m) <= 0.4 and abs(a.z_drift_m_s) <= est.z_drift_max_m_s


def test_local_z_on_the_ground_carries_the_offset_and_drifts() -> None:
    b = ready_bench(z_offset=-0.25, drift=0.01)
    b.run(10.0)
    lpn = b.of("LOCAL_POSITION_NED")
    z0, z1 = lpn[0].z, lpn[-1].z
    assert z0 == pytest.approx(P0[2] + b.ep.z_offset_m(0.0), abs=1e-3) and z0 != pytest.approx(P0[2], abs=0.01)
    assert abs(z1 - z0) == pytest.approx(abs(b.ep.z_drift_m_s) * 10.0, abs=2e-3)
    # the FC holds its own frame: a hold set at arming follows the drift in the simulator's frame
    assert b.cmd(400, 1) == 0
    b.on_ground, b.height = False, 1.0
    b.run(0.1)
    hold0 = b.ep.control_target(b.p, 0.0, b.t).p_sp_ned[2]
    b.run(1.0)
    hold1 = b.ep.control_target(b.p, 0.0, b.t).p_sp_ned[2]
    assert hold1 - hold0 == pytest.approx(-b.ep.z_drift_m_s * 1.0, abs=1e-6)


# --------------------------------------------------------------------------- auto-disarm (Commander.cpp)


def test_disarm_after_arming_without_takeoff_com_disarm_prflt() -> None:
    b = ready_bench()
    assert b.cmd(400, 1) == 0
    b.run(9.8)
    assert b.ep.armed
    b.run(0.4)
    assert not b.ep.armed
    assert "Disarmed by auto preflight disarming" in b.texts()
    b.run(1.0)
    assert not b.of("HEARTBEAT")[-1].base_mode & 128


def test_land_mode_descends_at_land_speed_then_disarms_com_disarm_land() -> None:
    for how in ("set_mode", "nav_land"):
        b = ready_bench()
        assert b.cmd(400, 1) == 0
        b.on_ground, b.height, b.p = False, 3.0, (0.0, 0.0, -3.2)  # flying 3 m up
        b.run(0.5)
        assert b.ep.taken_off and not b.ep.landed
        if how == "set_mode":
            assert b.cmd(176, 1, AUTO, LAND) == 0
        else:
            assert b.cmd(21, 0, 0, 0, NAN, NAN, NAN, NAN) == 0
        assert b.ep.sub_mode == LAND
        z_sp = []
        for _ in range(250):  # 1 s; the vehicle follows its setpoint 0.3 m behind
            b.tick()
            sp = b.ep.control_target(b.p, 0.0, b.t).p_sp_ned
            z_sp.append(sp[2])
            b.p = (0.0, 0.0, sp[2] - 0.3)
        assert (z_sp[-1] - z_sp[0]) / (249 * 0.004) == pytest.approx(0.7, rel=0.02)  # MPC_LAND_SPEED
        assert b.of("EXTENDED_SYS_STATE")[-1].landed_state == LANDING
        b.p, b.on_ground, b.height = P0, True, 0.0  # touch down
        t_touch = b.t
        b.run(2.9)
        assert not b.ep.landed  # the land detector's stages (measured 3-4 s on the SITL)
        b.run(0.2)
        assert b.ep.landed and b.ep.armed
        b.run(0.25)
        assert b.of("EXTENDED_SYS_STATE")[-1].landed_state == ON_GROUND
        while b.ep.armed and b.t < t_touch + 10.0:
            b.tick()
        assert b.t - t_touch == pytest.approx(3.0 + 2.0, abs=0.01)  # land detection + COM_DISARM_LAND
        b.tick()
        assert "Disarmed by landing" in b.texts()


# --------------------------------------------------------------------------- streams (mavlink_main.cpp)


def test_onboard_link_default_rates() -> None:
    b = ready_bench()
    t0 = b.t
    b.run(10.0)
    expect = {"ATTITUDE": 100, "ATTITUDE_QUATERNION": 50, "HIGHRES_IMU": 50, "LOCAL_POSITION_NED": 30,
              "TIMESYNC": 10, "EXTENDED_SYS_STATE": 5, "SYS_STATUS": 5, "HEARTBEAT": 1, "VIBRATION": 0.5,
              "HOME_POSITION": 0.5, "ESTIMATOR_STATUS": 1, "GLOBAL_POSITION_INT": 50, "ESC_STATUS": 10,
              "ESC_INFO": 10}
    for name, hz in expect.items():
        n = len(b.of(name, since=t0 + 1e-9))
        assert n == pytest.approx(10 * hz, abs=1.01), f"{name}: {n} in 10 s, PX4's onboard default is {hz} Hz"


def test_set_message_interval_up_to_the_imu_rate() -> None:
    b = ready_bench()
    assert b.cmd(511, 31, 4000) == 0  # ATTITUDE_QUATERNION 250 Hz
    assert b.cmd(511, 105, 2000) == 0  # 500 Hz asked: IMU rate (250 Hz)
    t0 = b.t
    b.run(2.0)
    assert len(b.of("ATTITUDE_QUATERNION", since=t0)) == pytest.approx(500, abs=2)
    assert len(b.of("HIGHRES_IMU", since=t0)) == pytest.approx(500, abs=2)
    assert b.tick()[-1].get_type() == "HIGHRES_IMU"  # still the last message of a tick


@pytest.mark.parametrize("requests, ack", [("ignore", 0), ("deny", 2)])  # MAV_RESULT_ACCEPTED / DENIED
def test_stream_requests_ignored_or_denied_keep_the_onboard_defaults(requests: str, ack: int) -> None:
    b = ready_bench(requests=requests)
    assert b.cmd(511, 105, 4000) == ack  # HIGHRES_IMU at 250 Hz asked
    assert b.cmd(511, 31, 4000) == ack
    assert b.cmd(511, 32, -1) == ack  # nor is a stream turned off
    t0 = b.t
    b.run(2.0)
    for name, hz in (("HIGHRES_IMU", 50), ("ATTITUDE_QUATERNION", 50), ("LOCAL_POSITION_NED", 30)):
        assert len(b.of(name, since=t0)) == pytest.approx(2 * hz, abs=2), name


@pytest.mark.parametrize("mode,hz", [("full", 250), ("10hz", 10), ("off", 0)])
def test_esc_telemetry_option(mode: str, hz: float) -> None:
    b = ready_bench(esc=mode)
    assert b.cmd(511, 291, 4000) == 0  # ACCEPTED whatever is then sent (PX4 SIH sends none)
    assert b.cmd(511, 290, 4000) == 0
    t0 = b.t
    b.run(2.0)
    st = b.of("ESC_STATUS", since=t0)
    assert len(st) == pytest.approx(2 * hz, abs=2)
    assert len(b.of("ESC_INFO", since=t0)) == pytest.approx(2 * hz, abs=2)
    if st:
        assert list(st[-1].rpm) == [4000] * 4 and st[-1].index == 0


def test_timesync_like_px4() -> None:
    b = ready_bench()
    b.run(1.0)
    own = b.of("TIMESYNC")
    assert len(own) == pytest.approx(11, abs=1)  # its own requests at 10 Hz
    assert all(m.tc1 == 0 for m in own)
    t_own = [t for t, m in b.msgs if m.get_type() == "TIMESYNC"]
    assert all(m.ts1 == pytest.approx(t * 1e9, abs=1e3) for t, m in zip(t_own, own))
    b.run(0.05)
    reply = b.send(mavlink.MAVLink_timesync_message(0, 123456789))
    assert len(reply) == 1 and reply[0].ts1 == 123456789 and reply[0].tc1 == pytest.approx(b.t * 1e9, abs=1e3)
    assert b.send(mavlink.MAVLink_timesync_message(5, 6)) == []  # an answer to our request: no reply


def test_thrust_mapping_follows_the_vehicle_file() -> None:
    """SET_ATTITUDE_TARGET thrust u: T = u Tmax (linear, SIH: 4 x 5 N) or u^2 Tmax (quadratic)."""
    scenario, _ = load_scenario(ROOT / "missions/demo.yaml")
    quad = load_vehicle(ROOT / "config/px4_sih_quadx.yaml")
    ep = Px4Endpoint(quad, scenario.sim)
    assert ep.thrust_map.collective_newtons(0.5) == pytest.approx(10.0) and ep.thrust_map.collective_newtons(1.2) == pytest.approx(20.0)
    qv = quad.model_copy(update={"thrust_model": quad.thrust_model.model_copy(update={"kind": "quadratic"})})
    assert Px4Endpoint(qv, scenario.sim).thrust_map.collective_newtons(0.5) == pytest.approx(5.0)


# --------------------------------------------------------------------------- whole shim over UDP


def _fly(script, *, seconds: float, ready_s: float = 1.0, z_offset: float = 0.2, imu_hz: float | None = 250.0,
         stats: dict | None = None) -> list:
    """Run the shim in lockstep against a minimal pymavlink client that answers each HIGHRES_IMU
    with a tagged SET_ATTITUDE_TARGET (unused: the FC is never in OFFBOARD) and sends what
    ``script(t_s, state, new_messages)`` returns. Returns [(t_s, msg)] of everything received."""
    from sitl_shim.runner import ShimRunner

    scenario, vehicle = load_scenario(ROOT / "missions/hover.yaml")
    est = EstimatorModel(ready_after_s=(ready_s, ready_s), z_offset_m=(z_offset, z_offset), z_drift_max_m_s=0.0)
    scenario = scenario.model_copy(update={"sim": scenario.sim.model_copy(update={"estimator": est})})
    cli = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    cli.bind(("127.0.0.1", 0))
    cli.settimeout(2.0)
    runner = ShimRunner(scenario, vehicle, target=cli.getsockname(), time_limit_s=seconds)
    th = threading.Thread(target=runner.run, daemon=True)
    th.start()
    addr = ("127.0.0.1", runner.port)
    parser = mavlink.MAVLink(None)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    got: list[tuple[float, object]] = []
    new: list = []
    state: dict = {}
    t_s = 0.0
    cli.sendto(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(mav), addr)
    # HIGHRES_IMU at the IMU rate, as the companion asks: every IMU period is then a lockstep step
    # (at PX4's default 50 Hz the periods between two HIGHRES_IMU are paced at real time)
    if imu_hz is not None:
        cli.sendto(_long(511, 105, 1e6 / imu_hz).pack(mav), addr)
    wall_end = time.monotonic() + 120.0
    try:
        while th.is_alive() and time.monotonic() < wall_end:
            try:
                data = cli.recv(65535)
            except socket.timeout:
                continue
            out = []
            for m in parser.parse_buffer(data) or []:
                got.append((t_s, m))
                new.append(m)
                if m.get_type() == "HIGHRES_IMU":
                    t_s = m.time_usec * 1e-6
                    out += script(t_s, state, new)
                    new = []
                    out.append(mavlink.MAVLink_set_attitude_target_message(
                        m.time_usec // 1000, 1, 1, 7, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0.0))
            for msg in out:
                cli.sendto(msg.pack(mav), addr)
    finally:
        runner.request_stop()
        th.join(10.0)
        cli.close()
    assert not th.is_alive()
    if stats is not None:
        stats.update(vars(runner.stats))
    return got


def _long(cmd: int, *p: float):
    p = list(p) + [0.0] * (7 - len(p))
    return mavlink.MAVLink_command_long_message(1, 1, cmd, 0, *p)


def test_flight_takeoff_amsl_then_land_and_disarm_over_udp() -> None:
    """Arm (retrying while the estimator converges), NAV_TAKEOFF to home + 2 m AMSL with NaN
    position/yaw, then AUTO.LAND: PX4's sequence ON_GROUND/TAKEOFF/IN_AIR/LANDING/ON_GROUND, a
    climb to 2 m above home in the FC's own local z, a descent at about MPC_LAND_SPEED, and
    "Disarmed by landing"."""

    def script(t: float, s: dict, new: list) -> list:
        for m in new:
            mt = m.get_type()
            if mt == "COMMAND_ACK" and m.command == 400 and m.result == 0:
                s["armed"] = True
            elif mt == "HOME_POSITION":
                s["home_alt"] = m.altitude / 1000.0
            elif mt == "EXTENDED_SYS_STATE" and m.landed_state == IN_AIR and "land_at" not in s:
                s["land_at"] = t + 4.0
        if not s.get("armed"):
            if t >= s.get("next_arm", 0.5):
                s["next_arm"] = t + 0.5
                return [_long(400, 1)]
        elif "home_alt" in s and not s.get("takeoff_sent"):
            s["takeoff_sent"] = True
            return [_long(22, 0, 0, 0, NAN, NAN, NAN, s["home_alt"] + 2.0)]
        elif t >= s.get("land_at", math.inf) and not s.get("land_sent"):
            s["land_sent"] = True
            return [_long(176, 1, AUTO, LAND)]
        return []

    got = _fly(script, seconds=20.0)
    acks = [m.result for _, m in got if m.get_type() == "COMMAND_ACK" and m.command == 400]
    assert acks[0] == 1 and 0 in acks  # first refused (estimator not ready), then accepted
    states = [m.landed_state for _, m in got if m.get_type() == "EXTENDED_SYS_STATE"]
    seq = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert seq[:5] == [ON_GROUND, LS_TAKEOFF, IN_AIR, LANDING, ON_GROUND], seq
    home = [m for _, m in got if m.get_type() == "HOME_POSITION"][-1]
    lpn = [(t, m) for t, m in got if m.get_type() == "LOCAL_POSITION_NED"]
    assert lpn[0][1].z == pytest.approx(-0.2 + 0.2, abs=0.05)  # on the ground: true centre -0.2, offset +0.2
    assert home.z == pytest.approx(lpn[0][1].z, abs=0.05) and home.altitude == round((HOME_ALT - home.z) * 1000)
    z_top = min(m.z for _, m in lpn)
    assert z_top == pytest.approx(home.z - 2.0, abs=0.3)  # 2 m above home, in the FC's frame
    descending = [m.vz for _, m in lpn if z_top + 0.5 < m.z < home.z - 0.5 and m.vz > 0.1]
    assert descending and sum(descending) / len(descending) == pytest.approx(0.7, abs=0.15)
    texts = [m.text for _, m in got if m.get_type() == "STATUSTEXT"]
    assert "Preflight Fail: ekf2 missing data" in texts and "Disarmed by landing" in texts
    assert not [m for _, m in got if m.get_type() == "HEARTBEAT"][-1].base_mode & 128


def test_sim_options_are_validated() -> None:
    from companion.config import SimOptions
    from pydantic import ValidationError

    sim = SimOptions()
    assert (sim.home.latitude_deg, sim.home.longitude_deg, sim.home.altitude_amsl_m) == (HOME_LAT, HOME_LON, HOME_ALT)
    assert sim.esc_telemetry == "full" and 3.0 <= sim.estimator.ready_after_s[0] <= sim.estimator.ready_after_s[1]
    for bad in ({"esc_telemetry": "fast"}, {"estimator": {"ready_after_s": [8, 5]}},
                {"estimator": {"z_offset_m": [0, 9]}}, {"home": {"latitude_deg": 95}},
                {"home": {"altitude_amsl_m": float("nan")}}, {"estimator": {"typo": 1}}):
        with pytest.raises(ValidationError):
            SimOptions.model_validate(bad)


def test_lockstep_at_the_default_highres_imu_rate() -> None:
    """Before any SET_MESSAGE_INTERVAL (PX4's 50 Hz HIGHRES_IMU) the shim still waits for each
    tagged setpoint and never times out."""
    stats: dict = {}
    got = _fly(lambda t, s, new: [], seconds=2.0, imu_hz=None, stats=stats)
    n_imu = sum(1 for _, m in got if m.get_type() == "HIGHRES_IMU")
    assert n_imu == pytest.approx(100, abs=2)
    assert stats["lockstep_waits"] == pytest.approx(n_imu, abs=2) and stats["lockstep_timeouts"] == 0
