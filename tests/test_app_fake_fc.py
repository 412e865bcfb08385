"""The asyncio app against a tiny fake PX4 on loopback UDP (in-process, same event loop)."""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import pytest

from companion import types as T
from companion.app import RunResult, run_companion
from companion.io.codec import Codec
from companion.config import CompanionConfig, load_scenario
from companion.maths.vehicle import GRAVITY_M_S2

ROOT = Path(__file__).resolve().parents[1]


class FakeFC(asyncio.DatagramProtocol):
    """A PX4 already flying in AUTO.LOITER: sends HEARTBEAT (PX4, component 1, armed), ESTIMATOR_STATUS
    (valid), EXTENDED_SYS_STATE (in air), ATTITUDE_QUATERNION, LOCAL_POSITION_NED and HIGHRES_IMU (last)
    every 4 ms; acks every COMMAND_LONG, answers REQUEST_MESSAGE(HOME_POSITION); records what it
    receives. ``imu_on`` stops HIGHRES_IMU alone, ``telemetry_on`` everything but the heartbeat,
    ``heartbeat_on`` the heartbeat. Its clock follows the wall clock, like a real FC's; it takes the
    mode DO_SET_MODE asks for."""

    def __init__(self):
        self.codec = Codec(system_id=1, component_id=1, target_system=1, target_component=191)
        self.transport = None
        self.companion = None
        self.t_us = 1_000_000
        self.imu_ms_sent: list[int] = []
        self.rx: list[tuple[float, object]] = []  # (monotonic, pymavlink message)
        self.telemetry_on = True
        self.heartbeat_on = True
        self.imu_on = True
        self.mode = (T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
        self.imu_mono_sent: list[float] = []  # wall (monotonic) time of each HIGHRES_IMU sent
        self.last_tx_mono = 0.0  # wall (monotonic) time of the last datagram sent to the companion

    def connection_made(self, transport):
        self.transport = transport

    def datagram_received(self, data, addr):
        now = time.monotonic()
        for m in self.codec.parse_messages(data):
            self.rx.append((now, m))
            if m.get_type() == "COMMAND_LONG":
                ack = self.codec.mav.command_ack_encode(m.command, T.MAV_RESULT_ACCEPTED).pack(self.codec.mav)
                self.transport.sendto(ack, addr)
                self.last_tx_mono = time.monotonic()
                if m.command == T.MAV_CMD_DO_SET_MODE:
                    self.mode = (int(m.param2), int(m.param3))
                if m.command == T.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == T.MSG_ID_HOME_POSITION:
                    home = self.codec.mav.home_position_encode(473977420, 85455940, 489400, 0.0, 0.0, 0.0,
                                                               [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.t_us)
                    self.transport.sendto(home.pack(self.codec.mav), addr)

    def send(self, msg):
        self.transport.sendto(msg.pack(self.codec.mav), self.companion)
        self.last_tx_mono = time.monotonic()

    async def run(self):
        mav = self.codec.mav
        next_hb = 0
        t0, k = time.monotonic(), 0
        while True:
            k += 1
            await asyncio.sleep(max(0.0, t0 + 0.004 * k - time.monotonic()))  # paced by the wall clock
            self.t_us += 4000
            ms = self.t_us // 1000
            if self.heartbeat_on and self.t_us >= next_hb:
                next_hb = self.t_us + 200_000
                self.send(mav.heartbeat_encode(14, T.MAV_AUTOPILOT_PX4, T.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                               | T.MAV_MODE_FLAG_SAFETY_ARMED,
                                               T.px4_custom_mode(*self.mode), 4))
                self.send(mav.extended_sys_state_encode(0, T.MAV_LANDED_STATE_IN_AIR))
            if not self.telemetry_on:
                continue
            if ms % 200 == 0:
                self.send(mav.estimator_status_encode(self.t_us, T.ESTIMATOR_FLIGHT_FLAGS, 0, 0, 0, 0, 0, 0, 0, 0))
            self.send(mav.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            self.send(mav.local_position_ned_encode(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
            if self.imu_on:
                self.send(mav.highres_imu_encode(self.t_us, 0, 0, -GRAVITY_M_S2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 63))
                self.imu_ms_sent.append(ms)
                self.imu_mono_sent.append(time.monotonic())

    def of_type(self, name):
        return [(t, m) for t, m in self.rx if m.get_type() == name]


async def fly_against_fake_fc(vehicle, mission, cfg, out_dir, **run_kw):
    """Start a FakeFC and ``run_companion`` against it on loopback: (fc, companion task, fc task)."""
    loop = asyncio.get_running_loop()
    fc = FakeFC()
    await loop.create_datagram_endpoint(lambda: fc, local_addr=("127.0.0.1", 0))
    bound = loop.create_future()
    task = asyncio.create_task(run_companion(vehicle, mission, cfg, bind=("127.0.0.1", 0), out_dir=out_dir,
                                             on_bound=bound.set_result, **run_kw))
    fc.companion = ("127.0.0.1", await asyncio.wait_for(bound, 5))
    return fc, task, asyncio.create_task(fc.run())


LINK_TIMEOUT_S = 0.25


def test_app_against_fake_fc(tmp_path):
    """Total silence (nothing arrives): setpoints stop at once, the watchdog trips after the link
    timeout (wall clock: the FC's clock cannot be read), LOITER is requested."""
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    cfg = CompanionConfig.model_validate({"watchdog": {"link_timeout_s": LINK_TIMEOUT_S}})
    out_dir = tmp_path / "run"

    async def main():
        fc, task, fc_task = await fly_against_fake_fc(vehicle, scenario.mission, cfg, out_dir, tlog=True)
        try:
            await asyncio.sleep(1.2)
            fc.telemetry_on = False
            fc.heartbeat_on = False
            t_stop = time.monotonic()
            fc.last_tx_before_stop = fc.last_tx_mono
            await asyncio.sleep(0.6)
        finally:
            fc_task.cancel()
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            with pytest.raises(asyncio.CancelledError):
                await fc_task
        return fc, t_stop

    fc, t_stop = asyncio.run(main())

    # heartbeat from the onboard-computer component
    hbs = fc.of_type("HEARTBEAT")
    assert hbs
    _, hb = hbs[0]
    assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.type, hb.autopilot) == (1, 191, 18, 8)

    # stream requests
    cmds = [m for _, m in fc.of_type("COMMAND_LONG")]
    intervals = {int(m.param1): m.param2 for m in cmds if m.command == T.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert intervals == {105: 4000.0, 31: 4000.0, 32: 20000.0, 291: 4000.0, 245: 200000.0, 241: 50000.0, 230: 200000.0,
                         30: -1.0}  # 30 off
    assert any(m.command == T.MAV_CMD_REQUEST_MESSAGE and int(m.param1) == T.MSG_ID_HOME_POSITION for m in cmds)
    assert not any(m.command == T.MAV_CMD_COMPONENT_ARM_DISARM for m in cmds)  # already armed
    assert not any(m.command == T.MAV_CMD_NAV_TAKEOFF for m in cmds)  # already in the air

    # setpoints: stamped with IMU times, one per IMU sample once the link was up
    sps = fc.of_type("SET_ATTITUDE_TARGET")
    assert len(sps) > 100
    sent = set(fc.imu_ms_sent)
    stamps = [m.time_boot_ms for _, m in sps]
    assert all(s in sent for s in stamps)
    assert len(stamps) == len(set(stamps))
    assert stamps == sorted(stamps)
    first = fc.imu_ms_sent.index(stamps[0])
    assert len(stamps) >= len(fc.imu_ms_sent[first:]) - 2  # every sample answered (allow in-flight at stop)
    assert all(m.type_mask == 7 and 0.0 <= m.thrust <= 1.0 for _, m in sps)

    # after telemetry stops: setpoints stop (each one answers an IMU sample, none came after the
    # stop), then LOITER is requested, not before the link timeout, and a STATUSTEXT sent. Behaviour
    # only: how soon after the timeout is a figure of tests/bench_watchdog.py (wall clock, load-dependent)
    loiter = [(t, m) for t, m in fc.of_type("COMMAND_LONG")
              if m.command == T.MAV_CMD_DO_SET_MODE and (m.param2, m.param3) == (4.0, 3.0)]
    # the silence starts at the FC's last datagram (on a loaded machine the fake FC may stall before
    # t_stop): LOITER comes no earlier than the link timeout after it
    assert loiter and loiter[0][0] - min(t_stop, fc.last_tx_before_stop) > LINK_TIMEOUT_S - 0.01
    assert max(t for t, _ in sps) < loiter[0][0]  # the hold request comes after the last setpoint
    texts = fc.of_type("STATUSTEXT")
    assert texts and "failsafe" in (texts[0][1].text if isinstance(texts[0][1].text, str) else texts[0][1].text.decode())

    # logs
    events = [json.loads(line) for line in (out_dir / "events.jsonl").read_text().splitlines()]
    kinds = [e["kind"] for e in events]
    assert "failsafe" in kinds
    fs = next(e for e in events if e["kind"] == "failsafe")
    assert "link silent" in fs["text"]
    assert any(e["kind"] == "phase" and e["phase"] == "FAILSAFE" for e in events)
    assert events[-1]["kind"] == "run_end" and events[-1]["text"] == "cancelled"
    ticks = (out_dir / "ticks.csv").read_text().splitlines()
    assert ticks[0].startswith("t_fc_s,phase") and len(ticks) > 100
    result = json.loads((out_dir / "result.json").read_text())
    assert result["final_phase"] == "FAILSAFE" and result["tick_us"]["n"] > 100 and result["tick_us"]["median"] > 0
    tlog = (out_dir / "mavlink.tlog").read_bytes()
    assert len(tlog) > 1000 and tlog[8] == 0xFD  # timestamp then a MAVLink 2 frame


def test_app_imu_stops_while_the_fc_clock_runs(tmp_path):
    """The IMU stream stops while other timestamped messages go on: the FC's own clock shows the
    IMU stale, and the watchdog trips within its IMU timeout (100 ms), long before a link timeout."""
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    cfg = CompanionConfig.model_validate({"watchdog": {"link_timeout_s": 5.0}})

    async def main():
        fc, task, fc_task = await fly_against_fake_fc(vehicle, scenario.mission, cfg, tmp_path)
        try:
            await asyncio.sleep(1.0)
            fc.imu_on = False
            t_stop, t_stop_fc = time.monotonic(), fc.t_us * 1e-6
            await asyncio.sleep(0.5)
        finally:
            fc_task.cancel()
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
        return fc, t_stop, t_stop_fc

    fc, t_stop, t_stop_fc = asyncio.run(main())
    loiter = [t for t, m in fc.of_type("COMMAND_LONG")
              if m.command == T.MAV_CMD_DO_SET_MODE and (m.param2, m.param3) == (4.0, 3.0)]
    assert loiter and loiter[0] > t_stop
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    fs = next(e for e in events if e["kind"] == "failsafe")
    assert "IMU stale" in fs["text"]
    assert 0.1 < fs["t_fc_s"] - t_stop_fc < 0.2  # judged on the FC's clock


def test_app_stops_at_time_limit(tmp_path):
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")

    async def main():
        fc, task, fc_task = await fly_against_fake_fc(vehicle, scenario.mission, CompanionConfig(), tmp_path,
                                                      time_limit_s=1.3)
        try:
            return await asyncio.wait_for(task, 10)
        finally:
            fc_task.cancel()

    res = asyncio.run(main())
    assert isinstance(res, RunResult)
    assert res.reason == "time_limit" and not res.mission_completed
    assert res.fc_time_s == pytest.approx(1.004 + 1.3, abs=0.01)  # 1.3 s after the first IMU sample (t = 1.004 s)
    assert res.tick_us["n"] > 10 and res.tick_us["median"] > 0  # the figure: tests/bench.py
    assert (tmp_path / "events.jsonl").exists() and (tmp_path / "result.json").exists()


def outage_experiment(out_dir, outages: int) -> tuple[list[float], list[dict], list[int], list[int]]:
    """A wall-paced fake FC goes silent (everything, heartbeat included) ``outages`` times for 0.3 s, with
    1.7 s of telemetry between. Returns the hold request's wall-clock delay after the last IMU sample
    of each outage (ms; the benchmark's figure), the events, the setpoints' stamps (time_boot_ms) and
    the FC time (ms) of the last IMU sample of each outage."""
    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    cfg = CompanionConfig.model_validate({"watchdog": {"recover_s": 0.3, "max_recoveries": outages + 1},
                                          "offboard_prestream_s": 0.2})

    async def main():
        fc, task, fc_task = await fly_against_fake_fc(vehicle, scenario.mission, cfg, out_dir)
        windows = []
        try:
            await asyncio.sleep(4.0)  # three 1 s windows of pacing, then in MISSION
            for _ in range(outages):
                fc.telemetry_on = fc.heartbeat_on = False
                await asyncio.sleep(0.3)
                windows.append((fc.imu_mono_sent[-1], fc.imu_ms_sent[-1]))
                fc.telemetry_on = fc.heartbeat_on = True
                await asyncio.sleep(1.7)
        finally:
            fc_task.cancel()
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
        return fc, windows

    fc, windows = asyncio.run(main())
    last_imu = [w for w, _ in windows]
    loiter = [t for t, m in fc.of_type("COMMAND_LONG")
              if m.command == T.MAV_CMD_DO_SET_MODE and (m.param2, m.param3) == (4.0, 3.0)]
    delays_ms = []
    for t_last in last_imu:
        first = min((t for t in loiter if t > t_last), default=None)
        delays_ms.append(math.inf if first is None else 1e3 * (first - t_last))
    events = [json.loads(line) for line in (out_dir / "events.jsonl").read_text().splitlines()]
    return delays_ms, events, [m.time_boot_ms for _, m in fc.of_type("SET_ATTITUDE_TARGET")], [ms for _, ms in windows]


def test_hold_request_in_every_outage_before_the_telemetry_returns_and_recovery(tmp_path):
    """A wall-paced FC goes silent five times: each time the watchdog trips on the IMU's silence (not
    the 1 s link timeout) while the FC is still silent (the failsafe is stamped with the FC time last
    heard: the outage's last sample), the hold request is sent, and each time the telemetry comes
    back the companion takes the vehicle back (recovered -> PRESTREAM -> OFFBOARD -> MISSION) and
    streams setpoints again. Behaviour only: the delay after the last sample (<= 100 ms, wall clock)
    is the figure of tests/bench_watchdog.py."""
    outages = 5
    delays_ms, events, stamps, last_imu_ms = outage_experiment(tmp_path, outages)
    print(f"hold request after the last IMU sample: {[round(d, 1) for d in delays_ms]} ms")
    assert all(math.isfinite(d) and d > 0 for d in delays_ms), delays_ms  # one hold request per outage
    # a loaded machine can stall the in-process fake FC past the IMU timeout too: that is a real
    # outage to the companion (a failsafe and a recovery more), so the count is a lower bound and
    # each designed outage must have its own IMU failsafe, judged within it, before the FC spoke again
    assert sum(e["kind"] == "recovered" for e in events) >= outages
    fs = [e for e in events if e["kind"] == "failsafe" and e.get("reason")]
    assert all("IMU silent" in e["reason"] or "IMU stale" in e["reason"] for e in fs), fs
    for ms in last_imu_ms:
        assert any(ms * 1e-3 - 1e-9 <= e["t_fc_s"] <= ms * 1e-3 + 0.02 for e in fs), (ms, fs)
    assert any(s > last_imu_ms[-1] + 500 for s in stamps), "setpoints streamed again after the last recovery"
    # no setpoint in an outage: every setpoint answers one IMU sample, and none was sent in an outage
    assert len(stamps) == len(set(stamps)) and stamps == sorted(stamps)
    assert not any(ms < s < ms + 300 for ms in last_imu_ms for s in stamps), "no setpoint in an outage"
