"""Physics, sensors and inner loop of the SITL shim (sitl_shim.physics.world / inner_loop / sensors / frames)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from companion.config import load_scenario, load_vehicle, parse_model, Scenario
from scenario_schema import PositionError
from companion.maths.rotations import q_rotate_inv, q_from_euler, q_rotate, q_to_euler, q_to_R, tilt_rad, yaw_of
from companion.maths.vehicle import GRAVITY_M_S2, allocation_matrix, hover_rotor_speed_rad_s
from sitl_shim.physics import frames
from sitl_shim.fc.inner_loop import InnerLoop, Mixer, PositionController
from sitl_shim.physics.sensors import Sensors
from sitl_shim.physics.world import SimWorld

ROOT = Path(__file__).resolve().parents[1]
G = GRAVITY_M_S2


def _scenario(**world) -> tuple[Scenario, object]:
    _, vehicle = load_scenario(ROOT / "missions" / "demo.yaml")
    data = {
        "name": "t",
        "vehicle": "x8",
        "world": world,
        "start": {"position_m": [0.0, 0.0], "yaw_deg": 0},
        "mission": {"waypoints": [{"position_m": [0.0, 0.0, -1.0]}]},
    }
    return parse_model(Scenario, data, "test"), vehicle


@pytest.fixture(scope="module")
def demo():
    return load_scenario(ROOT / "missions" / "demo.yaml")


@pytest.fixture
def world(demo):
    sc, veh = demo
    w = SimWorld(sc, veh)
    yield w
    w.close()


def _hover_speed(veh):
    return hover_rotor_speed_rad_s(veh)


# --------------------------------------------------------------------------- frames


def _R_pb(q_xyzw):
    return np.array(p.getMatrixFromQuaternion(q_xyzw)).reshape(3, 3)


def test_frames_round_trip_and_rotation_consistency():
    rng = np.random.default_rng(3)
    D = np.diag([1.0, -1.0, -1.0])
    for _ in range(20):
        v = tuple(rng.normal(size=3))
        assert np.allclose(frames.pb_to_ned(frames.ned_to_pb(v)), v)
        q = tuple(rng.normal(size=4))
        q = tuple(np.array(q) / np.linalg.norm(q))
        q_pb = frames.q_ned_frd_to_pb(q)
        assert np.allclose(frames.q_pb_to_ned_frd(q_pb), q)
        # R_nwu_flu = D R_ned_frd D
        assert np.allclose(_R_pb(q_pb), D @ np.array(q_to_R(q)) @ D, atol=1e-12)
    assert frames.yaw_ned_to_pb(0.3) == -0.3


def test_frames_nose_up_stays_nose_up():
    q = q_from_euler(0.0, math.radians(20), 0.0)  # positive pitch = nose up in NED/FRD
    nose_ned = q_rotate(q, (1.0, 0.0, 0.0))
    assert nose_ned[2] < -0.3  # nose points up (negative down)
    nose_pb = _R_pb(frames.q_ned_frd_to_pb(q)) @ np.array([1.0, 0.0, 0.0])  # FLU forward
    assert nose_pb[2] > 0.3  # z-up world: nose up
    # and a right-wing-down roll lowers the right (FRD +y, FLU -y) side
    q = q_from_euler(math.radians(20), 0.0, 0.0)
    right_pb = _R_pb(frames.q_ned_frd_to_pb(q)) @ np.array([0.0, -1.0, 0.0])
    assert right_pb[2] < -0.3


# --------------------------------------------------------------------------- world


def test_spawn_landed_at_start(demo):
    sc, veh = demo
    w = SimWorld(sc, veh)
    try:
        assert w.obstacle_names == ["floor", "far_wall"]
        s = w.state()
        assert s.p_ned == pytest.approx((0.0, 0.0, -0.2))
        for _ in range(300):
            w.step([0.0] * 8)
        s = w.state()
        assert s.p_ned[2] == pytest.approx(-0.2, abs=2e-3)
        c = w.contacts()
        assert [x.obstacle for x in c] == ["floor", "far_wall"]
        assert c[0].in_contact and not c[1].in_contact and c[1].point_ned is None
        # floor pushes up (-z NED) with the weight, at the cage bottom under the CoM
        assert c[0].force_ned == pytest.approx((0.0, 0.0, -veh.mass_kg * G), abs=0.05)
        assert c[0].point_ned == pytest.approx((0.0, 0.0, 0.0), abs=2e-3)
        f_frd, m_frd = w.contact_wrench_frd()
        assert f_frd == pytest.approx((0.0, 0.0, -veh.mass_kg * G), abs=0.05)
        assert m_frd == pytest.approx((0.0, 0.0, 0.0), abs=0.02)
    finally:
        w.close()


def test_hover_equilibrium(world, demo):
    _, veh = demo
    wh = _hover_speed(veh)
    world.reset_pose((1.0, 2.0, -2.0), (1.0, 0.0, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
    for _ in range(1000):
        world.step([wh] * 8)
    s = world.state()
    assert abs(s.p_ned[2] + 2.0) < 0.02
    assert math.dist(s.p_ned[:2], (1.0, 2.0)) < 0.01
    assert tilt_rad(s.q_ned_frd) < 1e-3
    thrust = sum(r.k_f * w * w for r, w in zip(veh.rotors, s.rotor_speed_rad_s))
    assert thrust == pytest.approx(veh.mass_kg * G, rel=1e-6)
    assert s.t_s == pytest.approx(1.0)


def test_motor_first_order_time_constant(world, demo):
    _, veh = demo
    tau = veh.motor.time_constant_s
    world.reset_pose((0.0, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))
    cmd = 3000.0
    n = round(tau / world.dt)
    for _ in range(n):
        world.step([cmd] * 8)
    w = world.state().rotor_speed_rad_s
    assert w[0] / cmd == pytest.approx(1.0 - math.exp(-1.0), abs=0.01)
    for _ in range(8 * n):
        world.step([1e9] * 8)  # saturates at max speed
    assert max(world.state().rotor_speed_rad_s) <= veh.motor.max_speed_rad_s + 1e-9
    assert world.state().rotor_speed_rad_s[0] > 0.99 * veh.motor.max_speed_rad_s


def test_test_wrench_gives_expected_acceleration(world, demo):
    _, veh = demo
    m = veh.mass_kg
    J = veh.inertia_kgm2
    yaw = math.radians(90)
    world.reset_pose((0.0, 0.0, -3.0), q_from_euler(0.0, 0.0, yaw))
    F = (2.0 * m, -1.0 * m, -m * G + 0.5 * m)  # expected acc (2, -1, 0.5) NED
    M = (0.3, 0.0, 0.5)  # FRD
    world.set_test_wrench(F, M)
    assert world.test_wrench() == (F, M)
    for _ in range(50):
        world.step([0.0] * 8)
    s = world.state()
    assert s.acc_ned == pytest.approx((2.0, -1.0, 0.5), abs=1e-3)
    # omega_dot = J^-1 (M - w x J w); body rates stay small over 50 ms
    assert s.omega_frd[0] == pytest.approx(0.3 / J[0] * 0.05, rel=0.03)
    assert s.omega_frd[2] == pytest.approx(0.5 / J[2] * 0.05, rel=0.03)
    # positive body-z moment turns the nose clockwise seen from above: yaw increases
    assert yaw_of(s.q_ned_frd) > yaw
    # positive body-x moment rolls right wing down, even when yawed 90 deg
    assert q_to_euler(s.q_ned_frd)[0] > 0.0
    # the motion-derived external wrench recovers the applied one (FRD), rotors off or spinning
    f_ext, m_ext = world.external_wrench_frd()
    assert f_ext == pytest.approx(q_rotate_inv(s.q_ned_frd, F), abs=0.02)
    assert m_ext == pytest.approx(M, abs=0.01)
    w = _hover_speed(veh)
    world.reset_pose((0.0, 0.0, -3.0), q_from_euler(0.0, 0.0, yaw), rotor_speed_rad_s=[w] * 8)
    world.set_test_wrench((5.0, 0.0, 0.0), (0.0, 0.0, 0.2))
    for _ in range(20):
        world.step([w * 1.02] * 4 + [w * 0.98] * 4)  # thrust and rotor torques are not "external"
    f_ext, m_ext = world.external_wrench_frd()
    assert f_ext == pytest.approx(q_rotate_inv(world.state().q_ned_frd, (5.0, 0.0, 0.0)), abs=0.02)
    assert m_ext == pytest.approx((0.0, 0.0, 0.2), abs=0.01)


def test_gyroscopic_term_torque_free(world, demo):
    _, veh = demo
    J = veh.inertia_kgm2
    world.reset_pose((0.0, 0.0, -50.0), (1.0, 0.0, 0.0, 0.0), omega_frd=(0.0, 1.0, 5.0))
    world.set_test_wrench((0.0, 0.0, -veh.mass_kg * G), (0.0, 0.0, 0.0))
    for _ in range(10):
        world.step([0.0] * 8)
    # Euler: J_x w_x' = (J_y - J_z) w_y w_z
    assert world.state().omega_frd[0] == pytest.approx((J[1] - J[2]) / J[0] * 5.0 * 0.01, rel=0.02)


def test_free_fall_and_drag(world, demo):
    _, veh = demo
    world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0))
    world.step([0.0] * 8)
    assert world.state().acc_ned == pytest.approx((0.0, 0.0, G), abs=1e-6)
    # moving north at 2 m/s in hover: rotor drag and body drag decelerate
    wh = _hover_speed(veh)
    world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), v_ned=(2.0, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
    world.step([wh] * 8)
    expect = -(veh.drag.rotor_drag_n_per_m_s_per_rad_s * 8 * wh * 2.0 + veh.drag.body_quadratic_n_per_m2s2[0] * 4.0) / veh.mass_kg
    assert world.state().acc_ned[0] == pytest.approx(expect, rel=0.01)


def test_wind_mean_and_gusts():
    sc, veh = _scenario()
    sc = sc.model_copy(update={"sim": sc.sim.model_copy(update={"wind": sc.sim.wind.model_copy(update={"mean_ned_m_s": (1.0, 0.0, 0.0)})})})
    w = SimWorld(sc, veh)
    try:
        assert w.wind_ned() == (1.0, 0.0, 0.0)
        wh = _hover_speed(veh)
        w.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
        w.step([wh] * 8)
        assert w.state().acc_ned[0] > 0.0  # still air relative to a 1 m/s north wind: pushed north
    finally:
        w.close()
    gust = sc.sim.wind.model_copy(update={"gust_std_m_s": 0.5, "gust_tau_s": 0.5})
    sc2 = sc.model_copy(update={"sim": sc.sim.model_copy(update={"wind": gust})})
    a, b = SimWorld(sc2, veh, seed=5), SimWorld(sc2, veh, seed=5)
    try:
        xs = []
        for _ in range(3000):
            a.step([0.0] * 8)
            b.step([0.0] * 8)
            xs.append(a.wind_ned())
        assert a.wind_ned() == b.wind_ned()  # reproducible from the seed
        xs = np.array(xs)
        assert 0.2 < xs[:, 1].std() < 1.0 and abs(xs[:, 0].mean() - 1.0) < 0.6
    finally:
        a.close()
        b.close()


def _push_into(sc, veh, p0, force_ned, steps=400):
    w = SimWorld(sc, veh)
    w.reset_pose(p0, (1.0, 0.0, 0.0, 0.0))
    fx, fy, fz = force_ned
    w.set_test_wrench((fx, fy, fz - veh.mass_kg * G), (0.0, 0.0, 0.0))  # gravity cancelled
    for _ in range(steps):
        w.step([0.0] * 8)
    return w


def test_wall_contact_force_and_point():
    sc, veh = _scenario(
        walls=[{"name": "w", "position_m": [3.0, 0.5], "yaw_deg": 90, "length_m": 4.0, "height_m": 3.0, "thickness_m": 0.2}]
    )
    # wall faces north-south; its south face is at north = 2.9. Vehicle front face at 2.85.
    w = _push_into(sc, veh, (2.45, 0.0, -1.5), (20.0, 0.0, 0.0))
    try:
        s = w.state()
        assert s.p_ned[0] == pytest.approx(2.5, abs=0.01)  # cage front (0.4 m) on the face
        c = w.contacts()
        assert [x.obstacle for x in c] == ["floor", "w"]
        assert not c[0].in_contact
        cw = c[1]
        assert cw.in_contact
        assert cw.force_ned[0] == pytest.approx(-20.0, abs=0.5)  # pushes the vehicle away (south)
        assert abs(cw.force_ned[1]) < 0.5 and abs(cw.force_ned[2]) < 0.5
        assert cw.point_ned[0] == pytest.approx(2.9, abs=0.01)  # on the wall face
        assert abs(cw.point_ned[1]) < 0.05 and cw.point_ned[2] == pytest.approx(-1.5, abs=0.05)
        f_frd, m_frd = w.contact_wrench_frd()
        assert f_frd == pytest.approx(cw.force_ned, abs=1e-3)  # ~level, yaw 0: FRD ~ NED
        assert np.linalg.norm(m_frd) < 0.2
    finally:
        w.close()


@pytest.mark.parametrize("kind", ["wall", "cylinder"])
def test_reported_contact_force_matches_motion_while_sliding(kind):
    """Pressed 20 N into a wall (or a pole) while sliding east: the per-obstacle force the shim
    reports (normal + friction) is the force the motion shows, and its friction opposes the slide.
    (pybullet reports the friction on the engine's body A; the vehicle is body B for walls.)"""
    obstacle = ({"walls": [{"name": "o", "position_m": [3.0, 0.5], "yaw_deg": 90, "length_m": 8.0, "height_m": 3.0,
                            "thickness_m": 0.2}]} if kind == "wall" else
                {"cylinders": [{"name": "o", "position_m": [3.0, 0.0, -1.5], "radius_m": 0.1, "length_m": 3.0,
                                "axis": "vertical"}]})
    sc, veh = _scenario(**obstacle)
    w = SimWorld(sc, veh)
    try:
        w.reset_pose((2.5, -0.1, -1.5), (1.0, 0.0, 0.0, 0.0), v_ned=(0.0, 0.6, 0.0))
        w.set_test_wrench((20.0, 0.0, -veh.mass_kg * G), (0.0, 0.0, 0.0))
        checked = 0
        for _ in range(60):
            w.step([0.0] * 8)
            c = w.contacts()[1]
            s = w.state()
            if np.linalg.norm(c.force_ned) < 1.0:  # the first steps, before the face loads
                continue
            R = np.array(q_to_R(s.q_ned_frd))
            f_motion = R @ np.array(w.external_wrench_frd()[0]) - np.array(w.test_wrench()[0])
            assert np.array(c.force_ned) == pytest.approx(f_motion, abs=0.05 * np.linalg.norm(f_motion) + 0.05)
            assert c.force_ned[0] < -15.0  # the normal force pushes the vehicle back (south)
            assert c.force_ned[1] < -1.0  # friction against the eastward slide
            checked += 1
        assert checked > 20
    finally:
        w.close()


def test_wall_yaw_and_cylinders_orientation():
    sc, veh = _scenario(
        walls=[{"name": "ew", "position_m": [0.0, 3.0], "yaw_deg": 0, "length_m": 4.0, "height_m": 3.0, "thickness_m": 0.2}],
        cylinders=[
            {"name": "branch", "position_m": [-3.0, 0.0, -1.5], "radius_m": 0.05, "length_m": 4.0, "axis": "horizontal", "yaw_deg": 90},
            {"name": "pole", "position_m": [0.0, -3.0, -2.0], "radius_m": 0.1, "length_m": 4.0},
        ],
    )
    # wall along north at east = 3 (face at 2.9): push east
    w = _push_into(sc, veh, (0.0, 2.45, -1.5), (0.0, 20.0, 0.0))
    try:
        c = w.contacts()[1]
        assert c.in_contact and c.force_ned[1] == pytest.approx(-20.0, abs=0.5)
        assert c.point_ned[1] == pytest.approx(2.9, abs=0.01)
    finally:
        w.close()
    # branch along east at north = -3 (near surface -2.95): push south
    w = _push_into(sc, veh, (-2.5, 0.0, -1.5), (-20.0, 0.0, 0.0))
    try:
        c = w.contacts()[2]
        assert w.obstacle_names[2] == "branch"
        assert c.in_contact and c.force_ned[0] == pytest.approx(20.0, abs=0.5)
        assert c.point_ned[0] == pytest.approx(-2.95, abs=0.01)
        assert c.point_ned[2] == pytest.approx(-1.5, abs=0.02)
    finally:
        w.close()
    # vertical pole at east = -3 (surface at -2.9): push west (line contact rocks a little after
    # the impact; let it settle)
    w = _push_into(sc, veh, (0.0, -2.45, -1.5), (0.0, -20.0, 0.0), steps=900)
    try:
        c = w.contacts()[3]
        assert c.in_contact and c.force_ned[1] == pytest.approx(20.0, abs=0.5)
        assert c.point_ned[1] == pytest.approx(-2.9, abs=0.01) and abs(c.point_ned[0]) < 0.02
    finally:
        w.close()


def test_friction_opposes_sliding(world):
    world.reset_pose((0.0, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0), v_ned=(0.9, 1.2, 0.0))  # 1.5 m/s north-east
    for _ in range(20):
        world.step([0.0] * 8)
    c = world.contacts()[0]
    f_h = np.array(c.force_ned[:2])
    assert c.force_ned[2] < 0.0
    mu = 0.8  # demo floor
    assert np.linalg.norm(f_h) == pytest.approx(mu * -c.force_ned[2], rel=0.05)  # kinetic friction mu N
    v = np.array(world.state().v_ned[:2])
    assert f_h @ v / (np.linalg.norm(f_h) * np.linalg.norm(v)) < -0.99  # against the motion


def test_contact_wrench_matches_motion_on_impact(world, demo):
    """Tilted drop onto the floor: m (a - g e3) = F_contact and J w' + w x J w = M_contact."""
    _, veh = demo
    m, J = veh.mass_kg, np.array(veh.inertia_kgm2)
    world.reset_pose((0.0, 0.0, -0.5), q_from_euler(math.radians(12), math.radians(-7), 0.3), v_ned=(0.5, 0.0, 1.0))
    checked = 0
    prev = world.state()
    for _ in range(400):
        world.step([0.0] * 8)
        s = world.state()
        f_frd, m_frd = world.contact_wrench_frd()
        if np.linalg.norm(f_frd) > 30.0:
            R = np.array(q_to_R(s.q_ned_frd))
            f_ned = R @ np.array(f_frd)
            assert m * (np.array(s.acc_ned) - [0.0, 0.0, G]) == pytest.approx(f_ned, abs=0.02 * np.linalg.norm(f_ned))
            assert f_ned == pytest.approx(np.sum([c.force_ned for c in world.contacts()], axis=0), abs=1e-6)
            w0, w1 = np.array(prev.omega_frd), np.array(s.omega_frd)
            wdot = (w1 - w0) / world.dt
            wm = 0.5 * (w0 + w1)
            m_expect = J * wdot + np.cross(wm, J * wm)
            assert m_expect == pytest.approx(np.array(m_frd), abs=0.05 * np.linalg.norm(m_frd) + 0.05)
            checked += 1
        prev = s
    assert checked >= 5
    assert tilt_rad(world.state().q_ned_frd) < math.radians(1)  # settled flat


# --------------------------------------------------------------------------- mixer


VEHICLE_FILES = [f for f in sorted((ROOT / "config").glob("*.yaml")) if "rotors:" in f.read_text()]


def test_all_vehicle_files_found():
    assert {"x8_coaxial.yaml", "quad_x.yaml", "octo_x.yaml"} <= {f.name for f in VEHICLE_FILES}


@pytest.mark.parametrize("path", VEHICLE_FILES, ids=lambda x: x.name)
def test_mixer_round_trip_and_saturation(path):
    veh = load_vehicle(path)
    mixer = Mixer(veh)
    A = allocation_matrix(veh)
    wmin, wmax = veh.motor.min_speed_rad_s, veh.motor.max_speed_rad_s
    T_h = veh.mass_kg * G
    Jmin = min(veh.inertia_kgm2)
    rng = np.random.default_rng(0)
    for _ in range(50):  # moderate demands: unsaturated, reproduced exactly
        tau = tuple(rng.normal(0.0, 0.05 * T_h * 0.02, 3) * np.array([1, 1, 0.3]))
        w = np.array(mixer.mix(T_h, tau))
        assert np.all(w > wmin) and np.all(w < wmax)
        assert A @ (w * w) == pytest.approx([T_h, *tau], rel=1e-6, abs=1e-9)
    for _ in range(200):  # huge demands: always within bounds
        T = float(rng.uniform(-T_h, 4 * T_h))
        tau = tuple(rng.normal(0.0, 50 * Jmin, 3))
        w = np.array(mixer.mix(T, tau))
        assert np.all(w >= wmin - 1e-9) and np.all(w <= wmax + 1e-9)
    # roll/pitch priority: huge yaw with moderate roll keeps the roll exactly, reduces the yaw
    tau = (0.2 * T_h * 0.02, 0.0, 100.0)
    w = np.array(mixer.mix(T_h, tau))
    out = A @ (w * w)
    assert out[1] == pytest.approx(tau[0], rel=1e-6)
    assert out[0] == pytest.approx(T_h, rel=1e-6)
    assert 0.0 < out[3] < 100.0 and mixer.saturation[2] == 1
    with pytest.raises(ValueError):
        mixer.mix(float("nan"), (0.0, 0.0, 0.0))


# --------------------------------------------------------------------------- inner loop


def _closed_loop(world, veh, q_sp, seconds, q0=(1.0, 0.0, 0.0, 0.0), rates_sp=None, log=None):
    il = InnerLoop(veh)
    wh = _hover_speed(veh)
    world.reset_pose((0.0, 0.0, -5.0), q0, rotor_speed_rad_s=[wh] * 8)
    T = veh.mass_kg * G
    cmd = [wh] * 8
    for k in range(round(seconds / world.dt)):
        s = world.state()
        if k % 2 == 0:  # 500 Hz inner loop
            cmd = il.update(2 * world.dt, s.q_ned_frd, s.omega_frd, q_sp, rates_sp, T)
        world.step(cmd)
        if log is not None:
            log.append(world.state())
    return il


def test_closed_loop_hover_levels_and_holds(world, demo):
    _, veh = demo
    log = []
    _closed_loop(world, veh, (1.0, 0.0, 0.0, 0.0), 2.0, q0=q_from_euler(0.08, -0.05, 0.0), log=log)
    s = log[-1]
    assert tilt_rad(s.q_ned_frd) < math.radians(0.2)
    assert max(abs(x) for x in s.omega_frd) < 0.01
    assert abs(s.v_ned[2]) < 0.05


def test_attitude_roll_step_response(world, demo):
    _, veh = demo
    target = math.radians(10.0)
    il = InnerLoop(veh)
    # sign convention: positive roll error -> positive roll rate setpoint and torque
    il.update(0.002, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), q_from_euler(target, 0.0, 0.0), None, veh.mass_kg * G)
    assert il.rates_sp_frd[0] > 0.0 and il.torque_frd[0] > 0.0
    assert abs(il.rates_sp_frd[1]) < 1e-9 and abs(il.rates_sp_frd[2]) < 1e-9
    log = []
    _closed_loop(world, veh, q_from_euler(target, 0.0, 0.0), 1.0, log=log)
    roll = np.array([q_to_euler(s.q_ned_frd)[0] for s in log])
    t = np.array([s.t_s for s in log])
    t90 = t[np.argmax(roll >= 0.9 * target)]
    overshoot = roll.max() / target - 1.0
    assert roll.max() >= 0.9 * target and t90 <= 0.4
    assert overshoot < 0.20
    assert roll[-1] == pytest.approx(target, abs=math.radians(0.5))


