"""Per-IMU-sample contact pipeline: estimator -> detector -> contact geometry -> mode manager.

Pure and deterministic, owned and stepped by :class:`companion.core.CompanionCore`:

- the ESC stream is judged from what arrives (:class:`EscMonitor`: "full" / "slow" / "absent");
  only "full" rotor speeds reach the estimator, otherwise it flies the command model (a
  ``thrust_source`` event and a STATUSTEXT on every change, a ``hover_thrust`` event when the
  refined hover thrust moved by 0.5 %);
- the hover calibration runs while the vehicle hovers before the mission (PRESTREAM and
  OFFBOARD phases, after a settle time) with ESC data, or in the first
  ``estimator.command_calibration_s`` of the mission without (the FC flies the companion's thrust
  only from then on): accelerometer bias / thrust-model offset or hover thrust, the estimate's
  noise covariance, and from it the detector thresholds (logged as a "calibration" event with the
  thrust source, the hover thrust and the false-alarm rate they imply);
- from the start of the mission every sample updates the estimate and the detector; a confirmed
  onset computes the contact point and normal and, with contact handling enabled, switches
  NOMINAL -> STABILIZE and then, by ``mission.contact_policy``:

  - ``hold``: STABILIZE -> HOLD (hover where STABILIZE ended);
  - ``abort``: STABILIZE, then an ``abort`` event and a hand-back: the companion stops commanding
    and requests the FC's hold mode (AUTO.LOITER) until it is confirmed (the
    sequencer does not switch the FC's mode yet; the companion keeps hovering in OFFBOARD);
  - ``slide`` (thesis full mission, DESIGN.md 7): STABILIZE -> RETREAT (from the detection's
    contact point along its planar normal) -> APPROACH (the face Retreat chose, sliding direction
    toward the remaining mission path) -> SLIDE (online wall map) -> wall passed -> RESUME (the
    tracking controller on a reference that rejoins the remaining path beyond the obstacle,
    blended from the last SLIDE command; the reference first goes straight across the wall line
    until the cage is clear of a wall up to ``pipeline.resume_wall_thickness_m`` thick, then to the
    closest point of the path beyond the wall line moved ``pipeline.resume_ahead_m`` along it) -> NOMINAL on a
    new mission reference from the current position through the remaining waypoints. SLIDE's ``reset_to_approach`` goes back to
    APPROACH with a fresh wall map. Escalations (RETREAT stuck/timeout, APPROACH no_contact,
    SLIDE longer than ``pipeline.slide_timeout_s``, a mode without a safe command, no usable contact
    normal) go to HOLD with an ``escalation`` event. Every mode is activated with the previous command (bumpless); every transition is a
    ``mode`` event; the wall map is logged as a ``wall_map`` event when the wall is passed (and
    when it is reset or SLIDE escalates), which ``companion sim`` writes to map.json.

  Wall-map points (SLIDE, while touching: estimated external force along the wall normal above
  APPROACH's ``f_touch_n``): the centre of the cage face in contact, i.e. the vehicle position
  moved by the cage's half size against the wall normal ``n_face`` computed
  from the *measured* yaw and the chosen face (``p - h n_face``, not from the line estimate, so the
  fit is not circular). It is robust: it needs no contact-point estimate from the wrench (whose
  moment arm is noisy for a flat face contact) and with the face square to the wall it lies on the
  wall face. Weight ``w = w_r w_n`` (APPROACH's confidence law), normal hint ``n_face``.

  While sliding, a ``slide_diag`` event every 0.5 s carries SLIDE's diagnostics (yaw error, distance,
  forces, tangential speeds, gains, wall-line angle, offset, confidence and point count).

  With contact handling disabled
  (``--controller baseline``) the estimator and the detector still run and log, but the vehicle
  keeps tracking the mission.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion.config import CompanionConfig, Mission, Vehicle
from companion.contact.geometry import contact_geometry
from companion.contact.impact import ImpactNormalEstimator, ImpactSample
from companion.contact.detector import ContactDetector
from companion.estimation.wrench import WrenchEstimate, WrenchEstimator
from companion.modes.stabilize import APPROACH, HOLD, NOMINAL, RESUME, RETREAT, SLIDE, STABILIZE, Stabilizer
from companion.mission.reference import AccelBudget, MissionReference, RefSample, hold_sample
from companion.modes.slide import Approach, KinState, Resume, Retreat, Slide, closest_point_on_path
from companion.contact.wallmap import WallMap, w_normal, w_rot, wall_normal_from_yaw
from companion.maths.rotations import q_rotate, yaw_of
from companion.mission.sequencer import Phase
from companion.telemetry import TelemetryStore
from companion.maths.vehicle import thrust_curve
from companion.types import AttitudeCommand, Event, StatusText

CALIBRATION_SETTLE_S = 0.3
COMMAND_SETTLE_S = 0.1  # command-model calibration: after the mission start, 5 / K_f (unapplied commands forgotten)
CALIBRATION_PHASES = frozenset({Phase.PRESTREAM, Phase.OFFBOARD})
ACTIVE_PHASES = frozenset({Phase.MISSION, Phase.DONE})


MAX_RETREAT_CONTACTS = 2  # contacts met while retreating that restart it; more: safe hover when stuck


@dataclass(slots=True)

class PipelineOut:
    ref: RefSample | None = None  # replaces the mission reference (HOLD)
    command: AttitudeCommand | None = None  # replaces the tracking controller's output (STABILIZE)
    unsafe: bool = False  # a mode had no safe command: send nothing
    events: list[Event] = field(default_factory=list)
    statustexts: list[StatusText] = field(default_factory=list)
    debug: list[tuple[str, tuple[float, float, float]]] = field(default_factory=list)
    blend: bool = False  # RESUME: the core passes the tracking command through resume_blend()
    new_reference: MissionReference | None = None  # RESUME -> NOMINAL: the core flies this from now on
    handback: str | None = None  # stop commanding, hand the vehicle to the FC's hold mode (reason)


class EscMonitor:
    """Whether ESC telemetry is usable, judged from what arrives (never from the stream request:
    PX4 ACKs an ESC_STATUS interval request as ACCEPTED and, without ESC telemetry, sends nothing).

    Pure: fed with the TelemetryStore's ESC batches and the IMU sample's FC time. A sample of all
    rotors (every batch of 4 present) is *fresh* while its oldest batch is at most
    ``esc_timeout_s`` old. ``state``:

    * ``"full"``: fresh at every IMU sample for ``esc_recover_s`` (hysteresis: it is left at the
      first stale sample and entered again only after that long). Rotor speeds are used.
    * ``"slow"``: ESC data arrive but not fresh at every sample (e.g. UART telemetry at 10 Hz,
      fresh only part of the time, or dropouts).
    * ``"absent"``: nothing for ``esc_absent_s`` (or never).

    Only ``"full"`` data reach the estimator. At 10 Hz a sample is fresh for a fraction of each
    period; switching the moment observer on and off at that rate would restart it every time
    (it needs ~3/K_m to converge) and inject the ESC-vs-command thrust difference as a 10 Hz
    square wave into the force, so a slow stream is treated as absent: the command model, whose
    thrust scale is refined from the accelerometer (which sees the true thrust, so a 10 Hz rpm
    sample adds nothing the free-flight refinement does not already give). ``rate_hz`` is the
    measured arrival rate (EWMA of the intervals, for the log).
    """

    def __init__(self, n_rotors: int, timeout_s: float, recover_s: float, absent_s: float):
        self.n = int(n_rotors)
        self.timeout_s = float(timeout_s)
        self.recover_s = float(recover_s)
        self.absent_s = float(absent_s)
        self.state = "absent"
        # (first ESC index, rotors in that batch of 4); per batch the last message and its
        # rotor speeds, converted once per message (the per-sample path only looks them up)
        self._batches = tuple((i0, min(4, self.n - i0)) for i0 in range(0, self.n, 4))
        self._converted: dict[int, tuple[object, tuple[float, ...]]] = {}
        self._fresh_since: float | None = None
        self._t_last_msg: float | None = None  # newest batch-0 stamp seen
        self._interval_s: float | None = None

    @property
    def rate_hz(self) -> float:
        return 1.0 / self._interval_s if self._interval_s else 0.0

    def update(self, now: float, store: TelemetryStore) -> tuple[float, ...] | None:
        """Rotor speeds (rad/s) when the state is "full", else None."""
        t0 = store.esc_fc_s.get(0)
        if t0 is not None and (self._t_last_msg is None or t0 > self._t_last_msg):
            if self._t_last_msg is not None:
                d = t0 - self._t_last_msg
                self._interval_s = d if self._interval_s is None else self._interval_s + 0.1 * (d - self._interval_s)
            self._t_last_msg = t0
        esc, esc_fc = store.esc, store.esc_fc_s
        out: tuple[float, ...] | None = ()
        oldest = math.inf
        conv = self._converted
        for i0, k in self._batches:
            msg = esc.get(i0)
            t_msg = esc_fc.get(i0)
            if msg is None or t_msg is None:
                out = None
                break
            if t_msg < oldest:
                oldest = t_msg
            c = conv.get(i0)
            if c is None or c[0] is not msg:
                c = conv[i0] = (msg, msg.rotor_speed_rad_s[:k])
            out += c[1]
        fresh = out is not None and now - oldest <= self.timeout_s
        if fresh:
            if self._fresh_since is None:
                self._fresh_since = now
            if self.state == "full" or now - self._fresh_since >= self.recover_s:
                self.state = "full"
                return out
        else:
            self._fresh_since = None
        self.state = ("absent" if self._t_last_msg is None or now - self._t_last_msg > self.absent_s
                      else "slow")
        return None


def _unit3(v) -> tuple[float, float, float]:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (v[0] / n, v[1] / n, v[2] / n) if n > 1e-12 else (0.0, 0.0, 0.0)


class ContactPipeline:
    def __init__(self, vehicle: Vehicle, mission: Mission, cfg: CompanionConfig, *, contact_handling: bool = True,
                 imu_rate_hz: float | None = None):
        self.vehicle = vehicle
        self.cfg = cfg
        self.mission = mission
        self.enabled = contact_handling
        self.n_rotors = len(vehicle.rotors)
        self.estimator = WrenchEstimator(vehicle, cfg.estimator)
        ec = cfg.estimator
        self.esc_monitor = EscMonitor(self.n_rotors, ec.esc_timeout_s, ec.esc_recover_s, ec.esc_absent_s)
        self.thrust_source = "none"  # "esc" | "command": what the force channel uses now (logged on change)
        self._esc_allowed = True  # False after a calibration on the command model (its offsets are for it)
        self._cal_mode: str | None = None  # "esc" | "command": where the hover calibration runs
        self._cal_len = 0.0
        self._mission_t0: float | None = None
        self._hover_logged = math.nan
        self._next_hover_log = -math.inf
        self.detector = ContactDetector(cfg.detector, imu_rate_hz or cfg.streams.highres_imu_hz)
        self.stabilizer = Stabilizer(vehicle, cfg.stabilize, thrust_curve(vehicle))
        self.impact = ImpactNormalEstimator(vehicle.mass_kg, float(vehicle.inertia_kgm2[2]), cfg.impact, vehicle.cage)
        self._pos_seen: float | None = None
        self._acc_offset = (0.0, 0.0, 0.0)  # the hover calibration's force offset / m (m/s^2, FRD)
        self.pcfg = cfg.pipeline
        self.mode = NOMINAL
        self._t_mode = 0.0  # FC time the current mode was entered
        self._hold_handed_back = False
        self._retreat_contacts = 0  # contacts met while retreating in this episode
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
        # slide pipeline (contact_policy "slide")
        self.retreat = Retreat(vehicle, cfg.retreat, self.stabilizer.curve)
        self.approach = Approach(vehicle, cfg.approach, self.stabilizer.curve)
        self.slide = Slide(vehicle, cfg.slide, self.stabilizer.curve)
        self.resume = Resume(vehicle, cfg.resume, self.stabilizer.curve)
        self.wallmap = WallMap(cfg.wall_map)
        self.face_half_m = 0.5 * float(vehicle.cage.size_m[0])
        self._contact_point: tuple[float, float, float] | None = None
        self._contact_normal: tuple[float, float, float] | None = None
        self._z_hold = 0.0
        self._direction = 1
        self._rejoin: RefSample | None = None
        self._rejoin_segment = 0
        self._resume_stage = 0
        self._t_slide = 0.0
        self._mission_ref: MissionReference | None = None
        self.wall_maps = 0
        self._next_slide_diag = -math.inf
        # accelerometer clipping (VIBRATION.clipping_0, cumulative): the count last seen and the
        # count when the current impact was confirmed
        self._clip_seen: int | None = None
        self._clip_at_impact: int | None = None

    # ------------------------------------------------------------------ step
    def step(self, now: float, store: TelemetryStore, phase: Phase, last_cmd: AttitudeCommand | None,
             mission_ref: MissionReference | None = None) -> PipelineOut:
        out = PipelineOut()
        imu, att, pos = store.imu, store.attitude, store.position
        if imu is None or att is None:
            return out
        dt = 0.0 if self._last_t is None else now - self._last_t
        self._last_t = now
        rotors = self.esc_monitor.update(now, store)
        if not self._esc_allowed:
            rotors = None
        v_ned = pos.v_ned if pos is not None else None
        # free flight for the hover-thrust refinement: no contact going on (the detector's last
        # decision) and not in a mode that presses on an obstacle
        det_prev = self.det
        free = (self.mode in (NOMINAL, HOLD, RESUME) and (det_prev is None or not det_prev.in_contact)
                and phase in ACTIVE_PHASES)
        # the FC flies the companion's thrust commands only in MISSION / DONE (FC in OFFBOARD)
        est = self.estimator.update(now, imu.acc_frd, imu.gyro_frd, att.q_ned_frd, v_ned, rotors,
                                    last_cmd.thrust_n if last_cmd is not None else None, free,
                                    command_applied=phase in ACTIVE_PHASES)
        self.est = est
        self._log_thrust_source(now, est, out)
        if self._cal_state == "done" and est.source == "command" and now >= self._next_hover_log:
            h = self.stabilizer.curve.normalized(self.estimator.hover_thrust_n())
            if not abs(h - self._hover_logged) < 0.005:  # a hover_thrust event when it moved by 0.5 % (at most 1 Hz)
                self._hover_logged, self._next_hover_log = h, now + 1.0
                out.events.append(Event(now, "hover_thrust", f"hover thrust {100.0 * h:.1f} %", self._esc_info()))
        self._calibrate(now, phase, out)
        if phase not in ACTIVE_PHASES or self._cal_state != "done":
            return out
        det = self.detector.update(est)
        self.det = det
        if pos is not None and est.valid:
            # the accelerometer less its hover-calibrated offset (the force block's offset / m; its
            # x/y part is the bias), for the impact's pre-impact velocity filter
            acc, off = imu.acc_frd, self._acc_offset
            acc = (acc[0] - off[0], acc[1] - off[1], acc[2] - off[2])
            new_pos = store.position_fc_s != self._pos_seen
            self._pos_seen = store.position_fc_s
            self.impact.push(ImpactSample(dt, est.f_ext_frd, est.m_ext_frd, est.f_raw_frd, pos.v_ned, new_pos, acc,
                                          imu.gyro_frd, att.q_ned_frd, est.moment_source == "esc"))
        vib = store.vibration
        if vib is not None and vib.clipping[0] != self._clip_seen:
            self._on_clipping(now, vib.clipping[0], out)
        if det.onset:
            self._on_contact(now, est, det, store, out)
        elif det.ended:
            out.events.append(Event(now, "contact_end", "contact ended", {"mode": self.mode}))
        if self.impact.running:
            res = self.impact.update(now)
            if res is not None:
                self._on_impact_normal(now, res, out)
        if now >= self._next_report:
            self._next_report = now + self._report_period
            out.debug.append(("f_ext", est.f_ext_frd))
            out.debug.append(("m_ext", est.m_ext_frd))
        if self.enabled and pos is not None:
            self._modes(now, dt, store, last_cmd, out, mission_ref)
        return out

    def _esc_info(self) -> dict:
        mon = self.esc_monitor
        est = self.estimator
        return {"thrust_source": self.thrust_source, "esc_state": mon.state, "esc_rate_hz": round(mon.rate_hz, 2),
                "hover_thrust_n": est.hover_thrust_n(), "hover_thrust_norm": self.stabilizer.curve.normalized(
                    est.hover_thrust_n()), "thrust_scale": est.thrust_scale}

    def _log_thrust_source(self, now: float, est: WrenchEstimate, out: PipelineOut) -> None:
        """A ``thrust_source`` event when the force channel's thrust source changes, and a STATUSTEXT
        when that happens after the hover calibration."""
        if est.source not in ("esc", "command") or est.source == self.thrust_source:
            return
        prev, self.thrust_source = self.thrust_source, est.source
        mon = self.esc_monitor
        if est.source == "esc":
            why = f"ESC telemetry fresh ({mon.rate_hz:.0f} Hz)"
        elif not self._esc_allowed:
            why = "calibrated on the command model"
        else:
            why = f"ESC telemetry {mon.state}" + (f" ({mon.rate_hz:.0f} Hz)" if mon.state == "slow" else "")
        info = self._esc_info()
        out.events.append(Event(now, "thrust_source", f"thrust from {est.source}: {why}", {
            **info, "prev": prev, "why": why, "moment_channel": "observer" if est.source == "esc" else "gyro"}))
        if self._cal_state != "done":
            return  # before the calibration only the event: the calibration's STATUSTEXT says what is flown
        if est.source == "esc":
            out.statustexts.append(StatusText(6, f"thrust from ESC rpm ({mon.rate_hz:.0f} Hz)"[:50]))
        else:
            out.statustexts.append(StatusText(4, f"ESC telem {mon.state}: thrust from cmd"[:50]))

    def _calibrate(self, now: float, phase: Phase, out: PipelineOut) -> None:
        """The hover calibration. With fresh ESC data (monitor "full"): a ``calibration_s`` window
        in PRESTREAM / OFFBOARD, after ``CALIBRATION_SETTLE_S`` of hover. Without: the command
        model can only be calibrated while the FC flies the companion's commands, i.e. from
        MISSION on (before, PX4 flies its own takeoff / hold thrust and the companion's prestream
        commands are not applied), so the window (``estimator.command_calibration_s``) starts
        ``COMMAND_SETTLE_S`` after the mission starts (the force filter forgets the unapplied
        commands) and the detector is armed when it ends. An ESC window that lost its ESC data
        (too few ESC samples, no applied commands) is retried once that way."""
        if self._cal_state == "done":
            return
        if self._cal_state == "idle":
            if self._cal_mode is None and phase in CALIBRATION_PHASES:
                self._cal_mode = "esc" if (self.esc_monitor.state == "full" and self._esc_allowed) else "command"
            if self._cal_mode is None and phase in ACTIVE_PHASES:
                self._cal_mode = "command"  # no hover before the mission was seen
            if self._cal_mode == "esc" and phase in CALIBRATION_PHASES:
                if self._hover_t0 is None:
                    self._hover_t0 = now
                if now - self._hover_t0 >= CALIBRATION_SETTLE_S:
                    self.estimator.calibration_start(now)
                    self._cal_state, self._cal_t0 = "running", now
                    self._cal_len = self.cfg.estimator.calibration_s
            elif self._cal_mode == "command" and phase in ACTIVE_PHASES:
                if self._mission_t0 is None:
                    self._mission_t0 = now
                if now - self._mission_t0 >= COMMAND_SETTLE_S:
                    self.estimator.calibration_start(now)
                    self._cal_state, self._cal_t0 = "running", now
                    self._cal_len = self.cfg.estimator.command_calibration_s
        if self._cal_state == "running" and (now - self._cal_t0 >= self._cal_len
                                             or (self._cal_mode == "esc" and phase in ACTIVE_PHASES)):
            cal = self.estimator.calibration_finish(now)
            if not cal.ok and self._cal_mode == "esc" and cal.thrust_source == "command":
                # the ESC data went away during the window: calibrate the command model in MISSION
                self._cal_mode, self._cal_state = "command", "idle"
                out.events.append(Event(now, "calibration_retry", "ESC telemetry lost in the hover calibration: "
                                        "calibrating the command model in the mission", {
                                            "message": cal.message, **self._esc_info()}))
                return
            if cal.ok and cal.thrust_source == "command":
                self._esc_allowed = False  # the offsets and thresholds are the command model's: keep it
            self.detector.set_noise(cal)
            off, mass = cal.force_offset_frd, self.vehicle.mass_kg
            self._acc_offset = (off[0] / mass, off[1] / mass, off[2] / mass)
            self._cal_state = "done"
            fa = self.detector.implied_false_alarm_rate_per_h()
            out.events.append(Event(now, "calibration", "hover calibration done", {
                "force_offset_frd": list(cal.force_offset_frd), "moment_offset_frd": list(cal.moment_offset_frd),
                "thrust_ratio": cal.thrust_ratio, "samples": cal.samples,
                "threshold_force": self.detector.threshold_force, "threshold_moment": self.detector.threshold_moment,
                "method": self.cfg.detector.method, "implied_false_alarms_per_h": fa,
                "k_force_1_s": list(self.cfg.estimator.k_force_1_s),
                "k_moment_1_s": list(self.cfg.estimator.k_moment_1_s),
                "ok": cal.ok, "message": cal.message, "calibration_source": cal.thrust_source,
                "samples_esc": cal.n_samples_esc, "samples_command": cal.n_samples_command,
                "force_cov_diag": [cal.force_cov[i][i] for i in range(3)],
                "moment_cov_diag": [cal.moment_cov[i][i] for i in range(3)],
                "moment_detection": cal.thrust_source == "esc" or not cal.ok, **self._esc_info()}))
            if cal.ok and cal.thrust_source == "command":
                out.statustexts.append(StatusText(4, f"no ESC telem: hover thrust {100.0 * self._esc_info()['hover_thrust_norm']:.0f}%"
                                                  f", force only"[:50]))
            elif not cal.ok:
                out.statustexts.append(StatusText(4, "hover calibration failed: fixed thresholds"))

    def _on_contact(self, now: float, est: WrenchEstimate, det, store: TelemetryStore, out: PipelineOut) -> None:
        self.contacts += 1
        pos, att = store.position, store.attitude
        geo = None
        if pos is not None:
            geo = contact_geometry(est.f_hp_frd, est.m_hp_frd, self.vehicle.cage, pos.p_ned, att.q_ned_frd,
                                   face_margin_m=self.pcfg.face_normal_margin_m, mu_max=self.impact.cfg.mu_max)
        normal = list(geo.normal_ned) if geo and geo.ok else None
        f_hat = q_rotate(store.attitude.q_ned_frd, _unit3(est.f_hp_frd)) if geo and geo.ok else None
        if normal is not None and self.cfg.contact_normal == "planar":
            h = math.hypot(normal[0], normal[1])
            normal = [normal[0] / h, normal[1] / h, 0.0] if h > 1e-6 else None
        # the contact the slide pipeline starts from: a first one, or one met while retreating (which
        # restarts STABILIZE/RETREAT from it, _modes)
        fresh = self.mode == NOMINAL or (self.mode == RETREAT and self._retreat_contacts < MAX_RETREAT_CONTACTS)
        if fresh:
            self._clip_at_impact = self._clip_seen
            self._contact_point = tuple(geo.point_ned) if geo and geo.ok else None
            self._contact_normal = tuple(normal) if normal is not None else None
            if normal is not None and f_hat is not None and pos is not None and self.cfg.contact_normal == "planar":
                p = pos.p_ned  # refine the normal once the impulse is over (companion.contact.impact)
                self.impact.start(now, (geo.point_ned[0] - p[0], geo.point_ned[1] - p[1]), (f_hat[0], f_hat[1]),
                                  (normal[0], normal[1]) if geo.normal_method == "face" else None)
        f = est.f_ext_frd
        fmag = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
        data = {"channel": det.channel, "f_ext_frd": list(est.f_ext_frd), "m_ext_frd": list(est.m_ext_frd),
                "stat_force": det.stat_force, "stat_moment": det.stat_moment, "mode": self.mode,
                "point_ned": list(geo.point_ned) if geo and geo.ok else None,
                "normal_ned": normal,
                "face": geo.face if geo else "", "method": geo.method if geo else "",
                "normal_method": geo.normal_method if geo else "", "source": est.source,
                "moment_source": est.moment_source}
        out.events.append(Event(now, "contact", f"contact #{self.contacts} ({det.channel}), |F| {fmag:.1f} N", data))
        face = f" face {geo.face}" if geo and geo.face else ""
        out.statustexts.append(StatusText(4, f"contact {det.channel} {fmag:.0f}N{face}"[:50]))

    def _on_clipping(self, now: float, count: int, out: PipelineOut) -> None:
        """The FC's accelerometer clipping count changed: log it, and say so on the ground station
        when it rose (an impact beyond the accelerometer's range: its force direction and size are
        distorted, the detection is not)."""
        prev, self._clip_seen = self._clip_seen, count
        if prev is None or count <= prev:
            return
        out.events.append(Event(now, "accel_clipping", f"accelerometer clipping +{count - prev}", {
            "count": count, "delta": count - prev, "mode": self.mode}))
        out.statustexts.append(StatusText(4, f"accel clipping +{count - prev}"[:50]))

    def _clipped_since_impact(self) -> bool:
        return self._clip_at_impact is not None and self._clip_seen is not None and self._clip_seen > self._clip_at_impact

    def _on_impact_normal(self, now: float, res, out: PipelineOut) -> None:
        """The impact window ended (:mod:`companion.contact.impact`): log the refined normal and use it for
        RETREAT/APPROACH if the slide pipeline has not left STABILIZE yet."""
        n = res.normal_xy
        usable = math.isfinite(n[0] + n[1]) and math.hypot(n[0], n[1]) > 0.5
        out.events.append(Event(now, "contact_normal", f"impact normal: {res.method} ({res.why}), "
                                f"{res.rotation_deg:+.1f} deg from the force", {
                                    "normal_ned": [n[0], n[1], 0.0] if usable else None, "method": res.method,
                                    "why": res.why, "rotation_deg": res.rotation_deg,
                                    "v_contact_pre_ned": list(res.v_contact_pre_xy),
                                    "v_contact_post_ned": list(res.v_contact_post_xy),
                                    "impulse_ned_n_s": list(res.impulse_xy_n_s),
                                    "angular_impulse_z_nms": res.angular_impulse_z_nms,
                                    "contact_point_frd": _list_or_none(res.contact_point_frd),
                                    "raw_impulse_ned_n_s": _list_or_none(res.raw_impulse_ned_n_s),
                                    "omega_post_frd": _list_or_none(res.omega_post_frd),
                                    "accel_clipped": self._clipped_since_impact(), "mode": self.mode}))
        if usable and self.mode == STABILIZE:
            self._contact_normal = (n[0], n[1], 0.0)

    def _modes(self, now: float, dt: float, store: TelemetryStore, last_cmd: AttitudeCommand | None,
               out: PipelineOut, mission_ref: MissionReference | None = None) -> None:
        pos, att = store.position, store.attitude
        det = self.det
        est = self.est
        omega = att.omega_frd
        state = KinState(pos.p_ned, pos.v_ned, att.q_ned_frd, omega)
        if self.mode == NOMINAL and det is not None and det.onset:
            self._set_mode(now, STABILIZE, out, "contact confirmed")
            self.stabilizer.activate(now, pos.p_ned, att.q_ned_frd, last_cmd)
            self._retreat_contacts = 0
        elif (self.mode == RETREAT and det is not None and det.onset
              and self._retreat_contacts < MAX_RETREAT_CONTACTS):
            # backing off along the normal ran into something: that normal was wrong (an impact seen through
            # lost samples, a corner) or there is a second obstacle. This contact's own point and normal
            # (just estimated) replace it: STABILIZE, then RETREAT from here
            self._retreat_contacts += 1
            self._set_mode(now, STABILIZE, out, "contact while retreating: the contact normal is taken afresh",
                           {"retreat_contacts": self._retreat_contacts})
            self.stabilizer.activate(now, pos.p_ned, att.q_ned_frd, last_cmd)
        if self.mode == STABILIZE:
            cmd = self.stabilizer.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd)
            if cmd is None:
                out.unsafe = True
                return
            out.command = cmd
            if self.stabilizer.stable(now, att.q_ned_frd, att.omega_frd):
                policy = self.mission.contact_policy
                if policy == "slide" and self._start_retreat(now, state, cmd, out):
                    pass
                else:
                    if policy == "abort":
                        out.events.append(Event(now, "abort", "contact policy abort: handing back to the FC",
                                                {"mode": STABILIZE}))
                        out.handback = "contact policy abort"
                    self._to_hold(now, pos.p_ned, att.q_ned_frd, out, "stable: tilt and rates within bounds")
                    return
        if self.mode == RETREAT:
            cmd, diag = self.retreat.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd, omega, est)
            if cmd is None or diag.status in ("stuck", "timeout", "failed"):
                self._escalate(now, pos.p_ned, att.q_ned_frd, out, f"retreat {diag.status if cmd else 'no command'}")
                return
            out.command = cmd
            if diag.status == "done":
                self._start_approach(now, state, cmd, out, self.retreat.n, self.retreat.face,
                                     "retreat done: clear of the obstacle, face square")
        if self.mode == APPROACH:
            cmd, diag = self.approach.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd, omega, est)
            if (cmd is None or diag.status in ("no_contact", "failed")
                    or now - self._t_mode > self.pcfg.approach_timeout_s):
                why = "no command" if cmd is None else diag.status if diag.status in ("no_contact", "failed") \
                    else f"not ready to slide after {self.pcfg.approach_timeout_s:.0f} s"
                self._escalate(now, pos.p_ned, att.q_ned_frd, out, f"approach: {why}")
                return
            out.command = cmd
            if diag.status == "ready":
                self._start_slide(now, state, cmd, out)
        if self.mode == SLIDE:
            self._map_point(now, pos.p_ned, pos.v_ned, att.q_ned_frd, omega)
            cmd, diag = self.slide.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd, omega, est,
                                          self.wallmap.line())
            if cmd is None or now - self._t_slide > self.pcfg.slide_timeout_s:
                self._escalate(now, pos.p_ned, att.q_ned_frd, out,
                               "slide: no command" if cmd is None else "slide: wall end not found in time")
                return
            out.command = cmd
            if now >= self._next_slide_diag:
                self._next_slide_diag = now + 0.5
                ln = self.wallmap.line()
                out.events.append(Event(now, "slide_diag", "slide", {
                    "e_psi_deg": math.degrees(diag.e_psi), "dist_m": diag.dist_m, "d_ref_m": diag.d_ref_m,
                    "f_n": diag.f_n, "f_t": diag.f_t, "v_t_target": diag.v_t_target, "v_t_cmd": diag.v_t_cmd,
                    "alpha_psi": diag.alpha_psi, "alpha_n": diag.alpha_n, "status": diag.status,
                    "confidence": ln.confidence if ln else None, "theta_deg": math.degrees(ln.theta_rad) if ln else None,
                    "offset_m": ln.offset_m if ln else None, "n_points": self.wallmap.n_points}))
            if diag.status == "reset_to_approach":
                self._log_map(now, out, "reset")
                line = self.wallmap.line()
                n = line.n_xy if line is not None else self.approach.n
                self._start_approach(now, state, cmd, out, n, self.slide.face,
                                     f"yaw deviation {math.degrees(diag.e_psi):.0f} deg: wall estimate reset")
            elif diag.status == "passed":
                self._log_map(now, out, "passed")
                self._start_resume(now, state, cmd, out, mission_ref)
        if self.mode == RESUME and now - self._t_mode > self.pcfg.resume_timeout_s:
            self._escalate(now, pos.p_ned, att.q_ned_frd, out,
                           f"resume: path not rejoined after {self.pcfg.resume_timeout_s:.0f} s")
            return
        if self.mode == RESUME:
            if self.resume.done() and self._resume_stage == 2:
                self._finish_resume(now, pos.p_ned, att.q_ned_frd, out)
            else:
                rp = self._resume_target(now, pos.p_ned, yaw_of(att.q_ned_frd), out)
                out.ref = self.resume.resume_reference(pos.p_ned, rp, dt)
                out.blend = True
        if self.mode == HOLD:
            out.ref = self._hold
            if now - self._t_mode > self.pcfg.hold_timeout_s and not self._hold_handed_back:
                self._hold_handed_back = True
                out.events.append(Event(now, "escalation", f"HOLD: safe hover for {self.pcfg.hold_timeout_s:.0f} s "
                                        "(mission not resumed): handing back to the FC", {"mode": HOLD}))
                out.handback = f"safe hover for {self.pcfg.hold_timeout_s:.0f} s"

    def resume_blend(self, now: float, dt: float, store: TelemetryStore,
                     tracking_cmd: AttitudeCommand | None) -> AttitudeCommand | None:
        """RESUME: the blend of the last SLIDE command and the tracking controller's command on the
        resume reference (None: no safe command)."""
        pos, att = store.position, store.attitude
        cmd, _ = self.resume.update(now, dt, pos.p_ned, pos.v_ned, att.q_ned_frd, att.omega_frd, self.est,
                                    None, tracking_cmd)
        return cmd

    # ------------------------------------------------------------------ slide pipeline transitions
    def _start_retreat(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut) -> bool:
        p = state.p_ned
        point = self._contact_point
        n = self._contact_normal
        if n is None:
            out.events.append(Event(now, "escalation", "no usable contact normal: hold", {"mode": STABILIZE}))
            return False
        if point is None:  # no contact point: the cage face centre toward the obstacle
            point = (p[0] - self.face_half_m * n[0], p[1] - self.face_half_m * n[1], p[2])
        self._z_hold = p[2]
        if not self.retreat.activate(now, state, prev, point, n, self._z_hold):
            out.events.append(Event(now, "escalation", "retreat could not start: hold", {"mode": STABILIZE}))
            return False
        self._set_mode(now, RETREAT, out, "stable: tilt and rates within bounds", {
            "contact_point_ned": list(point), "normal_ned": list(n), "face": self.retreat.face,
            "yaw_target_deg": math.degrees(self.retreat.yaw_target)})
        return True

    def _slide_direction(self, p_ned, n_xy) -> int:
        """+1 / -1 along t = (-n_y, n_x) toward the remaining mission path (the final waypoint). When the
        final waypoint lies (within 0.1 m) straight behind the wall, nothing tells which way is shorter:
        +1 (documented tie-break)."""
        fp = self.mission.waypoints[-1].position_m
        tx, ty = -n_xy[1], n_xy[0]
        a = tx * (fp[0] - p_ned[0]) + ty * (fp[1] - p_ned[1])
        if abs(a) < 0.1:
            return 1
        return 1 if a > 0.0 else -1

    def _start_approach(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut,
                        n_xy, face: str, why: str) -> None:
        self._direction = self._slide_direction(state.p_ned, n_xy)
        if not self.approach.activate(now, state, prev, n_xy, self._direction, face, self._z_hold):
            self._escalate(now, state.p_ned, state.q_ned_frd, out, "approach could not start")
            return
        self._set_mode(now, APPROACH, out, why, {"normal_ned": [n_xy[0], n_xy[1], 0.0], "face": face,
                                                  "direction": self._direction})

    def _face_point(self, p_ned, q_ned_frd, face: str) -> tuple[tuple[float, float, float], tuple[float, float]]:
        n = wall_normal_from_yaw(yaw_of(q_ned_frd), face)
        h = self.face_half_m
        return (p_ned[0] - h * n[0], p_ned[1] - h * n[1], p_ned[2]), n

    def _start_slide(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut) -> None:
        ap = self.approach
        n = ap.wall_normal()
        self.wallmap.reset()
        h = self.face_half_m
        p = state.p_ned
        point = (p[0] - h * n[0], p[1] - h * n[1])
        self.wallmap.init_prior(n, point, 1.0, now)
        self.wallmap.set_direction(self._direction)
        line = self.wallmap.line()
        if line is None or not self.slide.activate(now, state, prev, line, (0.0, 0.0), ap.face, self._z_hold,
                                                   self._direction * (1 if (line.t_xy[0] * -n[1] + line.t_xy[1] * n[0])
                                                                      >= 0.0 else -1)):
            self._escalate(now, p, state.q_ned_frd, out, "slide could not start")
            return
        self._t_slide = now
        self._set_mode(now, SLIDE, out, f"approach ready: sum w {ap.sum_w:.0f}", {
            "wall_yaw_deg": math.degrees(ap.wall_yaw()) if ap.wall_yaw() is not None else None,
            "normal_ned": [n[0], n[1], 0.0], "point_ned": [point[0], point[1], p[2]], "direction": self._direction})

    def _map_point(self, now: float, p_ned, v_ned, q_ned_frd, omega) -> None:
        line = self.wallmap.line()
        est = self.est
        if line is None or est is None or not est.valid:
            return
        f = est.f_ext_frd
        fn = q_rotate(q_ned_frd, f)
        f_n = line.n_xy[0] * fn[0] + line.n_xy[1] * fn[1]
        if not f_n > self.approach.cfg.f_touch_n:
            return
        c = self.approach.cfg
        v_n = line.n_xy[0] * v_ned[0] + line.n_xy[1] * v_ned[1]
        w = w_rot(omega[2], c.k_r_s_rad) * w_normal(v_n, c.k_n_s_m, c.v0_m_s)
        point, n_face = self._face_point(p_ned, q_ned_frd, self.slide.face)
        if abs(math.atan2(n_face[0] * line.n_xy[1] - n_face[1] * line.n_xy[0],
                          n_face[0] * line.n_xy[0] + n_face[1] * line.n_xy[1])) > self.pcfg.map_face_align_rad:
            return  # face not flush (e.g. turned by a contact at the wall end): its centre is off the wall
        self.wallmap.add(now, point, w, n_face)

    def _log_map(self, now: float, out: PipelineOut, why: str) -> None:
        self.wall_maps += 1
        d = self.wallmap.to_dict()
        d["reason"] = why
        out.events.append(Event(now, "wall_map", f"wall map #{self.wall_maps} ({why})", d))

    def _start_resume(self, now: float, state: KinState, prev: AttitudeCommand | None, out: PipelineOut,
                      mission_ref: MissionReference | None) -> None:
        p = state.p_ned
        yaw = yaw_of(state.q_ned_frd)
        if mission_ref is None:
            self._escalate(now, p, state.q_ned_frd, out, "no mission reference to resume")
            return
        self._mission_ref = mission_ref
        # stage 1: straight across the wall line until the whole cage is beyond the (assumed) wall
        # thickness, so the way to the path cannot clip the wall end; stage 2: the rejoin point
        line = self.wallmap.line()
        n = line.n_xy if line is not None else self.approach.n
        d = line.signed_distance(p) if line is not None else 0.0
        go = max(0.0, d + 2.0 * self.face_half_m + self.pcfg.resume_wall_thickness_m)
        clear = (p[0] - go * n[0], p[1] - go * n[1], self._z_hold)
        self._resume_stage = 1
        self._rejoin = hold_sample(clear, yaw)
        self.resume.activate(now, state, prev)
        self._set_mode(now, RESUME, out, "wall passed", {"clear_ned": list(clear)})

    def _rejoin_point(self, p_ned, mission_ref: MissionReference) -> tuple[tuple[float, float, float], int]:
        """The rejoin point: the closest point of the mission path *beyond the obstacle* (a cage half
        size plus the assumed wall thickness behind the mapped wall line, path sampled every 5 cm),
        moved ``pipeline.resume_ahead_m`` along its segment; without a wall line or such a point, the closest
        point of the whole path (:func:`companion.modes.slide.closest_point_on_path`)."""
        line = self.wallmap.line()
        fallback = closest_point_on_path(p_ned, mission_ref, 0, self.pcfg.resume_ahead_m)
        if line is None:
            return fallback
        d_clear = -(self.face_half_m + self.pcfg.resume_wall_thickness_m)
        best: tuple[float, int, float] | None = None
        for i, sg in enumerate(mission_ref.segments):
            k_max = max(1, math.ceil(sg.length / 0.05))
            for k in range(k_max + 1):
                a = sg.length * k / k_max
                pt = (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2])
                if line.signed_distance(pt) > d_clear:
                    continue
                dd = math.dist(p_ned, pt)
                if best is None or dd < best[0]:
                    best = (dd, i, a)
        if best is None:
            return fallback
        _, i, a = best
        sg = mission_ref.segments[i]
        a = min(a + self.pcfg.resume_ahead_m, sg.length)
        return (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2]), i

    def _resume_target(self, now: float, p_ned, yaw: float, out: PipelineOut) -> RefSample:
        if self._resume_stage == 1 and math.dist(p_ned, self._rejoin.p_ned) < 2.0 * self.resume.cfg.rejoin_tol_m:
            point, seg = self._rejoin_point(p_ned, self._mission_ref)
            self._rejoin_segment = seg
            wp_yaw = self.mission.waypoints[min(seg, len(self.mission.waypoints) - 1)].yaw_rad
            self._rejoin = hold_sample(point, yaw if wp_yaw is None else wp_yaw, seg)
            self._resume_stage = 2
            self.resume.retarget()
            out.events.append(Event(now, "resume", "clear of the wall: rejoining the path",
                                    {"rejoin_ned": list(point), "segment": seg}))
        return self._rejoin

    def _finish_resume(self, now: float, p_ned, q_ned_frd, out: PipelineOut) -> None:
        wps = self.mission.waypoints[min(self._rejoin_segment, len(self.mission.waypoints) - 1):]
        remaining = self.mission.model_copy(update={"waypoints": list(wps)})
        ref = MissionReference(remaining, p_ned, yaw_of(q_ned_frd), now,
                               AccelBudget.for_vehicle(self.vehicle, self.cfg.tracking))
        out.new_reference = ref
        self._set_mode(now, NOMINAL, out, "rejoined the mission path", {
            "waypoints_left": len(wps), "duration_s": ref.duration_s})

    def reset_after_failsafe(self, now: float) -> list[Event]:
        """The companion takes the vehicle back after a telemetry failsafe: whatever mode the contact
        handling was in is over (the FC held the vehicle meanwhile); back to NOMINAL, the hover
        calibration and the wall map kept."""
        self._hold_handed_back = False
        if self.mode == NOMINAL:
            return []
        out = PipelineOut()
        self._set_mode(now, NOMINAL, out, "telemetry failsafe recovered: the contact handling starts afresh")
        return out.events

    def _to_hold(self, now: float, p_ned, q_ned_frd, out: PipelineOut, why: str) -> None:
        self._hold = hold_sample(p_ned, yaw_of(q_ned_frd))
        self._set_mode(now, HOLD, out, why)
        out.command = None
        out.ref = self._hold

    def _escalate(self, now: float, p_ned, q_ned_frd, out: PipelineOut, why: str) -> None:
        if self.mode == SLIDE:
            self._log_map(now, out, "escalation")
        out.events.append(Event(now, "escalation", f"{self.mode}: {why}: safe hover", {"mode": self.mode}))
        out.statustexts.append(StatusText(4, f"contact: {why[:30]}, hold"))
        self._to_hold(now, p_ned, q_ned_frd, out, why)

    def _set_mode(self, now: float, mode: str, out: PipelineOut, why: str, data: dict | None = None) -> None:
        out.events.append(Event(now, "mode", f"{self.mode} -> {mode}: {why}",
                                {"mode": mode, "prev": self.mode, **(data or {})}))
        self.mode = mode
        self._t_mode = now


def _list_or_none(v) -> list | None:
    return None if v is None else list(v)
