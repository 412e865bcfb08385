"""The slowly varying world-frame disturbance (wind, and what the drag model gets wrong), kept apart from
contact (issue 14). Pure, plain floats.

The wrench estimator's force ``f̂`` (FRD) contains, besides contact, the wind's force on the airframe: the
drag model uses the ground velocity (the companion does not know the wind), and the wind is fixed in the
world, not in the body. In free flight (no contact, no contact mode) this learns the NED low-pass ``d`` of
``R f̂``, vertical included (a downdraft, and the body's anisotropic drag of a tilted vehicle, push it
vertically), (time constant ``tau_s``), and every sample it hands on ``f̂ - R^T d``: the force that
contact detection and the contact modes use. While a contact lasts, ``d`` is held, so the contact modes
press and slide with the contact's force, not the wind's. A sample is learned only ``delay_s`` after it
arrived, and :meth:`discard` drops the samples still waiting when a contact is confirmed: the first
samples of an impact, before the detector confirms it, are never learned (an impact's hundreds of
newtons would otherwise move ``d`` by newtons in two samples). Gating on the statistic instead (learn
only while it is low) fails the other way: a growing gust stops the learning and becomes an alarm.

The hover calibration therefore keeps the horizontal force mean out of the body-frame offsets
(:meth:`start` takes it, rotated to NED, as the first ``d``; the vertical one stays the thrust model's): a wind baked in as a body offset would
turn with the vehicle and read as a force of twice the wind's at the opposite yaw. The accelerometer's
horizontal bias, a body-frame quantity, is then in ``d`` too; yawing turns it in NED slowly enough for
``d`` to follow (0.4 N on the X8).

A contact that builds up more slowly than ``tau_s`` would be learned as wind: that is the trade-off
against gusts, whose force changes over seconds.
"""

from __future__ import annotations

import math
from collections import deque

from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import Quat, Vec3, q_rotate, q_rotate_inv
from companion.maths.vehicle import GRAVITY_M_S2, drag_per_mass


class WindCap:
    """The most a wind of ``wind_max_m_s`` can push the vehicle horizontally (N), from the vehicle file's drag
    (per unit mass, :class:`companion.maths.vehicle.DragPerMass`) at its ground speed ``v``: the drag model uses
    the ground velocity, so what is left for the disturbance is the drag at ``v - V_w`` less the drag at ``v``, at most
    ``(rotor + linear) V + quadratic (V^2 + 2 |v| V)`` per unit mass; plus ``margin_n`` for what the model gets
    wrong (and the accelerometer's bias). Two products and a square root per sample."""

    __slots__ = ("a0_n", "a1_n_s_m")

    def __init__(self, mass_kg: float, rotor_1_s: float, linear_1_s: float, quadratic_1_m: float,
                 wind_max_m_s: float, margin_n: float):
        V, m = float(wind_max_m_s), float(mass_kg)
        self.a0_n = m * ((rotor_1_s + linear_1_s) * V + quadratic_1_m * V * V) + float(margin_n)
        self.a1_n_s_m = 2.0 * m * quadratic_1_m * V

    @classmethod
    def for_vehicle(cls, vehicle, estimator_cfg) -> "WindCap":
        """The cap of a vehicle file's drag (its horizontal axes' larger coefficients) with the estimator settings'
        ``wind_max_m_s`` and ``disturbance_margin_mg``."""
        d = drag_per_mass(vehicle)
        return cls(vehicle.mass_kg, d.rotor_1_s, max(d.body_linear_1_s[:2]), max(d.body_quadratic_1_m[:2]),
                   estimator_cfg.wind_max_m_s,
                   estimator_cfg.disturbance_margin_mg * float(vehicle.mass_kg) * GRAVITY_M_S2)

    def at(self, vx: float, vy: float) -> float:
        return self.a0_n + self.a1_n_s_m * math.sqrt(vx * vx + vy * vy)


