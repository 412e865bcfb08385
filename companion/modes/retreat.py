"""RETREAT: back off from the contact point along its normal, a cage face turned square. Pure.

**RETREAT** (2.3.1): retreat point ``p_r = p + (d_s - s) n`` with ``s = (p - p_c)·n`` the progress
from the contact point ``p_c`` along the contact normal (purely normal motion, no lateral shift);
velocity reference ``sat(kp (p_r - p), v_max)``, acceleration ``kv (v_ref - v)`` bounded (plus, near the
point, the velocity error's integral: ``integral_tau_s``, held while a contact force pushes the vehicle back beyond
:data:`PUSH_BACK_SIGMAS` free-air stds), vertical
PD on the activation altitude; yaw to :func:`face_yaw_for_wall`. ``stuck`` when ``s`` has not
increased by ``stuck_progress_m`` for ``stuck_time_s``, unless the face is by then clear of the contact
point by ``min_clear_cage`` and square (then ``done``, ``short``); ``done`` when progress (``d_s - s <
pos_tol``), ``|ω_z|``, planar speed and yaw error are all within limits for ``hold_s`` (time, summed
over the samples: the same at any IMU rate), or, at the point and square, when no way has been made for
``stuck_time_s`` (gusts that never leave a light vehicle still).


Parameters: :class:`companion.config.RetreatConfig` (``retreat:`` in the companion file).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import RetreatConfig, Vehicle
from companion.contact.approach_helpers import face_for_wall
from companion.types import AttitudeCommand
from companion.maths.rotations import wrap_pi, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, thrust_curve, vehicle_scale
from companion.modes.interface import ModeInputs, ModeOutput, ModeStatus
from companion.control.force import altitude_pd
from companion.maths.vectors import unit_xy
from companion.modes.shaper import (KinState, Quat, Vec2, Vec3, f_ext_ned, law_shaper, held_for, DURATION_TOL_S,
                                    status_of)

# the velocity error's integral grows only while the contact force pushing the vehicle back (against the retreat
# direction) is within this many of the contact modes' free-air force stds (ModeInputs.f_noise_n): beyond, what holds
# it back is an obstacle behind, not a wind the feed-forward missed
PUSH_BACK_SIGMAS = 3.0

_STATUS = {"done": ModeStatus.DONE, "stuck": ModeStatus.STUCK, "timeout": ModeStatus.TIMEOUT,
           "failed": ModeStatus.FAILED}


@dataclass(slots=True)
class RetreatDiag:
    progress_m: float = 0.0
    remaining_m: float = 0.0
    yaw_err_rad: float = 0.0
    F_ned: Vec3 = (0.0, 0.0, 0.0)
    hold_s: float = 0.0  # how long the done conditions have held
    push_back_n: float = 0.0  # the contact force against the retreat direction (N)
    status: str = "idle"


class Retreat:
    def __init__(self, vehicle: Vehicle, cfg: RetreatConfig | None = None, curve: ThrustCurve | None = None):
        self.cfg = c = cfg if cfg is not None else RetreatConfig()
        self.m = float(vehicle.mass_kg)
        sc = vehicle_scale(vehicle)
        self.d_s_m = c.d_s_cage * sc.cage_half_m  # retreat distance (m)
        self._size_xy = (float(vehicle.cage.size_m[0]), float(vehicle.cage.size_m[1]))
        self._min_clear_m = c.min_clear_cage * sc.cage_half_m
        self.s_clear_m = 0.5 * self._size_xy[0] + self._min_clear_m  # set per face at activation
        self.short = False  # the last retreat ended short of its point (stuck, but clear and square)
        self.out = law_shaper(self.m, curve or thrust_curve(vehicle), c)
        self.status = "idle"
        self.n: Vec2 = (1.0, 0.0)
        self.p_c: Vec2 = (0.0, 0.0)
        self.p_r: Vec2 = (0.0, 0.0)
        self.z_hold = 0.0
        self.yaw_target = 0.0
        self.face = "+x"
        self._t0 = self._t_best = 0.0
        self._best = 0.0
        self._hold = 0.0  # s the done conditions have held
        self._i: Vec2 = (0.0, 0.0)  # m/s^2, NED: the velocity error's integral near the point

    def activate(self, t: float, state: KinState, prev_cmd: AttitudeCommand | None, contact_point_ned: Sequence[float],
                 contact_normal_ned: Sequence[float] | None, z_hold: float | None = None) -> bool:
        """Start retreating. The normal (from the obstacle into the vehicle) is made horizontal; if it is
        unusable the direction from the contact point to the vehicle is used. False: no direction."""
        p = state.p_ned
        n = unit_xy(contact_normal_ned) if contact_normal_ned is not None else None
        if n is None:
            n = unit_xy((p[0] - contact_point_ned[0], p[1] - contact_point_ned[1]))
        if n is None or not math.isfinite(contact_point_ned[0] + contact_point_ned[1] + p[0] + p[1] + p[2]):
            self.status = "failed"
            return False
        self.n = n
        self.p_c = (float(contact_point_ned[0]), float(contact_point_ned[1]))
        s = (p[0] - self.p_c[0]) * n[0] + (p[1] - self.p_c[1]) * n[1]
        k = self.d_s_m - s
        self.p_r = (p[0] + k * n[0], p[1] + k * n[1])
        self.z_hold = p[2] if z_hold is None else z_hold
        self.yaw_target, self.face = face_for_wall(n, yaw_of(state.q_ned_frd))
        self.s_clear_m = 0.5 * self._size_xy[0 if self.face.endswith("x") else 1] + self._min_clear_m
        self.short = False
        self.out.start(t, prev_cmd, state.q_ned_frd)
        self._t0 = self._t_best = t
        self._best = s
        self._hold = 0.0  # s the done conditions have held
        self._i = (0.0, 0.0)
        self.status = "active"
        return True

    def progress(self, p_ned: Sequence[float]) -> float:
        return (p_ned[0] - self.p_c[0]) * self.n[0] + (p_ned[1] - self.p_c[1]) * self.n[1]

    def update(self, now: float, inp: ModeInputs) -> ModeOutput:
        """One sample: DONE when retreated and square, STUCK / TIMEOUT (escalations), NO_COMMAND."""
        self.out.d_ned = inp.dist_ned  # the wind's force: counteracted, the rest is the law's
        f = f_ext_ned(inp.est, inp.q_ned_frd)
        push_back = -(f[0] * self.n[0] + f[1] * self.n[1]) if f is not None else 0.0
        cmd, diag = self._law(now, inp.dt, inp.p_ned, inp.v_ned, inp.q_ned_frd, inp.omega_frd,
                              push_back > PUSH_BACK_SIGMAS * inp.f_noise_n)
        diag.push_back_n = push_back
        return ModeOutput(cmd, None, status_of(cmd, diag.status, _STATUS), diag)

    def _law(self, t: float, dt: float, p_ned: Vec3, v_ned: Vec3, q_ned_frd: Quat, omega_frd: Vec3,
             pushed_back: bool = False) -> tuple[AttitudeCommand | None, RetreatDiag]:
        """``pushed_back``: the contact force against the retreat direction stands out of the free-air noise (the
        integral is held)."""
        c = self.cfg
        diag = RetreatDiag(status=self.status)
        if self.status == "idle" or self.status == "failed":
            return None, diag
        if not math.isfinite(sum(p_ned) + sum(v_ned) + sum(q_ned_frd) + sum(omega_frd) + dt + t):
            return None, diag
        m = self.m
        ex, ey = self.p_r[0] - p_ned[0], self.p_r[1] - p_ned[1]
        vrx, vry = c.kp_pos_1_s * ex, c.kp_pos_1_s * ey
        h = math.hypot(vrx, vry)
        if h > c.v_max_m_s:
            vrx, vry = vrx * c.v_max_m_s / h, vry * c.v_max_m_s / h
        elif c.integral_tau_s > 0.0 and not pushed_back:
            # near the point: the velocity error's integral, so a wind error does not hold the vehicle short of it
            # (seed 1's r108: the 1 kg SIH quad 0.25 m short in a 2.9 m/s wind for 2 s, then "stuck"); whatever
            # holds it back pulls it toward the obstacle, so it is not that obstacle. Held (not grown) while a contact
            # force pushes the vehicle back: an obstacle behind it, which the integral would push it into harder
            # and harder (seed 2's r032: the X8 backed into a branch under its cage's edge and rolled over)
            k = max(dt, 0.0) * c.kv_1_s / c.integral_tau_s
            ix, iy = self._i[0] + k * (vrx - v_ned[0]), self._i[1] + k * (vry - v_ned[1])
            hi = math.hypot(ix, iy)
            if hi > c.a_max_m_s2:
                ix, iy = ix * c.a_max_m_s2 / hi, iy * c.a_max_m_s2 / hi
            self._i = (ix, iy)
        ax, ay = c.kv_1_s * (vrx - v_ned[0]) + self._i[0], c.kv_1_s * (vry - v_ned[1]) + self._i[1]
        h = math.hypot(ax, ay)
        if h > c.a_max_m_s2:
            ax, ay = ax * c.a_max_m_s2 / h, ay * c.a_max_m_s2 / h
        az = altitude_pd(c.kp_z_1_s2, c.kd_z_1_s, self.z_hold, p_ned[2], v_ned[2], c.a_z_max_m_s2)
        yaw = yaw_of(q_ned_frd)
        self.out.yaw_step(dt, self.yaw_target, yaw)
        cmd, F = self.out.emit(t, m * ax, m * ay, m * (az - GRAVITY_M_S2), q_ned_frd)
        # progress, stuck, done
        s = self.progress(p_ned)
        rem = self.d_s_m - s
        e_yaw = wrap_pi(self.yaw_target - yaw)
        if s > self._best + c.stuck_progress_m:
            self._best, self._t_best = s, t
        ok = (rem < c.pos_tol_m and abs(omega_frd[2]) < c.yaw_rate_tol_rad_s and math.hypot(v_ned[0], v_ned[1]) <
              c.speed_tol_m_s and abs(e_yaw) < c.yaw_tol_rad)
        self._hold = held_for(self._hold, dt, ok)
        if self.status == "active":
            if self._hold >= c.hold_s - DURATION_TOL_S:
                self.status = "done"
            elif t - self._t_best > c.stuck_time_s:
                square = abs(e_yaw) < c.yaw_tol_rad and abs(omega_frd[2]) < c.yaw_rate_tol_rad_s
                if rem < c.pos_tol_m:
                    # at the retreat point and square, but never still for hold_s: the gusts on a light vehicle
                    # keep its planar speed above speed_tol (seed 1's r200: the 1 kg SIH quad at its point in 1 m/s
                    # gusts, 0.1-0.4 m/s, done after 9 s there); no way left to make, so done (not yet square:
                    # wait, the yaw turn is still on)
                    if square:
                        self.status = "done"
                else:
                    # held short of the retreat point (a wind the feed-forward left, gusts on a light vehicle):
                    # far enough when the face is clear of the contact by min_clear_cage and square
                    clear = s >= self.s_clear_m and square
                    self.status = "done" if clear else "stuck"
                    self.short = clear
            elif t - self._t0 > c.timeout_s:
                self.status = "timeout"
        diag.progress_m, diag.remaining_m, diag.yaw_err_rad, diag.F_ned = s, rem, e_yaw, F
        diag.hold_s, diag.status = self._hold, self.status
        return cmd, diag

    def done(self) -> bool:
        return self.status == "done"

