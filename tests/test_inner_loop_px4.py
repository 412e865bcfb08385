"""The shim's PX4-like inner loop (sitl_shim.fc.inner_loop): signs, limits, allocation and thrust mapping.

Checked against the definitions (rotor geometry: tau_x = -y f, tau_y = x f, tau_z = s k_m f,
T = sum f; PX4's published mixer numbers for its quad X), never against companion code.
"""

from __future__ import annotations

import ast
import math
import random
from pathlib import Path

import numpy as np
import pytest

from companion.config import load_vehicle
from sitl_shim.fc import inner_loop as IL
from sitl_shim.fc.inner_loop import InnerLoop, LowPass2p, Mixer, ThrustMap, effectiveness_matrix
from sitl_shim.physics.shim_math import GRAVITY_M_S2, quat_from_euler_zyx

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = ["px4_sih_quadx", "x8_coaxial", "quad_x", "octo_x"]
LEVEL = (1.0, 0.0, 0.0, 0.0)


def _veh(name):
    return load_vehicle(ROOT / "config" / f"{name}.yaml")


def _wrench_from_speeds(veh, w):
    """[T up, tau_x, tau_y, tau_z] from rotor speeds by the geometry (DESIGN.md section 3)."""
    T = tx = ty = tz = 0.0
    for r, wi in zip(veh.rotors, w):
        f = r.k_f * wi * wi
        x, y, _ = r.position_m
        s = 1.0 if r.spin == "ccw" else -1.0
        T += f
        tx += -y * f
        ty += x * f
        tz += s * r.k_m * f
    return np.array([T, tx, ty, tz])


def _hover_norm(veh):
    return veh.mass_kg * GRAVITY_M_S2 / ThrustMap(veh).max_thrust_n


# --------------------------------------------------------------------------- independence


def test_inner_loop_imports_only_the_vehicle_schema_from_companion():
    tree = ast.parse(Path(IL.__file__).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("companion"):
            assert node.module == "companion.config" and {a.name for a in node.names} <= {"Vehicle"}
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("companion") for a in node.names)


# --------------------------------------------------------------------------- thrust mapping


@pytest.mark.parametrize("name", VEHICLES)
def test_thrust_map_linear(name):
    veh = _veh(name)
    tm = ThrustMap(veh)
    t_max = sum(r.k_f for r in veh.rotors) * veh.motor.max_speed_rad_s ** 2
    assert tm.max_thrust_n == pytest.approx(t_max)
    for u in (0.0, 0.1, 0.5, 0.93, 1.0):
        assert tm.collective_newtons(u) == pytest.approx(u * t_max)
        assert tm.collective_norm(u * t_max) == pytest.approx(u)
    assert tm.collective_newtons(1.7) == pytest.approx(t_max) and tm.collective_newtons(-1.0) == 0.0
    assert tm.collective_norm(math.nan) == 0.0 and tm.collective_norm(-5.0) == 0.0
    assert tm.collective_norm(10 * t_max) == 1.0
    # actuator -> rotor speed: f = u f_max (SIH: T = T_MAX u), speed floor at armed idle
    w = tm.rotor_speeds((1.0,) * len(veh.rotors))
    assert w == pytest.approx((veh.motor.max_speed_rad_s,) * len(veh.rotors))
    w = tm.rotor_speeds((0.25,) * len(veh.rotors))
    assert _wrench_from_speeds(veh, w)[0] == pytest.approx(max(0.25 * t_max, sum(r.k_f for r in veh.rotors)
                                                               * veh.motor.min_speed_rad_s ** 2))
    assert min(tm.rotor_speeds((0.0,) * len(veh.rotors))) == pytest.approx(veh.motor.min_speed_rad_s)


def test_thrust_map_quadratic_and_explicit_max():
    veh = _veh("quad_x")
    veh = veh.model_copy(update={"thrust_model": veh.thrust_model.model_copy(update={"kind": "quadratic",
                                                                                       "max_thrust_n": 30.0})})
    tm = ThrustMap(veh)
    assert tm.collective_newtons(0.5) == pytest.approx(0.25 * 30.0)
    assert tm.collective_norm(7.5) == pytest.approx(0.5)
    w = tm.rotor_speeds((0.5,) * 4)
    assert _wrench_from_speeds(veh, w)[0] == pytest.approx(7.5)


# --------------------------------------------------------------------------- allocation


