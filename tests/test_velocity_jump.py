"""Velocity-jump channel (companion.contact.velocity_jump): an impulse between two sparse IMU samples."""

from __future__ import annotations

import math

import pytest

from companion.contact.velocity_jump import VelocityJump
from companion.maths.rotations import q_from_euler, q_rotate_inv
from companion.maths.vehicle import GRAVITY_M_S2 as G

Q0 = (1.0, 0.0, 0.0, 0.0)


def _fly(vj: VelocityJump, t_end: float, accel_ned, imu_dt=0.02, pos_dt=1 / 30, impulse=None, q=Q0):
    """Constant NED acceleration (gravity compensated by thrust) seen by a 50 Hz IMU and 30 Hz positions; an
    optional velocity ``impulse`` (t, dv_ned) the IMU does not see. Returns every residual formed."""
    out = []
    v = [0.0, 0.0, 0.0]
    t, dt = 0.0, 0.001
    next_imu, next_pos = 0.0, 0.0
    acc_frd = q_rotate_inv(q, (accel_ned[0], accel_ned[1], accel_ned[2] - G))
    while t <= t_end + 1e-9:
        if impulse is not None and abs(t - impulse[0]) < dt / 2:
            v = [v[i] + impulse[1][i] for i in range(3)]
        if t >= next_imu - 1e-9:
            vj.imu(t, acc_frd, q)
            next_imu += imu_dt
        if t >= next_pos - 1e-9:
            vj.position(t, tuple(v))
            next_pos += pos_dt
        r = vj.take()
        if r is not None:
            out.append((t, r, vj.residual_ned))
        v = [v[i] + accel_ned[i] * dt for i in range(3)]
        t += dt
    return out


@pytest.mark.parametrize("yaw", [0.0, 2.0])
def test_consistent_motion_leaves_no_residual(yaw):
    vj = VelocityJump(0.15)
    res = _fly(vj, 2.0, (2.0, -1.0, 0.5), q=q_from_euler(0.1, -0.2, yaw))
    assert len(res) > 50
    assert max(r for _, r, _ in res) < 0.01  # the hold's error only (acceleration constant: rounding)
    assert not any(vj.jumped(r) for _, r, _ in res)


def test_an_impulse_between_imu_samples_is_found_once_with_its_direction():
    vj = VelocityJump(0.15)
    res = _fly(vj, 2.0, (0.0, 0.0, 0.0), impulse=(1.011, (-0.55, 0.1, 0.0)))  # between the 1.00 and 1.02 samples
    hits = [(t, r, d) for t, r, d in res if vj.jumped(r)]
    assert len(hits) == 1
    t, r, d = hits[0]
    assert 1.011 <= t <= 1.011 + 1 / 30 + 0.02 + 1e-6  # at the first position sample after it (and its IMU)
    assert r == pytest.approx(math.hypot(0.55, 0.1), abs=0.01)
    assert d[0] == pytest.approx(-0.55, abs=0.01) and d[1] == pytest.approx(0.1, abs=0.01)


def test_a_position_waits_for_the_imu_to_reach_its_time_and_bad_input_is_ignored():
    vj = VelocityJump(0.15)
    vj.imu(0.0, (0.0, 0.0, -G), Q0)
    vj.position(0.0, (0.0, 0.0, 0.0))
    vj.imu(0.02, (0.0, 0.0, -G), Q0)
    vj.position(0.03, (0.3, 0.0, 0.0))  # ahead of the IMU: not formed yet
    assert vj.take() is None
    vj.position(math.nan, (0.0, 0.0, 0.0))
    vj.imu(math.inf, (0.0, 0.0, -G), Q0)
    vj.imu(0.01, (0.0, 0.0, -G), Q0)  # reordered: ignored
    vj.imu(0.04, (0.0, 0.0, -G), Q0)
    assert vj.take() == pytest.approx(0.3)
    assert vj.take() is None  # once
    assert not VelocityJump(0.0).jumped(10.0)  # 0 turns the channel off


def test_impulse_direction_is_the_imus_when_a_sample_caught_the_impact():
    """The IMU's sample at t = 1.00 s caught the impact's peak, -60 m/s^2 along x for 4 ms (0.24 m/s of a
    -0.5 m/s change in all), and its zero-order hold spreads it over the 20 ms interval (1.2 m/s): the
    residual then points the wrong way (+x), the integral the impact's way."""
    vj = VelocityJump(0.15)
    vj.imu(0.98, (0.0, 0.0, -G), Q0)
    vj.position(0.98, (0.0, 0.0, 0.0))
    vj.imu(1.00, (-60.0, 0.0, -G), Q0)
    vj.imu(1.02, (0.0, 0.0, -G), Q0)
    vj.position(1.02, (-0.5, 0.0, 0.0))
    assert vj.take() is not None
    assert vj.residual_ned[0] > 0.0  # the residual: wrong way
    d = vj.impulse_ned()
    assert d[0] == pytest.approx(-1.2) and abs(d[1]) < 1e-12 and abs(d[2]) < 1e-9
    # the FC's estimate lagging the impulse (it shows a little of it, sideways): still the IMU's direction
    vj3 = VelocityJump(0.15)
    vj3.imu(0.98, (0.0, 0.0, -G), Q0)
    vj3.position(0.98, (2.0, 1.0, 0.0))
    vj3.imu(1.00, (-60.0, -20.0, -G), Q0)
    vj3.imu(1.02, (0.0, 0.0, -G), Q0)
    vj3.position(1.02, (2.05, 1.1, 0.0))
    vj3.take()
    d3 = vj3.impulse_ned()
    assert d3[0] < 0.0 and d3[1] < 0.0 and d3[0] / d3[1] == pytest.approx(3.0)
    # an impulse the IMU missed (a mild deceleration in its samples): the residual
    vj2 = VelocityJump(0.15)
    vj2.imu(0.98, (0.0, 0.0, -G), Q0)
    vj2.position(0.98, (1.0, 0.0, 0.0))
    vj2.imu(1.00, (-2.0, 0.0, -G), Q0)
    vj2.imu(1.02, (-2.0, 0.0, -G), Q0)
    vj2.position(1.02, (0.4, 0.1, 0.0))
    assert vj2.take() == pytest.approx(math.hypot(0.52, 0.1))
    assert vj2.impulse_ned() == vj2.residual_ned == pytest.approx((-0.52, 0.1, 0.0))
