"""The simulated flight controller's own controllers, written after PX4's, pure and synchronous.

Nothing here comes from ``companion`` except the vehicle *schema*: the shim checks the
companion, so it has its own rotations (:mod:`sitl_shim.physics.shim_math`), its own control allocation
and its own thrust mapping. The structure follows PX4-Autopilot (main of 2024-07, the build in
../shared/px4-sitl):

* :class:`ThrustMap`: normalized actuator ``u`` in [0, 1] -> rotor thrust by the vehicle's
  ``thrust_model`` (linear: ``f = u f_max``, as SIH's ``T_MAX * u``; quadratic: ``f = u^2 f_max``)
  -> rotor speed ``sqrt(f / k_f)``; collective thrust ``T = T_max g(u)``, the same contract the
  vehicle file states for SET_ATTITUDE_TARGET's normalized thrust.
* :class:`Mixer`: PX4's control allocator (src/modules/control_allocator):
  effectiveness matrix from the rotor geometry like ActuatorEffectivenessRotors.cpp
  (``moment = ct (p x a) - ct km a``, ``thrust = ct a``, axis ``a = (0, 0, -1)``), pseudo-inverse
  with PX4's normalization (ControlAllocationPseudoInverse.cpp: roll and pitch columns scaled
  together to an RMS actuator share of ``1/sqrt(N/2)``, yaw by its largest entry, thrust by the
  mean norm) and the desaturation of ControlAllocationSequentialDesaturation.cpp with
  MC_AIRMODE 0 (thrust may only be reduced, then roll, then pitch, then yaw added with 15 %
  headroom above the maximum and thrust reduced again), clip, and the allocator's status
  (unallocated torque -> per-axis saturation flags for the rate controller's anti-windup).
* :class:`InnerLoop`: AttitudeControl.cpp (quaternion error, reduced attitude with
  MC_YAW_WEIGHT, yaw gain divided by the weight, yaw-rate feed-forward about world z, rate
  limits MC_*RATE_MAX) then RateControl.cpp (``torque = K (P e + I - D dw/dt) + FF w_sp``,
  i-factor, integrator limits MC_*R_INT_LIM, no integration into a saturated direction) on the
  gyro low-passed at IMU_GYRO_CUTOFF and D on its derivative low-passed at IMU_DGYRO_CUTOFF
  (VehicleAngularVelocity.cpp, LowPassFilter2p). Its output is PX4's *normalized* torque and
  thrust, handed to the allocator. PX4 does not limit the tilt of an OFFBOARD attitude setpoint
  and neither does this loop (MPC_TILTMAX_AIR applies in :class:`PositionController`).
* :class:`PositionController`: AUTO.LOITER / AUTO.TAKEOFF: P position -> velocity (clamped),
  PI velocity -> acceleration -> thrust vector (tilt limited, vertical first like PX4's
  PositionControl.cpp) -> attitude + thrust.

All on plain floats and tuples (numpy only at construction).
"""

from __future__ import annotations

import math

import numpy as np

from scenario_schema import Vehicle

from sitl_shim.physics.shim_math import GRAVITY_M_S2, body_to_world, matrix_quat, quat_inverse, quat_product, quat_unit, world_to_body

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_SAT_EPS = 1e-6  # |unallocated torque| above which an axis counts as saturated (PX4: FLT_EPSILON)
_DESAT_MIN_EFFECT = 0.2  # PX4 computeDesaturationGain: actuators with a weaker share are not used to desaturate
_YAW_HEADROOM = 0.15  # PX4 mixYaw: yaw may push the outputs 15 % of the range above the maximum
_I_FACTOR_RATE = math.radians(400.0)  # PX4 RateControl::updateIntegral


def _finite(*xs: float) -> bool:
    for x in xs:
        if not math.isfinite(x):
            return False
    return True


# --------------------------------------------------------------------------- thrust mapping


