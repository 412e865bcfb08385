"""Trust on the link (issue 12): source filtering, MAVLink 2 signing, FC time sanity.

Companion and shim each have their own implementation; each is tested on its own, and the two are
checked against each other and against pymavlink's generated signing code (a third one).
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from companion.io import codec as C
from companion import types as T
from companion.app import run_companion
from companion.io.codec import Codec, MavlinkSigning, SigningKeyError, load_signing_key
from companion.config import CompanionConfig, EstimatorModel, load_scenario
from companion.telemetry import FC_MAX_STEP_S, TelemetryStore
from companion.maths.vehicle import GRAVITY_M_S2
from sitl_shim.fc import wire
from sitl_shim.fc.endpoint import PX4_MAIN_OFFBOARD, Px4Endpoint

ROOT = Path(__file__).resolve().parents[1]
KEY = hashlib.sha256(b"bumpfly test key").digest()
OTHER_KEY = hashlib.sha256(b"not the key").digest()
P0 = (0.0, 0.0, -1.0)


def fc_codec(system: int = 1, key: bytes | None = None) -> Codec:
    """A codec acting as the FC (component 1) to build telemetry bytes."""
    return Codec(system_id=system, component_id=1, target_system=system, target_component=191, signing_key=key)


def heartbeat(c: Codec, autopilot: int = T.MAV_AUTOPILOT_PX4, mav_type: int = 14) -> bytes:
    return c._pack(c.mav.heartbeat_encode(mav_type, autopilot, T.MAV_MODE_FLAG_SAFETY_ARMED, 0, 4))


def imu(c: Codec, t_us: int, az: float = -GRAVITY_M_S2) -> bytes:
    return c._pack(c.mav.highres_imu_encode(t_us, 0, 0, az, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20, 63))


def position(c: Codec, t_ms: int, x: float = 0.0) -> bytes:
    return c._pack(c.mav.local_position_ned_encode(t_ms, x, 0.0, -1.0, 0.0, 0.0, 0.0))


def attitude(c: Codec, t_ms: int) -> bytes:
    return c._pack(c.mav.attitude_quaternion_encode(t_ms, 0.7071, 0.7071, 0.0, 0.0, 0.0, 0.0, 0.0))


# ============================================================================ source filtering


def test_companion_learns_the_fc_from_its_heartbeat_and_counts_a_spoofer():
    fc, spoof = fc_codec(1), fc_codec(42)
    comp = Codec.from_config(CompanionConfig())  # target_system None: learn from the first autopilot HEARTBEAT
    store = TelemetryStore()
    # before the FC is known nothing is taken; a GCS heartbeat does not identify an FC
    gcs = Codec(system_id=42, component_id=1)
    for m in comp.parse(imu(spoof, 1_000_000) + heartbeat(gcs, T.MAV_AUTOPILOT_INVALID, 6)):
        store.update(m)
    assert comp.fc is None and store.imu is None and comp.dropped_before_fc == 2
    out = comp.parse(heartbeat(fc) + imu(fc, 2_000_000) + position(fc, 2000))
    assert [type(m).__name__ for m in out] == ["HeartbeatMsg", "ImuMsg", "PositionMsg"]
    assert comp.fc == (1, 1)
    for m in out:
        store.update(m)
    # the spoofer's IMU, position, attitude and even an autopilot heartbeat: all dropped, all counted
    spoofed = (imu(spoof, 2_004_000, az=30.0) + position(spoof, 2004, x=25.0) + attitude(spoof, 2004)
               + heartbeat(spoof) + imu(spoof, 2_008_000))
    assert comp.parse(spoofed) == []
    assert comp.foreign_sources == {(42, 1): 5}
    assert store.position.p_ned == (0.0, 0.0, -1.0) and store.imu.acc_frd[2] == pytest.approx(-GRAVITY_M_S2)
    stats = comp.link_stats()
    assert stats["foreign_sources"] == {"42:1": 5} and stats["foreign_frames"] == 5 and stats["fc"] == [1, 1]
    kinds = [k for k, _, _ in comp.notices]
    assert kinds == ["fc_identified", "foreign_source"]  # one notice per new source, not per frame
    # another component of the FC's own system is not the FC either
    other = Codec(system_id=1, component_id=154)
    assert comp.parse(imu(other, 2_012_000)) == [] and comp.foreign_sources[(1, 154)] == 1


def test_companion_with_a_configured_fc_never_learns():
    comp = Codec.from_config(CompanionConfig(target_system=3, target_component=1))
    assert comp.parse(heartbeat(fc_codec(1)) + imu(fc_codec(1), 1000)) == []
    assert comp.fc == (3, 1) and comp.foreign_sources == {(1, 1): 2}
    assert len(comp.parse(imu(fc_codec(3), 1000))) == 1


def test_shim_ignores_a_strangers_force_disarm_in_flight():
    ep = _flying_endpoint()
    companion = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    stranger = C.mavlink.MAVLink(None, srcSystem=99, srcComponent=190)
    disarm = C.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0.0, 21196.0, 0, 0, 0, 0, 0).pack(stranger)
    assert not _feed(ep, disarm, 5.0)
    assert ep.armed and ep.main_mode == PX4_MAIN_OFFBOARD
    assert ep.foreign_senders == {(99, 190): 1}
    assert not [m for m in _decode(ep._out) if m.get_type() == "COMMAND_ACK"]  # not even an answer
    # a stranger's setpoint (fast path) is ignored too
    sp = C.mavlink.MAVLink_set_attitude_target_message(5001, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.0).pack(stranger)
    _feed(ep, sp, 5.001)
    assert ep.setpoint.thrust_norm == 0.5 and ep.foreign_senders[(99, 190)] == 2
    # the companion's own disarm is obeyed
    assert _feed(ep, C.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0.0, 21196.0, 0, 0, 0, 0, 0)
                 .pack(companion), 5.01)
    assert not ep.armed
    assert ep.link_stats()["foreign_senders"] == {"99:190": 2}


def test_shim_learns_its_client_from_the_first_command_then_fixes_it():
    ep = _endpoint()
    companion = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    stranger = C.mavlink.MAVLink(None, srcSystem=99, srcComponent=1)
    # harmless traffic from anyone before a client is known is served (TIMESYNC), but makes nobody the client
    ts = C.mavlink.MAVLink_timesync_message(0, 5).pack(stranger)
    assert _feed(ep, ts, 0.1) is False and ep.allowed_senders is None
    hb = C.mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(companion)
    assert _feed(ep, hb, 0.2) and ep.allowed_senders == frozenset({(1, 191)}) and ep.client_seen
    arm = C.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0).pack(stranger)
    assert not _feed(ep, arm, 0.3) and not ep.armed and ep.foreign_senders == {(99, 1): 1}


def test_shim_runner_keeps_streaming_to_its_companion(tmp_path):
    """A stranger's datagrams (a disarm, a heartbeat) neither disarm the shim nor move its telemetry."""
    from sitl_shim.runner import ShimRunner

    scenario, vehicle = load_scenario(ROOT / "missions" / "hover.yaml")
    comp_sock = _udp()
    stranger_sock = _udp()
    runner = ShimRunner(scenario, vehicle, target=comp_sock.getsockname(), allowed_senders=frozenset({(1, 191)}))
    try:
        shim_addr = ("127.0.0.1", runner.port)
        companion = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
        stranger = C.mavlink.MAVLink(None, srcSystem=99, srcComponent=190)
        comp_sock.sendto(C.mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3).pack(companion), shim_addr)
        _drain_soon(runner)
        assert runner.peer == comp_sock.getsockname()
        runner.ep.armed = True
        stranger_sock.sendto(C.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0.0, 21196.0, 0, 0, 0, 0, 0)
                             .pack(stranger) + C.mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(stranger),
                             shim_addr)
        _drain_soon(runner)
        assert runner.ep.armed
        assert runner.peer == comp_sock.getsockname()  # not re-targeted
        # once the client is known, another address is not heard at all, not even with the client's ids
        spoof = C.mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0.0, 21196.0, 0, 0, 0, 0, 0).pack(companion)
        stranger_sock.sendto(spoof, shim_addr)
        _drain_soon(runner)
        assert runner.ep.armed and runner.peer == comp_sock.getsockname()
        host, port = stranger_sock.getsockname()
        assert runner.foreign_addresses == {f"{host}:{port}": 2}
        assert runner.link_stats()["foreign_address_datagrams"] == 2
        runner._send([runner.ep.heartbeat_bytes()])
        comp_sock.settimeout(2.0)
        assert comp_sock.recv(2048)  # the companion still gets the stream
        stranger_sock.settimeout(0.2)
        with pytest.raises(socket.timeout):
            stranger_sock.recv(2048)
    finally:
        runner.close()
        comp_sock.close()
        stranger_sock.close()


