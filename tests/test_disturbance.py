"""World-frame disturbance (companion.estimation.disturbance): wind kept apart from contact (issue 14)."""

from __future__ import annotations

import math

import pytest

from companion.estimation.disturbance import WorldDisturbance
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_from_euler, q_rotate, q_rotate_inv

DT = 0.004


def _est(f_frd, valid=True) -> WrenchEstimate:
    z = (0.0, 0.0, 0.0)
    return WrenchEstimate(0.0, tuple(f_frd), z, tuple(f_frd), z, z, 73.5, "esc", valid, True)


def _wind_in_body(yaw: float, wind_ned=(3.0, -2.0, 1.0)):
    q = q_from_euler(0.0, 0.0, yaw)
    return q, q_rotate_inv(q, wind_ned)


def test_a_world_fixed_force_is_removed_at_every_yaw():
    dist = WorldDisturbance(1.0)
    dist.start((0.0, 0.0, 0.0))
    q, f = _wind_in_body(0.0)
    for _ in range(int(10.0 / DT)):  # learn for 10 tau at yaw 0
        dist.learn(DT, _est(f), q)
    assert dist.d_ned == pytest.approx((3.0, -2.0, 1.0), abs=1e-3)
    for yaw in (0.5 * math.pi, math.pi, -2.0):  # the same wind seen from other headings: nothing left
        q, f = _wind_in_body(yaw)
        r = dist.remove(_est(f), q)
        assert max(abs(c) for c in r.f_ext_frd) < 1e-2 and max(abs(c) for c in r.f_raw_frd) < 1e-2


def test_held_while_not_learning_so_a_contact_keeps_its_whole_force():
    dist = WorldDisturbance(1.0)
    q, wind = _wind_in_body(0.3)
    dist.start((3.0, -2.0, 1.0))
    contact = (-6.0, 0.0, 0.0)  # pushed back, FRD
    f = tuple(w + c for w, c in zip(wind, contact))
    for _ in range(500):
        r = dist.remove(_est(f), q)
    assert dist.d_ned == (3.0, -2.0, 1.0)
    assert r.f_ext_frd == pytest.approx(contact, abs=1e-9)