class ThrustMap:
    """Actuator value (normalized, [0, 1]) <-> rotor thrust / speed, and collective thrust <-> newtons."""

    def __init__(self, vehicle: Vehicle):
        rotors = vehicle.rotors
        w_max = float(vehicle.motor.max_speed_rad_s)
        w_min = float(vehicle.motor.min_speed_rad_s)
        self.kind = vehicle.thrust_model.kind
        f_phys = [float(r.k_f) * w_max * w_max for r in rotors]
        total = sum(f_phys)
        t_max = vehicle.thrust_model.max_thrust_n
        self.max_thrust_n = float(total if t_max is None else t_max)
        scale = self.max_thrust_n / total
        self.f_max_n = tuple(f * scale for f in f_phys)  # thrust at actuator 1 per rotor
        self.k_f = tuple(float(r.k_f) for r in rotors)
        self.w_min, self.w_max = w_min, w_max
        self._w_full = tuple(math.sqrt(f / k) for f, k in zip(self.f_max_n, self.k_f))  # speed at actuator 1
        # armed idle (rotor speed floor) as the lowest actuator value the allocator may use
        self.u_min = tuple(self._inv(min(1.0, k * w_min * w_min / f)) for k, f in zip(self.k_f, self.f_max_n))

    def _g(self, u: float) -> float:
        return u if self.kind == "linear" else u * u

    def _inv(self, x: float) -> float:
        return x if self.kind == "linear" else math.sqrt(x)

    def collective_newtons(self, u: float) -> float:
        """Collective normalized thrust (SET_ATTITUDE_TARGET.thrust) -> newtons; u clipped to [0, 1]."""
        u = min(1.0, max(0.0, u)) if u == u else 0.0
        return self.max_thrust_n * self._g(u)

    def collective_norm(self, thrust_n: float) -> float:
        """Newtons -> collective normalized thrust in [0, 1] (inverse of :meth:`collective_newtons`); NaN -> 0."""
        if not thrust_n > 0.0:
            return 0.0
        return self._inv(min(1.0, thrust_n / self.max_thrust_n))

    def rotor_speeds(self, u: tuple[float, ...]) -> tuple[float, ...]:
        """Actuator values -> rotor speeds (rad/s), clipped to the motor's [min, max] speed."""
        out = []
        lin = self.kind == "linear"
        wf, w_min, w_max = self._w_full, self.w_min, self.w_max
        for i, ui in enumerate(u):
            ui = 1.0 if ui > 1.0 else 0.0 if not ui > 0.0 else ui
            w = wf[i] * (math.sqrt(ui) if lin else ui)  # f = f_max g(u), w = sqrt(f / k_f)
            out.append(w_max if w > w_max else w_min if w < w_min else w)
        return tuple(out)


# --------------------------------------------------------------------------- allocation


def effectiveness_matrix(vehicle: Vehicle, thrust_map: ThrustMap | None = None) -> np.ndarray:
    """4 x N: physical [roll, pitch, yaw torque (N m), thrust_z (N, FRD, negative up)] per unit actuator.

    PX4 ActuatorEffectivenessRotors::computeEffectivenessMatrix with axis (0, 0, -1),
    ``ct`` = the rotor's thrust at full actuator and ``km`` = +k_m for a counter-clockwise
    rotor (PX4's CA_ROTORn_KM sign convention): ``moment = ct (p x a) - ct km a``.
    """
    tm = thrust_map or ThrustMap(vehicle)
    cols = []
    for r, ct in zip(vehicle.rotors, tm.f_max_n):
        px, py, pz = (float(c) for c in r.position_m)
        ax, ay, az = 0.0, 0.0, -1.0
        km = float(r.k_m) * (1.0 if r.spin == "ccw" else -1.0)
        cross = (py * az - pz * ay, pz * ax - px * az, px * ay - py * ax)
        moment = [ct * cross[j] - ct * km * (ax, ay, az)[j] for j in range(3)]
        cols.append([moment[0], moment[1], moment[2], ct * az])
    return np.array(cols, dtype=float).T


