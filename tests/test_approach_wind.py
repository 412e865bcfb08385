"""Session 16: APPROACH in a gusty wind. The wind is learned while the face is clear of the contact point's plane
(what it learns away from the wall capped at the push bound), and, touching, the push integral holds the measured
force along the normal at the press force; a stalled touch reverses the sliding direction. Pure-core unit tests (no
simulator)."""

from __future__ import annotations

import math

import pytest

from companion.config import ApproachConfig, CompanionConfig
from companion.estimation.disturbance import WorldDisturbance
from companion.estimation.wrench import WrenchEstimate
from companion.maths.rotations import q_rotate_inv
from companion.modes.approach import PRESS_TOUCH_FRAC, PUSH_TOUCHING_BOUND, TOUCH_RELEASE_FRAC, TOUCH_RELEASE_S, Approach
from companion.modes.interface import ContactMode, ModeInputs
from companion.modes.shaper import KinState
from companion.types import AttitudeCommand
from test_contact_noise import CURVE, DT, Q0, V0, VEH, W, Z  # the X8 and the sample interval of the session 11 tests

N_WALL = (-1.0, 0.0)  # the wall is the plane x = 2, its normal into the vehicle -x; the X8's +x face is 0.4 m ahead
CP = (2.0, 0.0)


def est_ned(f_ned, t: float = 0.0) -> WrenchEstimate:
    f = q_rotate_inv(Q0, f_ned)
    return WrenchEstimate(t, f, V0, f, V0, V0, W, "esc", True, True, True)


def activated(x: float, cp=CP, cfg: ApproachConfig | None = None) -> Approach:
    a = Approach(VEH, cfg)
    assert a.activate(0.0, KinState((x, 0.0, Z), V0, Q0), AttitudeCommand(Q0, CURVE.normalized(W), W, 0.0), N_WALL, 1,
                      contact_point_xy=cp)
    return a


def step(a: Approach, t: float, x: float, est=None):
    return a.update(t, ModeInputs(DT, (x, 0.0, Z), V0, Q0, V0, est, None)).diag


# ------------------------------------------------------------------ clear of the plane
def test_clear_only_farther_than_learn_gap_from_the_contact_points_plane() -> None:
    """The face's gap to the plane x = 2 is 1.6 - x on the X8; learn_gap_cage 1 cage half size is 0.4 m."""
    gap = ApproachConfig().learn_gap_cage * 0.5 * VEH.cage.size_m[0]
    for x, clear in ((0.5, True), (1.6 - gap - 0.02, True), (1.6 - gap + 0.02, False), (1.55, False)):
        a = activated(x)
        assert a.clear is clear, x
        step(a, DT, x)
        assert a.clear is clear, x
    assert not activated(0.5, cp=None).clear  # no contact point: no plane, nothing is known to be clear
    assert not activated(0.5, cfg=ApproachConfig(learn_gap_cage=0.0)).clear  # off


def test_not_clear_once_touched_in_this_activation() -> None:
    """A touch, however far from the plane (a normal tens of degrees off puts the plane wrong by more than the
    learning gap a cage length along the wall), ends the learning for the activation: from then on the wall may be
    anywhere near, and a wall learned as wind would be pushed on without bound."""
    a = activated(0.5)
    assert a.clear
    step(a, DT, 0.5, est_ned((-(ApproachConfig().f_touch_mg * W + 1.0), 0.0, 0.0)))
    assert a.touching and not a.clear
    for k in range(2, 200):
        step(a, k * DT, 0.5, est_ned((0.0, 0.0, 0.0)))
    assert not a.touching and not a.clear


def test_not_clear_once_failed_or_on_bad_input() -> None:
    a = activated(0.5)
    step(a, DT, float("nan"))
    assert not a.clear
    assert not Approach(VEH).clear  # never activated


