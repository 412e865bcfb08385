"""RETREAT, APPROACH, SLIDE and RESUME command laws (DESIGN.md 7, thesis 2.3-2.6). Pure, deterministic.

World NED, body FRD, thrust along ``-z_b``; ``n`` is a wall normal pointing from the wall into the
vehicle side, ``t = (-n_y, n_x)`` the wall tangent (see :mod:`companion.contact.wallmap`).

Every controller has ``activate(t, state, prev_cmd, ...)`` and
``update(t, dt, p_ned, v_ned, q_ned_frd, omega_frd, est, wall, ...) -> (AttitudeCommand | None, diag)``
and a ``status`` attribute. ``update`` returns ``None`` for any non-finite input or output ("no safe
command": the manager escalates).

**Output stage** (shared, :class:`_Shaper`): the laws build a thrust force vector ``F`` (NED, the
force the rotors must produce; ``F_g = -m g e3``). ``F_z`` is bounded to ``[-thrust_max, -0.2 m g]``,
the horizontal part to ``|F_z| tan(max_tilt)`` and ``|F| <= thrust_max``; attitude: body z along
``-F``, heading the yaw set-point; thrust ``T = F·(-b3_current)`` (Lee's projection), in
``[0, thrust_max]``. *Bumpless*: for ``t - t_activate`` the output force is
``β F_prev + (1-β) F`` with ``β = exp(-(t - t_act)/tau_blend)`` and ``F_prev = -T_prev b3(q_prev)``
the force the previous command asked for; the yaw set-point starts at the previous command's yaw
and moves with the saturating law ``ψ̇ = sgn(e) ψ̇_max (1 - e^{-k|e|})`` (never past the target,
never more than ``max_yaw_lead_rad`` from the measured yaw).

**RETREAT** (2.3.1): retreat point ``p_r = p + (d_s - s) n`` with ``s = (p - p_c)·n`` the progress
from the contact point ``p_c`` along the contact normal (purely normal motion, no lateral shift);
velocity reference ``sat(kp (p_r - p), v_max)``, acceleration ``kv (v_ref - v)`` bounded, vertical
PD on the activation altitude; yaw to :func:`face_yaw_for_wall`. ``stuck`` when ``s`` has not
increased by ``stuck_progress_m`` for ``stuck_time_s``; ``done`` when progress (``d_s - s <
pos_tol``), ``|ω_z|``, planar speed and yaw error are all within limits for ``n_hold`` samples.

**APPROACH** (2.3.2): toward the wall at ``v_app`` along ``-n`` (normal push bounded by
``f_push_max_n``), tangential position held until touching (``f̂_ned·n > f_touch_n``, hysteresis),
then a tangential speed ``s v_tan`` in the sliding direction. While touching, every sample adds
``w = w_r w_n`` and the yaw to a confidence-weighted circular mean (the wall yaw); the yaw target
is the chosen face's yaw before contact, then the measured yaw (the contact squares the face up)
and, once a fifth of ``W_min`` is in, the weighted mean. ``ready`` when touching, ``Σw > W_min``,
``|ψ - ψ_wall| < yaw_align``, ``|ω_z|`` small and ``s v_t > α_v v_tan``; ``no_contact`` after
``timeout_s`` or ``max_travel_m`` toward the wall without touching.

**SLIDE** (2.4-2.6): normal channel in admittance form: ``v_n,ref = -v_adm / (1 + exp(k_adm
(|e_ψ| - ψ_0)))`` (toward the wall) integrated into the reference distance ``d_ref`` (kept within
``e_pn_max`` of the measured distance), ``f_n = k_n e_pn + d_n e_vn - F_c`` (``e = ref - meas``,
``F_c α_ψ`` the desired contact force pressing into the wall, pressed only while the face is
square: at a wall end the contact sits under one side of the face, its yaw moment turns the vehicle,
and a full press would hold that yaw error, which stops the tangential motion), bounded. Tangential channel:
``α_ψ = 1/(1 + exp(k_αψ (|e_ψ| - ψ_α)))``, ``α_n = 1/(1 + exp(k_αn (|v_n| - v_αn)))``,
``v_t = sat(s v_slide α_ψ α_n)``, zero when ``α_ψ α_n < alpha_floor`` or the wall confidence is
below ``min_confidence``, smoothed first-order with ``tau_acc`` when speeding up and the faster
``tau_dec`` when slowing down, integrated to a tangential reference (error bounded by ``e_pt_max``),
``f_t = k_t e_pt + d_t e_vt``. ``F = F_g + F_n n + F_t t - F_d + F_z`` with the damping /
disturbance term ``F_d = c_damp v_xy + k_dist (f̂_ned·t) t`` (friction compensation, bounded) and
the altitude PD ``F_z``. Yaw: the chosen face square to the current wall line. Status
``reset_to_approach`` when ``|e_ψ| > psi_reset`` (2.5.1), ``passed`` when the contact face
(``face_offset_m`` from the centre) is beyond the wall line by ``pass_margin_m`` while the
(low-passed) tangential velocity is in the sliding direction, for ``n_pass`` samples (2.6).

**RESUME**: blend from the last SLIDE command to the tracking controller's command over
``t_blend_s`` (smoothstep on the force vector, yaw and thrust), and :meth:`Resume.resume_reference`
moves a reference point from the vehicle to the rejoin point on the remaining mission path at a
bounded, acceleration-limited speed (never more than ``max_lag_m`` ahead of the vehicle).

Parameters: :class:`companion.config.RetreatConfig`, ``ApproachConfig``, ``SlideConfig`` and
``ResumeConfig`` (``retreat:``, ``approach:``, ``slide:``, ``resume:`` in the companion file).

Plain floats on the per-sample path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import ApproachConfig, ResumeConfig, RetreatConfig, SlideConfig, Vehicle
from companion.estimation.wrench import WrenchEstimate
from companion.modes.stabilize import attitude_from_force
from companion.mission.reference import MissionReference, RefSample
from companion.maths.rotations import q_rotate, wrap_pi, yaw_of
from companion.types import AttitudeCommand
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, thrust_curve
from companion.contact.wallmap import (CircularMean, WallLine, face_for_wall, w_normal, w_rot, wall_normal_from_yaw, yaw_for_face,
                      yaw_rate_law)

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Vec2 = tuple[float, float]
_EXP_MAX = 60.0
MIN_LIFT_FRACTION = 0.2


def _sig(x: float) -> float:
    """1 / (1 + exp(x)) without overflow."""
    return 1.0 / (1.0 + math.exp(_EXP_MAX if x > _EXP_MAX else -_EXP_MAX if x < -_EXP_MAX else x))


def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def heading_of(q: Quat) -> float:
    """The yaw ``ψ`` with ``attitude_from_force(F, ψ) == q`` (Lee's ``b1c``: ``b2 ⟂ (cos ψ, sin ψ, 0)``);
    equals the ZYX yaw for a level attitude."""
    w, x, y, z = q
    b2x, b2y = 2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z)
    return math.atan2(-b2x, b2y)


@dataclass(frozen=True, slots=True)
class KinState:
    """Vehicle state at a mode switch."""

    p_ned: Vec3
    v_ned: Vec3
    q_ned_frd: Quat
    omega_frd: Vec3 = (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- output stage
class _Shaper:
    """Force vector -> bounded, bumpless AttitudeCommand (see the module docstring)."""

    __slots__ = ("m", "curve", "tan_tilt", "t_max", "f_lift_min", "tau", "yr_max", "yk", "lead", "t0", "Fp", "yaw_sp",
                 "yaw_rate")

    def __init__(self, mass: float, curve: ThrustCurve, max_tilt: float, thrust_max_frac: float, tau_blend: float,
                 yaw_rate_max: float, yaw_k: float, yaw_lead: float):
        self.m, self.curve = mass, curve
        self.tan_tilt = math.tan(max_tilt)
        self.t_max = thrust_max_frac * curve.max_thrust_n
        self.f_lift_min = MIN_LIFT_FRACTION * mass * GRAVITY_M_S2
        self.tau, self.yr_max, self.yk, self.lead = tau_blend, yaw_rate_max, yaw_k, yaw_lead
        self.t0 = 0.0
        self.Fp: Vec3 = (0.0, 0.0, -mass * GRAVITY_M_S2)
        self.yaw_sp = 0.0
        self.yaw_rate = 0.0

    def start(self, t: float, prev: AttitudeCommand | None, q_cur: Quat) -> None:
        self.t0 = t
        self.Fp = (0.0, 0.0, -self.m * GRAVITY_M_S2)
        self.yaw_sp = yaw_of(q_cur)
        self.yaw_rate = 0.0
        if prev is not None:
            T = prev.thrust_n
            q = prev.q_ned_frd
            if math.isfinite(T + q[0] + q[1] + q[2] + q[3]) and T > 0.0:
                b3 = q_rotate(q, (0.0, 0.0, 1.0))
                F = (-T * b3[0], -T * b3[1], -T * b3[2])
                if F[2] < -self.f_lift_min:
                    self.Fp = self.bound(*F)
                self.yaw_sp = heading_of(q)

    def bound(self, Fx: float, Fy: float, Fz: float) -> Vec3:
        tm = self.t_max
        Fz = _clamp(Fz, -0.98 * tm, -self.f_lift_min)
        h = math.sqrt(Fx * Fx + Fy * Fy)
        h_lim = min(-Fz * self.tan_tilt, math.sqrt(tm * tm - Fz * Fz))
        if h > h_lim:
            s = h_lim / h
            Fx, Fy = Fx * s, Fy * s
        return Fx, Fy, Fz

    def yaw_step(self, dt: float, yaw_target: float, yaw_cur: float) -> float:
        e = wrap_pi(yaw_target - self.yaw_sp)
        r = yaw_rate_law(e, self.yr_max, self.yk)
        if dt > 0.0 and abs(r * dt) > abs(e):
            r = e / dt
        ys = wrap_pi(self.yaw_sp + r * max(dt, 0.0))
        lead = wrap_pi(ys - yaw_cur)
        if lead > self.lead:
            ys = wrap_pi(yaw_cur + self.lead)
        elif lead < -self.lead:
            ys = wrap_pi(yaw_cur - self.lead)
        self.yaw_sp, self.yaw_rate = ys, r
        return ys

    def emit(self, t: float, Fx: float, Fy: float, Fz: float, q_cur: Quat) -> tuple[AttitudeCommand | None, Vec3]:
        Fx, Fy, Fz = self.bound(Fx, Fy, Fz)
        el = t - self.t0
        if el < 6.0 * self.tau:
            b = math.exp(-max(el, 0.0) / self.tau)
            Fp = self.Fp
            Fx, Fy, Fz = self.bound(b * Fp[0] + (1.0 - b) * Fx, b * Fp[1] + (1.0 - b) * Fy, b * Fp[2] + (1.0 - b) * Fz)
        F = (Fx, Fy, Fz)
        if not math.isfinite(Fx + Fy + Fz + self.yaw_sp):
            return None, F
        q = attitude_from_force(F, self.yaw_sp)
        w, x, y, z = q_cur
        b3x, b3y, b3z = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
        T = _clamp(-(Fx * b3x + Fy * b3y + Fz * b3z), 0.0, self.t_max)
        if not math.isfinite(T + q[0] + q[1] + q[2] + q[3]):
            return None, F
        return AttitudeCommand(q, self.curve.normalized(T), T, self.yaw_rate), F


def _f_ext_ned(est: WrenchEstimate | None, q: Quat) -> Vec3 | None:
    if est is None or not est.valid:
        return None
    f = est.f_ext_frd
    if not math.isfinite(f[0] + f[1] + f[2]):
        return None
    return q_rotate(q, f)


def _unit_xy(v: Sequence[float]) -> Vec2 | None:
    h = math.hypot(v[0], v[1])
    if not (h > 1e-6 and math.isfinite(h)):
        return None
    return (v[0] / h, v[1] / h)


# --------------------------------------------------------------------------- RETREAT
@dataclass(slots=True)
class RetreatDiag:
    progress_m: float = 0.0
    remaining_m: float = 0.0
    yaw_err_rad: float = 0.0
    F_ned: Vec3 = (0.0, 0.0, 0.0)
    hold_count: int = 0
    status: str = "idle"


class Retreat:
    def __init__(self, vehicle: Vehicle, cfg: RetreatConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = c = cfg if cfg is not None else RetreatConfig()
        self.m = float(vehicle.mass_kg)
        self.out = _Shaper(self.m, curve or thrust_curve(vehicle), c.max_tilt_rad, c.thrust_max_frac, c.tau_blend_s,
                           c.yaw_rate_max_rad_s, c.yaw_k_1_rad, c.max_yaw_lead_rad)
        self.status = "idle"
        self.n: Vec2 = (1.0, 0.0)
        self.p_c: Vec2 = (0.0, 0.0)
        self.p_r: Vec2 = (0.0, 0.0)
        self.z_hold = 0.0
        self.yaw_target = 0.0
        self.face = "+x"
        self._t0 = self._t_best = 0.0
        self._best = 0.0
        self._hold = 0

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, contact_point_ned: Sequence[float],
                 contact_normal_ned: Sequence[float] | None, z_hold: float | None = None) -> bool:
        """Start retreating. The normal (from the obstacle into the vehicle) is made horizontal; if it is
        unusable the direction from the contact point to the vehicle is used. False: no direction."""
        p = state.p_ned
        n = _unit_xy(contact_normal_ned) if contact_normal_ned is not None else None
        if n is None:
            n = _unit_xy((p[0] - contact_point_ned[0], p[1] - contact_point_ned[1]))
        if n is None or not math.isfinite(contact_point_ned[0] + contact_point_ned[1] + p[0] + p[1] + p[2]):
            self.status = "failed"
            return False
        self.n = n
        self.p_c = (float(contact_point_ned[0]), float(contact_point_ned[1]))
        s = (p[0] - self.p_c[0]) * n[0] + (p[1] - self.p_c[1]) * n[1]
        k = self.cfg.d_s_m - s
        self.p_r = (p[0] + k * n[0], p[1] + k * n[1])
        self.z_hold = p[2] if z_hold is None else z_hold
        self.yaw_target, self.face = face_for_wall(n, yaw_of(state.q_ned_frd))
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self._t0 = self._t_best = t
        self._best = s
        self._hold = 0
        self.status = "active"
        return True

    def progress(self, p_ned: Sequence[float]) -> float:
        return (p_ned[0] - self.p_c[0]) * self.n[0] + (p_ned[1] - self.p_c[1]) * self.n[1]

    def update(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
               est: WrenchEstimate | None = None, wall: WallLine | None = None) -> tuple[AttitudeCommand | None, RetreatDiag]:
        c = self.cfg
        diag = RetreatDiag(status=self.status)
        if self.status == "idle" or self.status == "failed":
            return None, diag
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(omega_frd) + dt + t):
            return None, diag
        m, n = self.m, self.n
        ex, ey = self.p_r[0] - p_ned[0], self.p_r[1] - p_ned[1]
        vrx, vry = c.kp_pos_1_s * ex, c.kp_pos_1_s * ey
        h = math.hypot(vrx, vry)
        if h > c.v_max_m_s:
            vrx, vry = vrx * c.v_max_m_s / h, vry * c.v_max_m_s / h
        ax, ay = c.kv_1_s * (vrx - v_ned[0]), c.kv_1_s * (vry - v_ned[1])
        h = math.hypot(ax, ay)
        if h > c.a_max_m_s2:
            ax, ay = ax * c.a_max_m_s2 / h, ay * c.a_max_m_s2 / h
        az = _clamp(c.kp_z_1_s2 * (self.z_hold - p_ned[2]) - c.kd_z_1_s * v_ned[2], -c.a_z_max_m_s2, c.a_z_max_m_s2)
        yaw = yaw_of(q_ned_frd)
        self.out.yaw_step(dt, self.yaw_target, yaw)
        cmd, F = self.out.emit(t, m * ax, m * ay, m * (az - GRAVITY_M_S2), q_ned_frd)
        # progress, stuck, done
        s = self.progress(p_ned)
        rem = c.d_s_m - s
        e_yaw = wrap_pi(self.yaw_target - yaw)
        if s > self._best + c.stuck_progress_m:
            self._best, self._t_best = s, t
        ok = (rem < c.pos_tol_m and abs(omega_frd[2]) < c.yaw_rate_tol_rad_s and math.hypot(v_ned[0], v_ned[1]) <
              c.speed_tol_m_s and abs(e_yaw) < c.yaw_tol_rad)
        self._hold = self._hold + 1 if ok else 0
        if self.status == "active":
            if self._hold >= c.n_hold:
                self.status = "done"
            elif rem >= c.pos_tol_m and t - self._t_best > c.stuck_time_s:
                self.status = "stuck"
            elif t - self._t0 > c.timeout_s:
                self.status = "timeout"
        diag.progress_m, diag.remaining_m, diag.yaw_err_rad, diag.F_ned = s, rem, e_yaw, F
        diag.hold_count, diag.status = self._hold, self.status
        return cmd, diag

    def done(self) -> bool:
        return self.status == "done"


# --------------------------------------------------------------------------- APPROACH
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
    def __init__(self, vehicle: Vehicle, cfg: ApproachConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = c = cfg if cfg is not None else ApproachConfig()
        self.m = float(vehicle.mass_kg)
        self.out = _Shaper(self.m, curve or thrust_curve(vehicle), c.max_tilt_rad, c.thrust_max_frac, c.tau_blend_s,
                           c.yaw_rate_max_rad_s, c.yaw_k_1_rad, c.max_yaw_lead_rad)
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
        self._s_hold = 0.0
        self._vt_ref = 0.0
        self._n0 = 0.0
        self._t0 = 0.0
        self.z_hold = 0.0

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, wall_normal_xy: Sequence[float],
                 direction: int, face: str | None = None, z_hold: float | None = None) -> bool:
        """Start approaching the wall with normal ``wall_normal_xy`` (from the wall into the vehicle);
        ``direction`` (+1/-1) is the sliding direction along ``t = (-n_y, n_x)``."""
        n = _unit_xy(wall_normal_xy)
        p = state.p_ned
        if n is None or not math.isfinite(p[0] + p[1] + p[2]):
            self.status = "failed"
            return False
        self.n, self.t_xy = n, (-n[1], n[0])
        self.nmean.reset()
        self.s = 1 if direction >= 0 else -1
        yaw = yaw_of(state.q_ned_frd)
        if face is None:
            self.yaw_face, self.face = face_for_wall(n, yaw)
        else:
            self.face, self.yaw_face = face, yaw_for_face(n, face)
        self.mean.reset()
        self.touching = False
        self._mz = 0.0
        self._s_hold = self.t_xy[0] * p[0] + self.t_xy[1] * p[1]
        self._n0 = n[0] * p[0] + n[1] * p[1]
        self._vt_ref = 0.0
        self._t0 = t
        self.z_hold = p[2] if z_hold is None else z_hold
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self.status = "approaching"
        return True

    @property
    def sum_w(self) -> float:
        return self.mean.total_weight

    def wall_yaw(self) -> float | None:
        """Confidence-weighted mean of the vehicle's yaw while touching (the face-square yaw)."""
        return self.mean.mean()

    def force_normal(self) -> Vec2 | None:
        """Force-based wall normal (friction removed), None before enough weight."""
        a = self.nmean.mean()
        c = self.cfg
        if (not c.force_normal_fallback or a is None or self.nmean.total_weight < c.n_force_frac * c.w_min
                or self.mean.total_weight < c.n_force_after_w * c.w_min):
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

    def update(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
               est: WrenchEstimate | None = None, wall: WallLine | None = None) -> tuple[AttitudeCommand | None, ApproachDiag]:
        c = self.cfg
        diag = ApproachDiag(status=self.status)
        if self.status in ("idle", "failed"):
            return None, diag
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(omega_frd) + dt + t):
            return None, diag
        m = self.m
        (nx, ny), (tx, ty) = self.n, self.t_xy
        v_n = nx * v_ned[0] + ny * v_ned[1]
        v_t = tx * v_ned[0] + ty * v_ned[1]
        f = _f_ext_ned(est, q_ned_frd)
        f_n = nx * f[0] + ny * f[1] if f is not None else 0.0
        if self.touching:
            self.touching = f_n > 0.5 * c.f_touch_n
        else:
            self.touching = f_n > c.f_touch_n
        # normal: toward the wall at v_app, push bounded
        a_n = _clamp(c.kv_1_s * (-c.v_app_m_s - v_n), -c.f_push_max_n / m, c.a_max_m_s2)
        # tangential: hold, then move in the sliding direction while touching
        s_t = tx * p_ned[0] + ty * p_ned[1]
        a = 1.0 - math.exp(-max(dt, 0.0) / c.tau_tan_s)
        if self.touching:
            self._s_hold = s_t
            self._vt_ref += a * (self.s * c.v_tan_m_s - self._vt_ref)
        else:
            self._vt_ref += a * (_clamp(c.kp_t_1_s * (self._s_hold - s_t), -c.v_tan_m_s, c.v_tan_m_s) - self._vt_ref)
        a_t = _clamp(c.kv_1_s * (self._vt_ref - v_t), -c.a_max_m_s2, c.a_max_m_s2)
        if self.touching and f is not None and c.k_fric > 0.0:
            a_t -= _clamp(c.k_fric * (tx * f[0] + ty * f[1]), -c.f_fric_max_n, c.f_fric_max_n) / m
        az = _clamp(c.kp_z_1_s2 * (self.z_hold - p_ned[2]) - c.kd_z_1_s * v_ned[2], -c.a_z_max_m_s2, c.a_z_max_m_s2)
        yaw = yaw_of(q_ned_frd)
        mz = est.m_ext_frd[2] if est is not None and est.valid and est.moment_valid else 0.0
        if not math.isfinite(mz):
            mz = 0.0
        self._mz += (1.0 - math.exp(-max(dt, 0.0) / c.tau_mz_s)) * (mz - self._mz)
        w = 0.0
        if self.touching:
            w_m = 1.0 / (1.0 + (self._mz / c.m_flush_nm) ** 4) if c.m_flush_nm > 0.0 else 1.0
            w = w_rot(omega_frd[2], c.k_r_s_rad) * w_normal(v_n, c.k_n_s_m, c.v0_m_s) * w_m
            self.mean.add(yaw, w)
            if f is not None and c.force_normal_fallback:  # the force-based normal is only kept for the fallback
                fx, fy = f[0], f[1]
                sp = math.hypot(v_ned[0], v_ned[1])
                if sp > c.v_slip_min_m_s:  # slipping: friction along -v, removed (static: direction unknown)
                    ux, uy = v_ned[0] / sp, v_ned[1] / sp
                    fu = fx * ux + fy * uy
                    fx, fy = fx - fu * ux, fy - fu * uy
                    if math.hypot(fx, fy) > c.f_touch_n:
                        self.nmean.add(math.atan2(fy, fx), w)
        nf = self.force_normal()
        wy = self.mean.mean()
        if nf is None and wy is not None and self.mean.total_weight >= 0.2 * c.w_min:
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
            target = yaw + _clamp(c.k_yaw_adm_rad_nm * self._mz, -c.yaw_adm_max_rad, c.yaw_adm_max_rad)
        elif wy is not None and self.mean.total_weight >= 0.2 * c.w_min:
            target = wy
        else:
            target = yaw
        self.out.yaw_step(dt, target, yaw)
        Fx = m * (a_n * nx + a_t * tx)
        Fy = m * (a_n * ny + a_t * ty)
        cmd, F = self.out.emit(t, Fx, Fy, m * (az - GRAVITY_M_S2), q_ned_frd)
        # status
        if self.status != "no_contact":
            ready = (self.touching and self.mean.total_weight > c.w_min and wy is not None
                     and abs(wrap_pi(yaw - wy)) < c.yaw_align_rad and abs(omega_frd[2]) < c.yaw_rate_align_rad_s
                     and self.s * v_t > c.alpha_v * c.v_tan_m_s)
            if ready:
                self.status = "ready"
            elif self.touching:
                self.status = "touching"
            elif self.mean.total_weight <= 0.0 and (t - self._t0 > c.timeout_s or
                                                    self._n0 - (nx * p_ned[0] + ny * p_ned[1]) > c.max_travel_m):
                self.status = "no_contact"
            else:
                self.status = "approaching" if self.mean.total_weight <= 0.0 else "touching"
        diag.f_n, diag.v_n, diag.v_t, diag.w, diag.sum_w = f_n, v_n, v_t, w, self.mean.total_weight
        diag.wall_yaw, diag.F_ned, diag.status = wy, F, self.status
        return cmd, diag

    def ready(self) -> bool:
        return self.status == "ready"


