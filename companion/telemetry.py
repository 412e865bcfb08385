"""Latest typed telemetry from the FC, with receive times on the FC's clock.

A plain holder of :mod:`companion.types` messages (no MAVLink, no unit conversion: the codec
gave every stamp as ``t_fc_s`` in seconds): :meth:`TelemetryStore.update` files a message; nothing
is computed here. ``fc_time_s`` is the newest FC timestamp seen (HIGHRES_IMU,
ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ESC_STATUS; PX4 stamps them all from its boot clock). Messages without a timestamp (HEARTBEAT,
EXTENDED_SYS_STATE, COMMAND_ACK, STATUSTEXT) are stamped with ``fc_time_s`` at
arrival.

Time sanity (the FC clock only advances by plausible steps). The four stamped messages are checked
per type (HIGHRES_IMU; ATTITUDE_QUATERNION; LOCAL_POSITION_NED; ESC_STATUS per batch index);
:meth:`TelemetryStore.update` returns False for a dropped one, counted in ``time_rejects``
{type: {reason: count}}:

- ``absurd``: beyond ``FC_MAX_TIME_S`` (2^32 ms, 49.7 days: PX4 and ArduPilot stamp these with
  their boot clock, whose ``time_boot_ms`` is a uint32; a time_usec near 2^64 is corruption);
- ``duplicate``: the same time as the last accepted sample of its type;
- ``backwards``: older than the last accepted sample of its type (a late, reordered sample);
- ``jump_ahead``: more than ``FC_MAX_STEP_S`` (1 s) beyond the FC clock (the newest accepted time
  of any type);
- ``far_backwards``: more than ``FC_REBOOT_BACK_S`` (1 s) behind the last sample of its type.

A lone outlier costs that one sample. A real discontinuity shows as a consistent new timeline:
``FC_REANCHOR_SAMPLES`` (3) consecutive samples of one type, each newer than the one before by at
most ``FC_MAX_STEP_S``, with no accepted sample of that type in between. Then the store re-anchors:
ahead of the clock (telemetry lost for more than a second) the clock moves on to it
(``reanchored``); behind it, the FC rebooted (its boot clock restarted): every per-type time is
cleared and the clock restarts from the new sample (``fc_reboots`` += 1). Both come out in
``time_events`` for the shell to log.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from companion.types import (
    MAV_COMP_ID_AUTOPILOT1,
    AttitudeMsg,
    CommandAckMsg,
    EscMsg,
    EstimatorStatusMsg,
    ExtSysStateMsg,
    HeartbeatMsg,
    HomeMsg,
    ImuMsg,
    PositionMsg,
    StatusTextMsg,
    Telemetry,
    TimesyncMsg,
    VibrationMsg,
)


FC_MAX_TIME_S = 4294967.295  # 2^32 - 1 ms: the FC's boot clock as time_boot_ms can show it
FC_MAX_STEP_S = 1.0  # a sample more than this beyond the FC clock is a jump
FC_REBOOT_BACK_S = 1.0  # a sample more than this behind its type's last one may be a reboot
FC_REANCHOR_SAMPLES = 3  # consecutive consistent samples that confirm a jump or a reboot

_TIME_NAMES = {"imu": "HIGHRES_IMU", "att": "ATTITUDE_QUATERNION", "pos": "LOCAL_POSITION_NED"}


@dataclass
class TelemetryStore:
    fc_time_s: float | None = None  # newest FC timestamp seen

    imu: ImuMsg | None = None
    imu_fc_s: float | None = None
    imu_count: int = 0

    attitude: AttitudeMsg | None = None
    attitude_fc_s: float | None = None

    position: PositionMsg | None = None
    position_fc_s: float | None = None

    esc: dict[int, EscMsg] = field(default_factory=dict)  # by batch index (0, 4, ...)
    esc_fc_s: dict[int, float] = field(default_factory=dict)

    heartbeat: HeartbeatMsg | None = None  # from the autopilot component only
    heartbeat_fc_s: float | None = None
    heartbeat_count: int = 0

    ext_state: ExtSysStateMsg | None = None
    ext_state_fc_s: float | None = None

    vibration: VibrationMsg | None = None  # accelerometer clipping counts
    vibration_fc_s: float | None = None

    home: HomeMsg | None = None  # HOME_POSITION: altitude AMSL (NAV_TAKEOFF) and the local ground z
    home_fc_s: float | None = None
    home_count: int = 0

    estimator: EstimatorStatusMsg | None = None  # ESTIMATOR_STATUS: which FC estimates are valid
    estimator_fc_s: float | None = None

    timesync_requests: list[TimesyncMsg] = field(default_factory=list)  # FC TIMESYNC requests to answer (bounded)

    acks: dict[int, CommandAckMsg] = field(default_factory=dict)  # newest ack per command id
    ack_count: dict[int, int] = field(default_factory=dict)  # acks received per command id
    statustexts: list[tuple[float | None, StatusTextMsg]] = field(default_factory=list)  # bounded to 100

    autopilot_component: int = MAV_COMP_ID_AUTOPILOT1

    # time sanity (module docstring)
    time_rejects: dict[str, dict[str, int]] = field(default_factory=dict)  # type -> reason -> samples dropped
    fc_reboots: int = 0
    time_events: list[tuple[str, str, dict]] = field(default_factory=list)  # (kind, text, data) for the shell's log
    _candidates: dict = field(default_factory=dict)  # type key -> (t_s, consecutive count, last accepted at start)

    def _stamp(self, t_s: float) -> float:
        if self.fc_time_s is None or t_s > self.fc_time_s:
            self.fc_time_s = t_s
        return t_s

    def update(self, msg: Telemetry) -> bool:
        """File ``msg``; False if it was dropped by the time checks (then nothing changed but the
        counters). Unknown message types are ignored (True)."""
        handler = _HANDLERS.get(type(msg))
        if handler is None:
            handler = _handler_of(msg)
            if handler is None:
                return True
        return handler(self, msg)

    # ---------------------------------------------------------------- stamped messages (time-checked)

    def _in_step(self, t: float, last: float | None) -> bool:
        """The fast time check: newer than its type's last sample, at most a step beyond the clock."""
        return last is not None and last < t <= self.fc_time_s + FC_MAX_STEP_S

    def _file_imu(self, msg: ImuMsg) -> bool:
        t = msg.t_fc_s
        last = self.imu_fc_s
        if not self._in_step(t, last) and not self._time_ok("imu", t, last):
            return False
        self.imu = msg
        self.imu_fc_s = self._stamp(t)
        self.imu_count += 1
        return True

    def _file_attitude(self, msg: AttitudeMsg) -> bool:
        t = msg.t_fc_s
        last = self.attitude_fc_s
        if not self._in_step(t, last) and not self._time_ok("att", t, last):
            return False
        self.attitude = msg
        self.attitude_fc_s = self._stamp(t)
        return True

    def _file_position(self, msg: PositionMsg) -> bool:
        t = msg.t_fc_s
        last = self.position_fc_s
        if not self._in_step(t, last) and not self._time_ok("pos", t, last):
            return False
        self.position = msg
        self.position_fc_s = self._stamp(t)
        return True

    def _file_esc(self, msg: EscMsg) -> bool:
        t = msg.t_fc_s
        last = self.esc_fc_s.get(msg.index)
        if not self._in_step(t, last) and not self._time_ok(("esc", msg.index), t, last):
            return False
        self.esc[msg.index] = msg
        self.esc_fc_s[msg.index] = self._stamp(t)
        return True

    # ---------------------------------------------------------------- unstamped messages (FC clock at arrival)

    def _file_heartbeat(self, msg: HeartbeatMsg) -> bool:
        if msg.src_component == self.autopilot_component or msg.src_component == 0:
            self.heartbeat = msg
            self.heartbeat_fc_s = self.fc_time_s
            self.heartbeat_count += 1
        return True

    def _file_ext_state(self, msg: ExtSysStateMsg) -> bool:
        self.ext_state = msg
        self.ext_state_fc_s = self.fc_time_s
        return True

    def _file_vibration(self, msg: VibrationMsg) -> bool:
        self.vibration = msg
        self.vibration_fc_s = self.fc_time_s
        return True

    def _file_home(self, msg: HomeMsg) -> bool:
        self.home = msg
        self.home_fc_s = self.fc_time_s
        self.home_count += 1
        return True

    def _file_estimator(self, msg: EstimatorStatusMsg) -> bool:
        self.estimator = msg
        self.estimator_fc_s = self.fc_time_s
        return True

    def _file_timesync(self, msg: TimesyncMsg) -> bool:
        if msg.tc1 == 0 and len(self.timesync_requests) < 8:
            self.timesync_requests.append(msg)
        return True

    def _file_ack(self, msg: CommandAckMsg) -> bool:
        self.acks[msg.command] = msg
        self.ack_count[msg.command] = self.ack_count.get(msg.command, 0) + 1
        return True

    def _file_statustext(self, msg: StatusTextMsg) -> bool:
        self.statustexts.append((self.fc_time_s, msg))
        if len(self.statustexts) > 100:
            del self.statustexts[:-100]
        return True

    # ---------------------------------------------------------------- time sanity (slow path)

    def _time_ok(self, key, t: float, last: float | None) -> bool:
        """Is a sample of type ``key`` at FC time ``t`` acceptable, given its type's ``last``
        accepted time? Called only when the fast check in :meth:`update` failed."""
        fc = self.fc_time_s
        if not math.isfinite(t) or t < 0.0 or t > FC_MAX_TIME_S:
            return self._reject(key, "absurd")
        if fc is None:
            return True  # the very first stamped sample starts the clock
        if last is not None:
            if t == last:
                return self._reject(key, "duplicate")
            if last - FC_REBOOT_BACK_S <= t < last:
                return self._reject(key, "backwards")
        elif fc - FC_REBOOT_BACK_S <= t <= fc + FC_MAX_STEP_S:
            return True  # the first sample of its type, in step with the others
        # off the FC's timeline: a candidate for a new one (a jump or a reboot)
        cand = self._candidates.get(key)
        if cand is not None and cand[2] == last and cand[0] < t <= cand[0] + FC_MAX_STEP_S:
            n = cand[1] + 1
            if n >= FC_REANCHOR_SAMPLES:
                del self._candidates[key]
                self._reanchor(key, t, last)
                return True
            self._candidates[key] = (t, n, last)
        else:
            self._candidates[key] = (t, 1, last)
        ahead = t > fc + FC_MAX_STEP_S if last is None or t > last else False
        return self._reject(key, "jump_ahead" if ahead else "far_backwards")

    def _reject(self, key, reason: str) -> bool:
        name = self._time_name(key)
        by = self.time_rejects.setdefault(name, {})
        n = by.get(reason, 0)
        by[reason] = n + 1
        if n == 0:
            self.time_events.append(("time_rejected", f"{name}: dropping samples with {reason.replace('_', ' ')} "
                                                      f"timestamps (FC clock {self.fc_time_s})",
                                     {"message": name, "reason": reason}))
        return False

    @staticmethod
    def _time_name(key) -> str:
        return f"ESC_STATUS[{key[1]}]" if isinstance(key, tuple) else _TIME_NAMES[key]

    def _reanchor(self, key, t: float, last: float | None) -> None:
        name = self._time_name(key)
        if self.fc_time_s is not None and t < self.fc_time_s:  # behind the clock: the FC's boot clock restarted
            self.fc_reboots += 1
            self.imu_fc_s = self.attitude_fc_s = self.position_fc_s = None
            self.esc_fc_s.clear()
            self._candidates.clear()
            self.time_events.append(("fc_reboot", f"{name} restarted at {t:.3f} s (FC clock was {self.fc_time_s:.3f} "
                                                  f"s): FC reboot, clock reset", {"message": name, "t_fc_s": t,
                                                                                  "previous_fc_s": self.fc_time_s}))
            self.fc_time_s = t
        else:
            self.time_events.append(("fc_clock_jump", f"{name} continued at {t:.3f} s after a gap (FC clock was "
                                                      f"{self.fc_time_s} s)", {"message": name, "t_fc_s": t,
                                                                               "previous_fc_s": self.fc_time_s}))

    def time_stats(self) -> dict:
        """Time-sanity counters (JSON-able)."""
        return {"time_rejects": {k: dict(v) for k, v in sorted(self.time_rejects.items())},
                "fc_reboots": self.fc_reboots}


# message type -> TelemetryStore method that files it (isinstance order as before, for subclasses)
_HANDLERS: dict[type, Callable[[TelemetryStore, Telemetry], bool]] = {
    ImuMsg: TelemetryStore._file_imu,
    AttitudeMsg: TelemetryStore._file_attitude,
    PositionMsg: TelemetryStore._file_position,
    EscMsg: TelemetryStore._file_esc,
    HeartbeatMsg: TelemetryStore._file_heartbeat,
    ExtSysStateMsg: TelemetryStore._file_ext_state,
    VibrationMsg: TelemetryStore._file_vibration,
    HomeMsg: TelemetryStore._file_home,
    EstimatorStatusMsg: TelemetryStore._file_estimator,
    TimesyncMsg: TelemetryStore._file_timesync,
    CommandAckMsg: TelemetryStore._file_ack,
    StatusTextMsg: TelemetryStore._file_statustext,
}


def _handler_of(msg: Telemetry) -> Callable[[TelemetryStore, Telemetry], bool] | None:
    """The handler of a subclass of a known message type (first match in table order), else None."""
    for cls, handler in _HANDLERS.items():
        if isinstance(msg, cls):
            return handler
    return None
