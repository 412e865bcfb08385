"""Hover calibration of the wrench estimator (:mod:`companion.estimation.wrench`): statistics and solution.

**Hover calibration.** ``calibration_start(t)``; every following valid ``update`` accumulates
statistics, separately per thrust source; ``calibration_finish(t)`` uses the ESC samples when
they are at least 90 % of the window and enough, else the command samples. It computes the
mean force / moment offsets (accelerometer bias, thrust model and CoG errors), the hover
covariance of f̂ and m̂ of *that* source (after a settle time; so the detector's thresholds come
from the noise of the channel actually used), the thrust ratio, the command-thrust ratio (ESC),
or the thrust scale / hover thrust (command: the vertical offset goes into the scale, not into
an offset), applies them from then on and shifts the filter states so there is no transient.
Too few samples: ``ok=False`` and nothing is applied (no exception in the control loop).

The estimator applies the :class:`CalibrationSolution` (offsets, thrust scale, filter shifts).
Pure: plain floats, no clock; the covariance sums are shifted by the first settled sample.
"""

from __future__ import annotations

from dataclasses import dataclass

from companion.maths.rotations import Vec3

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
Mat3T = tuple[Vec3, Vec3, Vec3]
_ZERO33: Mat3T = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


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


def covariance_from_sums(n: int, s: list[float], ss: list[float]) -> Mat3T:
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


def _add_shifted(x: list[float], ref: Vec3, s: list[float], ss: list[float]) -> None:
    """Add ``x - ref`` to the first (s) and second (ss: xx yy zz xy xz yz) moment sums."""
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


class CalStats:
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

    def add(self, dt: float, fx: float, fy: float, fz: float, T: float, T_cmd: float | None,
            mraw: Vec3 | None) -> None:
        """Sums for the offsets: raw force, thrust, lagged command thrust, raw moment × dt."""
        self.n += 1
        self.dt += dt
        cf = self.f
        cf[0] += fx
        cf[1] += fy
        cf[2] += fz
        self.T += T
        if T_cmd is not None:
            self.cmd[0] += T
            self.cmd[1] += T_cmd
            self.nc += 1
        if mraw is not None:
            cm = self.m
            cm[0] += mraw[0] * dt
            cm[1] += mraw[1] * dt
            cm[2] += mraw[2] * dt
            self.mdt += dt

    def add_covariance(self, f: list[float], r: list[float]) -> None:
        """Sums for the hover covariance of the filtered force f̂ and moment m̂ (after the settle time)."""
        if self.fref is None:  # shift for numerically safe sums
            self.fref = (f[0], f[1], f[2])
            self.mref = (r[0], r[1], r[2])
            self.ncov = 0
        self.ncov += 1
        _add_shifted(f, self.fref, self.fs, self.fss)
        _add_shifted(r, self.mref, self.ms, self.mss)


@dataclass(frozen=True, slots=True)
class CalibrationSolution:
    """What the estimator applies after a good calibration."""

    result: CalibrationResult
    force_shift_frd: Vec3  # subtracted from the force filter states (f̂ and its low-pass)
    moment_shift_frd: Vec3  # subtracted from the moment filter states
    thrust_scale: float  # the command model's new thrust scale s


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """The estimator's settings and state a calibration starts from."""

    f_off: Vec3
    m_off: Vec3
    thrust_scale: float
    k_force_1_s: Vec3
    k_moment_1_s: Vec3
    weight_n: float


