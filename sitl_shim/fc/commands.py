"""The simulated FC's commands (COMMAND_LONG), as PX4 answers them (:mod:`sitl_shim.fc.endpoint`)."""

from __future__ import annotations

import math

from sitl_shim.fc.px4_defs import (
    DEFAULT_RATES_HZ, ESC_MSGS, MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE, MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, MAV_CMD_REQUEST_MESSAGE, MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MAV_RESULT_ACCEPTED, MAV_RESULT_DENIED, MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED, MAV_SEVERITY_CRITICAL, MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING, MIS_TAKEOFF_ALT_M,
    MSG_AUTOPILOT_VERSION, MSG_HEARTBEAT, MSG_HOME_POSITION, OFFBOARD_MAX_GAP_S, OFFBOARD_MIN_STREAM_S, PX4_AUTO_LAND,
    PX4_AUTO_LOITER, PX4_AUTO_TAKEOFF, PX4_MAIN_AUTO, PX4_MAIN_OFFBOARD,
)
from sitl_shim.fc.streams import _Stream


class CommandHandling:
    """Px4Endpoint's COMMAND_LONG handling: arming, take-off, landing, modes, message rates and
    requests (a mixin: the state is the endpoint's)."""

    def _ack(self, cmd: int, result: int) -> None:
        self._out.append(self.link.pack(self.mav.command_ack_encode(cmd, result, 0, 0, 0, 0)))

    def _stream_ok(self, t_s: float) -> bool:
        sp = self.setpoint
        return (sp is not None and self._stream_start_t is not None and t_s - sp.t_s <= OFFBOARD_MAX_GAP_S
                and t_s - self._stream_start_t >= OFFBOARD_MIN_STREAM_S)

    def _on_command(self, msg, t_s: float, p_ned, yaw: float) -> None:
        cmd = msg.command
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            self._on_arm(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_NAV_TAKEOFF:
            self._on_takeoff(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_NAV_LAND:
            if not self.estimator_ready:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LAND, t_s, p_ned, yaw)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        elif cmd == MAV_CMD_DO_SET_MODE:
            self._on_set_mode(msg, t_s, p_ned, yaw)
        elif cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            self._on_message_interval(msg, t_s)
        elif cmd == MAV_CMD_REQUEST_MESSAGE:
            self._on_request_message(msg)
        elif cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._once.append(MSG_AUTOPILOT_VERSION)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_set_mode(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """MAV_CMD_DO_SET_MODE: OFFBOARD (with a setpoint stream), AUTO.LOITER and AUTO.LAND."""
        cmd = msg.command
        main, sub = _int(msg.param2), _int(msg.param3)
        if not _int(msg.param1) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
        elif main == PX4_MAIN_OFFBOARD:
            if self._stream_ok(t_s):
                self._set_mode(main, 0, t_s, p_ned, yaw)
                self._ack(cmd, MAV_RESULT_ACCEPTED)
            else:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                self.statustext(t_s, MAV_SEVERITY_WARNING, "Offboard refused: no setpoint stream")
        elif main == PX4_MAIN_AUTO and sub in (PX4_AUTO_LOITER, PX4_AUTO_LAND):
            if sub == PX4_AUTO_LAND and not self.estimator_ready:
                self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                return
            self._set_mode(main, sub, t_s, p_ned, yaw)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_message_interval(self, msg, t_s: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL: 0 the default rate, negative off, else the interval in us."""
        cmd = msg.command
        mid, interval_us = _int(msg.param1, -1), msg.param2
        if mid not in DEFAULT_RATES_HZ or not math.isfinite(interval_us):
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)
            return
        if self.sim.stream_requests != "honour":  # the onboard defaults stay whatever is asked
            self._ack(cmd, MAV_RESULT_DENIED if self.sim.stream_requests == "deny" else MAV_RESULT_ACCEPTED)
            return
        if interval_us == 0:
            self._streams[mid] = _Stream(self._clamp_interval(mid, 1.0 / DEFAULT_RATES_HZ[mid]), t_s)
        elif interval_us < 0:
            self._streams[mid] = _Stream(math.inf, math.inf)
        else:
            self._streams[mid] = _Stream(self._clamp_interval(mid, interval_us * 1e-6), t_s)
        self._ack(cmd, MAV_RESULT_ACCEPTED)  # also for ESC telemetry that never comes (PX4 SIH)

    def _on_request_message(self, msg) -> None:
        """MAV_CMD_REQUEST_MESSAGE: the message goes out once with the next outgoing()."""
        cmd = msg.command
        mid = _int(msg.param1, -1)
        if mid == MSG_HOME_POSITION and self.home is None:
            self._ack(cmd, MAV_RESULT_DENIED)  # mavlink_receiver.cpp: the stream sent nothing
        elif mid in ESC_MSGS and self.sim.esc_telemetry == "off":
            self._ack(cmd, MAV_RESULT_DENIED)
        elif mid in DEFAULT_RATES_HZ or mid in (MSG_AUTOPILOT_VERSION, MSG_HEARTBEAT):
            self._once.append(mid)
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_UNSUPPORTED)

    def _on_arm(self, msg, t_s: float, p_ned, yaw: float) -> None:
        cmd = msg.command
        if msg.param1 >= 0.5:
            if not self.armed:
                if not self.estimator_ready:
                    # HealthAndArmingChecks/checks/estimatorCheck.cpp; commander answers TEMPORARILY_REJECTED
                    self.statustext(t_s, MAV_SEVERITY_CRITICAL, "Preflight Fail: ekf2 missing data")
                    self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)
                    return
                self.armed = True
                self.t_armed = t_s
                self.taken_off = False
                self._landed_since = t_s
                self._set_home(p_ned, yaw, t_s)  # commander sets home at arming
                if not self._is(PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) and not self._is(PX4_MAIN_OFFBOARD):
                    self._set_mode(PX4_MAIN_AUTO, PX4_AUTO_LOITER, t_s, p_ned, yaw)
                self.statustext(t_s, MAV_SEVERITY_INFO, "Armed by external command")
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        elif self.landed or _int(msg.param2) == 21196:
            if self.armed:
                self._disarm(t_s, "external command")
            self._ack(cmd, MAV_RESULT_ACCEPTED)
        else:
            self._ack(cmd, MAV_RESULT_DENIED)

    def _disarm(self, t_s: float, reason: str) -> None:
        """Commander::disarm: "Disarmed by <arm_disarm_reason_str>"."""
        self.armed = False
        self.landed = True
        self._ground_since = self._landed_since = None
        self.statustext(t_s, MAV_SEVERITY_INFO, f"Disarmed by {reason}")

    def _on_takeoff(self, msg, t_s: float, p_ned, yaw: float) -> None:
        """navigator takeoff.cpp set_takeoff_position(), as the AUTO.TAKEOFF mode it starts."""
        cmd = msg.command
        if not self.estimator_ready:
            self._ack(cmd, MAV_RESULT_TEMPORARILY_REJECTED)  # mode requirements (position) not met
            return
        p_fc = self.to_fc(p_ned, t_s)
        cur_alt = self.global_of(p_fc)[2]
        if math.isfinite(msg.param7):
            alt = msg.param7
        else:
            alt = cur_alt + MIS_TAKEOFF_ALT_M
            self.statustext(t_s, MAV_SEVERITY_INFO, f"Using default takeoff altitude: {MIS_TAKEOFF_ALT_M:.1f} m")
        if alt < cur_alt:
            alt = cur_alt
            self.statustext(t_s, MAV_SEVERITY_CRITICAL, "Already higher than takeoff altitude")
        if math.isfinite(msg.param5) and math.isfinite(msg.param6):
            north, east = self.local_of(msg.param5, msg.param6)
        else:
            north, east = p_fc[0], p_fc[1]
        self._takeoff_p = (north, east, self._alt0 - alt)
        self._takeoff_yaw = math.radians(msg.param4) if math.isfinite(msg.param4) else yaw
        if self.armed:  # disarmed: ACCEPTED, and the SITL stays in its mode
            self.main_mode, self.sub_mode = PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF
        self._ack(cmd, MAV_RESULT_ACCEPTED)


def _int(x: float, default: int = 0) -> int:
    """COMMAND_LONG parameter as int; NaN (MAVSDK fills unused parameters with it) gives ``default``."""
    return int(x) if math.isfinite(x) else default
