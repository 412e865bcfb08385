"""Geometric SE(3) tracking controller, position part (Lee, Leok, McClamroch 2010).

World NED, body FRD, thrust along ``-z_b``; dynamics ``m p'' = m g e3 - T R e3``.

    e_p = p - p_d (norm-saturated to max_position_error_m)
    e_v = v - v_d (norm-saturated to max_velocity_error_m_s)
    a   = -kp e_p - kv e_v - ki ∫e_p + a_d + a_drag(v_d)
                                                (per axis, per unit mass; ki*∫ clamped
                                                 to ±integral_limit_m_s2)
    a_drag: the vehicle file's drag model at the reference velocity, compensated as feed-forward
    (rotor drag k Σω v_xy with Σω at hover, body drag c |v| v per axis; the vehicle taken level,
    air at rest): without it the drag is met only by the position error, which on a draggy
    vehicle is a steady lag (PX4 SIH's quad, 1 N/(m/s) on 1 kg: 0.56 m behind at 3 m/s)
    a_z clamped to [-max_accel, min(max_accel, 0.8 g)]  (keep >= 20 % g of lift)
    a_xy norm-clamped to max_accel and to |g - a_z| tan(max_tilt)
    F_des = m a - m g e3                        (the thrust vector, NED)
    b3_des = -F_des / |F_des|                   (body z points down)
    b1 from the desired yaw: b2 = b3 x b1c / |.|, b1 = b2 x b3;  R_des = [b1 b2 b3]
    T = F_des . (-R e3)                         (current attitude: Lee's projection)
    thrust_norm = ThrustCurve.normalized(T)     (saturated to [0, 1])

Non-finite inputs raise ``ValueError`` (the core catches it and sends no setpoint).
Everything is plain floats; no allocation beyond small tuples.
"""

from __future__ import annotations

import math

from companion.config import TrackingGains, Vehicle
from companion.mission.reference import RefSample
from companion.control.force import MIN_LIFT_FRACTION, attitude_from_force
from companion.maths.rotations import q_rotate
from companion.maths.vectors import clamp
from companion.maths.vehicle import GRAVITY_M_S2, ThrustCurve, drag_per_mass, thrust_curve
from companion.types import AttitudeCommand

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]



def _sat_norm(x: float, y: float, z: float, limit: float) -> Vec3:
    n = math.sqrt(x * x + y * y + z * z)
    if n > limit:
        s = limit / n
        return x * s, y * s, z * s
    return x, y, z


