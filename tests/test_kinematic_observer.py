"""The velocity observer for the position loop (companion.estimation.kinematic_observer): signs, convergence to the
rate of the FC's position, bias and NaN handling."""

from __future__ import annotations

import math

import pytest

from companion.estimation.kinematic_observer import KinematicObserver
from companion.maths.rotations import q_from_euler, q_rotate, q_conj
from companion.maths.vehicle import GRAVITY_M_S2

G = GRAVITY_M_S2


def _fly(obs, accel_ned, t_end, v0=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0), fc_v_error=(0.0, 0.0, 0.0),
         acc_bias_frd=(0.0, 0.0, 0.0), imu_dt=0.004, pos_every=5):
    """Truth under a constant NED acceleration; the IMU measures the specific force in FRD; the FC's
    position is exact at 50 Hz, its velocity off by ``fc_v_error``."""
    p, v = [0.0, 0.0, -1.0], list(v0)
    f_ned = (accel_ned[0], accel_ned[1], accel_ned[2] - G)
    f_frd = q_rotate(q_conj(q), f_ned)
    acc = tuple(f + b for f, b in zip(f_frd, acc_bias_frd))
    k, t = 0, 0.0
    while True:
        t = k * imu_dt
        obs.predict(t, acc, q)
        if k % pos_every == 0:
            obs.correct(t, tuple(p), tuple(x + e for x, e in zip(v, fc_v_error)))
        if t >= t_end:
            return v  # the truth at the last sample
        for i in range(3):
            p[i] += v[i] * imu_dt + 0.5 * accel_ned[i] * imu_dt * imu_dt
            v[i] += accel_ned[i] * imu_dt
        k += 1


def test_hover_level_is_no_acceleration():
    obs = KinematicObserver()
    v = _fly(obs, (0.0, 0.0, 0.0), 3.0)
    assert max(abs(a - b) for a, b in zip(obs.v_ned, v)) < 1e-6


@pytest.mark.parametrize("q", [q_from_euler(0.3, -0.2, 1.0), (-0.8, 0.0, 0.6, 0.0)])  # incl. a negative scalar
def test_tracks_an_accelerating_vehicle_at_any_attitude(q):
    obs = KinematicObserver()
    v = _fly(obs, (1.0, -0.5, 0.3), 5.0, v0=(0.5, 0.0, 0.0), q=q)
    assert max(abs(a - b) for a, b in zip(obs.v_ned, v)) < 1e-3


def test_the_fc_velocity_error_is_not_followed():
    """The FC's velocity is off by 0.3 m/s (EKF2 on PX4 SIH): the observer's velocity is the rate of
    the FC's position, not the FC's velocity."""
    obs = KinematicObserver()
    v = _fly(obs, (0.0, 0.0, 0.0), 6.0, v0=(1.0, 0.0, 0.0), fc_v_error=(0.3, -0.3, 0.0))
    assert abs(obs.v_ned[0] - v[0]) < 0.01 and abs(obs.v_ned[1] - v[1]) < 0.01


def test_accelerometer_bias_leaves_the_velocity_unbiased():
    obs = KinematicObserver(omega_rad_s=2.0)
    v = _fly(obs, (0.0, 0.0, 0.0), 20.0, acc_bias_frd=(0.2, -0.1, 0.1))
    assert max(abs(a - b) for a, b in zip(obs.v_ned, v)) < 0.01


def test_nan_inputs_are_ignored_and_a_gap_restarts():
    obs = KinematicObserver()
    _fly(obs, (0.0, 0.0, 0.0), 1.0, v0=(0.2, 0.0, 0.0))
    before = obs.v_ned
    obs.predict(1.004, (math.nan, 0.0, -G), (1.0, 0.0, 0.0, 0.0))
    obs.correct(1.004, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert obs.v_ned == before and all(math.isfinite(x) for x in obs.v_ned)
    obs.predict(2.0, (0.0, 0.0, -G), (1.0, 0.0, 0.0, 0.0))  # 1 s without IMU
    assert not obs.ready
    obs.correct(2.0, (5.0, 0.0, -1.0), (0.7, 0.0, 0.0))  # starts again from the FC's estimate
    assert obs.ready and obs.v_ned == (0.7, 0.0, 0.0)


def test_bad_gains_rejected():
    with pytest.raises(ValueError):
        KinematicObserver(omega_rad_s=0.0)