class Mixer:
    """PX4's control allocator (pseudo-inverse, sequential desaturation, MC_AIRMODE 0).

    :meth:`allocate` takes PX4's normalized torque (roll, pitch, yaw) and normalized collective
    thrust (>= 0, the allocator's thrust_z is its negative) and returns actuator values.
    :meth:`mix` is the same in physical units (N, N m) and returns rotor speeds.
    """

    def __init__(self, vehicle: Vehicle):
        self.thrust_map = tm = ThrustMap(vehicle)
        B = effectiveness_matrix(vehicle, tm)  # 4 x N
        n = B.shape[1]
        if np.linalg.matrix_rank(B, tol=1e-9 * float(np.abs(B).max())) < 4:
            raise ValueError(f"vehicle {vehicle.name!r}: rotor layout cannot produce roll, pitch, yaw and thrust independently")
        P = np.linalg.pinv(B)  # N x 4
        # PX4 ControlAllocationPseudoInverse::updateControlAllocationMatrixScale
        s_rp = math.sqrt(max(float(P[:, 0] @ P[:, 0]), float(P[:, 1] @ P[:, 1])) / (n / 2.0))
        s_y = float(P[:, 2].max())
        s_t = float(np.mean([abs(x) for x in P[:, 3] if abs(x) > 1e-12]))
        self.scale = np.array([s_rp, s_rp, s_y, s_t])
        M = P / self.scale
        M[np.abs(M) < 1e-3] = 0.0  # PX4 normalizeControlAllocationMatrix
        if np.any(M[:, 3] >= 0.0):
            raise ValueError(f"vehicle {vehicle.name!r}: every rotor must contribute positive collective thrust")
        self.B, self.M, self.n = B, M, n
        self._m = tuple(tuple(float(x) for x in M[:, j]) for j in range(4))  # columns: roll, pitch, yaw, thrust_z
        # physical output per normalized input: torque_nm = torque_per_unit * torque_norm (diagonal for
        # symmetric frames); the full 4x4 map and its inverse serve the physical-unit API
        self.G = B @ M  # 4 x 4: physical [tau, thrust_z] per normalized [tau_n, thrust_z_n]
        self.G_inv = np.linalg.inv(self.G)
        self.torque_per_unit_nm = tuple(float(self.G[i, i]) for i in range(3))
        self._k = tuple(tuple(float(x) for x in row) for row in (self.G_inv @ B))  # 4 x N
        self.u_min = tm.u_min
        self.u_max = (1.0,) * n
        self._hi_yaw = tuple(1.0 + (1.0 - lo) * _YAW_HEADROOM for lo in self.u_min)
        # per-axis saturation of the last allocation: +1 / -1 demand not met in that direction
        self.saturation: list[int] = [0, 0, 0]
        self.thrust_saturated = False
        self.unallocated = (0.0, 0.0, 0.0)
        self.actuators: tuple[float, ...] = tuple(self.u_min)

    # -- PX4 ControlAllocationSequentialDesaturation
    def _gain(self, d: tuple[float, ...], u: list[float], u_max: tuple[float, ...]) -> float:
        k_min = k_max = 0.0
        lo = self.u_min
        for i in range(self.n):
            di = d[i]
            if abs(di) < _DESAT_MIN_EFFECT:
                continue
            if u[i] < lo[i]:
                k = (lo[i] - u[i]) / di
                k_min, k_max = min(k_min, k), max(k_max, k)
            if u[i] > u_max[i]:
                k = (u_max[i] - u[i]) / di
                k_min, k_max = min(k_min, k), max(k_max, k)
        return k_min + k_max

    def _desaturate(self, u: list[float], d: tuple[float, ...], u_max: tuple[float, ...], increase_only: bool = False) -> None:
        g = self._gain(d, u, u_max)
        if increase_only and g < 0.0:
            return
        for i in range(self.n):
            u[i] += g * d[i]
        g = 0.5 * self._gain(d, u, u_max)
        for i in range(self.n):
            u[i] += g * d[i]

    def _outside(self, u: list[float], hi: tuple[float, ...]) -> bool:
        lo = self.u_min
        for i in range(self.n):
            if u[i] < lo[i] or u[i] > hi[i]:
                return True
        return False

    def allocate(self, torque_norm: Vec3, thrust_norm: float) -> tuple[float, ...]:
        """Normalized (roll, pitch, yaw) torque and collective thrust -> actuator values in [u_min, 1]."""
        r, p, y = torque_norm
        if not _finite(r, p, y, thrust_norm):
            raise ValueError("non-finite allocator input")
        tz = -thrust_norm  # PX4 thrust_body z
        mr, mp, my, mt = self._m
        n = self.n
        hi, lo = self.u_max, self.u_min
        u = [mr[i] * r + mp[i] * p + mt[i] * tz for i in range(n)]
        changed = False
        # mixAirmodeDisabled: thrust may only be reduced, then roll, then pitch give way
        # (each desaturation is a no-op when no actuator is out of range: skipped)
        if self._outside(u, hi):
            changed = True
            self._desaturate(u, mt, hi, increase_only=True)
            self._desaturate(u, mr, hi)
            self._desaturate(u, mp, hi)
        # mixYaw: add yaw, desaturate it with 15 % headroom above the maximum, then reduce thrust only
        for i in range(n):
            u[i] += my[i] * y
        if self._outside(u, hi):
            changed = True
            self._desaturate(u, my, self._hi_yaw)
            self._desaturate(u, mt, hi, increase_only=True)
        sat = self.saturation
        if not changed:  # no actuator was out of range: nothing to clip
            out = tuple(u)  # everything allocated as asked
            self.unallocated = (0.0, 0.0, 0.0)
            sat[0] = sat[1] = sat[2] = 0
            self.thrust_saturated = False
            self.actuators = out
            return out
        out = tuple(hi[i] if u[i] > hi[i] else lo[i] if u[i] < lo[i] else u[i] for i in range(n))
        # ControlAllocator status: allocated control (normalized) = (B M)^-1 B u
        K = self._k
        alloc = [sum(K[j][i] * out[i] for i in range(n)) for j in range(4)]
        un = (r - alloc[0], p - alloc[1], y - alloc[2])
        self.unallocated = un
        for j in range(3):
            sat[j] = 1 if un[j] > _SAT_EPS else -1 if un[j] < -_SAT_EPS else 0
        self.thrust_saturated = abs(tz - alloc[3]) > _SAT_EPS
        self.actuators = out
        return out

    def mix(self, thrust_n: float, torque_frd: Vec3) -> tuple[float, ...]:
        """Physical thrust (N, up) and torque (N m, FRD) -> rotor speeds (rad/s) through :meth:`allocate`."""
        tx, ty, tz = torque_frd
        if not _finite(thrust_n, tx, ty, tz):
            raise ValueError("non-finite mixer input")
        c = self.G_inv @ np.array([tx, ty, tz, -thrust_n])
        u = self.allocate((float(c[0]), float(c[1]), float(c[2])), -float(c[3]))
        return self.thrust_map.rotor_speeds(u)


