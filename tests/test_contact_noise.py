"""Session 11: the contact modes' forces kept above the wind's noise, the integrals that break static friction,
the wall normal from the motion when there is no moment estimate, the forgetting wall-yaw mean and the face the
contact squared. Pure-core unit tests (no simulator)."""

from __future__ import annotations

import math
import random
from pathlib import Path

import pytest

from companion.config import ApproachConfig, CompanionConfig, SlideConfig, load_vehicle
from companion.contact.approach_helpers import CircularMean, wall_normal_from_yaw
from companion.contact.wall_line import line_from
from companion.estimation.disturbance import WorldDisturbance
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_from_euler, q_rotate_inv
from companion.maths.vehicle import GRAVITY_M_S2, thrust_curve
from companion.modes.approach import PUSH_TOUCHING_BOUND, Approach
from companion.modes.interface import ModeInputs
from companion.modes.shaper import KinState
from companion.modes.slide import Slide
from companion.types import AttitudeCommand

ROOT = Path(__file__).resolve().parents[1]
VEH = load_vehicle(ROOT / "config/x8_coaxial.yaml")
CURVE = thrust_curve(VEH)
W = VEH.mass_kg * GRAVITY_M_S2
DT = 0.004
Z = -1.5
Q0 = (1.0, 0.0, 0.0, 0.0)
V0 = (0.0, 0.0, 0.0)
P_AT_WALL = (1.6, 0.0, Z)  # the wall is the plane x = 2; the +x face (0.4 m ahead) touches it


def hover_cmd(q=Q0) -> AttitudeCommand:
    return AttitudeCommand(q, CURVE.normalized(W), W, 0.0)


def est_ned(f_ned, q=Q0, moment_valid: bool = True, t: float = 0.0) -> WrenchEstimate:
    f = q_rotate_inv(q, f_ned)
    return WrenchEstimate(t, f, V0, f, V0, V0, W, "esc" if moment_valid else "command", True, True, moment_valid)


def step(ctrl, t, p, v=V0, q=Q0, est=None, f_noise_n=0.0, wall=None):
    return ctrl.update(t, ModeInputs(DT, p, v, q, V0, est, wall, f_noise_n=f_noise_n)).diag


# ------------------------------------------------------------------ the contact modes' free-air force noise
def test_sigma_contact_grows_with_the_gusts_a_held_disturbance_no_longer_follows() -> None:
    """White noise alone: sigma_contact_h is the free-flight residual's std. A gust (a force varying over
    seconds, which the 0.5 s disturbance follows and so hides from the residual) adds to it."""
    rng = random.Random(3)

    def sigmas(gust_n: float) -> tuple[float, float]:
        d = WorldDisturbance(0.5, 0.0, 10.0)
        d.start((2.0, 0.0, 0.0))
        t = 0.0
        for _ in range(int(60.0 / DT)):
            t += DT
            fx = 2.0 + gust_n * math.sin(2.0 * math.pi * t / 8.0) + rng.gauss(0.0, 0.2)
            d.learn(DT, est_ned((fx, rng.gauss(0.0, 0.2), 0.0), t=t), Q0)
        return d.sigma_hv()[0], d.sigma_contact_h()

    sh0, sc0 = sigmas(0.0)
    assert sh0 == pytest.approx(0.2, rel=0.15) and sc0 == pytest.approx(sh0, rel=0.1)
    sh1, sc1 = sigmas(1.0)
    assert sh1 < 0.35  # the residual hides most of the gust ...
    assert sc1 > 2.5 * sh1 and sc1 == pytest.approx(1.0, rel=0.35)  # ... the held disturbance does not


def test_touch_and_push_keep_above_the_noise() -> None:
    """3 N along n is a touch on the X8 (f_touch 2 N) in calm air; with 2 N of free-air force noise the touch
    needs 2.5 x 2 N and the push bound grows to 5 x 2 N."""
    c = ApproachConfig()
    est = est_ned((-3.0, 0.0, 0.0))
    for f_noise, touching in ((0.0, True), (2.0, False)):
        a = Approach(VEH, c)
        a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
        d = None
        for k in range(1, 50):
            d = step(a, k * DT, P_AT_WALL, est=est, f_noise_n=f_noise)
        assert a.touching is touching, f_noise
        assert a.f_touch_eff_n == pytest.approx(max(a.f_touch_n, c.touch_noise_sigma * f_noise))
        assert a.f_push_eff_n == pytest.approx(max(a.f_push_max_n, c.push_noise_sigma * f_noise))
        assert d.status == ("touching" if touching else "approaching")


