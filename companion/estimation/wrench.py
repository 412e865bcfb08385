"""Hybrid external-wrench estimator (DESIGN.md 4, thesis 2.1): IMU + rotor speeds only.

Model (world NED, body FRD, thrust along ``-z_b``)::

    m dv/dt = m g e3 - T R e3 + R F_drag_b + F_ext_w        acc_b = R^T (dv/dt - g e3)
    J dω/dt = -ω × Jω + τ + M_ext

**Force block** (acceleration based). ``f_raw_b = m acc_b + T e3 - F_drag_b - f_offset`` and
the first-order filter ``df̂/dt = K_f (f_raw - f̂)`` discretized exactly for a sample held over
the actual Δt: ``f̂ += (1 - exp(-K_f Δt)) (f_raw - f̂)``. Drag (``vehicle.drag``, as in the
simulator): rotor drag ``F_xy = -k_rd Σw_i v_xy_b`` and body drag ``-c_i |v_i| v_i`` per FRD axis
with ``v_b = R^T v_ned`` (the companion does not know the wind: ``v_rel = v``).

**Moment block**: the momentum observer with ESC torques, else a gyro channel
(:mod:`companion.estimation.moment_channels`).

**Timing.** The actual Δt between IMU samples is used. Δt <= 0 (repeated / reordered sample):
ignored, the previous estimate is returned. Δt > ``max_gap_s``: the observer restarts its
integration from the current momentum (``p_0 := p_k``; ``r`` is held), the force filter takes
the long step (exact discretization is valid for any Δt). NaN / inf in acc or gyro: the sample
is skipped, the last estimate is returned with ``valid=False``.

**Without ESC telemetry** (``rotor_speed_rad_s=None``: absent, slow or stale; the caller,
:class:`companion.estimation.esc_monitor.EscMonitor`, decides from what arrives) ``source="command"``:

* *Force*: the command thrust model, its thrust scale refined in free flight, and its
  ``thrust_sigma_n`` (the mixer's collective shift): :mod:`companion.estimation.command_thrust`.
* *Moment*: the gyro channel (``moment_valid=False``: not used for detection):
  :mod:`companion.estimation.moment_channels`.

``valid`` then refers to the force estimate. No thrust at all (no ESC, no command):
``valid=False``, ``source="none"``.

**Hover calibration** (``calibration_start(t)`` ... ``calibration_finish(t)``): offsets, hover
covariances and the thrust scale, per thrust source: :mod:`companion.estimation.hover_calibration`.

Hot path: plain floats only, allocation rows precomputed as tuples, exp() factors cached per Δt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import EstimatorConfig, Vehicle
from companion.estimation.command_thrust import (
    HOVER_REFINE_MIN_WEIGHT_SHARE,
    equivalent_speed_sum,
    lagged_sqrt_thrust,
    refined_thrust_scale,
    yaw_thrust_bound_n,
)
from companion.estimation.hover_calibration import (
    CalibrationResult,
    CalibrationSolution,
    EstimatorState,
    HoverCalibration,
    Mat3T,
)
from companion.estimation.moment_channels import MomentChannels, follow3
from companion.maths.rotations import Quat, Vec3

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
Thrust6 = tuple[str, float, float, float, float, float]  # (source, T, tau_x, tau_y, tau_z, Σ w)


@dataclass(slots=True)
class WrenchEstimate:
    t_s: float
    f_ext_frd: Vec3  # N, external force on the vehicle, FRD
    m_ext_frd: Vec3  # N m, external moment about the CoM, FRD
    f_raw_frd: Vec3  # unfiltered force (offsets subtracted)
    f_hp_frd: Vec3  # high-pass copy of f̂ (tau = cfg.highpass_tau_s), for the contact point
    m_hp_frd: Vec3
    thrust_n: float  # collective thrust used by the model
    source: str  # thrust source: "esc" | "command" | "none"
    valid: bool  # the force estimate was updated from a valid sample
    calibrated: bool  # hover offsets are applied
    moment_valid: bool = True  # False unless m̂ comes from the momentum observer with ESC torques (detection uses it only then)
    moment_source: str = "esc"  # "esc" (momentum observer) | "gyro" (no torque input: band-passed J dω/dt) | "none"
    thrust_sigma_n: float = 0.0  # command model: 1-sigma bound of its collective-thrust error from the mixer (see update); ESC: 0
    # N m, FRD: the moment filter's unfiltered input this sample (momentum observer: Δp/Δt - drive - offset;
    # gyro channel: its torque residual); None when the moment filter did not step
    m_raw_frd: Vec3 | None = None


def _allocate(rows: tuple[tuple[float, float, float, float], ...], w_rad_s: Sequence[float]) -> Thrust6 | None:
    """("esc", thrust, torque (FRD), Σ w) from rotor speeds through the allocation rows; None if not finite."""
    T = tx = ty = tz = wsum = 0.0
    for w, row in zip(w_rad_s, rows):
        w2 = w * w
        T += row[0] * w2
        tx += row[1] * w2
        ty += row[2] * w2
        tz += row[3] * w2
        wsum += w
    if T - T == 0.0 and tx - tx == 0.0 and ty - ty == 0.0 and tz - tz == 0.0:
        return "esc", T, tx, ty, tz, wsum
    return None


class WrenchEstimator:
    def __init__(self, vehicle: Vehicle, cfg: EstimatorConfig):
        self.vehicle = vehicle
        self.cfg = cfg
        self._m = float(vehicle.mass_kg)
        self._J = tuple(float(j) for j in vehicle.inertia_kgm2)
        # per rotor: (k_f, -y k_f, x k_f, s k_m k_f)  -> [T, tau_x, tau_y, tau_z] = Σ row * w^2
        self._rows = tuple(
            (float(r.k_f), -r.position_m[1] * r.k_f, r.position_m[0] * r.k_f, r.spin_sign * r.k_m * r.k_f)
            for r in vehicle.rotors
        )
        self._n_rotors = len(self._rows)
        self._kf_sum = sum(r[0] for r in self._rows)
        self._c_body = tuple(float(c) for c in vehicle.drag.body_quadratic_n_per_m2s2)
        self._k_rd = float(vehicle.drag.rotor_drag_n_per_m_s_per_rad_s)
        self._k_lin = tuple(float(c) for c in vehicle.drag.body_linear_n_per_m_s)
        self._k_ang = tuple(float(c) for c in vehicle.drag.angular_nm_per_rad_s)
        self._drag = bool(cfg.drag_compensation) and (self._k_rd > 0.0 or any(c > 0.0 for c in self._c_body)
                                                      or any(c > 0.0 for c in self._k_lin))
        self._tau_motor = float(vehicle.motor.time_constant_s)
        self._K_f = tuple(float(k) for k in cfg.k_force_1_s)
        self._K_m = tuple(float(k) for k in cfg.k_moment_1_s)
        self._max_gap = float(cfg.max_gap_s)
        self._tau_hp = float(cfg.highpass_tau_s)
        self._tau_hover = float(cfg.hover_thrust_tau_s)
        self._tau_gyro = float(cfg.gyro_torque_tau_s)
        self._weight = self._m * 9.80665
        # mean horizontal lever of the rotors (thrust difference per unit roll/pitch torque)
        self._lever = sum(math.hypot(r.position_m[0], r.position_m[1]) for r in vehicle.rotors) / max(1, len(vehicle.rotors))
        # the yaw bound of the command model's collective (command_thrust.yaw_thrust_bound_n): the rotors' mean drag-torque
        # ratio and the collective at every rotor's lowest / highest speed
        mot = vehicle.motor
        self._kappa = sum(float(r.k_m) for r in vehicle.rotors) / max(1, len(vehicle.rotors))
        self._t_min_all = self._kf_sum * float(mot.min_speed_rad_s) ** 2
        self._t_max_all = self._kf_sum * float(mot.max_speed_rad_s) ** 2
        self.calibration: CalibrationResult | None = None
        self._f_off: Vec3 = _ZERO3
        self._mom = MomentChannels(self._J, self._k_ang, self._max_gap)  # the moment block (offset: m_off)
        self._cmd_ratio = 1.0  # the command model's thrust scale s
        self._cal: HoverCalibration | None = None  # the running hover calibration
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the filter state (keeps the calibration offsets and the thrust scale)."""
        self._t_prev: float | None = None
        self._f = [0.0, 0.0, 0.0]
        self._f_lp = [0.0, 0.0, 0.0]
        self._mom.reset()
        self._s_cmd: float | None = None  # lagged sqrt(commanded thrust)
        self._dt_cache = -1.0
        self._alpha: tuple[float, ...] = ()
        self._last = WrenchEstimate(0.0, _ZERO3, _ZERO3, _ZERO3, _ZERO3, _ZERO3, 0.0, "none", False,
                                    self.calibration is not None and self.calibration.ok, False, "none")

    @property
    def thrust_scale(self) -> float:
        """The command model's thrust scale s (T = s T_lag)."""
        return self._cmd_ratio

    def hover_thrust_n(self) -> float:
        """The commanded thrust (N, what the controller asks for) that balances the weight: m g / s."""
        return self._weight / self._cmd_ratio

    def _alphas(self, dt: float) -> tuple[float, ...]:
        """The exact discretization factors ``1 - exp(-K Δt)`` for this Δt (cached: Δt rarely changes):
        force x y z, moment x y z, high-pass, motor lag, hover thrust, gyro torque."""
        if dt != self._dt_cache:
            e = math.exp
            kf, km = self._K_f, self._K_m
            self._alpha = (
                1.0 - e(-kf[0] * dt), 1.0 - e(-kf[1] * dt), 1.0 - e(-kf[2] * dt),
                1.0 - e(-km[0] * dt), 1.0 - e(-km[1] * dt), 1.0 - e(-km[2] * dt),
                1.0 - e(-dt / self._tau_hp), 1.0 - e(-dt / self._tau_motor),
                1.0 - e(-dt / self._tau_hover), 1.0 - e(-dt / self._tau_gyro),
            )
            self._dt_cache = dt
        return self._alpha

    def _hold(self, t_s: float, valid: bool, source: str) -> WrenchEstimate:
        last = self._last
        est = WrenchEstimate(t_s, last.f_ext_frd, last.m_ext_frd, last.f_raw_frd, last.f_hp_frd, last.m_hp_frd,
                             last.thrust_n, source, valid, last.calibrated, False if not valid else last.moment_valid,
                             last.moment_source, last.thrust_sigma_n)
        return est

    # ------------------------------------------------------------------ hot path

    def update(self, t_s: float, acc_frd: Vec3, gyro_frd: Vec3, q_ned_frd: Quat, v_ned: Vec3 | None,
               rotor_speed_rad_s: Sequence[float] | None, thrust_cmd_n: float | None, free_flight: bool = False,
               command_applied: bool = True) -> WrenchEstimate:
        """One IMU sample. ``rotor_speed_rad_s``: fresh rotor speeds, or None (no usable ESC data:
        the command model). ``free_flight``: no contact is going on (the caller's detector and mode
        say so): the command model's thrust scale is refined from this sample. ``command_applied``
        False: the FC is not flying the commands (PX4 before OFFBOARD): a command-model sample is
        neither refined from nor used by the calibration. Stages: validity and Δt, the thrust
        (:meth:`_thrust`), the force channel, the moment channel, the estimate, the calibration."""
        ax, ay, az = acc_frd
        gx, gy, gz = gyro_frd
        # x - x == 0 is False for NaN and inf
        if not (ax - ax == 0.0 and ay - ay == 0.0 and az - az == 0.0 and gx - gx == 0.0 and gy - gy == 0.0
                and gz - gz == 0.0 and t_s - t_s == 0.0):
            return self._hold(t_s, False, self._last.source)
        dt = self._step_dt(t_s)
        if dt is None:
            return self._last  # repeated / out-of-order sample: ignored
        a = self._alphas(dt) if dt > 0.0 else None

        # commanded thrust through the motor lag (always tracked, for fallback and calibration)
        T_cmd = None
        if thrust_cmd_n is not None and thrust_cmd_n - thrust_cmd_n == 0.0:
            s = self._s_cmd = lagged_sqrt_thrust(self._s_cmd, thrust_cmd_n, None if a is None else a[7])
            T_cmd = s * s
        thrust = self._thrust(rotor_speed_rad_s, T_cmd)
        if thrust is None:
            return self._hold(t_s, False, "none")
        source, T, tx, ty, tz, wsum = thrust

        fx, fy, fz = self._force_raw(ax, ay, az, T, wsum, q_ned_frd, v_ned)
        if source == "command":
            # hover-thrust refinement (free flight, commands flown, after a good calibration)
            if (free_flight and command_applied and a is not None and T > HOVER_REFINE_MIN_WEIGHT_SHARE * self._weight
                    and self.calibration is not None and self.calibration.ok):
                self._cmd_ratio = refined_thrust_scale(self._cmd_ratio, a[8], fz, T)
            r, mlp, mraw, m_in = self._mom.gyro(gx, gy, gz, a, dt)
            moment_valid = False
            sigma_T = self._mom.tau_xy_f / self._lever
            if self._kappa > 0.0:
                sigma_T += yaw_thrust_bound_n(T, self._mom.tau_z_f, self._kappa, self._t_min_all, self._t_max_all)
        else:
            r, mlp, mraw, m_in = self._mom.observer(gx, gy, gz, tx, ty, tz, a, dt)
            moment_valid = mraw is not None
            sigma_T = 0.0
        f, flp = self._filter_force(fx, fy, fz, a)
        est = WrenchEstimate(
            t_s, (f[0], f[1], f[2]), (r[0], r[1], r[2]), (fx, fy, fz),
            (f[0] - flp[0], f[1] - flp[1], f[2] - flp[2]), (r[0] - mlp[0], r[1] - mlp[1], r[2] - mlp[2]),
            T, source, a is not None, self.calibration is not None and self.calibration.ok,
            moment_valid, self._mom.source, sigma_T, m_in,
        )
        self._last = est
        if self._cal is not None and (command_applied or source == "esc"):
            self._cal.add(t_s, dt, source, fx, fy, fz, T, T_cmd, mraw, f, r)
        return est

    def _step_dt(self, t_s: float) -> float | None:
        """Δt since the previous sample (0 for the first), None for a repeated / older one (ignored)."""
        t_prev = self._t_prev
        if t_prev is not None:
            dt = t_s - t_prev
            if not dt > 0.0:
                return None
        else:
            dt = 0.0
        self._t_prev = t_s
        return dt

    def _thrust(self, rotor_speed_rad_s: Sequence[float] | None, T_cmd: float | None
                ) -> Thrust6 | None:
        """(source, T, τ_x, τ_y, τ_z, Σ w): the ESC allocation when the rotor speeds are usable, else
        the command model ``T = s T_lag`` (no torque), else None (no thrust information)."""
        if rotor_speed_rad_s is not None and len(rotor_speed_rad_s) == self._n_rotors:
            thrust = _allocate(self._rows, rotor_speed_rad_s)
            if thrust is not None:
                return thrust
        if T_cmd is None:
            return None
        T = T_cmd * self._cmd_ratio
        return "command", T, 0.0, 0.0, 0.0, equivalent_speed_sum(T, self._n_rotors, self._kf_sum)

    def _force_raw(self, ax: float, ay: float, az: float, T: float, wsum: float, q_ned_frd: Quat,
                   v_ned: Vec3 | None) -> Vec3:
        """``f_raw_b = m acc_b + T e3 - F_drag_b - f_offset`` (FRD, N)."""
        m = self._m
        fx = m * ax
        fy = m * ay
        fz = m * az + T
        if self._drag and v_ned is not None:
            qw, qx, qy, qz = q_ned_frd
            vx, vy, vz = v_ned
            if qw - qw == 0.0 and qx - qx == 0.0 and qy - qy == 0.0 and qz - qz == 0.0 and vx - vx == 0.0 and vy - vy == 0.0 and vz - vz == 0.0:
                # v_b = R^T v  (rotate by the conjugate quaternion)
                tx2 = 2.0 * (-qy * vz + qz * vy)
                ty2 = 2.0 * (-qz * vx + qx * vz)
                tz2 = 2.0 * (-qx * vy + qy * vx)
                bx = vx + qw * tx2 + (-qy * tz2 + qz * ty2)
                by = vy + qw * ty2 + (-qz * tx2 + qx * tz2)
                bz = vz + qw * tz2 + (-qx * ty2 + qy * tx2)
                krd = self._k_rd * wsum
                cb = self._c_body
                # f_raw -= F_drag, F_drag = (-krd bx - c|bx|bx, -krd by - c|by|by, -c|bz|bz)
                kl = self._k_lin
                fx += krd * bx + cb[0] * abs(bx) * bx + kl[0] * bx
                fy += krd * by + cb[1] * abs(by) * by + kl[1] * by
                fz += cb[2] * abs(bz) * bz + kl[2] * bz
        fo = self._f_off
        return fx - fo[0], fy - fo[1], fz - fo[2]

    def _filter_force(self, fx: float, fy: float, fz: float, a: tuple[float, ...] | None
                      ) -> tuple[list[float], list[float]]:
        """Step f̂ toward f_raw and its low-pass (the high-pass copy is their difference)."""
        f = self._f
        flp = self._f_lp
        if a is None:  # first sample: start the filter at the raw value
            f[0], f[1], f[2] = fx, fy, fz
            flp[0], flp[1], flp[2] = fx, fy, fz
        else:
            f[0] += a[0] * (fx - f[0])
            f[1] += a[1] * (fy - f[1])
            f[2] += a[2] * (fz - f[2])
            follow3(flp, a[6], f)
        return f, flp

    # ------------------------------------------------------------------ calibration

    def calibration_start(self, t_s: float) -> None:
        """Start accumulating hover statistics; every following update() contributes."""
        self._cal = HoverCalibration(t_s, self.cfg.calibration_settle_s)

    def calibration_has_samples(self) -> bool:
        """The running calibration window has ``min_calibration_samples`` of one source (False if none runs)."""
        return self._cal is not None and self._cal.has_samples(self.cfg.min_calibration_samples)

    def calibration_finish(self, t_s: float) -> CalibrationResult:
        """Compute and (if ok) apply the hover offsets. Needs a previous calibration_start()."""
        cal = self._cal
        if cal is None:
            raise RuntimeError("calibration_finish() without calibration_start()")
        self._cal = None
        st = EstimatorState(self._f_off, self._mom.m_off, self._cmd_ratio, self._K_f, self._K_m, self._weight)
        sol = cal.solve(t_s, self.cfg.min_calibration_samples, st)
        if not isinstance(sol, CalibrationSolution):
            return sol  # nothing applied; self.calibration unchanged
        res = sol.result
        # apply: offsets / scale from now on, shift the filter states (no transient)
        self._cmd_ratio = sol.thrust_scale
        self._f_off, self._mom.m_off = res.force_offset_frd, res.moment_offset_frd
        shift = sol.force_shift_frd
        for i in range(3):
            self._f[i] -= shift[i]
            self._f_lp[i] -= shift[i]
        self._mom.shift(sol.moment_shift_frd)
        self.calibration = res
        return res

    @property
    def calibrating(self) -> bool:
        return self._cal is not None

    def release_horizontal_offset(self) -> Vec3:
        """Stop subtracting the horizontal force offset (FRD x, y) and return it: the world-frame disturbance
        (:mod:`companion.estimation.disturbance`) takes it over. The filter states are shifted by it, so
        the estimate is continuous (it now contains the offset)."""
        ox, oy, oz = self._f_off
        self._f_off = (0.0, 0.0, oz)
        for i, o in ((0, ox), (1, oy)):
            self._f[i] += o
            self._f_lp[i] += o
        return (ox, oy, 0.0)


__all__ = ["CalibrationResult", "Mat3T", "WrenchEstimate", "WrenchEstimator"]