def test_companion_ignores_a_spoofer_and_never_sends_to_it(tmp_path):
    """End to end on loopback: a fake PX4 flies, a spoofer on another address sends HIGHRES_IMU,
    LOCAL_POSITION_NED and a heartbeat as system 42, and first of all (before the FC speaks) as
    system 1: nothing of it is taken, every frame is counted, nothing is sent to it."""
    from tests.test_app_fake_fc import FakeFC

    scenario, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    cfg = CompanionConfig()
    spoof = fc_codec(42)
    spoof1 = fc_codec(1)  # the FC's own ids, from the wrong address
    spoof_sock = _udp()
    spoof_sock.setblocking(False)

    async def main():
        loop = asyncio.get_running_loop()
        fc = FakeFC()
        await loop.create_datagram_endpoint(lambda: fc, local_addr=("127.0.0.1", 0))
        bound = loop.create_future()
        task = asyncio.create_task(run_companion(vehicle, scenario.mission, cfg, bind=("127.0.0.1", 0),
                                                 out_dir=tmp_path / "run", on_bound=bound.set_result))
        port = await asyncio.wait_for(bound, 5)
        target = ("127.0.0.1", port)
        spoof_sock.sendto(position(spoof1, 1, x=50.0), target)  # before the FC: dropped, and no peer from it
        await asyncio.sleep(0.05)
        fc.companion = target
        fc_task = asyncio.create_task(fc.run())
        sent = 0
        try:
            for k in range(60):
                await asyncio.sleep(0.01)
                t_us = fc.t_us + 100
                spoof_sock.sendto(imu(spoof, t_us, az=40.0) + position(spoof, t_us // 1000, x=30.0)
                                  + heartbeat(spoof), target)
                sent += 3
            await asyncio.sleep(0.1)  # the last ones are processed too
        finally:
            fc_task.cancel()
            task.cancel()
            with pytest.raises(asyncio.CancelledError):
                await task
            with pytest.raises(asyncio.CancelledError):
                await fc_task
        return fc, sent

    fc, sent = asyncio.run(main())
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    stats = result["link_stats"]
    assert stats["fc"] == [1, 1]
    # every spoofed frame is accounted for: its datagram dropped by the link (not the FC's address: 3
    # frames each), or the frame dropped by the codec (a foreign source, or before the FC was known)
    accounted = 3 * sum(stats["foreign_addresses"].values()) + stats["foreign_frames"] + stats["dropped_before_fc"]
    assert accounted >= sent + 1, stats
    assert sum(stats["foreign_addresses"].values()) >= 50, stats
    with pytest.raises(BlockingIOError):
        spoof_sock.recv(4096)  # the companion sent the spoofer nothing
    spoof_sock.close()
    assert fc.of_type("HEARTBEAT")  # ... and talked to the FC
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").read_text().splitlines()]
    assert any(e["kind"] == "link_stats" for e in events)


# ============================================================================ signing


def signed_pair(clock=None):
    """(fc codec, companion codec) signing with KEY."""
    fc = fc_codec(1, KEY)
    comp = Codec(system_id=1, component_id=191, target_system=1, target_component=1, signing_key=KEY)
    if clock is not None:
        fc.signing._clock = comp.signing._clock = clock
    return fc, comp


def test_signed_frames_are_accepted_and_forged_ones_counted():
    fc, comp = signed_pair()
    good = imu(fc, 1_000_000)
    assert good[2] & 1 and len(good) == 12 + good[1] + 13
    (m,) = comp.parse(good)
    assert isinstance(m, T.ImuMsg) and m.t_fc_s == 1_000_000 * 1e-6  # the fast path takes verified signed frames
    forged = []
    # random signature bytes
    b = bytearray(imu(fc, 1_004_000))
    b[-6:] = os.urandom(6)
    forged.append(bytes(b))
    # wrong key
    forged.append(imu(fc_codec(1, OTHER_KEY), 1_008_000))
    # replay of an accepted frame
    forged.append(good)
    # unsigned (pymavlink path and fast path)
    forged.append(imu(fc_codec(1), 1_012_000))
    forged.append(heartbeat(fc_codec(1)))
    # an altered payload under a valid signature
    b = bytearray(imu(fc, 1_016_000))
    b[14] ^= 0x40
    forged.append(bytes(b))
    # a MAVLink 1 frame
    v1 = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    forged.append(v1.heartbeat_encode(14, 12, 0, 0, 4).pack(v1, force_mavlink1=True))
    accepted = [comp.parse(f) for f in forged]
    assert accepted == [[]] * len(forged)
    assert comp.signing.rejected == {"bad_signature": 3, "replay": 1, "unsigned": 3}
    assert comp.link_stats()["signature_rejected"] == {"bad_signature": 3, "replay": 1, "unsigned": 3}
    assert comp.signing.accepted == 1
    assert len(comp.parse(imu(fc, 1_020_000))) == 1  # the real stream goes on


def test_a_forged_frame_cannot_advance_the_streams_timestamp():
    """pymavlink's own check records a frame's timestamp before checking its signature: a forged frame
    with a far-future timestamp would then lock the real stream out. Not here."""
    fc, comp = signed_pair()
    comp.parse(imu(fc, 1_000_000))
    b = bytearray(imu(fc, 1_004_000))
    b[-12:-6] = (2**48 - 1).to_bytes(6, "little")  # far future, signature no longer matches
    assert comp.parse(bytes(b)) == [] and comp.signing.rejected == {"bad_signature": 1}
    assert len(comp.parse(imu(fc, 1_008_000))) == 1


def test_replay_and_stale_timestamps():
    now = [1.7e9]
    fc, comp = signed_pair(clock=lambda: now[0])
    old = imu(fc, 1_000_000)  # signed at t0
    now[0] += 61.0  # more than a minute later, a new stream (another component) with that old timestamp
    assert comp.parse(old) == [] and comp.signing.rejected == {"stale": 1}
    recent = imu(fc, 1_004_000)
    assert len(comp.parse(recent)) == 1
    assert comp.parse(recent) == [] and comp.signing.rejected["replay"] == 1
    # same timestamp again (not newer) on the same stream: replay, even with a valid signature
    fc.signing.timestamp -= 1
    assert comp.parse(imu(fc, 1_008_000)) == [] and comp.signing.rejected["replay"] == 2


def test_outgoing_timestamps_strictly_increase_and_follow_the_clock():
    now = [1.7e9]
    s = MavlinkSigning(KEY, link_id=3, clock=lambda: now[0])
    a, b = s.next_timestamp(), s.next_timestamp()
    assert b == a + 1 and a == int((1.7e9 - C.SIGNING_EPOCH_UNIX_S) * 1e5)
    now[0] += 1.0
    assert s.next_timestamp() == a + 100_000
    frame = Codec(signing_key=KEY, link_id=3).encode_heartbeat()
    assert frame[-13] == 3


def test_three_implementations_agree_on_signatures():
    """Companion-signed frames pass the shim's check and pymavlink's; shim-signed ones pass the companion's."""
    comp = Codec(system_id=1, component_id=191, target_system=1, target_component=1, signing_key=KEY)
    frames = [comp.encode_attitude_target(1000, (1.0, 0.0, 0.0, 0.0), 0.5), comp.encode_heartbeat(),
              comp.encode_arm(True)]
    shim_sig = wire.Signing(KEY)
    assert [shim_sig.verify(f) for f in frames] == [None, None, None]
    ref = C.mavlink.MAVLink(None)
    ref.signing.secret_key = KEY
    msgs = []
    for f in frames:
        msgs += ref.parse_buffer(f) or []
    assert [m.get_type() for m in msgs] == ["SET_ATTITUDE_TARGET", "HEARTBEAT", "COMMAND_LONG"]
    assert ref.signing.goodsig_count == 3 and ref.signing.badsig_count == 0
    link = wire.Link(1, 1, wire.Signing(KEY))
    shim_frames = [link.pack(link.mav.heartbeat_encode(14, 12, 0, 0, 4, 3)),
                   link.fast(wire.HIGHRES_IMU, 2_000_000, 0.0, 0.0, -9.8, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1013.25,
                             0.0, 0.0, 25.0, 63, 0)]
    comp_rx = Codec.from_config(CompanionConfig(), signing_key=KEY)
    out = comp_rx.parse(shim_frames[0] + shim_frames[1])
    assert [type(m).__name__ for m in out] == ["HeartbeatMsg", "ImuMsg"] and comp_rx.signing.rejected == {}


def test_shim_drops_unsigned_and_forged_commands_when_signing():
    ep = _flying_endpoint(signing=wire.Signing(KEY))
    comp = Codec(system_id=1, component_id=191, target_system=1, target_component=1, signing_key=KEY)
    unsigned = Codec(system_id=1, component_id=191, target_system=1, target_component=1)
    wrong = Codec(system_id=1, component_id=191, target_system=1, target_component=1, signing_key=OTHER_KEY)
    disarm = T.CommandLong(400, (0.0, 21196.0, 0, 0, 0, 0, 0))
    random_sig = bytearray(comp.encode_command_long(disarm))
    random_sig[-6:] = os.urandom(6)
    forged = [unsigned.encode_command_long(disarm), wrong.encode_command_long(disarm), bytes(random_sig),
              unsigned.encode_attitude_target(5000, (1.0, 0.0, 0.0, 0.0), 0.0)]
    for f in forged:
        _feed(ep, f, 5.0)
    assert ep.armed and ep.setpoint.thrust_norm == 0.5
    assert ep.signing.dropped == {"unsigned": 2, "bad_signature": 2}
    sp = comp.encode_attitude_target(5001, (1.0, 0.0, 0.0, 0.0), 0.25)
    assert _feed(ep, sp, 5.001) and ep.setpoint.thrust_norm == 0.25  # signed fast path
    good = comp.encode_command_long(disarm)
    assert _feed(ep, good, 5.01) and not ep.armed
    assert not _feed(ep, good, 5.02) and ep.signing.dropped["replay"] == 1
    # everything the shim sends is signed
    assert all(f[2] & 1 for f in ep._out)


@pytest.mark.parametrize("content, ok", [
    (KEY, True), (KEY.hex().encode() + b"\n", True), (KEY.hex().upper().encode(), True),
    (KEY[:31], False), (b"z" * 64, False), (bytes(32), False), (b"", False), (KEY + b"\n", False),
])
def test_key_files(tmp_path, content, ok):
    f = tmp_path / "key"
    f.write_bytes(content)
    for load, err in ((load_signing_key, SigningKeyError), (wire.read_key_file, wire.KeyFileError)):
        if ok:
            assert load(f) == KEY
        else:
            with pytest.raises(err, match=str(f)):
                load(f)


def test_bad_key_file_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "short.key"
    bad.write_bytes(b"123")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for cmd in ([sys.executable, "-m", "companion.cli", "run", "missions/hover.yaml", "--signing-key", str(bad)],
                [sys.executable, "-m", "companion.cli", "sim", "missions/hover.yaml", "--signing-key",
                 str(tmp_path / "missing.key")],
                [sys.executable, "-m", "sitl_shim", "missions/hover.yaml", "--signing-key", str(bad)]):
        r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (cmd, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "key" in lines[0] and str(tmp_path) in lines[0], r.stderr


# ============================================================================ time sanity


def _imu_msg(t_us: int) -> T.ImuMsg:
    return C.imu_msg(t_us, (0.0, 0.0, -GRAVITY_M_S2), (0.0, 0.0, 0.0))


def test_huge_timestamp_is_dropped_and_the_clock_stays():
    st = TelemetryStore()
    assert st.update(_imu_msg(10_000_000))
    assert not st.update(_imu_msg(2**64 - 5))
    assert st.fc_time_s == 10.0 and st.imu.wire_time_usec == 10_000_000
    assert st.update(_imu_msg(10_004_000)) and st.fc_time_s == pytest.approx(10.004)
    assert st.time_rejects == {"HIGHRES_IMU": {"absurd": 1}}
    # a huge first sample cannot start the clock either
    st2 = TelemetryStore()
    assert not st2.update(_imu_msg(10**13)) and st2.fc_time_s is None
    assert st2.time_rejects["HIGHRES_IMU"] == {"absurd": 1}


def test_backwards_and_duplicate_samples_are_dropped_per_type():
    st = TelemetryStore()
    for t in (1_000_000, 1_004_000, 1_008_000):
        assert st.update(_imu_msg(t))
    late = _imu_msg(1_002_000)  # reordered: older than the newest
    assert not st.update(late) and st.imu.wire_time_usec == 1_008_000 and st.imu_fc_s == pytest.approx(1.008)
    assert not st.update(_imu_msg(1_008_000))  # duplicate
    assert st.update(T.PositionMsg(1005 * 1e-3, (1.0, 0, 0), (0, 0, 0)))  # another type has its own history
    assert not st.update(T.PositionMsg(1005 * 1e-3, (2.0, 0, 0), (0, 0, 0)))
    assert not st.update(T.PositionMsg(1001 * 1e-3, (3.0, 0, 0), (0, 0, 0)))
    assert st.position.p_ned == (1.0, 0, 0)
    assert st.update(C.esc_msg(1_008_000, 0, (1, 1, 1, 1))) and st.update(C.esc_msg(1_008_000, 4, (1, 1, 1, 1)))
    assert not st.update(C.esc_msg(1_008_000, 0, (2, 2, 2, 2)))
    assert st.time_rejects == {"HIGHRES_IMU": {"backwards": 1, "duplicate": 1},
                               "LOCAL_POSITION_NED": {"duplicate": 1, "backwards": 1},
                               "ESC_STATUS[0]": {"duplicate": 1}}
    assert st.fc_time_s == pytest.approx(1.008)
    assert {k for k, _, _ in st.time_events} == {"time_rejected"}


def test_a_lone_jump_is_dropped_a_real_gap_and_a_reboot_re_anchor():
    st = TelemetryStore()
    t = 100_000_000
    assert st.update(_imu_msg(t))
    assert not st.update(_imu_msg(t + int(5e6)))  # one sample 5 s ahead: an outlier
    assert st.update(_imu_msg(t + 4000)) and st.fc_time_s == pytest.approx(100.004)
    # a real gap (telemetry lost for 3 s): the third consistent sample re-anchors
    g = t + int(3e6)
    assert not st.update(_imu_msg(g)) and not st.update(_imu_msg(g + 4000))
    assert st.update(_imu_msg(g + 8000)) and st.fc_time_s == pytest.approx(103.008)
    assert st.time_rejects["HIGHRES_IMU"] == {"jump_ahead": 3}
    assert st.fc_reboots == 0
    # a reboot: the boot clock restarts near zero; after three consistent samples the clock resets
    assert st.update(T.PositionMsg(103_008 * 1e-3, (0, 0, 0), (0, 0, 0)))
    for k in range(2):
        assert not st.update(_imu_msg(500_000 + 4000 * k))
    assert st.update(_imu_msg(508_000))
    assert st.fc_reboots == 1 and st.fc_time_s == pytest.approx(0.508) and st.position_fc_s is None
    assert st.update(T.PositionMsg(510 * 1e-3, (0, 0, 0), (0, 0, 0)))  # the other types start again too
    assert st.update(_imu_msg(512_000))
    assert [k for k, _, _ in st.time_events if k != "time_rejected"] == ["fc_clock_jump", "fc_reboot"]


def test_interleaved_late_samples_never_confirm_a_reboot():
    """Old samples mixed with current ones (reordering) are dropped one by one, never taken as a reboot."""
    st = TelemetryStore()
    t = 50_000_000
    st.update(_imu_msg(t))
    for k in range(1, 20):
        assert st.update(_imu_msg(t + 4000 * k))
        assert not st.update(_imu_msg(t - int(2e6) + 4000 * k))  # 2 s old, consistent among themselves
    assert st.fc_reboots == 0 and st.imu.wire_time_usec == t + 4000 * 19


def test_the_clock_never_moves_more_than_a_step_per_sample():
    st = TelemetryStore()
    st.update(_imu_msg(1_000_000))
    prev = st.fc_time_s
    import random

    rng = random.Random(4)
    for _ in range(2000):
        t = rng.choice([rng.randrange(0, 2**64), rng.randrange(0, 10**8), int(prev * 1e6) + rng.randrange(-10**5, 10**5)])
        st.update(_imu_msg(t))
        assert st.fc_time_s - prev <= FC_MAX_STEP_S + 1e-9 or st.fc_reboots
        prev = st.fc_time_s


# ============================================================================ closed loop, signed


@pytest.mark.slow
def test_signed_sim_completes_a_mission(tmp_path):
    from companion.evaluation.sim import SimOptions, run_sim

    key = tmp_path / "link.key"
    key.write_text(KEY.hex() + "\n")
    path = ROOT / "missions" / "hover.yaml"
    scenario, vehicle = load_scenario(path)
    out = tmp_path / "run"
    report = asyncio.run(run_sim(SimOptions(path, out, quiet=True, signing_key=key), scenario, vehicle,
                                 CompanionConfig()))
    assert report["mission_completed"], report["companion_end_reason"]
    ls = report["link_stats"]
    assert ls["signing"] and ls["signed_accepted"] > 1000 and ls["signature_rejected"] == {}
    assert ls["foreign_frames"] == 0 and ls["time_rejects"] == {}
    shim_exit = [json.loads(line) for line in (out / "shim_events.jsonl").read_text().splitlines()][-1]
    assert shim_exit["event"] == "shim_exit"
    sl = shim_exit["link_stats"]
    assert sl["signing"] and sl["signed_accepted"] > 1000 and sl["signature_rejected"] == {}
    assert sl["allowed_senders"] == ["1:191"]
    # every frame in the tlog is signed
    data = (out / "mavlink.tlog").read_bytes()
    i, n = 0, 0
    while i + 8 < len(data):
        frame = C.split_packets(data[i + 8:i + 8 + 300])[0]
        assert frame[0] == 0xFD and frame[2] & 1
        i += 8 + len(frame)
        n += 1
    assert n > 1000


# ============================================================================ helpers


def _udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _drain_soon(runner) -> None:
    import select
    import time

    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        r, _, _ = select.select([runner.sock], [], [], 0.05)
        if not r:
            if runner.ep.client_seen:
                return
            continue
        runner._drain(1.0, P0, 0.0)
        time.sleep(0.05)
        runner._drain(1.0, P0, 0.0)
        return


def _endpoint(signing=None) -> Px4Endpoint:
    scenario, vehicle = load_scenario(ROOT / "missions/demo.yaml")
    est = EstimatorModel(ready_after_s=(0.0, 0.0), z_offset_m=(0.0, 0.0), z_drift_max_m_s=0.0)
    e = Px4Endpoint(vehicle, scenario.sim.model_copy(update={"estimator": est}), signing=signing)
    e.supervise(0.0, P0, (0.0, 0.0, 0.0), 0.0, on_ground=True)
    e._out.clear()
    return e


def _flying_endpoint(signing=None) -> Px4Endpoint:
    """Armed, airborne, in OFFBOARD with a 0.5 thrust setpoint, client (1, 191) known."""
    e = _endpoint(signing)
    e.allowed_senders = frozenset({(1, 191)})
    e.armed, e.landed, e.taken_off = True, False, True
    e.main_mode, e.sub_mode = PX4_MAIN_OFFBOARD, 0
    e.attitude_target(4.9, 4900, 7, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5)
    e._out.clear()
    return e


def _decode(packets: list[bytes]) -> list:
    parser = C.mavlink.MAVLink(None)
    out = []
    for b in packets:
        out += parser.parse_buffer(b) or []
    return out


def _feed(ep: Px4Endpoint, data: bytes, t: float) -> bool:
    """As the runner's drain does it; True if a frame came from the client."""
    parser = C.mavlink.MAVLink(None)
    client = False
    for frame in wire.split_frames(data):
        if not ep.admit(frame):
            continue
        if not ep.handle_frame(frame, t):
            for msg in parser.parse_buffer(frame) or ():
                ep.handle(msg, t, P0, 0.0)
        client = client or ep.is_client(frame)
    return client