def test_attitude_pitch_and_yaw_steps_turn_the_right_way(world, demo):
    _, veh = demo
    log = []
    _closed_loop(world, veh, q_from_euler(0.0, math.radians(10), 0.0), 0.6, log=log)
    e = q_to_euler(log[-1].q_ned_frd)
    assert e[1] == pytest.approx(math.radians(10), abs=math.radians(1.5)) and abs(e[0]) < math.radians(0.5)
    log = []
    _closed_loop(world, veh, q_from_euler(0.0, 0.0, math.radians(20)), 1.5, log=log)
    yaws = [yaw_of(s.q_ned_frd) for s in log]
    assert yaws[100] > 0.0  # turning clockwise from above from the start
    assert yaws[-1] == pytest.approx(math.radians(20), abs=math.radians(2))
    assert tilt_rad(log[-1].q_ned_frd) < math.radians(0.5)


def test_body_rate_mode_and_tilt_limit(world, demo):
    _, veh = demo
    log = []
    _closed_loop(world, veh, None, 0.5, rates_sp=(0.0, 0.0, 0.5), log=log)
    assert log[-1].omega_frd[2] == pytest.approx(0.5, abs=0.05)
    # a 80 deg roll setpoint is flown as given: PX4 limits tilt in its position controller
    # (MPC_TILTMAX_AIR), not for an OFFBOARD attitude setpoint (mc_att_control has no tilt limit)
    log = []
    _closed_loop(world, veh, q_from_euler(math.radians(80), 0.0, 0.0), 0.9, log=log)
    assert tilt_rad(log[-1].q_ned_frd) == pytest.approx(math.radians(80), abs=math.radians(1.5))
    il = InnerLoop(veh)
    with pytest.raises(ValueError):
        il.update(0.002, (1.0, 0.0, 0.0, 0.0), (0.0, float("nan"), 0.0), None, (0.0, 0.0, 0.0), 10.0)
    with pytest.raises(ValueError):
        il.update(0.002, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (float("nan"), 0, 0, 0), None, 10.0)


