"""Codec round trips: every message the companion encodes or decodes."""

from __future__ import annotations

import math

import pytest

from companion.io import codec as C
from companion import types as T
from companion.io.codec import Codec
from companion.maths.rotations import q_from_euler


def fc_side() -> Codec:
    """A codec acting as the FC (system 1, component 1), to build telemetry bytes."""
    return Codec(system_id=1, component_id=1, target_system=1, target_component=191)


def companion_side() -> Codec:
    return Codec(system_id=1, component_id=191, target_system=1, target_component=1)


def raw(c: Codec, data: bytes):
    msgs = companion_side().parse_messages(data)
    assert len(msgs) == 1
    return msgs[0]


def test_px4_modes():
    assert T.px4_custom_mode(T.PX4_MAIN_OFFBOARD) == 393216
    loiter = T.px4_custom_mode(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER)
    assert loiter == (4 << 16) | (3 << 24) == 50593792
    assert T.px4_decode_mode(loiter) == (4, 3)
    assert T.px4_decode_mode(393216) == (6, 0)
    assert T.px4_mode_name(6, 0) == "OFFBOARD"
    assert T.px4_mode_name(4, 3) == "AUTO.LOITER"
    assert T.px4_mode_name(4, 2) == "AUTO.TAKEOFF"
    assert T.px4_mode_name(3) == "POSCTL"


def test_decode_highres_imu():
    fc = fc_side()
    b = fc.mav.highres_imu_encode(123456789, 0.1, -0.2, -9.8, 0.01, 0.02, -0.03, 0, 0, 0, 0, 0, 0, 20, 0x3F).pack(fc.mav)
    (m,) = companion_side().parse(b)
    assert isinstance(m, T.ImuMsg)
    assert m.t_fc_s == 123456789 * 1e-6 and m.wire_time_usec == 123456789  # seconds for the core, stamp to echo
    assert m.acc_frd == pytest.approx((0.1, -0.2, -9.8))
    assert m.gyro_frd == pytest.approx((0.01, 0.02, -0.03))


def test_decode_attitude_quaternion_order():
    q = q_from_euler(0.1, -0.2, 0.3)
    fc = fc_side()
    b = fc.mav.attitude_quaternion_encode(4242, q[0], q[1], q[2], q[3], 0.5, -0.6, 0.7).pack(fc.mav)
    (m,) = companion_side().parse(b)
    assert isinstance(m, T.AttitudeMsg)
    assert m.t_fc_s == 4242 * 1e-3
    assert m.q_ned_frd == pytest.approx(q, abs=1e-6)  # w first, as MAVLink q1..q4
    assert m.omega_frd == pytest.approx((0.5, -0.6, 0.7))


def test_decode_local_position():
    fc = fc_side()
    b = fc.mav.local_position_ned_encode(99, 1.0, 2.0, -3.0, 0.1, 0.2, -0.3).pack(fc.mav)
    (m,) = companion_side().parse(b)
    assert m == T.PositionMsg(99 * 1e-3, pytest.approx((1.0, 2.0, -3.0)), pytest.approx((0.1, 0.2, -0.3)))


def test_esc_status_round_trip_two_batches():
    fc = fc_side()
    data = b""
    data += C.esc_status_message(777, 0, (38000, 38100, -38200, 38300)).pack(fc.mav)
    data += C.esc_status_message(778, 4, (1, 2, 3, 4), (16.0,) * 4, (10.0,) * 4).pack(fc.mav)
    out = companion_side().parse(data)
    assert [type(m) for m in out] == [T.EscMsg, T.EscMsg]
    # rad/s, unsigned (the rpm's sign is the spin direction, which the vehicle file knows)
    assert out[0] == T.EscMsg(777 * 1e-6, 0, tuple(r * C.RPM_TO_RAD_S for r in (38000, 38100, 38200, 38300)))
    assert out[1] == T.EscMsg(778 * 1e-6, 4, tuple(r * C.RPM_TO_RAD_S for r in (1, 2, 3, 4)))
    with pytest.raises(ValueError):
        C.esc_status_message(1, 0, (1, 2, 3))


