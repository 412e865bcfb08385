"""The shim's PX4-like MAVLink behaviour, without sockets: modes, offboard rules, streams, acks."""

from __future__ import annotations

import os
from pathlib import Path
from types import SimpleNamespace

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from companion.io import mavlink_ext  # noqa: E402,F401  (decodes ESC_INFO / ESC_STATUS: an independent layout)
from companion.config import EstimatorModel, load_scenario  # noqa: E402
from sitl_shim.fc.endpoint import (  # noqa: E402
    PX4_AUTO_LOITER,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    Px4Endpoint,
)

ROOT = Path(__file__).resolve().parents[1]
P0 = (0.0, 0.0, -0.2)


HOME_ALT_M = 489.4  # sim.home default (PX4 SIH's PX4_HOME_ALT)


@pytest.fixture()
def ep() -> Px4Endpoint:
    """An endpoint whose simulated EKF2 is ready at once and reports the true z (tests of
    readiness and the z offset are in test_shim_px4.py)."""
    scenario, vehicle = load_scenario(ROOT / "missions/demo.yaml")
    est = EstimatorModel(ready_after_s=(0.0, 0.0), z_offset_m=(0.0, 0.0), z_drift_max_m_s=0.0)
    e = Px4Endpoint(vehicle, scenario.sim.model_copy(update={"estimator": est}))
    e.supervise(0.0, P0, (0.0, 0.0, 0.0), 0.0, on_ground=True)
    assert e.estimator_ready
    e._out.clear()
    return e


CLIENT = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)


def _decode(packets: list[bytes]) -> list:
    parser = mavlink.MAVLink(None)
    out = []
    for b in packets:
        out += parser.parse_buffer(b) or []
    return out


def _cmd(ep: Px4Endpoint, t: float, command: int, *params: float) -> int:
    p = list(params) + [0.0] * (7 - len(params))
    raw = mavlink.MAVLink_command_long_message(1, 1, command, 0, *p).pack(CLIENT)
    ep.handle(_decode([raw])[0], t, P0, 0.0)
    acks = [m for m in _decode(ep._out) if m.get_type() == "COMMAND_ACK" and m.command == command]
    ep._out.clear()
    assert acks, f"no COMMAND_ACK for command {command}"
    return acks[-1].result


def _setpoint(ep: Px4Endpoint, t: float, thrust: float = 0.5, q=(1.0, 0.0, 0.0, 0.0)) -> None:
    raw = mavlink.MAVLink_set_attitude_target_message(int(t * 1000), 1, 1, 7, list(q), 0, 0, 0, thrust).pack(CLIENT)
    ep.handle(_decode([raw])[0], t, P0, 0.0)


def _outgoing(ep: Px4Endpoint, t: float) -> list:
    imu = SimpleNamespace(time_usec=int(t * 1e6), acc_frd=(0.0, 0.0, -9.81), gyro_frd=(0.0, 0.0, 0.0))
    att = ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pos = (P0, (0.0, 0.0, 0.0))
    return _decode(ep.outgoing(t, imu, att, pos, (38000,) * 8, 24.0))


def test_heartbeat_looks_like_px4_octorotor(ep: Px4Endpoint) -> None:
    hb = [m for m in _outgoing(ep, 0.0) if m.get_type() == "HEARTBEAT"][0]
    assert hb.autopilot == 12 and hb.type == 14
    assert hb.custom_mode == (PX4_MAIN_AUTO << 16) | (PX4_AUTO_LOITER << 24)
    assert hb.base_mode & 1 and not hb.base_mode & 128


def test_arm_takeoff_and_offboard_rules(ep: Px4Endpoint) -> None:
    nan = float("nan")
    assert _cmd(ep, 0.1, 400, 1) == 0 and ep.armed
    assert _cmd(ep, 0.2, 22, 0, 0, 0, nan, nan, nan, HOME_ALT_M + 1.5) == 0  # param7 AMSL
    assert (ep.main_mode, ep.sub_mode) == (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF)
    assert ep.control_target(P0, 0.0).p_sp_ned == pytest.approx((0.0, 0.0, -1.5), abs=1e-4)  # float32 param7
    # offboard refused without a setpoint stream
    assert _cmd(ep, 1.0, 176, 1, PX4_MAIN_OFFBOARD) == 1
    assert ep.main_mode == PX4_MAIN_AUTO
    # a stream shorter than the minimum is not enough either
    for k in range(5):
        _setpoint(ep, 1.0 + 0.05 * k)
    assert _cmd(ep, 1.2, 176, 1, PX4_MAIN_OFFBOARD) == 1
    for k in range(5, 20):
        _setpoint(ep, 1.0 + 0.05 * k)
    assert _cmd(ep, 1.95, 176, 1, PX4_MAIN_OFFBOARD) == 0
    assert ep.main_mode == PX4_MAIN_OFFBOARD
    target = ep.control_target(P0, 0.0)
    assert target.kind == "attitude" and target.setpoint.thrust_n == pytest.approx(0.5 * 147.247, rel=1e-3)
    # setpoint loss beyond COM_OF_LOSS_T falls back to hold with a STATUSTEXT
    ep.supervise(1.95 + 0.9, P0, (0, 0, 0), 0.0, on_ground=False, height_m=1.0)
    assert ep.main_mode == PX4_MAIN_OFFBOARD
    ep.supervise(1.95 + 1.1, P0, (0, 0, 0), 0.0, on_ground=False, height_m=1.0)
    assert (ep.main_mode, ep.sub_mode) == (PX4_MAIN_AUTO, PX4_AUTO_LOITER)
    assert any("lost" in text for _, _, text in ep.statustext_log)
    assert ep.control_target(P0, 0.0).kind == "position"