def test_a_force_while_moving_off_the_wall_is_no_touch_and_the_push_grows() -> None:
    """1.5 touch forces along n: at rest a touch; moving off the wall at 0.5 m/s (more than twice v_app) none, the
    status stays approaching and the push integral grows to its bound (a held wind's error read as a touch had
    turned it off, and the error blew a light quad 2 m back from a pole, "touching" all the way)."""
    c = ApproachConfig()
    v_off = (-0.5, 0.0, 0.0)  # n = (-1, 0): off the wall
    for v, touching in ((V0, True), (v_off, False)):
        a = Approach(VEH, c)
        a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
        est = est_ned((-1.5 * a.f_touch_n, 0.0, 0.0))
        d = None
        for k in range(1, int(4 * c.push_integral_tau_s / DT)):
            d = step(a, k * DT, P_AT_WALL, v=v, est=est)
        assert a.touching is touching
        assert d.status == ("touching" if touching else "approaching")
        if not touching:
            assert d.F_ned[0] == pytest.approx(a.f_push_max_n, rel=0.02)


def test_slide_presses_above_the_noise_with_its_bound_in_proportion() -> None:
    c = SlideConfig()
    s = Slide(VEH, c)
    wall = line_from(math.pi, -2.0, confidence=1.0)
    assert s.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), wall, 1)
    step(s, DT, P_AT_WALL, wall=wall)
    assert s.f_contact_eff_n == pytest.approx(s.f_contact_n) and s.f_n_max_eff_n == pytest.approx(s.f_n_max_n)
    step(s, 2 * DT, P_AT_WALL, wall=wall, f_noise_n=2.0)
    assert s.f_contact_eff_n == pytest.approx(c.contact_noise_sigma * 2.0)
    assert s.f_n_max_eff_n == pytest.approx(c.contact_noise_sigma * 2.0 * c.f_n_max_mg / c.f_contact_mg)
    k = c.contact_noise_sigma * 2.0 / s.f_contact_n  # the press over calm air's
    assert s.f_t_int_max_eff_n == pytest.approx(k * s.f_t_int_max_n)
    assert s.f_dist_max_eff_n == pytest.approx(k * s.f_dist_max_n)


def test_slide_with_no_calm_air_press_keeps_its_tangential_bounds_in_the_noise() -> None:
    """f_contact_mg 0 (a valid setting): the noise floor's press has nothing to scale the tangential bounds
    from, so they stay (no division by zero)."""
    c = SlideConfig(f_contact_mg=0.0)
    s = Slide(VEH, c)
    wall = line_from(math.pi, -2.0, confidence=1.0)
    assert s.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), wall, 1)
    step(s, DT, P_AT_WALL, wall=wall, f_noise_n=2.0)
    assert s.f_contact_eff_n == pytest.approx(c.contact_noise_sigma * 2.0)
    assert s.f_t_int_max_eff_n == pytest.approx(s.f_t_int_max_n)
    assert s.f_dist_max_eff_n == pytest.approx(s.f_dist_max_n)


def test_slide_stalled_by_the_friction_of_a_noise_floor_press_pulls_beyond_calm_airs_bound() -> None:
    """Pressing with 5 x 2 N of noise (2.5 x calm air's 4 N) and held still by that press's friction: the
    tangential integral grows past calm air's bound (the friction grew with the press), to the press's."""
    c = SlideConfig()
    s = Slide(VEH, c)
    wall = line_from(math.pi, -2.0, confidence=1.0)
    assert s.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), wall, 1)
    f_press = c.contact_noise_sigma * 2.0
    est = est_ned((-f_press, -0.6 * f_press, 0.0))  # the wall's push and mu 0.6 friction against +t
    for k in range(1, int(20.0 / DT)):
        step(s, k * DT, P_AT_WALL, est=est, wall=wall, f_noise_n=2.0)
    assert s._i_t * s.s > 1.5 * s.f_t_int_max_n
    assert abs(s._i_t) <= s.f_t_int_max_eff_n + 1e-9