def test_position_controller_takeoff_and_hold(world, demo):
    _, veh = demo
    il, pc = InnerLoop(veh), PositionController(veh)
    world.reset_pose((0.0, 0.0, -0.2), (1.0, 0.0, 0.0, 0.0))
    target = (0.5, -0.3, -1.5)
    cmd = [0.0] * 8
    for k in range(6000):
        s = world.state()
        if k % 2 == 0:
            q_sp, T = pc.update(0.002, s.p_ned, s.v_ned, target, math.radians(30), s.q_ned_frd)
            cmd = il.update(0.002, s.q_ned_frd, s.omega_frd, q_sp, None, T)
        world.step(cmd)
    s = world.state()
    assert math.dist(s.p_ned, target) < 0.05
    assert yaw_of(s.q_ned_frd) == pytest.approx(math.radians(30), abs=math.radians(2))
    assert max(abs(v) for v in s.v_ned) < 0.05


# --------------------------------------------------------------------------- sensors


def _imu_run(world, veh, sensors, rotors, steps=200):
    samples = []
    for k in range(steps):
        world.step(rotors)
        sensors.accumulate(world.state())
        if (k + 1) % 4 == 0:  # 250 Hz
            samples.append(sensors.read_imu(world.state().t_s))
    return samples


def test_imu_specific_force_sign(world, demo):
    sc, veh = demo
    wh = _hover_speed(veh)
    sens = Sensors(sc.sim, veh, seed=1)
    assert sens.model == "ICM-42688-P"
    world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
    imu = _imu_run(world, veh, sens, [wh] * 8)
    acc = np.array([s.acc_frd for s in imu])
    assert acc.mean(axis=0) == pytest.approx((0.0, 0.0, -G), abs=0.2)
    assert 0 < acc[:, 2].std() < 0.05  # noisy, but little
    assert imu[-1].time_usec == round(world.state().t_s * 1e6)
    world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0))
    sens.read_imu(world.state().t_s)  # drop the hover window
    imu = _imu_run(world, veh, sens, [0.0] * 8, steps=100)
    assert all(np.linalg.norm(s.acc_frd) < 0.3 for s in imu[1:])


