"""RETREAT / APPROACH / SLIDE / RESUME command laws (companion.modes.retreat, approach, slide, resume): signs, bounds, bumpless, NaN."""

from __future__ import annotations

import math
import random
import time
from pathlib import Path

import pytest

from companion.config import ApproachConfig, Mission, ResumeConfig, RetreatConfig, SlideConfig, Waypoint, load_vehicle
from companion.estimation.wrench import WrenchEstimate
from companion.control.force import attitude_from_force
from companion.mission.reference import MissionReference, RefSample, hold_sample
from companion.maths.rotations import q_conj, q_from_euler, q_mul, q_rotate, q_rotate_inv, tilt_rad, wrap_pi
from companion.types import AttitudeCommand
from companion.modes.approach import Approach
from companion.modes.interface import ModeInputs, ModeStatus
from companion.modes.rejoin import closest_point_on_path
from companion.modes.resume import Resume
from companion.modes.retreat import Retreat
from companion.modes.shaper import KinState, heading_of
from companion.modes.slide import Slide, slide_direction
from companion.maths.vehicle import GRAVITY_M_S2, thrust_curve
from companion.contact.wall_line import line_from

ROOT = Path(__file__).resolve().parents[1]
VEH = load_vehicle(ROOT / "config/x8_coaxial.yaml")
CURVE = thrust_curve(VEH)
M = VEH.mass_kg
W = M * GRAVITY_M_S2
DT = 0.004
Z = -1.5
Q0 = (1.0, 0.0, 0.0, 0.0)
V0 = (0.0, 0.0, 0.0)

# wall: the plane x = 2 (north of the vehicle); n from the wall into the vehicle = (-1, 0)
WALL = line_from(math.pi, -2.0, confidence=0.75)  # n·p = d: -x = -2; below slide.trust_confidence
P_AT_WALL = (1.6, 0.0, Z)  # +x face (0.4 m ahead of the centre) touching


def hover_cmd(q=Q0, thrust=W) -> AttitudeCommand:
    return AttitudeCommand(q, CURVE.normalized(thrust), thrust, 0.0)


def est_ned(f_ned, q=Q0) -> WrenchEstimate:
    f = q_rotate_inv(q, f_ned)
    return WrenchEstimate(0.0, f, V0, f, V0, V0, W, "esc", True, True)


def q_angle(a, b) -> float:
    d = q_mul(q_conj(a), b)
    return 2.0 * math.acos(min(1.0, abs(d[0])))


def law(ctrl, t, dt, p, v, q, w, est=None, wall=None):
    """One update through the mode interface: (command, the law's diag)."""
    out = ctrl.update(t, ModeInputs(dt, p, v, q, w, est, wall))
    return out.command, out.diag


def run(ctrl, n, p=P_AT_WALL, v=V0, q=Q0, est=None, wall=None, t0=0.0):
    out = None
    for k in range(1, n + 1):
        out = law(ctrl, t0 + k * DT, DT, p, v, q, V0, est, wall)
    return out


def make_slide(cfg=None, p=P_AT_WALL, v=V0, q=Q0, target=(1.0, 5.0), prev=None, wall=WALL):
    s = Slide(VEH, cfg or SlideConfig())
    assert s.activate(0.0, KinState(p, v, q), prev or hover_cmd(q), wall, slide_direction(wall.t_xy, p, target))
    return s


# --------------------------------------------------------------------------- SLIDE
def test_slide_pushes_into_wall_and_along_toward_target() -> None:
    # t = (-n_y, n_x) = (0, -1); the target is east (+y): the sliding direction is -t = +y
    s = make_slide()
    assert s.s == -1 and s.u == pytest.approx((0.0, 1.0)) and s.face == "+x"
    cmd, d = run(s, 250, est=est_ned((-4.0, 0.0, 0.0)), wall=WALL)  # 1 s pressed, not moving yet
    assert cmd is not None and d.status == "sliding"
    F = d.F_ned
    assert F[0] > 1.0  # into the wall (north)
    assert F[1] > 0.5  # along the wall toward the target (east)
    assert d.v_t_target == pytest.approx(-SlideConfig().v_slide_m_s * d.alpha_psi * d.alpha_n) and d.v_t_cmd < -0.1  # along t: negative
    # the attitude realizes F: body z along -F, the +x face square to the wall
    b3 = q_rotate(cmd.q_ned_frd, (0.0, 0.0, 1.0))
    nF = math.sqrt(sum(x * x for x in F))
    assert b3 == pytest.approx(tuple(-x / nF for x in F), abs=1e-9)
    assert abs(q_rotate(cmd.q_ned_frd, (0.0, 1.0, 0.0))[0]) < 1e-9  # heading 0: body y normal to north
    assert abs(heading_of(cmd.q_ned_frd)) < 1e-9
    assert cmd.thrust_n == pytest.approx(-F[2], rel=1e-9)  # level vehicle: T = F·(-b3_current)
    # the other way: target to the west
    s2 = make_slide(target=(1.0, -5.0))
    _, d2 = run(s2, 250, wall=WALL)
    assert s2.s == 1 and d2.F_ned[1] < -0.5 and d2.F_ned[0] > 1.0


def test_slide_wall_at_any_angle() -> None:
    for deg in (-150.0, -60.0, 0.0, 30.0, 90.0, 135.0):
        th = math.radians(deg)
        n, t = (math.cos(th), math.sin(th)), (-math.sin(th), math.cos(th))
        wall = line_from(th, 0.7, confidence=1.0)
        p = (0.7 * n[0] + 0.4 * n[0], 0.7 * n[1] + 0.4 * n[1], Z)
        target = (p[0] + 3.0 * t[0], p[1] + 3.0 * t[1])
        yaw = wrap_pi(math.atan2(-n[1], -n[0]) - math.radians(90.0))  # +y face toward the wall
        q = q_from_euler(0.0, 0.0, yaw)
        s = make_slide(p=p, q=q, target=target, wall=wall)
        assert s.face == "+y" and s.s == 1
        cmd, d = run(s, 300, p=p, q=q, wall=wall)
        F = d.F_ned
        assert F[0] * n[0] + F[1] * n[1] < -1.0  # into the wall
        assert F[0] * t[0] + F[1] * t[1] > 0.5  # toward the target
        assert abs(d.e_psi) < 1e-9


