"""Impact-normal refinement (companion.contact.impact): the friction bias of f̂ is removed by the
post-impact contact velocity, the face normal is taken only when consistent, a sticking corner
impact gives the normal from the contact point's 3-D post-impact velocity, and bad input never
returns a non-unit normal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import Cage, ImpactNormalConfig
from companion.contact.impact import ImpactNormalEstimator, ImpactSample, refine_normal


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


def _sample(dt, f=(0.0, 0.0, 0.0), m=(0.0, 0.0, 0.0), raw=None, v=(0.0, 0.0, 0.0), new_pos=True,
            acc=(0.0, 0.0, 0.0), gyro=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)):
    return ImpactSample(dt, f, m, f if raw is None else raw, v, new_pos, acc, gyro, q)


def test_estimator_integrates_the_impulse_in_the_window():
    """A rectangular 2-sample impulse on a 2 kg body moving at 1 m/s along +x into a wall with
    normal -x rotated: the impulse and the post-impact velocity come out of the ring + window."""
    m = 2.0
    est = ImpactNormalEstimator(m, 0.3, ImpactNormalConfig(pre_s=0.016, window_s=0.02, decay_ratio=0.01))
    dt = 0.004
    n, f_hat, v_pre, v_post = _slipping_impact(e=0.0, wall_deg=180.0)
    dv = (v_post[0] - v_pre[0], v_post[1] - v_pre[1])
    v3 = (v_pre[0], v_pre[1], 0.0)
    t = 0.0
    for _ in range(5):  # before the impact
        t += dt
        est.push(_sample(dt, v=v3))
    forces = [(m * dv[0] / (2 * dt), m * dv[1] / (2 * dt), 0.0)] * 2 + [(0.0, 0.0, 0.0)] * 10
    res = None
    for k, f in enumerate(forces):
        t += dt
        est.push(_sample(dt, f=f, v=v3))
        if k == 1:  # confirmed on the second sample
            est.start(t, (0.0, 0.0), f_hat)
        if est.running:
            res = est.update(t) or res
    assert res is not None and not est.running
    assert res.impulse_xy_n_s == pytest.approx((m * dv[0], m * dv[1]), rel=1e-9)
    assert res.v_contact_post_xy == pytest.approx(v_post, abs=1e-9)
    assert _angle(res.normal_xy, n) < 0.1 and res.method == "post_impact_velocity"


# --------------------------------------------------------------------------- corner contacts, 3-D

M, INERTIA = 7.5, (0.18, 0.18, 0.28)
CAGE = Cage(size_m=(0.8, 0.8, 0.4))


def _corner_impact(n_xy, v_pre, r, e=0.1, mu=None):
    """Rigid-body impact of the level, yaw-0 vehicle (mass M, diagonal INERTIA, FRD = NED) at the cage
    point ``r`` on a vertical surface with normal ``n_xy`` (into the vehicle). Sticking (``mu`` None):
    the contact point leaves along n at e times its approach speed; slipping: Coulomb friction ``mu``
    against the slip. Returns (J, omega')."""
    n = np.array([n_xy[0], n_xy[1], 0.0])
    rx = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    K = np.eye(3) / M - rx @ np.diag(1.0 / np.array(INERTIA)) @ rx  # v_c' = v_c + K J
    vc = np.array(v_pre)
    a = -vc @ n
    assert a > 0.0
    if mu is None:
        J = np.linalg.solve(K, e * a * n - vc)
    else:  # slipping throughout: J = jn (n - mu s), s the slip direction; jn from the normal row
        vt = vc - (vc @ n) * n
        s_dir = vt / np.linalg.norm(vt)
        d = n - mu * s_dir
        jn = (e * a - vc @ n) / (n @ K @ d)
        J = jn * d
        assert mu == 0.0 or (vc + K @ J - ((vc + K @ J) @ n) * n) @ s_dir > 0.0  # still slipping
    w1 = np.diag(1.0 / np.array(INERTIA)) @ np.cross(r, J)
    return J, w1


def _fly_impact(est, J, w1, r, v_pre, dt=0.004, moment_scale=1.0):
    """Ring of level free flight, one burst sample carrying the impulse (raw = filtered, with its
    moment r x J), then the post-impact gyro; confirmation on the burst's next sample."""
    v3 = tuple(float(x) for x in v_pre)
    t = 0.0
    for _ in range(6):
        t += dt
        est.push(_sample(dt, v=v3))
    f = tuple(float(x) / dt for x in J)
    mom = tuple(moment_scale * float(x) / dt for x in np.cross(r, J))
    t += dt
    est.push(_sample(dt, f=f, m=mom, v=v3))
    res = None
    w = tuple(float(x) for x in w1)
    for k in range(40):
        t += dt
        est.push(_sample(dt, v=v3, gyro=w))
        if k == 0:
            est.start(t, (r[0], r[1]), tuple(J[:2] / np.linalg.norm(J[:2])))
        if est.running:
            res = est.update(t) or res
    assert res is not None
    return res


def _est(cage=CAGE):
    return ImpactNormalEstimator(M, INERTIA[2], ImpactNormalConfig(pre_s=0.032, window_s=0.1), cage)


@pytest.mark.parametrize("wall_deg, v_pre", [(-150.0, (1.0, 0.0, 0.0)), (-120.0, (1.5, 0.3, 0.0)),
                                             (-160.0, (1.2, -0.5, 0.0))])
def test_sticking_corner_impact_gives_the_normal_not_the_force(wall_deg, v_pre):
    """A corner hit that sticks: the impulse is several degrees off the normal (friction, here
    partly along the slip), yet the contact point leaves along the normal: method "sticking"."""
    n = (math.cos(math.radians(wall_deg)), math.sin(math.radians(wall_deg)))
    r = np.array([0.4, 0.4, -0.2])
    J, w1 = _corner_impact(n, v_pre, r)
    assert _angle(J[:2], n) > 3.0  # the force direction alone would be off
    res = _fly_impact(_est(), J, w1, r, v_pre)
    assert res.method == "sticking", res.why
    assert _angle(res.normal_xy, n) < 0.5
    assert res.contact_point_frd == pytest.approx((0.4, 0.4, -0.2), abs=0.01)
    planar = _fly_impact(_est(cage=None), J, w1, r, v_pre)  # without the cage: the planar rule only
    assert planar.method != "sticking" and planar.contact_point_frd is None


def test_line_of_action_outside_the_cage_still_finds_the_corner():
    """A window whose angular impulse is too large for the impulse (a later touch in it): the line
    of action passes outside the box and its closest vertical edge, where the force enters, is
    taken as the contact: here the right corner. (Frictionless wall with normal +east, so the
    impulse is along it; the rear-left corner hits.)"""
    r = np.array([-0.4, -0.4, -0.2])
    J, w1 = _corner_impact((0.0, 1.0), (0.5, -1.0, 0.0), r, mu=0.0)
    assert J[:2] / np.linalg.norm(J[:2]) == pytest.approx((0.0, 1.0), abs=1e-9)
    res = _fly_impact(_est(), J, w1, r, (0.5, -1.0, 0.0), moment_scale=1.6)
    assert res.contact_point_frd is not None and res.contact_point_frd[:2] == pytest.approx((-0.4, -0.4))


def test_slipping_corner_impact_is_not_taken_as_sticking():
    n = (math.cos(math.radians(-120.0)), math.sin(math.radians(-120.0)))
    r = np.array([0.4, 0.4, -0.2])
    v_pre = (1.0, 0.0, 0.0)  # 60 deg incidence: keeps slipping on mu 0.4
    J, w1 = _corner_impact(n, v_pre, r, mu=0.4)
    res = _fly_impact(_est(), J, w1, r, v_pre)
    assert res.method != "sticking"
    assert _angle(res.normal_xy, n) < _angle(J[:2], n)  # the velocity bound still beats the force


def test_face_centre_contact_keeps_the_planar_rule():
    """Contact in the middle of the front face: not a corner, the corner branch stays out."""
    n = (-1.0, 0.0)
    r = np.array([0.4, 0.0, 0.0])
    J, w1 = _corner_impact(n, (1.0, 0.0, 0.0), r)
    res = _fly_impact(_est(), J, w1, r, (1.0, 0.0, 0.0))
    assert res.contact_point_frd is None and res.method != "sticking"
    assert all(math.isfinite(x) for x in res.normal_xy)


def test_pre_impact_velocity_filter_follows_acceleration_and_ignores_nan():
    """The complementary filter integrates the acceleration between LOCAL_POSITION samples and
    is not poisoned by a non-finite one; the corner branch uses it as the pre-impact velocity."""
    est = _est()
    dt = 0.004
    v = 0.0
    for k in range(250):  # 1 s at 0.5 m/s^2 north, position velocity every 5th sample
        v += 0.5 * dt
        est.push(_sample(dt, v=(v, 0.0, 0.0), new_pos=(k % 5 == 0), acc=(0.5, 0.0, 0.0)))
    assert est._vhat[0] == pytest.approx(v, abs=2e-3)
    est.push(_sample(dt, v=(math.nan, 0.0, 0.0), new_pos=True, acc=(0.5, 0.0, 0.0)))
    assert all(math.isfinite(x) for x in est._vhat)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        ImpactNormalConfig(pre_s=0)
    with pytest.raises(ValueError):
        ImpactNormalConfig(mu_max=0.0)


def test_start_before_any_sample_does_not_run():
    est = _est()
    est.start(0.0, (0.4, 0.4), (1.0, 0.0))
    assert not est.running and est.update(0.004) is None