def test_sensors_scale_zero_is_exact(world, demo):
    sc, veh = demo
    sens = Sensors(_exact_imu(sc), veh, seed=7)
    wh = _hover_speed(veh)
    q0 = q_from_euler(0.1, 0.0, 0.5)
    world.reset_pose((0.0, 0.0, -5.0), q0, omega_frd=(0.1, 0.0, 0.0), rotor_speed_rad_s=[wh] * 8)
    world.step([wh] * 8)
    s = world.state()
    sens.accumulate(s)
    imu = sens.read_imu(s.t_s)
    expect = np.array(q_to_R(s.q_ned_frd)).T @ (np.array(s.acc_ned) - [0.0, 0.0, G])
    assert np.allclose(imu.acc_frd, expect, rtol=0, atol=1e-12)
    assert imu.gyro_frd == s.omega_frd
    assert sens.read_attitude(s) == (s.q_ned_frd, s.omega_frd)
    assert sens.read_position(s) == (s.p_ned, s.v_ned)
    assert sens.read_esc_rpm(s) == tuple(round(w * 60 / (2 * math.pi)) for w in s.rotor_speed_rad_s)
    # and with noise on, readings differ but stay close
    noisy = Sensors(sc.sim, veh, seed=7)
    q, w = noisy.read_attitude(s)
    assert q != s.q_ned_frd and math.acos(min(1.0, abs(sum(a * b for a, b in zip(q, s.q_ned_frd))))) * 2 < math.radians(1)
    assert math.dist(noisy.read_position(s)[0], s.p_ned) < 0.05


