"""Velocity consistent with the FC's position estimate (pure; for the tracking controller).

An autopilot's EKF reports position and velocity, but its velocity need not be the rate of its
position: EKF2 on PX4 SIH (against SIH's ground truth, 7 flights, ``tests/px4_estimate_error.py``)
has a velocity error of 0.25 m/s rms per horizontal axis wandering with a 3 s correlation time,
while the rate of its own position is within 0.06-0.10 m/s of the truth. A position loop that feeds
back that velocity is fooled by it: its damping term cancels the position term, and the vehicle
drifts decimetres from the position it tracks (0.3-0.7 m rms on PX4 SITL).

This observer gives a velocity that is the rate of the FC's position: per NED axis a third-order
complementary filter driven by the IMU's acceleration (the specific force rotated to NED plus
gravity: contacts included, they are real accelerations) and corrected by each new position p,
with an accelerometer bias state b̂ so that the velocity is unbiased::

    p̂' = v̂ + 3ω (p - p̂)        v̂' = a - b̂ + 3ω² (p - p̂)        b̂' = -ω³ (p - p̂)

(the error's characteristic polynomial is (s + ω)³), discretized as a prediction per IMU sample and
a correction per position sample with the gains times Δt (Δt: the position sample interval,
capped). The rate of the FC's position is followed at frequencies below ω, the IMU above.
``tracking.velocity_source``: ``"fc"`` (the FC's velocity, the default) or ``"position"`` (this
observer; ``tracking.velocity_observer_omega_rad_s`` is ω).
"""

from __future__ import annotations

import math

from companion.maths.vehicle import GRAVITY_M_S2

MAX_CORRECTION_DT_S = 0.1  # a position gap longer than this corrects as if this long
MAX_PREDICT_DT_S = 0.05  # an IMU gap longer than this: restart from the FC's estimate


class KinematicObserver:
    __slots__ = ("w", "_p", "_v", "_b", "_t_imu", "_t_pos", "_ok")

    def __init__(self, omega_rad_s: float = 2.0):
        if not omega_rad_s > 0.0:
            raise ValueError("omega_rad_s must be positive")
        self.w = float(omega_rad_s)
        self.reset()

    def reset(self) -> None:
        self._p = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._b = [0.0, 0.0, 0.0]  # accelerometer bias, NED
        self._t_imu: float | None = None
        self._t_pos: float | None = None
        self._ok = False

    @property
    def v_ned(self) -> tuple[float, float, float]:
        v = self._v
        return (v[0], v[1], v[2])

    def predict(self, t_s: float, acc_frd, q_ned_frd) -> None:
        """One IMU sample: integrate the NED acceleration since the previous one."""
        if not self._ok:
            self._t_imu = t_s
            return
        dt = t_s - self._t_imu
        self._t_imu = t_s
        if not 0.0 < dt <= MAX_PREDICT_DT_S:
            if dt > MAX_PREDICT_DT_S:
                self._ok = False  # a gap: restart from the next position
            return
        w, x, y, z = q_ned_frd
        fx, fy, fz = acc_frd
        # R(q) f, R the body FRD -> NED rotation of the scalar-first unit quaternion q
        ax = (1.0 - 2.0 * (y * y + z * z)) * fx + 2.0 * (x * y - w * z) * fy + 2.0 * (x * z + w * y) * fz
        ay = 2.0 * (x * y + w * z) * fx + (1.0 - 2.0 * (x * x + z * z)) * fy + 2.0 * (y * z - w * x) * fz
        az = 2.0 * (x * z - w * y) * fx + 2.0 * (y * z + w * x) * fy + (1.0 - 2.0 * (x * x + y * y)) * fz + GRAVITY_M_S2
        if not math.isfinite(ax + ay + az):
            return
        p, v, b = self._p, self._v, self._b
        ax -= b[0]
        ay -= b[1]
        az -= b[2]
        h = 0.5 * dt * dt
        p[0] += v[0] * dt + ax * h
        p[1] += v[1] * dt + ay * h
        p[2] += v[2] * dt + az * h
        v[0] += ax * dt
        v[1] += ay * dt
        v[2] += az * dt

    def correct(self, t_s: float, p_ned, v_fc_ned) -> None:
        """A new FC position (its velocity only to start from)."""
        if not math.isfinite(p_ned[0] + p_ned[1] + p_ned[2]):
            return
        p, v = self._p, self._v
        if not self._ok or self._t_pos is None:
            p[0], p[1], p[2] = p_ned
            if math.isfinite(v_fc_ned[0] + v_fc_ned[1] + v_fc_ned[2]):
                v[0], v[1], v[2] = v_fc_ned
            else:
                v[0] = v[1] = v[2] = 0.0
            b = self._b
            b[0] = b[1] = b[2] = 0.0
            self._t_pos = t_s
            self._ok = self._t_imu is not None
            return
        dt = t_s - self._t_pos
        self._t_pos = t_s
        if not dt > 0.0:
            return
        if dt > MAX_CORRECTION_DT_S:
            dt = MAX_CORRECTION_DT_S
        w = self.w
        k1 = 3.0 * w * dt
        if k1 > 1.0:
            k1 = 1.0
        k2 = 3.0 * w * w * dt
        k3 = w * w * w * dt
        b = self._b
        for i in range(3):
            e = p_ned[i] - p[i]
            p[i] += k1 * e
            v[i] += k2 * e
            b[i] -= k3 * e

    @property
    def ready(self) -> bool:
        return self._ok