# ------------------------------------------------------------------ the learned wind, capped
def test_cap_along_bounds_only_what_points_along_the_direction() -> None:
    d = WorldDisturbance(0.5)
    d.start((0.0, 0.0, 0.0))
    d.d_n, d.d_e = -3.0, 0.5
    d.cap_along(N_WALL, (0.0, 0.0, 0.0), 1.0)
    assert (d.d_n, d.d_e) == pytest.approx((-1.0, 0.5))  # 3 N along n capped at 1 N; the tangential part kept
    d.d_n = 3.0
    d.cap_along(N_WALL, (0.0, 0.0, 0.0), 1.0)
    assert d.d_n == 3.0  # toward the wall: not capped
    d.d_n = -1.5
    d.cap_along(N_WALL, (-1.0, 0.0, 0.0), 1.0)
    assert d.d_n == -1.5  # within the limit beyond the reference


class _Det:
    in_contact = False


def _learned(clear: bool, fx: float, n_samples: int = 1000) -> float:
    from companion.config import Mission, Waypoint
    from companion.modes.pipeline import ContactPipeline
    mission = Mission(contact_policy="slide", waypoints=[Waypoint(position_m=(0.0, 0.0, Z), speed_m_s=1.0),
                                                         Waypoint(position_m=(6.0, 0.0, Z), speed_m_s=1.0)])
    pl = ContactPipeline(VEH, mission, CompanionConfig())
    pl.disturbance.start((0.0, 0.0, 0.0))
    pl.manager.mode = ContactMode.APPROACH
    ap = pl.manager.approach
    ap.clear, ap.n, ap.f_push_eff_n = clear, N_WALL, 1.0
    z = (0.0, 0.0, 0.0)
    for k in range(n_samples):
        pl._raw_est = WrenchEstimate(1.0 + DT * k, (fx, 0.0, 0.0), z, (fx, 0.0, 0.0), z, z, W, "esc", True, True)
        pl._learn_disturbance(DT, _Det(), Q0)
    return pl.disturbance.d_ned[0]


def test_approach_learns_the_wind_only_while_clear_and_caps_what_looks_like_the_wall() -> None:
    """Clear of the plane: a gust toward the wall (+x) is learned in full, one away from it (-x, as the wall's
    reaction would be) only up to the push bound beyond the wind APPROACH began with; not clear: held."""
    assert _learned(True, 3.0) == pytest.approx(3.0, abs=0.05)
    assert _learned(True, -3.0) == pytest.approx(-1.0, abs=1e-9)
    assert _learned(False, 3.0) == 0.0 and _learned(False, -3.0) == 0.0


# ------------------------------------------------------------------ the press, touching
def _push_after(f_n: float, seconds: float) -> tuple[float, Approach]:
    """At the wall (face on the plane), the estimate reading 1.1 f_touch along n (a force into the vehicle, -x) for
    0.1 s (touching), then ``f_n``: the commanded force toward the wall (N, +x) after ``seconds``."""
    a = activated(1.6)
    d = None
    f_touch = ApproachConfig().f_touch_mg * W
    for k in range(1, int(seconds / DT)):
        f = 1.1 * f_touch if k * DT < 0.1 else f_n
        d = step(a, k * DT, 1.6, est_ned((-f, 0.0, 0.0), k * DT))
    return d.F_ned[0], a


def test_touching_the_push_holds_the_measured_force_at_the_press_force() -> None:
    """A touch read below the press force (the wind's error takes part of the push) makes the integral push on,
    beyond the push bound but within PUSH_TOUCHING_BOUND of it; one read above it eases the push off."""
    c = ApproachConfig()
    f_touch, f_push = c.f_touch_mg * W, c.f_push_max_mg * W
    f_press = PRESS_TOUCH_FRAC * f_touch
    assert TOUCH_RELEASE_FRAC * f_touch < 0.75 * f_press and f_press < f_push
    light, a = _push_after(0.75 * f_press, 20.0)
    assert a.touching
    assert f_push < light <= PUSH_TOUCHING_BOUND * f_push + 1e-6
    p_term = VEH.mass_kg * c.kv_1_s * c.v_app_m_s  # the speed loop's push at rest on the wall
    hard, a = _push_after(2.0 * f_press, 20.0)
    assert a.touching and hard == pytest.approx(p_term, rel=0.05)


