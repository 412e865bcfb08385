"""The shim's own rotation math against the companion's: two independent implementations of the
same conventions (w-first Hamilton quaternions, q_ned_frd body to world, PX4 ZYX Euler) must agree,
and each must satisfy the definitions on its own (a sign error in both would not cancel here)."""

import math
import random

import pytest

from companion.maths import rotations as C
from sitl_shim.physics import shim_math as S


def _rand_q(rng):
    q = [rng.gauss(0, 1) for _ in range(4)]
    return S.quat_unit(q)


def test_definitions_independent_of_the_companion():
    # yaw 90 deg: body x (forward) points east in NED
    q = S.quat_from_euler_zyx(0.0, 0.0, math.pi / 2)
    assert S.body_to_world(q, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0), abs=1e-12)
    # pitch up 30 deg: body x points up (negative down)
    q = S.quat_from_euler_zyx(0.0, math.radians(30), 0.0)
    assert S.body_to_world(q, (1.0, 0.0, 0.0))[2] == pytest.approx(-0.5, abs=1e-12)
    # roll right 30 deg: the right wing (body y) goes down
    q = S.quat_from_euler_zyx(math.radians(30), 0.0, 0.0)
    assert S.body_to_world(q, (0.0, 1.0, 0.0))[2] == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(ValueError):
        S.quat_unit((0.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError):
        S.quat_unit((math.nan, 0.0, 0.0, 1.0))


def test_agrees_with_the_companion_on_random_rotations():
    rng = random.Random(7)
    for _ in range(200):
        q, p = _rand_q(rng), _rand_q(rng)
        v = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2))
        assert S.body_to_world(q, v) == pytest.approx(C.q_rotate(q, v), abs=1e-12)
        assert S.world_to_body(q, v) == pytest.approx(C.q_rotate_inv(q, v), abs=1e-12)
        assert S.quat_product(q, p) == pytest.approx(C.q_mul(q, p), abs=1e-12)
        assert S.euler_zyx(q) == pytest.approx(C.q_to_euler(q), abs=1e-9)
        assert S.heading(q) == pytest.approx(C.yaw_of(q), abs=1e-9)
        m = S.matrix_quat(S.quat_matrix(q))
        qq = q if q[0] >= 0 else tuple(-c for c in q)
        assert m == pytest.approx(qq, abs=1e-9)
        # antipodal quaternions are the same rotation
        assert S.body_to_world(tuple(-c for c in q), v) == pytest.approx(S.body_to_world(q, v), abs=1e-12)
