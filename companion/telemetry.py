"""Latest typed telemetry from the FC, with receive times on the FC's clock.

A plain holder: :meth:`TelemetryStore.update` files a message; nothing is computed
here. ``fc_time_s`` is the newest FC timestamp seen (HIGHRES_IMU time_usec,
ATTITUDE_QUATERNION / LOCAL_POSITION_NED time_boot_ms, ESC_STATUS time_usec; PX4
stamps them all from its boot clock). Messages without a timestamp (HEARTBEAT,
EXTENDED_SYS_STATE, COMMAND_ACK, STATUSTEXT) are stamped with ``fc_time_s`` at
arrival.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .codec import (
    AttitudeMsg,
    CommandAckMsg,
    EscMsg,
    EstimatorStatusMsg,
    HomeMsg,
    TimesyncMsg,
    ExtSysStateMsg,
    HeartbeatMsg,
    ImuMsg,
    PositionMsg,
    StatusTextMsg,
    Telemetry,
    VibrationMsg,
    MAV_COMP_ID_AUTOPILOT1,
)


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

    def _stamp(self, t_s: float) -> float:
        if self.fc_time_s is None or t_s > self.fc_time_s:
            self.fc_time_s = t_s
        return t_s

    def update(self, msg: Telemetry) -> None:
        if isinstance(msg, ImuMsg):
            self.imu = msg
            self.imu_fc_s = self._stamp(msg.time_usec * 1e-6)
            self.imu_count += 1
        elif isinstance(msg, AttitudeMsg):
            self.attitude = msg
            self.attitude_fc_s = self._stamp(msg.time_boot_ms * 1e-3)
        elif isinstance(msg, PositionMsg):
            self.position = msg
            self.position_fc_s = self._stamp(msg.time_boot_ms * 1e-3)
        elif isinstance(msg, EscMsg):
            self.esc[msg.index] = msg
            self.esc_fc_s[msg.index] = self._stamp(msg.time_usec * 1e-6)
        elif isinstance(msg, HeartbeatMsg):
            if msg.src_component == self.autopilot_component or msg.src_component == 0:
                self.heartbeat = msg
                self.heartbeat_fc_s = self.fc_time_s
                self.heartbeat_count += 1
        elif isinstance(msg, ExtSysStateMsg):
            self.ext_state = msg
            self.ext_state_fc_s = self.fc_time_s
        elif isinstance(msg, VibrationMsg):
            self.vibration = msg
            self.vibration_fc_s = self.fc_time_s
        elif isinstance(msg, HomeMsg):
            self.home = msg
            self.home_fc_s = self.fc_time_s
            self.home_count += 1
        elif isinstance(msg, EstimatorStatusMsg):
            self.estimator = msg
            self.estimator_fc_s = self.fc_time_s
        elif isinstance(msg, TimesyncMsg):
            if msg.tc1 == 0 and len(self.timesync_requests) < 8:
                self.timesync_requests.append(msg)
        elif isinstance(msg, CommandAckMsg):
            self.acks[msg.command] = msg
            self.ack_count[msg.command] = self.ack_count.get(msg.command, 0) + 1
        elif isinstance(msg, StatusTextMsg):
            self.statustexts.append((self.fc_time_s, msg))
            if len(self.statustexts) > 100:
                del self.statustexts[:-100]