# --------------------------------------------------------------------------- sensor range, compliant cage


def _exact_imu(sc, **imu_update):
    imu = sc.sim.sensors.imu.model_copy(update={"scale": 0.0, **imu_update})
    return sc.sim.model_copy(update={"sensors": sc.sim.sensors.model_copy(update={"imu": imu})})


def test_accelerometer_full_scale_clips_each_axis_before_averaging(world, demo):
    """+-16 g per axis on every physics-rate sample: a 1-step 600 m/s^2 spike on x reads as 16 g for
    that step (the IMU sample averages it with the next), z (gravity) untouched; None: unclipped."""
    sc, veh = demo
    lim = 156.9
    clipped = Sensors(_exact_imu(sc, accel_range_m_s2=lim), veh, seed=1)
    free = Sensors(_exact_imu(sc), veh, seed=1)
    world.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0))
    s = world.state()
    spike = dataclasses.replace(s, acc_ned=(600.0, -300.0, 0.0))
    calm = dataclasses.replace(s, acc_ned=(0.0, 0.0, 0.0))
    for sens in (clipped, free):
        sens.accumulate(spike)
        sens.accumulate(calm)
    a_c = clipped.read_imu(s.t_s).acc_frd
    a_f = free.read_imu(s.t_s).acc_frd
    assert a_f == pytest.approx((300.0, -150.0, -G), abs=1e-9)
    assert a_c == pytest.approx((lim / 2, -lim / 2, -G), abs=1e-9)
    assert clipped.accel_clipping == [1, 1, 0] and free.accel_clipping == [0, 0, 0]