def test_decode_heartbeat_ext_state_ack_statustext():
    fc = fc_side()
    hb = fc.mav.heartbeat_encode(14, T.MAV_AUTOPILOT_PX4, 128 | 1, T.px4_custom_mode(6), 4).pack(fc.mav)
    es = fc.mav.extended_sys_state_encode(0, T.MAV_LANDED_STATE_IN_AIR).pack(fc.mav)
    ack = fc.mav.command_ack_encode(511, 0).pack(fc.mav)
    txt = fc.mav.statustext_encode(4, b"hello").pack(fc.mav)
    out = companion_side().parse(hb + es + ack + txt)
    h, e, a, t = out
    assert isinstance(h, T.HeartbeatMsg) and h.armed and (h.main, h.sub) == (6, 0) and h.mode_name == "OFFBOARD"
    assert (h.type, h.autopilot, h.system_status, h.src_system, h.src_component) == (14, 12, 4, 1, 1)
    assert e == T.ExtSysStateMsg(T.MAV_LANDED_STATE_IN_AIR, 0)
    assert isinstance(a, T.CommandAckMsg) and (a.command, a.result) == (511, 0)
    assert isinstance(t, T.StatusTextMsg) and (t.severity, t.text) == (4, "hello")


def test_attitude_target_round_trip_and_mask():
    c = companion_side()
    q = q_from_euler(0.05, -0.1, 1.0)
    m = raw(c, c.encode_attitude_target(1234, q, 0.55))
    assert m.get_type() == "SET_ATTITUDE_TARGET"
    assert m.get_srcComponent() == 191 and m.target_system == 1 and m.target_component == 1
    assert m.time_boot_ms == 1234 and m.type_mask == 7
    assert tuple(m.q) == pytest.approx(q, abs=1e-6)
    assert m.thrust == pytest.approx(0.55)
    m = raw(c, c.encode_attitude_target(5, q, 0.5, body_rates_frd=(0.1, 0.2, 0.3)))
    assert m.type_mask == 0 and (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == pytest.approx((0.1, 0.2, 0.3))


def test_attitude_target_normalizes_and_clips():
    c = companion_side()
    m = raw(c, c.encode_attitude_target(1, (2.0, 0.0, 0.0, 0.0), 1.7))
    assert tuple(m.q) == pytest.approx((1.0, 0.0, 0.0, 0.0)) and m.thrust == 1.0
    m = raw(c, c.encode_attitude_target(1, (0.0, 0.0, 0.0, 3.0), -0.2))
    assert tuple(m.q) == pytest.approx((0.0, 0.0, 0.0, 1.0)) and m.thrust == 0.0


@pytest.mark.parametrize(
    "q,thrust,rates",
    [
        ((math.nan, 0, 0, 0), 0.5, None),
        ((1, 0, 0, 0), math.nan, None),
        ((1, 0, 0, 0), math.inf, None),
        ((1, 0, 0, 0), 0.5, (0.0, math.nan, 0.0)),
        ((0, 0, 0, 0), 0.5, None),
    ],
)
def test_attitude_target_refuses_non_finite(q, thrust, rates):
    with pytest.raises(ValueError):
        companion_side().encode_attitude_target(1, q, thrust, rates)


def test_commands_round_trip():
    c = companion_side()
    m = raw(c, c.encode_arm(True))
    assert (m.command, m.param1, m.target_system, m.target_component) == (400, 1.0, 1, 1)
    assert raw(c, c.encode_arm(False)).param1 == 0.0
    m = raw(c, c.encode_takeoff(490.9))
    assert (m.command, m.param7) == (22, pytest.approx(490.9))  # AMSL
    # PX4 (navigator takeoff.cpp): NaN = current heading / position; 0.0 would be a target at lat/lon 0
    assert math.isnan(m.param4) and math.isnan(m.param5) and math.isnan(m.param6)
    assert math.isnan(raw(c, c.encode_takeoff(math.nan)).param7)  # PX4 then takes MIS_TAKEOFF_ALT
    m = raw(c, c.encode_command_long(T.cmd_request_message(T.MSG_ID_HOME_POSITION)))
    assert (m.command, m.param1) == (512, 242.0)
    m = raw(c, c.encode_set_mode(T.PX4_MAIN_AUTO, T.PX4_AUTO_LOITER))
    assert (m.command, m.param1, m.param2, m.param3) == (176, 1.0, 4.0, 3.0)
    m = raw(c, c.encode_set_mode(T.PX4_MAIN_OFFBOARD))
    assert (m.param2, m.param3) == (6.0, 0.0)
    m = raw(c, c.encode_set_message_interval(105, 250.0))
    assert (m.command, m.param1, m.param2) == (511, 105.0, 4000.0)
    with pytest.raises(ValueError):
        c.encode_command_long(T.CommandLong(400, (math.nan, 0, 0, 0, 0, 0, 0)))


def test_heartbeat_statustext_named_value():
    c = companion_side()
    m = raw(c, c.encode_heartbeat())
    assert (m.type, m.autopilot, m.get_srcSystem(), m.get_srcComponent()) == (18, 8, 1, 191)
    m = raw(c, c.encode_statustext(4, "x" * 80))
    t = m.text.decode() if isinstance(m.text, bytes) else m.text
    assert m.severity == 4 and t == "x" * 50
    m = raw(c, c.encode_named_value_float(10, "a_very_long_name", 1.25))
    n = m.name.decode() if isinstance(m.name, bytes) else m.name
    assert n == "a_very_lon" and m.value == 1.25
    with pytest.raises(ValueError):
        c.encode_named_value_float(10, "x", math.nan)


def test_parse_garbage_and_split_packets():
    fc = fc_side()
    b = fc.mav.local_position_ned_encode(1, 1, 2, 3, 0, 0, 0).pack(fc.mav)
    c = companion_side()
    assert c.parse(b"\x00\x01garbage") == []
    assert c.parse(b[:5]) == []
    out = c.parse(b[5:])
    assert len(out) == 1 and isinstance(out[0], T.PositionMsg)


def _crc_extra(name, fields):
    """crc_extra as pymavlink's mavparse computes it (fields in wire order, no extensions)."""
    from pymavlink.generator.mavcrc import x25crc

    crc = x25crc((name + " ").encode())
    for typ, fname, alen in fields:
        crc.accumulate_str(typ + " ")
        crc.accumulate_str(fname + " ")
        if alen:
            crc.accumulate([alen])
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


def test_esc_messages_match_upstream_layout():
    from companion.io import mavlink_ext as X

    st = [("uint64_t", "time_usec", 0), ("int32_t", "rpm", 4), ("float", "voltage", 4), ("float", "current", 4),
          ("uint8_t", "index", 0)]
    info = [("uint64_t", "time_usec", 0), ("uint32_t", "error_count", 4), ("uint16_t", "counter", 0),
            ("uint16_t", "failure_flags", 4), ("int16_t", "temperature", 4), ("uint8_t", "index", 0),
            ("uint8_t", "count", 0), ("uint8_t", "connection_type", 0), ("uint8_t", "info", 0)]
    assert _crc_extra("ESC_STATUS", st) == X.MAVLink_esc_status_message.crc_extra == 10
    assert _crc_extra("ESC_INFO", info) == X.MAVLink_esc_info_message.crc_extra == 251
    assert X.MAVLink_esc_status_message.unpacker.size == 57
    assert X.MAVLink_esc_info_message.unpacker.size == 46
    assert C.mavlink.mavlink_map[291] is X.MAVLink_esc_status_message


# --------------------------------------------------------------------------- fast paths


def _pymavlink_bytes(mav_seq: int, msg) -> bytes:
    ref = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ref.seq = mav_seq
    return msg.pack(ref)


@pytest.mark.parametrize("cls, wire", [
    (C.mavlink.MAVLink_highres_imu_message,
     (123456789, 0.1, -0.2, -9.81, 0.01, -0.02, 0.03, 0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 25.0, 63, 0)),
    (C.mavlink.MAVLink_attitude_quaternion_message,
     (4000, 0.9, 0.1, -0.2, 0.3, 0.5, -0.5, 0.25, 0.0, 0.0, 0.0, 0.0)),
    (C.mavlink.MAVLink_local_position_ned_message, (4000, 1.0, -2.0, -1.5, 0.1, 0.2, -0.3)),
    (C.mavlink.MAVLink_set_attitude_target_message, (4000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1, 1, 7)),
    (C.MAVLink_esc_status_message, (99, 38000, 38001, -5, 0, 24.0, 24.0, 24.0, 0.0, 0.0, 0.0, 0.0, 0.0, 4)),
])
def test_fast_pack_is_byte_identical_to_pymavlink_and_advances_seq(cls, wire) -> None:
    mav = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = 254
    fast = C.fast_pack(mav, cls, *wire)
    assert mav.seq == 255
    ref = _pymavlink_bytes(254, cls(*C._wire_to_fields(cls, wire)))
    assert fast == ref
    again = C.fast_pack(mav, cls, *wire)
    assert mav.seq == 0 and again[4] == 255  # wraps


def test_fast_decode_matches_pymavlink_and_rejects_bad_crc() -> None:
    mav = C.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    imu = C.fast_pack(mav, C.mavlink.MAVLink_highres_imu_message,
                      5_000_000, 0.5, -0.25, -9.5, 0.125, -0.0625, 0.03125, 0, 0, 0, 0, 0, 0, 0, 63, 0)
    att = C.fast_pack(mav, C.mavlink.MAVLink_attitude_quaternion_message,
                      5000, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # truncated trailing zeros
    hb = C.pack(mav, mav.heartbeat_encode(14, 12, 157, T.px4_custom_mode(T.PX4_MAIN_OFFBOARD), 4, 3))
    codec = C.Codec()
    msgs = codec.parse(hb + att + imu)
    assert [type(m).__name__ for m in msgs] == ["HeartbeatMsg", "AttitudeMsg", "ImuMsg"]
    assert msgs[2].acc_frd == (0.5, -0.25, -9.5) and msgs[2].t_fc_s == 5_000_000 * 1e-6
    assert msgs[1].q_ned_frd == (1.0, 0.0, 0.0, 0.0)
    # the same bytes through pymavlink give the same typed values
    slow = [C.decode(m) for m in C.mavlink.MAVLink(None).parse_buffer(imu)]
    assert slow[0] == msgs[2]
    corrupt = bytearray(imu)
    corrupt[20] ^= 0xFF
    assert C.Codec().parse(bytes(corrupt)) == []


def test_decode_vibration_clipping_counts():
    fc = fc_side()
    raw = fc.mav.vibration_encode(123456, 0.1, 0.2, 0.3, 17, 2, 0).pack(fc.mav)
    (v,) = companion_side().parse(raw)
    assert v == T.VibrationMsg(123456 * 1e-6, (17, 2, 0))


def test_nan_only_where_mavlink_defines_it():
    c = companion_side()
    bad = T.CommandLong(T.MAV_CMD_NAV_TAKEOFF, (math.nan, 0.0, 0.0, math.nan, math.nan, math.nan, 490.0), "x",
                        nan_ok=frozenset({3, 4, 5, 6}))
    with pytest.raises(ValueError):
        c.encode_command_long(bad)  # param1 is not one of the "unset" parameters
    with pytest.raises(ValueError):
        c.encode_command_long(T.CommandLong(176, (1.0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)))
    with pytest.raises(ValueError):  # infinity is never "unset"
        c.encode_command_long(T.CommandLong(22, (0.0, 0.0, 0.0, math.inf, 0.0, 0.0, 1.0), nan_ok=frozenset({3})))


def test_home_estimator_timesync_decode_and_reply():
    fc = fc_side()
    mav = fc.mav
    home = mav.home_position_encode(473977420, 85455940, 489400, 0.1, -0.2, 0.35, [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, 5_000_000).pack(mav)
    est = mav.estimator_status_encode(5_000_000, T.ESTIMATOR_FLIGHT_FLAGS | T.ESTIMATOR_GPS_GLITCH,
                                      0, 0, 0, 0, 0, 0, 0, 0).pack(mav)
    ts = mav.timesync_encode(0, 123456789).pack(mav)
    h, e, t = companion_side().parse(home + est + ts)
    assert isinstance(h, T.HomeMsg) and h.alt_amsl_m == pytest.approx(489.4) and h.p_ned == pytest.approx((0.1, -0.2, 0.35))
    assert h.lat_deg == pytest.approx(47.397742)
    assert isinstance(e, T.EstimatorStatusMsg) and not e.valid_for_flight() and e.missing() == ["GPS glitch"]
    assert T.EstimatorStatusMsg(0, T.ESTIMATOR_FLIGHT_FLAGS).valid_for_flight()
    assert "horizontal position" in T.EstimatorStatusMsg(0, T.ESTIMATOR_ATTITUDE).missing()
    assert isinstance(t, T.TimesyncMsg) and (t.tc1, t.ts1) == (0, 123456789)
    m = raw(fc, companion_side().encode_timesync_reply(t, 42))
    assert (m.tc1, m.ts1) == (42, 123456789)


def test_codec_adopts_the_autopilot_system_unless_fixed():
    c = Codec(system_id=None, component_id=191, target_system=None, target_component=1)
    c.adopt_system(5)
    m = raw(c, c.encode_arm(True))
    assert m.target_system == 5 and m.get_srcSystem() == 5 and m.get_srcComponent() == 191
    c = Codec(system_id=3, component_id=191, target_system=7, target_component=1)
    c.adopt_system(5)
    m = raw(c, c.encode_arm(True))
    assert m.target_system == 7 and m.get_srcSystem() == 3