# --------------------------------------------------------------------------- SLIDE
@dataclass(slots=True)
class SlideDiag:
    e_psi: float = 0.0
    dist_m: float = 0.0  # signed distance of the vehicle centre from the wall line
    d_ref_m: float = 0.0
    f_n: float = 0.0  # along n (negative: into the wall)
    f_t: float = 0.0  # along t
    v_t_target: float = 0.0
    v_t_cmd: float = 0.0  # smoothed
    alpha_psi: float = 0.0
    alpha_n: float = 0.0
    direction: int = 1
    F_ned: Vec3 = (0.0, 0.0, 0.0)
    status: str = "idle"


def slide_direction(wall: WallLine, p_xy: Sequence[float], target_xy: Sequence[float],
                    v_xy: Sequence[float] | None = None) -> int:
    """+1 / -1 along ``wall.t_xy`` toward the target (the remaining mission path); ties: the velocity, then +1."""
    tx, ty = wall.t_xy
    a = tx * (target_xy[0] - p_xy[0]) + ty * (target_xy[1] - p_xy[1])
    if abs(a) < 1e-3 and v_xy is not None:
        a = tx * v_xy[0] + ty * v_xy[1]
    return -1 if a < 0.0 else 1


class Slide:
    def __init__(self, vehicle: Vehicle, cfg: SlideConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = c = cfg if cfg is not None else SlideConfig()
        self.m = float(vehicle.mass_kg)
        self.out = _Shaper(self.m, curve or thrust_curve(vehicle), c.max_tilt_rad, c.thrust_max_frac, c.tau_blend_s,
                           c.yaw_rate_max_rad_s, c.yaw_k_1_rad, c.max_yaw_lead_rad)
        self.status = "idle"
        self.wall: WallLine | None = None
        self.u: Vec2 = (0.0, 1.0)  # sliding direction (world)
        self.s = 1
        self.face = "+x"
        self.z_ref = 0.0
        self.d_ref = 0.0
        self.s_ref = 0.0
        self.v_f = 0.0
        self.v_t_lp = 0.0
        self._pass = 0

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, wall: WallLine,
                 target_xy: Sequence[float], face: str | None = None, z_ref: float | None = None,
                 direction: int = 0) -> bool:
        """Start sliding along ``wall`` toward ``target_xy`` (``direction`` ±1 overrides the target)."""
        p, v = state.p_ned, state.v_ned
        if wall is None or not math.isfinite(wall.offset_m + wall.theta_rad + p[0] + p[1] + p[2] + v[0] + v[1]):
            self.status = "failed"
            return False
        self.wall = wall
        self.s = (1 if direction > 0 else -1) if direction else slide_direction(wall, p, target_xy, v)
        tx, ty = wall.t_xy
        self.u = (self.s * tx, self.s * ty)
        self.face = face if face is not None else face_for_wall(wall.n_xy, yaw_of(state.q_ned_frd))[1]
        self.z_ref = p[2] if z_ref is None else z_ref
        self.d_ref = wall.signed_distance(p)
        self.s_ref = wall.along(p)
        v_t = tx * v[0] + ty * v[1]
        self.v_f = _clamp(v_t, -self.cfg.v_t_max_m_s, self.cfg.v_t_max_m_s) if self.s * v_t > 0.0 else 0.0
        self.v_t_lp = v_t
        self._pass = 0
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self.status = "sliding"
        return True

    def update(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
               est: WrenchEstimate | None = None, wall: WallLine | None = None) -> tuple[AttitudeCommand | None, SlideDiag]:
        c = self.cfg
        diag = SlideDiag(status=self.status, direction=self.s)
        if self.wall is None or self.status in ("idle", "failed"):
            return None, diag
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(omega_frd) + dt + t):
            return None, diag
        if wall is not None and math.isfinite(wall.offset_m + wall.n_xy[0] + wall.n_xy[1]):
            self.wall = wall
        wl = self.wall
        (nx, ny), (tx, ty) = wl.n_xy, wl.t_xy
        # keep the sliding direction through refits
        s = 1 if self.u[0] * tx + self.u[1] * ty >= 0.0 else -1
        self.s, self.u = s, (s * tx, s * ty)
        dt = max(dt, 0.0)
        m = self.m
        yaw = yaw_of(q_ned_frd)
        yaw_des = yaw_for_face(wl.n_xy, self.face)
        e_psi = wrap_pi(yaw_des - yaw)
        ae = abs(e_psi)
        # normal channel (admittance)
        d = nx * p_ned[0] + ny * p_ned[1] - wl.offset_m
        v_n = nx * v_ned[0] + ny * v_ned[1]
        v_n_ref = -c.v_adm_m_s * _sig(c.k_adm_1_rad * (ae - c.psi_0_rad))
        self.d_ref = _clamp(self.d_ref + v_n_ref * dt, d - c.e_pn_max_m, d + c.e_pn_max_m)
        a_psi = _sig(c.k_alpha_psi_1_rad * (ae - c.psi_alpha_rad))
        # the contact force is pressed only with the face square (alpha_psi): a contact off the face
        # centre (a wall end under one side of the face) turns the vehicle, and pressing on would hold
        # the yaw error (and with it the tangential motion) at bay
        f_n = _clamp(c.k_n_n_m * (self.d_ref - d) + c.d_n_n_s_m * (v_n_ref - v_n) - c.f_contact_n * a_psi,
                     -c.f_n_max_n, c.f_n_max_n)
        # tangential channel
        s_t = tx * p_ned[0] + ty * p_ned[1]
        v_t = tx * v_ned[0] + ty * v_ned[1]
        a_n = _sig(c.k_alpha_n_s_m * (abs(v_n) - c.v_n_alpha_m_s))
        prod = a_psi * a_n
        if prod < c.alpha_floor or wl.confidence < c.min_confidence or ae > c.psi_reset_rad:
            v_tgt = 0.0
        else:
            v_tgt = _clamp(s * c.v_slide_m_s * prod, -c.v_t_max_m_s, c.v_t_max_m_s)
        tau = c.tau_acc_s if (abs(v_tgt) > abs(self.v_f) and v_tgt * self.v_f >= 0.0) else c.tau_dec_s
        self.v_f += (1.0 - math.exp(-dt / tau)) * (v_tgt - self.v_f)
        self.s_ref = _clamp(self.s_ref + self.v_f * dt, s_t - c.e_pt_max_m, s_t + c.e_pt_max_m)
        f_t = c.k_t_n_m * (self.s_ref - s_t) + c.d_t_n_s_m * (self.v_f - v_t)
        # damping / disturbance compensation
        Fdx, Fdy = c.c_damp_n_s_m * v_ned[0], c.c_damp_n_s_m * v_ned[1]
        f = _f_ext_ned(est, q_ned_frd)
        if f is not None and c.k_dist > 0.0:
            ft = _clamp(c.k_dist * (tx * f[0] + ty * f[1]), -c.f_dist_max_n, c.f_dist_max_n)
            Fdx += ft * tx
            Fdy += ft * ty
        az = _clamp(c.kp_z_1_s2 * (self.z_ref - p_ned[2]) - c.kd_z_1_s * v_ned[2], -c.a_z_max_m_s2, c.a_z_max_m_s2)
        Fx = f_n * nx + f_t * tx - Fdx
        Fy = f_n * ny + f_t * ty - Fdy
        Fz = m * (az - GRAVITY_M_S2)
        self.out.yaw_step(dt, yaw_des, yaw)
        cmd, F = self.out.emit(t, Fx, Fy, Fz, q_ned_frd)
        # wall end and yaw reset
        self.v_t_lp += (1.0 - math.exp(-dt / c.tau_v_pass_s)) * (v_t - self.v_t_lp)
        beyond = d - c.face_offset_m < -c.pass_margin_m
        self._pass = self._pass + 1 if (beyond and s * self.v_t_lp > c.v_pass_min_m_s) else 0
        if self.status == "sliding":
            if ae > c.psi_reset_rad:
                self.status = "reset_to_approach"
            elif self._pass >= c.n_pass:
                self.status = "passed"
        diag.e_psi, diag.dist_m, diag.d_ref_m, diag.f_n, diag.f_t = e_psi, d, self.d_ref, f_n, f_t
        diag.v_t_target, diag.v_t_cmd, diag.alpha_psi, diag.alpha_n = v_tgt, self.v_f, a_psi, a_n
        diag.direction, diag.F_ned, diag.status = s, F, self.status
        return cmd, diag

    def passed(self) -> bool:
        return self.status == "passed"