def test_sih_quad_mixer_is_px4s():
    """PX4's normalized mixer for its quad X (CA_ROTOR0..3 at (+-1, +-1), KM +-0.05): roll/pitch
    shares +-1/sqrt(2), yaw +-1, thrust -1 per rotor, whatever the arm length and km."""
    m = Mixer(_veh("px4_sih_quadx"))
    s = 1.0 / math.sqrt(2.0)
    assert m.M[:, 0] == pytest.approx([-s, s, s, -s])  # SIH: roll = L T_MAX (-u0 + u1 + u2 - u3)
    assert m.M[:, 1] == pytest.approx([s, -s, s, -s])  # pitch = L T_MAX (u0 - u1 + u2 - u3)
    assert m.M[:, 2] == pytest.approx([1.0, 1.0, -1.0, -1.0])  # yaw = Q_MAX (u0 + u1 - u2 - u3)
    assert m.M[:, 3] == pytest.approx([-1.0] * 4)
    # SIH: 0.2 m * 5 N * 4 / sqrt(2) per unit roll, 0.1 N m * 4 per unit yaw
    assert m.torque_per_unit_nm == pytest.approx((0.2 * 5 * 4 * s, 0.2 * 5 * 4 * s, 0.4))
    assert m.allocate((0.0, 0.0, 0.0), 0.5) == pytest.approx((0.5,) * 4)


@pytest.mark.parametrize("name", VEHICLES)
def test_allocation_round_trip_against_the_geometry(name):
    veh = _veh(name)
    m = Mixer(veh)
    tm = m.thrust_map
    B = effectiveness_matrix(veh)
    rng = random.Random(3)
    uh = _hover_norm(veh)
    for _ in range(100):  # moderate demands: allocated exactly, and the rotors produce them
        c = (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05))
        u = m.allocate(c, uh)
        assert m.saturation == [0, 0, 0] and not m.thrust_saturated
        assert m.unallocated == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
        w = tm.rotor_speeds(u)
        wrench = _wrench_from_speeds(veh, w)
        tpu = m.torque_per_unit_nm
        assert wrench[1:] == pytest.approx([c[0] * tpu[0], c[1] * tpu[1], c[2] * tpu[2]], abs=1e-6 * tm.max_thrust_n)
        assert wrench[0] == pytest.approx(uh * tm.max_thrust_n, rel=1e-9)
        assert (B @ np.array(u))[:3] == pytest.approx(wrench[1:], abs=1e-9 * tm.max_thrust_n)
    # physical-unit API: the same thing in N and N m
    tau = (0.3, -0.2, 0.05)
    w = m.mix(uh * tm.max_thrust_n, tau)
    assert _wrench_from_speeds(veh, w) == pytest.approx([uh * tm.max_thrust_n, *tau], abs=1e-6)


@pytest.mark.parametrize("name", VEHICLES)
def test_allocation_bounds_and_no_nan(name):
    veh = _veh(name)
    m = Mixer(veh)
    rng = random.Random(1)
    for _ in range(300):
        c = (rng.gauss(0, 3), rng.gauss(0, 3), rng.gauss(0, 3))
        u = m.allocate(c, rng.uniform(-0.5, 1.5))
        assert all(math.isfinite(x) and lo - 1e-12 <= x <= 1.0 + 1e-12 for x, lo in zip(u, m.u_min))
        assert all(math.isfinite(x) for x in m.unallocated)
    with pytest.raises(ValueError):
        m.allocate((math.nan, 0.0, 0.0), 0.5)
    with pytest.raises(ValueError):
        m.allocate((0.0, 0.0, 0.0), math.inf)


def test_saturation_priority_roll_pitch_then_yaw_thrust_reduced_only():
    veh = _veh("px4_sih_quadx")
    m = Mixer(veh)
    # huge yaw with moderate roll at hover: roll kept exactly, yaw reduced, flagged positive
    m.allocate((0.2, 0.0, 5.0), 0.5)
    assert m.unallocated[0] == pytest.approx(0.0, abs=1e-9)
    assert m.unallocated[2] > 0.0 and m.saturation == [0, 0, 1]
    # full thrust with a roll demand: thrust gives way (reduced), roll is met (MC_AIRMODE 0)
    u = m.allocate((0.3, 0.0, 0.0), 1.0)
    assert max(u) <= 1.0 and m.unallocated[0] == pytest.approx(0.0, abs=1e-9) and m.thrust_saturated
    assert sum(u) / 4 < 1.0
    # zero thrust: thrust is never increased to make room, so the roll demand is cut (negative side flagged)
    u = m.allocate((-0.3, 0.0, 0.0), 0.0)
    assert min(u) >= 0.0 and m.unallocated[0] < 0.0 and m.saturation[0] == -1


