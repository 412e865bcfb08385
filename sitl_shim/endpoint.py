"""PX4-like flight-controller behaviour over MAVLink: modes, commands, streams, offboard rules.

No sockets here: :class:`Px4Endpoint` consumes decoded messages with the sim time and
produces packed MAVLink bytes; the runner moves them. It decides what the simulated FC
controls each inner-loop tick (:meth:`control_target`).

Behaviour modelled on PX4 (see ../shared/REFERENCE-mavlink.md):
- HEARTBEAT as autopilot PX4 (12), custom_mode main<<16 | sub<<24, base_mode flags.
- Default stream rates of PX4's "onboard" link; MAV_CMD_SET_MESSAGE_INTERVAL (511)
  changes them (rates above the IMU rate are clamped to it); MAV_CMD_REQUEST_MESSAGE (512).
- MAV_CMD_COMPONENT_ARM_DISARM (400), MAV_CMD_NAV_TAKEOFF (22, param7 taken as altitude
  above home; PX4 takes AMSL), MAV_CMD_DO_SET_MODE (176), each answered by COMMAND_ACK.
- OFFBOARD is refused until SET_ATTITUDE_TARGET has streamed for ``OFFBOARD_MIN_STREAM_S``
  with no gap above 0.5 s; in OFFBOARD, no setpoint for ``setpoint_loss_timeout_s``
  (COM_OF_LOSS_T) falls back to AUTO.LOITER (hold) with a STATUSTEXT.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion import mavlink_ext  # noqa: F401  (registers ESC_INFO / ESC_STATUS)
from companion.codec import (
    PX4_AUTO_LAND,
    PX4_AUTO_LOITER,
    PX4_AUTO_TAKEOFF,
    PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD,
    fast_pack,
    fast_unpack,
    frame_msg_id,
    pack,
    px4_custom_mode,
    px4_mode_name,
)
from companion.config import SimOptions, Vehicle
from companion.mavlink_ext import MAVLink_esc_info_message, MAVLink_esc_status_message
from companion.rotations import q_normalize, q_to_euler
from companion.vehicle import thrust_curve
from pymavlink.dialects.v20 import common as mavlink

_SAT = mavlink.MAVLink_set_attitude_target_message
OFFBOARD_MIN_STREAM_S = 0.5
OFFBOARD_MAX_GAP_S = 0.5
MIS_TAKEOFF_ALT_M = 2.5  # PX4 default MIS_TAKEOFF_ALT, used when NAV_TAKEOFF's altitude is NaN
# SYS_STATUS sensors: 3D gyro, accel, mag, abs pressure, AHRS, pre-arm check passed
SYS_STATUS_SENSORS = 0x1 | 0x2 | 0x4 | 0x8 | (1 << 21) | (1 << 28)

# MAVLink constants used here (values from common.xml)
MAV_AUTOPILOT_PX4 = 12
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_MODE_FLAG_AUTO, MAV_MODE_FLAG_GUIDED = 1, 4, 8
MAV_MODE_FLAG_STABILIZE, MAV_MODE_FLAG_SAFETY_ARMED = 16, 128
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 1, 2, 3, 4
MAV_VTOL_STATE_MC = 3
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_IGNORE_THRUST, ATT_IGNORE_ATTITUDE = 64, 128

MSG_HEARTBEAT = 0
MSG_SET_ATTITUDE_TARGET = 82
MSG_SYS_STATUS = 1
MSG_ATTITUDE = 30
MSG_ATTITUDE_QUATERNION = 31
MSG_LOCAL_POSITION_NED = 32
MSG_HIGHRES_IMU = 105
MSG_AUTOPILOT_VERSION = 148
MSG_VIBRATION = 241
MSG_HOME_POSITION = 242
MSG_EXTENDED_SYS_STATE = 245
MSG_ESC_INFO = 290
MSG_ESC_STATUS = 291

# PX4 "onboard" link defaults (Hz); HEARTBEAT fixed at 1 Hz
DEFAULT_RATES_HZ = {
    MSG_HIGHRES_IMU: 50.0,
    MSG_ATTITUDE: 100.0,
    MSG_ATTITUDE_QUATERNION: 50.0,
    MSG_LOCAL_POSITION_NED: 30.0,
    MSG_ESC_STATUS: 10.0,
    MSG_ESC_INFO: 1.0,
    MSG_SYS_STATUS: 5.0,
    MSG_EXTENDED_SYS_STATE: 5.0,
    MSG_VIBRATION: 0.5,
}


@dataclass
class Setpoint:
    q_ned_frd: tuple[float, float, float, float] | None
    rates_frd: tuple[float, float, float] | None
    yaw_rate_ff: float
    thrust_n: float
    t_s: float
    tag_ms: int


@dataclass(frozen=True)
class ControlTarget:
    """What the FC's controllers do this tick."""

    kind: str  # "off" (disarmed), "idle" (armed on ground), "position", "attitude"
    p_sp_ned: tuple[float, float, float] | None = None
    yaw_sp: float = 0.0
    setpoint: Setpoint | None = None