def test_tangential_speed_zero_when_yaw_error_large() -> None:
    c = SlideConfig()
    e = 0.5 * (c.psi_alpha_rad + c.psi_reset_rad)  # below the reset, above the alignment threshold
    q = q_from_euler(0.0, 0.0, e)
    s = make_slide(q=q)
    cmd, d = run(s, 500, q=q, wall=WALL)
    assert cmd is not None and d.status == "sliding"
    assert d.alpha_psi * d.alpha_n < SlideConfig().alpha_floor
    assert d.v_t_target == 0.0 and abs(d.v_t_cmd) < 1e-9 and abs(d.f_t) < 1e-6
    # normal channel eases off too (logistic in |e_psi|): smaller push than when aligned
    s_al = make_slide()
    _, d_al = run(s_al, 500, wall=WALL)
    assert d.d_ref_m > d_al.d_ref_m - 1e-9
    # no tangential motion before the wall is confident either (2.5.2)
    s_lc = make_slide(wall=line_from(math.pi, -2.0, confidence=0.1))
    _, d_lc = run(s_lc, 300, wall=line_from(math.pi, -2.0, confidence=0.1))
    assert d_lc.v_t_target == 0.0 and d_lc.v_t_cmd == 0.0


def test_asymmetric_smoothing() -> None:
    c = SlideConfig()
    s = make_slide(cfg=c)
    vs = []
    for k in range(1, 1001):
        _, d = law(s, k * DT, DT, P_AT_WALL, V0, Q0, V0, None, WALL)
        vs.append(abs(d.v_t_cmd))
    target = abs(d.v_t_target)
    t_rise = next(i for i, v in enumerate(vs) if v >= 0.632 * target) * DT
    assert t_rise == pytest.approx(c.tau_acc_s, abs=0.02)
    # yaw error (between the alignment threshold and the reset) -> target 0: decelerates with the
    # faster constant
    q = q_from_euler(0.0, 0.0, 0.5 * (c.psi_alpha_rad + c.psi_reset_rad))
    v_start = vs[-1]
    falls = []
    for k in range(1, 500):
        _, d = law(s, 4.0 + k * DT, DT, P_AT_WALL, V0, q, V0, None, WALL)
        falls.append(abs(d.v_t_cmd))
    t_fall = next(i for i, v in enumerate(falls) if v <= 0.368 * v_start) * DT
    assert t_fall == pytest.approx(c.tau_dec_s, abs=0.02)
    assert t_fall < 0.5 * t_rise


def test_tilt_and_thrust_bounds_for_extreme_inputs() -> None:
    rnd = random.Random(3)
    c = SlideConfig()
    for _ in range(200):
        p = tuple(rnd.uniform(-50.0, 50.0) for _ in range(3))
        v = tuple(rnd.uniform(-30.0, 30.0) for _ in range(3))
        q = q_from_euler(rnd.uniform(-1.2, 1.2), rnd.uniform(-1.2, 1.2), rnd.uniform(-3.1, 3.1))
        est = est_ned(tuple(rnd.uniform(-500.0, 500.0) for _ in range(3)), q)
        wall = line_from(rnd.uniform(-3.1, 3.1), rnd.uniform(-20.0, 20.0), confidence=rnd.random())
        for ctrl in (Slide(VEH, c), Retreat(VEH), Approach(VEH)):
            st = KinState(p, v, q)
            if isinstance(ctrl, Slide):
                ctrl.activate(0.0, st, hover_cmd(), wall, slide_direction(wall.t_xy, p, (0.0, 0.0)))
                max_tilt = c.max_tilt_rad
            elif isinstance(ctrl, Retreat):
                ctrl.activate(0.0, st, hover_cmd(), (p[0] + 0.4, p[1]), (rnd.uniform(-1, 1), rnd.uniform(-1, 1), 0.0))
                max_tilt = RetreatConfig().max_tilt_rad
            else:
                ctrl.activate(0.0, st, hover_cmd(), (rnd.uniform(-1, 1), rnd.uniform(-1, 1)), 1)
                max_tilt = ApproachConfig().max_tilt_rad
            for k in (1, 100):  # blended, then pure
                cmd, _ = law(ctrl, k * DT, DT, p, v, q, (5.0, -5.0, 5.0), est, wall)
                assert cmd is not None
                assert tilt_rad(cmd.q_ned_frd) <= max_tilt + 1e-9
                assert 0.0 <= cmd.thrust_n <= 0.9 * CURVE.max_thrust_n + 1e-9
                assert 0.0 <= cmd.thrust_norm <= 1.0
                assert all(math.isfinite(x) for x in cmd.q_ned_frd)