def test_nan_setpoint_is_ignored(ep: Px4Endpoint) -> None:
    _setpoint(ep, 0.0, thrust=float("nan"))
    assert ep.setpoint is None


def test_disarm_refused_in_air_unless_forced(ep: Px4Endpoint) -> None:
    _cmd(ep, 0.0, 400, 1)
    ep.landed = False
    assert _cmd(ep, 0.1, 400, 0) == 2 and ep.armed
    assert _cmd(ep, 0.2, 400, 0, 21196) == 0 and not ep.armed


def test_set_message_interval_changes_rates(ep: Px4Endpoint) -> None:
    clock = {"t": 10.0}

    def count(msg_type: str, seconds: float, step: float = 0.004) -> int:
        n, t0 = 0, clock["t"]
        for k in range(round(seconds / step)):
            n += sum(1 for m in _outgoing(ep, t0 + k * step) if m.get_type() == msg_type)
        clock["t"] = t0 + seconds
        return n

    assert count("HIGHRES_IMU", 1.0) == pytest.approx(50, abs=2)  # PX4 onboard default
    assert _cmd(ep, clock["t"], 511, 105, 4000) == 0
    assert count("HIGHRES_IMU", 1.0) == pytest.approx(250, abs=2)
    assert _cmd(ep, clock["t"], 511, 105, 1000) == 0  # faster than the IMU: clamped to imu_hz
    assert count("HIGHRES_IMU", 1.0) == pytest.approx(250, abs=2)
    assert _cmd(ep, clock["t"], 511, 105, -1) == 0
    assert count("HIGHRES_IMU", 0.5) == 0
    assert _cmd(ep, clock["t"], 511, 9999, 1000) == 3  # unsupported message id
    # ESC_STATUS comes as two messages (index 0 and 4) for eight ESCs, rpm intact
    esc = [m for m in _outgoing(ep, 20.0) if m.get_type() == "ESC_STATUS"]
    assert sorted(m.index for m in esc) == [0, 4] and all(list(m.rpm) == [38000] * 4 for m in esc)


def test_highres_imu_is_last_in_a_batch(ep: Px4Endpoint) -> None:
    _cmd(ep, 0.0, 511, 105, 4000)
    msgs = _outgoing(ep, 1.0)
    assert msgs[-1].get_type() == "HIGHRES_IMU" and len(msgs) > 3


def test_nan_command_params_like_mavsdk_sends(ep: Px4Endpoint) -> None:
    nan = float("nan")
    assert _cmd(ep, 0.0, 400, 1, nan, nan, nan, nan, nan, nan) == 0
    ep.landed = False
    assert _cmd(ep, 0.1, 400, 0, nan, nan, nan, nan, nan, nan) == 2 and ep.armed  # no crash, refused in air
    assert _cmd(ep, 0.2, 22, *([nan] * 7)) == 0  # NaN altitude: PX4's MIS_TAKEOFF_ALT above here
    assert ep.control_target(P0, 0.0).p_sp_ned == pytest.approx((P0[0], P0[1], P0[2] - 2.5))
    assert _cmd(ep, 0.3, 511, nan, nan) == 3
    assert _cmd(ep, 0.4, 512, 242) == 0
    assert any(m.get_type() == "HOME_POSITION" for m in _outgoing(ep, 0.5))


def test_vibration_carries_the_clipping_count(ep: Px4Endpoint) -> None:
    """VIBRATION at PX4's onboard default 0.5 Hz, clipping_0 = the accelerometer's count."""
    imu = SimpleNamespace(time_usec=0, acc_frd=(0.0, 0.0, -9.81), gyro_frd=(0.0, 0.0, 0.0))
    att = ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    seen = []
    for k in range(1000):  # 4 s at 250 Hz
        t = k * 0.004
        msgs = _decode(ep.outgoing(t, imu, att, (P0, (0.0, 0.0, 0.0)), (38000,) * 8, 24.0, accel_clipping=k // 100))
        seen += [(t, m.clipping_0) for m in msgs if m.get_type() == "VIBRATION"]
    assert len(seen) == 2
    assert all(c == int(round(t / 0.004)) // 100 for t, c in seen)
