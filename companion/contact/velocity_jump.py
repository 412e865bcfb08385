"""An impact the accelerometer did not see: the FC's velocity change against the IMU's (issue 14). Pure.

At PX4's default onboard rates HIGHRES_IMU arrives at 50 Hz, each sample the accelerometer's mean over
its own ~4 ms integration interval (PX4's sensor_combined): 80 % of the time is not in any sample, and
a rigid impact lasting a millisecond or two can fall between two of them. The FC's velocity
(LOCAL_POSITION_NED, from an estimator that integrates every IMU sample) still carries its impulse.

Between two position samples at ``t0`` and ``t1`` the residual is ``r = (v1 - v0) - ∫ (R acc + g e3) dt``,
the integral over the IMU samples received, each held over the interval since the previous one
(zero-order hold) and cut at ``t0`` and ``t1``. In free flight ``r`` is the velocity noise of the
FC's estimate plus what the hold gets wrong (acceleration changing within an interval: about
1 cm/s at 20 ms and 20 m/s^3); an impact of speed ``v`` gives ``|r|`` of about ``(1 + e) v`` when
it fell between samples, and more when a sample caught it (the hold then spreads its peak over the
whole interval). ``threshold_m_s`` (``detector.velocity_jump_m_s``) is the onset test on ``|r|``.

Plain floats; a ring of the last ``capacity`` IMU samples, integrated only when a position sample arrives.
"""

from __future__ import annotations

import math

from companion.maths.rotations import Quat, Vec3, q_rotate
from companion.maths.vehicle import GRAVITY_M_S2

Sample = tuple[float, float, float, float]  # (t_s, a_n, a_e, a_d): NED acceleration (gravity added) held until t_s


class VelocityJump:
    def __init__(self, threshold_m_s: float, capacity: int = 128):
        self.threshold_m_s = float(threshold_m_s)
        self.capacity = int(capacity)
        self._ring: list[Sample] = [(0.0, 0.0, 0.0, 0.0)] * self.capacity
        self._n = 0
        self._head = 0
        self._t_prev_imu: float | None = None
        self._pos: tuple[float, Vec3] | None = None  # (t_s, v_ned) of the last position sample
        self._pending: tuple[float, Vec3] | None = None  # a position sample waiting for the IMU to reach it
        self._new = False
        self.residual_ned: Vec3 = (0.0, 0.0, 0.0)
        self.residual_m_s = 0.0
        self.dv_ned: Vec3 = (0.0, 0.0, 0.0)  # the FC's velocity change over the last residual's interval
        self.integral_ned: Vec3 = (0.0, 0.0, 0.0)  # the IMU's over it

    def reset(self) -> None:
        self._n = 0
        self._t_prev_imu = None
        self._pos = self._pending = None
        self._new = False
        self.residual_ned, self.residual_m_s = (0.0, 0.0, 0.0), 0.0
        self.dv_ned = self.integral_ned = (0.0, 0.0, 0.0)

    def imu(self, t_s: float, acc_frd: Vec3, q_ned_frd: Quat) -> None:
        """One IMU sample (FC time, specific force FRD, attitude): held back to the previous sample's time."""
        a = q_rotate(q_ned_frd, acc_frd)
        if not math.isfinite(a[0] + a[1] + a[2] + t_s):
            return
        if self._t_prev_imu is not None and t_s <= self._t_prev_imu:
            return  # repeated or reordered: the hold already covers it
        first = self._t_prev_imu is None
        self._t_prev_imu = t_s
        if first:
            self._ring[self._head] = (t_s, 0.0, 0.0, 0.0)  # only its time: the start of the next one's interval
            self._head = (self._head + 1) % self.capacity
            self._n = 1
            return
        self._ring[self._head] = (t_s, a[0], a[1], a[2] + GRAVITY_M_S2)
        self._head = (self._head + 1) % self.capacity
        self._n = min(self._n + 1, self.capacity)
        self._evaluate()

    def _integral(self, t0: float, t1: float) -> Vec3 | None:
        """∫ a dt over (t0, t1] from the held samples; None if the ring does not reach back to t0."""
        sn = se = sd = 0.0
        cap = self.capacity
        covered = False
        for k in range(1, self._n + 1):
            j = (self._head - k) % cap
            t, an, ae, ad = self._ring[j]
            t_start = self._ring[(j - 1) % cap][0] if k < self._n else None
            if t_start is None:
                return None
            lo, hi = max(t_start, t0), min(t, t1)
            if hi > lo:
                w = hi - lo
                sn += an * w
                se += ae * w
                sd += ad * w
            if t_start <= t0:
                covered = True
                break
        if not covered or self._ring[(self._head - 1) % cap][0] < t1:
            return None
        return (sn, se, sd)

    def position(self, t_s: float, v_ned: Vec3) -> None:
        """A new position sample (FC time, velocity NED). Its residual is formed as soon as the IMU samples
        reach its time (now, or with a later :meth:`imu`): :meth:`take` returns it once."""
        if not math.isfinite(t_s + v_ned[0] + v_ned[1] + v_ned[2]):
            return
        if self._pos is not None and t_s <= self._pos[0]:
            return
        if self._pending is not None:  # the previous one never got its IMU samples: start from this one
            self._pos, self._pending = self._pending, None
        self._pending = (t_s, v_ned)
        self._evaluate()

    def _evaluate(self) -> None:
        pend, prev = self._pending, self._pos
        if pend is None or self._t_prev_imu is None or self._t_prev_imu < pend[0]:
            return  # the IMU has not reached the sample's time yet
        self._pending, self._pos = None, pend
        if prev is None:
            return
        integ = self._integral(prev[0], pend[0])
        if integ is None:
            return
        v0, v1 = prev[1], pend[1]
        dv = (v1[0] - v0[0], v1[1] - v0[1], v1[2] - v0[2])
        r = (dv[0] - integ[0], dv[1] - integ[1], dv[2] - integ[2])
        self.dv_ned, self.integral_ned = dv, integ
        self.residual_ned = r
        self.residual_m_s = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        self._new = True

    def impulse_ned(self) -> Vec3:
        """The impact's velocity change, for its direction (the contact normal, from the obstacle into the
        vehicle): the residual when the IMU missed the impact; the IMU's own integral when a sample caught a
        good part of it (the integral above half the FC's change): the zero-order hold then spreads the peak
        over the whole interval and overshoots, so the residual points the other way, while the sample's
        direction is the impact's. (The FC's change itself is no better there: an estimator lags a
        millisecond impulse, and a 3 m/s impact of the X8 showed 0.1 m/s of it, pointing anywhere.)"""
        dv, ig = self.dv_ned, self.integral_ned
        ndv2 = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]
        nig2 = ig[0] * ig[0] + ig[1] * ig[1] + ig[2] * ig[2]
        return ig if nig2 > 0.25 * ndv2 else self.residual_ned

    def take(self) -> float | None:
        """The residual's norm (m/s) formed since the last call, else None."""
        if not self._new:
            return None
        self._new = False
        return self.residual_m_s

    def jumped(self, residual_m_s: float | None) -> bool:
        return residual_m_s is not None and self.threshold_m_s > 0.0 and residual_m_s > self.threshold_m_s


__all__ = ["VelocityJump"]