def test_compliant_cage_lengthens_the_impact(demo):
    """Bullet's soft contact on the cage: a 1.5 m/s hit on a wall lasts ~pi sqrt(m/k), not ~1 ms."""
    sc, veh = demo
    durations = []
    for stiff in (None, 740000.0):
        cage = veh.cage.model_copy(update={"contact_stiffness_n_m": stiff,
                                           "contact_damping_n_s_m": None if stiff is None else 1500.0})
        v = veh.model_copy(update={"cage": cage})
        sc2, _ = _scenario(walls=[{"name": "w", "position_m": [1.0, 0.0], "yaw_deg": 90, "length_m": 4,
                                   "height_m": 3, "thickness_m": 0.2}])
        w = SimWorld(sc2, v)
        try:
            w.reset_pose((0.0, 0.0, -1.5), (1.0, 0.0, 0.0, 0.0), v_ned=(1.5, 0.0, 0.0))
            steps = 0
            wh = _hover_speed(v)
            for _ in range(600):
                w.step([wh] * 8)
                if any(c.in_contact for c in w.contacts() if c.obstacle == "w"):
                    steps += 1
                elif steps:
                    break
            durations.append(steps * w.dt)
        finally:
            w.close()
    rigid, soft = durations
    assert rigid <= 0.004
    assert 0.006 <= soft <= 0.03  # pi sqrt(7.5 / 740e3) = 10 ms, shortened by the damper


