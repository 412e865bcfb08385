"""Hybrid external-wrench estimator (DESIGN.md 4, thesis 2.1): IMU + rotor speeds only.

Model (world NED, body FRD, thrust along ``-z_b``)::

    m dv/dt = m g e3 - T R e3 + R F_drag_b + F_ext_w        acc_b = R^T (dv/dt - g e3)
    J dω/dt = -ω × Jω + τ + M_ext

**Force block** (acceleration based). ``f_raw_b = m acc_b + T e3 - F_drag_b - f_offset`` and
the first-order filter ``df̂/dt = K_f (f_raw - f̂)`` discretized exactly for a sample held over
the actual Δt: ``f̂ += (1 - exp(-K_f Δt)) (f_raw - f̂)``. Drag (``vehicle.drag``, as in the
simulator): rotor drag ``F_xy = -k_rd Σw_i v_xy_b`` and body drag ``-c_i |v_i| v_i`` per FRD axis
with ``v_b = R^T v_ned`` (the companion does not know the wind: ``v_rel = v``).

**Moment block** (momentum observer, thesis (2.31)). ``r_k = K_m [p_k - p_0 - Σ (τ - ω×Jω + r) Δt]``
with ``p = Jω``. Subtracting consecutive steps gives the identical incremental form
``r_k = r_{k-1} + K_m Δt (Δp/Δt - (τ - ω×Jω) - r_{k-1})``, which is what is implemented (no
ever-growing ``p_0`` / sum), with ``K_m Δt`` replaced by the exact ``1 - exp(-K_m Δt)``. ``Δp``
is a difference of momenta over one step, i.e. the integral of ``dp/dt``: the gyro is never
differentiated and divided by a step of its own. ``τ`` and ``ω×Jω`` are averaged over the step
(trapezoid). ``ṙ = K_m (M_ext - r)``, so ``m̂ = r``.

**Timing.** The actual Δt between IMU samples is used. Δt <= 0 (repeated / reordered sample):
ignored, the previous estimate is returned. Δt > ``max_gap_s``: the observer restarts its
integration from the current momentum (``p_0 := p_k``; ``r`` is held), the force filter takes
the long step (exact discretization is valid for any Δt). NaN / inf in acc or gyro: the sample
is skipped, the last estimate is returned with ``valid=False``.

**Without ESC telemetry** (``rotor_speed_rad_s=None``: absent, slow or stale; the caller,
:class:`companion.estimation.esc_monitor.EscMonitor`, decides from what arrives) ``source="command"``:

* *Force.* The collective thrust is the last command through a first-order motor model times a
  thrust scale ``s``: ``T = s T_lag``. The motor lag acts on rotor *speed* (time constant
  ``vehicle.motor.time_constant_s``), so the model filters the "equivalent speed"
  ``sqrt(T_cmd)`` with that time constant and uses its square: exact for equal rotors, and its
  small-signal thrust time constant at hover equals the motor constant. The scale is unknown on
  a real vehicle (battery sag, props, the FC's thrust curve), so it is *estimated*: the hover
  calibration sets it so the window's mean vertical force is zero (the "hover thrust": the
  command that balances the weight, ``m g / s``, the quantity PX4's
  ``src/modules/mc_hover_thrust_estimator`` estimates from the vertical acceleration), and in free
  flight (``free_flight=True``: the caller knows no contact is going on) it keeps being refined
  from the force block's own vertical residual: with no external force ``f_raw_z = T - T_true``,
  so ``s <- s (1 - a_h f_raw_z / T)`` with ``a_h = 1 - exp(-Δt / hover_thrust_tau_s)``, a slow
  integrator (seconds, far slower than an impact), frozen in contact and below 30 % of the
  weight. The horizontal offsets (accelerometer bias) come from the calibration as with ESC.
* *Moment.* Without rotor speeds the control torque ``τ`` is unknown and the momentum observer
  has no input. The channel becomes a gyro channel: ``u = Δp/Δt + ω×Jω`` (= ``τ + M_ext``) with
  ``τ`` taken as slowly varying, ``τ̂ <- LP(u, gyro_torque_tau_s)``, and ``m̂`` filtered toward
  ``u - τ̂`` with the observer gains: an impact's moment shows at once (the FC's rate loop and
  motors need tens of ms to answer), a manoeuvre's torque too (it is not slow), so this estimate
  is *not* used for detection (``moment_valid=False``; the detector runs on the force channel
  alone) but it feeds the contact point and the impact refinement's angular impulse (both
  degrade gracefully: the first samples of an impact are dominated by the impact's moment).
  ``moment_source`` says which moment estimate is given ("esc", "gyro", "none"). When ESC data
  return the observer restarts from the current momentum.
* *The command model's blind spot: the mixer.* The FC's mixer gives roll/pitch torque priority
  over collective thrust (PX4's ``ControlAllocationSequentialDesaturation`` / airmode: the
  collective is shifted until the torque fits the rotors' range), so during a hard roll/pitch
  manoeuvre the true collective thrust leaves the command by up to the thrust difference the
  torque needs: measured in the aggressive free flight, a 0.26 -> -0.15 pitch-quaternion step at
  low thrust gave 12 N more thrust than commanded for ~60 ms. ESC data see it; the command model
  cannot. So the estimate carries ``thrust_sigma_n = |τ_xy| / L``: the roll/pitch torque (the gyro
  channel's ``u_xy``, which in free flight *is* the control torque), through the same first-order
  filter as the force, over the rotors' mean horizontal lever ``L`` (the thrust difference that
  torque needs: the scale of the collective shift a saturated mixer makes). The detector adds it
  to the body-z variance of the force channel (:mod:`companion.contact.detector`), so the thrust-axis
  sensitivity drops only while the FC is torquing hard; the body-x/y force (independent of the
  thrust model) keeps full sensitivity.

``valid`` then refers to the force estimate. No thrust at all (no ESC, no command):
``valid=False``, ``source="none"``.

**Hover calibration.** ``calibration_start(t)``; every following valid ``update`` accumulates
statistics, separately per thrust source; ``calibration_finish(t)`` uses the ESC samples when
they are at least 90 % of the window and enough, else the command samples. It computes the
mean force / moment offsets (accelerometer bias, thrust model and CoG errors), the hover
covariance of f̂ and m̂ of *that* source (after a settle time; so the detector's thresholds come
from the noise of the channel actually used), the thrust ratio, the command-thrust ratio (ESC),
or the thrust scale / hover thrust (command: the vertical offset goes into the scale, not into
an offset), applies them from then on and shifts the filter states so there is no transient.
Too few samples: ``ok=False`` and nothing is applied (no exception in the control loop).

Hot path: plain floats only, allocation rows precomputed as tuples, exp() factors cached per Δt.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.config import EstimatorConfig, Vehicle
from companion.maths.rotations import Quat, Vec3

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
Mat3T = tuple[Vec3, Vec3, Vec3]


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


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    ok: bool
    message: str
    n_samples: int  # valid samples of the calibration's thrust source used for the offsets
    n_cov_samples: int  # samples used for the covariance (after the settle time)
    t_start_s: float
    t_end_s: float
    sample_rate_hz: float  # measured mean IMU rate during the window
    force_offset_frd: Vec3  # subtracted from f_raw from now on (total, not incremental)
    moment_offset_frd: Vec3
    force_mean_frd: Vec3  # expected mean of f̂ with the new offsets (~0)
    moment_mean_frd: Vec3
    force_cov: Mat3T  # hover covariance of f̂, N^2
    moment_cov: Mat3T  # hover covariance of m̂, (N m)^2
    thrust_ratio: float | None  # thrust needed to hover / modelled thrust (k_f check; includes acc z bias); None if failed
    thrust_cmd_ratio: float | None  # ESC: modelled ESC thrust / lagged command thrust; command: the thrust scale s (None: no commands seen)
    k_force_1_s: Vec3
    k_moment_1_s: Vec3
    thrust_source: str = "esc"  # "esc" | "command": the source the offsets and covariances are from
    hover_thrust_n: float | None = None  # the command (N, before the scale) that balances the weight
    n_samples_esc: int = 0  # valid samples per source in the window (the choice is made from these)
    n_samples_command: int = 0

    @property
    def samples(self) -> int:
        """Alias of n_samples."""
        return self.n_samples


def _cov(n: int, s: list[float], ss: list[float]) -> Mat3T:
    """Covariance from sums (s: 3 sums, ss: xx yy zz xy xz yz); shifted data, so no cancellation trouble."""
    if n < 2:
        return ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    k = 1.0 / n
    c = n / (n - 1.0)
    mx, my, mz = s[0] * k, s[1] * k, s[2] * k
    xx = (ss[0] * k - mx * mx) * c
    yy = (ss[1] * k - my * my) * c
    zz = (ss[2] * k - mz * mz) * c
    xy = (ss[3] * k - mx * my) * c
    xz = (ss[4] * k - mx * mz) * c
    yz = (ss[5] * k - my * mz) * c
    return ((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))


class _CalStats:
    """Hover-calibration sums of one thrust source."""

    __slots__ = ("n", "dt", "f", "T", "m", "mdt", "cmd", "nc", "fref", "mref", "ncov", "fs", "fss", "ms", "mss")

    def __init__(self) -> None:
        self.n = 0
        self.dt = 0.0
        self.f = [0.0, 0.0, 0.0]  # Σ f_raw (current offsets subtracted)
        self.T = 0.0
        self.m = [0.0, 0.0, 0.0]  # Σ raw moment (offset not subtracted) * dt
        self.mdt = 0.0
        self.cmd = [0.0, 0.0]  # Σ T, Σ T_lag (samples with a command)
        self.nc = 0
        self.fref: Vec3 | None = None
        self.mref: Vec3 = _ZERO3
        self.ncov = 0
        self.fs = [0.0] * 3
        self.fss = [0.0] * 6
        self.ms = [0.0] * 3
        self.mss = [0.0] * 6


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
        self.calibration: CalibrationResult | None = None
        self._f_off: Vec3 = _ZERO3
        self._m_off: Vec3 = _ZERO3
        self._cmd_ratio = 1.0  # the command model's thrust scale s
        self._cal_active = False
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the filter state (keeps the calibration offsets and the thrust scale)."""
        self._t_prev: float | None = None
        self._f = [0.0, 0.0, 0.0]
        self._r = [0.0, 0.0, 0.0]
        self._f_lp = [0.0, 0.0, 0.0]
        self._m_lp = [0.0, 0.0, 0.0]
        self._p_prev: Vec3 | None = None  # None: the moment observer (re)starts at the next ESC sample
        self._drive_prev: Vec3 = _ZERO3  # τ - ω×Jω of the previous sample
        self._g_prev: Vec3 | None = None  # gyro channel: previous momentum (None: restart)
        self._gyro_prev: Vec3 = _ZERO3  # gyro channel: previous -ω×Jω
        self._tau_slow = [0.0, 0.0, 0.0]  # gyro channel: the slowly varying (control) torque estimate
        # the gyro channel's own states (the observer's r / m_lp are kept through an ESC dropout:
        # when ESC data return the observer goes on from its last estimate, not from the gyro's)
        self._rg = [0.0, 0.0, 0.0]
        self._mg_lp = [0.0, 0.0, 0.0]
        self._tau_start = True
        self._tau_xy_f = 0.0  # filtered |u_xy| of the gyro channel (roll/pitch torque), N m
        self._moment_src = "none"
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

    def update(  # noqa: C901 (over the complexity target of 15: to split, issue 13)
        self,
        t_s: float,
        acc_frd: Vec3,
        gyro_frd: Vec3,
        q_ned_frd: Quat,
        v_ned: Vec3 | None,
        rotor_speed_rad_s: Sequence[float] | None,
        thrust_cmd_n: float | None,
        free_flight: bool = False,
        command_applied: bool = True,
    ) -> WrenchEstimate:
        """One IMU sample. ``rotor_speed_rad_s``: fresh rotor speeds, or None (no usable ESC data:
        the command model). ``free_flight``: no contact is going on (the caller's detector and mode
        say so): the command model's thrust scale is refined from this sample. ``command_applied``
        False: the FC is not flying the commands (PX4 before OFFBOARD): a command-model sample is
        neither refined from nor used by the calibration."""
        ax, ay, az = acc_frd
        gx, gy, gz = gyro_frd
        # x - x == 0 is False for NaN and inf
        if not (ax - ax == 0.0 and ay - ay == 0.0 and az - az == 0.0 and gx - gx == 0.0 and gy - gy == 0.0
                and gz - gz == 0.0 and t_s - t_s == 0.0):
            return self._hold(t_s, False, self._last.source)
        t_prev = self._t_prev
        if t_prev is not None:
            dt = t_s - t_prev
            if not dt > 0.0:
                return self._last  # repeated / out-of-order sample: ignored
        else:
            dt = 0.0
        self._t_prev = t_s
        a = self._alphas(dt) if dt > 0.0 else None

        # ---- commanded thrust through the motor lag (always tracked, for fallback and calibration)
        T_cmd = None
        if thrust_cmd_n is not None and thrust_cmd_n - thrust_cmd_n == 0.0:
            s_target = math.sqrt(thrust_cmd_n) if thrust_cmd_n > 0.0 else 0.0
            s = self._s_cmd
            if s is None or a is None:
                s = s_target
            else:
                s += (s_target - s) * a[7]
            self._s_cmd = s
            T_cmd = s * s

        # ---- thrust, torque from rotor speeds (allocation rows)
        source = "none"
        if rotor_speed_rad_s is not None and len(rotor_speed_rad_s) == self._n_rotors:
            T = tx = ty = tz = wsum = 0.0
            for w, row in zip(rotor_speed_rad_s, self._rows):
                w2 = w * w
                T += row[0] * w2
                tx += row[1] * w2
                ty += row[2] * w2
                tz += row[3] * w2
                wsum += w
            if T - T == 0.0 and tx - tx == 0.0 and ty - ty == 0.0 and tz - tz == 0.0:
                source = "esc"
        if source != "esc":
            if T_cmd is None:
                return self._hold(t_s, False, "none")
            source = "command"
            T = T_cmd * self._cmd_ratio
            wsum = self._n_rotors * math.sqrt(T / self._kf_sum) if T > 0.0 else 0.0

        # ---- force block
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
        fx -= fo[0]
        fy -= fo[1]
        fz -= fo[2]
        # ---- hover-thrust refinement (command model, free flight, after a good calibration):
        # f_raw_z = T - T_true without external force, so s <- s (1 - a_h f_raw_z / T)
        if not command_applied and source == "command":
            free_flight = False
        if (source == "command" and free_flight and a is not None and T > 0.3 * self._weight
                and self.calibration is not None and self.calibration.ok):
            self._cmd_ratio *= 1.0 - a[8] * fz / T
        f = self._f
        flp = self._f_lp
        if a is None:  # first sample: start the filter at the raw value
            f[0], f[1], f[2] = fx, fy, fz
            flp[0], flp[1], flp[2] = fx, fy, fz
        else:
            f[0] += a[0] * (fx - f[0])
            f[1] += a[1] * (fy - f[1])
            f[2] += a[2] * (fz - f[2])
            ah = a[6]
            flp[0] += ah * (f[0] - flp[0])
            flp[1] += ah * (f[1] - flp[1])
            flp[2] += ah * (f[2] - flp[2])

        # ---- moment block
        r = self._r
        mlp = self._m_lp
        J = self._J
        px, py, pz = J[0] * gx, J[1] * gy, J[2] * gz
        # -ω × Jω
        cx = -(gy * pz - gz * py)
        cy = -(gz * px - gx * pz)
        cz = -(gx * py - gy * px)
        mraw = None
        m_in = None  # the moment filter's input (logged as m_raw_frd)
        if source == "esc":  # momentum observer
            if self._moment_src != "esc":
                self._p_prev = None  # (re)start from the current momentum
            self._moment_src = "esc"
            self._g_prev = None
            dx, dy, dz = tx + cx, ty + cy, tz + cz  # drive = τ - ω × Jω
            ka = self._k_ang
            dx, dy, dz = dx - ka[0] * gx, dy - ka[1] * gy, dz - ka[2] * gz  # modelled rotational damping
            pp = self._p_prev
            if pp is not None and a is not None and dt <= self._max_gap:
                dp = self._drive_prev
                inv = 1.0 / dt
                mo = self._m_off
                # Δp/Δt - mean drive over the step - offset: the quantity r is filtered towards
                ux = (px - pp[0]) * inv - 0.5 * (dx + dp[0])
                uy = (py - pp[1]) * inv - 0.5 * (dy + dp[1])
                uz = (pz - pp[2]) * inv - 0.5 * (dz + dp[2])
                mraw = (ux, uy, uz)
                m_in = (ux - mo[0], uy - mo[1], uz - mo[2])
                r[0] += a[3] * (ux - mo[0] - r[0])
                r[1] += a[4] * (uy - mo[1] - r[1])
                r[2] += a[5] * (uz - mo[2] - r[2])
                ah = a[6]
                mlp[0] += ah * (r[0] - mlp[0])
                mlp[1] += ah * (r[1] - mlp[1])
                mlp[2] += ah * (r[2] - mlp[2])
            # else: (re)start the integration from the current momentum, r held
            self._p_prev = (px, py, pz)
            self._drive_prev = (dx, dy, dz)
            moment_valid = mraw is not None
        else:  # gyro channel: u = Δp/Δt + ω×Jω = τ + M_ext, τ slowly varying
            if self._moment_src != "gyro":
                self._g_prev = None
            self._moment_src = "gyro"
            self._p_prev = None  # the observer restarts when torque information returns
            gp = self._g_prev
            r = self._rg
            mlp = self._mg_lp
            if gp is not None and a is not None and dt <= self._max_gap:
                inv = 1.0 / dt
                cp = self._gyro_prev
                ux = (px - gp[0]) * inv - 0.5 * (cx + cp[0])
                uy = (py - gp[1]) * inv - 0.5 * (cy + cp[1])
                uz = (pz - gp[2]) * inv - 0.5 * (cz + cp[2])
                ts = self._tau_slow
                if self._tau_start:  # first torque sample: it is the slow part (no moment at the start)
                    ts[0], ts[1], ts[2] = ux, uy, uz
                    self._tau_start = False
                mraw = m_in = (ux - ts[0], uy - ts[1], uz - ts[2])
                r[0] += a[3] * (mraw[0] - r[0])
                r[1] += a[4] * (mraw[1] - r[1])
                r[2] += a[5] * (mraw[2] - r[2])
                self._tau_xy_f += a[2] * (math.sqrt(ux * ux + uy * uy) - self._tau_xy_f)
                ag = a[9]
                ts[0] += ag * (ux - ts[0])
                ts[1] += ag * (uy - ts[1])
                ts[2] += ag * (uz - ts[2])
                ah = a[6]
                mlp[0] += ah * (r[0] - mlp[0])
                mlp[1] += ah * (r[1] - mlp[1])
                mlp[2] += ah * (r[2] - mlp[2])
            elif gp is None:  # (re)start: no moment, the next torque sample is the slow part
                r[0] = r[1] = r[2] = 0.0
                mlp[0] = mlp[1] = mlp[2] = 0.0
                self._tau_start = True
            self._g_prev = (px, py, pz)
            self._gyro_prev = (cx, cy, cz)
            moment_valid = False
        sigma_T = self._tau_xy_f / self._lever if source == "command" else 0.0

        est = WrenchEstimate(
            t_s,
            (f[0], f[1], f[2]),
            (r[0], r[1], r[2]),
            (fx, fy, fz),
            (f[0] - flp[0], f[1] - flp[1], f[2] - flp[2]),
            (r[0] - mlp[0], r[1] - mlp[1], r[2] - mlp[2]),
            T,
            source,
            a is not None,
            self.calibration is not None and self.calibration.ok,
            moment_valid,
            self._moment_src,
            sigma_T,
            m_in,
        )
        self._last = est
        if self._cal_active and (command_applied or source == "esc"):
            self._cal_accumulate(t_s, dt, source, fx, fy, fz, T, T_cmd, mraw, f, r)
        return est

    # ------------------------------------------------------------------ calibration

    def calibration_start(self, t_s: float) -> None:
        """Start accumulating hover statistics; every following update() contributes."""
        self._cal_active = True
        self._cal_t0 = float(t_s)
        self._cal_src = {"esc": _CalStats(), "command": _CalStats()}

    def _cal_accumulate(self, t_s, dt, source, fx, fy, fz, T, T_cmd, mraw, f, r) -> None:
        if dt <= 0.0 or source not in ("esc", "command"):
            return
        c = self._cal_src[source]
        c.n += 1
        c.dt += dt
        cf = c.f
        cf[0] += fx
        cf[1] += fy
        cf[2] += fz
        c.T += T
        if T_cmd is not None:
            c.cmd[0] += T
            c.cmd[1] += T_cmd
            c.nc += 1
        if mraw is not None:
            cm = c.m
            cm[0] += mraw[0] * dt
            cm[1] += mraw[1] * dt
            cm[2] += mraw[2] * dt
            c.mdt += dt
        if t_s - self._cal_t0 < self.cfg.calibration_settle_s or mraw is None:
            return
        if c.fref is None:  # shift for numerically safe sums
            c.fref = (f[0], f[1], f[2])
            c.mref = (r[0], r[1], r[2])
            c.ncov = 0
        c.ncov += 1
        for x, ref, s, ss in ((f, c.fref, c.fs, c.fss), (r, c.mref, c.ms, c.mss)):
            a0, a1, a2 = x[0] - ref[0], x[1] - ref[1], x[2] - ref[2]
            s[0] += a0
            s[1] += a1
            s[2] += a2
            ss[0] += a0 * a0
            ss[1] += a1 * a1
            ss[2] += a2 * a2
            ss[3] += a0 * a1
            ss[4] += a0 * a2
            ss[5] += a1 * a2

    def calibration_finish(self, t_s: float) -> CalibrationResult:
        """Compute and (if ok) apply the hover offsets. Needs a previous calibration_start()."""
        if not self._cal_active:
            raise RuntimeError("calibration_finish() without calibration_start()")
        self._cal_active = False
        ce, cc = self._cal_src["esc"], self._cal_src["command"]
        need = self.cfg.min_calibration_samples
        # ESC when it covered (nearly) the whole window; else the command model (absent, slow or
        # intermittent ESC data): the offsets and the noise must be those of the channel flown with
        src = "esc" if ce.n >= need and ce.n >= 0.9 * (ce.n + cc.n) else "command"
        c = ce if src == "esc" else cc
        n = c.n
        ncov = c.ncov if c.fref is not None else 0
        rate = (ce.n + cc.n) / (ce.dt + cc.dt) if ce.dt + cc.dt > 0.0 else 0.0
        zero33 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        if n < need or ncov < max(10, need // 4) or c.mdt <= 0.0 or (src == "command" and not c.T > 0.0):
            res = CalibrationResult(
                False, f"too few samples: {ce.n} valid ESC samples, {cc.n} command samples "
                f"({ncov} {src} samples after settling), need {need}",
                n, ncov, self._cal_t0, float(t_s), rate, self._f_off, self._m_off, _ZERO3, _ZERO3, zero33, zero33,
                None, None, self._K_f, self._K_m, src, None, ce.n, cc.n,
            )
            return res  # nothing applied; self.calibration unchanged
        k = 1.0 / n
        old_f, old_m = self._f_off, self._m_off
        f_mean_raw = (c.f[0] * k, c.f[1] * k, c.f[2] * k)  # with the old offsets
        T_mean = c.T * k
        # thrust needed to hover / modelled: f_raw_z = (m a_z - drag) + T, needed = T - f_raw_z
        thrust_ratio = (T_mean - (f_mean_raw[2] + old_f[2])) / T_mean if T_mean > 0.0 else None
        km = 1.0 / c.mdt
        if src == "esc":
            new_f = (old_f[0] + f_mean_raw[0], old_f[1] + f_mean_raw[1], old_f[2] + f_mean_raw[2])
            new_m = (c.m[0] * km, c.m[1] * km, c.m[2] * km)  # raw, no offset
            dm = (new_m[0] - old_m[0], new_m[1] - old_m[1], new_m[2] - old_m[2])
            cmd_ratio = c.cmd[0] / c.cmd[1] if c.nc > 0 and c.cmd[1] > 0.0 else None
            shift = f_mean_raw
        else:
            # horizontal: offsets (accelerometer bias); vertical: the thrust scale, so the
            # vertical mean force is zero (T_true = T - f_raw_z) and follows thrust changes
            new_f = (old_f[0] + f_mean_raw[0], old_f[1] + f_mean_raw[1], old_f[2])
            new_m = old_m  # the gyro channel removes its own slow part: no offset
            dm = _ZERO3
            cmd_ratio = self._cmd_ratio * (T_mean - f_mean_raw[2]) / T_mean
            shift = f_mean_raw
        fcov = _cov(ncov, c.fs, c.fss)
        mcov = _cov(ncov, c.ms, c.mss)
        kc = 1.0 / ncov
        fm = tuple(c.fref[i] + c.fs[i] * kc - f_mean_raw[i] for i in range(3))
        mm = tuple(c.mref[i] + c.ms[i] * kc - dm[i] for i in range(3))
        if src == "command":
            self._cmd_ratio = cmd_ratio
        elif cmd_ratio is not None and cmd_ratio > 0.0:
            self._cmd_ratio = cmd_ratio
        res = CalibrationResult(
            True, "ok", n, ncov, self._cal_t0, float(t_s), rate, new_f, new_m, fm, mm, fcov, mcov,
            thrust_ratio, cmd_ratio, self._K_f, self._K_m, src, self.hover_thrust_n(), ce.n, cc.n,
        )
        # apply: offsets / scale from now on, shift the filter states (no transient)
        self._f_off, self._m_off = new_f, new_m
        for i in range(3):
            self._f[i] -= shift[i]
            self._f_lp[i] -= shift[i]
            self._r[i] -= dm[i]
            self._m_lp[i] -= dm[i]
        self.calibration = res
        return res

    @property
    def calibrating(self) -> bool:
        return self._cal_active


__all__ = ["CalibrationResult", "WrenchEstimate", "WrenchEstimator"]