# --------------------------------------------------------------------------- attitude and rate control


def test_signs_roll_pitch_yaw_error_give_positive_torques():
    veh = _veh("px4_sih_quadx")
    uh = _hover_norm(veh)
    B = effectiveness_matrix(veh)
    for axis in range(3):
        il = InnerLoop(veh)
        e = [0.0, 0.0, 0.0]
        e[axis] = math.radians(5.0)
        w = il.update(0.004, LEVEL, (0.0, 0.0, 0.0), quat_from_euler_zyx(*e), None, None, thrust_norm=uh)
        assert il.rates_sp_frd[axis] > 0.0 and il.torque_norm[axis] > 0.0
        others = [i for i in range(3) if i != axis]
        assert all(abs(il.rates_sp_frd[i]) < 1e-9 for i in others)
        wrench = _wrench_from_speeds(veh, w)
        assert wrench[1 + axis] > 0.0  # the rotors really push that way
        assert (B @ np.array(il.mixer.actuators))[axis] > 0.0


def test_attitude_gains_and_yaw_weight_like_px4():
    veh = _veh("px4_sih_quadx")
    il = InnerLoop(veh)
    ap = veh.autopilot
    e = math.radians(2.0)
    r = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(e, 0.0, 0.0))
    assert r[0] == pytest.approx(ap.att_p[0] * 2 * math.sin(e / 2), rel=1e-6)
    # a pure small yaw error is weighted by MC_YAW_WEIGHT and the gain by 1/weight: net MC_YAW_P
    r = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(0.0, 0.0, e))
    assert r[2] == pytest.approx(ap.att_p[2] * e, rel=0.01)
    # with a tilt error as well, yaw is reduced relative to tilt (tilt first)
    r_mix = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(math.radians(20), 0.0, math.radians(20)))
    r_yaw = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(0.0, 0.0, math.radians(20)))
    assert r_mix[0] > 0.0 and abs(r_mix[2]) < abs(r_yaw[2]) * 1.2
    # yaw-rate feed-forward about world z, expressed in body
    r = il.attitude_rates_sp(LEVEL, LEVEL, yaw_rate_ff=0.5)
    assert r == pytest.approx((0.0, 0.0, 0.5), abs=1e-12)


def test_rate_limits():
    veh = _veh("px4_sih_quadx")
    il = InnerLoop(veh)
    mr = veh.autopilot.max_rate_rad_s
    r = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(math.radians(170), 0.0, 0.0))
    assert r[0] == pytest.approx(mr[0])
    r = il.attitude_rates_sp(LEVEL, quat_from_euler_zyx(0.0, math.radians(-170), 0.0))
    assert r[1] == pytest.approx(-mr[1])
    il.update(0.004, LEVEL, (0.0, 0.0, 0.0), None, (50.0, -50.0, 50.0), None, thrust_norm=0.5)
    assert il.rates_sp_frd == pytest.approx((mr[0], -mr[1], mr[2]))


def test_integrator_limit_and_i_factor():
    veh = _veh("px4_sih_quadx")
    ap = veh.autopilot
    il = InnerLoop(veh)
    dt = 0.004
    for _ in range(3000):  # 12 s of a constant 0.5 rad/s roll-rate error
        il.rate_control(dt, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0))
    assert il._integ[0] == pytest.approx(ap.rate_i_limit[0])
    assert il._integ[1] == 0.0 and il._integ[2] == 0.0
    # i-factor: a 400 deg/s error does not integrate at all (PX4 RateControl::updateIntegral)
    il.reset()
    il.rate_control(dt, (0.0, 0.0, 0.0), (math.radians(400.0), 0.0, 0.0))
    il.rate_control(dt, (0.0, 0.0, 0.0), (math.radians(400.0), 0.0, 0.0))
    assert il._integ[0] == pytest.approx(0.0, abs=1e-12)
    # landed: no integration
    il.reset()
    il.rate_control(dt, (0.0, 0.0, 0.0), (0.5, 0.0, 0.0), landed=True)
    assert il._integ[0] == 0.0


def test_no_windup_into_a_saturated_direction():
    veh = _veh("px4_sih_quadx")
    il = InnerLoop(veh)
    for _ in range(200):  # zero thrust: a positive roll demand cannot be met, so it must not integrate
        il.update(0.004, LEVEL, (0.0, 0.0, 0.0), None, (1.0, 0.0, 0.0), None, thrust_norm=0.0)
    assert il.mixer.saturation[0] == 1
    assert il._integ[0] < 0.01 * veh.autopilot.rate_i_limit[0]


