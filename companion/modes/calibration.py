"""Hover-calibration sequencing and the thrust-source log of the contact pipeline. Pure.

The hover calibration runs while the vehicle hovers before the mission (PRESTREAM and OFFBOARD,
after ``HOVER_SETTLE_S`` of hover) with fresh ESC data, or in the first
``estimator.command_calibration_s`` of the mission without (the FC flies the companion's thrust only
from then on): accelerometer bias / thrust-model offset or hover thrust, the estimate's noise
covariance, and from it the detector thresholds (a ``calibration`` event with the thrust source, the
hover thrust and the false-alarm rate they imply). A ``thrust_source`` event (and, after the
calibration, a STATUSTEXT) on every change of the force channel's thrust source; a ``hover_thrust``
event when the refined hover thrust moved by 0.5 % (at most 1 Hz).
"""

from __future__ import annotations

import math

from companion.config import CompanionConfig
from companion.contact.detector import ContactDetector
from companion.estimation.esc_monitor import EscMonitor
from companion.estimation.wrench import WrenchEstimate, WrenchEstimator
from companion.types import StatusText, MAV_SEVERITY_INFO, MAV_SEVERITY_WARNING
from companion.maths.vehicle import ThrustCurve
from companion.mission.sequencer import Phase
from companion.types import Event
from companion.modes.interface import PipelineOut

# Two waits before a calibration window starts; not to be confused with estimator.calibration_settle_s,
# the first part of the window itself that the covariance leaves out (the filter's transient).
HOVER_SETTLE_S = 0.3  # ESC calibration: hover in PRESTREAM / OFFBOARD this long first
COMMAND_SETTLE_S = 0.1  # command-model calibration: after the mission start, 5 / K_f (unapplied commands forgotten)
HOVER_LOG_CHANGE = 0.005  # a hover_thrust event when the normalized hover thrust moved by this (0.5 %) ...
HOVER_LOG_PERIOD_S = 1.0  # ... at most once in this long
CALIBRATION_PHASES = frozenset({Phase.PRESTREAM, Phase.OFFBOARD})
ACTIVE_PHASES = frozenset({Phase.MISSION, Phase.DONE})


