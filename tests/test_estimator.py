"""External-wrench estimator (companion.estimation.wrench): synthetic exact data and the pybullet simulator."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.config import EstimatorConfig, load_scenario
from companion.estimation.wrench import WrenchEstimator
from companion.maths.rotations import q_from_euler, q_rotate_inv
from companion.maths.vehicle import GRAVITY_M_S2, allocation_matrix, hover_rotor_speed_rad_s

ROOT = Path(__file__).resolve().parents[1]
G = GRAVITY_M_S2
DT = 0.004


@pytest.fixture(scope="module")
def demo():
    return load_scenario(ROOT / "missions" / "demo.yaml")


@pytest.fixture(scope="module")
def veh(demo):
    return demo[1]


class Synth:
    """Exact model data: acc from the force balance, ω integrated (RK4) from J ω' = -ω×Jω + τ + M."""

    def __init__(self, veh, w_rotors=None, q=(1.0, 0.0, 0.0, 0.0), v_ned=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
        self.veh = veh
        self.m = veh.mass_kg
        self.J = np.array(veh.inertia_kgm2, dtype=float)
        self.A = allocation_matrix(veh)
        wh = hover_rotor_speed_rad_s(veh)
        self.w = np.array(w_rotors if w_rotors is not None else [wh] * len(veh.rotors), dtype=float)
        self.q = q
        self.v_ned = v_ned
        self.omega = np.array(omega, dtype=float)
        self.t = 0.0
        self.F_b = np.zeros(3)
        self.M_b = np.zeros(3)

    @property
    def thrust_torque(self):
        u = self.A @ (self.w * self.w)
        return u[0], u[1:]

    def drag_b(self):
        vb = np.array(q_rotate_inv(self.q, self.v_ned))
        d = self.veh.drag
        krd = d.rotor_drag_n_per_m_s_per_rad_s * self.w.sum()
        c = np.array(d.body_quadratic_n_per_m2s2)
        F = -c * np.abs(vb) * vb
        F[:2] -= krd * vb[:2]
        return F

    def _wdot(self, om):
        _, tau = self.thrust_torque
        return (-np.cross(om, self.J * om) + tau + self.M_b) / self.J

    def advance(self, dt, sub=4):
        h = dt / sub
        for _ in range(sub):
            om = self.omega
            k1 = self._wdot(om)
            k2 = self._wdot(om + 0.5 * h * k1)
            k3 = self._wdot(om + 0.5 * h * k2)
            k4 = self._wdot(om + h * k3)
            self.omega = om + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.t += dt

    def acc_b(self):
        T, _ = self.thrust_torque
        return tuple((self.F_b - np.array([0.0, 0.0, T]) + self.drag_b()) / self.m)

    def feed(self, est, dt=DT, acc_bias=(0.0, 0.0, 0.0), esc=True, thrust_cmd=None):
        self.advance(dt)
        a = self.acc_b()
        a = (a[0] + acc_bias[0], a[1] + acc_bias[1], a[2] + acc_bias[2])
        T, _ = self.thrust_torque
        return est.update(
            self.t, a, tuple(self.omega), self.q, self.v_ned,
            tuple(self.w) if esc else None, T if thrust_cmd is None else thrust_cmd,
        )


def _est(veh, **kw):
    return WrenchEstimator(veh, EstimatorConfig(**kw))


def test_level_hover_gives_zero_and_signs(veh):
    est = _est(veh)
    s = Synth(veh)
    for _ in range(50):
        e = s.feed(est)
    assert e.valid and e.source == "esc" and e.moment_valid
    assert e.thrust_n == pytest.approx(veh.mass_kg * G, rel=1e-9)
    assert max(abs(x) for x in e.f_ext_frd) < 1e-9
    assert max(abs(x) for x in e.m_ext_frd) < 1e-9
    # a push along +x_b and a positive yaw moment give +f_x, +m_z
    s.F_b = np.array([5.0, 0.0, 0.0])
    s.M_b = np.array([0.0, 0.0, 0.4])
    for _ in range(100):
        e = s.feed(est)
    assert e.f_ext_frd[0] == pytest.approx(5.0, rel=1e-3) and abs(e.f_ext_frd[1]) < 1e-6
    assert e.m_ext_frd[2] == pytest.approx(0.4, rel=1e-3) and abs(e.m_ext_frd[0]) < 1e-6


def test_converges_within_1pct_after_5_over_K(veh):
    cfg = EstimatorConfig()
    est = WrenchEstimator(veh, cfg)
    # unequal rotor speeds: nonzero control torque, the vehicle spins up under τ + M
    wh = hover_rotor_speed_rad_s(veh)
    s = Synth(veh, w_rotors=[wh * (1.0 + 0.01 * math.sin(i)) for i in range(8)], q=q_from_euler(0.2, -0.1, 1.0),
              omega=(0.3, -0.2, 0.5))
    for _ in range(25):
        s.feed(est)
    F = np.array([3.0, -4.0, 2.0])
    M = np.array([0.5, -0.3, 0.8])
    s.F_b, s.M_b = F, M
    n_f = math.ceil(5.0 / cfg.k_force_1_s[0] / DT)
    n_m = math.ceil(5.0 / cfg.k_moment_1_s[0] / DT)
    hist = [s.feed(est) for _ in range(max(n_f, n_m))]
    ef, em = hist[n_f - 1], hist[n_m - 1]
    assert np.allclose(ef.f_ext_frd, F, rtol=0.01, atol=0.01 * np.linalg.norm(F))
    assert np.allclose(em.m_ext_frd, M, rtol=0.01, atol=0.01 * np.linalg.norm(M))
    # and not before: it is a first-order filter, not a pass-through (the test can fail)
    assert abs(hist[2].f_ext_frd[0] - F[0]) > 0.1 * abs(F[0])
    assert abs(hist[2].m_ext_frd[2] - M[2]) > 0.1 * abs(M[2])
    for _ in range(100):
        e = s.feed(est)
    assert np.allclose(e.f_ext_frd, F, atol=1e-6) and np.allclose(e.m_ext_frd, M, atol=2e-4)
    # the high-pass copy decays during the sustained wrench
    assert np.linalg.norm(e.f_hp_frd) < 0.5 * np.linalg.norm(F)


def test_dropped_and_irregular_samples_still_converge(veh):
    est = _est(veh)
    s = Synth(veh, omega=(0.2, 0.1, -0.4))
    s.feed(est)
    s.F_b, s.M_b = np.array([-6.0, 2.0, 0.0]), np.array([0.0, 0.3, -0.6])
    rng = np.random.default_rng(1)
    for _ in range(300):
        dt = DT * (0.5 + rng.random()) * (rng.integers(1, 4))  # jitter and 0-2 dropped samples
        e = s.feed(est, dt=dt)
    assert np.allclose(e.f_ext_frd, s.F_b, atol=1e-3)
    assert np.allclose(e.m_ext_frd, s.M_b, atol=2e-3)
    # a gap longer than max_gap restarts the observer without a spike
    e = s.feed(est, dt=0.3)
    assert e.valid
    assert np.allclose(e.m_ext_frd, s.M_b, atol=2e-3)
    for _ in range(5):
        e = s.feed(est)
    assert np.allclose(e.m_ext_frd, s.M_b, atol=2e-3)


def test_repeated_timestamp_and_nan(veh):
    est = _est(veh)
    s = Synth(veh)
    for _ in range(20):
        e = s.feed(est)
    # repeated timestamp with garbage data: ignored
    e2 = est.update(s.t, (100.0, 0.0, 0.0), (5.0, 5.0, 5.0), s.q, None, tuple(s.w), None)
    assert e2 is e
    e3 = est.update(s.t - 0.001, (100.0, 0.0, 0.0), (5.0, 5.0, 5.0), s.q, None, tuple(s.w), None)
    assert e3 is e
    # NaN: skipped, last estimate kept, flagged invalid
    e4 = est.update(s.t + DT, (float("nan"), 0.0, -G), (0.0, 0.0, 0.0), s.q, None, tuple(s.w), None)
    assert not e4.valid and e4.f_ext_frd == e.f_ext_frd
    e5 = est.update(s.t + DT, (0.0, 0.0, -G), (0.0, float("inf"), 0.0), s.q, None, tuple(s.w), None)
    assert not e5.valid
    s.t += DT
    s.F_b = np.array([0.0, 3.0, 0.0])
    for _ in range(100):
        e = s.feed(est)
    assert e.valid and e.f_ext_frd[1] == pytest.approx(3.0, rel=1e-3)
    assert max(abs(x) for x in e.m_ext_frd) < 1e-6
    # NaN in a rotor speed: treated as stale ESC data
    w = list(s.w)
    w[3] = float("nan")
    e = est.update(s.t + DT, s.acc_b(), tuple(s.omega), s.q, None, w, s.thrust_torque[0])
    assert e.valid and e.source == "command" and not e.moment_valid


def test_esc_stale_falls_back_to_command(veh):
    est = _est(veh)
    s = Synth(veh)
    s.F_b, s.M_b = np.array([2.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.5])
    for _ in range(100):
        e = s.feed(est)
    m_before = e.m_ext_frd
    for _ in range(50):
        e = s.feed(est, esc=False)
    assert e.source == "command" and e.valid and not e.moment_valid and e.moment_source == "gyro"
    # the gyro channel starts from "the current torque is the control torque": a constant external
    # moment is indistinguishable from it, so m̂ is ~0 (and never fed to detection)
    assert np.linalg.norm(e.m_ext_frd) < 1e-6 and m_before[2] == pytest.approx(0.5, rel=1e-3)
    assert e.f_ext_frd[0] == pytest.approx(2.0, abs=1e-6) and abs(e.f_ext_frd[2]) < 1e-6
    # command thrust goes through the motor lag: a thrust step shows up gradually
    T0 = s.thrust_torque[0]
    e = s.feed(est, esc=False, thrust_cmd=T0 + 10.0)
    assert 0.0 < e.f_ext_frd[2] < 5.0  # modelled thrust rose partially (lag + filter); actual did not
    for _ in range(100):
        e = s.feed(est, esc=False, thrust_cmd=T0 + 10.0)
    assert e.f_ext_frd[2] == pytest.approx(10.0, rel=1e-3)  # thrust model believes 10 N more than the acceleration shows
    # no ESC, no command: invalid
    e = s.feed(est, esc=False, thrust_cmd=float("nan"))
    assert not e.valid and e.source == "none"
    # ESC back: the observer restarts and the moment converges again
    for _ in range(100):
        e = s.feed(est)
    assert e.source == "esc" and e.moment_valid
    assert e.m_ext_frd[2] == pytest.approx(0.5, rel=1e-3)


def test_drag_compensation_in_fast_flight(veh):
    v = (3.0 * math.cos(0.4), 3.0 * math.sin(0.4), 0.0)
    q = q_from_euler(0.0, -0.05, 0.4)
    res = {}
    for comp in (True, False):
        est = _est(veh, drag_compensation=comp)
        s = Synth(veh, q=q, v_ned=v)
        for _ in range(100):
            e = s.feed(est)
        res[comp] = e.f_ext_frd
    drag = Synth(veh, q=q, v_ned=v).drag_b()
    assert np.linalg.norm(drag) > 2.0  # the drag of 3 m/s is significant
    assert np.linalg.norm(res[True]) < 1e-6
    assert np.allclose(res[False], drag, atol=1e-6)  # uncompensated drag would look like a contact force


def test_calibration_subtracts_accelerometer_bias(veh):
    est = _est(veh)
    bias = (0.10, -0.05, 0.08)
    s = Synth(veh)
    rng = np.random.default_rng(0)
    for _ in range(25):
        s.feed(est, acc_bias=bias)
    est.calibration_start(s.t)
    for _ in range(300):
        noisy = tuple(b + 0.01 * x for b, x in zip(bias, rng.standard_normal(3)))
        s.feed(est, acc_bias=noisy)
    cal = est.calibration_finish(s.t)
    assert cal.ok and cal.n_samples == 300 and est.calibration is cal
    assert np.allclose(cal.force_offset_frd, np.array(bias) * veh.mass_kg, atol=0.01)
    assert np.allclose(cal.moment_offset_frd, 0.0, atol=1e-6)
    assert cal.thrust_ratio == pytest.approx(1.0 - bias[2] * veh.mass_kg / (veh.mass_kg * G), rel=1e-3)
    assert cal.thrust_cmd_ratio == pytest.approx(1.0)
    cov = np.array(cal.force_cov)
    assert cov.shape == (3, 3) and np.all(np.diag(cov) > 0.0) and np.allclose(cov, cov.T)
    e = s.feed(est, acc_bias=bias)
    assert e.calibrated
    assert np.linalg.norm(e.f_ext_frd) < 0.1  # immediately, no transient (noise 0.075 N per sample, filtered)
    s.F_b = np.array([0.0, 0.0, -4.0])
    for _ in range(100):
        e = s.feed(est, acc_bias=bias)
    assert np.allclose(e.f_ext_frd, (0.0, 0.0, -4.0), atol=0.03)


def test_calibration_too_few_samples(veh):
    est = _est(veh)
    s = Synth(veh)
    est.calibration_start(0.0)
    for _ in range(20):
        s.feed(est)
    cal = est.calibration_finish(s.t)
    assert not cal.ok and "too few" in cal.message and cal.thrust_ratio is None
    assert est.calibration is None
    with pytest.raises(RuntimeError):
        est.calibration_finish(s.t)


def test_physics_hover_then_known_wrench(demo):
    from sitl_shim.fc.inner_loop import InnerLoop
    from sitl_shim.physics.sensors import Sensors
    from sitl_shim.physics.world import SimWorld

    sc, veh = demo
    world = SimWorld(sc, veh)
    try:
        sens = Sensors(sc.sim, veh, seed=3)
        il = InnerLoop(veh)
        est = WrenchEstimator(veh, EstimatorConfig())
        wh = hover_rotor_speed_rad_s(veh)
        world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
        T = veh.mass_kg * G
        rpm_to_rad = 2.0 * math.pi / 60.0
        cmd = [wh] * 8
        log = []
        F_ned, M_frd = (10.0, 0.0, 0.0), (0.0, 0.0, 1.0)
        cal = None
        for k in range(round(2.8 / world.dt)):
            s = world.state()
            if k % 2 == 0:
                cmd = il.update(2 * world.dt, s.q_ned_frd, s.omega_frd, (1.0, 0.0, 0.0, 0.0), None, T)
            world.step(cmd)
            s = world.state()
            sens.accumulate(s)
            if (k + 1) % 4 == 0:
                imu = sens.read_imu(s.t_s)
                q, _ = sens.read_attitude(s)
                _, v = sens.read_position(s)
                w = tuple(x * rpm_to_rad for x in sens.read_esc_rpm(s))
                e = est.update(imu.time_usec * 1e-6, imu.acc_frd, imu.gyro_frd, q, v, w, T)
                log.append((s.t_s, e, s.q_ned_frd))
            if k == 300:
                est.calibration_start(s.t_s)
            if k == 1300:
                cal = est.calibration_finish(s.t_s)
            if k == 1600:
                world.set_test_wrench(F_ned, M_frd)
        assert cal is not None and cal.ok
        assert 0.95 < cal.thrust_ratio < 1.05
        # hover before the push (after calibration) is quiet
        pre = [e for t, e, _ in log if 1.302 < t < 1.6]
        assert all(e.calibrated for e in pre)
        assert max(np.linalg.norm(e.f_ext_frd) for e in pre) < 0.3
        assert max(np.linalg.norm(e.m_ext_frd) for e in pre) < 0.05
        tail = [(e, q) for t, e, q in log if t > 2.3]
        f = np.mean([e.f_ext_frd for e, _ in tail], axis=0)
        m = np.mean([e.m_ext_frd for e, _ in tail], axis=0)
        f_true = np.mean([q_rotate_inv(q, F_ned) for _, q in tail], axis=0)
        assert f_true[0] > 9.5
        assert np.linalg.norm(f - f_true) < 0.1 * np.linalg.norm(f_true), (f, f_true)
        assert f[0] > 0.0 and m[2] > 0.0
        assert np.linalg.norm(m - np.array(M_frd)) < 0.1 * np.linalg.norm(M_frd), m
        # converged quickly: 0.2 s after the push
        early = [e for t, e, _ in log if 1.82 < t < 1.86]
        assert all(e.f_ext_frd[0] > 9.0 and e.m_ext_frd[2] > 0.85 for e in early)
    finally:
        world.close()