def test_d_term_opposes_angular_acceleration_and_filters():
    veh = _veh("px4_sih_quadx")
    il = InnerLoop(veh)
    dt = 0.004
    il.rate_control(dt, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    out = [il.rate_control(dt, (0.01 * k, 0.0, 0.0), (0.01 * k, 0.0, 0.0)) for k in range(1, 60)]
    # the rate follows its setpoint (up to the gyro filter's lag): the output is dominated by the
    # D term, -MC_ROLLRATE_D * angular acceleration (2.5 rad/s^2 here)
    assert out[-1][0] < 0.0
    assert out[-1][0] == pytest.approx(-veh.autopilot.rate_d[0] * 0.01 / dt, rel=0.4)


def test_lowpass_2p():
    f = LowPass2p(30.0)
    dt = 0.004
    ys = [f.apply(1.0, dt) for _ in range(200)]
    assert ys[-1] == pytest.approx(1.0, abs=1e-9)  # DC gain 1, primed at the first sample
    f = LowPass2p(30.0)
    ys = [f.apply(math.sin(2 * math.pi * 110 * k * dt), dt) for k in range(500)]
    assert max(abs(y) for y in ys[250:]) < 0.15  # well above the cut-off: attenuated
    f = LowPass2p(0.0)
    assert f.apply(3.0, dt) == 3.0  # off


def test_nan_in_raises_never_nan_out():
    veh = _veh("x8_coaxial")
    il = InnerLoop(veh)
    bad = [
        dict(q_ned_frd=(math.nan, 0.0, 0.0, 0.0), omega_frd=(0.0, 0.0, 0.0), q_sp=LEVEL, rates_sp_frd=None, thrust_n=50.0),
        dict(q_ned_frd=LEVEL, omega_frd=(0.0, math.nan, 0.0), q_sp=LEVEL, rates_sp_frd=None, thrust_n=50.0),
        dict(q_ned_frd=LEVEL, omega_frd=(0.0, 0.0, 0.0), q_sp=(math.nan, 0.0, 0.0, 1.0), rates_sp_frd=None, thrust_n=50.0),
        dict(q_ned_frd=LEVEL, omega_frd=(0.0, 0.0, 0.0), q_sp=None, rates_sp_frd=(math.inf, 0.0, 0.0), thrust_n=50.0),
        dict(q_ned_frd=LEVEL, omega_frd=(0.0, 0.0, 0.0), q_sp=LEVEL, rates_sp_frd=None, thrust_n=math.nan),
    ]
    for kw in bad:
        with pytest.raises(ValueError):
            il.update(0.002, **kw)
    rng = random.Random(5)
    for _ in range(300):  # wild but finite inputs: finite rotor speeds within the motor range
        q = tuple(rng.gauss(0, 1) for _ in range(4))
        qs = tuple(rng.gauss(0, 1) for _ in range(4))
        w = il.update(0.002, q, tuple(rng.gauss(0, 20) for _ in range(3)), qs, None, rng.uniform(0, 400))
        assert all(math.isfinite(x) and veh.motor.min_speed_rad_s - 1e-9 <= x <= veh.motor.max_speed_rad_s + 1e-9 for x in w)
    assert all(math.isfinite(x) for x in (*il.torque_norm, *il.rates_sp_frd))


@pytest.mark.parametrize("name", ["x8_coaxial", "quad_x", "octo_x"])
def test_vehicle_gains_keep_the_former_bandwidth(name):
    """The X8 / quad / octo files' normalized gains equal the former angular-acceleration gains
    (rate P 18 / I 6 / D 0.25 in roll and pitch, 8 / 2 / 0 in yaw, integrator limit 3 rad/s^2)
    through the vehicle's torque per unit command and inertia."""
    veh = _veh(name)
    ap = veh.autopilot
    tpu = Mixer(veh).torque_per_unit_nm
    acc = [tpu[i] / veh.inertia_kgm2[i] for i in range(3)]  # rad/s^2 per unit normalized torque
    assert [ap.rate_p[i] * acc[i] for i in range(3)] == pytest.approx([18.0, 18.0, 8.0], rel=0.01)
    assert [ap.rate_i[i] * acc[i] for i in range(3)] == pytest.approx([6.0, 6.0, 2.0], rel=0.01)
    assert [ap.rate_d[i] * acc[i] for i in range(2)] == pytest.approx([0.25, 0.25], rel=0.01)
    assert [ap.rate_i_limit[i] * acc[i] for i in range(3)] == pytest.approx([3.0, 3.0, 3.0], rel=0.01)
