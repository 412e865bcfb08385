"""Per-IMU-sample contact pipeline: estimator -> detector -> contact geometry -> mode manager.

Pure and deterministic, owned and stepped by :class:`companion.core.CompanionCore`:

- the hover calibration runs while the vehicle hovers before the mission (PRESTREAM and
  OFFBOARD phases, after a settle time): accelerometer bias / thrust-model offset, the estimate's
  noise covariance, and from it the detector thresholds (logged as a "calibration" event with
  the false-alarm rate they imply);
- from the start of the mission every sample updates the estimate and the detector; a confirmed
  onset computes the contact point and normal and, with contact handling enabled, switches
  NOMINAL -> STABILIZE -> HOLD (see :mod:`companion.modes`). With contact handling disabled
  (``--controller baseline``) the estimator and the detector still run and log, but the vehicle
  keeps tracking the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .config import CompanionConfig, Mission, Vehicle
from .contact import contact_geometry
from .detector import ContactDetector
from .estimator import WrenchEstimate, WrenchEstimator
from .modes import HOLD, NOMINAL, STABILIZE, Stabilizer
from .reference import RefSample, hold_sample
from .rotations import yaw_of
from .se3 import AttitudeCommand
from .sequencer import Event, Phase
from .telemetry import TelemetryStore
from .vehicle import thrust_curve
from .codec import StatusText

RPM_TO_RAD_S = 2.0 * math.pi / 60.0
CALIBRATION_SETTLE_S = 0.3
CALIBRATION_PHASES = frozenset({Phase.PRESTREAM, Phase.OFFBOARD})
ACTIVE_PHASES = frozenset({Phase.MISSION, Phase.DONE})


@dataclass(slots=True)
class PipelineOut:
    ref: RefSample | None = None  # replaces the mission reference (HOLD)
    command: AttitudeCommand | None = None  # replaces the tracking controller's output (STABILIZE)
    unsafe: bool = False  # a mode had no safe command: send nothing
    events: list[Event] = field(default_factory=list)
    statustexts: list[StatusText] = field(default_factory=list)
    debug: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)


class ContactPipeline:
    def __init__(self, vehicle: Vehicle, mission: Mission, cfg: CompanionConfig, *, contact_handling: bool = True,
                 imu_rate_hz: float | None = None):
        self.vehicle = vehicle
        self.cfg = cfg
        self.mission = mission
        self.enabled = contact_handling
        self.n_rotors = len(vehicle.rotors)
        self.estimator = WrenchEstimator(vehicle, cfg.estimator)
        self.detector = ContactDetector(cfg.detector, imu_rate_hz or cfg.streams.highres_imu_hz)
        self.stabilizer = Stabilizer(vehicle, cfg.stabilize, thrust_curve(vehicle))
        self.mode = NOMINAL
        self.est: WrenchEstimate | None = None
        self.det = None
        self._cal_state = "idle"  # idle -> running -> done
        self._cal_t0: float | None = None
        self._hover_t0: float | None = None
        self._hold: RefSample | None = None
        self._last_t: float | None = None
        self._report_period = 1.0 / cfg.wrench_report_hz if cfg.wrench_report_hz > 0 else math.inf
        self._next_report = 0.0
        self.contacts = 0

    # ------------------------------------------------------------------ inputs
    def _rotor_speeds(self, store: TelemetryStore, now: float) -> tuple[float, ...] | None:
        n = self.n_rotors
        out: list[float] = []
        timeout = self.cfg.estimator.esc_timeout_s
        for i0 in range(0, n, 4):
            msg = store.esc.get(i0)
            t_msg = store.esc_fc_s.get(i0)
            if msg is None or t_msg is None or now - t_msg > timeout:
                return None
            out.extend(abs(r) * RPM_TO_RAD_S for r in msg.rpm[: min(4, n - i0)])
        return tuple(out)

    # ------------------------------------------------------------------ step
    def step(self, now: float, store: TelemetryStore, phase: Phase, last_cmd: AttitudeCommand | None) -> PipelineOut:
        out = PipelineOut()
        imu, att, pos = store.imu, store.attitude, store.position
        if imu is None or att is None:
            return out
        dt = 0.0 if self._last_t is None else now - self._last_t
        self._last_t = now
        rotors = self._rotor_speeds(store, now)
        v_ned = pos.v_ned if pos is not None else None
        est = self.estimator.update(now, imu.acc_frd, imu.gyro_frd, att.q_ned_frd, v_ned, rotors,
                                    last_cmd.thrust_n if last_cmd is not None else None)
        self.est = est
        self._calibrate(now, phase, out)
        if phase not in ACTIVE_PHASES or self._cal_state != "done":
            return out
        det = self.detector.update(est)
        self.det = det
        if det.onset:
            self._on_contact(now, est, det, store, out)
        elif det.ended:
            out.events.append(Event(now, "contact_end", "contact ended", {"mode": self.mode}))
        if now >= self._next_report:
            self._next_report = now + self._report_period
            out.debug.append(("f_ext", est.f_ext_frd))
            out.debug.append(("m_ext", est.m_ext_frd))
        if self.enabled and pos is not None:
            self._modes(now, dt, store, last_cmd, out)
        return out

    def _calibrate(self, now: float, phase: Phase, out: PipelineOut) -> None:
        if self._cal_state == "done":
            return
        if phase in CALIBRATION_PHASES:
            if self._hover_t0 is None:
                self._hover_t0 = now
            if self._cal_state == "idle" and now - self._hover_t0 >= CALIBRATION_SETTLE_S:
                self.estimator.calibration_start(now)
                self._cal_state, self._cal_t0 = "running", now
        if self._cal_state == "running" and (now - self._cal_t0 >= self.cfg.estimator.calibration_s
                                             or phase in ACTIVE_PHASES):
            cal = self.estimator.calibration_finish(now)
            self.detector.set_noise(cal)
            self._cal_state = "done"
            fa = self.detector.implied_false_alarm_rate_per_h()
            out.events.append(Event(now, "calibration", "hover calibration done", {
                "force_offset_frd": list(cal.force_offset_frd), "moment_offset_frd": list(cal.moment_offset_frd),
                "thrust_ratio": cal.thrust_ratio, "samples": cal.samples,
                "threshold_force": self.detector.threshold_force, "threshold_moment": self.detector.threshold_moment,
                "method": self.cfg.detector.method, "implied_false_alarms_per_h": fa}))

    def _on_contact(self, now: float, est: WrenchEstimate, det, store: TelemetryStore, out: PipelineOut) -> None:
        self.contacts += 1
        pos, att = store.position, store.attitude
        geo = None
        if pos is not None:
            geo = contact_geometry(est.f_hp_frd, est.m_hp_frd, self.vehicle.cage, pos.p_ned, att.q_ned_frd)
        normal = list(geo.normal_ned) if geo and geo.ok else None
        if normal is not None and self.cfg.contact_normal == "planar":
            h = math.hypot(normal[0], normal[1])
            normal = [normal[0] / h, normal[1] / h, 0.0] if h > 1e-6 else None
        f = est.f_ext_frd
        fmag = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
        data = {"channel": det.channel, "f_ext_frd": list(est.f_ext_frd), "m_ext_frd": list(est.m_ext_frd),
                "stat_force": det.stat_force, "stat_moment": det.stat_moment, "mode": self.mode,
                "point_ned": list(geo.point_ned) if geo and geo.ok else None,
                "normal_ned": normal,
                "face": geo.face if geo else "", "method": geo.method if geo else "", "source": est.source}
        out.events.append(Event(now, "contact", f"contact #{self.contacts} ({det.channel}), |F| {fmag:.1f} N", data))
        face = f" face {geo.face}" if geo and geo.face else ""
        out.statustexts.append(StatusText(4, f"contact {det.channel} {fmag:.0f}N{face}"[:50]))

    def _modes(self, now: float, dt: float, store: TelemetryStore, last_cmd: AttitudeCommand | None,
               out: PipelineOut) -> None:
        pos, att = store.position, store.attitude
        det = self.det
        if self.mode == NOMINAL and det is not None and det.onset:
            self._set_mode(now, STABILIZE, out, "contact confirmed")
            self.stabilizer.activate(now, pos.p_ned, att.q_ned_frd, last_cmd)
        if self.mode == STABILIZE:
            cmd = self.stabilizer.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd)
            if cmd is None:
                out.unsafe = True
                return
            out.command = cmd
            if self.stabilizer.stable(now, att.q_ned_frd, att.omega_frd):
                self._hold = hold_sample(pos.p_ned, yaw_of(att.q_ned_frd))
                self._set_mode(now, HOLD, out, "stable: tilt and rates within bounds")
                out.command = None
        if self.mode == HOLD:
            out.ref = self._hold

    def _set_mode(self, now: float, mode: str, out: PipelineOut, why: str) -> None:
        out.events.append(Event(now, "mode", f"{self.mode} -> {mode}: {why}", {"mode": mode, "prev": self.mode}))
        self.mode = mode