class HoverCalibration:
    """When the hover calibration runs, on which thrust model, and what it logs."""

    def __init__(self, estimator: WrenchEstimator, detector: ContactDetector, esc_monitor: EscMonitor,
                 curve: ThrustCurve, mass_kg: float, cfg: CompanionConfig):
        self.estimator, self.detector, self.esc_monitor = estimator, detector, esc_monitor
        self.curve, self.mass_kg, self.cfg = curve, mass_kg, cfg
        self.thrust_source = "none"  # "esc" | "command": what the force channel uses now (logged on change)
        self.esc_allowed = True  # False after a calibration on the command model (its offsets are for it)
        self.state = "idle"  # idle -> running -> done
        self.acc_offset = (0.0, 0.0, 0.0)  # the calibration's force offset / m (m/s^2, FRD)
        self._mode: str | None = None  # "esc" | "command": where the hover calibration runs
        self._len_s = 0.0
        self._t0: float | None = None
        self._hover_t0: float | None = None
        self._mission_t0: float | None = None
        self._hover_logged = math.nan
        self._next_hover_log = -math.inf

    @property
    def done(self) -> bool:
        return self.state == "done"

    def esc_info(self) -> dict:
        mon = self.esc_monitor
        est = self.estimator
        return {"thrust_source": self.thrust_source, "esc_state": mon.state, "esc_rate_hz": round(mon.rate_hz, 2),
                "hover_thrust_n": est.hover_thrust_n(), "hover_thrust_norm": self.curve.normalized(
                    est.hover_thrust_n()), "thrust_scale": est.thrust_scale}

    def log_thrust_source(self, now: float, est: WrenchEstimate, out: PipelineOut) -> None:
        """A ``thrust_source`` event when the force channel's thrust source changes, and a STATUSTEXT
        when that happens after the hover calibration."""
        if est.source not in ("esc", "command") or est.source == self.thrust_source:
            return
        prev, self.thrust_source = self.thrust_source, est.source
        mon = self.esc_monitor
        if est.source == "esc":
            why = f"ESC telemetry fresh ({mon.rate_hz:.0f} Hz)"
        elif not self.esc_allowed:
            why = "calibrated on the command model"
        else:
            why = f"ESC telemetry {mon.state}" + (f" ({mon.rate_hz:.0f} Hz)" if mon.state == "slow" else "")
        info = self.esc_info()
        out.events.append(Event(now, "thrust_source", f"thrust from {est.source}: {why}", {
            **info, "prev": prev, "why": why, "moment_channel": "observer" if est.source == "esc" else "gyro"}))
        if self.state != "done":
            return  # before the calibration only the event: the calibration's STATUSTEXT says what is flown
        if est.source == "esc":
            out.statustexts.append(StatusText(MAV_SEVERITY_INFO, f"thrust from ESC rpm ({mon.rate_hz:.0f} Hz)"[:50]))
        else:
            out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, f"ESC telem {mon.state}: thrust from cmd"[:50]))

    def log_hover_thrust(self, now: float, est: WrenchEstimate, out: PipelineOut) -> None:
        """A ``hover_thrust`` event when the refined hover thrust moved by 0.5 % (at most 1 Hz)."""
        if self.state == "done" and est.source == "command" and now >= self._next_hover_log:
            h = self.curve.normalized(self.estimator.hover_thrust_n())
            if not abs(h - self._hover_logged) < HOVER_LOG_CHANGE:
                self._hover_logged, self._next_hover_log = h, now + HOVER_LOG_PERIOD_S
                out.events.append(Event(now, "hover_thrust", f"hover thrust {100.0 * h:.1f} %", self.esc_info()))

    def step(self, now: float, phase: Phase, out: PipelineOut) -> None:
        """The hover calibration. With fresh ESC data (monitor "full"): a ``calibration_s`` window
        in PRESTREAM / OFFBOARD, after ``HOVER_SETTLE_S`` of hover. Without: the command
        model can only be calibrated while the FC flies the companion's commands, i.e. from
        MISSION on (before, PX4 flies its own takeoff / hold thrust and the companion's prestream
        commands are not applied), so the window (``estimator.command_calibration_s``) starts
        ``COMMAND_SETTLE_S`` after the mission starts (the force filter forgets the unapplied
        commands) and the detector is armed when it ends. An ESC window that lost its ESC data
        (too few ESC samples, no applied commands) is retried once that way."""
        if self.state == "done":
            return
        if self.state == "idle":
            self._begin(now, phase)
        if self.state == "running" and (self._window_done(now)
                                        or (self._mode == "esc" and phase in ACTIVE_PHASES)):
            self._finish(now, out)

    def _window_done(self, now: float) -> bool:
        """The window's length has passed and it holds ``min_calibration_samples``; it runs on (at most
        ``estimator.calibration_extend_max_s`` in all) for a slow IMU stream (PX4's default 50 Hz gives
        25 samples in the 0.5 s command window)."""
        el = now - self._t0
        if el < self._len_s:
            return False
        return self.estimator.calibration_has_samples() or el >= max(self._len_s, self.cfg.estimator.calibration_extend_max_s)

    def _begin(self, now: float, phase: Phase) -> None:
        if self._mode is None and phase in CALIBRATION_PHASES:
            self._mode = "esc" if (self.esc_monitor.state == "full" and self.esc_allowed) else "command"
        if self._mode is None and phase in ACTIVE_PHASES:
            self._mode = "command"  # no hover before the mission was seen
        if self._mode == "esc" and phase in CALIBRATION_PHASES:
            if self._hover_t0 is None:
                self._hover_t0 = now
            if now - self._hover_t0 >= HOVER_SETTLE_S:
                self.estimator.calibration_start(now)
                self.state, self._t0 = "running", now
                self._len_s = self.cfg.estimator.calibration_s
        elif self._mode == "command" and phase in ACTIVE_PHASES:
            if self._mission_t0 is None:
                self._mission_t0 = now
            if now - self._mission_t0 >= COMMAND_SETTLE_S:
                self.estimator.calibration_start(now)
                self.state, self._t0 = "running", now
                self._len_s = self.cfg.estimator.command_calibration_s

    def _finish(self, now: float, out: PipelineOut) -> None:
        cal = self.estimator.calibration_finish(now)
        if not cal.ok and self._mode == "esc" and cal.thrust_source == "command":
            # the ESC data went away during the window: calibrate the command model in MISSION
            self._mode, self.state = "command", "idle"
            out.events.append(Event(now, "calibration_retry", "ESC telemetry lost in the hover calibration: "
                                    "calibrating the command model in the mission", {
                                        "message": cal.message, **self.esc_info()}))
            return
        if cal.ok and cal.thrust_source == "command":
            self.esc_allowed = False  # the offsets and thresholds are the command model's: keep it
        self.detector.set_noise(cal)
        off, mass = cal.force_offset_frd, self.mass_kg
        self.acc_offset = (off[0] / mass, off[1] / mass, off[2] / mass)
        self.state = "done"
        self._log(now, cal, out)

    def _log(self, now: float, cal, out: PipelineOut) -> None:
        fa = self.detector.implied_false_alarm_rate_per_h()
        ec = self.cfg.estimator
        out.events.append(Event(now, "calibration", "hover calibration done", {
            "force_offset_frd": list(cal.force_offset_frd), "moment_offset_frd": list(cal.moment_offset_frd),
            "thrust_ratio": cal.thrust_ratio, "samples": cal.samples,
            "threshold_force": self.detector.threshold_force, "threshold_moment": self.detector.threshold_moment,
            "method": self.cfg.detector.method, "implied_false_alarms_per_h": fa,
            "k_force_1_s": list(ec.k_force_1_s), "k_moment_1_s": list(ec.k_moment_1_s),
            "ok": cal.ok, "message": cal.message, "calibration_source": cal.thrust_source,
            "samples_esc": cal.n_samples_esc, "samples_command": cal.n_samples_command,
            "force_cov_diag": [cal.force_cov[i][i] for i in range(3)],
            "moment_cov_diag": [cal.moment_cov[i][i] for i in range(3)],
            "moment_detection": cal.thrust_source == "esc" or not cal.ok, **self.esc_info()}))
        if cal.ok and cal.thrust_source == "command":
            out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, f"no ESC telem: hover thrust {100.0 * self.esc_info()['hover_thrust_norm']:.0f}%"
                                              f", force only"[:50]))
        elif not cal.ok:
            out.statustexts.append(StatusText(MAV_SEVERITY_WARNING, "hover calibration failed: fixed thresholds"))
