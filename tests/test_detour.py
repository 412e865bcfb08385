"""The detour's geometry (companion.modes.detour): sides, clearances, the rest of the mission."""

from __future__ import annotations

import math

import pytest

from companion.config import Mission, Waypoint
from companion.mission.reference import MissionReference
from companion.modes.detour import cage_half_diagonal_m, detour_mission, detour_points, detour_side

Z = -1.5


def mission(*xy) -> Mission:
    return Mission(waypoints=[Waypoint(position_m=(x, y, Z), speed_m_s=1.0) for x, y in xy])


def test_side_is_the_goals_and_straight_behind_is_plus_t() -> None:
    n = (-1.0, 0.0)  # obstacle north of the vehicle: t = (-n_y, n_x) = (0, -1)
    assert detour_side(n, (2.0, 0.0), (6.0, -3.0)) == 1  # goal west of the contact: along +t
    assert detour_side(n, (2.0, 0.0), (6.0, 3.0)) == -1
    assert detour_side(n, (2.0, 0.0), (6.0, 0.05)) == 1  # tie


@pytest.mark.parametrize("side", [1, -1])
def test_points_keep_clear_of_the_contact_point_and_pass_its_plane(side: int) -> None:
    n = (0.0, 1.0)  # obstacle south of the vehicle (n from the obstacle toward the vehicle is +y)
    c = (1.0, 2.0)
    p = (1.2, 2.3, Z)  # 0.3 m out along n: closer than the clearance
    back, side_pt, passed = detour_points(p, c, n, side, Z, 0.9, 2.0, 1.2)
    t = (-n[1] * side, n[0] * side)

    def rel(q):  # (along n, along the side's tangent) from the contact point
        return ((q[0] - c[0]) * n[0] + (q[1] - c[1]) * n[1], (q[0] - c[0]) * t[0] + (q[1] - c[1]) * t[1])

    assert rel(back)[0] == pytest.approx(0.9)  # backed off to the clearance, straight out
    assert rel(back)[1] == pytest.approx(rel(p)[1])
    assert rel(side_pt) == pytest.approx((0.9, 2.0))
    assert rel(passed) == pytest.approx((-1.2, 2.0))  # beyond the plane, still beside
    assert back[2] == side_pt[2] == passed[2] == Z
    # the lateral step is at least two clearances (a radius below it: a pole hit off a big cage)
    _, s2, _ = detour_points(p, c, n, side, Z, 1.5, 0.5, 1.8)
    assert rel(s2)[1] == pytest.approx(3.0)
    # already far out along n and beside: not pulled back in
    far = (c[0] + 3.0 * t[0] + 2.5 * n[0], c[1] + 3.0 * t[1] + 2.5 * n[1], Z)
    b3, s3, _ = detour_points(far, c, n, side, Z, 0.9, 2.0, 1.2)
    assert rel(b3) == pytest.approx((2.5, 3.0)) and rel(s3) == pytest.approx((2.5, 3.0))


def test_the_rest_of_the_mission_follows_from_the_segment_beyond_the_obstacle() -> None:
    m = mission((0.0, 0.0), (4.0, 0.0), (8.0, 0.0), (8.0, 6.0))
    ref = MissionReference(m, (0.0, 0.0, Z), 0.0, 0.0)
    p = (1.5, 0.0, Z)
    new, pts, first = detour_mission(ref, m, p, (2.0, 0.0), (-1.0, 0.0), Z, 0.9, 2.0, 1.2, 0.5)
    assert first == 1  # the pass point (3.2, +-2) is closest to the segment toward (4, 0)
    wps = [tuple(w.position_m) for w in new.waypoints]
    assert wps[:3] == [tuple(q) for q in pts] and wps[3:] == [(4.0, 0.0, Z), (8.0, 0.0, Z), (8.0, 6.0, Z)]
    assert [w.speed_m_s for w in new.waypoints[:3]] == [0.5] * 3
    assert pts[1][1] == pytest.approx(2.0)  # the goal (8, 6) is east: t = (0, -1), side -1 -> +y


def test_cage_half_diagonal() -> None:
    assert cage_half_diagonal_m((0.8, 0.6, 0.3)) == pytest.approx(0.5)
    assert math.isfinite(cage_half_diagonal_m((0.5, 0.5, 0.2)))


