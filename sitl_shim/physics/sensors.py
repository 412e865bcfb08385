"""Simulated FC sensors: an integrating IMU and the FC's state estimate.

IMU model: TDK InvenSense ICM-42688-P (the IMU of Pixhawk 6C / 6X), datasheet values by
default (``scenario_schema.ImuNoise``): accelerometer noise density 70 ug/sqrt(Hz), gyroscope
2.8 mdps/sqrt(Hz). Like a delta-velocity / delta-angle IMU, each sample is the mean over the
window since the previous read of the true specific force ``acc_frd = R^T (acc_ned - g e3)``
and of the true rate, plus white noise ``sigma = density * sqrt(rate / 2)`` (rate = 1/window),
plus bias = turn-on bias (drawn from the seed) + random walk. Every noise term is multiplied
by ``imu.scale``; with scale 0 the outputs are exact (no random numbers are even drawn).

The FC estimate (``read_attitude`` / ``read_position``) is the true state plus small white
noise, like a converged EKF: attitude perturbed by ``attitude_noise_rad`` per axis, body rates
with gyro white noise at the IMU rate (bias-corrected, as PX4 publishes them), position and
velocity with ``position_noise_m`` / ``velocity_noise_m_s``. ESC rpm with ``esc_rpm_noise``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scenario_schema import SimOptions, Vehicle
from sitl_shim.physics.shim_math import GRAVITY_M_S2, quat_product, quat_unit, world_to_body

from sitl_shim.physics.world import TrueState

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_RAD_S_TO_RPM = 60.0 / (2.0 * math.pi)
_NOISE_BATCH = 4096


@dataclass(frozen=True, slots=True)
class ImuSample:
    time_usec: int
    acc_frd: Vec3  # specific force, m/s^2 (level hover ~ (0, 0, -9.81))
    gyro_frd: Vec3  # rad/s


def _leak_s(sigma_p: float, sigma_v: float, tau_v: float) -> float | None:
    """The leak time constant that gives the position error std ``sigma_p`` when the velocity error is
    Gauss-Markov (``sigma_v``, ``tau_v``); None when there is no velocity error (first order)."""
    if not (sigma_v > 0.0 and sigma_p > 0.0):
        return None
    a = sigma_v * sigma_v * tau_v
    p2 = sigma_p * sigma_p
    return (p2 + math.sqrt(p2 * p2 + 4.0 * a * p2 * tau_v)) / (2.0 * a)


class Sensors:
    def __init__(self, sim: SimOptions, vehicle: Vehicle, seed: int):
        self.sim = sim
        self.vehicle = vehicle
        self._rng = np.random.default_rng(seed)
        so = sim.sensors
        imu = so.imu
        self.model = imu.model
        s = float(imu.scale)
        self._scale = s
        self._acc_nd = s * imu.accel_noise_density_ug_rthz * 1e-6 * GRAVITY_M_S2  # m/s^2/sqrt(Hz)
        self._gyro_nd = s * math.radians(imu.gyro_noise_density_mdps_rthz * 1e-3)  # rad/s/sqrt(Hz)
        self._acc_walk = s * imu.accel_bias_walk_m_s3_rthz
        self._gyro_walk = s * imu.gyro_bias_walk_rad_s2_rthz
        self._pos_sigma = s * so.position_noise_m
        pe = so.position_error
        self._gm_std = (s * pe.horizontal_std_m, s * pe.horizontal_std_m, s * pe.vertical_std_m)
        self._gm_tau = float(pe.tau_s)
        self._gm_on = any(x > 0.0 for x in self._gm_std)
        self._gm_e = [0.0, 0.0, 0.0]  # the estimate's wandering error, NED
        # second order (velocity stds > 0): the velocity error a Gauss-Markov process, the position error
        # its integral leaking with tau_p, where sigma_p^2 = sigma_v^2 tau_v tau_p^2 / (tau_v + tau_p)
        # (the variance of a first-order lag driven by an Ornstein-Uhlenbeck process), solved for tau_p
        self._gm_vstd = (s * pe.horizontal_velocity_std_m_s, s * pe.horizontal_velocity_std_m_s,
                         s * pe.vertical_velocity_std_m_s)
        self._gm_leak = tuple(_leak_s(sp, sv, self._gm_tau) for sp, sv in zip(self._gm_std, self._gm_vstd))
        self._gm_ev = [0.0, 0.0, 0.0]  # the estimate's velocity error, NED
        self._gm_t: float | None = None
        self._vel_sigma = s * so.velocity_noise_m_s
        self._att_sigma = s * so.attitude_noise_rad
        self._rpm_sigma = s * so.esc_rpm_noise
        self._gyro_est_sigma = self._gyro_nd * math.sqrt(0.5 * sim.imu_hz)
        if s > 0.0:
            self.acc_bias = tuple(float(x) for x in self._rng.normal(0.0, s * imu.accel_bias_sigma_m_s2, 3))
            self.gyro_bias = tuple(float(x) for x in self._rng.normal(0.0, s * imu.gyro_bias_sigma_rad_s, 3))
        else:
            self.acc_bias = (0.0, 0.0, 0.0)
            self.gyro_bias = (0.0, 0.0, 0.0)
        self._buf: list[float] = []
        self._buf_i = 0
        self._sa = [0.0, 0.0, 0.0]
        self._sg = [0.0, 0.0, 0.0]
        self._n = 0
        self._t_read: float | None = None
        self._t_first: float | None = None
        self._t_last: float | None = None
        self._last_acc: Vec3 = (0.0, 0.0, -GRAVITY_M_S2)
        self._last_gyro: Vec3 = (0.0, 0.0, 0.0)
        rng = imu.accel_range_m_s2
        self._acc_range = float(rng) if rng is not None else math.inf
        # per-axis counts of physics-rate samples at the full-scale range (PX4's accel_clipping;
        # VIBRATION.clipping_0 is their sum)
        self.accel_clipping = [0, 0, 0]

    def _noise(self, sigma: float, n: int = 3) -> list[float]:
        """``n`` normal draws times ``sigma``, from a buffered stream of the seeded generator
        (one numpy call per 4096 draws instead of one per sample; same seed, same sequence)."""
        if sigma <= 0.0:
            return [0.0] * n
        i = self._buf_i
        if i + n > len(self._buf):
            self._buf = self._rng.standard_normal(_NOISE_BATCH).tolist()
            i = 0
        self._buf_i = i + n
        b = self._buf
        return [sigma * b[i + k] for k in range(n)]

    def accumulate(self, state: TrueState) -> None:
        a = state.acc_ned
        f = world_to_body(state.q_ned_frd, (a[0], a[1], a[2] - GRAVITY_M_S2))
        lim = self._acc_range
        if abs(f[0]) > lim or abs(f[1]) > lim or abs(f[2]) > lim:  # full-scale range, per axis
            c = self.accel_clipping
            for k in range(3):
                c[k] += abs(f[k]) > lim
            f = (max(-lim, min(lim, f[0])), max(-lim, min(lim, f[1])), max(-lim, min(lim, f[2])))
        w = state.omega_frd
        sa, sg = self._sa, self._sg
        sa[0] += f[0]
        sa[1] += f[1]
        sa[2] += f[2]
        sg[0] += w[0]
        sg[1] += w[1]
        sg[2] += w[2]
        self._n += 1
        if self._t_first is None:
            self._t_first = state.t_s
        self._t_last = state.t_s

    def read_imu(self, t_s: float) -> ImuSample:
        n = self._n
        if n:
            k = 1.0 / n
            acc = (self._sa[0] * k, self._sa[1] * k, self._sa[2] * k)
            gyro = (self._sg[0] * k, self._sg[1] * k, self._sg[2] * k)
            self._last_acc, self._last_gyro = acc, gyro
        else:
            acc, gyro = self._last_acc, self._last_gyro
        if self._scale > 0.0:
            # window length: since the last read, or (first read) the span of accumulated steps
            if self._t_read is not None:
                window = t_s - self._t_read
            elif n and self._t_first is not None:
                window = (self._t_last - self._t_first) + (self._t_last - self._t_first) / max(n - 1, 1)
            else:
                window = 1.0 / self.sim.imu_hz
            if not window > 0.0:
                window = 1.0 / self.sim.imu_hz
            rate = 1.0 / window
            sq = math.sqrt(window)
            wa = self._noise(self._acc_walk * sq)
            wg = self._noise(self._gyro_walk * sq)
            ab, gb = self.acc_bias, self.gyro_bias
            self.acc_bias = (ab[0] + wa[0], ab[1] + wa[1], ab[2] + wa[2])
            self.gyro_bias = (gb[0] + wg[0], gb[1] + wg[1], gb[2] + wg[2])
            na = self._noise(self._acc_nd * math.sqrt(0.5 * rate))
            ng = self._noise(self._gyro_nd * math.sqrt(0.5 * rate))
            ab, gb = self.acc_bias, self.gyro_bias
            acc = (acc[0] + ab[0] + na[0], acc[1] + ab[1] + na[1], acc[2] + ab[2] + na[2])
            gyro = (gyro[0] + gb[0] + ng[0], gyro[1] + gb[1] + ng[1], gyro[2] + gb[2] + ng[2])
        self._sa = [0.0, 0.0, 0.0]
        self._sg = [0.0, 0.0, 0.0]
        self._n = 0
        self._t_read = t_s
        self._t_first = None
        return ImuSample(int(round(t_s * 1e6)), acc, gyro)

    def read_attitude(self, state: TrueState) -> tuple[Quat, Vec3]:
        q = state.q_ned_frd
        w = state.omega_frd
        if self._scale <= 0.0:
            return q, w
        d = self._noise(self._att_sigma)
        dq = (1.0, 0.5 * d[0], 0.5 * d[1], 0.5 * d[2])  # small body-frame rotation
        q = quat_unit(quat_product(q, dq))
        if q[0] < 0.0:
            q = (-q[0], -q[1], -q[2], -q[3])
        ng = self._noise(self._gyro_est_sigma)
        return q, (w[0] + ng[0], w[1] + ng[1], w[2] + ng[2])

    def _advance_position_error(self, t_s: float) -> None:
        """Gauss-Markov step of the estimate's error to ``t_s`` (exact discretization)."""
        if self._gm_t is None:
            self._gm_t = t_s
            self._gm_e = [sd * n for sd, n in zip(self._gm_std, self._noise(1.0))]  # stationary start
            self._gm_ev = [sd * n for sd, n in zip(self._gm_vstd, self._noise(1.0))]
            return
        dt = t_s - self._gm_t
        if dt <= 0.0:
            return
        self._gm_t = t_s
        a = math.exp(-dt / self._gm_tau)
        b = math.sqrt(max(0.0, 1.0 - a * a))
        n = self._noise(1.0)
        e, sd, ev, sv, leak = self._gm_e, self._gm_std, self._gm_ev, self._gm_vstd, self._gm_leak
        for k in range(3):
            if leak[k] is None:  # first order on the position
                e[k] = a * e[k] + b * sd[k] * n[k]
            else:  # exact for the lag with the velocity error held over dt
                c = math.exp(-dt / leak[k])
                e[k] = c * e[k] + leak[k] * (1.0 - c) * ev[k]
                ev[k] = a * ev[k] + b * sv[k] * n[k]

    def read_position(self, state: TrueState) -> tuple[Vec3, Vec3]:
        p, v = state.p_ned, state.v_ned
        if self._scale <= 0.0:
            return p, v
        if self._gm_on:
            self._advance_position_error(state.t_s)
            e, ev = self._gm_e, self._gm_ev
            p = (p[0] + e[0], p[1] + e[1], p[2] + e[2])
            v = (v[0] + ev[0], v[1] + ev[1], v[2] + ev[2])
        n = self._noise(1.0, 6)
        ps, vs = self._pos_sigma, self._vel_sigma
        return (
            (p[0] + ps * n[0], p[1] + ps * n[1], p[2] + ps * n[2]),
            (v[0] + vs * n[3], v[1] + vs * n[4], v[2] + vs * n[5]),
        )

    def read_esc_rpm(self, state: TrueState) -> tuple[int, ...]:
        w = state.rotor_speed_rad_s
        if self._scale > 0.0 and self._rpm_sigma > 0.0:
            n = self._noise(self._rpm_sigma, len(w))
            return tuple(max(0, int(round(x * _RAD_S_TO_RPM + e))) for x, e in zip(w, n))
        return tuple(int(round(x * _RAD_S_TO_RPM)) for x in w)
