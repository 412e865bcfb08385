"""SLIDE's wall-map points (companion.modes.wallfeed): the face-flush gate against APPROACH's prior alone.

A face centre is a point of the wall only with the face flush to it; the gate compared the face with the map's
line, and while that line is still APPROACH's prior (no point fitted yet) a prior 8 deg off the wall left a face
flush with the wall 8 deg off the line: no point was ever taken and the line never corrected (seed 1's r147: 9 s
of SLIDE on the prior, then a false wall end). Against the prior a face held steady is taken; once the line is
fitted from points, or while the face turns, the gate is as before. Pure-core unit tests."""

from __future__ import annotations

import math

from companion.config import ApproachConfig, PipelineConfig
from companion.contact.wallmap import WallMap
from companion.maths.rotations import q_from_euler, q_rotate_inv
from companion.estimation.wrench import WrenchEstimate
from companion.modes.wallfeed import WallMapFeeder

FACE_HALF_M = 0.25
F_TOUCH_N = 0.3
WALL_X = 2.0  # the true wall: the plane x = 2, normal into the vehicle (-1, 0); the +x face touches it


def _est(q, f_ned) -> WrenchEstimate:
    f = q_rotate_inv(q, f_ned)
    z = (0.0, 0.0, 0.0)
    return WrenchEstimate(0.0, f, z, f, z, z, 10.0, "esc", True, True, True)


def _slide(prior_err_deg: float, yaw_rate_rad_s: float = 0.0, fitted_first: bool = False) -> WallMap:
    """1 m along the true wall, the +x face flush with it (yaw 0), pressed with 1 N; the map's prior is the
    true normal turned ``prior_err_deg``. ``fitted_first``: the line fitted from points on that wrong line first."""
    wm = WallMap()
    feeder = WallMapFeeder(wm, FACE_HALF_M, ApproachConfig(), PipelineConfig(), F_TOUCH_N)
    e = math.radians(prior_err_deg)
    n_prior = (-math.cos(e), math.sin(e))
    p0 = (WALL_X - FACE_HALF_M, 0.0, -1.5)
    feeder.start(0.0, p0, n_prior, 1)
    t = 0.0
    if fitted_first:  # 0.6 m of points along the wrong line (through the first face point, along its tangent)
        for k in range(60):
            t += 0.02
            s = 0.01 * k
            wm.add(t, (WALL_X + s * math.sin(e), s * math.cos(e)), 1.0, n_prior)
        wm.refit(t)
        assert wm.established()
    q = q_from_euler(0.0, 0.0, 0.0)
    est = _est(q, (-1.0, 0.0, 0.0))
    for k in range(200):
        t += 0.02
        p = (WALL_X - FACE_HALF_M, 0.005 * k, -1.5)
        feeder.feed(t, p, (0.0, 0.25, 0.0), q, (0.0, 0.0, yaw_rate_rad_s), est, "+x")
    wm.refit(t)
    return wm


def test_a_face_flush_with_the_wall_corrects_a_wrong_prior() -> None:
    wm = _slide(8.0)
    assert wm.n_points > 20
    n = wm.line().n_xy
    assert abs(math.degrees(math.atan2(n[1], -n[0]))) < 1.0  # the true wall


def test_a_turning_face_is_not_taken_against_the_prior() -> None:
    wm = _slide(8.0, yaw_rate_rad_s=math.radians(10.0))
    assert wm.n_points == 0


def test_a_face_off_a_fitted_line_is_not_taken() -> None:
    wm = _slide(8.0, fitted_first=True)
    assert wm.accepted == 60  # none of the flush face's points joined the line fitted over 0.6 m


def test_a_face_square_to_the_prior_is_taken_as_before() -> None:
    wm = _slide(0.0)
    assert wm.n_points > 20
