"""Session 19: APPROACH and SLIDE fly the same wherever the world origin is.

Their tangential position hold, their stall tests and SLIDE's tangential reference used to keep a coordinate along
the wall's tangent (``t . p``), measured from the world origin, from one sample to a later one. The tangent turns as
the wall's yaw is learned (APPROACH's yaw mean, SLIDE's line refits), and a turn of 1 deg moves such a coordinate by
0.17 m at 10 m from the origin: more than the stall's progress, so on seed 1's ``r048`` an octo sliding steadily
along the wall was reversed after 4 s, and its kinematic wall line then took 11 s instead of 3. Pure-core unit tests:
the same samples at two world offsets must give the same commands."""

from __future__ import annotations

import math

import pytest

from companion.config import ApproachConfig, SlideConfig
from companion.contact.wall_line import line_from
from companion.maths.rotations import q_from_euler
from companion.modes.approach import Approach
from companion.modes.interface import ModeInputs
from companion.modes.shaper import KinState
from companion.modes.slide import Slide
from companion.types import AttitudeCommand
from test_approach_wind import N_WALL, est_ned
from test_contact_noise import CURVE, DT, V0, VEH, W, Z

OFFSETS_M = (0.0, 250.0)  # the second: the whole scene 250 m north of the origin


def _approach_run(x0: float, yaw_off_rad: float) -> tuple[list[tuple[float, float, float]], int]:
    """Pressed on the wall x = 2 + x0 (touching from the first sample), yawed ``yaw_off_rad`` from square (the yaw
    mean then turns the normal and the tangent as it takes over), moving along the wall at the commanded
    tangential speed for three stall windows: the commanded forces and the reversals."""
    c = ApproachConfig()
    q = q_from_euler(0.0, 0.0, yaw_off_rad)
    a = Approach(VEH, c)
    p = (x0 + 1.6, 0.0, Z)
    assert a.activate(0.0, KinState(p, V0, q), AttitudeCommand(q, CURVE.normalized(W), W, 0.0), N_WALL, 1,
                      contact_point_xy=(x0 + 2.0, 0.0))
    f = est_ned((-(c.f_touch_mg * W + 1.0), 0.0, 0.0))
    y, forces = 0.0, []
    for k in range(1, int(3 * c.stall_s / DT)):
        y += a.s * c.v_tan_m_s * DT * (1.0 if a.t_xy[1] >= 0.0 else -1.0)  # along the true wall (the y axis)
        out = a.update(k * DT, ModeInputs(DT, (x0 + 1.6, y, Z), V0, q, V0, f, None))
        forces.append(out.diag.F_ned)
    return forces, a.reversals


@pytest.mark.parametrize("yaw_off_deg", [-3.0, 3.0])
def test_approach_does_not_depend_on_the_world_origin(yaw_off_deg: float) -> None:
    """A vehicle sliding steadily along the wall is never reversed, at the origin or 250 m from it (the tangent's
    3 deg turn when the yaw mean takes over moved the old coordinate 13 m there, one way or the other), and the
    commands are the same."""
    runs = [_approach_run(x0, math.radians(yaw_off_deg)) for x0 in OFFSETS_M]
    for _, reversals in runs:
        assert reversals == 0
    for fa, fb in zip(runs[0][0], runs[1][0]):
        assert fa == pytest.approx(fb, abs=1e-6)


def test_approach_tangential_hold_does_not_depend_on_the_world_origin() -> None:
    """Not touching after a touch, the tangential position hold pulls back to where the touch ended, along this
    sample's tangent: the same command at the origin and 250 m from it after the tangent turned. (The hold is
    now a point; the old coordinate was refreshed at every touching sample, so it was not wrong, only measured
    from the origin.)"""
    c = ApproachConfig()
    q = q_from_euler(0.0, 0.0, math.radians(3.0))
    outs = []
    for x0 in OFFSETS_M:
        a = Approach(VEH, c)
        assert a.activate(0.0, KinState((x0 + 1.6, 0.0, Z), V0, q), AttitudeCommand(q, CURVE.normalized(W), W, 0.0),
                          N_WALL, 1, contact_point_xy=(x0 + 2.0, 0.0))
        touch = est_ned((-(c.f_touch_mg * W + 1.0), 0.0, 0.0))
        k = 1
        for k in range(1, int(1.0 / DT)):  # touching long enough for the yaw mean to turn the tangent
            a.update(k * DT, ModeInputs(DT, (x0 + 1.6, 0.0, Z), V0, q, V0, touch, None))
        assert a.touching
        seq = []
        for j in range(1, int(1.0 / DT)):  # released, drifted 5 cm along the wall
            out = a.update((k + j) * DT, ModeInputs(DT, (x0 + 1.6, 0.05, Z), V0, q, V0, est_ned((0.0, 0.0, 0.0)), None))
            seq.append(out.diag.F_ned)
        assert not a.touching
        outs.append(seq)
    for fa, fb in zip(*outs):
        assert fa == pytest.approx(fb, abs=1e-6)
    t_y = outs[0][-1][1]
    assert t_y < 0.0  # pulled back toward y = 0


def _slide_run(x0: float) -> tuple[list[tuple[float, float, float]], list[str]]:
    """SLIDE pressed on the wall x = 2 + x0, moving along it at 0.2 m/s; after 1 s the line is refitted 1 deg
    turned about the vehicle's contact point: the commanded forces and statuses."""
    c = SlideConfig()
    q = (1.0, 0.0, 0.0, 0.0)
    wall_a = line_from(math.pi, -(x0 + 2.0), confidence=0.75)
    s = Slide(VEH, c)
    p = (x0 + 1.6, 0.0, Z)
    assert s.activate(0.0, KinState(p, V0, q), AttitudeCommand(q, CURVE.normalized(W), W, 0.0), wall_a, 1)
    f = est_ned((-c.f_contact_mg * W, 0.0, 0.0))
    forces, statuses = [], []
    y = 0.0
    for k in range(1, int(3.0 / DT)):
        t = k * DT
        y += 0.2 * DT * s.s * (1.0 if wall_a.t_xy[1] >= 0.0 else -1.0)
        th = math.pi + (math.radians(1.0) if t > 1.0 else 0.0)
        cp = (x0 + 2.0, y)  # the line turned about the contact point
        wall = line_from(th, math.cos(th) * cp[0] + math.sin(th) * cp[1], confidence=0.75)
        v = (0.0, 0.2 * s.s * (1.0 if wall_a.t_xy[1] >= 0.0 else -1.0), 0.0)
        out = s.update(t, ModeInputs(DT, (x0 + 1.6, y, Z), v, q, V0, f, wall))
        forces.append(out.diag.F_ned)
        statuses.append(s.status)
    return forces, statuses


def test_slide_does_not_depend_on_the_world_origin() -> None:
    """A refit that turns the line by 1 deg moved the tangential reference 4.4 m at 250 m from the origin (clamped
    to e_pt_max_m: a step of the spring force) and the stall test's position along the line with it; now the same
    commands and statuses at the origin and 250 m from it."""
    (fa, sa), (fb, sb) = (_slide_run(x0) for x0 in OFFSETS_M)
    assert sa == sb and "blocked" not in sa
    for a, b in zip(fa, fb):
        assert a == pytest.approx(b, abs=1e-6)
