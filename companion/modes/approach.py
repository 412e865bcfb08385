"""APPROACH: slowly back to the wall with the face RETREAT chose, learning the wall's yaw. Pure.

**APPROACH** (2.3.2): toward the wall at ``v_app`` along ``-n`` (normal push bounded by
``f_push_max_mg``), tangential position held until touching (``f̂_ned·n > f_touch_mg m g``, hysteresis,
and not moving off the wall faster than ``TOUCH_AWAY_SPEED_FRAC v_app``; force and push bound both at least
a multiple of the free-air force std the wind leaves, ``ModeInputs.f_noise_n``),
then a tangential speed ``s v_tan`` in the sliding direction; touching, the push integral holds the measured
force along ``n`` at ``PRESS_TOUCH_FRAC`` of the touch force (the held wind's error no longer leaves the touch
flickering at its threshold; a touch ends after ``TOUCH_RELEASE_S`` under ``TOUCH_RELEASE_FRAC`` of it, not at one
noisy sample), the push then bounded by ``PUSH_TOUCHING_BOUND`` times ``f_push_max_mg``. Until the
first touch, while the face is more than ``learn_gap_cage`` from the contact point's plane, ``clear`` tells the pipeline to learn the
wind (the obstacle cannot be touching the cage there). While touching, every sample adds
``w = w_r w_n`` and the yaw to a confidence-weighted circular mean (the wall yaw); the yaw target
is the chosen face's yaw before contact, then the measured yaw (the contact squares the face up)
and, once ``WALL_YAW_WEIGHT_FRAC`` (a fifth) of ``W_min`` is in, the weighted mean. ``ready`` when
touching, ``Σ w dt > W_min`` (``W_min = w_min_s``: seconds of full-weight contact, at any IMU rate),
``|ψ - ψ_wall| < yaw_align``, ``|ω_z|`` small and ``s v_t > α_v v_tan``; ``no_contact`` after
``timeout_s`` or ``max_travel_cage`` toward the wall without touching; ``passed`` when, not touching, the
vehicle is ``pass_gap_cage`` beyond its last touch along the normal and, when the contact point is known, its face
that far beyond the contact point's plane (before any touch, the plane alone): the obstacle slipped past the face
(a pole, a wall end) and the vehicle is through. The plane is only as good as the normal: the surface through the
contact point may be turned from it by up to the friction cone's half-angle (``atan(impact.mu_max)``), so at an
offset ``s`` along the plane from the contact point it may stand ``|s| tan`` of that nearer or farther; ``clear``
takes it nearer, ``passed`` farther (seed 1's ``r167``: a normal 37 deg off and a quad drifting 0.7 m along the
plane in the wind crossed it 0.4 m short of the wall, and went around a wall it had not reached). The slow zone
takes the plane itself: a touch at ``v_far`` is a gentle one, and the margin held whole ways back at ``v_app``.

Forces, moments and distances of the settings are relative to the vehicle (:class:`VehicleScale`) and
resolved here once, into ``self.f_touch_n`` and its siblings.


Parameters: :class:`companion.config.ApproachConfig` (``approach:`` in the companion file).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import ApproachConfig, Vehicle
from companion.contact.approach_helpers import CircularMean, face_for_wall, w_normal, w_rot, wall_normal_from_yaw, yaw_for_face
from companion.types import AttitudeCommand
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import wrap_pi, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, thrust_curve, vehicle_scale
from companion.modes.interface import ModeInputs, ModeOutput, ModeStatus
from companion.control.force import altitude_pd
from companion.maths.vectors import clamp, unit_xy
from companion.modes.shaper import KinState, Quat, Vec2, Vec3, f_ext_ned, law_shaper, status_of, MAX_SAMPLE_DT_S

_STATUS = {"ready": ModeStatus.DONE, "no_contact": ModeStatus.NO_CONTACT, "passed": ModeStatus.PASSED,
           "failed": ModeStatus.FAILED}
TOUCH_RELEASE_FRAC = 0.5  # touching ends below this fraction of f_touch (hysteresis) for TOUCH_RELEASE_S ...
# ... (time summed over the samples, the same at any IMU rate): the press is held at f_touch with the free-air
# noise that set f_touch (2.5 sigma), so a single sample 1.25 sigma under it, one in ten, had ended the touch and
# cleared the kinematic normal's path every second or so (seed 1's r026: the PX4 SIH quad 20 s on a wall, "not
# ready"); a cage leaving the wall stays off it far longer
TOUCH_RELEASE_S = 0.1
TOUCH_AWAY_SPEED_FRAC = 2.0  # ... or moving off the wall faster than this many v_app
PRESS_TOUCH_FRAC = 1.0  # touching, the push integral holds the measured force along n at this many f_touch ...
PUSH_TOUCHING_BOUND = 2.0  # ... with the push (beyond the wind) up to this many times the push bound
STALL_SPEED_FRAC = 0.5  # the way back's push integral also runs where the vehicle makes less than this of v_ref
WALL_YAW_WEIGHT_FRAC = 0.2  # the wall-yaw mean steers the normal and the yaw once this fraction of W_min is in
KIN_POINTS_PER_CHORD = 8  # the touching path is kept as points this many to the chord length
KIN_MIN_WEIGHT = 0.5  # a touching sample joins the path's chord at this approach weight w = w_r w_n (w_m) or more
KIN_WINDOW_CHORDS = 2.0  # the path's line is fitted over its last this many kin_travel_m


def touch_force_n(f_touch_n: float, noise_sigma: float, f_noise_n: float) -> float:
    """The force along n that means touching (N): ``f_touch_n`` (``f_touch_mg`` of the weight), at least
    ``noise_sigma`` (``approach.touch_noise_sigma``) times the contact modes' free-air force std ``f_noise_n``."""
    k = noise_sigma * f_noise_n
    return k if k > f_touch_n else f_touch_n