# ------------------------------------------------------------------ integrals against static friction
def test_approach_tangential_integral_grows_while_stuck_and_is_bounded() -> None:
    """Touching and held still (static friction): the tangential force grows from the velocity loop's
    m kv v_tan to at most m (kv v_tan + PUSH_TOUCHING_BOUND f_push / m), within m a_max; with the integral off it stays. (The stall
    reversal off.)"""
    c = ApproachConfig(stall_s=0.0)
    est = est_ned((-4.0, 0.0, 0.0))

    def f_tan(cfg, seconds):
        a = Approach(VEH, cfg)
        a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)  # slides toward +y
        d = None
        for k in range(1, int(seconds / DT)):
            d = step(a, k * DT, P_AT_WALL, est=est)
        return d.F_ned[1]

    m = VEH.mass_kg
    loop = m * c.kv_1_s * c.v_tan_m_s
    assert f_tan(ApproachConfig(push_integral_tau_s=0.0, stall_s=0.0), 4.0) == pytest.approx(loop, rel=0.05)
    f1, f8 = f_tan(c, 1.5), f_tan(c, 8.0)
    assert loop * 1.5 < f1 < f8
    # touching, the tangential integral may go as far as the push (the friction grows with the press), within a_max
    assert f8 == pytest.approx(min(loop + PUSH_TOUCHING_BOUND * c.f_push_max_mg * W, m * c.a_max_m_s2), rel=0.05)


def test_slide_tangential_integral_grows_while_stalled_and_is_bounded() -> None:
    c = SlideConfig()
    wall = line_from(math.pi, -2.0, confidence=1.0)  # n = (-1, 0), t = (0, -1)

    def f_t(cfg, seconds):
        s = Slide(VEH, cfg)
        assert s.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), wall, -1)  # along -t = +y
        d = None
        for k in range(1, int(seconds / DT)):
            d = step(s, k * DT, P_AT_WALL, est=est_ned((-4.0, 0.0, 0.0)), wall=wall)
        return d.f_t

    off = f_t(SlideConfig(t_integral_tau_s=0.0), 10.0)
    on = f_t(c, 10.0)
    # held at the start: the position term is at its bound, the speed term at v_slide; the integral adds its bound
    assert abs(on) - abs(off) == pytest.approx(c.f_t_int_max_mg * W, rel=0.05)
    assert on * off > 0.0


# ------------------------------------------------------------------ the wall's line from the motion (no moment)
def test_kinematic_normal_without_a_moment_estimate() -> None:
    """No moment estimate (ESC torques absent): the yaw mean is the vehicle's own held yaw, so APPROACH
    learns the wall from the touching path instead. The activation normal is 20 deg off; pressed on the wall
    x = 2 and moving along it (+y), the chord gives the true normal (-1, 0), and ready waits for it."""
    c = ApproachConfig()
    a = Approach(VEH, c)
    err = math.radians(20.0)
    n_act = (-math.cos(err), math.sin(err))
    q = q_from_euler(0.0, 0.0, -err)  # square to the activation normal
    assert a.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), n_act, -1)
    est = est_ned((-4.0, 0.0, 0.0), q, moment_valid=False)
    v = (0.0, 0.1, 0.0)
    p = P_AT_WALL
    d = None
    travel = c.kin_travel_cage * 0.5 * VEH.cage.size_m[0]
    t = 0.0
    while p[1] < 0.9 * travel:
        t += DT
        p = (p[0], p[1] + v[1] * DT, Z)
        d = step(a, t, p, v, q, est)
        assert d.status != "ready"
        assert a.kin_normal is None
    for _ in range(int(0.2 * travel / 0.1 / DT)):
        t += DT
        p = (p[0], p[1] + v[1] * DT, Z)
        d = step(a, t, p, v, q, est)
    assert a.kin_normal == pytest.approx((-1.0, 0.0), abs=1e-6)
    assert a.wall_normal() == pytest.approx((-1.0, 0.0), abs=1e-6)
    assert d.wall_yaw == pytest.approx(0.0, abs=1e-6)  # the +x face square to it


