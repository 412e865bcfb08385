"""SLIDE: along the wall toward the remaining path on the online wall line, until its end. Pure.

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
``f_t = k_t e_pt + d_t e_vt + I_t`` (``I_t``: the speed error's integral while sliding, bounded, bled off
while held). ``F = F_g + F_n n + F_t t - F_d + F_z`` with the damping /
disturbance term ``F_d = c_damp v_xy + k_dist (f̂_ned·t) t`` (friction compensation, bounded) and
the altitude PD ``F_z``. Yaw: the chosen face square to the current wall line. Status
``reset_to_approach`` when ``|e_ψ| > psi_reset`` (2.5.1), ``passed`` when the contact face
(``face_offset_m`` from the centre; by default half the cage's x size) is beyond the wall line by
``pass_margin_m`` while the (low-passed) tangential velocity is in the sliding direction and the wall no longer
pushes (the low-passed force along ``n`` below ``pass_force_frac`` of the contact force), or twice the margin
across with nothing pushing at any tangential speed, for ``pass_s``
(time summed over the samples, at any IMU rate) (2.6); ``blocked`` when it has not moved
``stall_progress_m`` along the sliding direction in ``stall_s``. The sliding direction is the mode manager's (:func:`slide_direction`, toward the remaining
path), kept through refits of the wall line.


Parameters: :class:`companion.config.SlideConfig` (``slide:`` in the companion file).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import SlideConfig, Vehicle
from companion.contact.approach_helpers import face_for_wall, yaw_for_face
from companion.contact.wall_line import WallLine
from companion.types import AttitudeCommand
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import wrap_pi, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, thrust_curve, vehicle_scale
from companion.modes.interface import ModeInputs, ModeOutput, ModeStatus
from companion.control.force import altitude_pd
from companion.maths.vectors import clamp
from companion.modes.shaper import (KinState, Quat, Vec2, Vec3, f_ext_ned, law_shaper, held_for, DURATION_TOL_S, sig,
                                    status_of)

_STATUS = {"passed": ModeStatus.DONE, "reset_to_approach": ModeStatus.RESET, "blocked": ModeStatus.BLOCKED}
# the target lies within this of straight behind the wall (along the tangent): no side is shorter, +1
SLIDE_DIRECTION_TIE_M = 0.1
# ... or, with the heading the path had before the impact given, within this bearing of straight behind the wall
# (from the vehicle, beyond the tie above): the way the path was heading along the wall decides. The vehicle's
# own drift along the wall between the impact and the slide (RETREAT, APPROACH squaring up: up to a metre) is as
# large as such a target's offset, and had flipped the side from run to run (session 16: seven two-wall runs
# slid the second wall the long way after a few decimetres of drift)
SLIDE_DIRECTION_TIE_BEARING_RAD = math.radians(20.0)
HEADING_MIN = 0.1  # the heading decides only with at least this much of it along the wall (unit vector)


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


def slide_direction(t_xy: Sequence[float], p_xy: Sequence[float], target_xy: Sequence[float],
                    heading_xy: Sequence[float] | None = None) -> int:
    """+1 / -1 along the wall tangent ``t_xy`` from ``p_xy`` toward ``target_xy`` (NED, m). A target within
    ``SLIDE_DIRECTION_TIE_M`` of straight behind the wall gives +1 (documented tie-break); with ``heading_xy`` (the
    unit horizontal direction the path had before the impact), a target within ``SLIDE_DIRECTION_TIE_BEARING_RAD``
    of straight behind (or within the tie) takes the heading's side along the wall, when it has one."""
    tx, ty = t_xy
    dx, dy = target_xy[0] - p_xy[0], target_xy[1] - p_xy[1]
    a = tx * dx + ty * dy
    tie = SLIDE_DIRECTION_TIE_M
    if heading_xy is not None:
        behind = abs(ty * dx - tx * dy)  # |n . d|: the target's distance from the wall's line through p
        tie = max(tie, math.tan(SLIDE_DIRECTION_TIE_BEARING_RAD) * behind)
        if abs(a) < tie:
            h = tx * heading_xy[0] + ty * heading_xy[1]
            if abs(h) >= HEADING_MIN:
                return 1 if h > 0.0 else -1
    if abs(a) < SLIDE_DIRECTION_TIE_M:
        return 1
    return 1 if a > 0.0 else -1