# --------------------------------------------------------------------------- filters


class LowPass2p:
    """PX4's LowPassFilter2p (second-order Butterworth, bilinear transform); off when cutoff <= 0 or >= fs/2."""

    def __init__(self, cutoff_hz: float):
        self.cutoff_hz = float(cutoff_hz)
        self._fs = 0.0
        self._on = False
        self._d1 = self._d2 = 0.0
        self._primed = False

    def _setup(self, fs: float) -> None:
        self._fs = fs
        fc = self.cutoff_hz
        self._on = 0.0 < fc < 0.5 * fs
        if not self._on:
            return
        ohm = math.tan(math.pi * fc / fs)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        self._b0 = ohm * ohm / c
        self._b1 = 2.0 * self._b0
        self._b2 = self._b0
        self._a1 = 2.0 * (ohm * ohm - 1.0) / c
        self._a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c

    def reset(self) -> None:
        self._primed = False

    def apply(self, x: float, dt: float) -> float:
        fs = 1.0 / dt
        if abs(fs - self._fs) > 1e-6 * fs:
            self._setup(fs)
            self._primed = False
        if not self._on:
            return x
        if not self._primed:  # start at steady state on the first sample (PX4 reset(sample))
            self._d1 = self._d2 = x / (1.0 + self._a1 + self._a2)
            self._primed = True
        d0 = x - self._d1 * self._a1 - self._d2 * self._a2
        if not math.isfinite(d0):
            d0 = x
        y = d0 * self._b0 + self._d1 * self._b1 + self._d2 * self._b2
        self._d2, self._d1 = self._d1, d0
        return y


# --------------------------------------------------------------------------- attitude + rate control