def test_nan_gives_none() -> None:
    s = make_slide()
    r = Retreat(VEH)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    a = Approach(VEH)
    a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    for ctrl in (s, r, a):
        assert law(ctrl, DT, DT, (math.nan, 0.0, Z), V0, Q0, V0, None, WALL)[0] is None
        assert law(ctrl, DT, DT, P_AT_WALL, (0.0, math.inf, 0.0), Q0, V0, None, WALL)[0] is None
        assert law(ctrl, DT, DT, P_AT_WALL, V0, (math.nan, 0.0, 0.0, 0.0), V0, None, WALL)[0] is None
        assert law(ctrl, DT, DT, P_AT_WALL, V0, Q0, (0.0, 0.0, math.nan), None, WALL)[0] is None
        assert law(ctrl, math.nan, DT, P_AT_WALL, V0, Q0, V0, None, WALL)[0] is None
        # a NaN estimate or wall is ignored, not propagated
        bad = WrenchEstimate(0.0, (math.nan,) * 3, V0, V0, V0, V0, W, "esc", True, True)
        cmd, _ = law(ctrl, 2 * DT, DT, P_AT_WALL, V0, Q0, V0, bad, line_from(math.nan, 0.0))
        assert cmd is not None and all(math.isfinite(x) for x in (*cmd.q_ned_frd, cmd.thrust_n))
    # not activated: no command
    assert law(Slide(VEH), DT, DT, P_AT_WALL, V0, Q0, V0, None, WALL)[0] is None
    assert Retreat(VEH).activate(0.0, KinState(P_AT_WALL, V0, Q0), None, (1.6, 0.0), (0.0, 0.0, 0.0)) is False


def test_wall_passed_only_beyond_margin_and_moving_in_sliding_direction() -> None:
    c = SlideConfig()
    # the sliding direction is +y; the face is half the X8's cage (0.4 m) north of the centre
    assert c.face_offset_m is None and Slide(VEH, c).face_offset_m == 0.4
    x_line = 2.0 - Slide(VEH, c).face_offset_m  # centre x where the face is on the wall line

    def status_after(x: float, vy: float, n: int = 40) -> str:
        p, v = (x, 3.0, Z), (0.0, vy, 0.0)
        s = make_slide(p=p, v=v)
        _, d = run(s, n, p=p, v=v, wall=WALL)
        return d.status

    assert status_after(x_line + 0.02, 0.3) == "sliding"  # at the wall
    assert status_after(x_line + c.pass_margin_m - 0.03, 0.3) == "sliding"  # across, within the margin
    assert status_after(x_line + c.pass_margin_m + 0.03, 0.0) == "sliding"  # beyond but not moving
    assert status_after(x_line + c.pass_margin_m + 0.03, -0.3) == "sliding"  # beyond, moving backwards
    assert status_after(x_line + c.pass_margin_m + 0.03, 0.3) == "passed"
    assert status_after(x_line + c.pass_margin_m + 0.03, 0.3, n=round(c.pass_s / DT) - 1) == "sliding"  # persistence


def test_wall_passed_deep_across_the_line_at_any_tangential_speed() -> None:
    """Carried twice the margin across the line with nothing pushing: past the end even without tangential
    motion (alpha_n stops it while the normal channel moves fast); pressed there, not."""
    c = SlideConfig()
    x = 2.0 - Slide(VEH, c).face_offset_m + 2.0 * c.pass_margin_m + 0.03
    p = (x, 3.0, Z)
    s = make_slide(p=p)
    _, d = run(s, 100, p=p, wall=WALL)
    assert d.status == "passed"
    f_c = c.f_contact_mg * GRAVITY_M_S2 * VEH.mass_kg
    s = make_slide(p=p)
    _, d = run(s, 100, p=p, est=est_ned((-f_c, 0.0, 0.0)), wall=WALL)
    assert d.status == "sliding"


def test_wall_not_passed_while_it_still_pushes() -> None:
    """A refit line that drifted past the vehicle while the face still presses on the wall is no wall end:
    beyond the line and moving, but with the wall's force along n, SLIDE slides on; once the force is gone
    (below pass_force_frac of the contact force), it has passed."""
    c = SlideConfig()
    x = 2.0 - Slide(VEH, c).face_offset_m + c.pass_margin_m + 0.03  # the face 3 cm beyond the margin
    p, v = (x, 3.0, Z), (0.0, 0.3, 0.0)
    f_c = c.f_contact_mg * GRAVITY_M_S2 * VEH.mass_kg
    for f_wall, expected in ((f_c, "sliding"), (0.6 * c.pass_force_frac * f_c, "passed")):
        s = make_slide(p=p, v=v)
        _, d = run(s, 100, p=p, v=v, est=est_ned((-f_wall, 0.0, 0.0)), wall=WALL)  # n = (-1, 0): pushes south
        assert d.status == expected, f_wall


def test_yaw_deviation_resets_to_approach() -> None:
    q = q_from_euler(0.0, 0.0, math.radians(30.0))
    s = make_slide(q=q)
    cmd, d = run(s, 3, q=q, wall=WALL)
    assert d.status == "reset_to_approach" and cmd is not None and d.v_t_target == 0.0


def test_a_trusted_line_keeps_sliding_through_a_wall_ends_yaw_error() -> None:
    """A line the points fit with confidence 1: a 30 deg yaw error (a wall end under one side of the face turning
    a vehicle of little yaw authority) is the vehicle's, not the line's: no reset below psi_reset_trusted, and the
    tangential motion goes on at the trust's share; at 0.75 confidence (untrusted) the same error resets."""
    c = SlideConfig()
    q = q_from_euler(0.0, 0.0, math.radians(30.0))
    trusted = line_from(math.pi, -2.0, confidence=1.0)
    s = make_slide(q=q, wall=trusted)
    _, d = run(s, 300, q=q, wall=trusted)
    assert d.status == "sliding" and d.v_t_target == pytest.approx(-c.v_slide_m_s * d.alpha_n, rel=1e-6)
    assert d.v_t_target != 0.0
    q50 = q_from_euler(0.0, 0.0, math.radians(50.0))
    s = make_slide(q=q, wall=trusted)  # the +x face chosen at 30 deg, then turned on to 50 deg
    _, d = run(s, 3, q=q50, wall=trusted)
    assert s.face == "+x" and d.status == "reset_to_approach"  # beyond psi_reset_trusted
    s = make_slide(q=q)
    _, d = run(s, 3, q=q, wall=WALL)
    assert WALL.confidence < c.trust_confidence and d.status == "reset_to_approach"


