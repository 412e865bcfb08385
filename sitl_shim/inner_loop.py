"""The simulated flight controller's own controllers (PX4-like), pure and synchronous.

* :class:`Mixer`: pseudo-inverse of ``companion.vehicle.allocation_matrix`` with PX4-style
  desaturation: roll/pitch first (scaled down only if they alone do not fit), then collective
  thrust (shifted into the feasible band), yaw last (reduced until it fits); rotor speeds
  squared clipped to ``[min_speed^2, max_speed^2]`` (armed).
* :class:`InnerLoop`: attitude P on the quaternion error with PX4's reduced-attitude (tilt
  first) yaw weighting, rate setpoint clamped to ``max_rate``; rate PID with D on the measured
  rate (low-pass filtered), clamped integrator with anti-windup from the mixer's saturation
  flags; torque ``J alpha + omega x J omega``.
* :class:`PositionController`: AUTO.LOITER / AUTO.TAKEOFF: P position -> velocity (clamped),
  PI velocity -> acceleration -> thrust vector (tilt limited) -> attitude + thrust.

All on plain floats and tuples (no numpy in the per-call path).
"""

from __future__ import annotations

import math

import numpy as np

from companion.config import Vehicle
from companion.rotations import q_conj, q_mul, q_rotate, q_rotate_inv, q_normalize, R_to_q
from companion.vehicle import GRAVITY_M_S2, allocation_matrix, thrust_curve

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_D_LPF_HZ = 30.0  # cutoff of the D-term (angular acceleration) low-pass, like PX4's IMU_DGYRO_CUTOFF


def _finite(*xs: float) -> bool:
    for x in xs:
        if not math.isfinite(x):
            return False
    return True


class Mixer:
    def __init__(self, vehicle: Vehicle):
        A = allocation_matrix(vehicle)
        P = np.linalg.pinv(A)  # N x 4
        self.A = A
        self.P = P
        self.n = A.shape[1]
        self._p_t = tuple(float(x) for x in P[:, 0])
        self._p_r = tuple(float(x) for x in P[:, 1])
        self._p_p = tuple(float(x) for x in P[:, 2])
        self._p_y = tuple(float(x) for x in P[:, 3])
        if min(self._p_t) <= 0.0:
            raise ValueError(f"vehicle {vehicle.name!r}: every rotor must contribute positive collective thrust")
        self.lo = float(vehicle.motor.min_speed_rad_s) ** 2
        self.hi = float(vehicle.motor.max_speed_rad_s) ** 2
        self._room = min(self.hi / x for x in self._p_t) - max(self.lo / x for x in self._p_t)
        # saturation flags of the last mix(), per torque axis: +1 / -1 demand not met in that direction
        self.saturation: list[int] = [0, 0, 0]
        self.thrust_saturated = False

    def mix(self, thrust_n: float, torque_frd: Vec3) -> tuple[float, ...]:
        tx, ty, tz = torque_frd
        if not _finite(thrust_n, tx, ty, tz):
            raise ValueError("non-finite mixer input")
        n, lo, hi = self.n, self.lo, self.hi
        pt, pr, pp, py = self._p_t, self._p_r, self._p_p, self._p_y
        rp = [pr[i] * tx + pp[i] * ty for i in range(n)]
        sat = self.saturation
        sat[0] = sat[1] = sat[2] = 0
        # 1. roll/pitch: the largest scale s <= 1 for which some thrust fits every rotor:
        #    max_i (lo - s rp_i)/pt_i <= min_j (hi - s rp_j)/pt_j
        a = [rp[i] / pt[i] for i in range(n)]
        amax, amin = max(a), min(a)
        s = 1.0
        spread = amax - amin
        if spread > 0.0:
            # worst pair: i with the largest a (lower bound), j with the smallest a (upper bound);
            # exact for identical pt (the final clip covers the rest).
            room = self._room
            if spread > room:
                s = max(0.0, room / spread)
                sat[0] = 1 if tx > 0.0 else -1 if tx < 0.0 else 0
                sat[1] = 1 if ty > 0.0 else -1 if ty < 0.0 else 0
                rp = [s * x for x in rp]
        # 2. thrust: clamp into the feasible band given roll/pitch
        t_min = max((lo - rp[i]) / pt[i] for i in range(n))
        t_max = min((hi - rp[i]) / pt[i] for i in range(n))
        T = thrust_n
        self.thrust_saturated = False
        if T > t_max:
            T = t_max
            self.thrust_saturated = True
        if T < t_min:
            T = t_min
            self.thrust_saturated = True
        base = [pt[i] * T + rp[i] for i in range(n)]
        # 3. yaw: the largest g <= 1 keeping every rotor in [lo, hi]
        g = 1.0
        for i in range(n):
            y = py[i] * tz
            if y > 0.0:
                room = hi - base[i]
                if y > room:
                    g = min(g, room / y)
            elif y < 0.0:
                room = lo - base[i]
                if y < room:
                    g = min(g, room / y)
        if g < 1.0:
            g = max(0.0, g)
            sat[2] = 1 if tz > 0.0 else -1
        out = []
        for i in range(n):
            u = base[i] + g * py[i] * tz
            if u < lo:
                u = lo
            elif u > hi:
                u = hi
            out.append(math.sqrt(u))
        return tuple(out)


