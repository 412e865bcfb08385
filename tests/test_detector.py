"""Contact detector (companion.contact.detector): thresholds from hover noise, debounce, hysteresis, dwell, CUSUM."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.stats import chi2

from companion.config import DetectorConfig
from companion.contact.detector import ContactDetector
from companion.estimation.wrench import CalibrationResult, WrenchEstimate
from companion.maths.vehicle import VehicleScale

FS = 250.0
DT = 1.0 / FS
K_F, K_M = 50.0, 30.0
SIG_F, SIG_M = 0.5, 0.05  # filtered-estimate std per axis, above the floors used in these tests
# a vehicle of 73.5 N weight and a 0.4 m cage half-size (the X8's, rounded): the settings' relative
# forces and moments times these are the newtons and newton metres the detector works in
SCALE = VehicleScale(7.5, 73.5, 0.4, 29.4, 5.0, 0.28)
THR_N = (10.0, 1.5)  # the fixed thresholds _cfg sets


def _cfg(**kw) -> DetectorConfig:
    """Detector settings with std floors below the synthetic noise, so the statistics under test
    come from the calibration (the shipped floors stand for free-flight disturbances)."""
    kw.setdefault("noise_floor_mg", 0.3 / SCALE.weight_n)  # 0.3 N
    kw.setdefault("noise_floor_min_mg", 0.1 / SCALE.weight_n)  # 0.1 N: as low as the learned floor goes
    kw.setdefault("noise_floor_mg_cage", 0.03 / SCALE.moment_scale_nm)  # 0.03 N m
    kw.setdefault("force_threshold_mg", 10.0 / SCALE.weight_n)  # the thesis's 10 N
    kw.setdefault("moment_threshold_mg_cage", 1.5 / SCALE.moment_scale_nm)  # and 1.5 N m
    return DetectorConfig(**kw)


def _cal(sig_f=SIG_F, sig_m=SIG_M, ok=True) -> CalibrationResult:
    d = lambda s: ((s * s, 0.0, 0.0), (0.0, s * s, 0.0), (0.0, 0.0, s * s))  # noqa: E731
    z = (0.0, 0.0, 0.0)
    return CalibrationResult(ok, "ok", 250, 200, 0.0, 1.0, FS, z, z, z, z, d(sig_f), d(sig_m), 1.0, 1.0,
                             (K_F,) * 3, (K_M,) * 3)


def _est(t, f=(0.0, 0.0, 0.0), m=(0.0, 0.0, 0.0), valid=True, moment_valid=True):
    z = (0.0, 0.0, 0.0)
    return WrenchEstimate(t, tuple(f), tuple(m), tuple(f), z, z, 73.5, "esc", valid, True, moment_valid)


def _filtered_noise(rng, n, K, sigma):
    """White noise through the estimator's first-order filter, scaled to std sigma (stationary start)."""
    a = 1.0 - math.exp(-K * DT)
    raw_sigma = sigma * math.sqrt((2.0 - a) / a)  # var_out = a / (2 - a) var_in
    x = rng.standard_normal((n, 3)) * raw_sigma
    zi = (rng.standard_normal(3) * sigma * (1.0 - a))[None, :]
    return lfilter([a], [1.0, -(1.0 - a)], x, axis=0, zi=zi)[0]


def _filter_signal(sig, K):
    a = 1.0 - math.exp(-K * DT)
    return lfilter([a], [1.0, -(1.0 - a)], sig, axis=0)


def _run(det, F, M, t0=0.0):
    outs = []
    for i in range(len(F)):
        outs.append(det.update(_est(t0 + i * DT, F[i], M[i])))
    return outs