def test_slide_bumpless_activation() -> None:
    q_prev = attitude_from_force((8.0, -3.0, -W * 1.02), 0.05)
    prev = AttitudeCommand(q_prev, CURVE.normalized(W * 1.03), W * 1.03, 0.0)
    q_now = q_from_euler(0.0, 0.0, 0.02)
    s = make_slide(q=q_now, prev=prev)
    cmd, _ = law(s, DT, DT, P_AT_WALL, V0, q_now, V0, None, WALL)
    assert q_angle(cmd.q_ned_frd, q_prev) < math.radians(1.0)
    assert cmd.thrust_n == pytest.approx(prev.thrust_n, rel=0.03)
    # and after the blend the law's own command takes over
    cmd2, _ = run(s, 300, q=q_now, wall=WALL)
    assert q_angle(cmd2.q_ned_frd, q_prev) > math.radians(1.0)


def test_heading_of_inverts_attitude_from_force() -> None:
    for F, yaw in (((5.0, -8.0, -W), 0.7), ((-20.0, 3.0, -W), -2.9), ((0.0, 0.0, -W), 3.0)):
        assert wrap_pi(heading_of(attitude_from_force(F, yaw)) - yaw) == pytest.approx(0.0, abs=1e-9)


def test_slide_direction_helper() -> None:
    assert slide_direction(WALL.t_xy, (1.6, 0.0), (1.6, 4.0)) == -1
    assert slide_direction(WALL.t_xy, (1.6, 0.0), (1.6, -4.0)) == 1
    # straight behind the wall (within SLIDE_DIRECTION_TIE_M along the tangent): +1, whatever the velocity
    assert slide_direction(WALL.t_xy, (1.6, 0.0), (1.6, 0.05)) == 1
    assert slide_direction(WALL.t_xy, (1.6, 0.0), (1.6, -0.05)) == 1


def test_slide_direction_takes_the_paths_heading_for_a_target_nearly_straight_behind() -> None:
    """WALL: t = (0, -1), the vehicle at x = 1.6, the wall at 2. A target 2.7 m behind the vehicle's line and 0.5 m
    along -t (10.5 deg off straight behind, within SLIDE_DIRECTION_TIE_BEARING_RAD): the heading the path had
    before the impact decides (+y heading: along -t); at 30 deg the target's side does; a heading square to the
    wall (less than HEADING_MIN along it), or none, leaves the target's side too."""
    from companion.modes.slide import SLIDE_DIRECTION_TIE_BEARING_RAD
    p = (1.6, 0.0)
    near = (1.6 + 2.7, -0.5)  # along +t (-y): +1 by the target alone
    assert math.degrees(math.atan2(0.5, 2.7)) < math.degrees(SLIDE_DIRECTION_TIE_BEARING_RAD)
    assert slide_direction(WALL.t_xy, p, near) == 1
    assert slide_direction(WALL.t_xy, p, near, (0.6, 0.8)) == -1  # the path headed +y: -t
    assert slide_direction(WALL.t_xy, p, near, (0.6, -0.8)) == 1
    assert slide_direction(WALL.t_xy, p, near, (1.0, 0.05)) == 1  # no heading along the wall: the target's side
    far = (1.6 + 2.7, -2.7 * math.tan(math.radians(30.0)))
    assert slide_direction(WALL.t_xy, p, far, (0.6, 0.8)) == 1  # clearly to one side: the target's
    # straight behind: the heading, else the +1 tie-break
    assert slide_direction(WALL.t_xy, p, (4.3, 0.0), (0.6, 0.8)) == -1
    assert slide_direction(WALL.t_xy, p, (4.3, 0.0), (1.0, 0.0)) == 1


def test_face_offset_is_half_the_cage_unless_set() -> None:
    quad = load_vehicle(ROOT / "config/quad_x.yaml")
    assert Slide(quad).face_offset_m == 0.5 * quad.cage.size_m[0] == 0.25
    assert Slide(quad, SlideConfig(face_offset_m=0.3)).face_offset_m == 0.3


# --------------------------------------------------------------------------- RETREAT
def test_retreat_moves_away_from_wall_and_turns_to_face() -> None:
    r = Retreat(VEH)
    q = q_from_euler(0.0, 0.0, math.radians(20.0))
    assert r.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), (2.0, 0.1, Z), (-1.0, 0.05, 0.3))
    assert r.n == pytest.approx((-0.99875, 0.0499), abs=1e-3)
    assert r.yaw_target == pytest.approx(math.atan2(-0.05, 1.0), abs=1e-6) and r.face == "+x"
    cmd, d = run(r, 100, q=q)
    assert d.F_ned[0] < -5.0  # south: away from the wall
    assert abs(d.F_ned[1]) < 0.1 * abs(d.F_ned[0])  # purely along the normal
    assert cmd.yaw_rate_ff < 0.0  # turning toward yaw ~ -3 deg from +20
    assert heading_of(cmd.q_ned_frd) < math.radians(20.0)
    assert d.status == "active"
    # the target is d_s from the contact point along the normal
    assert r.progress(r.p_r + (Z,)) == pytest.approx(r.d_s_m)