def test_learning_follows_with_its_time_constant_and_ignores_invalid_or_non_finite_samples():
    dist = WorldDisturbance(0.5)
    dist.start((0.0, 0.0, 0.0))
    q = (1.0, 0.0, 0.0, 0.0)
    n = round(0.5 / DT)  # one time constant
    for _ in range(n):
        dist.learn(DT, _est((1.0, 0.0, 0.0)), q)
    assert dist.d_ned[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
    before = dist.d_ned
    dist.learn(DT, _est((7.0, 0.0, 0.0), valid=False), q)
    assert dist.d_ned == before
    dist.learn(DT, _est((math.inf, 0.0, 0.0)), q)
    assert dist.d_ned == before
    dist.learn(0.0, _est((5.0, 0.0, 0.0)), q)  # no time passed: nothing learned
    assert dist.d_ned == before


def test_inactive_until_started_and_all_three_axes_removed():
    dist = WorldDisturbance(1.0)
    e = _est((1.0, 2.0, 3.0))
    assert dist.remove(e, (1.0, 0.0, 0.0, 0.0)) is e
    dist.learn(DT, e, (1.0, 0.0, 0.0, 0.0))
    assert dist.d_ned == (0.0, 0.0, 0.0)  # not started: nothing learned
    dist.start((math.nan, 1.0, 5.0))  # a non-finite start is no disturbance
    assert dist.d_ned == (0.0, 0.0, 0.0)
    dist.start((1.0, 1.0, 2.0))
    r = dist.remove(e, (1.0, 0.0, 0.0, 0.0))
    assert r.f_ext_frd == pytest.approx((0.0, 1.0, 1.0))  # a downdraft's push is removed too
    with pytest.raises(ValueError):
        WorldDisturbance(0.0)


def test_a_sample_waits_its_delay_and_a_discard_drops_what_waits():
    dist = WorldDisturbance(1.0, delay_s=0.1)
    dist.start((0.0, 0.0, 0.0))
    q = (1.0, 0.0, 0.0, 0.0)

    def at(t, fx):
        z = (0.0, 0.0, 0.0)
        return WrenchEstimate(t, (fx, 0.0, 0.0), z, (fx, 0.0, 0.0), z, z, 73.5, "esc", True, True)

    dist.learn(DT, at(0.0, 2.0), q)
    dist.learn(DT, at(0.05, 2.0), q)
    assert dist.d_ned == (0.0, 0.0, 0.0)
    dist.discard()  # a contact confirmed: both dropped
    dist.learn(DT, at(0.2, 2.0), q)
    dist.learn(DT, at(0.31, 0.0), q)  # 0.2 is now over 0.1 s old: learned, 0.31 waits
    assert dist.d_ned[0] == pytest.approx(2.0 * (1.0 - math.exp(-DT)), rel=1e-9)
    with pytest.raises(ValueError):
        WorldDisturbance(1.0, delay_s=-1.0)


def test_remove_keeps_every_other_field_of_the_estimate():
    import dataclasses

    z = (0.0, 0.0, 0.0)
    e = WrenchEstimate(3.0, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (1.5, 2.5, 3.5), (0.4, 0.5, 0.6), (0.7, 0.8, 0.9), 70.0,
                       "command", True, False, False, "gyro", 1.25, (0.01, 0.02, 0.03))
    dist = WorldDisturbance(1.0)
    dist.start((1.0, 0.0, 0.0))
    r = dist.remove(e, (1.0, 0.0, 0.0, 0.0))
    for f in dataclasses.fields(WrenchEstimate):
        if f.name not in ("f_ext_frd", "f_raw_frd"):
            assert getattr(r, f.name) == getattr(e, f.name), f.name
    assert r.f_ext_frd == (0.0, 2.0, 3.0) and r.f_raw_frd == (0.5, 2.5, 3.5) and z == (0.0, 0.0, 0.0)


def test_the_free_flight_noise_is_learned_from_what_the_disturbance_leaves():
    dist = WorldDisturbance(0.5, noise_tau_s=1.0)
    dist.start((0.0, 0.0, 0.0), (0.04, 0.04, 0.01))
    assert dist.sigma_hv() == pytest.approx((0.2, 0.1))  # the hover's, to begin with
    q = (1.0, 0.0, 0.0, 0.0)
    for k in range(int(20.0 / DT)):  # +-1 N square wave on north: std 1 N (the slow mean is learned away)
        dist.learn(DT, _est((1.0 if (k // 2) % 2 else -1.0, 0.0, 0.0)), q)
    sh, sv = dist.sigma_hv()
    assert sh == pytest.approx(math.sqrt(0.5), rel=0.05) and sv < 1e-3  # horizontal: mean of north and east


# --------------------------------------------------------------------------- PreflightNoise


def _preflight(f_of_t, seconds, q=(1.0, 0.0, 0.0, 0.0), acc_z=-9.81, mass=1.0, dt=0.004):
    from companion.estimation.disturbance import PreflightNoise
    pn = PreflightNoise(mass, 0.5, 50.0, 1.5)
    for k in range(int(seconds / dt)):
        t = k * dt
        fx, fy = f_of_t(t)
        pn.add(t, dt, (fx / mass, fy / mass, acc_z), q)
    return pn


def test_preflight_noise_learns_a_gusts_share_and_not_a_bias_or_a_slow_drift():
    # a 1 Hz, 0.5 N force on both axes: the residual after the 0.5 s low-pass keeps |H| = w tau / sqrt(1 + (w tau)^2)
    w = 2.0 * math.pi
    pn = _preflight(lambda t: (0.5 * math.sin(w * t), 0.5 * math.cos(w * t)), 10.0)
    h = w * 0.5 / math.sqrt(1.0 + (w * 0.5) ** 2) / math.sqrt(1.0 + (w / 50.0) ** 2)
    assert pn.var_h() == pytest.approx(0.5 * (0.5 * h) ** 2, rel=0.05)  # per axis: the residual amplitude squared / 2
    assert pn.duration_s == pytest.approx(10.0 - 1.5, abs=0.01)  # the first 3 time constants left out
    # a bias (the accelerometer's, a steady wind) and a slow drift leave next to nothing
    assert _preflight(lambda t: (0.3, -0.2 + 0.01 * t), 10.0).var_h() < 1e-4  # the drift lags by 0.005 N


def test_preflight_noise_takes_no_thrust_and_follows_the_yaw():
    """Only the body x/y specific force: any thrust (body z), at any tilt, leaves it unchanged; a world-fixed gust seen
    from a yawed body is the same gust."""
    w = 2.0 * math.pi

    def gust(t):
        return (0.4 * math.sin(w * t), 0.0)
    ref = _preflight(gust, 6.0).var_h()
    assert _preflight(gust, 6.0, acc_z=-14.0).var_h() == pytest.approx(ref, rel=1e-9)
    tilted = q_from_euler(0.1, -0.05, 0.0)
    assert _preflight(gust, 6.0, q=tilted, acc_z=-20.0).var_h() == pytest.approx(
        _preflight(gust, 6.0, q=tilted, acc_z=-5.0).var_h(), rel=1e-9)
    yawed = q_from_euler(0.0, 0.0, 1.0)
    assert _preflight(gust, 6.0, q=yawed).var_h() == pytest.approx(ref, rel=1e-6)


def test_preflight_noise_skips_non_finite_samples_and_restarts_after_a_gap():
    from companion.estimation.disturbance import PreflightNoise
    pn = PreflightNoise(1.0, 0.5, 50.0, 0.0)
    pn.add(0.0, 0.004, (math.nan, 0.0, -9.8), (1.0, 0.0, 0.0, 0.0))
    assert pn.duration_s == 0.0 and pn.var_h() == 0.0
    pn.add(0.004, 0.004, (0.0, 0.0, -9.8), (1.0, 0.0, 0.0, 0.0))
    pn.add(5.0, 4.996, (3.0, 0.0, -9.8), (1.0, 0.0, 0.0, 0.0))  # after a gap: a fresh start, not a 3 N step
    pn.add(5.004, 0.004, (3.0, 0.0, -9.8), (1.0, 0.0, 0.0, 0.0))
    assert pn.var_h() < 1e-9


def test_a_press_that_builds_slowly_is_learned_as_wind_only_up_to_the_cap():
    """A 33 N horizontal press built over 3 s (seed 1's r283: the X8 pushed on into a wall it slid along by its
    own wind feed-forward, in a 0.6 m/s breeze) is learned only up to the cap, in its direction, and the rest is
    left for the detector; the vertical part is not capped."""
    dist = WorldDisturbance(0.5)
    dist.start((0.0, 0.0, 0.0))
    q = q_from_euler(0.0, 0.0, 0.3)
    cap = 16.5
    for k in range(int(10.0 / DT)):
        s = min(1.0, k * DT / 3.0)
        f_ned = (20.0 * s, 26.0 * s, 9.0 * s)
        dist.learn(DT, _est(q_rotate_inv(q, f_ned)), q, cap)
        assert math.hypot(dist.d_n, dist.d_e) <= cap + 1e-9
    assert math.hypot(dist.d_n, dist.d_e) == pytest.approx(cap, rel=1e-6)
    assert math.atan2(dist.d_e, dist.d_n) == pytest.approx(math.atan2(26.0, 20.0), abs=1e-6)
    assert dist.d_d == pytest.approx(9.0, abs=1e-3)
    left = q_rotate(q, dist.remove(_est(q_rotate_inv(q, (20.0, 26.0, 9.0))), q).f_ext_frd)
    assert math.hypot(left[0], left[1]) == pytest.approx(math.hypot(20.0, 26.0) - cap, rel=1e-3)


@pytest.mark.parametrize("vehicle_file", ["x8_coaxial", "octo_x", "quad_x", "small_quad", "px4_sih_quadx"])
def test_the_wind_cap_holds_every_wind_up_to_wind_max_at_any_ground_speed(vehicle_file: str):
    """The cap bounds what the disturbance must learn: the vehicle file's drag at the air speed ``v - V_w`` less
    the drag model's at the ground speed ``v`` (which it already removes), for every wind direction and ground
    velocity up to 3 m/s; and it is not far above the worst of them (the margin and a factor of two)."""
    from pathlib import Path

    from companion.config import CompanionConfig, load_vehicle
    from companion.estimation.disturbance import WindCap
    from companion.maths.vehicle import drag_per_mass

    veh = load_vehicle(Path(__file__).resolve().parents[1] / f"config/{vehicle_file}.yaml")
    ec = CompanionConfig().estimator
    d = drag_per_mass(veh)
    weight = veh.mass_kg * 9.80665
    cap = WindCap(veh.mass_kg, d.rotor_1_s, max(d.body_linear_1_s[:2]), max(d.body_quadratic_1_m[:2]),
                  ec.wind_max_m_s, ec.disturbance_margin_mg * weight)

    def drag(vx: float, vy: float) -> tuple[float, float]:  # N, the vehicle file's model, level
        kl, kb, cq = d.rotor_1_s, d.body_linear_1_s, d.body_quadratic_1_m
        m = veh.mass_kg
        return (m * ((kl + kb[0]) * vx + cq[0] * abs(vx) * vx), m * ((kl + kb[1]) * vy + cq[1] * abs(vy) * vy))

    worst = 0.0
    for sp in (0.0, 1.0, 3.0):
        for a in range(0, 360, 15):
            vx, vy = sp * math.cos(math.radians(a)), sp * math.sin(math.radians(a))
            for b in range(0, 360, 15):
                wx, wy = ec.wind_max_m_s * math.cos(math.radians(b)), ec.wind_max_m_s * math.sin(math.radians(b))
                fa, fg = drag(vx - wx, vy - wy), drag(vx, vy)
                need = math.hypot(fa[0] - fg[0], fa[1] - fg[1])
                assert need <= cap.at(vx, vy) + 1e-9, (sp, a, b)
                worst = max(worst, need)
    assert cap.at(0.0, 0.0) < 2.0 * worst + ec.disturbance_margin_mg * weight
