"""What the simulated FC sends (:class:`sitl_shim.fc.endpoint.Px4Endpoint`'s :meth:`outgoing`): the
streams at their rates, the messages requested once, HIGHRES_IMU last."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_shim.fc import wire  # first: it sets MAVLINK20 before pymavlink is imported
from sitl_shim.fc.px4_defs import (
    ESC_10HZ_MIN_INTERVAL_S, ESC_MSGS, MAV_AUTOPILOT_PX4, MAV_MODE_FLAG_AUTO, MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED, MAV_MODE_FLAG_SAFETY_ARMED, MAV_MODE_FLAG_STABILIZE, MAV_STATE_ACTIVE, MAV_STATE_STANDBY,
    MAV_VTOL_STATE_MC, MSG_ATTITUDE, MSG_ATTITUDE_QUATERNION, MSG_AUTOPILOT_VERSION, MSG_ESC_INFO, MSG_ESC_STATUS,
    MSG_ESTIMATOR_STATUS, MSG_EXTENDED_SYS_STATE, MSG_GLOBAL_POSITION_INT, MSG_HEARTBEAT, MSG_HIGHRES_IMU,
    MSG_HOME_POSITION, MSG_LOCAL_POSITION_NED, MSG_SYS_STATUS, MSG_TIMESYNC, MSG_VIBRATION, PX4_MAIN_AUTO,
    PX4_MAIN_OFFBOARD, SYS_STATUS_PREARM, SYS_STATUS_SENSORS,
)
from sitl_shim.physics.shim_math import euler_zyx, heading


@dataclass
class _Stream:
    interval_s: float
    next_t: float = 0.0


class Telemetry:
    """Px4Endpoint's output: the streams due at a sim time, packed (a mixin: the state is the endpoint's)."""

    def _clamp_interval(self, mid: int, interval_s: float) -> float:
        interval_s = max(interval_s, 1.0 / self.max_rate_hz)
        if mid in ESC_MSGS:
            if self.sim.esc_telemetry == "off":
                return math.inf
            if self.sim.esc_telemetry == "10hz":
                interval_s = max(interval_s, ESC_10HZ_MIN_INTERVAL_S)
        return interval_s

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
        return self.link.pack(self.mav.heartbeat_encode(self.vehicle.mav_type, MAV_AUTOPILOT_PX4, base,
                                                        self.custom_mode, status, 3))

    def outgoing(self, t_s: float, imu, att, pos, esc_rpm, battery_v: float, accel_clipping: int = 0) -> list[bytes]:
        """Packed messages due at sim time ``t_s``: queued replies first, HIGHRES_IMU last.

        ``imu`` is an ImuSample, ``att`` (q_ned_frd, omega_frd), ``pos`` (p_ned, v_ned) in the
        simulator's frame (reported in the FC's), ``esc_rpm`` a tuple of ints, ``accel_clipping``
        the accelerometer's cumulative clipping count (summed over its axes, as PX4 fills
        VIBRATION.clipping_0).
        """
        out, self._out = self._out, []
        t_ms = int(round(t_s * 1000.0))
        t_us = imu.time_usec
        once = set(self._once) if self._once else ()
        self._once = []
        self._out_status(out, t_s, t_us, once, battery_v)
        self._out_state(out, t_s, t_ms, once, att, pos)
        self._out_esc(out, t_s, t_us, once, esc_rpm, battery_v)
        st = self._streams
        due = self._due
        if due(st[MSG_VIBRATION], t_s) or MSG_VIBRATION in once:
            # vibration levels are not modelled (0); one accelerometer
            out.append(self.link.pack(self.mav.vibration_encode(t_us, 0.0, 0.0, 0.0, int(accel_clipping), 0, 0)))
        if due(st[MSG_HIGHRES_IMU], t_s) or MSG_HIGHRES_IMU in once:
            a, g = imu.acc_frd, imu.gyro_frd
            out.append(self.link.fast(wire.HIGHRES_IMU, t_us, a[0], a[1], a[2], g[0], g[1], g[2],
                                      0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 25.0, 0b111111, 0))
        return out

    def _out_status(self, out: list[bytes], t_s: float, t_us: int, once, battery_v: float) -> None:
        """outgoing(): HEARTBEAT, TIMESYNC, AUTOPILOT_VERSION, HOME_POSITION, SYS_STATUS,
        ESTIMATOR_STATUS, EXTENDED_SYS_STATE, those due."""
        mav, link = self.mav, self.link
        fast = link.fast
        st = self._streams
        due = self._due
        if due(self._hb, t_s) or MSG_HEARTBEAT in once:
            out.append(self.heartbeat_bytes())
        if due(st[MSG_TIMESYNC], t_s) or MSG_TIMESYNC in once:
            # the FC's own request (tc1 = 0, ts1 = its time in ns): mavlink_timesync.cpp
            out.append(fast(wire.TIMESYNC, 0, int(t_s * 1e9)))
        if MSG_AUTOPILOT_VERSION in once:
            out.append(link.pack(mav.autopilot_version_encode(
                0b1110_1100_1111, 0x010F0000, 0x010F0000, 0, 0, b"\0" * 8, b"\0" * 8, b"\0" * 8,
                0x26AC, 0x0011, 0x5348494D, list(b"bumpfly-sitl-shim\0\0")[:18])))
        home = self.home
        if (due(st[MSG_HOME_POSITION], t_s) or MSG_HOME_POSITION in once) and home is not None:
            hp = home.p_fc_ned
            out.append(link.pack(mav.home_position_encode(
                int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)), int(round(home.alt_amsl_m * 1000)),
                hp[0], hp[1], hp[2], [math.cos(0.5 * home.yaw), 0.0, 0.0, math.sin(0.5 * home.yaw)],
                0.0, 0.0, 0.0, t_us)))
        if due(st[MSG_SYS_STATUS], t_s) or MSG_SYS_STATUS in once:
            health = SYS_STATUS_SENSORS if self.estimator_ready else SYS_STATUS_SENSORS & ~SYS_STATUS_PREARM
            out.append(link.pack(mav.sys_status_encode(SYS_STATUS_SENSORS, SYS_STATUS_SENSORS, health, 200,
                                                       int(battery_v * 1000), -1, -1, 0, 0, 0, 0, 0, 0)))
        if due(st[MSG_ESTIMATOR_STATUS], t_s) or MSG_ESTIMATOR_STATUS in once:
            out.append(fast(wire.ESTIMATOR_STATUS, t_us, 0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.05, 0.05,
                            self.estimator_flags))
        if due(st[MSG_EXTENDED_SYS_STATE], t_s) or MSG_EXTENDED_SYS_STATE in once:
            out.append(link.pack(mav.extended_sys_state_encode(MAV_VTOL_STATE_MC, self.landed_state())))

    def _out_state(self, out: list[bytes], t_s: float, t_ms: int, once, att, pos) -> None:
        """outgoing(): ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, those due."""
        fast = self.link.fast
        st = self._streams
        due = self._due
        q, w = att
        if due(st[MSG_ATTITUDE], t_s) or MSG_ATTITUDE in once:
            r, p, y = euler_zyx(q)
            out.append(fast(wire.ATTITUDE, t_ms, r, p, y, w[0], w[1], w[2]))
        if due(st[MSG_ATTITUDE_QUATERNION], t_s) or MSG_ATTITUDE_QUATERNION in once:
            out.append(fast(wire.ATTITUDE_QUATERNION, t_ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                            0.0, 0.0, 0.0, 0.0))
        lpn = due(st[MSG_LOCAL_POSITION_NED], t_s) or MSG_LOCAL_POSITION_NED in once
        gpi = (due(st[MSG_GLOBAL_POSITION_INT], t_s) or MSG_GLOBAL_POSITION_INT in once) and self.estimator_ready
        if lpn or gpi:
            v = pos[1]
            p = self.to_fc(pos[0], t_s)
            if lpn:
                out.append(fast(wire.LOCAL_POSITION_NED, t_ms, p[0], p[1], p[2], v[0], v[1], v[2]))
            if gpi:
                home = self.home
                lat, lon, alt = self.global_of(p)
                rel = alt - home.alt_amsl_m if home is not None else 0.0
                hdg = int(round(math.degrees(heading(q)) * 100.0)) % 36000
                out.append(fast(wire.GLOBAL_POSITION_INT, t_ms, int(round(lat * 1e7)), int(round(lon * 1e7)),
                                int(round(alt * 1000.0)), int(round(rel * 1000.0)), _cm_s(v[0]), _cm_s(v[1]),
                                _cm_s(v[2]), hdg))

    def _out_esc(self, out: list[bytes], t_s: float, t_us: int, once, esc_rpm, battery_v: float) -> None:
        """outgoing(): ESC_STATUS and ESC_INFO (one message per four ESCs), those due."""
        fast = self.link.fast
        st = self._streams
        due = self._due
        n = len(esc_rpm)
        if due(st[MSG_ESC_STATUS], t_s) or MSG_ESC_STATUS in once:
            self.esc_counter = (self.esc_counter + 1) & 0xFFFF
            for i0 in range(0, n, 4):
                rpm = list(esc_rpm[i0:i0 + 4]) + [0] * max(0, i0 + 4 - n)
                volt = [battery_v if i0 + k < n else 0.0 for k in range(4)]
                out.append(fast(wire.ESC_STATUS, t_us, *rpm, *volt, 0.0, 0.0, 0.0, 0.0, i0))
        if due(st[MSG_ESC_INFO], t_s) or MSG_ESC_INFO in once:
            for i0 in range(0, n, 4):
                online = sum(1 << k for k in range(4) if i0 + k < n)
                # time_usec, error_count[4], counter, failure_flags[4], temperature[4] (cdegC), index,
                # count, connection_type (ESC_CONNECTION_TYPE: 5 DSHOT for "full", 1 SERIAL for "10hz"), info
                out.append(fast(wire.ESC_INFO, t_us, 0, 0, 0, 0, self.esc_counter, 0, 0, 0, 0,
                                3500, 3500, 3500, 3500, i0, n, self._esc_connection, online))

    def highres_imu_due_next(self, t_s: float) -> bool:
        """True when the next call to :meth:`outgoing` at ``t_s`` will include HIGHRES_IMU."""
        return t_s + 1e-9 >= self._streams[MSG_HIGHRES_IMU].next_t


def _cm_s(v: float) -> int:
    """m/s to GLOBAL_POSITION_INT's int16 cm/s, saturated."""
    return max(-32767, min(32767, int(round(v * 100.0))))