def test_retreat_done_and_stuck() -> None:
    c = RetreatConfig()
    r = Retreat(VEH, c)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    p_r = (r.p_r[0], r.p_r[1], Z)
    n_hold = round(r.cfg.hold_s / DT)
    _, d = run(r, n_hold - 1, p=p_r)
    assert d.status == "active"
    _, d = run(r, 1, p=p_r, t0=(n_hold - 1) * DT)
    assert d.status == "done" and r.done()
    # moving too fast at the retreat point is not done
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    _, d = run(r, 2 * n_hold, p=p_r, v=(0.0, 0.3, 0.0))
    assert d.status == "active"
    # pinned at the wall: no progress for stuck_time_s
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    _, d = run(r, int(c.stuck_time_s / DT) - 10)
    assert d.status == "active"
    _, d = run(r, 20, t0=c.stuck_time_s - 10 * DT)
    assert d.status == "stuck"


def test_retreat_at_its_point_in_gusts_is_done_after_stuck_time() -> None:
    """At the retreat point and square, but buffeted above speed_tol the whole time (gusts on a light
    vehicle): done once no way has been made for stuck_time_s, not at the timeout; yawed 20 deg there it
    waits (the turn is still on)."""
    c = RetreatConfig()
    r = Retreat(VEH, c)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    p_r = (r.p_r[0], r.p_r[1], Z)
    gust = (0.0, 3.0 * c.speed_tol_m_s, 0.0)
    _, d = run(r, int(c.stuck_time_s / DT) - 10, p=p_r, v=gust)
    assert d.status == "active" and d.hold_s == 0.0
    _, d = run(r, 20, p=p_r, v=gust, t0=c.stuck_time_s - 10 * DT)
    assert d.status == "done" and not r.short
    q = q_from_euler(0.0, 0.0, math.radians(20.0))
    r.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), (2.0, 0.0), (-1.0, 0.0, 0.0))
    _, d = run(r, int(2 * c.stuck_time_s / DT), p=p_r, v=gust, q=q)
    assert d.status == "active"


def test_retreat_held_short_by_a_wind_the_feed_forward_misses_reaches_its_point() -> None:
    """A point mass under a 0.1 m g force toward the wall that the feed-forward does not know (whatever pulls the
    vehicle toward the obstacle cannot be the obstacle): the P-P loops alone settle short of the retreat point (and
    would be "stuck" there); with the velocity error integrated near the point it gets there and is done."""
    def fly(cfg: RetreatConfig, seconds: float):
        r = Retreat(VEH, cfg)
        r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
        x, vx = P_AT_WALL[0], 0.0
        d = None
        for k in range(1, int(seconds / DT)):
            cmd, d = law(r, k * DT, DT, (x, 0.0, Z), (vx, 0.0, 0.0), Q0, V0)
            if d.status != "active":
                break
            vx += DT * (d.F_ned[0] + 0.1 * W) / M  # toward +x, the wall
            x += DT * vx
        return r, d, x
    r_off, d_off, x_off = fly(RetreatConfig(integral_tau_s=0.0), 12.0)
    r_on, d_on, x_on = fly(RetreatConfig(), 12.0)
    short = x_off - r_off.p_r[0]
    assert short > RetreatConfig().pos_tol_m  # held short, not at its point ...
    assert d_off.status != "done" or r_off.short  # ... so not done there (stuck, or done short of it)
    assert d_on.status == "done" and not r_on.short  # at its point with the integral
    assert abs(x_on - r_on.p_r[0]) < RetreatConfig().pos_tol_m


def test_retreat_bumpless() -> None:
    q_prev = attitude_from_force((-15.0, 5.0, -W), 0.4)
    prev = AttitudeCommand(q_prev, CURVE.normalized(W * 1.01), W * 1.01, 0.0)
    r = Retreat(VEH)
    r.activate(0.0, KinState(P_AT_WALL, V0, q_from_euler(0.0, 0.0, 0.4)), prev, (2.0, 0.0), (-1.0, 0.0, 0.0))
    cmd, _ = law(r, DT, DT, P_AT_WALL, V0, q_from_euler(0.0, 0.0, 0.4), V0)
    assert q_angle(cmd.q_ned_frd, q_prev) < math.radians(1.0)
    assert cmd.thrust_n == pytest.approx(prev.thrust_n, rel=0.03)


# --------------------------------------------------------------------------- APPROACH
def test_approach_bumpless() -> None:
    q_prev = attitude_from_force((6.0, 9.0, -W), -1.0)
    prev = AttitudeCommand(q_prev, CURVE.normalized(W * 0.98), W * 0.98, 0.0)
    a = Approach(VEH)
    q = q_from_euler(0.0, 0.0, -1.0)
    a.activate(0.0, KinState((0.5, 0.0, Z), V0, q), prev, (-1.0, 0.0), 1)
    cmd, _ = law(a, DT, DT, (0.5, 0.0, Z), V0, q, V0)
    assert q_angle(cmd.q_ned_frd, q_prev) < math.radians(1.0)
    assert cmd.thrust_n == pytest.approx(prev.thrust_n, rel=0.03)


