"""Telemetry freshness watchdog (pure; FC time in, verdict out). Latches once tripped until reset.

:class:`FcPacing` tells whether the FC's clock follows the wall clock (a real FC, a real-time
simulator) or not (a lockstep simulator, slowed by a busy machine or sped up): the shell judges
silence on the wall clock with the IMU timeout in the first case, with the longer link timeout in
the second (a starved lockstep simulator is silent while its clock stands still)."""

from __future__ import annotations

from dataclasses import dataclass

from companion.config import Watchdog as WatchdogConfig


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


class FcPacing:
    """Does the FC's clock follow the wall clock? Fed one (wall, FC) time pair per IMU sample.

    The offset ``fc - wall`` of a wall-paced FC is constant less the link's latency, which is never
    negative: a sample held up (a busy companion, a buffered UART or USB link, a burst after a stall)
    only lowers it. So the upper envelope is taken: the offset's maximum over each ``window_s`` of wall
    time (the window's least-delayed sample). A lockstep simulator's drifts (sped up: grows; slowed or
    starved: shrinks). The FC is wall-paced while the maxima of the last three windows agree within
    ``jitter_s`` (a 3 % rate error fails it over 1 s); it stops being so at once when the current
    window's maximum already runs ahead of the last by more. Not wall-paced until three windows are
    seen. Judging on the spread (max - min) instead lets one burst of delayed samples call a real FC
    not wall-paced, and then the IMU's silence goes unjudged. O(1) per sample, no allocation.
    """

    def __init__(self, window_s: float = 1.0, jitter_s: float = 0.03):
        self.window_s = float(window_s)
        self.jitter_s = float(jitter_s)
        self.reset()

    def reset(self) -> None:
        self._w0: float | None = None  # wall time the current window began
        self._hi = 0.0  # the current window's maximum offset
        self._prev_hi: float | None = None  # the last complete window's
        self._good = 0  # consecutive window pairs within the jitter bound
        self.realtime = False

    def update(self, wall_s: float, fc_s: float) -> bool:
        off = fc_s - wall_s
        if not off == off:  # NaN: ignore
            return self.realtime
        if self._w0 is None:
            self._w0, self._hi = wall_s, off
            return self.realtime
        if off > self._hi:
            self._hi = off
        prev = self._prev_hi
        if wall_s - self._w0 >= self.window_s:
            if prev is not None:
                self._good = self._good + 1 if abs(self._hi - prev) <= self.jitter_s else 0
                self.realtime = self._good >= 2
            self._prev_hi = self._hi
            self._w0, self._hi = wall_s, off
        elif self.realtime and prev is not None and self._hi - prev > self.jitter_s:
            self._good = 0  # the FC's clock already runs ahead of the wall clock in this window
            self.realtime = False
        return self.realtime