def test_cage_contact_pair_is_validated():
    from companion.config import Cage
    with pytest.raises(ValueError, match="together"):
        Cage(size_m=(0.8, 0.8, 0.4), contact_stiffness_n_m=1e5)


def test_sih_linear_drag_and_rotational_damping_are_modelled_not_external():
    """PX4 SIH's SIH_KDV (F = -k v) and SIH_KDW (M = -k omega) from the vehicle file: they decelerate
    and damp, and they are not part of the external wrench the ground truth reports."""
    sc, _ = load_scenario(ROOT / "missions" / "px4" / "hover.yaml")
    veh = load_vehicle(ROOT / "config" / "px4_sih_quadx.yaml")
    kv, kw = veh.drag.body_linear_n_per_m_s[0], veh.drag.angular_nm_per_rad_s[2]
    assert kv == 1.0 and kw == 0.025
    w = SimWorld(sc, veh)
    try:
        w.reset_pose((0.0, 0.0, -5.0), (1.0, 0.0, 0.0, 0.0), v_ned=(0.0, 2.0, 0.0), omega_frd=(0.0, 0.0, 4.0))
        w.set_test_wrench((0.0, 0.0, -veh.mass_kg * G), (0.0, 0.0, 0.0))  # weight held, rotors off
        w.step([0.0] * 4)
        st = w.state()
        assert st.acc_ned[1] == pytest.approx(-kv * 2.0 / veh.mass_kg, rel=0.02)
        assert st.acc_ned[0] == pytest.approx(0.0, abs=1e-3)
        # J_z w_z' = -k_w w_z (the gyroscopic term is zero about one principal axis)
        w_z0 = 4.0
        for _ in range(99):
            w.step([0.0] * 4)
        assert w.state().omega_frd[2] == pytest.approx(w_z0 * math.exp(-kw / veh.inertia_kgm2[2] * 0.1), rel=0.01)
        # the external wrench from the motion is the test wrench alone (the drag is modelled)
        f_ext, m_ext = w._f_ext_frd, w._m_ext_frd
        assert f_ext == pytest.approx((0.0, 0.0, -veh.mass_kg * G), abs=0.05)
        assert max(abs(c) for c in m_ext) < 0.005
    finally:
        w.close()


@pytest.mark.parametrize("velocity_std", [0.0, 0.25])
def test_position_estimate_error_is_gauss_markov_with_the_configured_std_and_time(velocity_std: float):
    """First order (no velocity error): the position error has its std and its correlation time. Second
    order: the velocity error is the Gauss-Markov process (std, correlation time), the position error
    still has its std (the leak solved for it), and the velocity error is the position error's rate."""
    from sitl_shim.physics.world import TrueState

    sc, veh = load_scenario(ROOT / "missions" / "px4" / "hover.yaml")
    pe = PositionError(horizontal_std_m=0.3, vertical_std_m=0.35, tau_s=4.0, horizontal_velocity_std_m_s=velocity_std,
                       vertical_velocity_std_m_s=0.6 * velocity_std)
    sim = sc.sim.model_copy(update={"sensors": sc.sim.sensors.model_copy(
        update={"position_noise_m": 0.0, "velocity_noise_m_s": 0.0, "position_error": pe})})
    sens = Sensors(sim, veh, seed=5)
    dt, n = 0.02, 100000  # 2000 s, 500 correlation times
    e = np.empty((n, 3))
    ev = np.empty((n, 3))
    for k in range(n):
        st = TrueState(k * dt, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                       (0.0, 0.0, 0.0), (0.0,) * 4)
        p_est, v_est = sens.read_position(st)
        e[k] = (p_est[0], p_est[1], p_est[2] + 1.0)
        ev[k] = v_est
    assert e[:, 0].std() == pytest.approx(pe.horizontal_std_m, rel=0.2)
    assert e[:, 2].std() == pytest.approx(pe.vertical_std_m, rel=0.2)
    lag = int(pe.tau_s / dt)
    x = (e if velocity_std == 0.0 else ev)[:, 1]
    x = x - x.mean()
    rho = float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))
    assert rho == pytest.approx(math.exp(-1.0), abs=0.12)
    if velocity_std == 0.0:
        assert np.all(ev == 0.0)
    else:
        assert ev[:, 0].std() == pytest.approx(velocity_std, rel=0.2)
        assert ev[:, 2].std() == pytest.approx(0.6 * velocity_std, rel=0.2)
        rate = np.diff(e[:, 0]) / dt  # the position error moves with the velocity error (less its leak)
        assert np.corrcoef(rate, ev[:-1, 0])[0, 1] > 0.5
    # the default is off: the same seed gives the former white-noise-only estimate
    sc0, _ = load_scenario(ROOT / "missions" / "hover.yaml")
    assert sc0.sim.sensors.position_error.horizontal_std_m == 0.0


