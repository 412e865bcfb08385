"""Contact detection on the estimated external wrench (DESIGN.md 5, thesis 2.2).

Two channels, always both evaluated: force (f̂) and moment (m̂). Methods (``cfg.method``):

* ``"threshold"`` — the thesis's test: ``‖f̂‖ > force_threshold_mg m g`` or ``‖m̂‖ > moment_threshold_mg_cage m g h`` (h the cage half-size).
  Used by every method until :meth:`ContactDetector.set_noise` has a good calibration.
* ``"chi2"`` — normalized residual ``d² = (x-μ)ᵀ Σ⁻¹ (x-μ)`` per channel with the hover mean and
  covariance (diagonal floored at ``noise_floor²``); the statistic is the Mahalanobis distance
  ``d`` and the threshold ``sqrt(chi2(3).isf(p))``.
* ``"cusum"`` — one-sided CUSUM ``S ← clip(S + w (d² − k), 0, h)``, ``k = 3 + δ²/2``
  (``δ = cusum_shift_sigma``), ``w = n_eff / f_s`` (see below); statistic ``S``, threshold ``h``.

**False-alarm design.** The design rate ``cfg.false_alarms_per_hour`` is split equally between
the two channels. Noise model: Gaussian, zero mean after calibration, covariance Σ (floored).
The estimate is the output of a first-order filter with gain K (1/s), so consecutive samples are
strongly correlated (correlation ``exp(-K Δt)``); the effective number of independent samples per
second is taken as ``n_eff = min(f_s, K/2)`` (the integral correlation time of an exponential
autocorrelation is 1/K, two of them per independent sample), K = mean of the channel's gains.
The N-consecutive debounce is *not* credited (correlated samples make it nearly free for the
noise), so the stated rates are conservative.

* chi2: per-effective-sample exceedance ``p = rate_ch / (3600 n_eff)``, ``d²_thr = chi2(3).isf(p)``.
* cusum: with ``w = n_eff/f_s`` one correlation block contributes about one independent
  ``chi2(3) − k`` increment. Wald / Lundberg approximation: ``ARL0 ≈ exp(θ* h)`` blocks, θ* the
  positive root of ``E[exp(θ(χ²₃ − k))] = (1 − 2θ)^(-3/2) e^(−θk) = 1``; this ignores the
  overshoot and the cycle length, both of which lengthen ARL0 (conservative). So
  ``h = ln(3600 n_eff / rate_ch) / θ*``. ``S`` is capped at ``h`` so the release time is bounded.

Debounce: a channel must exceed its threshold for ``n_consecutive`` samples to start a contact;
a contact is released when every channel is below ``release_ratio ×`` its threshold for
``n_consecutive`` samples and at least ``min_contact_s`` have passed since the onset, and it ends
``min_free_s`` later (the quiet time; ``in_contact`` holds through it). An onset-level exceedance (or a
velocity jump) within the quiet time is the same contact going on (a bounce), not a new one; a new contact
may start as soon as one has ended. (A dwell *after* the end instead held a bounce's onset back until the
bounce was over, and its estimate's tail then fired as a contact with none there.)

**Without ESC telemetry** (a calibration on the command model, ``cal.thrust_source ==
"command"``) the moment estimate has no torque input (:mod:`companion.estimation.wrench`: a gyro channel
that also carries every manoeuvre's control torque), so the moment channel is off
(``moment_enabled`` False): detection runs on the force channel alone, with its threshold from
the command model's own hover noise (the force floor usually dominates), and the implied
false-alarm rate counts the force channel only. Estimates with ``moment_valid=False`` never
feed the moment channel either way.

The command model's thrust-axis uncertainty ``est.thrust_sigma_n`` (the mixer's collective
shift while the FC torques hard, :mod:`companion.estimation.wrench`) is added to the body-z variance of
the force channel sample by sample: ``d² = xᵀ(Σ + σ² e_z e_zᵀ)⁻¹x`` (Sherman-Morrison on the
precomputed inverse; zero with ESC data, so the ESC case is unchanged).

scipy is used only in :meth:`set_noise` / :meth:`implied_false_alarm_rate_per_h`, never in
:meth:`update`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.stats import chi2  # imported once here: set_noise() runs inside a control tick

from companion.config import DetectorConfig
from companion.estimation.wrench import CalibrationResult, WrenchEstimate
from companion.maths.vehicle import VehicleScale
from companion.maths.rotations import Vec3

@dataclass(slots=True)
class DetectorOutput:
    t_s: float
    in_contact: bool
    onset: bool  # this sample confirms a new contact
    ended: bool  # this sample ends the contact
    stat_force: float  # ‖f̂‖ (threshold), Mahalanobis distance d (chi2) or CUSUM S (cusum)
    stat_moment: float
    threshold_force: float
    threshold_moment: float
    channel: str  # "force" | "moment" | "both" | "velocity" | "held" | ""


def _inv_sym3(S) -> tuple[float, float, float, float, float, float]:
    """Inverse of a symmetric 3x3 as (xx, yy, zz, xy, xz, yz)."""
    a, b, c = S[0]
    _, d, e = S[1]
    f = S[2][2]
    A = d * f - e * e
    B = c * e - b * f
    C = b * e - c * d
    det = a * A + b * B + c * C
    if not abs(det) > 0.0:
        raise ValueError("singular covariance")
    D = a * f - c * c
    E = b * c - a * e
    F = a * d - b * b
    k = 1.0 / det
    return (A * k, D * k, F * k, B * k, C * k, E * k)


def _floored(S, floor: float):
    f2 = floor * floor
    return tuple(tuple(max(S[i][j], f2) if i == j else S[i][j] for j in range(3)) for i in range(3))


def cusum_theta(k: float, scale: float = 1.0) -> float:
    """Positive root θ of (1 − 2θ·scale)^(-3/2) exp(−θ k) = 1 (increments scale·χ²₃ − k, needs k > 3·scale)."""

    if not k > 3.0 * scale:
        raise ValueError("CUSUM reference k must exceed the H0 mean of d^2")
    # substitute 1 - 2θ·scale = exp(-y): 1.5 y = (1 - exp(-y)) k / (2 scale), root y in (0, k / (3 scale)]
    c = k / (2.0 * scale)
    g = lambda y: 1.5 * y - (-math.expm1(-y)) * c  # noqa: E731
    lo = 1e-12
    while g(lo) >= 0.0 and lo < 1.0:  # g ~ y (1.5 - c) < 0 near 0
        lo *= 10.0
    y = brentq(g, lo, c / 1.5 + 10.0, xtol=1e-14, rtol=1e-14)
    return -math.expm1(-y) / (2.0 * scale)


class ContactDetector:
    def __init__(self, cfg: DetectorConfig, sample_rate_hz: float, scale: VehicleScale):
        if not sample_rate_hz > 0.0:
            raise ValueError("sample_rate_hz must be positive")
        self.cfg = cfg
        # the settings' forces and moments in N and N m (relative to the vehicle's weight and cage)
        self.force_threshold_n = cfg.force_threshold_mg * scale.weight_n
        self.moment_threshold_nm = cfg.moment_threshold_mg_cage * scale.moment_scale_nm
        self.noise_floor_n = cfg.noise_floor_mg * scale.weight_n  # until the flight noise is learned
        self.noise_floor_min_n = cfg.noise_floor_min_mg * scale.weight_n  # the learned floor's lower bound
        self.noise_floor_nm = cfg.noise_floor_mg_cage * scale.moment_scale_nm
        self.flight_floor_n: Vec3 | None = None  # the force std floors now in use (set_flight_noise), N per FRD axis
        self.sample_rate_hz = float(sample_rate_hz)
        self._n = int(cfg.n_consecutive)
        self._ratio = float(cfg.release_ratio)
        self._min_contact = float(cfg.min_contact_s)
        self._min_free = float(cfg.min_free_s)
        self.calibration: CalibrationResult | None = None
        self.method = "threshold"  # effective method (cfg.method once set_noise succeeded)
        self._thr_f = self.force_threshold_n
        self._thr_m = self.moment_threshold_nm
        self._info: dict = {}
        self.moment_enabled = True
        self.reset()

    # ------------------------------------------------------------------ design

    def set_noise(self, cal: CalibrationResult) -> None:
        """Thresholds from the hover noise. A failed calibration keeps the threshold method."""

        cfg = self.cfg
        if cal is None or not cal.ok:
            self.calibration = None
            self.method = "threshold"
            self._thr_f, self._thr_m = self.force_threshold_n, self.moment_threshold_nm
            self.reset()
            return
        self.calibration = cal
        self.moment_enabled = getattr(cal, "thrust_source", "esc") == "esc"
        fs = self.sample_rate_hz
        neff_f = min(fs, 0.5 * sum(cal.k_force_1_s) / 3.0)
        neff_m = min(fs, 0.5 * sum(cal.k_moment_1_s) / 3.0)
        rate_ch = cfg.false_alarms_per_hour / 2.0
        Sf = _floored(cal.force_cov, self.noise_floor_n)
        Sm = _floored(cal.moment_cov, self.noise_floor_nm)
        self._Sf, self._Sm = Sf, Sm
        self._If, self._Im = _inv_sym3(Sf), _inv_sym3(Sm)
        self._mu_f, self._mu_m = tuple(cal.force_mean_frd), tuple(cal.moment_mean_frd)
        self._neff = (neff_f, neff_m)
        self._rate_ch = rate_ch
        info = {"n_eff_force_hz": neff_f, "n_eff_moment_hz": neff_m}
        if cfg.method == "chi2":
            pf = rate_ch / (3600.0 * neff_f)
            pm = rate_ch / (3600.0 * neff_m)
            self._thr_f = math.sqrt(float(chi2.isf(pf, 3)))
            self._thr_m = math.sqrt(float(chi2.isf(pm, 3)))
        elif cfg.method == "cusum":
            k = 3.0 + 0.5 * cfg.cusum_shift_sigma ** 2
            th = cusum_theta(k)
            self._k_cusum = k
            self._theta = th
            self._w = (neff_f / fs, neff_m / fs)
            self._thr_f = math.log(3600.0 * neff_f / rate_ch) / th
            self._thr_m = math.log(3600.0 * neff_m / rate_ch) / th
            info["cusum_k"] = k
            info["cusum_theta"] = th
        else:
            self._thr_f, self._thr_m = self.force_threshold_n, self.moment_threshold_nm
        self._info = info
        self.method = cfg.method
        self.reset()

    def set_flight_noise(self, sigma_frd: Vec3) -> bool:
        """Floor the force covariance's diagonal with the residual std learned in free flight instead of the
        hover's fixed floor (per FRD axis, N, margin included), at least ``noise_floor_min_mg`` on the horizontal
        axes and the fixed ``noise_floor_mg`` on the vertical one: a vehicle flying noisier than it hovered (the
        command model in manoeuvres, gusts) keeps its design false-alarm rate, one flying in calm air becomes more
        sensitive to horizontal forces (the fixed floor holds for the flight's first minute, see
        :meth:`companion.modes.pipeline.ContactPipeline._held_sigma`). The vertical axis carries the thrust model's error
        (the collective's shifts, a gust's lift), which a quiet stretch of flight does not bound: in gusts its
        residual reached 8 times its learned std. False (nothing changed) before a good calibration or for the
        threshold method."""
        cal = self.calibration
        if cal is None or self.method == "threshold" or not all(math.isfinite(s) for s in sigma_frd):
            return False
        floors = (max(self.noise_floor_min_n, sigma_frd[0]), max(self.noise_floor_min_n, sigma_frd[1]),
                  max(self.noise_floor_n, sigma_frd[2]))
        S = cal.force_cov
        Sf = tuple(tuple(max(S[i][j], floors[i] * floors[i]) if i == j else S[i][j] for j in range(3)) for i in range(3))
        self._Sf, self._If = Sf, _inv_sym3(Sf)
        self.flight_floor_n = floors
        return True

    @property
    def thresholds(self) -> tuple[float, float]:
        """(force, moment) onset thresholds in the units of the statistics (N / N m, sigma, or CUSUM S)."""
        return self._thr_f, self._thr_m

    @property
    def threshold_force(self) -> float:
        return self._thr_f

    @property
    def threshold_moment(self) -> float:
        return self._thr_m

    def implied_false_alarm_rate_per_h(self) -> dict:
        """False alarms per hour implied by the thresholds and the hover noise model.

        Keys: ``force``, ``moment``, ``total`` with the design noise model (measured covariance with
        the diagonal floored at noise_floor², as used for the thresholds), ``force_measured``,
        ``moment_measured`` with the raw measured covariance (what hover noise alone would give),
        and the effective independent sample rates ``n_eff_*_hz``. Assumptions: Gaussian zero-mean
        noise, n_eff = K/2 independent samples per second, debounce not credited (conservative);
        for ‖x‖ thresholds the largest covariance eigenvalue bounds the tail (P(‖x‖>t) <=
        P(λ_max χ²₃ > t²)). Values are None before a good calibration (JSON friendly, comparable).
        """

        cal = self.calibration
        if cal is None:
            return {"force": None, "moment": None, "total": None, "force_measured": None, "moment_measured": None}
        out = dict(self._info)
        for name, thr, S_fl, S_meas, neff, inv in (
            ("force", self._thr_f, self._Sf, cal.force_cov, self._neff[0], self._If),
            ("moment", self._thr_m, self._Sm, cal.moment_cov, self._neff[1], self._Im),
        ):
            for suffix, S in (("", S_fl), ("_measured", S_meas)):
                S = np.array(S, dtype=float)
                if self.method == "threshold":
                    lam = float(max(np.linalg.eigvalsh(S).max(), 1e-300))
                    p = float(chi2.sf(thr * thr / lam, 3))
                    rate = p * neff * 3600.0
                else:
                    xx, yy, zz, xy, xz, yz = inv
                    A = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
                    lam = float(np.linalg.eigvals(A @ S).real.max())  # weights of d² as Σ w_i χ²₁
                    if not lam > 0.0:
                        out[name + suffix] = 0.0
                        continue
                    if self.method == "chi2":
                        rate = float(chi2.sf(thr * thr / lam, 3)) * neff * 3600.0
                    else:
                        th = cusum_theta(self._k_cusum, lam) if self._k_cusum > 3.0 * lam else 0.0
                        rate = neff * 3600.0 * math.exp(-th * thr) if th > 0.0 else float("inf")
                out[name + suffix] = rate
        if not self.moment_enabled:
            out["moment"] = out["moment_measured"] = 0.0
        out["moment_enabled"] = self.moment_enabled
        out["total"] = out["force"] + out["moment"]
        return out

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        self._in_contact = False
        self._t_onset = -math.inf
        self._releasing = False  # in contact, released: the quiet time (min_free_s) before the end runs
        self._t_quiet = -math.inf  # ... since this sample
        self._cnt_f = 0
        self._cnt_m = 0
        self._cnt_rel = 0
        self._S_f = 0.0
        self._S_m = 0.0
        self._stat_f = 0.0
        self._stat_m = 0.0

    @property
    def in_contact(self) -> bool:
        return self._in_contact

    # ------------------------------------------------------------------ hot path

    def update(self, est: WrenchEstimate, velocity_jump: bool = False, held: bool = False) -> DetectorOutput:
        """One estimate: the channels' statistics, then the debounced onset / release decision.
        ``velocity_jump``: the velocity channel (:mod:`companion.contact.velocity_jump`) found an impulse the
        wrench did not show; it starts a contact (channel ``"velocity"``) like a confirmed force onset.
        ``held``: the vehicle is held back from its reference (the pipeline's kinematic test, a press below the
        thresholds): a contact (channel ``"held"``) that goes on while it lasts."""
        t = est.t_s
        thr_f, thr_m = self._thr_f, self._thr_m
        if velocity_jump or held:
            if not self._in_contact:
                self._in_contact, self._t_onset, self._cnt_rel = True, t, 0
                return DetectorOutput(t, True, True, False, self._stat_f, self._stat_m, thr_f, thr_m,
                                      "velocity" if velocity_jump else "held")
            self._releasing, self._cnt_rel = False, 0  # an impulse in the quiet time: the contact goes on
        if not est.valid:  # nothing new: hold the decision
            return DetectorOutput(t, self._in_contact, False, False, self._stat_f, self._stat_m, thr_f, thr_m, "")
        mval = est.moment_valid and self.moment_enabled
        if self.method == "threshold":
            fx, fy, fz = est.f_ext_frd
            mx, my, mz = est.m_ext_frd
            sf = math.sqrt(fx * fx + fy * fy + fz * fz)
            sm = math.sqrt(mx * mx + my * my + mz * mz) if mval else 0.0
        else:
            sf, sm = self._normalized(est, mval)
        self._stat_f, self._stat_m = sf, sm
        onset, ended, channel = self._decide(t, sf, sm)
        return DetectorOutput(t, self._in_contact, onset, ended, sf, sm, thr_f, thr_m, channel)

    def _distances2(self, est: WrenchEstimate, mval: bool) -> tuple[float, float]:
        """Squared Mahalanobis distances (force with the thrust-axis uncertainty, moment or 0)."""
        fx, fy, fz = est.f_ext_frd
        mu = self._mu_f
        x, y, z = fx - mu[0], fy - mu[1], fz - mu[2]
        a = self._If
        df = a[0] * x * x + a[1] * y * y + a[2] * z * z + 2.0 * (a[3] * x * y + a[4] * x * z + a[5] * y * z)
        s2 = est.thrust_sigma_n
        if s2 > 0.0:  # (Σ + s² e_z e_zᵀ)⁻¹ = Σ⁻¹ - s² (Σ⁻¹e_z)(Σ⁻¹e_z)ᵀ / (1 + s² e_zᵀΣ⁻¹e_z)
            s2 *= s2
            pz = a[4] * x + a[5] * y + a[2] * z
            df -= s2 * pz * pz / (1.0 + s2 * a[2])
            if df < 0.0:
                df = 0.0
        if not mval:
            return df, 0.0
        mx, my, mz = est.m_ext_frd
        mu = self._mu_m
        x, y, z = mx - mu[0], my - mu[1], mz - mu[2]
        a = self._Im
        return df, a[0] * x * x + a[1] * y * y + a[2] * z * z + 2.0 * (a[3] * x * y + a[4] * x * z + a[5] * y * z)

    def _normalized(self, est: WrenchEstimate, mval: bool) -> tuple[float, float]:
        """(force, moment) statistics of the chi2 (distance d) and cusum (S, capped at h) methods."""
        df, dm = self._distances2(est, mval)
        if self.method == "chi2":
            return (math.sqrt(df) if df > 0.0 else 0.0), (math.sqrt(dm) if dm > 0.0 else 0.0)
        thr_f, thr_m = self._thr_f, self._thr_m
        k = self._k_cusum
        w = self._w
        s = self._S_f + w[0] * (df - k)
        sf = 0.0 if s < 0.0 else (thr_f if s > thr_f else s)
        self._S_f = sf
        if mval:
            s = self._S_m + w[1] * (dm - k)
            sm = 0.0 if s < 0.0 else (thr_m if s > thr_m else s)
        else:
            sm = 0.0
        self._S_m = sm
        return sf, sm

    def _decide(self, t: float, sf: float, sm: float) -> tuple[bool, bool, str]:
        """Debounced onset / release from the statistics: (onset, ended, channel)."""
        thr_f, thr_m = self._thr_f, self._thr_m
        n = self._n
        # cusum: S is capped at h, so "exceeds" means "reached"
        if self.method == "cusum":
            above_f, above_m = sf >= thr_f, sm >= thr_m
        else:
            above_f, above_m = sf > thr_f, sm > thr_m
        self._cnt_f = self._cnt_f + 1 if above_f else 0
        self._cnt_m = self._cnt_m + 1 if above_m else 0
        ff = self._cnt_f >= n
        fm = self._cnt_m >= n
        if not self._in_contact:
            if ff or fm:
                self._in_contact = True
                self._t_onset = t
                self._cnt_rel = 0
                return True, False, "both" if (ff and fm) else ("force" if ff else "moment")
            return False, False, ""
        if self._releasing:  # released, in the quiet time: an onset-level exceedance is the same contact going on
            if ff or fm:
                self._releasing = False
                self._cnt_rel = 0
                return False, False, "both" if (ff and fm) else ("force" if ff else "moment")
            if t - self._t_quiet >= self._min_free:
                return self._end()
            return False, False, ""
        r = self._ratio
        hf = sf >= r * thr_f
        hm = sm >= r * thr_m
        if hf or hm:
            self._cnt_rel = 0
            return False, False, "both" if (hf and hm) else ("force" if hf else "moment")
        self._cnt_rel += 1
        if self._cnt_rel >= n and t - self._t_onset >= self._min_contact:
            if self._min_free <= 0.0:
                return self._end()
            self._releasing, self._t_quiet = True, t
        return False, False, ""

    def _end(self) -> tuple[bool, bool, str]:
        self._in_contact = self._releasing = False
        self._cnt_f = self._cnt_m = 0
        return False, True, ""


__all__ = ["ContactDetector", "DetectorOutput", "cusum_theta"]
