"""Impact-normal refinement (companion.impact): the friction bias of f̂ is removed by the
post-impact contact velocity, the face normal is taken only when consistent, and bad input never
returns a non-unit normal."""

from __future__ import annotations

import math

import pytest

from companion.config import ImpactNormalConfig
from companion.impact import ImpactNormalEstimator, refine_normal


def _rot(v, deg):
    a = math.radians(deg)
    return (v[0] * math.cos(a) - v[1] * math.sin(a), v[0] * math.sin(a) + v[1] * math.cos(a))


def _angle(a, b):
    return abs(math.degrees(math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])))


def _slipping_impact(mu=0.4, e=0.1, incidence_deg=60.0, speed=1.0, wall_deg=30.0):
    """Point-mass impact on a wall with normal at ``wall_deg`` that keeps slipping: returns
    (true n, f̂, v_pre, v_post)."""
    n = (math.cos(math.radians(wall_deg)), math.sin(math.radians(wall_deg)))
    t = (-n[1], n[0])
    a = speed * math.cos(math.radians(incidence_deg))
    b = speed * math.sin(math.radians(incidence_deg))
    v_pre = (-a * n[0] + b * t[0], -a * n[1] + b * t[1])
    jn = (1.0 + e) * a  # per unit mass
    jt = -math.copysign(mu * jn, b)  # opposes the slip
    assert (b + jt) * b > 0.0  # still slipping
    dv = (jn * n[0] + jt * t[0], jn * n[1] + jt * t[1])
    v_post = (v_pre[0] + dv[0], v_pre[1] + dv[1])
    f_hat = (dv[0] / math.hypot(*dv), dv[1] / math.hypot(*dv))
    return n, f_hat, v_pre, v_post


@pytest.mark.parametrize("wall_deg", [0.0, 30.0, 135.0, -100.0])
@pytest.mark.parametrize("slip_sign", [1.0, -1.0])
def test_slipping_impact_recovers_normal_any_wall_direction(wall_deg, slip_sign):
    n, f_hat, v_pre, v_post = _slipping_impact(wall_deg=wall_deg, incidence_deg=60.0 * slip_sign, e=0.0)
    assert _angle(f_hat, n) == pytest.approx(math.degrees(math.atan(0.4)), abs=0.1)  # the friction bias
    est, method, _ = refine_normal(f_hat, v_pre, v_post, mu_max=0.6, v_min=0.05)
    assert method == "post_impact_velocity"
    assert _angle(est, n) < 0.1  # plastic impact: exact


def test_bouncy_impact_is_still_closer_than_force():
    n, f_hat, v_pre, v_post = _slipping_impact(e=0.3)
    est, method, _ = refine_normal(f_hat, v_pre, v_post, mu_max=0.6, v_min=0.05)
    assert method == "post_impact_velocity"
    assert _angle(est, n) < _angle(f_hat, n)


def test_no_slip_keeps_force_direction():
    n = (1.0, 0.0)
    est, method, why = refine_normal(n, (-1.0, 0.0), (0.1, 0.0), mu_max=0.6, v_min=0.05)
    assert method == "force" and est == pytest.approx(n) and "slip" in why


def test_face_normal_taken_when_consistent_and_rejected_behind_the_bound():
    n, f_hat, v_pre, v_post = _slipping_impact(e=0.0)
    est, method, _ = refine_normal(f_hat, v_pre, v_post, 0.6, 0.05, face_xy=n)
    assert method == "face" and _angle(est, n) < 1e-6
    wrong_face = _rot(n, -15.0 if _angle(_rot(n, -15.0), f_hat) < _angle(_rot(n, 15.0), f_hat) else 15.0)
    est, method, why = refine_normal(f_hat, v_pre, v_post, 0.6, 0.05, face_xy=wrong_face)
    assert method == "post_impact_velocity" and _angle(est, n) < 0.1, why


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_input_gives_force_or_unit(bad):
    est, method, _ = refine_normal((1.0, 0.0), (bad, 0.0), (0.2, bad), 0.6, 0.05)
    assert all(math.isfinite(x) for x in est)
    assert math.hypot(*est) == pytest.approx(1.0)
    est, method, _ = refine_normal((0.0, 0.0), (1.0, 0.0), (0.2, 0.0), 0.6, 0.05)
    assert method == "force" and est == (0.0, 0.0)


def test_estimator_integrates_the_impulse_in_the_window():
    """A rectangular 2-sample impulse on a 2 kg body moving at 1 m/s along +x into a wall with
    normal -x rotated: the impulse and the post-impact velocity come out of the ring + window."""
    m = 2.0
    est = ImpactNormalEstimator(m, 0.3, ImpactNormalConfig(pre_samples=4, window_s=0.02, decay_ratio=0.01))
    dt = 0.004
    n, f_hat, v_pre, v_post = _slipping_impact(e=0.0, wall_deg=180.0)
    dv = (v_post[0] - v_pre[0], v_post[1] - v_pre[1])
    t = 0.0
    for _ in range(5):  # before the impact
        t += dt
        est.push(dt, 0.0, 0.0, 0.0, v_pre[0], v_pre[1], 0.0)
    forces = [(m * dv[0] / (2 * dt), m * dv[1] / (2 * dt))] * 2 + [(0.0, 0.0)] * 10
    res = None
    for k, (fx, fy) in enumerate(forces):
        t += dt
        est.push(dt, fx, fy, 0.0, v_pre[0], v_pre[1], 0.0)
        if k == 1:  # confirmed on the second sample
            est.start(t, (0.0, 0.0), f_hat)
        if est.running:
            res = est.update(t) or res
    assert res is not None and not est.running
    assert res.impulse_xy_n_s == pytest.approx((m * dv[0], m * dv[1]), rel=1e-9)
    assert res.v_contact_post_xy == pytest.approx(v_post, abs=1e-9)
    assert _angle(res.normal_xy, n) < 0.1 and res.method == "post_impact_velocity"


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        ImpactNormalConfig(pre_samples=0)
    with pytest.raises(ValueError):
        ImpactNormalConfig(mu_max=0.0)