@dataclass
class _Stream:
    interval_s: float
    next_t: float = 0.0


@dataclass
class Px4Endpoint:
    vehicle: Vehicle
    sim: SimOptions
    system_id: int = 1
    component_id: int = 1
    armed: bool = False
    main_mode: int = PX4_MAIN_AUTO
    sub_mode: int = PX4_AUTO_LOITER
    landed: bool = True
    statustext_log: list[tuple[float, int, str]] = field(default_factory=list)
    client_seen: bool = False

    def __post_init__(self) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        self._curve = thrust_curve(self.vehicle)
        self.max_rate_hz = float(self.sim.imu_hz)
        self._streams = {mid: _Stream(1.0 / min(hz, self.max_rate_hz)) for mid, hz in DEFAULT_RATES_HZ.items()}
        self._hb = _Stream(1.0)
        self.setpoint: Setpoint | None = None
        self._stream_start_t: float | None = None
        self._hold_p: tuple[float, float, float] | None = None
        self._hold_yaw = 0.0
        self._home: tuple[float, float, float] | None = None
        self._takeoff_alt = 0.0
        self._out: list[bytes] = []
        self._once: list[int] = []
        self.last_tag_ms = -1
        self.esc_counter = 0

    # ------------------------------------------------------------------ state
    @property
    def mode_name(self) -> str:
        return px4_mode_name(self.main_mode, self.sub_mode)

    @property
    def custom_mode(self) -> int:
        return px4_custom_mode(self.main_mode, self.sub_mode)

    def _set_mode(self, main: int, sub: int, t_s: float, p_ned, yaw: float) -> None:
        if (main, sub) == (PX4_MAIN_AUTO, PX4_AUTO_LOITER):
            self._hold_p = (p_ned[0], p_ned[1], p_ned[2])
            self._hold_yaw = yaw
        self.main_mode, self.sub_mode = main, sub

    def statustext(self, t_s: float, severity: int, text: str) -> None:
        self.statustext_log.append((t_s, severity, text))
        self._out.append(pack(self.mav, self.mav.statustext_encode(severity, text[:50].encode())))

    # ------------------------------------------------------------------ input
    def handle(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """Process one decoded message from a client at sim time ``t_s``."""
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        self.client_seen = True
        if mtype == "SET_ATTITUDE_TARGET":
            if msg.target_system in (0, self.system_id):
                self._on_setpoint(msg, t_s)
        elif mtype == "COMMAND_LONG":
            if msg.target_system in (0, self.system_id) and msg.target_component in (0, self.component_id):
                self._on_command(msg, t_s, p_ned, yaw)
        elif mtype == "TIMESYNC":
            if msg.tc1 == 0:
                self._out.append(pack(self.mav, self.mav.timesync_encode(int(t_s * 1e9), msg.ts1)))
        elif mtype == "STATUSTEXT":
            self.statustext_log.append((t_s, msg.severity, f"[{msg.get_srcComponent()}] {msg.text}"))

    def _on_setpoint(self, msg, t_s: float) -> None:
        self.attitude_target(t_s, msg.time_boot_ms, msg.type_mask, tuple(msg.q),
                             (msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate), msg.thrust)

    def handle_frame(self, frame: bytes, t_s: float) -> bool:
        """Fast path for SET_ATTITUDE_TARGET (once per IMU sample in lockstep): True if ``frame``
        was one (for us) and has been handled; False to hand it to pymavlink."""
        if frame_msg_id(frame) != MSG_SET_ATTITUDE_TARGET:
            return False
        v = fast_unpack(frame, _SAT.unpacker, _SAT.crc_extra)
        if v is None:
            return False
        # wire order: time_boot_ms, q[4], roll, pitch, yaw rate, thrust, target_system, target_component, type_mask
        self.client_seen = True
        if v[9] in (0, self.system_id):
            self.attitude_target(t_s, v[0], v[11], (v[1], v[2], v[3], v[4]), (v[5], v[6], v[7]), v[8])
        return True

    def attitude_target(self, t_s: float, time_boot_ms: int, type_mask: int, q_wxyz, rates_frd, thrust: float) -> None:
        """A SET_ATTITUDE_TARGET addressed to us, as PX4 interprets it."""
        tm = type_mask
        if not all(math.isfinite(v) for v in (*q_wxyz, *rates_frd, thrust)):
            self.statustext(t_s, 4, "SET_ATTITUDE_TARGET with NaN ignored")
            return
        q = None
        if not tm & ATT_IGNORE_ATTITUDE:
            try:
                q = q_normalize(q_wxyz)
            except ValueError:
                return
        rates = None
        if q is None:
            rates = (0.0 if tm & ATT_IGNORE_ROLL_RATE else rates_frd[0],
                     0.0 if tm & ATT_IGNORE_PITCH_RATE else rates_frd[1],
                     0.0 if tm & ATT_IGNORE_YAW_RATE else rates_frd[2])
        yaw_ff = 0.0 if (tm & ATT_IGNORE_YAW_RATE or q is None) else rates_frd[2]
        prev = self.setpoint
        thrust_n = prev.thrust_n if (tm & ATT_IGNORE_THRUST and prev) else self._curve.thrust_n(thrust)
        if prev is None or t_s - prev.t_s > OFFBOARD_MAX_GAP_S:
            self._stream_start_t = t_s
        self.setpoint = Setpoint(q, rates, yaw_ff, thrust_n, t_s, time_boot_ms)
        self.last_tag_ms = time_boot_ms

    def _ack(self, cmd: int, result: int) -> None:
        self._out.append(pack(self.mav, self.mav.command_ack_encode(cmd, result, 0, 0, 0, 0)))

    def _stream_ok(self, t_s: float) -> bool:
        sp = self.setpoint
        return (sp is not None and self._stream_start_t is not None and t_s - sp.t_s <= OFFBOARD_MAX_GAP_S
                and t_s - self._stream_start_t >= OFFBOARD_MIN_STREAM_S)

    def _on_command(self, msg, t_s: float, p_ned, yaw: float) -> None:
        cmd = msg.command
        if cmd == 400:  # ARM_DISARM
            if msg.param1 >= 0.5:
                if not self.armed:
                    self.armed = True
                    self._home = (p_ned[0], p_ned[1], p_ned[2])
                    self._once.append(MSG_HOME_POSITION)
                    self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                    self.statustext(t_s, 6, "Armed by external command")
                self._ack(cmd, MAV_RESULT_ACCEPTED)
            else:
                if self.landed or _int(msg.param2) == 21196:
                    self.armed = False
                    self._ack(cmd, MAV_RESULT_ACCEPTED)
                else:
                    self._ack(cmd, MAV_RESULT_DENIED)
        elif cmd == 22:  # NAV_TAKEOFF
            alt = msg.param7 if math.isfinite(msg.param7) else MIS_TAKEOFF_ALT_M  # NaN: PX4 uses its parameter
            if not self.armed or alt <= 0.0:
                self._ack(cmd, MAV_RESULT_DENIED)
                return
            home = self._home or (p_ned[0], p_ned[1], p_ned[2])
            self._takeoff_alt = alt
            self._hold_p = (home[0], home[1], home[2] - alt)
            self._hold_yaw = yaw
            self.main_mode, self.sub_mode = PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF
            self._ack(cmd, MAV_RESULT_ACCEPTED)
            self.statustext(t_s, 6, f"Takeoff to {alt:.1f} m")
        elif cmd == 176:  # DO_SET_MODE
            main, sub = _int(msg.param2), _int(msg.param3)
            if not _int(msg.param1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            elif main == PX4_MAIN_OFFBOARD:
                if self._stream_ok(t_s):
                    self._set_mode(main, 0, t_s, p_ned, yaw)
                    self._ack(cmd, MAV_RESULT_ACCEPTED)
                else:
                    self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                    self.statustext(t_s, 4, "Offboard refused: no setpoint stream")
            elif main == PX4_MAIN_AUTO and sub in (PX4_AUTO_LOITER, PX4_AUTO_LAND):
                self._set_mode(main, sub, t_s, p_ned, yaw)
                self._ack(cmd, MAV_RESULT_ACCEPTED)
            else:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
        elif cmd == 511:  # SET_MESSAGE_INTERVAL
            mid, interval_us = _int(msg.param1, -1), msg.param2
            if mid not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
                return
            if interval_us == 0:
                self._streams[mid] = _Stream(1.0 / min(DEFAULT_RATES_HZ[mid], self.max_rate_hz), t_s)
            elif interval_us < 0:
                self._streams[mid] = _Stream(math.inf, math.inf)
            else:
                self._streams[mid] = _Stream(max(interval_us * 1e-6, 1.0 / self.max_rate_hz), t_s)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        elif cmd == 512:  # REQUEST_MESSAGE
            mid = _int(msg.param1, -1)
            if mid in DEFAULT_RATES_HZ or mid in (MSG_AUTOPILOT_VERSION, MSG_HEARTBEAT, MSG_HOME_POSITION):
                self._once.append(mid)
                self._ack(cmd, MAV_RESULT_ACCEPTED)
            else:
                self._ack(cmd, MAV_RESULT_UNSUPPORTED)
        elif cmd == 520:  # REQUEST_AUTOPILOT_CAPABILITIES
            self._once.append(MSG_AUTOPILOT_VERSION)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    # ------------------------------------------------------------------ supervision
    def supervise(self, t_s: float, p_ned, v_ned, yaw: float, on_ground: bool) -> None:
        """Mode transitions that the FC makes by itself (called each IMU period)."""
        if self.armed and self.main_mode == PX4_MAIN_OFFBOARD:
            sp = self.setpoint
            if sp is None or t_s - sp.t_s > self.sim.setpoint_loss_timeout_s:
                self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                self.statustext(t_s, 3, "Offboard setpoints lost: failsafe HOLD")
        if self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_TAKEOFF and self._hold_p is not None:
            if abs(p_ned[2] - self._hold_p[2]) < 0.1 and abs(v_ned[2]) < 0.3:
                self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, self._hold_p, self._hold_yaw)
                self.statustext(t_s, 6, "Takeoff complete, holding")
        was_landed = self.landed
        self.landed = (not self.armed) or (on_ground and self.sub_mode != PX4_AUTO_TAKEOFF
                                           and self.main_mode == PX4_MAIN_AUTO)
        if self.armed and self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_LAND and on_ground:
            self.armed = False
            self.landed = True
            self.statustext(t_s, 6, "Landing detected, disarmed")
        if not self.armed:
            self.landed = True
        elif was_landed and not on_ground:
            self.landed = False

    def control_target(self, p_ned, yaw: float) -> ControlTarget:
        if not self.armed:
            return ControlTarget("off")
        if self.main_mode == PX4_MAIN_OFFBOARD and self.setpoint is not None:
            return ControlTarget("attitude", setpoint=self.setpoint)
        if self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_TAKEOFF and self._hold_p is not None:
            return ControlTarget("position", p_sp_ned=self._hold_p, yaw_sp=self._hold_yaw)
        if self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_LAND:
            return ControlTarget("position", p_sp_ned=(p_ned[0], p_ned[1], p_ned[2] + 0.6), yaw_sp=yaw)
        if self.landed:
            return ControlTarget("idle")
        hold = self._hold_p or (p_ned[0], p_ned[1], p_ned[2])
        return ControlTarget("position", p_sp_ned=hold, yaw_sp=self._hold_yaw)

    # ------------------------------------------------------------------ output
    def _due(self, stream: _Stream, t_s: float) -> bool:
        if t_s + 1e-9 >= stream.next_t:
            stream.next_t = max(stream.next_t + stream.interval_s, t_s + 0.5 * stream.interval_s)
            return True
        return False

    def heartbeat_bytes(self) -> bytes:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | MAV_MODE_FLAG_STABILIZE
        if self.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        if self.main_mode in (PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD):
            base |= MAV_MODE_FLAG_GUIDED | (MAV_MODE_FLAG_AUTO if self.main_mode == PX4_MAIN_AUTO else 0)
        status = MAV_STATE_ACTIVE if self.armed else MAV_STATE_STANDBY
        return pack(self.mav, self.mav.heartbeat_encode(self.vehicle.mav_type, MAV_AUTOPILOT_PX4, base,
                                                        self.custom_mode, status, 3))

    def outgoing(self, t_s: float, imu, att, pos, esc_rpm, battery_v: float, accel_clipping: int = 0) -> list[bytes]:
        """Packed messages due at sim time ``t_s``: queued replies first, HIGHRES_IMU last.

        ``imu`` is an ImuSample, ``att`` (q_ned_frd, omega_frd), ``pos`` (p_ned, v_ned),
        ``esc_rpm`` a tuple of ints, ``accel_clipping`` the accelerometer's cumulative clipping count
        (summed over its axes, as PX4 fills VIBRATION.clipping_0).
        """
        mav = self.mav
        out, self._out = self._out, []
        t_ms = int(round(t_s * 1000.0))
        t_us = imu.time_usec
        once, self._once = set(self._once), []
        st = self._streams
        q, w = att
        p_ned_now = pos[0]
        if self._due(self._hb, t_s) or MSG_HEARTBEAT in once:
            out.append(self.heartbeat_bytes())
        if MSG_AUTOPILOT_VERSION in once:
            out.append(pack(mav, mav.autopilot_version_encode(
                0b1110_1100_1111, 0x010F0000, 0x010F0000, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8,
                0x26AC, 0x0011, 0x5348494D, list(b"bumpfly-sitl-shim\0\0")[:18])))
        if MSG_HOME_POSITION in once:
            h = self._home or (p_ned_now[0], p_ned_now[1], p_ned_now[2])
            # no global position source: lat/lon/alt zero, local home position in NED
            out.append(pack(mav, mav.home_position_encode(0, 0, 0, h[0], h[1], h[2], [1.0, 0.0, 0.0, 0.0],
                                                          0.0, 0.0, 0.0, t_us)))
        if self._due(st[MSG_SYS_STATUS], t_s) or MSG_SYS_STATUS in once:
            sensors = SYS_STATUS_SENSORS
            out.append(pack(mav, mav.sys_status_encode(sensors, sensors, sensors, 200, int(battery_v * 1000), -1,
                                                       -1, 0, 0, 0, 0, 0, 0)))
        if self._due(st[MSG_EXTENDED_SYS_STATE], t_s) or MSG_EXTENDED_SYS_STATE in once:
            if self.landed:
                ls = MAV_LANDED_STATE_ON_GROUND
            elif self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_TAKEOFF:
                ls = MAV_LANDED_STATE_TAKEOFF
            elif self.main_mode == PX4_MAIN_AUTO and self.sub_mode == PX4_AUTO_LAND:
                ls = MAV_LANDED_STATE_LANDING
            else:
                ls = MAV_LANDED_STATE_IN_AIR
            out.append(pack(mav, mav.extended_sys_state_encode(MAV_VTOL_STATE_MC, ls)))
        if self._due(st[MSG_ATTITUDE], t_s) or MSG_ATTITUDE in once:
            r, p, y = q_to_euler(q)
            out.append(fast_pack(mav, mavlink.MAVLink_attitude_message, t_ms, r, p, y, w[0], w[1], w[2]))
        if self._due(st[MSG_ATTITUDE_QUATERNION], t_s) or MSG_ATTITUDE_QUATERNION in once:
            out.append(fast_pack(mav, mavlink.MAVLink_attitude_quaternion_message, t_ms, q[0], q[1], q[2], q[3],
                                  w[0], w[1], w[2], 0.0, 0.0, 0.0, 0.0))
        if self._due(st[MSG_LOCAL_POSITION_NED], t_s) or MSG_LOCAL_POSITION_NED in once:
            p, v = pos
            out.append(fast_pack(mav, mavlink.MAVLink_local_position_ned_message, t_ms, p[0], p[1], p[2],
                                  v[0], v[1], v[2]))
        n = len(esc_rpm)
        if self._due(st[MSG_ESC_STATUS], t_s) or MSG_ESC_STATUS in once:
            self.esc_counter = (self.esc_counter + 1) & 0xFFFF
            for i0 in range(0, n, 4):
                rpm = list(esc_rpm[i0:i0 + 4]) + [0] * max(0, i0 + 4 - n)
                volt = [battery_v if i0 + k < n else 0.0 for k in range(4)]
                cur = [0.0] * 4
                out.append(fast_pack(mav, MAVLink_esc_status_message, t_us, *rpm, *volt, *cur, i0))
        if self._due(st[MSG_ESC_INFO], t_s) or MSG_ESC_INFO in once:
            for i0 in range(0, n, 4):
                online = sum(1 << k for k in range(4) if i0 + k < n)
                out.append(pack(mav, MAVLink_esc_info_message(i0, t_us, self.esc_counter, n, 1, online, [0] * 4,
                                                              [0] * 4, [3500] * 4)))
        if self._due(st[MSG_VIBRATION], t_s) or MSG_VIBRATION in once:
            # vibration levels are not modelled (0); one accelerometer
            out.append(pack(mav, mav.vibration_encode(t_us, 0.0, 0.0, 0.0, int(accel_clipping), 0, 0)))
        if self._due(st[MSG_HIGHRES_IMU], t_s) or MSG_HIGHRES_IMU in once:
            a, g = imu.acc_frd, imu.gyro_frd
            out.append(fast_pack(mav, mavlink.MAVLink_highres_imu_message, t_us, a[0], a[1], a[2], g[0], g[1], g[2],
                                 0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 25.0, 0b111111, 0))
        return out

    def highres_imu_due_next(self, t_s: float) -> bool:
        """True when the next call to :meth:`outgoing` at ``t_s`` will include HIGHRES_IMU."""
        return t_s + 1e-9 >= self._streams[MSG_HIGHRES_IMU].next_t


def _int(x: float, default: int = 0) -> int:
    """COMMAND_LONG parameter as int; NaN (MAVSDK fills unused parameters with it) gives ``default``."""
    return int(x) if math.isfinite(x) else default