def test_kinematic_normal_is_not_refitted_over_the_turn_it_commands() -> None:
    """The kinematic line in (the test above: the true normal, 20 deg from the yaw the vehicle holds), the yaw
    target turns 20 deg; while the vehicle turns to it (20 deg/s) pressed on the wall, its centre moves off the
    wall (a box turning from a corner onto its face) and that bent path is no wall: the line stays, and a fresh
    stretch starts once the turn is over (seed 1's r028: a refit over such a turn put the line 21 deg off)."""
    c = ApproachConfig()
    a = Approach(VEH, c)
    err = math.radians(20.0)
    n_act = (-math.cos(err), math.sin(err))
    q = q_from_euler(0.0, 0.0, -err)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), n_act, -1)
    v = (0.0, 0.1, 0.0)
    p, t = P_AT_WALL, 0.0
    travel = c.kin_travel_cage * 0.5 * VEH.cage.size_m[0]
    while a.kin_normal is None and t < 20.0:
        t += DT
        p = (p[0], p[1] + v[1] * DT, Z)
        step(a, t, p, v, q, est_ned((-4.0, 0.0, 0.0), q, moment_valid=False))
    assert a.kin_normal == pytest.approx((-1.0, 0.0), abs=1e-6)
    rate = math.radians(20.0)
    yaw = -err
    while yaw < -math.radians(1.0):
        t += DT
        yaw += rate * DT
        qy = q_from_euler(0.0, 0.0, yaw)
        p = (p[0] - 0.3 * rate * DT, p[1] + v[1] * DT, Z)  # 0.1 m off the wall over the turn: no wall line
        a.update(t, ModeInputs(DT, p, v, qy, (0.0, 0.0, rate), est_ned((-4.0, 0.0, 0.0), qy, moment_valid=False),
                               None))
        assert a.kin_normal == pytest.approx((-1.0, 0.0), abs=1e-6)
    assert len(a._kin_pts) <= 1  # the turning path was not kept
    q0 = q_from_euler(0.0, 0.0, 0.0)
    for _ in range(int(2.5 * travel / 0.1 / DT)):  # square, sliding on: a new stretch along the wall
        t += DT
        p = (p[0], p[1] + v[1] * DT, Z)
        step(a, t, p, v, q0, est_ned((-4.0, 0.0, 0.0), q0, moment_valid=False))
    assert a.kin_normal == pytest.approx((-1.0, 0.0), abs=1e-6)


def test_kinematic_normal_not_used_with_a_moment_estimate() -> None:
    a = Approach(VEH)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    est = est_ned((-4.0, 0.0, 0.0))
    p = P_AT_WALL
    for k in range(1, 1500):
        p = (p[0] + 0.02 * DT, p[1] + 0.1 * DT, Z)  # a chord 11 deg off the wall
        step(a, k * DT, p, (0.02, 0.1, 0.0), Q0, est)
    assert a.moment_ok and a.kin_normal is not None  # learned, but the yaw mean's normal is the one used
    assert a.wall_normal() == pytest.approx((-1.0, 0.0), abs=1e-6)


def test_kinematic_normal_rejects_a_chord_far_off_the_activation_normal() -> None:
    c = ApproachConfig()
    a = Approach(VEH, c)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    est = est_ned((-4.0, 0.0, 0.0), moment_valid=False)
    p = P_AT_WALL
    for k in range(1, 2000):
        p = (p[0] - 0.1 * DT, p[1] + 0.05 * DT, Z)  # away from the wall: the chord is 63 deg off
        step(a, k * DT, p, (-0.1, 0.05, 0.0), Q0, est)
    assert a.kin_normal is None


# ------------------------------------------------------------------ the wall-yaw mean and the squared face
def test_forgetting_mean_follows_the_recent_yaw() -> None:
    keep = math.exp(-DT / 1.0)
    f, plain = CircularMean(), CircularMean()
    for _ in range(int(1.0 / DT)):
        f.add_forgetting(0.0, DT, keep)
        plain.add(0.0, DT)
    for _ in range(int(3.0 / DT)):
        f.add_forgetting(math.radians(30.0), DT, keep)
        plain.add(math.radians(30.0), DT)
    assert math.degrees(f.mean()) == pytest.approx(30.0, abs=1.0)
    assert math.degrees(plain.mean()) == pytest.approx(22.5, abs=0.5)
    assert f.total_weight == pytest.approx(plain.total_weight)