@dataclass(slots=True)
class ApproachDiag:
    f_n: float = 0.0  # estimated external force along n (N)
    v_n: float = 0.0
    v_t: float = 0.0
    w: float = 0.0
    sum_w: float = 0.0
    wall_yaw: float | None = None
    F_ned: Vec3 = (0.0, 0.0, 0.0)
    status: str = "idle"


class Approach:
    def __init__(self, vehicle: Vehicle, cfg: ApproachConfig | None = None, curve: ThrustCurve | None = None,
                 plane_tilt_rad: float = math.atan(0.6)):
        """``plane_tilt_rad``: how far the obstacle's surface through the contact point may be turned from the
        activation normal (the friction cone's half-angle, ``atan(impact.mu_max)``: the impulse the normal came
        from lies inside it); the contact point's plane is that uncertain away from the contact point."""
        self.cfg = c = cfg if cfg is not None else ApproachConfig()
        self.tan_tilt = math.tan(min(max(plane_tilt_rad, 0.0), math.radians(80.0)))
        self.m = float(vehicle.mass_kg)
        self.w_min = c.w_min_s  # W_min: the weight sum before SLIDE, Σ w dt (s of full-weight contact)
        sc = vehicle_scale(vehicle)
        self.f_touch_n = c.f_touch_mg * sc.weight_n
        self.f_push_max_n = c.f_push_max_mg * sc.weight_n
        self.f_touch_eff_n = self.f_touch_n  # this sample's: at least touch_noise_sigma x the free-air force std
        self.f_push_eff_n = self.f_push_max_n
        self.f_fric_max_n = c.f_fric_max_mg * sc.weight_n
        self.m_flush_nm = c.m_flush_mg_cage * sc.moment_scale_nm
        self.k_yaw_adm_rad_nm = c.k_yaw_adm_rad / sc.moment_scale_nm
        self.max_travel_m = c.max_travel_cage * sc.cage_half_m
        self.kin_travel_m = c.kin_travel_cage * sc.cage_half_m
        self.face_half_m = 0.5 * float(vehicle.cage.size_m[0])  # centre to the face (as SLIDE's default)
        self.slow_gap_m = c.slow_gap_cage * sc.cage_half_m
        self.learn_gap_m = c.learn_gap_cage * sc.cage_half_m
        # the last sample's face was more than learn_gap_m from the contact point's plane: no obstacle can touch it
        # there, and the wind may be learned (the pipeline reads it)
        self.clear = False
        self.out = law_shaper(self.m, curve or thrust_curve(vehicle), c)
        self.mean = CircularMean()
        self.nmean = CircularMean()  # force-based wall normal angle
        self.status = "idle"
        self.n: Vec2 = (1.0, 0.0)
        self.t_xy: Vec2 = (0.0, 1.0)
        self.s = 1
        self.face = "+x"
        self.yaw_face = 0.0
        self.touching = False
        self._mz = 0.0  # low-passed external yaw moment (N m)
        self._p_hold: Vec2 = (0.0, 0.0)  # the tangential position hold's point (NED x, y; not touching)
        self._vt_ref = 0.0
        self._i_n = 0.0  # m/s^2: the normal speed error's integral (toward the wall: negative)
        self._i_t = 0.0  # m/s^2: the tangential speed error's integral while touching
        self._n0 = 0.0  # position along n at the activation (m): the travel toward the wall is from here
        self._t0 = 0.0
        self.z_hold = 0.0
        self.moment_ok = True  # this sample's estimate has a moment (ESC torques): the yaw admittance can see
        self.kin_normal: Vec2 | None = None  # the wall normal from the touching path's chord (no moment)
        # the current touching stretch: points kin_travel_m / KIN_POINTS_PER_CHORD apart, the chord from the newest
        # one at least kin_travel_m back (the stretch's start forgotten as it grows: its first wobbles too)
        self._kin_pts: deque[Vec2] = deque(maxlen=8 * KIN_POINTS_PER_CHORD)
        self._n_act: Vec2 = (1.0, 0.0)  # the activation normal (kin_max_dev is from it)
        # the last sample's yaw was more than yaw_align from its target and turning faster than yaw_rate_align: the
        # vehicle turns to a new wall yaw, and its path, pressed on the wall, is no rigid slide along it (the box's
        # centre moves off the wall as it turns); a vehicle held off its target (a torque it cannot beat) is not
        # turning, and its path counts again
        self._turning = False
        self._plane: float | None = None  # n_act . (contact point): the obstacle's plane before the first touch
        self._cp_t = 0.0  # t_act . (contact point): the contact point's place along the plane
        self._p_touch: Vec2 | None = None  # the last touching sample's position (NED x, y)
        self.pass_gap_m = c.pass_gap_cage * sc.cage_half_m
        self.stall_progress_m = c.stall_progress_cage * sc.cage_half_m
        self._stall_t0 = 0.0  # touching: when the current stall window began (s) ...
        self._stall_p0: Vec2 | None = None  # ... and the position then (NED x, y; None: not touching)
        self.reversals = 0  # of the sliding direction in this activation (stalled)

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, wall_normal_xy: Sequence[float],
                 direction: int, face: str | None = None, z_hold: float | None = None,
                 contact_point_xy: Sequence[float] | None = None) -> bool:
        """Start approaching the wall with normal ``wall_normal_xy`` (from the wall into the vehicle);
        ``direction`` (+1/-1) is the sliding direction along ``t = (-n_y, n_x)``; ``contact_point_xy`` (NED, m),
        when known, lets the way back go faster than ``v_app`` while the face is far from its plane."""
        n = unit_xy(wall_normal_xy)
        p = state.p_ned
        if n is None or not math.isfinite(p[0] + p[1] + p[2]):
            self.status = "failed"
            return False
        self.n, self.t_xy = n, (-n[1], n[0])
        self._n_act = n
        cp = contact_point_xy
        self._plane = (n[0] * cp[0] + n[1] * cp[1]) if cp is not None and math.isfinite(cp[0] + cp[1]) else None
        self._cp_t = (-n[1] * cp[0] + n[0] * cp[1]) if self._plane is not None else 0.0
        self.kin_normal = None
        self._p_touch = None
        self._kin_pts.clear()
        self._turning = False
        self.moment_ok = True
        self.nmean.reset()
        self.s = 1 if direction >= 0 else -1
        yaw = yaw_of(state.q_ned_frd)
        if face is None:
            self.yaw_face, self.face = face_for_wall(n, yaw)
        else:
            self.face, self.yaw_face = face, yaw_for_face(n, face)
        self.mean.reset()
        self.touching = False
        self._below_s = 0.0  # touching, the force has read under the release level this long (s)
        self._mz = 0.0
        self._p_hold = (p[0], p[1])
        self._n0 = n[0] * p[0] + n[1] * p[1]
        self._vt_ref = 0.0
        self._i_n = 0.0
        self._i_t = 0.0
        self._t0 = t
        self._stall_p0 = None
        self.reversals = 0
        self.z_hold = p[2] if z_hold is None else z_hold
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self.status = "approaching"
        self.clear = self._clear_of_plane(p)
        return True

    @property
    def sum_w(self) -> float:
        return self.mean.total_weight

    def wall_yaw(self) -> float | None:
        """Confidence-weighted mean of the vehicle's yaw while touching (the face-square yaw)."""
        return self.mean.mean()

    def force_normal(self) -> Vec2 | None:
        """Force-based wall normal (friction removed), None before enough weight; without a moment estimate,
        the touching path's normal (:meth:`_kinematic`) once there is one."""
        if not self.moment_ok and self.kin_normal is not None:
            return self.kin_normal
        a = self.nmean.mean()
        c = self.cfg
        if (not c.force_normal_fallback or a is None or self.nmean.total_weight < c.n_force_frac * self.w_min
                or self.mean.total_weight < c.n_force_after_w * self.w_min):
            return None
        return (math.cos(a), math.sin(a))

    def wall_normal(self) -> Vec2:
        """Wall normal: the force-based normal when available, else from the yaw mean (the
        activation normal before any sample)."""
        nf = self.force_normal()
        if nf is not None:
            return nf
        y = self.mean.mean()
        return self.n if y is None else wall_normal_from_yaw(y, self.face)

    def touch_force_n(self, f_noise_n: float) -> float:
        """The force along n that means touching (N): :func:`touch_force_n`."""
        return touch_force_n(self.f_touch_n, self.cfg.touch_noise_sigma, f_noise_n)

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        """One sample: DONE when ready to slide, NO_CONTACT when no wall was met, PASSED when the obstacle slipped
        past the face, NO_COMMAND."""
        self.out.d_ned = inp.dist_ned  # the wind's force: counteracted, the rest is the law's
        self.f_touch_eff_n = self.touch_force_n(inp.f_noise_n)
        self.f_push_eff_n = max(self.f_push_max_n, self.cfg.push_noise_sigma * inp.f_noise_n)
        cmd, diag = self._law(now, inp.dt, inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd, inp.est)
        return ModeOutput(cmd, None, status_of(cmd, diag.status, _STATUS), diag)

    def _law(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
             est: WrenchEstimate | None) -> tuple[AttitudeCommand | None, ApproachDiag]:
        diag = ApproachDiag(status=self.status)
        self.clear = False
        if self.status in ("idle", "failed"):
            return None, diag
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(omega_frd) + dt + t):
            return None, diag
        m = self.m
        (nx, ny), (tx, ty) = self.n, self.t_xy
        v_n = nx * v_ned[0] + ny * v_ned[1]
        v_t = tx * v_ned[0] + ty * v_ned[1]
        f = f_ext_ned(est, q_ned_frd)
        f_n = nx * f[0] + ny * f[1] if f is not None else 0.0
        if self.touching:
            self._below_s = 0.0 if f_n > TOUCH_RELEASE_FRAC * self.f_touch_eff_n else self._below_s + max(dt, 0.0)
            self.touching = self._below_s < TOUCH_RELEASE_S
        else:
            self.touching = f_n > self.f_touch_eff_n
            self._below_s = 0.0
        if v_n > TOUCH_AWAY_SPEED_FRAC * self.cfg.v_app_m_s:
            # moving off the wall faster than twice the approach speed: the cage has left it (a wall holds the
            # vehicle, it does not carry it), so the force is another's. A held wind's error read as a touch
            # had turned the push integral off, and the same error then blew the 1 kg SIH quad 2 m back from a
            # pole at up to 0.9 m/s, "touching" all the way (seed 1's r200)
            self.touching = False
        a_n, a_t, az = self._accel(dt, p_ned, v_ned, v_n, v_t, f, f_n)
        yaw = yaw_of(q_ned_frd)
        w = self._learn(dt, yaw, v_n, v_ned, omega_frd, f, est)
        self._kinematic(p_ned, f_n, w)
        target, wy = self._yaw_target(yaw)
        self._turning = (abs(wrap_pi(target - yaw)) > self.cfg.yaw_align_rad
                         and abs(omega_frd[2]) > self.cfg.yaw_rate_align_rad_s)
        self.out.yaw_step(dt, target, yaw)
        Fx = m * (a_n * nx + a_t * tx)
        Fy = m * (a_n * ny + a_t * ty)
        cmd, F = self.out.emit(t, Fx, Fy, m * (az - GRAVITY_M_S2), q_ned_frd)
        self._update_status(t, p_ned, (nx, ny), yaw, wy, omega_frd, v_t, f)
        self.clear = self._clear_of_plane(p_ned)
        self._stall(t, p_ned)
        diag.f_n, diag.v_n, diag.v_t, diag.w, diag.sum_w = f_n, v_n, v_t, w, self.mean.total_weight
        diag.wall_yaw, diag.F_ned, diag.status = wy, F, self.status
        return cmd, diag

    def _accel(self, dt: float, p_ned: Vec3, v_ned: Vec3, v_n: float, v_t: float,
               f: Vec3 | None, f_n: float) -> tuple[float, float, float]:
        """Normal, tangential and vertical acceleration demands (m/s^2); ``f_n``: the sample's external force along n."""
        c, m = self.cfg, self.m
        tx, ty = self.t_xy
        # normal: toward the wall at v_app, push bounded; before touching, the speed error's integral (at most
        # the push bound) adds to it, so a vehicle held short of the wall (a bias or wind the feed-forward
        # left, a wall met with the velocity loop's push only just above f_touch) pushes on until it touches
        v_ref = c.v_app_m_s
        if self._plane is not None and self.mean.total_weight <= 0.0 and not self.touching:
            # the plane itself, not the nearer surface its uncertainty allows (``passed`` and ``clear`` take that):
            # the whole friction cone, 31 deg, at the metre along the plane a retreat can leave the centre from the
            # contact point asked v_app for the whole way back (seed 1's r074: 0.63 m of margin at the activation),
            # and a touch at v_far instead of v_app is a gentle one
            gap = self._plane_gap(p_ned)[0]
            v_ref = c.v_app_m_s + clamp(gap - self.slow_gap_m, 0.0, max(c.v_far_m_s - c.v_app_m_s, 0.0))
        e_vn = -v_ref - v_n
        a_push = self.f_push_eff_n / m
        a_lim = a_push
        if c.push_integral_tau_s > 0.0:
            if self.touching:
                # pressed on the wall: the integral holds the measured force along n at the press force, so the
                # wind's error (the held estimate against the gust now) does not leave the touch flickering at its
                # threshold; the command may then push up to twice the bound beyond the wind it counteracts
                a_lim = PUSH_TOUCHING_BOUND * a_push
                f_press = min(PRESS_TOUCH_FRAC * self.f_touch_eff_n, self.f_push_eff_n)
                self._i_n = clamp(self._i_n + max(dt, 0.0) / c.push_integral_tau_s * (f_n - f_press) / m, -a_lim, 0.0)
            elif v_ref <= c.v_app_m_s or -v_n < STALL_SPEED_FRAC * v_ref:
                # in the slow zone, and farther out while held to under half the speed asked (not while speeding
                # up: no wind-up on the way out of RETREAT): a wind error held the 1 kg SIH quad 0.3 m short of
                # the slow zone for 15 s, its push the velocity loop's alone (seed 1's r144)
                self._i_n = clamp(self._i_n + max(dt, 0.0) * c.kv_1_s / c.push_integral_tau_s * e_vn, -a_push, 0.0)
            else:
                self._i_n = clamp(self._i_n, -a_push, 0.0)
        a_n = clamp(c.kv_1_s * e_vn + self._i_n, -a_lim, c.a_max_m_s2)
        # tangential: hold, then move in the sliding direction while touching. The hold is a point, its error
        # taken along this sample's tangent: a tangential coordinate kept across samples would be measured from
        # the world origin, and the tangent turns as the wall's yaw is learned (1 deg at 10 m from the origin is
        # 0.17 m of false error)
        a = 1.0 - math.exp(-max(dt, 0.0) / c.tau_tan_s)
        if self.touching:
            self._p_hold = (p_ned[0], p_ned[1])
            self._vt_ref += a * (self.s * c.v_tan_m_s - self._vt_ref)
        else:
            e_hold = tx * (self._p_hold[0] - p_ned[0]) + ty * (self._p_hold[1] - p_ned[1])
            self._vt_ref += a * (clamp(c.kp_t_1_s * e_hold, -c.v_tan_m_s, c.v_tan_m_s) - self._vt_ref)
        # touching: the tangential speed error's integral (within the push bound: the friction it can meet) too,
        # so static friction under the push does not hold the vehicle where it touched
        if c.push_integral_tau_s > 0.0:
            if self.touching:
                self._i_t = clamp(self._i_t + max(dt, 0.0) * c.kv_1_s / c.push_integral_tau_s * (self._vt_ref - v_t),
                                  -a_lim, a_lim)  # the friction grows with the press: as far as the push may go
            else:  # released: the hold's speed error (a wind the feed-forward misses: no wall is holding it)
                self._i_t = clamp(self._i_t + max(dt, 0.0) * c.kv_1_s / c.push_integral_tau_s * (self._vt_ref - v_t),
                                  -c.a_max_m_s2, c.a_max_m_s2)
        a_t = clamp(c.kv_1_s * (self._vt_ref - v_t) + self._i_t, -c.a_max_m_s2, c.a_max_m_s2)
        if self.touching and f is not None and c.k_fric > 0.0:
            a_t -= clamp(c.k_fric * (tx * f[0] + ty * f[1]), -self.f_fric_max_n, self.f_fric_max_n) / m
        az = altitude_pd(c.kp_z_1_s2, c.kd_z_1_s, self.z_hold, p_ned[2], v_ned[2], c.a_z_max_m_s2)
        return a_n, a_t, az

    def _kinematic(self, p_ned: Vec3, f_n: float, w: float) -> None:
        """Without a moment: the touching path's last stretch gives the wall normal (perpendicular to the path's
        principal direction over the last ``KIN_WINDOW_CHORDS`` x ``kin_travel_m``, once it spans ``kin_travel_m``;
        on the vehicle's side; dropped beyond ``kin_max_dev`` of the activation normal). The path holds only
        samples pressed on the wall (``f_n`` above the touch force, not just inside the release band) and not
        moving along the normal (weight ``w`` at least ``KIN_MIN_WEIGHT``): a vehicle the wind pushes off the wall
        moves freely, and its path says nothing of the wall. Such a sample is skipped; a release (touching over)
        starts a new stretch. A fit over the stretch, not the chord between its ends: a gusty light vehicle's
        path wobbles by centimetres, tens of degrees of a chord a cage quarter long."""
        c = self.cfg
        if not self.touching or not c.kinematic_normal or self._turning:
            # a new stretch at the next touch (the path must lie along the wall), and after a turn to a new wall
            # yaw: the centre of a box turning against the wall moves along the normal by up to the cage half size
            # per radian, and a refit over the turn bent the line (seed 1's r028: the wall's line, 2 deg off,
            # refitted 21 deg off during the 45 deg turn it commanded, 3.5 s lost turning back)
            self._kin_pts.clear()
            return
        if f_n <= self.f_touch_eff_n or w < KIN_MIN_WEIGHT:
            return
        pts, x, y, L = self._kin_pts, p_ned[0], p_ned[1], self.kin_travel_m
        if pts and math.hypot(x - pts[-1][0], y - pts[-1][1]) < L / KIN_POINTS_PER_CHORD:
            return  # no new point: nothing new to fit
        pts.append((x, y))
        while len(pts) > 2 and math.hypot(x - pts[1][0], y - pts[1][1]) >= KIN_WINDOW_CHORDS * L:
            pts.popleft()
        if math.hypot(x - pts[0][0], y - pts[0][1]) < L:
            return
        n_pts = len(pts)
        mx = sum(q[0] for q in pts) / n_pts
        my = sum(q[1] for q in pts) / n_pts
        sxx = sum((q[0] - mx) ** 2 for q in pts)
        syy = sum((q[1] - my) ** 2 for q in pts)
        sxy = sum((q[0] - mx) * (q[1] - my) for q in pts)
        a = 0.5 * math.atan2(2.0 * sxy, sxx - syy)  # the principal direction
        na = self._n_act
        nx, ny = -math.sin(a), math.cos(a)
        if nx * na[0] + ny * na[1] < 0.0:
            nx, ny = -nx, -ny
        if nx * na[0] + ny * na[1] >= math.cos(c.kin_max_dev_rad):
            self.kin_normal = (nx, ny)

    def _learn(self, dt: float, yaw: float, v_n: float, v_ned: Vec3, omega_frd: Vec3, f: Vec3 | None,
               est: WrenchEstimate | None) -> float:
        """While touching: the sample's weight into the wall-yaw mean (and the force-normal mean)."""
        c = self.cfg
        self.moment_ok = est is not None and est.valid and est.moment_valid
        mz = est.m_ext_frd[2] if self.moment_ok else 0.0
        if not math.isfinite(mz):
            mz = 0.0
        self._mz += (1.0 - math.exp(-max(dt, 0.0) / c.tau_mz_s)) * (mz - self._mz)
        w = 0.0
        if self.touching:
            w_m = 1.0 / (1.0 + (self._mz / self.m_flush_nm) ** 4) if self.m_flush_nm > 0.0 else 1.0
            w = w_rot(omega_frd[2], c.k_r_s_rad) * w_normal(v_n, c.k_n_s_m, c.v0_m_s) * w_m
            dts = min(max(dt, 0.0), MAX_SAMPLE_DT_S)
            wdt = w * dts  # weights in seconds: the same at any IMU rate
            if c.yaw_mean_tau_s > 0.0:
                self.mean.add_forgetting(yaw, wdt, math.exp(-dts / c.yaw_mean_tau_s))
            else:
                self.mean.add(yaw, wdt)
            if f is not None and c.force_normal_fallback:  # the force-based normal is only kept for the fallback
                fx, fy = f[0], f[1]
                sp = math.hypot(v_ned[0], v_ned[1])
                if sp > c.v_slip_min_m_s:  # slipping: friction along -v, removed (static: direction unknown)
                    ux, uy = v_ned[0] / sp, v_ned[1] / sp
                    fu = fx * ux + fy * uy
                    fx, fy = fx - fu * ux, fy - fu * uy
                    if math.hypot(fx, fy) > self.f_touch_eff_n:
                        self.nmean.add(math.atan2(fy, fx), wdt)
        return w

    def _yaw_target(self, yaw: float) -> tuple[float, float | None]:
        """The wall normal from the means (moves ``n``, ``t_xy``), the yaw target and the wall yaw."""
        c = self.cfg
        nf = self.force_normal()
        wy = self.mean.mean()
        if wy is not None:
            # the face the contact squared: the one whose square yaw for the activation normal lies nearest the
            # wall yaw (an impact normal tens of degrees off can leave a neighbouring face flush). Without a moment
            # estimate too: the yaw target then holds the measured yaw, so a yaw mean more than 45 deg from the
            # chosen face's is the wall's turn (a quad turned 59 deg flush; its old face read the wall as a normal)
            face = face_for_wall(self._n_act, wy)[1]
            if face != self.face:  # the tangent turned: its speed integral and touching path were along the old one
                self.face = face
                self._i_t = 0.0
                self._kin_pts.clear()
        if nf is None and wy is not None and self.mean.total_weight >= WALL_YAW_WEIGHT_FRAC * self.w_min:
            nf_yaw = wall_normal_from_yaw(wy, self.face)  # the flush face's normal is the wall's
            self.n, self.t_xy = nf_yaw, (-nf_yaw[1], nf_yaw[0])
        elif nf is not None:
            self.n, self.t_xy = nf, (-nf[1], nf[0])
        if nf is not None:
            wy = yaw_for_face(nf, self.face)
            target = wy
        elif not self.touching and self.mean.total_weight <= 0.0:
            target = self.yaw_face
        elif self.touching:  # yaw admittance: comply with (and help) the wall's squaring moment
            target = yaw + clamp(self.k_yaw_adm_rad_nm * self._mz, -c.yaw_adm_max_rad, c.yaw_adm_max_rad)
        elif wy is not None and self.mean.total_weight >= WALL_YAW_WEIGHT_FRAC * self.w_min:
            target = wy
        else:
            target = yaw
        return target, wy

    def _update_status(self, t: float, p_ned: Vec3, n_xy: Vec2, yaw: float, wy: float | None, omega_frd: Vec3,
                       v_t: float, f: Vec3 | None = None) -> None:
        """ready / touching / passed / no_contact / approaching (``n_xy``: the normal the sample started with,
        ``f`` its external force, NED)."""
        c = self.cfg
        nx, ny = n_xy
        if self.status not in ("no_contact", "passed"):
            kin_wait = not self.moment_ok and c.kinematic_normal and self.kin_normal is None
            ready = (self.touching and not kin_wait and self.mean.total_weight > self.w_min and wy is not None
                     and abs(wrap_pi(yaw - wy)) < c.yaw_align_rad and abs(omega_frd[2]) < c.yaw_rate_align_rad_s
                     and self.s * v_t > c.alpha_v * c.v_tan_m_s)
            if ready:
                self.status = "ready"
            elif self.touching:
                self.status = "touching"
                self._p_touch = (p_ned[0], p_ned[1])
            elif self._passed(p_ned, nx, ny, f):
                self.status = "passed"
            elif self.mean.total_weight <= 0.0 and (t - self._t0 > c.timeout_s or
                                                    self._n0 - (nx * p_ned[0] + ny * p_ned[1]) > self.max_travel_m):
                self.status = "no_contact"
            else:
                self.status = "approaching" if self.mean.total_weight <= 0.0 else "touching"

    def _stall(self, t: float, p_ned: Vec3) -> None:
        """Touching and not ready: less than ``stall_progress_m`` along ``s t`` in ``stall_s`` reverses ``s`` (the
        tangential integral and speed reference start again from zero). The progress is the displacement from the
        window's start, on the sliding direction's side (not a difference of tangential coordinates, which are
        measured from the world origin: the tangent turns as the wall's yaw is learned, and 1 deg at 10 m from the
        origin moved the coordinate 0.17 m, more than the progress asked, so a vehicle sliding steadily was
        reversed; seed 1's ``r048``)."""
        c = self.cfg
        if self.status != "touching" or not self.touching or not c.stall_s > 0.0:
            self._stall_p0 = None
            return
        p0 = self._stall_p0
        dx, dy = (p_ned[0] - p0[0], p_ned[1] - p0[1]) if p0 is not None else (0.0, 0.0)
        # the way made on the sliding direction's side of the normal: the whole displacement, not its projection on
        # the tangent, which is only as good as the wall's yaw learned so far (tens of degrees off before the
        # kinematic line is in, when a face under one corner turns; an X8 sliding along a corner's wall at 60 deg
        # to its estimated tangent was reversed into the corner, seed 1's r064)
        if p0 is None or (self.s * (self.t_xy[0] * dx + self.t_xy[1] * dy) > 0.0
                          and dx * dx + dy * dy >= self.stall_progress_m * self.stall_progress_m):
            self._stall_t0, self._stall_p0 = t, (p_ned[0], p_ned[1])
        elif t - self._stall_t0 > c.stall_s:
            self.s = -self.s
            self._i_t = self._vt_ref = 0.0
            self._stall_t0, self._stall_p0 = t, (p_ned[0], p_ned[1])
            self.reversals += 1

    def _plane_gap(self, p_ned: Sequence[float]) -> tuple[float, float]:
        """The face's distance to the contact point's plane along the activation normal (m; negative beyond it)
        and how far the obstacle's surface may stand off that plane here: ``|s| tan(plane_tilt)`` with ``s`` the
        vehicle's offset along the plane from the contact point (a surface turned about the contact point by the
        normal's uncertainty). ``_plane`` must be set."""
        na = self._n_act
        gap = na[0] * p_ned[0] + na[1] * p_ned[1] - self._plane - self.face_half_m
        s = -na[1] * p_ned[0] + na[0] * p_ned[1] - self._cp_t
        return gap, abs(s) * self.tan_tilt

    def _clear_of_plane(self, p_ned: Sequence[float]) -> bool:
        """Not touched yet in this activation and the face more than ``learn_gap_m`` short of the contact point's
        plane (along the activation normal), the plane's uncertainty (:meth:`_plane_gap`) counted against it;
        False when the contact point is unknown."""
        if self._plane is None or not self.learn_gap_m > 0.0 or self.touching or self._p_touch is not None:
            return False
        gap, tilt = self._plane_gap(p_ned)
        return gap - tilt > self.learn_gap_m

    def _passed(self, p_ned: Vec3, nx: float, ny: float, f: Vec3 | None) -> bool:
        """Not touching and ``pass_gap_m`` beyond where the obstacle was along the normal: beyond the last touching
        sample's position (the face left the obstacle's plane: a pole or a wall end slipped past it), and, when the
        contact point is known, the face beyond its plane too (before any touch, that plane alone). Nothing is
        there to slide along. A touch short of the plane does not count on its own: a light vehicle's gust, with
        the wind estimate held, can read as a touch a quarter metre before the wall, and the way on to the wall
        then looked like the obstacle slipping past (the mode manager went around a wall it had not reached).
        Only with no force on the cage in any direction: a branch the cage slipped under still presses on it
        (down, not along n), and the detour from there would run into it at once."""
        if self.pass_gap_m <= 0.0:
            return False
        if f is not None and f[0] * f[0] + f[1] * f[1] + f[2] * f[2] >= (TOUCH_RELEASE_FRAC * self.f_touch_eff_n) ** 2:
            return False  # something still pushes on the cage
        pt = self._p_touch
        if pt is not None and nx * (pt[0] - p_ned[0]) + ny * (pt[1] - p_ned[1]) <= self.pass_gap_m:
            return False
        if self._plane is None:
            return pt is not None
        if pt is None and self.mean.total_weight > 0.0:
            return False
        gap, tilt = self._plane_gap(p_ned)
        return gap + tilt < -self.pass_gap_m  # beyond any surface the normal's uncertainty allows

    def ready(self) -> bool:
        return self.status == "ready"