def _q_between(a: Vec3, b: Vec3) -> Quat:
    """Shortest rotation taking unit vector ``a`` to unit vector ``b`` (PX4 Quaternion(src, dst)); a != -b."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return quat_unit((1.0 + d, cx, cy, cz))


class InnerLoop:
    """PX4 mc_att_control + mc_rate_control + control_allocator for the vehicle's ``autopilot`` gains."""

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        ap = vehicle.autopilot
        self.mixer = Mixer(vehicle)
        self.thrust_map = self.mixer.thrust_map
        yw = min(1.0, max(0.0, float(ap.yaw_weight)))
        self._yaw_w = yw
        # PX4 AttitudeControl::setProportionalGain: the yaw gain compensates the weight's rescaling
        self._att_p = (float(ap.att_p[0]), float(ap.att_p[1]), float(ap.att_p[2]) / yw if yw > 1e-4 else float(ap.att_p[2]))
        k = tuple(float(x) for x in ap.rate_k)
        self._rate_p = tuple(k[i] * float(ap.rate_p[i]) for i in range(3))
        self._rate_i = tuple(k[i] * float(ap.rate_i[i]) for i in range(3))
        self._rate_d = tuple(k[i] * float(ap.rate_d[i]) for i in range(3))
        self._rate_ff = tuple(float(x) for x in ap.rate_ff)
        self._i_lim = tuple(float(x) for x in ap.rate_i_limit)
        self._max_rate = tuple(float(x) for x in ap.max_rate_rad_s)
        self._gyro_lp = [LowPass2p(ap.gyro_cutoff_hz) for _ in range(3)]
        self._dgyro_lp = [LowPass2p(ap.dgyro_cutoff_hz) for _ in range(3)]
        self.reset()

    def reset(self) -> None:
        self._sp_key = None
        self._sp_cache: tuple[Quat, Vec3] | None = None
        self._integ = [0.0, 0.0, 0.0]
        self._prev_rate: Vec3 | None = None
        for f in (*self._gyro_lp, *self._dgyro_lp):
            f.reset()
        self.rates_sp_frd: Vec3 = (0.0, 0.0, 0.0)  # last rate setpoint (for logging / tests)
        self.torque_norm: Vec3 = (0.0, 0.0, 0.0)  # last normalized torque demand (PX4 vehicle_torque_setpoint)
        self.torque_frd: Vec3 = (0.0, 0.0, 0.0)  # the same in N m (unsaturated physical equivalent)
        self.thrust_norm = 0.0
        self.mixer.saturation[:] = [0, 0, 0]

    def attitude_rates_sp(self, q: Quat, q_sp: Quat, yaw_rate_ff: float = 0.0) -> Vec3:
        """PX4 AttitudeControl::update: body rate setpoint (FRD) from the quaternion error, tilt first."""
        if q_sp is self._sp_key:  # the same setpoint object as last call (it changes at the setpoint rate)
            qd, e_z_d = self._sp_cache
        else:
            qd = quat_unit(q_sp)
            e_z_d = body_to_world(qd, (0.0, 0.0, 1.0))
            self._sp_key, self._sp_cache = q_sp, (qd, e_z_d)
        e_z = body_to_world(q, (0.0, 0.0, 1.0))
        qd_red = _q_between(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = qd  # thrust axes opposite: full attitude control
        else:
            qd_red = quat_product(qd_red, q)  # reduced desired attitude, world frame
        q_mix = quat_product(quat_inverse(qd_red), qd)
        if q_mix[0] < 0.0:
            q_mix = (-q_mix[0], -q_mix[1], -q_mix[2], -q_mix[3])
        mw = max(-1.0, min(1.0, q_mix[0]))
        mz = max(-1.0, min(1.0, q_mix[3]))
        yw = self._yaw_w
        qd = quat_product(qd_red, (math.cos(yw * math.acos(mw)), 0.0, 0.0, math.sin(yw * math.asin(mz))))
        qe = quat_product(quat_inverse(q), qd)
        sgn = 2.0 if qe[0] >= 0.0 else -2.0
        kp = self._att_p
        r = [sgn * qe[1] * kp[0], sgn * qe[2] * kp[1], sgn * qe[3] * kp[2]]
        if yaw_rate_ff != 0.0:  # feed-forward about world z, expressed in body
            zb = world_to_body(q, (0.0, 0.0, 1.0))
            r = [r[i] + zb[i] * yaw_rate_ff for i in range(3)]
        mr = self._max_rate
        return tuple(max(-mr[i], min(mr[i], r[i])) for i in range(3))

    def rate_control(self, dt: float, omega_frd: Vec3, rates_sp: Vec3, landed: bool = False) -> Vec3:
        """PX4 VehicleAngularVelocity filtering + RateControl::update: normalized torque."""
        w = [self._gyro_lp[i].apply(omega_frd[i], dt) for i in range(3)]
        prev = self._prev_rate
        acc = [0.0, 0.0, 0.0]
        if prev is not None:  # D term on the derivative of the raw gyro, low-passed (IMU_DGYRO_CUTOFF)
            acc = [self._dgyro_lp[i].apply((omega_frd[i] - prev[i]) / dt, dt) for i in range(3)]
        self._prev_rate = (omega_frd[0], omega_frd[1], omega_frd[2])
        kp, ki, kd, kff, ilim = self._rate_p, self._rate_i, self._rate_d, self._rate_ff, self._i_lim
        integ = self._integ
        sat = self.mixer.saturation
        out = [0.0, 0.0, 0.0]
        for i in range(3):
            e = rates_sp[i] - w[i]
            out[i] = kp[i] * e + integ[i] - kd[i] * acc[i] + kff[i] * rates_sp[i]
            if landed:
                continue
            if sat[i] > 0:
                e = min(e, 0.0)
            elif sat[i] < 0:
                e = max(e, 0.0)
            f = e / _I_FACTOR_RATE
            f = max(0.0, 1.0 - f * f)
            v = integ[i] + f * ki[i] * e * dt
            if math.isfinite(v):
                integ[i] = max(-ilim[i], min(ilim[i], v))
        return (out[0], out[1], out[2])

    def update(
        self,
        dt: float,
        q_ned_frd: Quat,
        omega_frd: Vec3,
        q_sp: Quat | None,
        rates_sp_frd: Vec3 | None,
        thrust_n: float | None,
        yaw_rate_ff: float = 0.0,
        *,
        thrust_norm: float | None = None,
        landed: bool = False,
    ) -> tuple[float, ...]:
        """One control step -> rotor speeds (rad/s).

        Thrust: ``thrust_norm`` (SET_ATTITUDE_TARGET's normalized thrust, as PX4 uses it) when given,
        else ``thrust_n`` newtons mapped back through the vehicle's thrust model.
        """
        if thrust_norm is None:
            if thrust_n is None:
                raise ValueError("InnerLoop.update: need thrust_n or thrust_norm")
            thrust_norm = self.thrust_map.collective_norm(thrust_n) if math.isfinite(thrust_n) else math.nan
        if not (dt > 0.0 and _finite(dt, thrust_norm, yaw_rate_ff, *q_ned_frd, *omega_frd)):
            raise ValueError("InnerLoop.update: non-finite or invalid input")
        q = quat_unit(q_ned_frd)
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
        tn = self.rate_control(dt, omega_frd, rsp, landed)
        thrust_norm = min(1.0, max(0.0, thrust_norm))
        self.torque_norm, self.thrust_norm = tn, thrust_norm
        tpu = self.mixer.torque_per_unit_nm
        self.torque_frd = (tn[0] * tpu[0], tn[1] * tpu[1], tn[2] * tpu[2])
        u = self.mixer.allocate(tn, thrust_norm)
        return self.thrust_map.rotor_speeds(u)


# --------------------------------------------------------------------------- position hold


def attitude_from_thrust_dir(z_b_ned: Vec3, yaw: float) -> Quat:
    """Attitude whose body z is ``z_b_ned`` (unit, NED) and whose heading is ``yaw`` (PX4 bodyzToAttitude)."""
    zx, zy, zz = z_b_ned
    yc = (-math.sin(yaw), math.cos(yaw), 0.0)
    xx = yc[1] * zz - yc[2] * zy  # x_b = y_C x z_b
    xy = yc[2] * zx - yc[0] * zz
    xz = yc[0] * zy - yc[1] * zx
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    if n < 1e-6:
        xx, xy, xz, n = math.cos(yaw), math.sin(yaw), 0.0, 1.0
    xx, xy, xz = xx / n, xy / n, xz / n
    yx = zy * xz - zz * xy  # y_b = z_b x x_b
    yy = zz * xx - zx * xz
    yz = zx * xy - zy * xx
    return matrix_quat(((xx, yx, zx), (xy, yy, zy), (xz, yz, zz)))


class PositionController:
    """The FC's own position control (vehicle.hold gains, PX4 PositionControl.cpp structure).

    Velocity setpoint ``P (p_sp - p)`` (MPC_XY_P, MPC_Z_P), horizontal part clamped to
    ``max_speed_m_s``, vertical part to ``takeoff_speed_m_s``. Acceleration
    ``P_v e_v + I_v int(e_v) - D_v dv/dt`` per axis group (MPC_*_VEL_*_ACC; the derivative
    low-passed at 5 Hz, MPC_VELD_LP), integral clamped to ``_I_LIMIT`` m/s^2 and frozen while the
    output saturates. Thrust vector ``m (a - g e3)`` with the horizontal acceleration limited so
    the tilt stays below ``autopilot.max_tilt_rad`` (vertical first, like PX4). The mass and the
    thrust model stand for PX4's hover-thrust estimate (a perfect one).
    """

    _I_LIMIT = 3.0  # m/s^2
    _VELD_LP_HZ = 5.0  # PX4 MPC_VELD_LP

    def __init__(self, vehicle: Vehicle):
        self.vehicle = vehicle
        h = vehicle.hold
        self._pos_p = (float(h.pos_p), float(h.pos_p), float(h.pos_p_z))
        self._vel_p = (float(h.vel_p), float(h.vel_p), float(h.vel_p_z))
        self._vel_i = (float(h.vel_i), float(h.vel_i), float(h.vel_i_z))
        self._vel_d = (float(h.vel_d), float(h.vel_d), 0.0)  # MPC_Z_VEL_D_ACC is 0 in PX4
        self._vmax_xy = float(h.max_speed_m_s)
        self._vmax_z = float(h.takeoff_speed_m_s)
        self._m = float(vehicle.mass_kg)
        self._tan_tilt = math.tan(min(float(vehicle.autopilot.max_tilt_rad), math.radians(89.0)))
        self._t_max = ThrustMap(vehicle).max_thrust_n
        self.reset()

    def reset(self) -> None:
        self._integ = [0.0, 0.0, 0.0]
        self._v_prev: Vec3 | None = None
        self._v_dot = [0.0, 0.0, 0.0]

    def update(
        self, dt: float, p_ned: Vec3, v_ned: Vec3, p_sp_ned: Vec3, yaw_sp: float, q_ned_frd: Quat
    ) -> tuple[Quat, float]:
        if not (dt > 0.0 and _finite(dt, yaw_sp, *p_ned, *v_ned, *p_sp_ned, *q_ned_frd)):
            raise ValueError("PositionController.update: non-finite or invalid input")
        kp = self._pos_p
        vx = kp[0] * (p_sp_ned[0] - p_ned[0])
        vy = kp[1] * (p_sp_ned[1] - p_ned[1])
        vz = kp[2] * (p_sp_ned[2] - p_ned[2])
        vh = math.hypot(vx, vy)
        if vh > self._vmax_xy:
            s = self._vmax_xy / vh
            vx, vy = vx * s, vy * s
        vz = max(-self._vmax_z, min(self._vmax_z, vz))
        e = (vx - v_ned[0], vy - v_ned[1], vz - v_ned[2])
        vd = self._v_dot
        if self._v_prev is not None:
            k = 1.0 - math.exp(-2.0 * math.pi * self._VELD_LP_HZ * dt)
            for i in range(3):
                vd[i] += k * ((v_ned[i] - self._v_prev[i]) / dt - vd[i])
        self._v_prev = (v_ned[0], v_ned[1], v_ned[2])
        integ = self._integ
        a = [self._vel_p[i] * e[i] + self._vel_i[i] * integ[i] - self._vel_d[i] * vd[i] for i in range(3)]
        g = GRAVITY_M_S2
        # vertical first: keep at least 10 % of g of upward specific force, at most max thrust
        az_min = g - self._t_max / self._m
        az = max(az_min, min(0.9 * g, a[2]))
        up = g - az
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
        fx, fy, fz = self._m * a[0], self._m * a[1], self._m * (az - g)
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        z_b = (-fx / fn, -fy / fn, -fz / fn)
        q_sp = attitude_from_thrust_dir(z_b, yaw_sp)
        thrust = min(fn, self._t_max)
        return q_sp, thrust