def test_face_the_contact_squared_is_taken() -> None:
    """The +x face was chosen for a normal 43 deg off; the contact turned the vehicle until its -y face lay
    flush (yaw 80 deg): the wall normal is the -y face's."""
    a = Approach(VEH)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    assert a.face == "+x"
    yaw = math.radians(80.0)
    q = q_from_euler(0.0, 0.0, yaw)
    est = est_ned((-4.0, 0.0, 0.0), q)
    for k in range(1, 1000):
        step(a, k * DT, P_AT_WALL, V0, q, est)
    assert a.face == "-y"
    assert a.wall_normal() == pytest.approx(wall_normal_from_yaw(yaw, "-y"), abs=1e-6)


def test_kinematic_normal_forgets_the_stretchs_first_wobble() -> None:
    """The touch began with the vehicle 5 cm off the wall (the touch force came before the face was on it), closing
    in over the first 10 cm; the chord of the last kin_travel of the path, not of the whole stretch, gives the
    wall (the whole stretch's chord is 5 deg off)."""
    c = ApproachConfig()
    a = Approach(VEH, c)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    est = est_ned((-4.0, 0.0, 0.0), moment_valid=False)
    t, y = 0.0, 0.0
    while y < 0.1:  # the wobble: x dips by 5 cm and comes back
        t += DT
        y += 0.1 * DT
        step(a, t, (P_AT_WALL[0] - 0.05 * (1.0 - y / 0.1), y, Z), (0.0, 0.1, 0.0), Q0, est)
    while y < 0.1 + 2.0 * c.kin_travel_cage * 0.5 * VEH.cage.size_m[0]:
        t += DT
        y += 0.1 * DT
        step(a, t, (P_AT_WALL[0], y, Z), (0.0, 0.1, 0.0), Q0, est)
    assert a.kin_normal == pytest.approx((-1.0, 0.0), abs=0.02)


def test_kinematic_normal_ignores_a_vehicle_drifting_off_the_wall() -> None:
    """Still 'touching' (the force inside the release band or a gust's) but drifting off the wall at 0.15 m/s
    along n: the path (20 deg off the wall, inside kin_max_dev) is no chord of the wall."""
    a = Approach(VEH)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    est = est_ned((-4.0, 0.0, 0.0), moment_valid=False)
    v = (-0.15, 0.15 / math.tan(math.radians(20.0)), 0.0)  # 0.15 m/s off the wall, the path 20 deg off it
    p = P_AT_WALL
    for k in range(1, 1500):
        p = (p[0] + v[0] * DT, p[1] + v[1] * DT, Z)
        step(a, k * DT, p, v, Q0, est)
    assert a.touching and a.kin_normal is None