def test_rejoin_after_a_slide_goes_on_past_the_end_before_crossing_the_wall_line() -> None:
    """Stage 0: a cage size on along the sliding direction at the same distance from the wall line,
    then stage 1 straight across it, then the path (the trailing half of the cage clipped the wall's
    end when it crossed at once)."""
    from companion.config import CompanionConfig
    from companion.contact.wallmap import WallMap
    from companion.modes.rejoin import RejoinPlanner
    cfg = CompanionConfig()
    wm = WallMap(cfg.wall_map)
    wm.init_prior((-1.0, 0.0), (2.0, 0.0), 1.0, 0.0)  # the wall x = 2, the vehicle south of it
    rp = RejoinPlanner(wm, 0.4, cfg.pipeline, cfg.resume.rejoin_tol_m)
    m = mission((0.0, 0.0), (6.0, 0.0))
    ref = MissionReference(m, (0.0, 0.0, Z), 0.0, 0.0)
    p = (1.6, 1.5, Z)  # the face at the wall line, slid along +y past its end
    clear = rp.start(p, 0.0, (-1.0, 0.0), Z, m, ref, (0.0, 1.0))
    assert rp.stage == 0 and rp.rejoin.p_ned == pytest.approx((1.6, 2.3, Z))
    assert clear == pytest.approx((1.6 + 0.4 + 0.8 + cfg.pipeline.resume_wall_thickness_m, 2.3, Z))
    tgt, switched = rp.target(p, 0.0)
    assert not switched and rp.stage == 0
    tgt, switched = rp.target((1.6, 2.25, Z), 0.0)
    assert switched and rp.stage == 1 and tgt.p_ned == pytest.approx(clear) and rp.rejoin_ned is None
    tgt, switched = rp.target(clear, 0.0)
    assert switched and rp.stage == 2 and rp.rejoin_ned is not None
    # without a sliding direction (not after a slide): straight across, stage 1 at once
    rp2 = RejoinPlanner(wm, 0.4, cfg.pipeline, cfg.resume.rejoin_tol_m)
    rp2.start(p, 0.0, (-1.0, 0.0), Z, m, ref)
    assert rp2.stage == 1 and rp2.rejoin.p_ned[1] == pytest.approx(1.5)


def test_from_beyond_the_obstacle_there_is_no_back_off_and_the_side_is_the_vehicles() -> None:
    """APPROACH passed: the vehicle is beyond the obstacle's plane (the contact point (2, 0), n = (-1, 0): the
    obstacle north, the vehicle's centre 0.3 m north of it and 0.5 m east, t = (0, -1)). No back-off: the first
    point is where the vehicle is; the sidestep goes east, the side it is on, although the goal lies west."""
    m = mission((0.0, 0.0), (6.0, -3.0))
    ref = MissionReference(m, (0.0, 0.0, Z), 0.0, 0.0)
    p = (2.3, 0.5, Z)
    _, pts, _ = detour_mission(ref, m, p, (2.0, 0.0), (-1.0, 0.0), Z, 0.9, 2.0, 1.2, 0.5, beyond_obstacle=True)
    back, side_pt, passed = pts
    assert back == pytest.approx(p)
    assert side_pt == pytest.approx((2.3, 2.0, Z))  # at its own depth, 2 m beside the contact point, east
    assert passed == pytest.approx((3.2, 2.0, Z))  # then on beyond the plane
    # the same from short of the plane: backs off, to the goal's side
    _, pts2, _ = detour_mission(ref, m, (1.5, 0.5, Z), (2.0, 0.0), (-1.0, 0.0), Z, 0.9, 2.0, 1.2, 0.5)
    assert pts2[0] == pytest.approx((1.1, 0.5, Z)) and pts2[1][1] == pytest.approx(-2.0)
    # beyond, but straight in line with the contact point: the goal's side
    _, pts3, _ = detour_mission(ref, m, (2.3, 0.02, Z), (2.0, 0.0), (-1.0, 0.0), Z, 0.9, 2.0, 1.2, 0.5,
                                beyond_obstacle=True)
    assert pts3[1][1] == pytest.approx(-2.0)