# --------------------------------------------------------------------------- RESUME
@dataclass(slots=True)
class ResumeDiag:
    blend: float = 0.0
    dist_to_target_m: float = 0.0
    status: str = "idle"


def _smoothstep(x: float) -> float:
    x = _clamp(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


class Resume:
    def __init__(self, vehicle: Vehicle, cfg: ResumeConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = cfg if cfg is not None else ResumeConfig()
        self.m = float(vehicle.mass_kg)
        self.curve = curve or thrust_curve(vehicle)
        self.status = "idle"
        self._t0 = 0.0
        self._Fs: Vec3 = (0.0, 0.0, -self.m * GRAVITY_M_S2)
        self._Ts = self.m * GRAVITY_M_S2
        self._yaw_s = 0.0
        self._ref_p: Vec3 | None = None
        self._ref_speed = 0.0
        self._ref_yaw = 0.0
        self._reached = False
        self._target: Vec3 | None = None
        self.blend = 0.0

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None) -> bool:
        """Start the hand-over from ``prev_cmd`` (the last SLIDE command; the hover force if None)."""
        q = state.q_ned_frd
        self._t0 = t
        self._Fs, self._Ts, self._yaw_s = (0.0, 0.0, -self.m * GRAVITY_M_S2), self.m * GRAVITY_M_S2, yaw_of(q)
        if prev_cmd is not None and math.isfinite(prev_cmd.thrust_n + sum(prev_cmd.q_ned_frd)) and prev_cmd.thrust_n > 0:
            b3 = q_rotate(prev_cmd.q_ned_frd, (0.0, 0.0, 1.0))
            T = prev_cmd.thrust_n
            self._Fs, self._Ts, self._yaw_s = (-T * b3[0], -T * b3[1], -T * b3[2]), T, heading_of(prev_cmd.q_ned_frd)
        p = state.p_ned
        self._ref_p = (float(p[0]), float(p[1]), float(p[2]))
        self._ref_yaw = yaw_of(q)
        self._ref_speed = 0.0
        self._reached = False
        self._target = None
        self.blend = 0.0
        self.status = "blending"
        return True

    def update(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
               est: WrenchEstimate | None = None, wall: WallLine | None = None,
               tracking_cmd: AttitudeCommand | None = None) -> tuple[AttitudeCommand | None, ResumeDiag]:
        """Blend of the frozen SLIDE command and ``tracking_cmd`` (the SE(3) controller's output on
        :meth:`resume_reference`). None without a (finite) tracking command."""
        diag = ResumeDiag(status=self.status)
        if self.status == "idle" or tracking_cmd is None:
            return None, diag
        qt, Tt = tracking_cmd.q_ned_frd, tracking_cmd.thrust_n
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(qt) + Tt + t):
            return None, diag
        b = _smoothstep((t - self._t0) / self.cfg.t_blend_s)
        self.blend = b
        if b >= 1.0:
            cmd = tracking_cmd
        else:
            b3 = q_rotate(qt, (0.0, 0.0, 1.0))
            Ft = (-Tt * b3[0], -Tt * b3[1], -Tt * b3[2])
            Fs = self._Fs
            F = ((1.0 - b) * Fs[0] + b * Ft[0], (1.0 - b) * Fs[1] + b * Ft[1], (1.0 - b) * Fs[2] + b * Ft[2])
            if not F[2] < 0.0:
                return None, diag
            yaw = wrap_pi(self._yaw_s + b * wrap_pi(heading_of(qt) - self._yaw_s))
            T = (1.0 - b) * self._Ts + b * Tt
            q = attitude_from_force(F, yaw)
            cmd = AttitudeCommand(q, self.curve.normalized(T), T, b * tracking_cmd.yaw_rate_ff)
        if self._target is not None:
            diag.dist_to_target_m = math.dist(p_ned, self._target)
        if b >= 1.0 and self._reached and self.status == "blending":
            self.status = "done"
        diag.blend, diag.status = b, self.status
        return cmd, diag

    def resume_reference(self, p_ned: Sequence[float], mission_ref_target: RefSample, dt: float = 0.0) -> RefSample:
        """Reference moving from the vehicle toward ``mission_ref_target.p_ned`` (the rejoin point on the
        remaining path) at a bounded, acceleration-limited speed, decelerating into it, never more than
        ``max_lag_m`` ahead of ``p_ned``; advances by ``dt``. Once there (and the vehicle within
        ``rejoin_tol_m``) the target itself is returned (hand-over to the mission)."""
        c = self.cfg
        tp = mission_ref_target.p_ned
        self._target = tp
        if self._ref_p is None:
            self._ref_p = (float(p_ned[0]), float(p_ned[1]), float(p_ned[2]))
            self._ref_yaw = mission_ref_target.yaw_rad
        rp = self._ref_p
        if not math.isfinite(sum(p_ned) + sum(tp) + dt):
            return RefSample(rp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), self._ref_yaw, 0.0,
                             mission_ref_target.segment_index, False)
        dt = max(dt, 0.0)
        ex, ey, ez = tp[0] - rp[0], tp[1] - rp[1], tp[2] - rp[2]
        dist = math.sqrt(ex * ex + ey * ey + ez * ez)
        v_allow = min(c.v_max_m_s, math.sqrt(2.0 * c.a_max_m_s2 * dist), self._ref_speed + c.a_max_m_s2 * dt)
        step = min(v_allow * dt, dist)
        self._ref_speed = v_allow
        if dist > 1e-9:
            ux, uy, uz = ex / dist, ey / dist, ez / dist
        else:
            ux = uy = uz = 0.0
        nx_, ny_, nz_ = rp[0] + ux * step, rp[1] + uy * step, rp[2] + uz * step
        # bounded deviation: do not run away from a vehicle that cannot follow
        lx, ly, lz = nx_ - p_ned[0], ny_ - p_ned[1], nz_ - p_ned[2]
        lag = math.sqrt(lx * lx + ly * ly + lz * lz)
        if lag > c.max_lag_m:
            k = c.max_lag_m / lag
            nx_, ny_, nz_ = p_ned[0] + lx * k, p_ned[1] + ly * k, p_ned[2] + lz * k
            self._ref_speed = min(self._ref_speed, c.v_max_m_s * 0.5)
        self._ref_p = (nx_, ny_, nz_)
        ye = wrap_pi(mission_ref_target.yaw_rad - self._ref_yaw)
        ys = _clamp(ye, -c.yaw_rate_max_rad_s * dt, c.yaw_rate_max_rad_s * dt)
        self._ref_yaw = wrap_pi(self._ref_yaw + ys)
        left = dist - step
        if left < 1e-6 and abs(ye - ys) < 1e-6:
            if math.dist(p_ned, tp) < c.rejoin_tol_m:
                self._reached = True
            return mission_ref_target if self._reached else RefSample(tp, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                                                                      mission_ref_target.yaw_rad, 0.0,
                                                                      mission_ref_target.segment_index, False)
        v = self._ref_speed if left > 0.0 else 0.0
        return RefSample((nx_, ny_, nz_), (ux * v, uy * v, uz * v), (0.0, 0.0, 0.0), self._ref_yaw,
                         ys / dt if dt > 0.0 else 0.0, mission_ref_target.segment_index, False)

    def done(self) -> bool:
        return self.status == "done"

    def retarget(self) -> None:
        """A new rejoin target follows (a staged rejoin): forget that the last one was reached."""
        self._reached = False
        if self.status == "done":
            self.status = "blending"


