"""Contact point and normal from the wrench (companion.contact.geometry)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.config import Cage
from companion.contact.geometry import contact_geometry
from companion.maths.rotations import q_from_euler

CAGE = Cage(size_m=(0.8, 0.8, 0.4), center_m=(0.0, 0.0, 0.0))
Q0 = (1.0, 0.0, 0.0, 0.0)
P0 = (0.0, 0.0, 0.0)


def _wrench(r, f):
    return tuple(f), tuple(np.cross(r, f))


def test_yaw_moment_sign_and_p0():
    # contact on the front face, right of centre, pushed straight back: positive (clockwise) yaw
    r, f = (0.4, 0.2, 0.0), (-10.0, 0.0, 0.0)
    _, m = _wrench(r, f)
    assert m[2] == pytest.approx(r[0] * f[1] - r[1] * f[0]) and m[2] > 0.0
    g = contact_geometry(f, m, CAGE, P0, Q0)
    assert g.ok and g.method == "moment_line" and g.face == "+x"
    assert g.point_frd == pytest.approx(r, abs=1e-9)
    assert g.normal_frd == pytest.approx((-1.0, 0.0, 0.0))


@pytest.mark.parametrize(
    "face,r,f",
    [
        ("+x", (0.4, 0.15, 0.05), (-20.0, 4.0, 1.0)),
        ("-x", (-0.4, -0.3, -0.1), (15.0, -3.0, 0.0)),
        ("+y", (0.25, 0.4, 0.0), (2.0, -12.0, 0.5)),
        ("-y", (-0.1, -0.4, 0.15), (-5.0, 18.0, 0.0)),
        ("+x", (0.4, -0.39, 0.0), (-8.0, -1.0, 0.0)),  # near a corner
    ],
)
def test_known_point_on_each_face(face, r, f):
    fv, m = _wrench(r, f)
    g = contact_geometry(fv, m, CAGE, P0, Q0)
    assert g.ok and g.method == "moment_line"
    assert g.face == face
    assert math.dist(g.point_frd, r) < 0.01
    n = np.array(f) / np.linalg.norm(f)
    assert g.normal_frd == pytest.approx(tuple(n))
    # without the roll/pitch moments the height is the cage centre's
    g2 = contact_geometry(fv, (0.0, 0.0, m[2]), CAGE, P0, Q0, use_moment_z=False)
    assert math.dist(g2.point_frd[:2], r[:2]) < 0.01 and g2.point_frd[2] == 0.0


def test_offset_cage_centre():
    cage = Cage(size_m=(0.6, 0.5, 0.3), center_m=(0.05, -0.02, 0.03))
    r, f = (0.35, 0.1, 0.03), (-10.0, 2.0, 0.0)  # on the front face x = 0.05 + 0.3
    fv, m = _wrench(r, f)
    g = contact_geometry(fv, m, cage, P0, Q0)
    assert g.face == "+x" and math.dist(g.point_frd, r) < 0.01


def test_near_parallel_graze():
    # sliding along a wall on the right: small normal force, large friction along -x
    r, f = (0.3, 0.4, 0.0), (-6.0, -1.0, 0.0)
    fv, m = _wrench(r, f)
    g = contact_geometry(fv, m, CAGE, P0, Q0)
    assert g.method == "moment_line" and g.face == "+y"
    assert math.dist(g.point_frd, r) < 0.01
    # the +x face is also "inward" for this force; its intersection lies outside the face and is rejected
    # a nearly tangential force with the moment of a right-side contact is still on the right face
    r, f = (-0.2, 0.4, 0.0), (-10.0, -0.3, 0.0)
    fv, m = _wrench(r, f)
    g = contact_geometry(fv, m, CAGE, P0, Q0)
    assert g.face == "+y" and math.dist(g.point_frd, r) < 0.01


def test_degenerate_cases_fall_back():
    # no force
    g = contact_geometry((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), CAGE, (1.0, 2.0, -3.0), Q0)
    assert not g.ok and g.face == "" and g.point_ned == pytest.approx((1.0, 2.0, -3.0))
    g = contact_geometry((float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0), CAGE, P0, Q0)
    assert not g.ok
    # vertical push from below: force-only, bottom face (+z in FRD)
    g = contact_geometry((0.1, 0.0, -20.0), (0.0, 0.0, 0.0), CAGE, P0, Q0)
    assert g.ok and g.method == "force_only" and g.face == "+z"
    assert g.point_frd[2] == pytest.approx(0.2)
    # moment not available: hull point along -f from the centre
    g = contact_geometry((-10.0, 0.0, 0.0), (0.0, 0.0, float("nan")), CAGE, P0, Q0)
    assert g.ok and g.method == "force_only" and g.face == "+x" and g.point_frd == pytest.approx((0.4, 0.0, 0.0))
    # tiny horizontal force: force-only
    g = contact_geometry((-0.2, 0.0, 0.0), (0.0, 0.0, 0.05), CAGE, P0, Q0)
    assert g.method == "force_only"
    # the line misses the cage (moment too large for the force): closest hull point, a front corner
    g = contact_geometry((-10.0, 0.0, 0.0), (0.0, 0.0, 8.0), CAGE, P0, Q0)  # lever arm 0.8 m > 0.4 m
    assert g.ok and g.method == "closest_hull"
    assert g.point_frd == pytest.approx((0.4, 0.4, 0.0)) and g.face == "+x"
    g = contact_geometry((0.0, -10.0, 0.0), (0.0, 0.0, 8.0), CAGE, P0, Q0)  # pushed from the right, arm 0.8 m
    assert g.method == "closest_hull" and g.face == "+y" and g.point_frd == pytest.approx((-0.4, 0.4, 0.0))
    # a line that just misses (noise) gives a point next to the true one, not a jump
    r, f = (0.4, 0.399, 0.0), (-10.0, 0.0, 0.0)
    fv, m = _wrench(r, f)
    m = (m[0], m[1], m[2] * 1.01)
    g = contact_geometry(fv, m, CAGE, P0, Q0)
    assert math.dist(g.point_frd, r) < 0.01


def test_world_transform_yaw_45():
    q = q_from_euler(0.0, 0.0, math.radians(45.0))
    p = (1.0, 2.0, -3.0)
    r, f = (0.4, 0.0, 0.0), (-10.0, 0.0, 0.0)
    fv, m = _wrench(r, f)
    g = contact_geometry(fv, m, CAGE, p, q)
    c = math.sqrt(0.5)
    assert g.face == "+x"
    assert g.point_ned == pytest.approx((1.0 + 0.4 * c, 2.0 + 0.4 * c, -3.0), abs=1e-9)
    assert g.normal_ned == pytest.approx((-c, -c, 0.0), abs=1e-9)  # from the obstacle (north-east) into the vehicle
    assert math.isclose(np.linalg.norm(g.normal_ned), 1.0)


def test_support_point_is_the_corner_of_a_yawed_box_and_the_face_centre_of_a_flush_one():
    """A contact with no point from the wrench (velocity jump, held): where the box meets a surface with normal n.
    Yawed 45 deg to it, the vertical edge half a diagonal out; flush (within 10 deg), the face centre; an offset
    cage centre moves it; the height is the cage centre's; NaN or a vertical normal: None."""
    from companion.contact.geometry import support_point_ned
    n = (-1.0, 0.0, 0.0)  # the surface ahead (north), pushing back south
    p = support_point_ned(CAGE, (1.0, 2.0, -1.5), q_from_euler(0.0, 0.0, math.radians(45.0)), n)
    assert p == pytest.approx((1.0 + 0.4 * math.sqrt(2.0), 2.0, -1.5), abs=1e-9)
    p = support_point_ned(CAGE, (1.0, 2.0, -1.5), q_from_euler(0.0, 0.0, math.radians(5.0)), n)
    assert p[0] - 1.0 == pytest.approx(0.4 * math.cos(math.radians(5.0)), abs=1e-9)
    assert abs(p[1] - 2.0) < 0.4 * math.sin(math.radians(5.0)) + 1e-9  # the face centre, not a corner
    off = Cage(size_m=(0.8, 0.8, 0.4), center_m=(0.1, 0.0, -0.05))
    p = support_point_ned(off, P0, Q0, n)
    assert p == pytest.approx((0.5, 0.0, -0.05), abs=1e-9)
    for bad_n, bad_p in (((0.0, 0.0, 1.0), P0), ((float("nan"), 0.0, 0.0), P0), (n, (float("nan"), 0.0, 0.0))):
        assert support_point_ned(CAGE, bad_p, Q0, bad_n) is None