def test_thresholds_from_calibration_and_implied_rate():
    cfg = _cfg(method="chi2")
    det = ContactDetector(cfg, FS, SCALE)
    assert det.method == "threshold" and det.thresholds == pytest.approx(THR_N)  # before calibration
    det.set_noise(_cal())
    assert det.method == "chi2"
    p = cfg.false_alarms_per_hour / 2.0 / (3600.0 * K_F / 2.0)
    assert det.thresholds[0] == pytest.approx(math.sqrt(chi2.isf(p, 3)))
    rates = det.implied_false_alarm_rate_per_h()
    assert rates["force"] == pytest.approx(cfg.false_alarms_per_hour / 2.0, rel=1e-6)
    assert rates["moment"] == pytest.approx(cfg.false_alarms_per_hour / 2.0, rel=1e-6)
    assert rates["total"] == pytest.approx(cfg.false_alarms_per_hour, rel=1e-6)
    # a too-clean hover is floored: the measured noise implies far fewer alarms than the design
    det.set_noise(_cal(sig_f=0.01, sig_m=0.001))
    r = det.implied_false_alarm_rate_per_h()
    assert r["force"] == pytest.approx(cfg.false_alarms_per_hour / 2.0, rel=1e-6)
    assert r["force_measured"] < 1e-12 and r["moment_measured"] < 1e-12
    # a failed calibration keeps the thesis thresholds
    det.set_noise(_cal(ok=False))
    assert det.method == "threshold" and det.implied_false_alarm_rate_per_h()["force"] is None
    # threshold method: implied rate from the noise model
    det = ContactDetector(_cfg(method="threshold"), FS, SCALE)
    det.set_noise(_cal())
    r = det.implied_false_alarm_rate_per_h()
    assert det.thresholds == pytest.approx(THR_N) and r["force"] < 1e-50
    # cusum: h from the ARL approximation
    det = ContactDetector(_cfg(method="cusum"), FS, SCALE)
    det.set_noise(_cal())
    r = det.implied_false_alarm_rate_per_h()
    assert r["force"] == pytest.approx(cfg.false_alarms_per_hour / 2.0, rel=1e-6)
    assert det.thresholds[0] > THR_N[0]


def test_no_false_alarm_in_10_minutes_of_hover_noise():
    rng = np.random.default_rng(42)
    n = int(600 * FS)
    F = _filtered_noise(rng, n, K_F, SIG_F)
    M = _filtered_noise(rng, n, K_M, SIG_M)
    assert F.std() == pytest.approx(SIG_F, rel=0.05)
    assert np.corrcoef(F[1:, 0], F[:-1, 0])[0, 1] == pytest.approx(math.exp(-K_F * DT), abs=0.01)
    for method in ("chi2", "cusum"):
        det = ContactDetector(_cfg(method=method), FS, SCALE)
        det.set_noise(_cal())
        outs = _run(det, F, M)
        assert sum(o.onset for o in outs) == 0, method
        assert max(o.stat_force for o in outs) < det.thresholds[0]
    # the same noise with a design rate of 600/h does alarm, in the right order of magnitude:
    # the test can fail, and the K/2 effective-sample model is not wildly off
    det = ContactDetector(_cfg(method="chi2", false_alarms_per_hour=600.0, min_free_s=0.0, min_contact_s=0.0), FS, SCALE)
    det.set_noise(_cal())
    onsets = sum(o.onset for o in _run(det, F, M))
    assert 5 <= onsets <= 500, onsets


def _step_detect(det, f_step, m_step, n_pre=250, n_post=250, seed=1):
    rng = np.random.default_rng(seed)
    n = n_pre + n_post
    F = _filtered_noise(rng, n, K_F, SIG_F)
    M = _filtered_noise(rng, n, K_M, SIG_M)
    sf = np.zeros((n, 3))
    sm = np.zeros((n, 3))
    sf[n_pre:] = f_step
    sm[n_pre:] = m_step
    F += _filter_signal(sf, K_F)  # the wrench step seen through the estimator filter
    M += _filter_signal(sm, K_M)
    outs = _run(det, F, M)
    on = [i for i, o in enumerate(outs) if o.onset]
    return outs, on, n_pre


