"""Telemetry freshness watchdog (pure; FC time in, verdict out). Latches once tripped."""

from __future__ import annotations

from dataclasses import dataclass

from .config import Watchdog as WatchdogConfig


@dataclass(frozen=True, slots=True)
class WatchdogStatus:
    ok: bool
    reason: str  # "" when ok


class Watchdog:
    def __init__(self, cfg: WatchdogConfig):
        self.imu_timeout_s = float(cfg.imu_timeout_s)
        self.position_timeout_s = float(cfg.position_timeout_s)
        self._tripped: WatchdogStatus | None = None

    @property
    def tripped(self) -> bool:
        return self._tripped is not None

    def reset(self) -> None:
        self._tripped = None

    def trip(self, reason: str) -> None:
        """Trip now (the shell saw the link go silent); the first reason latches."""
        if self._tripped is None:
            self._tripped = WatchdogStatus(False, reason)

    def check(self, now_fc_s: float, last_imu_fc_s: float | None, last_pos_fc_s: float | None) -> WatchdogStatus:
        """Not ok when IMU is older than imu_timeout_s or position older than
        position_timeout_s (or either never arrived). The first failure latches."""
        if self._tripped is not None:
            return self._tripped
        reason = ""
        if last_imu_fc_s is None:
            reason = "no IMU"
        elif now_fc_s - last_imu_fc_s > self.imu_timeout_s:
            reason = f"IMU stale {1e3 * (now_fc_s - last_imu_fc_s):.0f} ms"
        elif last_pos_fc_s is None:
            reason = "no position"
        elif now_fc_s - last_pos_fc_s > self.position_timeout_s:
            reason = f"position stale {1e3 * (now_fc_s - last_pos_fc_s):.0f} ms"
        elif not (now_fc_s == now_fc_s):  # NaN time
            reason = "invalid time"
        if reason:
            self._tripped = WatchdogStatus(False, reason)
            return self._tripped
        return _OK


_OK = WatchdogStatus(True, "")