def test_position_error_velocity_needs_a_position_std():
    with pytest.raises(ValueError, match="needs horizontal_std_m"):
        PositionError(horizontal_velocity_std_m_s=0.2)


def test_a_scripted_push_ramps_acts_at_its_point_and_is_logged_as_an_obstacle(tmp_path, demo):
    """world.pushes (issue 14's light touches): the force is fixed in NED, ramps linearly over rise_s, its moment
    is r x F about the CoM, the motion-derived external wrench recovers it, and the ground truth logs it as an
    obstacle of kind push (in contact while its force is not zero)."""
    from sitl_shim.physics.groundtruth import GroundTruthLog, obstacle_geometry
    push = {"name": "lean", "start_s": 0.1, "duration_s": 1.0, "rise_s": 0.2, "force_ned_n": [0.0, 3.0, 0.0],
            "point_frd_m": [0.4, 0.0, 0.0]}
    sc, veh = _scenario(pushes=[push])
    q = sc.world.pushes[0]
    assert [q.scale_at(t) for t in (0.0, 0.1, 0.2, 0.3, 0.6, 1.0, 1.1, 1.2)] == pytest.approx(
        [0.0, 0.0, 0.5, 1.0, 1.0, 0.5, 0.0, 0.0])
    w = SimWorld(sc, veh)
    try:
        yaw = math.radians(90.0)  # nose east: the push toward east comes in through the rear face
        w.reset_pose((0.0, 0.0, -3.0), q_from_euler(0.0, 0.0, yaw))
        w.set_test_wrench((0.0, 0.0, -veh.mass_kg * G), (0.0, 0.0, 0.0))  # gravity held off
        while w.state().t_s < 0.5:
            w.step([0.0] * len(veh.rotors))
        f_ext, m_ext = w.external_wrench_frd()
        s = w.state()
        f_frd = q_rotate_inv(s.q_ned_frd, (0.0, 3.0, 0.0))
        hold = q_rotate_inv(s.q_ned_frd, (0.0, 0.0, -veh.mass_kg * G))  # the test wrench's share
        assert f_ext == pytest.approx(tuple(a + b for a, b in zip(f_frd, hold)), abs=0.02)
        assert f_frd == pytest.approx((3.0, 0.0, 0.0), abs=0.05)  # along the nose: r x F = 0 at the face centre
        assert m_ext == pytest.approx((0.0, 0.0, 0.0), abs=0.01)
        (f, pt), = w.push_snapshot()
        assert f == pytest.approx((0.0, 3.0, 0.0)) and pt[1] == pytest.approx(s.p_ned[1] + 0.4, abs=1e-3)
        w.reset_pose((0.0, 0.0, -3.0), q_from_euler(0.0, 0.0, 0.0))  # nose north: r x F = +1.2 N m about z
        w.step([0.0] * len(veh.rotors))
        assert w.external_wrench_frd()[1] == pytest.approx((0.0, 0.0, 1.2), abs=0.01)
    finally:
        w.close()
    geo = obstacle_geometry(sc)
    assert geo[-1] == {"name": "lean", "kind": "push", "force_ned_n": [0.0, 3.0, 0.0], "start_s": 0.1,
                       "duration_s": 1.0, "rise_s": 0.2, "point_frd_m": [0.4, 0.0, 0.0]}
    with GroundTruthLog(tmp_path, sc, veh, ["floor", "lean"], physics_hz=1000) as log:
        assert "lean.in_contact" in log.columns and "lean.f_e" in log.columns


@pytest.mark.parametrize("push, message", [
    ({"rise_s": 0.6}, "at most half of duration_s"),
    ({"force_ned_n": [0.0, 0.0, 0.0]}, "magnitude"),
    ({"force_ned_n": [300.0, 0.0, 0.0]}, "magnitude"),
    ({"duration_s": 0.0}, "duration_s"),
    ({"colour": "red"}, "colour"),
])
def test_bad_pushes_are_refused_with_the_field(push, message):
    base = {"name": "p", "start_s": 1.0, "duration_s": 1.0, "rise_s": 0.2, "force_ned_n": [1.0, 0.0, 0.0]}
    with pytest.raises(Exception, match=message):
        _scenario(pushes=[{**base, **push}])