def test_force_step_detected_within_bound():
    cfg = _cfg(method="chi2")
    det = ContactDetector(cfg, FS, SCALE)
    det.set_noise(_cal())
    thr = det.thresholds[0]  # ~5.8 sigma
    outs, on, n0 = _step_detect(det, (10.0 * SIG_F, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert len(on) == 1
    # filter rise to the threshold: 1 - exp(-K t) = thr / 10  ->  t = -ln(1 - thr/10) / K, plus N samples and noise margin
    rise = -math.log(1.0 - thr / 10.0) / K_F / DT
    assert n0 <= on[0] <= n0 + cfg.n_consecutive + rise + 6
    assert outs[on[0]].channel in ("force", "both") and outs[on[0]].in_contact
    assert all(o.in_contact for o in outs[on[0]:])  # sustained contact stays detected


def test_moment_only_step_uses_moment_channel():
    det = ContactDetector(_cfg(method="chi2"), FS, SCALE)
    det.set_noise(_cal())
    outs, on, n0 = _step_detect(det, (0.0, 0.0, 0.0), (0.0, 0.0, 10.0 * SIG_M))
    assert len(on) == 1 and n0 < on[0] < n0 + 40
    assert outs[on[0]].channel == "moment"
    # and the thesis threshold method on the same data (0.5 N m << 1.5 N m) does not see it
    det = ContactDetector(_cfg(method="threshold"), FS, SCALE)
    _, on, _ = _step_detect(det, (0.0, 0.0, 0.0), (0.0, 0.0, 10.0 * SIG_M))
    assert on == []


def test_debounce_ignores_single_sample_spike():
    for n_cons, expect in ((2, 0), (1, 1)):
        det = ContactDetector(_cfg(method="chi2", n_consecutive=n_cons), FS, SCALE)
        det.set_noise(_cal())
        outs = [det.update(_est(i * DT, (20.0 if i == 10 else 0.0, 0.0, 0.0))) for i in range(50)]
        assert sum(o.onset for o in outs) == expect


def test_hysteresis_and_dwell_times():
    cfg = _cfg(method="threshold", n_consecutive=2, release_ratio=0.5, min_contact_s=0.1, min_free_s=0.2)
    det = ContactDetector(cfg, FS, SCALE)
    t = [0.0]

    def step(fx, k=1):
        o = None
        for _ in range(k):
            o = det.update(_est(t[0], (fx, 0.0, 0.0)))
            t[0] += DT
        return o

    step(0.0, 10)
    o = step(12.0)
    assert not o.in_contact  # 1 of 2
    o = step(12.0)
    assert o.onset and o.in_contact and o.channel == "force"
    # between release (5 N) and threshold (10 N): stays in contact (hysteresis)
    o = step(7.0, 100)
    assert o.in_contact and not o.ended
    # a drop below release right after the onset ends it only after the quiet time (and the min contact dwell)
    det.reset()
    t[0] = 0.0
    step(12.0, 2)
    outs = [step(0.0) for _ in range(120)]
    ended = [i for i, o in enumerate(outs) if o.ended]
    assert len(ended) == 1
    quiet = cfg.min_contact_s + cfg.min_free_s  # released after the min contact dwell, ended after the quiet time
    assert (ended[0] + 1) * DT >= quiet - 1e-9  # not before the quiet time
    assert (ended[0] + 1) * DT <= quiet + 3 * DT
    # once ended, a new exceedance is a new contact at once (after n_consecutive samples)
    outs = [step(12.0) for _ in range(10)]
    on = [i for i, o in enumerate(outs) if o.onset]
    assert on == [1]
    # a bounce within the quiet time is the same contact: no end, no second onset
    step(0.0, int(0.5 * cfg.min_free_s / DT))
    outs = [step(12.0, 3)] + [step(0.0) for _ in range(int(0.9 * cfg.min_free_s / DT))]
    assert all(o.in_contact and not o.onset and not o.ended for o in outs)
    outs = [step(0.0) for _ in range(int(0.2 * cfg.min_free_s / DT) + 3)]
    assert sum(o.ended for o in outs) == 1  # the quiet time counts from the bounce's end


def test_a_bounce_inside_the_quiet_time_does_not_fire_after_it():
    """The bounce that a dwell after the end turned into a false contact: a 0.1 s contact, 0.17 s after it a 30 ms
    bounce, whose estimate decays over the next 0.1 s (still above the threshold 0.2 s after the first contact's
    release, where a dwell after its end would have let the bounce's tail start a contact with none there). One
    contact, ended once, no second onset."""
    cfg = _cfg(method="threshold", n_consecutive=2, release_ratio=0.5, min_contact_s=0.1, min_free_s=0.2)
    det = ContactDetector(cfg, FS, SCALE)
    f = [0.0] * 10 + [30.0] * int(0.1 / DT) + [0.0] * int(0.17 / DT) + [30.0] * int(0.03 / DT)
    f += [30.0 * math.exp(-k * DT / 0.03) for k in range(int(0.1 / DT))] + [0.0] * int(0.5 / DT)
    outs = [det.update(_est(i * DT, (fx, 0.0, 0.0))) for i, fx in enumerate(f)]
    assert sum(o.onset for o in outs) == 1
    assert sum(o.ended for o in outs) == 1


def test_threshold_method_is_the_thesis_test():
    cfg = _cfg(method="threshold", n_consecutive=3)
    det = ContactDetector(cfg, FS, SCALE)
    outs = [det.update(_est(i * DT, (0.0, 9.9, 0.0), (0.0, 0.0, 1.49))) for i in range(50)]
    assert not any(o.in_contact for o in outs)
    assert outs[-1].stat_force == pytest.approx(9.9) and outs[-1].threshold_force == pytest.approx(10.0)
    det.reset()
    outs = [det.update(_est(i * DT, (0.0, 6.0, -8.1))) for i in range(5)]  # |f| = 10.08
    assert [o.onset for o in outs] == [False, False, True, False, False]
    det.reset()
    outs = [det.update(_est(i * DT, (0.0, 0.0, 0.0), (0.0, 0.0, 1.6))) for i in range(5)]
    assert outs[2].onset and outs[2].channel == "moment"
    det.reset()
    outs = [det.update(_est(i * DT, (11.0, 0.0, 0.0), (0.0, 0.0, 1.6))) for i in range(5)]
    assert outs[2].onset and outs[2].channel == "both"
    # chi2 configured but never calibrated: falls back to the thesis thresholds
    det = ContactDetector(_cfg(method="chi2", n_consecutive=3), FS, SCALE)
    outs = [det.update(_est(i * DT, (0.0, 6.0, -8.1))) for i in range(5)]
    assert outs[2].onset and outs[2].threshold_force == pytest.approx(10.0)
    # invalid estimates are not counted
    det.reset()
    outs = [det.update(_est(i * DT, (20.0, 0.0, 0.0), valid=(i % 2 == 0))) for i in range(6)]
    assert not any(o.onset for o in outs[:4])


def test_cusum_detects_small_sustained_shift_sooner():
    shift = (4.0 * SIG_F, 0.0, 0.0)  # below the chi2 threshold (~5.8 sigma), far below 10 N
    res = {}
    for method in ("cusum", "chi2", "threshold"):
        det = ContactDetector(_cfg(method=method), FS, SCALE)
        det.set_noise(_cal())
        _, on, n0 = _step_detect(det, shift, (0.0, 0.0, 0.0), n_post=750, seed=5)
        res[method] = (on[0] - n0) * DT if on else math.inf
    assert res["cusum"] < 0.5
    assert res["cusum"] < res["chi2"] and res["cusum"] < res["threshold"]
    assert math.isinf(res["threshold"])


def test_fixed_thresholds_and_floors_scale_with_the_vehicle():
    """The same settings on a vehicle of a fifth of the weight and cage: thresholds and std floors in N and
    N m scale with its weight and with weight times cage half-size (issue 14)."""
    cfg = DetectorConfig(method="threshold")
    small = VehicleScale(1.5, 14.7, 0.2, 2.94, 0.2, 0.02)
    big, little = ContactDetector(cfg, FS, SCALE), ContactDetector(cfg, FS, small)
    assert little.thresholds[0] == pytest.approx(big.thresholds[0] * 14.7 / 73.5)
    assert little.thresholds[1] == pytest.approx(big.thresholds[1] * 2.94 / 29.4)
    assert little.noise_floor_n == pytest.approx(big.noise_floor_n / 5.0)
    assert little.noise_floor_nm == pytest.approx(big.noise_floor_nm / 10.0)


def test_a_velocity_jump_starts_a_contact_that_then_ends_like_any_other():
    cfg = _cfg(method="chi2")
    det = ContactDetector(cfg, FS, SCALE)
    det.set_noise(_cal())
    o = det.update(_est(0.0), velocity_jump=True)
    assert o.onset and o.in_contact and o.channel == "velocity"
    assert not det.update(_est(DT), velocity_jump=True).onset  # already in contact: no second onset
    outs = [det.update(_est((i + 2) * DT)) for i in range(int((cfg.min_contact_s + cfg.min_free_s) / DT) + 5)]
    assert any(x.ended for x in outs)  # quiet wrench: released after the dwell
    t = outs[-1].t_s
    assert det.update(_est(t + DT), velocity_jump=True).onset  # ended: a new contact at once
    # released, a velocity jump within the quiet time: the contact goes on (its quiet time starts again)
    quiet = [det.update(_est(t + (i + 2) * DT)) for i in range(int((cfg.min_contact_s + 0.5 * cfg.min_free_s) / DT))]
    assert quiet[-1].in_contact and not any(o.ended for o in quiet)
    assert not det.update(_est(quiet[-1].t_s + DT), velocity_jump=True).onset
    t = quiet[-1].t_s + DT
    outs = [det.update(_est(t + (i + 1) * DT)) for i in range(int(0.9 * cfg.min_free_s / DT))]
    assert not any(o.ended for o in outs)
    outs = [det.update(_est(t + (i + 1) * DT)) for i in range(len(outs), len(outs) + int(cfg.min_free_s / DT))]
    assert sum(o.ended for o in outs) == 1


def test_the_noise_learned_in_flight_floors_the_force_covariance():
    """A vehicle flying noisier than it hovered: the force floors rise to the learned std (never below the
    lower bound noise_floor_min_mg), the threshold in sigma units stays, so the threshold in newtons rises with
    the noise."""
    cfg = _cfg(method="chi2")
    det = ContactDetector(cfg, FS, SCALE)
    assert not det.set_flight_noise((1.0, 1.0, 1.0))  # before a calibration: nothing to floor
    det.set_noise(_cal())
    f = (0.0, 2.0, 0.0)  # 2 N: 4 sigma of the hover's 0.5 N, 2 sigma of a 1 N flight noise
    before = det.update(_est(0.0, f)).stat_force
    assert det.set_flight_noise((1.0, 1.0, 0.0))
    after = det.update(_est(DT, f)).stat_force
    assert before == pytest.approx(4.0, rel=1e-6) and after == pytest.approx(2.0, rel=1e-6)
    assert det.flight_floor_n == (1.0, 1.0, det.noise_floor_n)  # z: the fixed floor (0.3 N) holds
    assert not det.set_flight_noise((math.nan, 1.0, 1.0))


def test_a_calm_flight_lowers_the_floor_to_its_lower_bound_and_no_further():
    """Flight quieter than the fixed floor (0.3 N here): the horizontal floors follow the learned std down, so a
    light sustained horizontal force that the fixed floor hid reaches the threshold; never below
    noise_floor_min_mg (0.1 N). The vertical floor stays at the fixed one (the thrust model's error)."""
    cfg = _cfg(method="chi2")
    det = ContactDetector(cfg, FS, SCALE)
    det.set_noise(_cal(sig_f=0.05))  # a quiet hover: the fixed floor 0.3 N binds
    thr_sigma = det.threshold_force
    f = (0.0, 1.0, 0.0)
    assert det.update(_est(0.0, f)).stat_force == pytest.approx(1.0 / 0.3, rel=1e-6)
    assert det.set_flight_noise((0.2, 0.2, 0.2))
    assert det.flight_floor_n == pytest.approx((0.2, 0.2, 0.3))
    assert det.update(_est(DT, f)).stat_force == pytest.approx(1.0 / 0.2, rel=1e-6)
    assert det.set_flight_noise((0.01, 0.01, 0.01))
    assert det.flight_floor_n == pytest.approx((0.1, 0.1, 0.3))  # the lower bound, not the 0.01 N learned
    assert det.update(_est(2 * DT, f)).stat_force == pytest.approx(10.0, rel=1e-6)
    assert det.update(_est(3 * DT, (0.0, 0.0, 1.0))).stat_force == pytest.approx(1.0 / 0.3, rel=1e-6)  # vertical
    assert det.threshold_force == thr_sigma  # the threshold in sigma units never moves
    with pytest.raises(ValueError, match="noise_floor_min_mg"):
        _cfg(noise_floor_min_mg=0.5 / SCALE.weight_n)  # above the fixed floor: refused
