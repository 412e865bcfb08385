"""Per-IMU-sample contact pipeline: estimator -> detector -> contact geometry -> mode manager. Pure.

Owned and stepped by :class:`companion.core.CompanionCore`:

- the ESC stream is judged from what arrives (:class:`companion.estimation.esc_monitor.EscMonitor`:
  "full" / "slow" / "absent"); only "full" rotor speeds reach the estimator, otherwise it flies the
  command model;
- the hover calibration (:class:`companion.modes.calibration.HoverCalibration`) arms the detector;
- from the start of the mission every sample updates the estimate and the detector; a confirmed
  onset computes the contact point and normal (refined once the impulse is over,
  :mod:`companion.contact.impact`) and, with contact handling enabled, the mode manager
  (:class:`companion.modes.manager.ModeManager`, tables in :mod:`companion.modes.transitions`)
  replaces the reference or the command, hands the core a blend for the tracking command (RESUME) or
  a new mission reference (RESUME -> NOMINAL).

With contact handling disabled (``--controller baseline``) the estimator and the detector still run
and log, but the vehicle keeps tracking the mission.
"""

from __future__ import annotations

import math
from collections import deque

from companion.config import CompanionConfig, Mission, Vehicle
from companion.contact.detector import ContactDetector
from companion.contact.geometry import contact_geometry, support_point_ned
from companion.contact.impact import ImpactNormalEstimator, ImpactSample
from companion.contact.velocity_jump import VelocityJump
from companion.types import MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_TAKEOFF, AttitudeCommand
from companion.estimation.disturbance import PreflightNoise, WindCap, WorldDisturbance
from companion.estimation.esc_monitor import EscMonitor
from companion.estimation.wrench import WrenchEstimate, WrenchEstimator
from companion.telemetry import TelemetryStore
from companion.maths.vectors import unit3_or_zero, unit_xy
from companion.maths.vehicle import drag_per_mass, vehicle_scale
from companion.maths.rotations import Quat, Vec3, q_rotate
from companion.mission.reference import MissionReference
from companion.mission.sequencer import Phase
from companion.types import Event
from companion.modes import events
from companion.modes.calibration import ACTIVE_PHASES, HoverCalibration
from companion.modes.interface import ContactMode, ModeInputs, PipelineOut
from companion.modes.manager import ModeManager

MIN_HORIZONTAL_NORMAL = 1e-6  # a planar contact normal needs at least this horizontal part (of a unit normal)
HELD_FORCE_SIGMAS = 3.0  # a held contact's normal is its force's direction beyond this many free-flight stds
MIN_NORMAL_NORM = 0.5  # the refined impact normal (a unit vector when the refinement worked) is used above this
_ZERO3 = (0.0, 0.0, 0.0)
_FREE_MODES = frozenset({ContactMode.NOMINAL, ContactMode.HOLD, ContactMode.RESUME})  # not pressing on an obstacle
# the world disturbance is learned (out of contact) in these: RETREAT too, which flies away from the obstacle. The
# disturbance held from before the impact carries the drag model's error at the cruise speed; backing off at
# 0.5 m/s, what changed of it read as a contact (19 of the 32 false positives of the campaign's seed 1 were in
# RETREAT, all on the force channel). Not APPROACH or SLIDE: their touches are lighter than the detector's
# threshold and would be learned away (APPROACH learns only while its face is clear of the contact point's plane:
# Approach.clear, approach.learn_gap_cage)
_LEARNING_MODES = _FREE_MODES | {ContactMode.RETREAT}
# RETREAT learns the disturbance, but not beyond this many of the contact modes' free-air force stds (plus the drag
# model's error, estimator.disturbance_margin_mg) against its direction from the one held when it began: a force that
# pushes a retreating vehicle back harder than gusts do is an obstacle behind it, and learned as wind it was counteracted
# (RETREAT's feed-forward) and hidden from the detector (seed 2's r032: 14 N of a branch learned in a second while the X8
# pushed on into it and rolled over)
RETREAT_LEARN_SIGMAS = 3.0
# back in a learning mode, the detector keeps the held disturbance's floor for this many disturbance time constants
# (plus its delay): the disturbance learned before the contact is off by what the gusts did meanwhile
NOISE_SETTLE_TAUS = 3.0
# before the hover calibration ends the flight noise is learned in these phases while the FC says the vehicle is
# in the air (EXTENDED_SYS_STATE: taking off or in the air), PX4 flying its takeoff and hold (PreflightNoise), after
# this many disturbance time constants in the air
PREFLIGHT_PHASES = frozenset({Phase.TAKEOFF, Phase.PRESTREAM, Phase.OFFBOARD, Phase.MISSION})
PREFLIGHT_SETTLE_TAUS = 3.0
# PX4's EXTENDED_SYS_STATE (mavlink/streams/EXTENDED_SYS_STATE.hpp): TAKEOFF and IN_AIR only once its land detector
# says the vehicle is not landed
_AIRBORNE = frozenset({MAV_LANDED_STATE_IN_AIR, MAV_LANDED_STATE_TAKEOFF})