# ------------------------------------------------------------------ the way back to the wall
def test_the_way_back_is_faster_far_from_the_contact_and_slow_near_it() -> None:
    """Wall x = 2 (the contact point on it), n = (-1, 0), the X8's face 0.4 m ahead of its centre: 1.1 m from
    the plane the speed reference is v_far; within slow_gap_cage cage half sizes, v_app; without the contact
    point (an APPROACH after a SLIDE reset), v_app everywhere."""
    c = ApproachConfig()
    m = VEH.mass_kg

    def push(x: float, cp, n: int = 40) -> float:
        a = Approach(VEH, c)
        a.activate(0.0, KinState((x, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1, contact_point_xy=cp)
        d = None
        for k in range(1, n):  # past the bumpless blend, before the push integral grows
            d = step(a, k * DT, (x, 0.0, Z))
        return d.F_ned[0]

    # far out: no push integral (it runs in the slow zone only), so the blend may take its time
    # (the velocity loop's demand, within the push bound)
    assert push(0.5, (2.0, 0.0), 300) == pytest.approx(min(m * c.kv_1_s * c.v_far_m_s, c.f_push_max_mg * W), rel=0.02)
    assert push(0.5, (2.0, 0.0), 300) > 1.5 * push(0.5, None)
    assert push(1.5, (2.0, 0.0)) == pytest.approx(m * c.kv_1_s * c.v_app_m_s, rel=0.15)
    assert push(0.5, None) == pytest.approx(m * c.kv_1_s * c.v_app_m_s, rel=0.15)


def test_held_short_of_the_slow_zone_the_way_back_pushes_on_to_the_bound() -> None:
    """Held still (a wind error the held estimate leaves) 5 cm outside the slow zone, where the speed asked is
    v_app + 0.05: the push integral runs there too and the push grows to its bound within a few seconds, instead
    of staying at the velocity loop's kv (v_app + 0.05) (seed 1's r144: 15 s held 0.3 m short, never touching);
    while the vehicle makes its speed, nothing is integrated outside the slow zone."""
    c = ApproachConfig()
    m = VEH.mass_kg
    slow = c.slow_gap_cage * 0.5 * VEH.cage.size_m[0]
    x = 2.0 - 0.5 * VEH.cage.size_m[0] - slow - 0.05
    a = Approach(VEH, c)
    a.activate(0.0, KinState((x, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1, contact_point_xy=(2.0, 0.0))
    d = None
    for k in range(1, int(4.0 / DT)):
        d = step(a, k * DT, (x, 0.0, Z))
    assert m * c.kv_1_s * (c.v_app_m_s + 0.05) < 0.8 * c.f_push_max_mg * W  # the velocity loop alone: short of it
    assert d.F_ned[0] == pytest.approx(c.f_push_max_mg * W, rel=0.02)
    b = Approach(VEH, c)
    v_ref = c.v_app_m_s + 0.05
    b.activate(0.0, KinState((x, 0.0, Z), (v_ref, 0.0, 0.0), Q0), hover_cmd(), (-1.0, 0.0), 1,
               contact_point_xy=(2.0, 0.0))
    for k in range(1, int(1.0 / DT)):  # making the speed asked: no integral
        step(b, k * DT, (x, 0.0, Z), (v_ref, 0.0, 0.0))
    assert b._i_n == 0.0


def test_the_way_back_is_fast_far_along_the_plane_from_the_contact_point_too() -> None:
    """1 m along the plane from the contact point, the face 1.1 m short of the plane: the way back is as fast as
    straight in front of it (the slow zone takes the plane itself; the surface the normal's uncertainty allows
    there, 0.6 m nearer, held seed 1's r074 at v_app for 7.4 s), and slow within the slow zone."""
    c = ApproachConfig()
    m = VEH.mass_kg

    def push(x: float, y: float, n: int) -> float:
        a = Approach(VEH, c, plane_tilt_rad=math.atan(CompanionConfig().impact.mu_max))
        a.activate(0.0, KinState((x, y, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1, contact_point_xy=(2.0, 0.0))
        d = None
        for k in range(1, n):
            d = step(a, k * DT, (x, y, Z))
        return d.F_ned[0]

    assert push(0.5, 1.0, 300) == pytest.approx(push(0.5, 0.0, 300), rel=1e-6)
    assert push(0.5, 1.0, 300) == pytest.approx(min(m * c.kv_1_s * c.v_far_m_s, c.f_push_max_mg * W), rel=0.02)
    assert push(1.5, 1.0, 40) == pytest.approx(m * c.kv_1_s * c.v_app_m_s, rel=0.15)


def test_face_the_contact_squared_is_taken_without_a_moment_estimate() -> None:
    """No moment estimate (ESC telemetry slow): the yaw target holds the measured yaw, so a yaw mean 80 deg from
    the chosen face's square yaw is the wall's turn, not the vehicle's own: the -y face is taken, and the
    tangential speed integral built up along the old tangent is dropped."""
    a = Approach(VEH)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    yaw = math.radians(80.0)
    q = q_from_euler(0.0, 0.0, yaw)
    est = est_ned((-4.0, 0.0, 0.0), q, moment_valid=False)
    for k in range(1, 1000):
        step(a, k * DT, P_AT_WALL, V0, q, est)
    assert a.face == "-y"
    # held at the yaw the face was chosen for: the face stays
    b = Approach(VEH)
    assert b.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    est0 = est_ned((-4.0, 0.0, 0.0), Q0, moment_valid=False)
    for k in range(1, 1000):
        step(b, k * DT, P_AT_WALL, V0, Q0, est0)
    assert b.face == "+x"


def _approach_after_retreat(cp=(2.0, 0.0)) -> Approach:
    a = Approach(VEH)
    assert a.activate(0.0, KinState((0.8, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1, contact_point_xy=cp)
    return a


def test_approach_passes_a_narrow_obstacle_that_slipped_past_the_face() -> None:
    """Touching a pole (wall x = 2 for the face), then the pole slips past the face's side and nothing pushes:
    moving on toward where it was, a cage half size beyond the last touching position, APPROACH reports
    passed (the mode manager resumes the mission) long before its time limit; short of that it keeps touching."""
    c = ApproachConfig()
    gap = c.pass_gap_cage * 0.5 * VEH.cage.size_m[0]
    a = _approach_after_retreat()
    t = 0.0
    for _ in range(200):  # pressed on the obstacle
        t += DT
        d = step(a, t, P_AT_WALL, V0, Q0, est_ned((-4.0, 0.0, 0.0)))
    assert d.status == "touching"
    x = P_AT_WALL[0]
    while x < P_AT_WALL[0] + 0.9 * gap:  # the obstacle is gone: free air, creeping on along -n
        t += DT
        x += 0.1 * DT
        d = step(a, t, (x, 0.0, Z), (0.1, 0.0, 0.0), Q0, est_ned((0.0, 0.0, 0.0)))
        assert d.status == "touching", x
    while x < P_AT_WALL[0] + 1.1 * gap:
        t += DT
        x += 0.1 * DT
        d = step(a, t, (x, 0.0, Z), (0.1, 0.0, 0.0), Q0, est_ned((0.0, 0.0, 0.0)))
    assert d.status == "passed"
    assert t < 0.5 * c.timeout_s


def test_a_touch_short_of_the_contact_points_plane_does_not_make_the_obstacle_pass() -> None:
    """A gust read as a touch a quarter metre before the wall (the face short of the contact point's plane), then
    free air on toward the wall: a cage half size beyond that "touch" the face has only reached the plane, so
    APPROACH keeps approaching (the wall is still ahead); only with the face a cage half size beyond the plane too
    (nothing there after all) is it passed."""
    c = ApproachConfig()
    gap = c.pass_gap_cage * 0.5 * VEH.cage.size_m[0]
    a = _approach_after_retreat()  # contact point (2, 0): the face's plane is at x = P_AT_WALL[0]
    t, x = 0.0, P_AT_WALL[0] - 0.25
    for _ in range(100):  # the gust: a force along n, the face 0.25 m short of the plane
        t += DT
        d = step(a, t, (x, 0.0, Z), V0, Q0, est_ned((-4.0, 0.0, 0.0)))
    assert d.status == "touching"
    x_touch = x
    while x < P_AT_WALL[0] + 0.9 * gap:
        t += DT
        x += 0.1 * DT
        d = step(a, t, (x, 0.0, Z), (0.1, 0.0, 0.0), Q0, est_ned((0.0, 0.0, 0.0)))
        assert d.status != "passed", x
    assert x - x_touch > 1.1 * gap  # the old rule (beyond the last touch alone) would have passed long before
    while x < P_AT_WALL[0] + 1.1 * gap:
        t += DT
        x += 0.1 * DT
        d = step(a, t, (x, 0.0, Z), (0.1, 0.0, 0.0), Q0, est_ned((0.0, 0.0, 0.0)))
    assert d.status == "passed"


def test_approach_with_nothing_at_the_contact_point_reports_passed_beyond_its_plane() -> None:
    """Before any touch: the face a cage half size beyond the contact point's plane (the obstacle the impact
    found is not there) is passed; the face just short of the plane is still approaching. Without a contact
    point (an APPROACH after a SLIDE reset) only the travel limit applies."""
    c = ApproachConfig()
    gap = c.pass_gap_cage * 0.5 * VEH.cage.size_m[0]
    face = 0.5 * VEH.cage.size_m[0]
    zero = est_ned((0.0, 0.0, 0.0))
    for cp, x, expect in (((2.0, 0.0), 2.0 - face + 0.9 * gap, "approaching"),
                          ((2.0, 0.0), 2.0 - face + 1.1 * gap, "passed"),
                          (None, 2.0 - face + 1.1 * gap, "approaching")):
        a = _approach_after_retreat(cp)
        d = step(a, DT, (x, 0.0, Z), V0, Q0, zero)
        assert d.status == expect, (cp, x)


def test_the_contact_points_plane_is_as_uncertain_as_the_normal_away_from_the_contact_point() -> None:
    """Before any touch, 0.6 m along the plane from the contact point: a surface through the contact point turned
    by the normal's uncertainty (atan(mu_max), the friction cone the impulse lies in) may stand 0.6 tan of it
    beyond the plane there, so the face a cage half size beyond the plane is not passed yet, only that much farther
    on (the wall 37 deg off its estimate that seed 1's r167 went around before reaching it). At the contact point
    itself the plane is exact (the test above). The slow zone and the wind learning take the surface nearer by
    the same amount."""
    c = ApproachConfig()
    gap = c.pass_gap_cage * 0.5 * VEH.cage.size_m[0]
    face = 0.5 * VEH.cage.size_m[0]
    tilt = 0.6 * math.tan(math.atan(CompanionConfig().impact.mu_max))
    zero = est_ned((0.0, 0.0, 0.0))
    for x, expect in ((2.0 - face + 1.1 * gap, "approaching"), (2.0 - face + gap + 0.9 * tilt, "approaching"),
                      (2.0 - face + gap + 1.1 * tilt, "passed")):
        a = Approach(VEH, c, plane_tilt_rad=math.atan(CompanionConfig().impact.mu_max))
        assert a.activate(0.0, KinState((0.8, 0.6, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1,
                          contact_point_xy=(2.0, 0.0))
        d = step(a, DT, (x, 0.6, Z), V0, Q0, zero)
        assert d.status == expect, x
    # learning: clear only with the face learn_gap beyond the nearer surface
    learn = c.learn_gap_cage * 0.5 * VEH.cage.size_m[0]
    for x, clear in ((2.0 - face - learn - 0.9 * tilt, False), (2.0 - face - learn - 1.1 * tilt, True)):
        a = Approach(VEH, c, plane_tilt_rad=math.atan(CompanionConfig().impact.mu_max))
        assert a.activate(0.0, KinState((x, 0.6, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1,
                          contact_point_xy=(2.0, 0.0))
        assert a.clear is clear, x


def test_kinematic_normal_fits_a_wobbling_path_and_survives_dips_in_the_press() -> None:
    """A light vehicle in gusts: pressed on the wall x = 2 and moving along it, its path wobbles by 2 cm (a
    period of a fifth of kin_travel) and every other 0.2 s the press dips below the touch force (still touching).
    The fitted line gives the wall within 2 deg; the dips neither restart the stretch nor feed it."""
    c = ApproachConfig()
    a = Approach(VEH, c)
    assert a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), -1)
    L = c.kin_travel_cage * 0.5 * VEH.cage.size_m[0]
    pressed = est_ned((-4.0, 0.0, 0.0), moment_valid=False)
    f_touch = a.touch_force_n(0.0)
    dip = est_ned((-0.8 * f_touch, 0.0, 0.0), moment_valid=False)  # inside the release band: touching, not pressed
    t, y = 0.0, 0.0
    worst = 0.0
    while y < 3.0 * L:
        t += DT
        y += 0.1 * DT
        x = P_AT_WALL[0] - 0.02 * math.sin(2.0 * math.pi * y / (0.2 * L))
        step(a, t, (x, y, Z), (0.0, 0.1, 0.0), Q0, dip if int(t / 0.2) % 2 else pressed)
        assert a.touching
        if y > 1.2 * L:
            assert a.kin_normal is not None
            worst = max(worst, abs(math.degrees(math.atan2(a.kin_normal[1], -a.kin_normal[0]))))
    assert worst < 2.0


def test_approach_does_not_pass_an_obstacle_that_still_presses_on_the_cage() -> None:
    """Beyond the last touch along n but something pushes on the cage in another direction (a branch the cage
    slipped under presses it down): not passed, APPROACH keeps on (its time limit then sends the vehicle around)."""
    c = ApproachConfig()
    gap = c.pass_gap_cage * 0.5 * VEH.cage.size_m[0]
    a = _approach_after_retreat()
    t = 0.0
    for _ in range(200):
        t += DT
        step(a, t, P_AT_WALL, V0, Q0, est_ned((-4.0, 0.0, 0.0)))
    x = P_AT_WALL[0]
    while x < P_AT_WALL[0] + 1.5 * gap:
        t += DT
        x += 0.1 * DT
        d = step(a, t, (x, 0.0, Z), (0.1, 0.0, 0.0), Q0, est_ned((0.0, 0.0, 4.0)))
        assert d.status == "touching", x