class Se3Controller:
    def __init__(self, vehicle: Vehicle, gains: TrackingGains, curve: ThrustCurve | None = None):
        self.mass = float(vehicle.mass_kg)
        self.g = GRAVITY_M_S2
        self.gains = gains
        self.curve = curve if curve is not None else thrust_curve(vehicle)
        self.kp = tuple(float(k) for k in gains.kp_1_s2)
        self.kv = tuple(float(k) for k in gains.kv_1_s)
        self.ki = tuple(float(k) for k in gains.ki_1_s3)
        self.i_lim = float(gains.integral_limit_m_s2)
        self.max_tilt = float(gains.max_tilt_rad)
        self.tan_tilt = math.tan(self.max_tilt)
        self.max_acc = float(gains.max_accel_m_s2)
        self.max_ep = float(gains.max_position_error_m)
        self.max_ev = float(gains.max_velocity_error_m_s)
        self.a_z_max = min(self.max_acc, (1.0 - MIN_LIFT_FRACTION) * self.g)
        # drag feed-forward coefficients per unit mass: rotor drag with the rotors' speed sum at hover
        drag = drag_per_mass(vehicle)
        on = bool(gains.drag_feedforward)
        self._k_lin = drag.rotor_1_s if on else 0.0
        self._c_quad = drag.body_quadratic_1_m if on else (0.0, 0.0, 0.0)
        self._k_lin_axis = drag.body_linear_1_s if on else (0.0, 0.0, 0.0)
        self.reset()

    def reset(self, integral_m_s2: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Clear (or preset) the integral term, given as ki*∫e_p in m/s^2 per axis."""
        self._i = [float(integral_m_s2[0]), float(integral_m_s2[1]), float(integral_m_s2[2])]

    @property
    def integral_m_s2(self) -> Vec3:
        return (self._i[0], self._i[1], self._i[2])

    def update(
        self,
        dt: float,
        p_ned: Vec3,
        v_ned: Vec3,
        q_ned_frd: Quat,
        ref: RefSample,
        integrate: bool = True,
        ext_ff_ned: Vec3 | None = None,
    ) -> AttitudeCommand:
        """``ext_ff_ned``: a known external force (N, NED: the wind the contact pipeline learned) that the
        command counteracts, as the drag feed-forward does."""
        px, py, pz = p_ned
        vx, vy, vz = v_ned
        rp, rv, ra = ref.p_ned, ref.v_ned, ref.a_ned
        chk = px + py + pz + vx + vy + vz + q_ned_frd[0] + q_ned_frd[1] + q_ned_frd[2] + q_ned_frd[3]
        chk += rp[0] + rp[1] + rp[2] + rv[0] + rv[1] + rv[2] + ra[0] + ra[1] + ra[2] + ref.yaw_rad + dt
        if not math.isfinite(chk):  # one test catches any NaN / inf among the inputs
            raise ValueError("Se3Controller.update: non-finite input")

        epx, epy, epz = _sat_norm(px - rp[0], py - rp[1], pz - rp[2], self.max_ep)
        evx, evy, evz = _sat_norm(vx - rv[0], vy - rv[1], vz - rv[2], self.max_ev)
        kp, kv, ki, acc_i = self.kp, self.kv, self.ki, self._i
        if integrate and dt > 0.0:
            lim = self.i_lim
            acc_i[0] = clamp(acc_i[0] + ki[0] * epx * dt, -lim, lim)
            acc_i[1] = clamp(acc_i[1] + ki[1] * epy * dt, -lim, lim)
            acc_i[2] = clamp(acc_i[2] + ki[2] * epz * dt, -lim, lim)

        kl, cq, kb = self._k_lin, self._c_quad, self._k_lin_axis
        ax = -kp[0] * epx - kv[0] * evx - acc_i[0] + ra[0] + (kl + kb[0]) * rv[0] + cq[0] * abs(rv[0]) * rv[0]
        ay = -kp[1] * epy - kv[1] * evy - acc_i[1] + ra[1] + (kl + kb[1]) * rv[1] + cq[1] * abs(rv[1]) * rv[1]
        az = -kp[2] * epz - kv[2] * evz - acc_i[2] + ra[2] + kb[2] * rv[2] + cq[2] * abs(rv[2]) * rv[2]
        if ext_ff_ned is not None:
            im = 1.0 / self.mass
            ax -= ext_ff_ned[0] * im
            ay -= ext_ff_ned[1] * im
            az -= ext_ff_ned[2] * im
        # vertical first (lift), then horizontal within the tilt cone and accel limit
        az = clamp(az, -self.max_acc, self.a_z_max)
        fz = az - self.g  # per unit mass, < 0 (up)
        h_lim = min(self.max_acc, -fz * self.tan_tilt)
        h = math.sqrt(ax * ax + ay * ay)
        if h > h_lim:
            s = h_lim / h
            ax *= s
            ay *= s
            h = h_lim
        m = self.mass
        Fx, Fy, Fz = m * ax, m * ay, m * fz
        q_des = attitude_from_force((Fx, Fy, Fz), ref.yaw_rad)  # |F| >= 0.2 m g by construction

        # Lee's projection onto the current thrust axis -R e3
        zx, zy, zz = q_rotate(q_ned_frd, (0.0, 0.0, 1.0))
        thrust_n = -(Fx * zx + Fy * zy + Fz * zz)
        if thrust_n < 0.0:
            thrust_n = 0.0
        u = self.curve.normalized(thrust_n)
        return AttitudeCommand(q_des, u, thrust_n, ref.yaw_rate)
