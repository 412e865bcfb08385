"""Shared pieces of the RETREAT / APPROACH / SLIDE / RESUME command laws (DESIGN.md 7). Pure.

World NED, body FRD, thrust along ``-z_b``; ``n`` is a wall normal pointing from the wall into the
vehicle side, ``t = (-n_y, n_x)`` the wall tangent (see :mod:`companion.contact.wallmap`).

**Output stage** (shared, :class:`ForceShaper`): the laws build a thrust force vector ``F`` (NED, the
force the rotors must produce; ``F_g = -m g e3``). ``F_z`` is bounded to ``[-FZ_MAX_FRAC thrust_max,
-MIN_LIFT_FRACTION m g]``,
the horizontal part to ``|F_z| tan(max_tilt)`` and ``|F| <= thrust_max``; the learned wind ``d`` (capped at
``WIND_TILT_MAX_RAD``) is then subtracted within that bound plus its equilibrium tilt (at most
``TILT_WITH_WIND_MAX_RAD``); attitude: body z along
``-F``, heading the yaw set-point; thrust ``T = F·(-b3_current)`` (Lee's projection), in
``[0, thrust_max]``. *Bumpless*: for ``t - t_activate`` the output force is
``β F_prev + (1-β) F`` with ``β = exp(-(t - t_act)/tau_blend)`` (until ``BLEND_END_TAUS`` time
constants) and ``F_prev = -T_prev b3(q_prev)`` the force the previous command asked for; the yaw set-point starts at the previous command's yaw
and moves with the saturating law ``ψ̇ = sgn(e) ψ̇_max (1 - e^{-k|e|})`` (never past the target,
never more than ``max_yaw_lead_rad`` from the measured yaw).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.config import OutputStageConfig
from companion.types import AttitudeCommand
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_rotate, wrap_pi, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve
from companion.contact.approach_helpers import yaw_rate_law
from companion.modes.interface import ModeStatus
from companion.control.force import MIN_LIFT_FRACTION, attitude_from_force
from companion.maths.vectors import clamp

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Vec2 = tuple[float, float]
_EXP_MAX = 60.0
# |F_z| at most this fraction of thrust_max: the tilt bound then always leaves a horizontal force of
# at least sqrt(1 - 0.98^2) ~ 0.2 thrust_max within |F| <= thrust_max
FZ_MAX_FRAC = 0.98
# the bumpless blend ends this many tau_blend after the activation (beta = exp(-6) ~ 0.25 %)
BLEND_END_TAUS = 6.0
# the wind counteracted (ModeInputs.dist_ned) at most up to this equilibrium tilt, on top of the mode's own
# tilt bound, and the sum at most TILT_WITH_WIND_MAX_RAD (10 deg short of the 45 deg safety bound): a 15 deg bound on the total left a 1 kg quad in a
# 0.27 g wind nothing to retreat with (it drifted downwind for the whole RETREAT timeout)
WIND_TILT_MAX_RAD = math.radians(25.0)
TILT_WITH_WIND_MAX_RAD = math.radians(35.0)


def capped_wind_xy(d_ned: Vec3, cap_n: float) -> tuple[float, float]:
    """The horizontal part of the wind force ``d_ned`` (N) to counteract: at most ``cap_n`` long, zero if
    not finite."""
    dx, dy = d_ned[0], d_ned[1]
    h = math.sqrt(dx * dx + dy * dy)
    if not math.isfinite(h + d_ned[2]):
        return 0.0, 0.0
    if h > cap_n:
        return dx * cap_n / h, dy * cap_n / h
    return dx, dy


# a duration accumulated sample by sample (seconds) counts as reached this close below it (float sums)
DURATION_TOL_S = 1e-6
MAX_SAMPLE_DT_S = 0.1  # a sample's share of a duration or a weight sum is at most this (a gap counts no more)


def held_for(acc_s: float, dt: float, ok: bool) -> float:
    """How long a condition has held: ``acc_s`` plus this sample's interval while ``ok``, else 0. Time, not
    samples: the same settings at any IMU rate the FC actually sends (the requested one may be refused)."""
    return acc_s + min(max(dt, 0.0), MAX_SAMPLE_DT_S) if ok else 0.0


def sig(x: float) -> float:
    """1 / (1 + exp(x)) without overflow."""
    return 1.0 / (1.0 + math.exp(_EXP_MAX if x > _EXP_MAX else -_EXP_MAX if x < -_EXP_MAX else x))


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
class ForceShaper:
    """Force vector -> bounded, bumpless AttitudeCommand (see the module docstring)."""

    __slots__ = ("m", "curve", "tan_tilt", "t_max", "f_lift_min", "tau", "yr_max", "yk", "lead", "t0", "Fp", "yaw_sp",
                 "yaw_rate", "d_ned", "max_tilt", "weight_n", "wind_cap_n")

    def __init__(self, mass: float, curve: ThrustCurve, max_tilt: float, thrust_max_frac: float, tau_blend: float,
                 yaw_rate_max: float, yaw_k: float, yaw_lead: float):
        self.m, self.curve = mass, curve
        self.tan_tilt = math.tan(max_tilt)
        self.max_tilt = float(max_tilt)
        self.weight_n = mass * GRAVITY_M_S2
        self.wind_cap_n = self.weight_n * math.tan(WIND_TILT_MAX_RAD)
        self.t_max = thrust_max_frac * curve.max_thrust_n
        self.f_lift_min = MIN_LIFT_FRACTION * mass * GRAVITY_M_S2
        self.tau, self.yr_max, self.yk, self.lead = tau_blend, yaw_rate_max, yaw_k, yaw_lead
        self.t0 = 0.0
        self.Fp: Vec3 = (0.0, 0.0, -mass * GRAVITY_M_S2)
        self.yaw_sp = 0.0
        self.yaw_rate = 0.0
        # N, NED: the world-frame disturbance (wind) the mode's force is corrected for, set every sample
        # (ModeInputs.dist_ned): the commanded force is the mode's minus it, so the net force is the mode's
        self.d_ned: Vec3 = (0.0, 0.0, 0.0)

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

    def bound(self, Fx: float, Fy: float, Fz: float, tan_tilt: float | None = None) -> Vec3:
        tm = self.t_max
        Fz = clamp(Fz, -FZ_MAX_FRAC * tm, -self.f_lift_min)
        h = math.sqrt(Fx * Fx + Fy * Fy)
        h_lim = min(-Fz * (self.tan_tilt if tan_tilt is None else tan_tilt), math.sqrt(tm * tm - Fz * Fz))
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
        Fx, Fy, Fz = self.bound(Fx, Fy, Fz)  # the mode's own force within its tilt bound ...
        wx, wy = capped_wind_xy(self.d_ned, self.wind_cap_n)
        tan_tilt = self.tan_tilt
        if wx or wy:  # ... less the wind (capped), within that bound plus the wind's equilibrium tilt
            tilt = self.max_tilt + math.atan(math.sqrt(wx * wx + wy * wy) / self.weight_n)
            tan_tilt = math.tan(min(tilt, TILT_WITH_WIND_MAX_RAD))
            Fx, Fy, Fz = self.bound(Fx - wx, Fy - wy, Fz, tan_tilt)
        el = t - self.t0
        if el < BLEND_END_TAUS * self.tau:
            b = math.exp(-max(el, 0.0) / self.tau)
            Fp = self.Fp
            Fx, Fy, Fz = self.bound(b * Fp[0] + (1.0 - b) * Fx, b * Fp[1] + (1.0 - b) * Fy, b * Fp[2] + (1.0 - b) * Fz,
                                    tan_tilt)
        F = (Fx, Fy, Fz)
        if not math.isfinite(Fx + Fy + Fz + self.yaw_sp):
            return None, F
        q = attitude_from_force(F, self.yaw_sp)
        w, x, y, z = q_cur
        b3x, b3y, b3z = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)
        T = clamp(-(Fx * b3x + Fy * b3y + Fz * b3z), 0.0, self.t_max)
        if not math.isfinite(T + q[0] + q[1] + q[2] + q[3]):
            return None, F
        return AttitudeCommand(q, self.curve.normalized(T), T, self.yaw_rate), F


def f_ext_ned(est: WrenchEstimate | None, q: Quat) -> Vec3 | None:
    if est is None or not est.valid:
        return None
    f = est.f_ext_frd
    if not math.isfinite(f[0] + f[1] + f[2]):
        return None
    return q_rotate(q, f)


def smoothstep(x: float) -> float:
    x = clamp(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def law_shaper(mass: float, curve: ThrustCurve, c: OutputStageConfig) -> ForceShaper:
    """The output stage with a law config's tilt, thrust, blend and yaw-rate limits."""
    return ForceShaper(mass, curve, c.max_tilt_rad, c.thrust_max_frac, c.tau_blend_s, c.yaw_rate_max_rad_s,
                       c.yaw_k_1_rad, c.max_yaw_lead_rad)


def status_of(cmd: AttitudeCommand | None, status: str, table: dict[str, ModeStatus]) -> ModeStatus:
    """The manager's status from a law's command and its own status word (no command first)."""
    if cmd is None:
        return ModeStatus.NO_COMMAND
    return table.get(status, ModeStatus.RUNNING)