class ContactPipeline:
    def __init__(self, vehicle: Vehicle, mission: Mission, cfg: CompanionConfig, *, contact_handling: bool = True,
                 imu_rate_hz: float | None = None):
        self.vehicle = vehicle
        self.cfg = cfg
        self.enabled = contact_handling
        self.estimator = WrenchEstimator(vehicle, cfg.estimator)
        ec = cfg.estimator
        self.esc_monitor = EscMonitor(len(vehicle.rotors), ec.esc_timeout_s, ec.esc_recover_s, ec.esc_absent_s)
        self.scale = vehicle_scale(vehicle)
        self.detector = ContactDetector(cfg.detector, imu_rate_hz or cfg.streams.highres_imu_hz, self.scale)
        # learned with a delay longer than a confirmation takes at any IMU rate (n_consecutive samples at 50 Hz)
        self.disturbance = WorldDisturbance(cfg.estimator.disturbance_tau_s, cfg.estimator.disturbance_delay_s,
                                            cfg.detector.flight_noise_tau_s)
        self._ff_deadband_n = cfg.estimator.disturbance_ff_deadband_mg * self.scale.weight_n
        self._next_noise_t = -math.inf
        self._f_noise_n = 0.0  # N: WorldDisturbance.sigma_contact_h, refreshed every flight_noise_period_s
        self._noise_learning = True  # the detector's floors are the learning modes' (else the held disturbance's)
        self._noise_settle_until = -math.inf  # FC time the floors return to the free-flight residual's
        self._noise_logged: tuple[float, float, float] | None = None  # the floors of the last flight_noise event
        self._noise_hist: deque[tuple[float, float, float]] = deque()  # (t, sigma_h, sigma_v), flight_noise_hold_s
        self.velocity_jump = VelocityJump(cfg.detector.velocity_jump_m_s)
        self._raw_est: WrenchEstimate | None = None  # this sample's estimate before the disturbance is removed
        self._vj_pos_seen: float | None = None
        ec = cfg.estimator
        self.preflight = PreflightNoise(vehicle.mass_kg, ec.disturbance_tau_s, ec.k_force_1_s[0],
                                        PREFLIGHT_SETTLE_TAUS * ec.disturbance_tau_s)
        self._preflight_used: tuple[float, float] | None = None  # (std N, s) taken at the calibration: logged once
        # the vertical gust force per horizontal one, squared, at hover: the vehicle file's linear drag (N per m/s of
        # air speed) vertically over horizontally (rotor drag included), the turbulence taken as isotropic (sigma_w =
        # sigma_u: the low-altitude Dryden model's vertical gusts are weaker, so this errs toward the higher floor);
        # 0 for a vehicle with no vertical linear drag (its vertical gust force is second order at hover)
        dpm = drag_per_mass(vehicle)
        c_h = dpm.rotor_1_s + 0.5 * (dpm.body_linear_1_s[0] + dpm.body_linear_1_s[1])
        self._gust_v_per_h2 = (dpm.body_linear_1_s[2] / c_h) ** 2 if c_h > 0.0 else 0.0
        self.wind_cap = WindCap.for_vehicle(vehicle, ec)
        self.manager = ModeManager(vehicle, mission, cfg)
        self.calibration = HoverCalibration(self.estimator, self.detector, self.esc_monitor,
                                            self.manager.stabilizer.curve, vehicle.mass_kg, cfg)
        self.impact = ImpactNormalEstimator(vehicle.mass_kg, float(vehicle.inertia_kgm2[2]), cfg.impact, vehicle.cage,
                                            imu_rate_hz=imu_rate_hz or cfg.streams.highres_imu_hz)
        self.pcfg = cfg.pipeline
        self.est: WrenchEstimate | None = None
        self.det = None
        self.contacts = 0
        self._pos_seen: float | None = None
        self._last_t: float | None = None
        self._report_period = 1.0 / cfg.wrench_report_hz if cfg.wrench_report_hz > 0 else math.inf
        self._next_report = 0.0
        # accelerometer clipping (VIBRATION.clipping_0, cumulative): the count last seen and the
        # count when the current impact was confirmed
        self._clip_seen: int | None = None
        self._clip_at_impact: int | None = None
        self._approach_d_ref: Vec3 | None = None  # the disturbance when the running APPROACH began (N, NED)
        self._retreat_d_ref: Vec3 | None = None  # ... the running RETREAT
        self._margin_n = cfg.estimator.disturbance_margin_mg * self.scale.weight_n
        pc = cfg.pipeline  # the held test (_held_test)
        self._held_e2 = (pc.held_error_cage * self.scale.cage_half_m) ** 2
        self._held_v2 = pc.held_speed_m_s ** 2
        self._held_s = pc.held_s
        self._held_t0: float | None = None  # FC time the vehicle was first held back (None: it is not)
        self._held_push_xy = (0.0, 0.0)  # the reference less the position then (m, NED)
        self._held_fired = False  # this held episode's contact onset was given
        self._held_ref_prev: tuple[float, float, float] | None = None  # (t, north, east) of the last reference sample

    @property
    def mode(self) -> ContactMode:
        return self.manager.mode

    @property
    def mission(self) -> Mission:
        return self.manager.mission

    @mission.setter
    def mission(self, m: Mission) -> None:  # the core sets the mission in the FC's local frame
        self.manager.mission = m

    @property
    def thrust_source(self) -> str:
        return self.calibration.thrust_source

    @property
    def wall_maps(self) -> int:
        return self.manager.feeder.maps_logged

    # ------------------------------------------------------------------ step
    def step(self, now: float, store: TelemetryStore, phase: Phase, last_cmd: AttitudeCommand | None,
             mission_ref: MissionReference | None = None, ref_p_ned: Vec3 | None = None) -> PipelineOut:
        """One IMU sample. ``ref_p_ned``: where the tracking reference is this sample (the held test in NOMINAL)."""
        out = PipelineOut()
        imu, att, pos = store.imu, store.attitude, store.position
        if imu is None or att is None:
            return out
        dt = 0.0 if self._last_t is None else now - self._last_t
        self._last_t = now
        est = self._estimate(now, store, phase, last_cmd)
        jump = self._velocity_jump(store)
        cal = self.calibration
        cal.log_thrust_source(now, est, out)
        cal.log_hover_thrust(now, est, out)
        cal.step(now, phase, out)
        if not cal.done and phase in PREFLIGHT_PHASES:
            ext = store.ext_state
            if ext is not None and ext.landed_state in _AIRBORNE:
                self.preflight.add(imu.t_fc_s, dt, imu.acc_frd, att.q_ned_frd)
        if phase not in ACTIVE_PHASES or not cal.done:
            return out
        est = self._contact_force(est, att.q_ned_frd)
        if self._preflight_used is not None:
            sd, dur = self._preflight_used
            self._preflight_used = None
            out.events.append(Event(now, "preflight_noise",
                                    f"force noise in the air before the calibration: {sd:.2f} N horizontal over {dur:.1f} s",
                                    {"sigma_horizontal_n": sd, "duration_s": dur, "mode": self.mode.value}))
        held = self._held_test(now, pos, ref_p_ned)
        det = self._detect(now, est, jump, held)
        self._learn_disturbance(dt, det, att.q_ned_frd, held, pos.v_ned if pos is not None else None)
        self._update_noise(now, out)
        if pos is not None and est.valid:
            self._push_impact(dt, est, store)
        vib = store.vibration
        if vib is not None and vib.clipping[0] != self._clip_seen:
            self._on_clipping(now, vib.clipping[0], out)
        if det.onset:
            self._on_contact(now, est, det, store, out)
        elif det.ended:
            events.contact_end(out, now, self.mode)
        if self.impact.running:
            res = self.impact.update(now)
            if res is not None:
                self._on_impact_normal(now, res, out)
        if now >= self._next_report:
            self._next_report = now + self._report_period
            out.debug.append(("f_ext", est.f_ext_frd))
            out.debug.append(("m_ext", est.m_ext_frd))
        if self.enabled and pos is not None:
            d = (self.wind_feedforward() or _ZERO3) if self.cfg.estimator.disturbance_feedforward else _ZERO3
            inp = ModeInputs(dt, pos.p_ned, pos.v_ned, att.q_ned_frd, att.omega_frd, est, None, last_cmd, dist_ned=d,
                             f_noise_n=self._f_noise_n)
            self.manager.step(now, inp, det.onset, mission_ref, out, det.channel if det.onset else None)
        return out

    def wind_feedforward(self) -> tuple[float, float, float] | None:
        """The learned world-frame disturbance the vehicle counteracts (N, NED): its horizontal part less
        ``estimator.disturbance_ff_deadband_mg`` of the weight along it (a soft threshold: the
        accelerometer's bias, which the disturbance holds too, stays below it), or None before one is
        learned (or without ``estimator.world_disturbance``)."""
        dist = self.disturbance
        if not (dist.active and self.cfg.estimator.world_disturbance):
            return None
        d = dist.d_ned
        h = math.hypot(d[0], d[1])
        if not h > self._ff_deadband_n:  # also NaN
            return _ZERO3
        k = 1.0 - self._ff_deadband_n / h
        return (k * d[0], k * d[1], 0.0)

    def _estimate(self, now: float, store: TelemetryStore, phase: Phase,
                  last_cmd: AttitudeCommand | None) -> WrenchEstimate:
        imu, att, pos = store.imu, store.attitude, store.position
        rotors = self.esc_monitor.update(now, store)
        if not self.calibration.esc_allowed:
            rotors = None
        v_ned = pos.v_ned if pos is not None else None
        # free flight for the hover-thrust refinement: no contact going on (the detector's last
        # decision) and not in a mode that presses on an obstacle
        det_prev = self.det
        free = (self.mode in _FREE_MODES and (det_prev is None or not det_prev.in_contact)
                and phase in ACTIVE_PHASES)
        # the FC flies the companion's thrust commands only in MISSION / DONE (FC in OFFBOARD)
        est = self.estimator.update(now, imu.acc_frd, imu.gyro_frd, att.q_ned_frd, v_ned, rotors,
                                    last_cmd.thrust_n if last_cmd is not None else None, free,
                                    command_applied=phase in ACTIVE_PHASES)
        self.est = est
        return est

    def _velocity_jump(self, store: TelemetryStore) -> bool:
        """The velocity channel: this sample's IMU and, when a new one came, the position; True on a jump."""
        vj, imu, att, pos = self.velocity_jump, store.imu, store.attitude, store.position
        vj.imu(imu.t_fc_s, imu.acc_frd, att.q_ned_frd)
        if pos is not None and store.position_fc_s != self._vj_pos_seen:
            self._vj_pos_seen = store.position_fc_s
            vj.position(pos.t_fc_s, pos.v_ned)
        return vj.jumped(vj.take())

    def _contact_force(self, est: WrenchEstimate, q_ned_frd: Quat) -> WrenchEstimate:
        """The estimate less the world-frame disturbance (wind): the force detection and the modes use."""
        dist = self.disturbance
        if not self.cfg.estimator.world_disturbance:
            return est
        if not dist.active:  # the hover calibration just ended: its horizontal mean is the first disturbance
            cal = self.estimator.calibration
            var = tuple(cal.force_cov[i][i] for i in range(3)) if cal is not None and cal.ok else (0.0, 0.0, 0.0)
            pre = self.preflight
            if pre.duration_s > 0.0:  # the flight before it: seconds of gusts, where the window saw a fraction of one
                vh = pre.var_h()
                var = (max(var[0], vh), max(var[1], vh), max(var[2], self._gust_v_per_h2 * vh))
                self._preflight_used = (math.sqrt(vh), pre.duration_s)
            k = self.cfg.detector.flight_noise_margin
            if k > 0.0:  # the floors start at the fixed one: it is in the hold until the flight has lasted the hold
                prior = self.detector.noise_floor_n / k
                self._noise_hist.append((est.t_s, prior, prior))
            dist.start(q_rotate(q_ned_frd, self.estimator.release_horizontal_offset()), var)
            self._raw_est = None
            return est
        self._raw_est = est
        est = dist.remove(est, q_ned_frd)
        self.est = est
        return est

    def _detect(self, now: float, est: WrenchEstimate, jump: bool, held: bool):
        """The detector on this sample, a held test longer than ``pipeline.held_s`` one of its channels; its onset
        once per held episode, also inside a contact a detour's back-off leg ignored."""
        held_long = held and now - self._held_t0 >= self._held_s
        det = self.detector.update(est, jump, held_long)
        if held_long and not self._held_fired:
            self._held_fired = True
            if not det.onset:
                det.onset, det.channel = True, "held"
        self.det = det
        return det

    def _held_test(self, now: float, pos, ref_p_ned: Vec3 | None) -> bool:
        """NOMINAL, the reference moving on, the vehicle farther than ``pipeline.held_error_cage`` from it and slower
        than ``pipeline.held_speed_m_s`` (horizontally, as the reference's speed): held back by something. ``self._held_t0``: since when."""
        if self.mode is not ContactMode.NOMINAL or pos is None or ref_p_ned is None:
            self._held_t0, self._held_fired, self._held_ref_prev = None, False, None
            return False
        # the reference moves on (faster than held_speed_m_s, from its last sample): a reference that stands still
        # with the vehicle settled off it is a steady force the learning has not caught up with (a wind change), and
        # freezing the learning then kept the offset until it fired (campaign seed 1 r300, seed 2 r011: 0.3 m off a
        # stopped reference in a 2 m/s wind)
        prev, self._held_ref_prev = self._held_ref_prev, (now, ref_p_ned[0], ref_p_ned[1])
        ref_moving = False
        if prev is not None and now > prev[0]:
            rx, ry = ref_p_ned[0] - prev[1], ref_p_ned[1] - prev[2]
            ref_moving = rx * rx + ry * ry > self._held_v2 * (now - prev[0]) ** 2
        p, v = pos.p_ned, pos.v_ned
        ex, ey = ref_p_ned[0] - p[0], ref_p_ned[1] - p[1]
        if ref_moving and ex * ex + ey * ey > self._held_e2 and v[0] * v[0] + v[1] * v[1] < self._held_v2:
            if self._held_t0 is None:
                self._held_t0 = now
                self._held_push_xy = (ex, ey)
            return True
        self._held_t0, self._held_fired = None, False
        return False

    def _learn_disturbance(self, dt: float, det, q_ned_frd: Quat, held: bool = False,
                           v_ned: Vec3 | None = None) -> None:
        """Free flight (NOMINAL, RESUME, HOLD or RETREAT, no contact): the sample joins the disturbance's delay line; a
        contact (or a mode that presses on an obstacle) drops what the line still holds, so the impact's
        first samples are never learned. RESUME and HOLD learn too: a wind that changed while the vehicle
        slid is caught up before the next contact (or the rejoin) rather than taken for one. APPROACH while its face is
        clear of the obstacle's plane, what it learns away from the wall capped at its push bound; RETREAT what it learns
        against its direction (:data:`RETREAT_LEARN_SIGMAS`). Not while the
        vehicle is held back from its reference (``_held_test``): what holds it is not wind. Never more than a wind of
        ``estimator.wind_max_m_s`` can push (:class:`companion.estimation.disturbance.WindCap`)."""
        raw = self._raw_est
        if raw is None:
            return
        dist, mode = self.disturbance, self.mode
        ap = self.manager.approach if mode is ContactMode.APPROACH else None
        if ap is None:
            self._approach_d_ref = None
        elif self._approach_d_ref is None:
            self._approach_d_ref = dist.d_ned  # what the wind was when APPROACH began
        rt = self.manager.retreat if mode is ContactMode.RETREAT else None
        if rt is None:
            self._retreat_d_ref = None
        elif self._retreat_d_ref is None:
            self._retreat_d_ref = dist.d_ned
        if det.in_contact or held or (mode not in _LEARNING_MODES and (ap is None or not ap.clear)):
            dist.discard()
            return
        cap = self.wind_cap.at(v_ned[0], v_ned[1]) if v_ned is not None else self.wind_cap.a0_n
        dist.learn(dt, raw, q_ned_frd, cap)
        if ap is not None:  # clear of the obstacle's plane: away from the wall, at most the push bound
            dist.cap_along(ap.n, self._approach_d_ref, ap.f_push_eff_n)
        elif rt is not None:  # against the retreat direction, at most the gusts and the drag model's error
            n = rt.n
            dist.cap_along((-n[0], -n[1]), self._retreat_d_ref, RETREAT_LEARN_SIGMAS * self._f_noise_n + self._margin_n)

    def _update_noise(self, now: float, out: PipelineOut) -> None:
        """The detector's floors: every ``flight_noise_period_s``, and at once when the disturbance starts or stops
        being learned (back in a learning mode, the held disturbance's floor stays for a settle time)."""
        learning = self.mode in _LEARNING_MODES
        if learning != self._noise_learning:
            if learning:  # the held disturbance is stale until the learning has caught up with the wind again
                self._noise_settle_until = now + NOISE_SETTLE_TAUS * self.cfg.estimator.disturbance_tau_s \
                    + self.cfg.estimator.disturbance_delay_s
            self._flight_noise(now, out)
        elif now >= self._next_noise_t:
            self._flight_noise(now, out)

    def _flight_noise(self, now: float, out: PipelineOut) -> None:
        """Every period, and when the disturbance starts or stops being learned: the detector's force floors from
        the noise learned in free flight (in a mode that holds the disturbance, at least its
        ``sigma_contact_h``); a ``flight_noise`` event (with the false-alarm rate it implies) when the floor moved by
        a quarter since the last one."""
        dc = self.cfg.detector
        self._next_noise_t = now + dc.flight_noise_period_s
        dist = self.disturbance
        self._f_noise_n = dist.sigma_contact_h() if dist.active else 0.0
        self._noise_learning = self.mode in _LEARNING_MODES
        if not dist.active or dc.flight_noise_margin <= 0.0:
            return
        sh, sv = self._held_sigma(now, *dist.sigma_hv())
        # in a contact mode the disturbance is held: the residual then carries the gusts it no longer follows; and
        # so it does for the first NOISE_SETTLE_TAUS time constants after one, while the learning catches up
        settled = self._noise_learning and now >= self._noise_settle_until
        s_floor = sh if settled else max(sh, self._f_noise_n)
        if self._noise_learning and not settled:
            self._next_noise_t = min(self._next_noise_t, self._noise_settle_until)
        k = dc.flight_noise_margin
        if not self.detector.set_flight_noise((k * s_floor, k * s_floor, k * sv)):
            return
        floor = self.detector.flight_floor_n
        last = self._noise_logged
        if last is None or any(abs(a - b) > 0.25 * b for a, b in zip(floor, last)):
            self._noise_logged = floor
            events.flight_noise(out, now, (sh, sv), floor,
                                self.detector.implied_false_alarm_rate_per_h(), self.mode, self._f_noise_n)

    def _held_sigma(self, now: float, sh: float, sv: float) -> tuple[float, float]:
        """The largest (horizontal, vertical) free-flight std learned over the last ``flight_noise_hold_s``: a rise
        counts at once, a fall only once the noisier stretch is that old (a lull in gusts is not calm air)."""
        hist = self._noise_hist
        hist.append((now, sh, sv))
        hold = self.cfg.detector.flight_noise_hold_s
        while hist and hist[0][0] < now - hold:
            hist.popleft()
        return max(h[1] for h in hist), max(h[2] for h in hist)

    def _push_impact(self, dt: float, est: WrenchEstimate, store: TelemetryStore) -> None:
        """The accelerometer less its hover-calibrated offset (the force block's offset / m; its x/y
        part is the bias), for the impact's pre-impact velocity filter."""
        imu, att, pos = store.imu, store.attitude, store.position
        acc, off = imu.acc_frd, self.calibration.acc_offset
        acc = (acc[0] - off[0], acc[1] - off[1], acc[2] - off[2])
        new_pos = store.position_fc_s != self._pos_seen
        self._pos_seen = store.position_fc_s
        self.impact.push(ImpactSample(dt, est.f_ext_frd, est.m_ext_frd, est.f_raw_frd, pos.v_ned, new_pos, acc,
                                      imu.gyro_frd, att.q_ned_frd, est.moment_source == "esc"))

    def _on_contact(self, now: float, est: WrenchEstimate, det, store: TelemetryStore, out: PipelineOut) -> None:
        self.contacts += 1
        pos, att = store.position, store.attitude
        geo = None
        if pos is not None:
            geo = contact_geometry(est.f_hp_frd, est.m_hp_frd, self.vehicle.cage, pos.p_ned, att.q_ned_frd,
                                   face_margin_m=self.pcfg.face_normal_margin_cage * self.scale.cage_half_m, mu_max=self.impact.cfg.mu_max)
        normal = list(geo.normal_ned) if geo and geo.ok else None
        f_hat = q_rotate(store.attitude.q_ned_frd, unit3_or_zero(est.f_hp_frd)) if geo and geo.ok else None
        if det.channel == "velocity":  # the impulse the IMU missed: its direction is the FC velocity's jump
            r = self.velocity_jump.impulse_ned()
            rn = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
            normal = [r[0] / rn, r[1] / rn, r[2] / rn] if rn > 0.0 else None
            geo = f_hat = None
        elif det.channel == "held":  # a press with no impulse: the force along which the vehicle is held
            normal, geo, f_hat = self._held_normal(est, att.q_ned_frd), None, None
        if normal is not None and self.cfg.contact_normal == "planar":
            h = math.hypot(normal[0], normal[1])
            normal = [normal[0] / h, normal[1] / h, 0.0] if h > MIN_HORIZONTAL_NORMAL else None
        # the contact the slide pipeline starts from: a first one, or one met while retreating (which
        # restarts STABILIZE/RETREAT from it)
        mgr = self.manager
        if mgr.takes_fresh_contact(det.channel, pos.p_ned if pos is not None else None, now):
            self._clip_at_impact = self._clip_seen
            mgr.contact_point = tuple(geo.point_ned) if geo and geo.ok else None
            if mgr.contact_point is None and normal is not None and pos is not None:
                # no point from the wrench (the velocity jump, held): where the cage meets a surface with that
                # normal, now (not where the rebound has carried the vehicle by the time RETREAT starts)
                mgr.contact_point = support_point_ned(self.vehicle.cage, pos.p_ned, att.q_ned_frd, normal)
            mgr.contact_normal = tuple(normal) if normal is not None else None
            if normal is not None and f_hat is not None and pos is not None and self.cfg.contact_normal == "planar":
                p = pos.p_ned  # refine the normal once the impulse is over (companion.contact.impact)
                self.impact.start(now, (geo.point_ned[0] - p[0], geo.point_ned[1] - p[1]), (f_hat[0], f_hat[1]),
                                  (normal[0], normal[1]) if geo.normal_method == "face" else None)
        events.contact(out, now, self.contacts, est, det, geo, normal, self.mode)

    def _held_normal(self, est: WrenchEstimate, q_ned_frd: Quat) -> list[float] | None:
        """A held contact's normal (horizontal, NED): the contact force's direction when it stands out of the
        free-flight noise (the disturbance was not learned while held), else straight back from where the
        reference was when the vehicle was first held (what held it is ahead)."""
        f = q_rotate(q_ned_frd, est.f_ext_frd)
        u = unit_xy(f, 0.0)
        if u is not None and math.hypot(f[0], f[1]) > HELD_FORCE_SIGMAS * self._f_noise_n:
            return [u[0], u[1], 0.0]
        ex, ey = self._held_push_xy
        u = unit_xy((-ex, -ey), 0.0)
        return None if u is None else [u[0], u[1], 0.0]

    def _on_clipping(self, now: float, count: int, out: PipelineOut) -> None:
        """The FC's accelerometer clipping count changed: log it, and say so on the ground station
        when it rose (an impact beyond the accelerometer's range: its force direction and size are
        distorted, the detection is not)."""
        prev, self._clip_seen = self._clip_seen, count
        if prev is None or count <= prev:
            return
        events.clipping(out, now, count, prev, self.mode)

    def _clipped_since_impact(self) -> bool:
        return self._clip_at_impact is not None and self._clip_seen is not None and self._clip_seen > self._clip_at_impact

    def _on_impact_normal(self, now: float, res, out: PipelineOut) -> None:
        """The impact window ended: log the refined normal and use it for RETREAT/APPROACH if the
        slide pipeline has not left STABILIZE yet."""
        n = res.normal_xy
        usable = math.isfinite(n[0] + n[1]) and math.hypot(n[0], n[1]) > MIN_NORMAL_NORM
        events.impact_normal(out, now, res, usable, self._clipped_since_impact(), self.mode)
        if usable and self.mode == ContactMode.STABILIZE:
            self.manager.contact_normal = (n[0], n[1], 0.0)

    def reset_after_failsafe(self, now: float) -> list[Event]:
        """The companion takes the vehicle back after a telemetry failsafe: whatever mode the contact
        handling was in is over (the FC held the vehicle meanwhile); back to NOMINAL, the hover
        calibration and the wall map kept."""
        out = PipelineOut()
        self.manager.reset_after_failsafe(now, out)
        return out.events