def _limit_tilt(q: Quat, max_tilt: float) -> Quat:
    """Limit the angle between body z and world z of ``q`` to ``max_tilt``, keeping its heading."""
    w, x, y, z = q
    # body z axis in world: third column of R(q)
    zx = 2.0 * (x * z + w * y)
    zy = 2.0 * (y * z - w * x)
    zz = 1.0 - 2.0 * (x * x + y * y)
    tilt = math.acos(max(-1.0, min(1.0, zz)))
    if tilt <= max_tilt:
        return q
    # swing (world frame): e3 -> z_b about axis e3 x z_b = (-zy, zx, 0); twist = swing^-1 q
    ax, ay = -zy, zx
    an = math.hypot(ax, ay)
    if an < 1e-9:  # upside down: axis undefined, use body x
        ax, ay, an = 1.0, 0.0, 1.0
    ax, ay = ax / an, ay / an
    h = 0.5 * tilt
    swing = (math.cos(h), ax * math.sin(h), ay * math.sin(h), 0.0)
    twist = q_mul(q_conj(swing), q)
    h = 0.5 * max_tilt
    swing_lim = (math.cos(h), ax * math.sin(h), ay * math.sin(h), 0.0)
    return q_normalize(q_mul(swing_lim, twist))


def _q_from_two_vectors(a: Vec3, b: Vec3) -> Quat:
    """Shortest rotation taking unit vector a to unit vector b (assumes a != -b)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return q_normalize((1.0 + d, cx, cy, cz))


class InnerLoop:
    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        ap = vehicle.autopilot
        self.mixer = Mixer(vehicle)
        self._att_p = tuple(ap.att_p)
        self._rate_p = tuple(ap.rate_p)
        self._rate_i = tuple(ap.rate_i)
        self._rate_d = tuple(ap.rate_d)
        self._i_lim = tuple(ap.rate_i_limit)
        self._max_rate = tuple(ap.max_rate_rad_s)
        self._max_tilt = float(ap.max_tilt_rad)
        self._J = tuple(float(j) for j in vehicle.inertia_kgm2)
        # PX4: the yaw share of the error is weighted by att_p_yaw / att_p_roll and then
        # multiplied by the roll gain, so the small-error yaw gain is still att_p_yaw.
        self._yaw_w = min(1.0, max(0.0, ap.att_p[2] / ap.att_p[0]))
        self._att_p_eff = (ap.att_p[0], ap.att_p[1], ap.att_p[0] if self._yaw_w < 1.0 else ap.att_p[2])
        self.reset()

    def reset(self) -> None:
        self._sp_key: Quat | None = None
        self._sp_cache: tuple[Quat, Vec3] | None = None
        self._integ = [0.0, 0.0, 0.0]
        self._prev_rate: Vec3 | None = None
        self._dacc = [0.0, 0.0, 0.0]
        self.rates_sp_frd: Vec3 = (0.0, 0.0, 0.0)  # last rate setpoint (for logging / tests)
        self.torque_frd: Vec3 = (0.0, 0.0, 0.0)  # last torque demand

    def attitude_rates_sp(self, q: Quat, q_sp: Quat, yaw_rate_ff: float = 0.0) -> Vec3:
        """PX4 AttitudeControl: rate setpoint (FRD) from the quaternion error, tilt prioritized."""
        if q_sp is self._sp_key:  # the same setpoint as last call (it changes at the IMU rate)
            q_sp, e_z_d = self._sp_cache
        else:
            self._sp_key = q_sp
            q_sp = _limit_tilt(q_normalize(q_sp), self._max_tilt)
            e_z_d = q_rotate(q_sp, (0.0, 0.0, 1.0))
            self._sp_cache = (q_sp, e_z_d)
        e_z = q_rotate(q, (0.0, 0.0, 1.0))
        d = e_z[0] * e_z_d[0] + e_z[1] * e_z_d[1] + e_z[2] * e_z_d[2]
        if d > -0.9999:
            qd_red = q_mul(_q_from_two_vectors(e_z, e_z_d), q)
            q_mix = q_mul(q_conj(qd_red), q_sp)
            if q_mix[0] < 0.0:
                q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
            mw = max(-1.0, min(1.0, q_mix[0]))
            mz = max(-1.0, min(1.0, q_mix[3]))
            yw = self._yaw_w
            qd = q_mul(qd_red, (math.cos(yw * math.acos(mw)), 0.0, 0.0, math.sin(yw * math.asin(mz))))
        else:
            qd = q_sp
        qe = q_mul(q_conj(q), qd)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        kp = self._att_p_eff
        r = [sgn * qe[1] * kp[0], sgn * qe[2] * kp[1], sgn * qe[3] * kp[2]]
        if yaw_rate_ff != 0.0:
            zb = q_rotate_inv(q, (0.0, 0.0, 1.0))  # world z seen in body
            r[0] += zb[0] * yaw_rate_ff
            r[1] += zb[1] * yaw_rate_ff
            r[2] += zb[2] * yaw_rate_ff
        mr = self._max_rate
        return (
            max(-mr[0], min(mr[0], r[0])),
            max(-mr[1], min(mr[1], r[1])),
            max(-mr[2], min(mr[2], r[2])),
        )

    def update(
        self,
        dt: float,
        q_ned_frd: Quat,
        omega_frd: Vec3,
        q_sp: Quat | None,
        rates_sp_frd: Vec3 | None,
        thrust_n: float,
        yaw_rate_ff: float = 0.0,
    ) -> tuple[float, ...]:
        if not (dt > 0.0 and _finite(dt, thrust_n, yaw_rate_ff, *q_ned_frd, *omega_frd)):
            raise ValueError("InnerLoop.update: non-finite or invalid input")
        q = q_normalize(q_ned_frd)
        if q_sp is not None:
            if not _finite(*q_sp):
                raise ValueError("InnerLoop.update: non-finite attitude setpoint")
            rsp = self.attitude_rates_sp(q, q_sp, yaw_rate_ff)
        else:
            if rates_sp_frd is None or not _finite(*rates_sp_frd):
                raise ValueError("InnerLoop.update: need q_sp or finite rates_sp_frd")
            mr = self._max_rate
            rsp = tuple(max(-mr[i], min(mr[i], float(rates_sp_frd[i]))) for i in range(3))
        self.rates_sp_frd = rsp

        # rate PID (D on measurement, low-pass filtered)
        prev = self._prev_rate
        dacc = self._dacc
        if prev is not None:
            a = 1.0 - math.exp(-2.0 * math.pi * _D_LPF_HZ * dt)
            for i in range(3):
                dacc[i] += a * ((omega_frd[i] - prev[i]) / dt - dacc[i])
        self._prev_rate = (omega_frd[0], omega_frd[1], omega_frd[2])
        kp, ki, kd, ilim = self._rate_p, self._rate_i, self._rate_d, self._i_lim
        integ = self._integ
        sat = self.mixer.saturation
        alpha = [0.0, 0.0, 0.0]
        for i in range(3):
            e = rsp[i] - omega_frd[i]
            alpha[i] = kp[i] * e + integ[i] - kd[i] * dacc[i]
            # anti-windup: do not integrate further into a saturated direction
            if (sat[i] > 0 and e > 0.0) or (sat[i] < 0 and e < 0.0):
                continue
            v = integ[i] + ki[i] * e * dt
            integ[i] = max(-ilim[i], min(ilim[i], v))
        J = self._J
        wx, wy, wz = omega_frd
        hx, hy, hz = J[0] * wx, J[1] * wy, J[2] * wz
        tau = (
            J[0] * alpha[0] + (wy * hz - wz * hy),
            J[1] * alpha[1] + (wz * hx - wx * hz),
            J[2] * alpha[2] + (wx * hy - wy * hx),
        )
        self.torque_frd = tau
        return self.mixer.mix(thrust_n, tau)


def attitude_from_thrust_dir(z_b_ned: Vec3, yaw: float) -> Quat:
    """Attitude whose body z is ``z_b_ned`` (unit, NED) and whose heading is ``yaw`` (PX4 bodyzToAttitude)."""
    zx, zy, zz = z_b_ned
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)
    # x_b = y_C x z_b
    xx = yc[1] * zz - yc[2] * zy
    xy = yc[2] * zx - yc[0] * zz
    xz = yc[0] * zy - yc[1] * zx
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    if n < 1e-6:  # thrust horizontal along y_C: degenerate, pick x_b horizontal north-ish
        xx, xy, xz, n = math.cos(yaw), math.sin(yaw), 0.0, 1.0
    xx, xy, xz = xx / n, xy / n, xz / n
    # y_b = z_b x x_b
    yx = zy * xz - zz * xy
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    return R_to_q(((xx, yx, zx), (xy, yy, zy), (xz, yz, zz)))


class PositionController:
    """The FC's own position hold (vehicle.hold gains).

    Velocity setpoint: ``pos_p * (p_sp - p)``, horizontal part clamped to ``max_speed_m_s``,
    vertical part to ``takeoff_speed_m_s``. Acceleration: ``vel_p * e_v + vel_i * int(e_v)``
    (integral clamped to ``_I_LIMIT`` m/s^2, frozen while the output saturates). Thrust vector
    ``m (a - g e3)`` with the horizontal acceleration limited so the tilt stays below
    ``autopilot.max_tilt_rad`` (vertical first, like PX4).
    """

    _I_LIMIT = 3.0  # m/s^2

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        h = vehicle.hold
        self._pos_p = float(h.pos_p)
        self._vel_p = float(h.vel_p)
        self._vel_i = float(h.vel_i)
        self._vmax_xy = float(h.max_speed_m_s)
        self._vmax_z = float(h.takeoff_speed_m_s)
        self._m = float(vehicle.mass_kg)
        self._tan_tilt = math.tan(min(float(vehicle.autopilot.max_tilt_rad), math.radians(89.0)))
        self._t_max = thrust_curve(vehicle).max_thrust_n
        self.reset()

    def reset(self) -> None:
        self._sp_key: Quat | None = None
        self._sp_cache: tuple[Quat, Vec3] | None = None
        self._integ = [0.0, 0.0, 0.0]

    def update(
        self, dt: float, p_ned: Vec3, v_ned: Vec3, p_sp_ned: Vec3, yaw_sp: float, q_ned_frd: Quat
    ) -> tuple[Quat, float]:
        if not (dt > 0.0 and _finite(dt, yaw_sp, *p_ned, *v_ned, *p_sp_ned, *q_ned_frd)):
            raise ValueError("PositionController.update: non-finite or invalid input")
        kp = self._pos_p
        vx = kp * (p_sp_ned[0] - p_ned[0])
        vy = kp * (p_sp_ned[1] - p_ned[1])
        vz = kp * (p_sp_ned[2] - p_ned[2])
        vh = math.hypot(vx, vy)
        if vh > self._vmax_xy:
            s = self._vmax_xy / vh
            vx, vy = vx * s, vy * s
        vz = max(-self._vmax_z, min(self._vmax_z, vz))
        e = (vx - v_ned[0], vy - v_ned[1], vz - v_ned[2])
        integ = self._integ
        a = [self._vel_p * e[i] + self._vel_i * integ[i] for i in range(3)]
        g = GRAVITY_M_S2
        # vertical first: keep at least 10 % of g of upward specific force, at most max thrust
        az_min = g - self._t_max / self._m  # most upward acceleration available (negative)
        az = max(az_min, min(0.9 * g, a[2]))
        up = g - az  # > 0: upward specific force needed
        ah_max = up * self._tan_tilt
        ah = math.hypot(a[0], a[1])
        sat = az != a[2]
        if ah > ah_max:
            s = ah_max / ah
            a[0], a[1] = a[0] * s, a[1] * s
            sat = True
        for i in range(3):
            if not sat or integ[i] * e[i] < 0.0:
                integ[i] = max(-self._I_LIMIT, min(self._I_LIMIT, integ[i] + e[i] * dt))
        fx, fy, fz = self._m * a[0], self._m * a[1], self._m * (az - g)  # desired thrust force, NED
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        z_b = (-fx / fn, -fy / fn, -fz / fn)
        q_sp = attitude_from_thrust_dir(z_b, yaw_sp)
        thrust = min(fn, self._t_max)
        return q_sp, thrust