def test_approach_moves_toward_wall_then_slides_and_gets_ready() -> None:
    c = ApproachConfig()
    a = Approach(VEH, c)
    q = q_from_euler(0.0, 0.0, math.radians(2.0))
    p = (0.9, 0.0, Z)
    assert a.activate(0.0, KinState(p, V0, q), hover_cmd(q), (-1.0, 0.0), direction=-1)  # slide toward +y
    assert a.face == "+x" and a.yaw_face == pytest.approx(0.0)
    cmd, d = run(a, 100, p=p, q=q)
    assert d.F_ned[0] > 0.5 and d.status == "approaching" and d.sum_w == 0.0  # toward the wall (north)
    # touching: the wall pushes back; tangential motion begins in the sliding direction (+y)
    est = est_ned((-4.0, 0.0, 0.0), q)
    cmd, d = run(a, 200, p=P_AT_WALL, q=q, est=est, t0=0.4)
    assert d.status == "touching" and d.sum_w > 0.0 and d.F_ned[1] > 0.0
    assert d.wall_yaw == pytest.approx(math.radians(2.0), abs=1e-9)
    assert d.F_ned[0] < a.f_push_max_n + 1e-6  # bounded push
    # settled, moving tangentially in the right direction: ready once sum(w) > W_min
    v = (0.0, 0.1, 0.0)
    for k in range(1, 400):
        cmd, d = law(a, 1.2 + k * DT, DT, P_AT_WALL, v, q, V0, est, None)
        if d.status == "ready":
            break
    assert d.status == "ready" and d.sum_w > a.w_min
    assert a.wall_normal() == pytest.approx((-math.cos(math.radians(2.0)), -math.sin(math.radians(2.0))), abs=1e-9)
    # moving the wrong way is not ready
    a2 = Approach(VEH, c)
    a2.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), (-1.0, 0.0), direction=-1)
    _, d2 = run(a2, 600, q=q, v=(0.0, -0.1, 0.0), est=est)
    assert d2.status == "touching"


def test_approach_weights_penalize_motion() -> None:
    a = Approach(VEH)
    a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    est = est_ned((-4.0, 0.0, 0.0))
    _, still = law(a, DT, DT, P_AT_WALL, V0, Q0, V0, est, None)
    _, bouncing = law(a, 2 * DT, DT, P_AT_WALL, (0.3, 0.0, 0.0), Q0, (0.0, 0.0, 1.0), est, None)
    assert still.w > 0.5 and bouncing.w < 0.01