def test_released_the_push_is_back_within_its_bound() -> None:
    """After a touch the integral built up beyond the push bound, a release (nothing read for TOUCH_RELEASE_S) brings
    the command back within the bound at once."""
    c = ApproachConfig()
    f_touch, f_push = c.f_touch_mg * W, c.f_push_max_mg * W
    _, a = _push_after(0.75 * PRESS_TOUCH_FRAC * f_touch, 20.0)
    t = 20.0
    d = step(a, t, 1.6, est_ned((0.0, 0.0, 0.0), t))
    while a.touching and t < 21.0:  # released after TOUCH_RELEASE_S of nothing read
        t += DT
        d = step(a, t, 1.6, est_ned((0.0, 0.0, 0.0), t))
    assert not a.touching and t - 20.0 <= TOUCH_RELEASE_S + DT + 1e-9 and d.F_ned[0] <= f_push + 1e-6


# ------------------------------------------------------------------ stalled touching
def test_a_stalled_touch_reverses_the_sliding_direction() -> None:
    """Touching, held still (a second wall ahead in a corner): after stall_s the sliding direction reverses and
    the tangential command turns round; moving along the wall, it never does."""
    c = ApproachConfig()
    f = est_ned((-(c.f_touch_mg * W + 1.0), 0.0, 0.0))
    a = activated(1.6)
    s0 = a.s
    d = None
    for k in range(1, int((c.stall_s + 0.5) / DT)):
        d = step(a, k * DT, 1.6, f)
    assert a.touching and a.s == -s0 and a.reversals == 1
    k0 = int((c.stall_s + 0.5) / DT)
    for k in range(k0, k0 + int(1.0 / DT)):
        d = step(a, k * DT, 1.6, f)
    t_xy = a.t_xy
    assert (d.F_ned[0] * t_xy[0] + d.F_ned[1] * t_xy[1]) * a.s > 0.0  # pushing the new way
    b = activated(1.6)
    y = 0.0
    for k in range(1, int(3 * c.stall_s / DT)):
        y += b.s * c.v_tan_m_s * DT * b.t_xy[1]
        b.update(k * DT, ModeInputs(DT, (1.6, y, Z), V0, Q0, V0, f, None))
    assert b.reversals == 0


def test_a_touch_moving_at_an_angle_to_the_estimated_tangent_is_not_stalled() -> None:
    """Before the wall's yaw is learned the tangent can be tens of degrees off the wall the vehicle slides along:
    moving steadily at 80 deg to it (on the sliding direction's side) is progress, not a stall (its projection on
    the tangent, 0.07 m in stall_s, was under the X8's stall_progress); held still it still reverses (above)."""
    c = ApproachConfig()
    f = est_ned((-(c.f_touch_mg * W + 1.0), 0.0, 0.0))
    b = activated(1.6)
    x = y = 0.0
    for k in range(1, int(3 * c.stall_s / DT)):
        tx, ty = b.t_xy
        nx, ny = -ty, tx  # the normal (into the vehicle) for this tangent
        ca, sa = math.cos(math.radians(80.0)), math.sin(math.radians(80.0))
        ux, uy = ca * b.s * tx + sa * nx, ca * b.s * ty + sa * ny  # 80 deg from s t, off the wall
        x += c.v_tan_m_s * DT * ux
        y += c.v_tan_m_s * DT * uy
        b.update(k * DT, ModeInputs(DT, (1.6 + x, y, Z), V0, Q0, V0, f, None))
    assert b.reversals == 0