class WorldDisturbance:
    def __init__(self, tau_s: float, delay_s: float = 0.0, noise_tau_s: float = 10.0):
        if not tau_s > 0.0:
            raise ValueError("tau_s must be positive")
        if not delay_s >= 0.0:
            raise ValueError("delay_s must be >= 0")
        self.tau_s = float(tau_s)
        self.delay_s = float(delay_s)
        self.noise_tau_s = float(noise_tau_s)
        # N^2, NED: the free-flight variance of what is left after the disturbance (learned with the same delay)
        self.var_ned = [0.0, 0.0, 0.0]
        # N^2: the horizontal variance of d itself about its own slow mean (time constant noise_tau_s): what a
        # held d leaves of a gusty wind while a contact mode runs (sigma_contact_h)
        self.var_d_h = 0.0
        self._slow_n = 0.0
        self._slow_e = 0.0
        self._dt_n = -1.0
        self._a_n = 0.0
        self._pending: deque[tuple[float, float, Vec3]] = deque()  # (t_s, dt, f_ned) not yet learned
        self.d_n = 0.0  # N, NED north
        self.d_e = 0.0  # N, NED east
        self.d_d = 0.0  # N, NED down
        self.active = False
        self._dt = -1.0
        self._a = 0.0

    def start(self, d_ned: Vec3, var_ned: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Begin (after the hover calibration) from the disturbance ``d_ned`` (N, NED) and, for the noise left
        after it, the hover's variance ``var_ned`` (N^2)."""
        self.var_ned = [float(v) if math.isfinite(v) and v >= 0.0 else 0.0 for v in var_ned]
        self.d_n, self.d_e, self.d_d = float(d_ned[0]), float(d_ned[1]), float(d_ned[2])
        if not math.isfinite(self.d_n + self.d_e + self.d_d):
            self.d_n = self.d_e = self.d_d = 0.0
        self._slow_n, self._slow_e, self.var_d_h = self.d_n, self.d_e, 0.0
        self.active = True

    def sigma_hv(self) -> tuple[float, float]:
        """(horizontal, vertical) std (N) of the free-flight residual: the noise the detector must live with."""
        v = self.var_ned
        return math.sqrt(0.5 * (v[0] + v[1])), math.sqrt(v[2])

    def sigma_contact_h(self) -> float:
        """Horizontal std (N) of the force a contact mode sees in free air with ``d`` held: the free-flight
        residual and twice the variance of ``d`` about its slow mean (the gusts a held ``d`` no longer
        follows: held at a random instant, it is off by one such deviation, and the wind by another)."""
        v = self.var_ned
        return math.sqrt(0.5 * (v[0] + v[1]) + 2.0 * self.var_d_h)

    @property
    def d_ned(self) -> Vec3:
        return (self.d_n, self.d_e, self.d_d)

    def learn(self, dt: float, est: WrenchEstimate, q_ned_frd: Quat, cap_h_n: float = math.inf) -> None:
        """A free-flight sample: it is learned once it is ``delay_s`` old, unless :meth:`discard` came first. The
        horizontal ``d`` is kept within ``cap_h_n`` (N): the most a wind can push (:class:`WindCap`)."""
        if not self.active or not est.valid or not dt > 0.0:
            return
        fn = q_rotate(q_ned_frd, est.f_ext_frd)
        if not math.isfinite(fn[0] + fn[1] + fn[2]):
            return
        t = est.t_s
        pend = self._pending
        pend.append((t, dt, fn))
        while pend and pend[0][0] <= t - self.delay_s:
            _, dti, f = pend.popleft()
            if dti != self._dt:
                self._dt, self._a = dti, 1.0 - math.exp(-dti / self.tau_s)
                self._a_n = 1.0 - math.exp(-dti / self.noise_tau_s)
            a, an, var = self._a, self._a_n, self.var_ned
            rn, re, rd = f[0] - self.d_n, f[1] - self.d_e, f[2] - self.d_d
            var[0] += an * (rn * rn - var[0])
            var[1] += an * (re * re - var[1])
            var[2] += an * (rd * rd - var[2])
            self.d_n += a * (f[0] - self.d_n)
            self.d_e += a * (f[1] - self.d_e)
            self.d_d += a * (f[2] - self.d_d)
            h2 = self.d_n * self.d_n + self.d_e * self.d_e
            if h2 > cap_h_n * cap_h_n:
                k = cap_h_n / math.sqrt(h2)
                self.d_n *= k
                self.d_e *= k
            sn = self._slow_n = self._slow_n + an * (self.d_n - self._slow_n)
            se = self._slow_e = self._slow_e + an * (self.d_e - self._slow_e)
            dn, de = self.d_n - sn, self.d_e - se
            self.var_d_h += an * (0.5 * (dn * dn + de * de) - self.var_d_h)

    def cap_along(self, n_xy: tuple[float, float], d_ref: Vec3, limit_n: float) -> None:
        """Keep the horizontal ``d`` within ``limit_n`` (N) of ``d_ref`` along the unit ``n_xy`` (only above: what
        was learned in the other direction stays)."""
        nx, ny = n_xy
        s = (self.d_n - d_ref[0]) * nx + (self.d_e - d_ref[1]) * ny - limit_n
        if s > 0.0:
            self.d_n -= s * nx
            self.d_e -= s * ny

    def discard(self) -> None:
        """Forget the samples not yet learned: a contact has been confirmed (its first samples are in there)."""
        self._pending.clear()

    def remove(self, est: WrenchEstimate, q_ned_frd: Quat) -> WrenchEstimate:
        """The estimate less the disturbance (``est`` itself before :meth:`start` or when invalid)."""
        if not self.active or not est.valid:
            return est
        f = est.f_ext_frd
        d = q_rotate_inv(q_ned_frd, (self.d_n, self.d_e, self.d_d))
        r = est.f_raw_frd
        # a new estimate, field by field (dataclasses.replace costs 2.5 us on the per-sample path)
        return WrenchEstimate(est.t_s, (f[0] - d[0], f[1] - d[1], f[2] - d[2]), est.m_ext_frd,
                              (r[0] - d[0], r[1] - d[1], r[2] - d[2]), est.f_hp_frd, est.m_hp_frd, est.thrust_n,
                              est.source, est.valid, est.calibrated, est.moment_valid, est.moment_source,
                              est.thrust_sigma_n, est.m_raw_frd)

class PreflightNoise:
    """The horizontal force noise of the flight before the hover calibration ends (PX4's takeoff and hold, the
    vehicle in the air): the first flight-noise estimate, which the calibration window alone (half a second) makes
    far too small in gusts, whose force changes over seconds. The accelerometer's body x/y alone, times the mass:
    the thrust acts along body z, so the body-horizontal specific force is the external force and the drag with no
    thrust model at all (without ESC data the force estimate only starts with the mission); turned to NED, through
    the force estimate's own low-pass (``k_force_1_s``), less its low-pass with the disturbance's time constant:
    the residual :meth:`WorldDisturbance.learn` learns in flight. The drag, the accelerometer's bias and the wind's
    mean vary slowly and go into that low-pass; the mean square is taken over the samples after ``settle_s``."""

    def __init__(self, mass_kg: float, tau_s: float, k_force_1_s: float, settle_s: float):
        self.m = float(mass_kg)
        self.tau_s = float(tau_s)
        self.k_force = float(k_force_1_s)
        self.settle_s = float(settle_s)
        self.reset()

    def reset(self) -> None:
        self._t0: float | None = None
        self._f = [0.0, 0.0]  # N, NED: the accelerometer force through the estimate's low-pass
        self._d = [0.0, 0.0]  # N, NED: its slow part
        self._sum = 0.0  # N^2 s
        self.duration_s = 0.0  # s of samples in the mean

    def add(self, t_s: float, dt: float, acc_frd: Vec3, q_ned_frd: Quat) -> None:
        """One airborne sample (``dt`` since the previous one; a gap restarts the low-passes' transient)."""
        f = q_rotate(q_ned_frd, (self.m * acc_frd[0], self.m * acc_frd[1], 0.0))
        fn, fe = f[0], f[1]
        if not math.isfinite(fn + fe + t_s + dt):
            return
        if self._t0 is None or not 0.0 < dt <= 0.1:
            self._t0 = t_s
            self._f[0], self._f[1] = fn, fe
            self._d[0], self._d[1] = fn, fe
            return
        a_f = 1.0 - math.exp(-self.k_force * dt)
        a_d = 1.0 - math.exp(-dt / self.tau_s)
        F, D = self._f, self._d
        F[0] += a_f * (fn - F[0])
        F[1] += a_f * (fe - F[1])
        rn, re = F[0] - D[0], F[1] - D[1]
        D[0] += a_d * (F[0] - D[0])
        D[1] += a_d * (F[1] - D[1])
        if t_s - self._t0 >= self.settle_s:
            self._sum += 0.5 * (rn * rn + re * re) * dt
            self.duration_s += dt

    def var_h(self) -> float:
        """Mean square of the horizontal residual per axis (N^2); 0 before any sample counted."""
        return self._sum / self.duration_s if self.duration_s > 0.0 else 0.0


__all__ = ["PreflightNoise", "WorldDisturbance"]