class Slide:
    def __init__(self, vehicle: Vehicle, cfg: SlideConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = c = cfg if cfg is not None else SlideConfig()
        self.m = float(vehicle.mass_kg)
        self.out = law_shaper(self.m, curve or thrust_curve(vehicle), c)
        # centre to the contact face along n (m): the setting, else half the cage's x size
        self.face_offset_m = c.face_offset_m if c.face_offset_m is not None else 0.5 * float(vehicle.cage.size_m[0])
        # the settings' forces in N and gains per N (they are relative to the vehicle: VehicleScale)
        w = vehicle_scale(vehicle).weight_n
        self.f_contact_n, self.f_n_max_n, self.f_dist_max_n = c.f_contact_mg * w, c.f_n_max_mg * w, c.f_dist_max_mg * w
        self._n_max_ratio = c.f_n_max_mg / c.f_contact_mg if c.f_contact_mg > 0.0 else 1.0
        self.f_contact_eff_n, self.f_n_max_eff_n = self.f_contact_n, self.f_n_max_n  # this sample's (f_noise_n)
        m = self.m
        self.k_n_n_m, self.d_n_n_s_m, self.k_t_n_m, self.d_t_n_s_m = m * c.k_n_1_s2, m * c.d_n_1_s, m * c.k_t_1_s2, m * c.d_t_1_s
        self.c_damp_n_s_m = m * c.c_damp_1_s
        self.f_t_int_max_n = c.f_t_int_max_mg * w
        self.f_t_int_max_eff_n, self.f_dist_max_eff_n = self.f_t_int_max_n, self.f_dist_max_n  # this sample's
        self._i_t = 0.0  # N: the tangential speed error's integral
        self._f_wall_lp = 0.0  # N: the estimated force along n (the wall pushing), low-passed (pass_force_tau_s)
        self._trust_now = 0.0  # this sample's trust in the wall line (_trust), for the reset threshold too
        self.status = "idle"
        self.wall: WallLine | None = None
        self.u: Vec2 = (0.0, 1.0)  # sliding direction (world)
        self.s = 1
        self.face = "+x"
        self.z_ref = 0.0
        self.d_ref = 0.0
        # the tangential reference's lead over the vehicle along the line (m): a lead, not a coordinate along the
        # line, which is measured from the world origin and jumps as a refit turns the line (1 deg at 10 m: 0.17 m)
        self.e_t_ref = 0.0
        self._p_t_prev: tuple[float, float] = (0.0, 0.0)  # the position the lead was last updated at (NED x, y)
        self.v_f = 0.0
        self.v_t_lp = 0.0
        self._pass = 0.0
        self._stall_t0 = 0.0
        self._stall_p0: tuple[float, float] = (0.0, 0.0)

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, wall: WallLine,
                 direction: int, face: str | None = None, z_ref: float | None = None) -> bool:
        """Start sliding along ``wall`` in ``direction`` (+1 along ``wall.t_xy``, -1 against it; the mode
        manager picks it toward the remaining path with :func:`slide_direction`)."""
        p, v = state.p_ned, state.v_ned
        if wall is None or not math.isfinite(wall.offset_m + wall.theta_rad + p[0] + p[1] + p[2] + v[0] + v[1]):
            self.status = "failed"
            return False
        self.wall = wall
        self.s = 1 if direction > 0 else -1
        tx, ty = wall.t_xy
        self.u = (self.s * tx, self.s * ty)
        self.face = face if face is not None else face_for_wall(wall.n_xy, yaw_of(state.q_ned_frd))[1]
        self.z_ref = p[2] if z_ref is None else z_ref
        self.d_ref = wall.signed_distance(p)
        self.e_t_ref = 0.0
        self._p_t_prev = (p[0], p[1])
        v_t = tx * v[0] + ty * v[1]
        self.v_f = clamp(v_t, -self.cfg.v_t_max_m_s, self.cfg.v_t_max_m_s) if self.s * v_t > 0.0 else 0.0
        self.v_t_lp = v_t
        self._i_t = 0.0
        self._f_wall_lp = self.f_contact_eff_n  # pressing, until the estimate says otherwise
        self._pass = 0.0
        self._stall_t0 = t  # progress along u is measured from here ...
        self._stall_p0 = (p[0], p[1])  # ... and this position
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self.status = "sliding"
        return True

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        """One sample along ``inp.wall``: DONE when the wall end is passed, RESET on a large yaw
        deviation, NO_COMMAND."""
        self.out.d_ned = inp.dist_ned  # the wind's force: counteracted, the rest is the law's
        fc = self.cfg.contact_noise_sigma * inp.f_noise_n
        if fc > self.f_contact_n:
            # the contact force kept above the wind's noise, the normal bound in proportion, and the tangential
            # bounds against friction too: the friction grows with the press (seed 1's r277: the 1 kg SIH quad in
            # gusts pressed with 4.2 N, its tangential pull bounded for the 0.54 N press of calm air, 17 s to a
            # stall on a plain wall)
            k = fc / self.f_contact_n if self.f_contact_n > 0.0 else 1.0  # f_contact_mg 0: no calm-air press to scale from
            self.f_contact_eff_n, self.f_n_max_eff_n = fc, max(self.f_n_max_n, self._n_max_ratio * fc)
            self.f_t_int_max_eff_n, self.f_dist_max_eff_n = k * self.f_t_int_max_n, k * self.f_dist_max_n
        else:
            self.f_contact_eff_n, self.f_n_max_eff_n = self.f_contact_n, self.f_n_max_n
            self.f_t_int_max_eff_n, self.f_dist_max_eff_n = self.f_t_int_max_n, self.f_dist_max_n
        cmd, diag = self._law(now, inp.dt, inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd, inp.est, inp.wall)
        return ModeOutput(cmd, None, status_of(cmd, diag.status, _STATUS), diag)

    def _law(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
             est: WrenchEstimate | None, wall: WallLine | None) -> tuple[AttitudeCommand | None, SlideDiag]:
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
        yaw = yaw_of(q_ned_frd)
        yaw_des = yaw_for_face(wl.n_xy, self.face)
        e_psi = wrap_pi(yaw_des - yaw)
        ae = abs(e_psi)
        d, v_n, f_n, a_psi = self._normal(dt, p_ned, v_ned, ae)
        v_t, f_t, v_tgt, a_n = self._tangential(dt, p_ned, v_ned, v_n, ae, a_psi)
        # damping / disturbance compensation
        Fdx, Fdy = self.c_damp_n_s_m * v_ned[0], self.c_damp_n_s_m * v_ned[1]
        f = f_ext_ned(est, q_ned_frd)
        # no estimate: no force says the wall still pushes (the low-pass decays; the geometry decides)
        f_wall = nx * f[0] + ny * f[1] if f is not None else 0.0
        self._f_wall_lp += (1.0 - math.exp(-dt / c.pass_force_tau_s)) * (f_wall - self._f_wall_lp)
        if f is not None and c.k_dist > 0.0:
            ft = clamp(c.k_dist * (tx * f[0] + ty * f[1]), -self.f_dist_max_eff_n, self.f_dist_max_eff_n)
            Fdx += ft * tx
            Fdy += ft * ty
        az = altitude_pd(c.kp_z_1_s2, c.kd_z_1_s, self.z_ref, p_ned[2], v_ned[2], c.a_z_max_m_s2)
        Fx = f_n * nx + f_t * tx - Fdx
        Fy = f_n * ny + f_t * ty - Fdy
        Fz = self.m * (az - GRAVITY_M_S2)
        self.out.yaw_step(dt, yaw_des, yaw)
        cmd, F = self.out.emit(t, Fx, Fy, Fz, q_ned_frd)
        self._update_status(dt, d, v_t, ae)
        self._check_progress(t, p_ned)
        diag.e_psi, diag.dist_m, diag.d_ref_m, diag.f_n, diag.f_t = e_psi, d, self.d_ref, f_n, f_t
        diag.v_t_target, diag.v_t_cmd, diag.alpha_psi, diag.alpha_n = v_tgt, self.v_f, a_psi, a_n
        diag.direction, diag.F_ned, diag.status = s, F, self.status
        return cmd, diag

    def _normal(self, dt: float, p_ned: Vec3, v_ned: Vec3, ae: float) -> tuple[float, float, float, float]:
        """Normal channel (admittance): distance from the wall line, normal speed, normal force, alpha_psi."""
        c = self.cfg
        nx, ny = self.wall.n_xy
        d = nx * p_ned[0] + ny * p_ned[1] - self.wall.offset_m
        v_n = nx * v_ned[0] + ny * v_ned[1]
        v_n_ref = -c.v_adm_m_s * sig(c.k_adm_1_rad * (ae - c.psi_0_rad))
        self.d_ref = clamp(self.d_ref + v_n_ref * dt, d - c.e_pn_max_m, d + c.e_pn_max_m)
        a_psi = sig(c.k_alpha_psi_1_rad * (ae - c.psi_alpha_rad))
        # the contact force is pressed only with the face square (alpha_psi): a contact off the face
        # centre (a wall end under one side of the face) turns the vehicle, and pressing on would hold
        # the yaw error (and with it the tangential motion) at bay
        f_n = clamp(self.k_n_n_m * (self.d_ref - d) + self.d_n_n_s_m * (v_n_ref - v_n) - self.f_contact_eff_n * a_psi,
                    -self.f_n_max_eff_n, self.f_n_max_eff_n)
        return d, v_n, f_n, a_psi

    def _tangential(self, dt: float, p_ned: Vec3, v_ned: Vec3, v_n: float, ae: float,
                    a_psi: float) -> tuple[float, float, float, float]:
        """Tangential channel: speed, force, speed target and alpha_n."""
        c, s = self.cfg, self.s
        tx, ty = self.wall.t_xy
        v_t = tx * v_ned[0] + ty * v_ned[1]
        a_n = sig(c.k_alpha_n_s_m * (abs(v_n) - c.v_n_alpha_m_s))
        trust = self._trust_now = self._trust()
        prod = max(a_psi, trust) * a_n
        if prod < c.alpha_floor or self.wall.confidence < c.min_confidence or ae > self._psi_reset(trust):
            v_tgt = 0.0
        else:
            v_tgt = clamp(s * c.v_slide_m_s * prod, -c.v_t_max_m_s, c.v_t_max_m_s)
        tau = c.tau_acc_s if (abs(v_tgt) > abs(self.v_f) and v_tgt * self.v_f >= 0.0) else c.tau_dec_s
        self.v_f += (1.0 - math.exp(-dt / tau)) * (v_tgt - self.v_f)
        pp = self._p_t_prev
        ds_t = tx * (p_ned[0] - pp[0]) + ty * (p_ned[1] - pp[1])  # the vehicle's step along the line
        self._p_t_prev = (p_ned[0], p_ned[1])
        self.e_t_ref = clamp(self.e_t_ref + self.v_f * dt - ds_t, -c.e_pt_max_m, c.e_pt_max_m)
        if c.t_integral_tau_s > 0.0:
            if v_tgt != 0.0:  # sliding: integrate the speed error (a stall against friction or a crosswind)
                self._i_t = clamp(self._i_t + dt * self.d_t_n_s_m / c.t_integral_tau_s * (self.v_f - v_t),
                                  -self.f_t_int_max_eff_n, self.f_t_int_max_eff_n)
            else:  # held (yaw off, moving off the wall): the integral bleeds off
                self._i_t *= math.exp(-dt / c.t_integral_tau_s)
        f_t = self.k_t_n_m * self.e_t_ref + self.d_t_n_s_m * (self.v_f - v_t) + self._i_t
        return v_t, f_t, v_tgt, a_n

    def _trust(self) -> float:
        """0 for a line below ``trust_confidence``, rising to 1 at confidence 1."""
        c = self.cfg
        conf = self.wall.confidence if self.wall is not None else 0.0
        return clamp((conf - c.trust_confidence) / (1.0 - c.trust_confidence), 0.0, 1.0) if c.trust_confidence < 1.0 else 0.0

    def _psi_reset(self, trust: float) -> float:
        c = self.cfg
        return c.psi_reset_trusted_rad if trust > 0.0 and c.psi_reset_trusted_rad > c.psi_reset_rad else c.psi_reset_rad

    def _check_progress(self, t: float, p_ned: Vec3) -> None:
        """``blocked`` when the vehicle has not moved ``stall_progress_m`` along the sliding direction in
        ``stall_s`` (the clock restarts at every such step): the displacement from the step's start along this
        sample's direction (a coordinate along ``u`` would be measured from the world origin, and ``u`` turns with
        every refit of the line)."""
        c = self.cfg
        p0 = self._stall_p0
        if self.u[0] * (p_ned[0] - p0[0]) + self.u[1] * (p_ned[1] - p0[1]) >= c.stall_progress_m:
            self._stall_t0, self._stall_p0 = t, (p_ned[0], p_ned[1])
        elif self.status == "sliding" and t - self._stall_t0 > c.stall_s:
            self.status = "blocked"

    def _update_status(self, dt: float, d: float, v_t: float, ae: float) -> None:
        """Wall end (``passed``, after ``pass_s`` beyond it) and yaw reset."""
        c = self.cfg
        self.v_t_lp += (1.0 - math.exp(-dt / c.tau_v_pass_s)) * (v_t - self.v_t_lp)
        free = self._f_wall_lp < c.pass_force_frac * self.f_contact_eff_n
        across = d - self.face_offset_m
        beyond = across < -c.pass_margin_m and free
        # twice the margin across the line with nothing pushing: past the end whatever the tangential speed (the
        # normal channel carried it across faster than alpha_n lets the tangential one move)
        deep = across < -2.0 * c.pass_margin_m and free
        self._pass = held_for(self._pass, dt, deep or (beyond and self.s * self.v_t_lp > c.v_pass_min_m_s))
        if self.status == "sliding":
            if ae > self._psi_reset(self._trust_now):  # this sample's, from the tangential channel
                self.status = "reset_to_approach"
            elif self._pass >= c.pass_s - DURATION_TOL_S:
                self.status = "passed"