class HoverCalibration:
    """One hover-calibration window: per-source sums (:class:`CalStats`) and their solution."""

    __slots__ = ("t0_s", "settle_s", "esc", "command")

    def __init__(self, t0_s: float, settle_s: float) -> None:
        self.t0_s = float(t0_s)
        self.settle_s = settle_s
        self.esc = CalStats()
        self.command = CalStats()

    def add(self, t_s: float, dt: float, source: str, fx: float, fy: float, fz: float, T: float,
            T_cmd: float | None, mraw: Vec3 | None, f: list[float], r: list[float]) -> None:
        """One estimator sample of ``source``; ignored unless dt > 0 and the source has thrust."""
        if dt <= 0.0 or source not in ("esc", "command"):
            return
        c = self.esc if source == "esc" else self.command
        c.add(dt, fx, fy, fz, T, T_cmd, mraw)
        if t_s - self.t0_s < self.settle_s or mraw is None:
            return
        c.add_covariance(f, r)

    def has_samples(self, need: int) -> bool:
        """Enough samples of one source for a solution (:meth:`solve`'s count test), to end the window."""
        return any(c.n >= need and c.ncov >= max(10, need // 4) for c in (self.esc, self.command))

    def solve(self, t_s: float, need: int, st: EstimatorState) -> CalibrationResult | CalibrationSolution:
        """The failed result (too few samples: nothing to apply), or the solution to apply."""
        ce, cc = self.esc, self.command
        # ESC when it covered (nearly) the whole window; else the command model (absent, slow or
        # intermittent ESC data): the offsets and the noise must be those of the channel flown with
        src = "esc" if ce.n >= need and ce.n >= 0.9 * (ce.n + cc.n) else "command"
        c = ce if src == "esc" else cc
        n = c.n
        ncov = c.ncov if c.fref is not None else 0
        rate = (ce.n + cc.n) / (ce.dt + cc.dt) if ce.dt + cc.dt > 0.0 else 0.0
        if n < need or ncov < max(10, need // 4) or c.mdt <= 0.0 or (src == "command" and not c.T > 0.0):
            return CalibrationResult(
                False, f"too few samples: {ce.n} valid ESC samples, {cc.n} command samples "
                f"({ncov} {src} samples after settling), need {need}",
                n, ncov, self.t0_s, float(t_s), rate, st.f_off, st.m_off, _ZERO3, _ZERO3, _ZERO33, _ZERO33,
                None, None, st.k_force_1_s, st.k_moment_1_s, src, None, ce.n, cc.n,
            )
        return self._solution(t_s, src, c, ncov, rate, st)

    def _solution(self, t_s: float, src: str, c: CalStats, ncov: int, rate: float,
                  st: EstimatorState) -> CalibrationSolution:
        n = c.n
        k = 1.0 / n
        old_f, old_m = st.f_off, st.m_off
        f_mean_raw = (c.f[0] * k, c.f[1] * k, c.f[2] * k)  # with the old offsets
        T_mean = c.T * k
        # thrust needed to hover / modelled: f_raw_z = (m a_z - drag) + T, needed = T - f_raw_z
        thrust_ratio = (T_mean - (f_mean_raw[2] + old_f[2])) / T_mean if T_mean > 0.0 else None
        km = 1.0 / c.mdt
        scale = st.thrust_scale
        if src == "esc":
            new_f = (old_f[0] + f_mean_raw[0], old_f[1] + f_mean_raw[1], old_f[2] + f_mean_raw[2])
            new_m = (c.m[0] * km, c.m[1] * km, c.m[2] * km)  # raw, no offset
            dm = (new_m[0] - old_m[0], new_m[1] - old_m[1], new_m[2] - old_m[2])
            cmd_ratio = c.cmd[0] / c.cmd[1] if c.nc > 0 and c.cmd[1] > 0.0 else None
            if cmd_ratio is not None and cmd_ratio > 0.0:
                scale = cmd_ratio
        else:
            # horizontal: offsets (accelerometer bias); vertical: the thrust scale, so the
            # vertical mean force is zero (T_true = T - f_raw_z) and follows thrust changes
            new_f = (old_f[0] + f_mean_raw[0], old_f[1] + f_mean_raw[1], old_f[2])
            new_m = old_m  # the gyro channel removes its own slow part: no offset
            dm = _ZERO3
            cmd_ratio = scale * (T_mean - f_mean_raw[2]) / T_mean
            scale = cmd_ratio
        fcov = covariance_from_sums(ncov, c.fs, c.fss)
        mcov = covariance_from_sums(ncov, c.ms, c.mss)
        kc = 1.0 / ncov
        fm = tuple(c.fref[i] + c.fs[i] * kc - f_mean_raw[i] for i in range(3))
        mm = tuple(c.mref[i] + c.ms[i] * kc - dm[i] for i in range(3))
        res = CalibrationResult(
            True, "ok", n, ncov, self.t0_s, float(t_s), rate, new_f, new_m, fm, mm, fcov, mcov,
            thrust_ratio, cmd_ratio, st.k_force_1_s, st.k_moment_1_s, src, st.weight_n / scale,
            self.esc.n, self.command.n,
        )
        return CalibrationSolution(res, f_mean_raw, dm, scale)


__all__ = ["CalStats", "CalibrationResult", "CalibrationSolution", "EstimatorState", "HoverCalibration",
           "covariance_from_sums"]