def test_not_touching_a_wind_the_feed_forward_misses_does_not_carry_the_vehicle_along_the_wall() -> None:
    """Before a touch the tangential position is held; a wind error along the wall (the held estimate against a
    gust, the drag of a vehicle now moving) is no wall's friction, so the hold's speed error is integrated there
    too (within a_max): a point mass under a 0.1 m g tangential force the feed-forward does not know drifts back
    to its hold point instead of on along the wall (seed 1's r112: the 1 kg SIH quad blown 6 m along the second
    wall, off its end, in a 3 m/s wind). No estimate: never touching."""
    m = VEH.mass_kg
    a = activated(0.5)
    y, vy, dt = 0.0, 0.0, DT
    ys = []
    for k in range(1, int(20.0 / dt)):
        d = a.update(k * dt, ModeInputs(dt, (0.5, y, Z), (0.0, vy, 0.0), Q0, V0, None, None)).diag
        assert not a.touching
        vy += dt * (d.F_ned[1] + 0.1 * W) / m  # the wind error pushes toward +y (the tangent's side is no matter)
        y += dt * vy
        ys.append(y)
    assert max(ys) < 0.6  # held: the integral takes the error within seconds
    assert abs(ys[-1]) < 0.05 and abs(vy) < 0.02  # and back at the hold point
    # bounded: carried along at 2 m/s for 10 s, the tangential demand stays within a_max
    b = activated(0.5)
    for k in range(1, int(10.0 / dt)):
        d = b.update(k * dt, ModeInputs(dt, (0.5, 5.0, Z), (0.0, 2.0, 0.0), Q0, V0, None, None)).diag
    assert abs(d.F_ned[1]) <= m * ApproachConfig().a_max_m_s2 * 1.01
    assert abs(b._i_t) == pytest.approx(ApproachConfig().a_max_m_s2)


def test_pressed_in_noise_the_touch_holds_and_a_real_release_ends_it() -> None:
    """At rest on the wall, the wall's reaction is the commanded push and the estimate reads it with the free-air
    noise that sets the touch force (f_touch = touch_noise_sigma x sigma, 50 Hz samples): held at the press force,
    the touch is never released in 20 s (a single sample under the release level, one in ten, had ended it and
    cleared the kinematic normal's path every second: seed 1's r026, the PX4 SIH quad 20 s on a wall, "not
    ready"); the wall gone (nothing read), the touch ends within TOUCH_RELEASE_S and a sample."""
    import random

    c = ApproachConfig()
    a = activated(1.6)
    dt = 0.02
    sigma = c.f_touch_mg * W  # a noise that makes f_touch_eff touch_noise_sigma x sigma
    rng = random.Random(7)
    released, touch, F, t = 0, None, 0.0, 0.0
    for k in range(1, int(25.0 / dt)):
        t = k * dt
        f_wall = max(F, 0.0) if k > 1 else 1.1 * c.touch_noise_sigma * sigma
        f_meas = f_wall + rng.gauss(0.0, sigma)
        d = a.update(t, ModeInputs(dt, (1.6, 0.0, Z), V0, Q0, V0, est_ned((-f_meas, 0.0, 0.0), t), None,
                                   f_noise_n=sigma)).diag
        F = d.F_ned[0]  # toward the wall (+x): the wall holds it, its reaction the same
        if t > 5.0:  # the integral settled
            released += int(touch is True and not a.touching)
        touch = a.touching
    assert a.f_touch_eff_n == pytest.approx(c.touch_noise_sigma * sigma)
    assert released == 0 and a.touching
    t_off = t
    while a.touching and t < t_off + 1.0:
        t += dt
        a.update(t, ModeInputs(dt, (1.6, 0.0, Z), V0, Q0, V0, est_ned((0.0, 0.0, 0.0), t), None, f_noise_n=sigma))
    assert not a.touching and t - t_off <= TOUCH_RELEASE_S + dt + 1e-9