def test_approach_no_contact() -> None:
    c = ApproachConfig(timeout_s=1.0)
    a = Approach(VEH, c)
    a.activate(0.0, KinState((0.0, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    _, d = run(a, 300, p=(0.0, 0.0, Z))
    assert d.status == "no_contact"


# --------------------------------------------------------------------------- RESUME
def test_resume_blends_slide_to_tracking() -> None:
    c = ResumeConfig(t_blend_s=1.0)
    slide_cmd = AttitudeCommand(attitude_from_force((10.0, 3.0, -W), 0.0), CURVE.normalized(W * 1.02), W * 1.02, 0.0)
    track = AttitudeCommand(attitude_from_force((0.0, -2.0, -W), 0.3), CURVE.normalized(W), W, 0.1)
    r = Resume(VEH, c)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), slide_cmd)

    def blend(t, tracking):
        out = r.update(t, ModeInputs(DT, P_AT_WALL, V0, Q0, V0, target=hold_sample(P_AT_WALL, 0.0)))
        return out.blend.apply(tracking), out.diag

    cmd0, d0 = blend(DT, track)
    assert q_angle(cmd0.q_ned_frd, slide_cmd.q_ned_frd) < math.radians(0.5) and d0.blend < 0.01
    cmd_mid, _ = blend(0.5, track)
    a_s, a_t = q_angle(cmd_mid.q_ned_frd, slide_cmd.q_ned_frd), q_angle(cmd_mid.q_ned_frd, track.q_ned_frd)
    assert a_s > math.radians(2.0) and a_t > math.radians(2.0)
    assert tilt_rad(cmd_mid.q_ned_frd) <= max(tilt_rad(slide_cmd.q_ned_frd), tilt_rad(track.q_ned_frd)) + 1e-9
    cmd1, d1 = blend(1.0 + DT, track)
    assert cmd1 is track and d1.blend == 1.0
    assert blend(1.1, None)[0] is None


def test_resume_reference_bounded_speed_and_rejoins() -> None:
    c = ResumeConfig(v_max_m_s=0.5, a_max_m_s2=0.5, max_lag_m=0.5)
    r = Resume(VEH, c)
    p = (1.0, 3.0, Z)
    r.activate(0.0, KinState(p, V0, Q0), hover_cmd())
    target = RefSample((3.0, 4.0, Z - 0.2), (0.5, 0.0, 0.0), V0, 0.5, 0.0, 2, False)
    ref = r.resume_reference(p, target, DT)
    assert math.dist(ref.p_ned, p) < 1e-3  # starts at the vehicle
    prev = ref.p_ned
    pv = p
    done_at = None
    for k in range(2, 3000):
        # a vehicle that follows with a lag
        pv = tuple(a + 0.05 * (b - a) for a, b in zip(pv, prev))
        ref = r.resume_reference(pv, target, DT)
        step = math.dist(ref.p_ned, prev)
        assert step <= c.v_max_m_s * DT + 1e-9
        assert math.dist(ref.p_ned, pv) <= c.max_lag_m + 1e-9
        assert math.sqrt(sum(x * x for x in ref.v_ned)) <= c.v_max_m_s + 1e-9
        prev = ref.p_ned
        if ref is target:
            done_at = k
            break
    assert done_at is not None and ref.segment_index == 2
    # Resume is done once blended and rejoined, and that sample's blended command was sent
    out = r.update(5.0, ModeInputs(DT, pv, V0, Q0, V0, target=target))
    assert out.status is ModeStatus.RUNNING and out.blend.b == 1.0
    out = r.update(5.0 + DT, ModeInputs(DT, pv, V0, Q0, V0, last_cmd=out.blend.apply(hover_cmd()), target=target))
    assert out.status is ModeStatus.DONE and r.done()


def test_closest_point_on_path() -> None:
    mission = Mission(waypoints=[Waypoint(position_m=(0.0, 0.0, Z), speed_m_s=1.0),
                                 Waypoint(position_m=(0.0, 4.0, Z), speed_m_s=1.0),
                                 Waypoint(position_m=(4.0, 4.0, Z), speed_m_s=1.0)])
    mref = MissionReference(mission, (0.0, 0.0, Z), 0.0, 0.0)
    q, i = closest_point_on_path((1.0, 3.0, Z), mref, from_segment=1)
    assert i == 1 and q == pytest.approx((0.0, 3.0, Z))
    q, i = closest_point_on_path((1.0, 3.0, Z), mref, from_segment=2)
    assert i == 2 and q == pytest.approx((1.0, 4.0, Z))
    q, i = closest_point_on_path((1.0, 3.0, Z), mref, from_segment=2, ahead_m=0.5)
    assert q == pytest.approx((1.5, 4.0, Z))


# --------------------------------------------------------------------------- cost
def test_per_call_cost() -> None:
    s = make_slide()
    r = Retreat(VEH)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    a = Approach(VEH)
    a.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    est = est_ned((-4.0, 0.5, 0.0))
    q = q_from_euler(0.01, -0.02, 0.03)
    for ctrl in (s, r, a):
        ts = []
        for k in range(1, 2001):
            t0 = time.perf_counter()
            law(ctrl, k * DT, DT, P_AT_WALL, (0.01, 0.2, 0.0), q, (0.0, 0.0, 0.01), est, WALL)
            ts.append(time.perf_counter() - t0)
        ts.sort()
        # a sanity bound against an accidental blow-up (a per-sample allocation, an O(n) scan), not a benchmark: the
        # medians are 15-31 us on this 2-core VM depending on its day (30 us failed on a slow one); the figures
        # are make bench's (tests/bench.py), the budget at 250 Hz is 4 ms per sample
        assert ts[len(ts) // 2] < 100e-6, (type(ctrl).__name__, ts[len(ts) // 2])


def test_contact_settings_resolve_relative_to_the_vehicle():
    """One settings file, two airframes (issue 14): forces scale with the weight, stiffness and damping with
    the mass, distances with the cage half-size, the yaw admittance with weight times cage."""
    quad = load_vehicle(ROOT / "config/quad_x.yaml")
    g = GRAVITY_M_S2
    a8, aq = Approach(VEH), Approach(quad)
    assert a8.f_touch_n == pytest.approx(2.0, rel=0.01)  # the thesis X8's former absolute value
    assert aq.f_touch_n == pytest.approx(ApproachConfig().f_touch_mg * 1.6 * g)
    assert aq.f_push_max_n / a8.f_push_max_n == pytest.approx(1.6 / 7.5)
    assert aq.max_travel_m / a8.max_travel_m == pytest.approx(0.25 / 0.4)
    assert aq.k_yaw_adm_rad_nm / a8.k_yaw_adm_rad_nm == pytest.approx((7.5 * 0.4) / (1.6 * 0.25))
    s8, sq = Slide(VEH), Slide(quad)
    assert sq.f_contact_n / s8.f_contact_n == pytest.approx(1.6 / 7.5)
    assert sq.k_n_n_m / s8.k_n_n_m == pytest.approx(1.6 / 7.5) and s8.k_n_n_m == pytest.approx(30.0)
    assert sq.face_offset_m == 0.25 and s8.face_offset_m == 0.4
    r8, rq = Retreat(VEH), Retreat(quad)
    assert r8.d_s_m == pytest.approx(1.0) and rq.d_s_m == pytest.approx(0.625)


def test_contact_modes_counteract_the_wind_they_are_given():
    """The output stage commands the mode's force minus the world-frame disturbance (wind), so the net force
    on the vehicle is the mode's: a wind pushing east tilts a hovering command into it (west)."""
    from companion.modes.shaper import law_shaper

    curve = thrust_curve(VEH)
    calm, windy = law_shaper(7.5, curve, RetreatConfig()), law_shaper(7.5, curve, RetreatConfig())
    for s in (calm, windy):
        s.start(0.0, None, (1.0, 0.0, 0.0, 0.0))
    windy.d_ned = (0.0, 3.0, 0.0)  # 3 N toward east
    F = (0.0, 0.0, -7.5 * GRAVITY_M_S2)
    _, Fc = calm.emit(10.0, *F, (1.0, 0.0, 0.0, 0.0))
    cmd, Fw = windy.emit(10.0, *F, (1.0, 0.0, 0.0, 0.0))
    assert Fc == pytest.approx(F) and Fw == pytest.approx((0.0, -3.0, F[2]))
    assert q_rotate(cmd.q_ned_frd, (0.0, 0.0, -1.0))[1] < 0.0  # thrust axis leans west, into the wind


def test_slide_held_in_place_is_blocked_after_stall_s_and_progress_restarts_the_clock() -> None:
    cfg = SlideConfig()
    s = make_slide(cfg)
    n_stall = int(round(cfg.stall_s / DT))
    _, d = run(s, n_stall - 5, est=est_ned((-4.0, 0.0, 0.0)), wall=WALL)  # pressed, not moving
    assert d.status == "sliding"
    # it moves 6 cm along u (+y) over a few samples: the clock restarts there
    t = (n_stall - 5) * DT
    for k in range(1, 4):
        law(s, t + k * DT, DT, (1.6, 0.02 * k, Z), V0, Q0, V0, est_ned((-4.0, 0.0, 0.0)), WALL)
    t += 3 * DT
    _, d = run(s, n_stall - 5, p=(1.6, 0.06, Z), est=est_ned((-4.0, 0.0, 0.0)), wall=WALL, t0=t)
    assert d.status == "sliding"
    _, d = run(s, 10, p=(1.6, 0.06, Z), est=est_ned((-4.0, 0.0, 0.0)), wall=WALL, t0=t + (n_stall - 5) * DT)
    assert d.status == "blocked"
    out = s.update(t + n_stall * DT + 0.1, ModeInputs(DT, (1.6, 0.06, Z), V0, Q0, V0, est_ned((-4.0, 0.0, 0.0)), WALL))
    assert out.status is ModeStatus.BLOCKED


def test_slide_moving_backwards_is_blocked_too() -> None:
    cfg = SlideConfig()
    s = make_slide(cfg)  # slides along +y
    n = int(round(cfg.stall_s / DT)) + 10
    y = 0.0
    d = None
    for k in range(1, n + 1):
        y -= 0.0005  # pushed back along -y
        _, d = law(s, k * DT, DT, (1.6, y, Z), (0.0, -0.125, 0.0), Q0, V0, est_ned((-4.0, 0.0, 0.0)), WALL)
    assert d.status == "blocked"


def test_retreat_held_short_but_clear_and_square_is_done_not_stuck() -> None:
    """Pushed back by a wind the feed-forward left: 0.25 m short of the retreat point, the +x face
    0.25 m clear of the contact (more than min_clear_cage, 0.2 m on the X8) and square: done (short)."""
    c = RetreatConfig()
    r = Retreat(VEH, c)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    assert r.s_clear_m == pytest.approx(0.4 + c.min_clear_cage * 0.4)
    p_short = (r.p_r[0] + 0.35, 0.0, Z)  # progress 0.65 m of 1.0 m
    assert r.progress(p_short) == pytest.approx(0.65)
    _, d = run(r, int(c.stuck_time_s / DT) + 10, p=p_short)
    assert d.status == "done" and r.short
    # short and not clear (0.05 m from the wall): stuck, as before
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    _, d = run(r, int(c.stuck_time_s / DT) + 10, p=(1.55, 0.0, Z))
    assert d.status == "stuck" and not r.short
    # clear but not square (yawed 20 deg): stuck
    q = q_from_euler(0.0, 0.0, math.radians(20.0))
    r.activate(0.0, KinState(P_AT_WALL, V0, q), hover_cmd(q), (2.0, 0.0), (-1.0, 0.0, 0.0))
    _, d = run(r, int(c.stuck_time_s / DT) + 10, p=p_short, q=q)
    assert d.status == "stuck"


def test_approach_held_short_of_the_wall_pushes_on_to_the_bound() -> None:
    """Not moving and not touching (a bias holds it off the wall): the push grows from the velocity loop's
    m kv v_app to f_push_max within a few integral time constants; with the integral off it stays."""
    c = ApproachConfig()
    a = Approach(VEH, c)
    a.activate(0.0, KinState((0.9, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    _, d0 = run(a, 40, p=(0.9, 0.0, Z))  # past the bumpless blend
    push0 = d0.F_ned[0]
    assert push0 == pytest.approx(VEH.mass_kg * c.kv_1_s * c.v_app_m_s, rel=0.15)
    _, d = run(a, int(4 * c.push_integral_tau_s / DT), p=(0.9, 0.0, Z), t0=40 * DT)
    assert d.F_ned[0] == pytest.approx(a.f_push_max_n, rel=0.02) and d.status == "approaching"
    off = Approach(VEH, ApproachConfig(push_integral_tau_s=0.0))
    off.activate(0.0, KinState((0.9, 0.0, Z), V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    _, d = run(off, 40 + int(4 * c.push_integral_tau_s / DT), p=(0.9, 0.0, Z))
    assert d.F_ned[0] == pytest.approx(VEH.mass_kg * c.kv_1_s * c.v_app_m_s, rel=0.02)
    # touching: the integral is held, the push does not grow further
    b = Approach(VEH, c)
    b.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (-1.0, 0.0), 1)
    _, d2 = run(b, 1500, est=est_ned((-4.0, 0.0, 0.0)))  # touching from the start, past the bumpless blend
    assert d2.status != "approaching"
    assert d2.F_ned[0] == pytest.approx(VEH.mass_kg * c.kv_1_s * c.v_app_m_s, rel=0.02)


def test_the_wind_is_counteracted_on_top_of_the_modes_tilt_bound_and_the_sum_is_bounded() -> None:
    """RETREAT south from a wall in a wind pushing east with 0.27 of the weight (a 1 kg quad in 3 m/s):
    the east force is cancelled beyond the mode's own 15 deg bound, and the mode keeps its full push south;
    a wind of 5 weights is capped (25 deg of counteraction, 40 deg in all)."""
    from companion.modes.shaper import TILT_WITH_WIND_MAX_RAD
    c = RetreatConfig()
    r = Retreat(VEH, c)
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    d = (0.0, 0.27 * W, 0.0)
    out = None
    for k in range(1, 1000):
        out = r.update(k * DT, ModeInputs(DT, P_AT_WALL, V0, Q0, V0, dist_ned=d))
    F = out.diag.F_ned
    assert F[1] == pytest.approx(-0.27 * W, rel=0.02)  # the wind cancelled
    assert F[0] == pytest.approx(-VEH.mass_kg * c.kv_1_s * c.v_max_m_s, rel=0.02)  # the retreat's own push, whole
    tilt = tilt_rad(out.command.q_ned_frd)
    assert c.max_tilt_rad < tilt <= TILT_WITH_WIND_MAX_RAD + 1e-9
    r.activate(0.0, KinState(P_AT_WALL, V0, Q0), hover_cmd(), (2.0, 0.0), (-1.0, 0.0, 0.0))
    for k in range(1, 1000):
        out = r.update(k * DT, ModeInputs(DT, P_AT_WALL, V0, Q0, V0, dist_ned=(0.0, 5.0 * W, 0.0)))
    assert tilt_rad(out.command.q_ned_frd) <= TILT_WITH_WIND_MAX_RAD + 1e-9
    out = r.update(5.0, ModeInputs(DT, P_AT_WALL, V0, Q0, V0, dist_ned=(math.nan, 0.0, 0.0)))
    assert out.command is not None and tilt_rad(out.command.q_ned_frd) <= c.max_tilt_rad + 1e-9