def closest_point_on_path(p_ned: Sequence[float], mission: MissionReference, from_segment: int = 0,
                          ahead_m: float = 0.0) -> tuple[Vec3, int]:
    """Closest point of the mission's remaining path (segments ``from_segment`` on) to ``p_ned``,
    moved ``ahead_m`` further along the path (within its segment): the rejoin point and its segment."""
    best_a, best_i, best_d = 0.0, -1, math.inf
    for i in range(max(0, from_segment), len(mission.segments)):
        sg = mission.segments[i]
        st, u = sg.start, sg.unit
        a = _clamp((p_ned[0] - st[0]) * u[0] + (p_ned[1] - st[1]) * u[1] + (p_ned[2] - st[2]) * u[2], 0.0, sg.length)
        dd = math.dist(p_ned, (st[0] + a * u[0], st[1] + a * u[1], st[2] + a * u[2]))
        if dd < best_d - 1e-12:
            best_a, best_i, best_d = a, i, dd
    if best_i < 0:
        return mission.final_p_ned, len(mission.segments)
    sg = mission.segments[best_i]
    a = _clamp(best_a + ahead_m, 0.0, sg.length)
    return (sg.start[0] + a * sg.unit[0], sg.start[1] + a * sg.unit[1], sg.start[2] + a * sg.unit[2]), best_i


__all__ = [
    "Approach", "ApproachDiag", "KinState", "Resume", "ResumeDiag", "Retreat", "RetreatDiag", "Slide", "SlideDiag",
    "closest_point_on_path", "heading_of", "slide_direction",
]
