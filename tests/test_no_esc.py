"""Flight without (usable) ESC telemetry: the ESC monitor, the command model's calibration and
online hover-thrust refinement, the detector's force-only mode, and a closed-loop hover against
the shim with the ESC stream turned off and slowed to 10 Hz."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from companion.io.codec import RPM_TO_RAD_S, esc_msg
from companion.maths.vehicle import vehicle_scale
from companion.config import DetectorConfig, EstimatorConfig, load_companion_config, load_scenario
from companion.estimation.esc_monitor import EscMonitor
from companion.contact.detector import ContactDetector
from companion.estimation.wrench import WrenchEstimate, WrenchEstimator
from companion.telemetry import TelemetryStore
from companion.maths.vehicle import GRAVITY_M_S2

ROOT = Path(__file__).resolve().parents[1]
DT = 0.004


@pytest.fixture(scope="module")
def veh():
    return load_scenario(ROOT / "missions" / "demo.yaml")[1]


# --------------------------------------------------------------------------- ESC monitor


def _esc(store: TelemetryStore, t: float, n: int, rpm: int = 6000) -> None:
    for i0 in range(0, n, 4):
        store.update(esc_msg(int(round(t * 1e6)), i0, (rpm, rpm, rpm, rpm)))


def _run_monitor(n_rotors: int, esc_hz: float | None, t_end: float, mon: EscMonitor | None = None,
                 store: TelemetryStore | None = None, t0: float = 0.0):
    mon = mon or EscMonitor(n_rotors, 0.05, 1.0, 1.0)
    store = store or TelemetryStore()
    next_esc = t0
    states, used = [], []
    t = t0
    while t < t_end:
        t += DT
        if esc_hz is not None and t >= next_esc:
            _esc(store, t, n_rotors)
            next_esc += 1.0 / esc_hz
        w = mon.update(t, store)
        states.append(mon.state)
        used.append(w is not None)
    return mon, store, states, used


def test_monitor_full_at_imu_rate_after_recover_time():
    mon, _, states, used = _run_monitor(8, 250.0, 2.0)
    k_full = states.index("full")
    assert 0.99 <= k_full * DT <= 1.02  # fresh continuously for esc_recover_s
    assert all(s == "full" for s in states[k_full:]) and all(used[k_full:]) and not any(used[:k_full])
    assert mon.rate_hz == pytest.approx(250.0, rel=0.01)


def test_monitor_10hz_is_slow_and_never_used():
    mon, _, states, used = _run_monitor(8, 10.0, 5.0)
    assert not any(used)  # a 10 Hz stream is fresh only part of the time: never fed to the estimator
    assert set(states[10:]) == {"slow"} and mon.rate_hz == pytest.approx(10.0, rel=0.02)


def test_monitor_absent_when_nothing_arrives_even_if_requested():
    mon, _, states, used = _run_monitor(4, None, 2.0)
    assert set(states) == {"absent"} and not any(used) and mon.rate_hz == 0.0


def test_monitor_dropout_hysteresis_and_absent_after_silence():
    mon, store, states, _ = _run_monitor(4, 250.0, 2.0)
    assert states[-1] == "full"
    # 60 ms without ESC: stale at once, "slow" (data came recently), back to full only after 1 s fresh
    _, _, states2, used2 = _run_monitor(4, None, 2.06, mon, store, t0=2.0)
    assert states2[-1] == "slow" and not used2[-1]
    _, _, states3, used3 = _run_monitor(4, 250.0, 3.5, mon, store, t0=2.06)
    k = states3.index("full")
    assert 0.99 <= k * DT <= 1.02 and all(used3[k:])
    # silence longer than esc_absent_s
    _, _, states4, _ = _run_monitor(4, None, 5.0, mon, store, t0=3.5)
    assert states4[-1] == "absent"


def test_monitor_needs_every_batch():
    mon = EscMonitor(8, 0.05, 0.0 + 1e-9, 1.0)
    store = TelemetryStore()
    store.update(esc_msg(4000, 0, (6000,) * 4))  # only ESCs 0-3 of 8
    assert mon.update(0.004, store) is None
    store.update(esc_msg(4000, 4, (6000,) * 4))
    mon.update(0.004, store)
    w = mon.update(0.008, store)
    assert w is not None and len(w) == 8 and w[0] == pytest.approx(6000 * RPM_TO_RAD_S)


# --------------------------------------------------------------------------- estimator, command model


class Hover:
    """Level hover with exact data and no ESC: the true thrust is ``k_true`` times the command."""

    def __init__(self, veh, k_true: float):
        self.m = veh.mass_kg
        self.k = k_true
        self.t = 0.0
        self.F_b = np.zeros(3)

    def feed(self, est, free=True, applied=True, bias=(0.05, -0.03, 0.0)):
        self.t += DT
        T_true = self.m * GRAVITY_M_S2 - self.F_b[2]  # the FC holds altitude
        T_cmd = T_true / self.k
        acc = (self.F_b[0] / self.m + bias[0], self.F_b[1] / self.m + bias[1],
               (self.F_b[2] - T_true) / self.m + bias[2])
        return est.update(self.t, acc, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), None, T_cmd,
                          free, command_applied=applied)


def _calibrated(veh, k_true=0.9, **kw):
    est = WrenchEstimator(veh, EstimatorConfig(**kw))
    h = Hover(veh, k_true)
    for _ in range(50):
        h.feed(est, free=False)
    est.calibration_start(h.t)
    for _ in range(150):
        h.feed(est, free=False)
    cal = est.calibration_finish(h.t)
    return est, h, cal


def test_command_calibration_estimates_hover_thrust(veh):
    est, h, cal = _calibrated(veh, 0.9)
    W = veh.mass_kg * GRAVITY_M_S2
    assert cal.ok and cal.thrust_source == "command" and cal.n_samples_esc == 0 and cal.n_samples_command == 150
    assert est.thrust_scale == pytest.approx(0.9, rel=1e-6)
    assert cal.hover_thrust_n == pytest.approx(W / 0.9, rel=1e-6)
    assert cal.force_offset_frd[0] == pytest.approx(0.05 * veh.mass_kg, rel=1e-6)  # accelerometer bias
    assert cal.force_offset_frd[2] == 0.0  # the vertical error went into the scale, not an offset
    e = h.feed(est)
    assert e.source == "command" and e.moment_source == "gyro" and not e.moment_valid
    assert np.linalg.norm(e.f_ext_frd) < 1e-6  # no transient


def test_unapplied_commands_are_not_calibrated(veh):
    est = WrenchEstimator(veh, EstimatorConfig())
    h = Hover(veh, 0.9)
    est.calibration_start(0.0)
    for _ in range(200):
        h.feed(est, applied=False)  # PX4 flies its own thrust before OFFBOARD
    cal = est.calibration_finish(h.t)
    assert not cal.ok and cal.n_samples_command == 0 and "too few" in cal.message


def test_hover_thrust_refined_in_free_flight_and_frozen_in_contact(veh):
    est, h, _ = _calibrated(veh, 0.9, hover_thrust_tau_s=2.0)
    h.k = 0.85  # the battery sags: the same command now gives 5.6 % less thrust
    for _ in range(int(0.2 / DT)):
        e = h.feed(est)
    assert e.f_ext_frd[2] > 3.0  # seen at first as a downward force (model thrust too high)
    for _ in range(int(10.0 / DT)):  # 5 time constants of free flight
        e = h.feed(est)
    assert abs(e.f_ext_frd[2]) < 0.05 and est.thrust_scale == pytest.approx(0.85, rel=0.01)
    # a sustained external push while in contact is not absorbed
    h.F_b = np.array([0.0, 0.0, -6.0])
    for _ in range(int(5.0 / DT)):
        e = h.feed(est, free=False)
    assert e.f_ext_frd[2] == pytest.approx(-6.0, abs=0.05) and est.thrust_scale == pytest.approx(0.85, rel=0.01)


def test_calibration_with_intermittent_esc_uses_the_command_model(veh):
    from companion.maths.vehicle import hover_rotor_speed_rad_s

    est = WrenchEstimator(veh, EstimatorConfig())
    m = veh.mass_kg
    W = m * GRAVITY_M_S2
    w = (hover_rotor_speed_rad_s(veh),) * len(veh.rotors)
    est.calibration_start(0.0)
    t = 0.0
    for k in range(300):
        t += DT
        esc = w if k % 25 < 12 else None  # 10 Hz data fresh half the time
        est.update(t, (0.0, 0.0, -GRAVITY_M_S2), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), None, esc, W)
    cal = est.calibration_finish(t)
    assert cal.ok and cal.thrust_source == "command" and 0 < cal.n_samples_esc < 0.9 * 300


def test_yaw_thrust_bound_is_zero_in_ordinary_yaw_and_the_shortfall_of_a_saturated_one():
    from companion.estimation.command_thrust import yaw_thrust_bound_n

    # the 1.6 kg quad X (k_f 8.5e-6, k_m 0.016, 100..1000 rad/s) braking a 2.6 rad/s spin at its full yaw
    # torque, 0.26 N m, with 19.9 N commanded: the rotors can give at most 34 - 16.25 = 17.75 N (true: 17.2 N)
    t_min, t_max = 4 * 8.5e-6 * 100.0**2, 4 * 8.5e-6 * 1000.0**2
    assert yaw_thrust_bound_n(19.9, -0.26, 0.016, t_min, t_max) == pytest.approx(19.9 - (t_max - 0.26 / 0.016))
    assert yaw_thrust_bound_n(19.9, 0.26, 0.016, t_min, t_max) == yaw_thrust_bound_n(19.9, -0.26, 0.016, t_min, t_max)
    assert yaw_thrust_bound_n(15.7, 0.037, 0.016, t_min, t_max) == 0.0  # 1 rad/s^2 of yaw at hover
    # the low side: a light collective cannot make a large yaw torque either
    assert yaw_thrust_bound_n(2.0, 0.05, 0.016, t_min, t_max) == pytest.approx(t_min + 0.05 / 0.016 - 2.0)


def test_command_model_thrust_sigma_grows_only_while_the_yaw_torque_leaves_the_rotors_no_room(veh):
    """The gyro channel's yaw torque feeds the yaw bound: a mild yaw leaves thrust_sigma_n at the roll/pitch
    term (0 here), a yaw torque the rotors can only make with less collective than modelled raises it by the
    shortfall."""
    est, h, _ = _calibrated(veh, 1.0)
    kappa = sum(r.k_m for r in veh.rotors) / len(veh.rotors)
    t_max = sum(r.k_f for r in veh.rotors) * veh.motor.max_speed_rad_s ** 2
    t_min = sum(r.k_f for r in veh.rotors) * veh.motor.min_speed_rad_s ** 2
    T = veh.mass_kg * GRAVITY_M_S2
    jz = veh.inertia_kgm2[2]

    def spin(tau_z, seconds):
        wz, e = 0.0, None
        for _ in range(int(seconds / DT)):
            h.t += DT
            wz += tau_z / jz * DT
            acc = (0.05, -0.03, -T / h.m)
            e = est.update(h.t, acc, (0.0, 0.0, wz), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), None, T, False,
                           command_applied=True)
        return e

    tau_sat = 1.2 * kappa * min(t_max - T, T - t_min)  # beyond what the rotors can make at the hover collective
    assert spin(0.1 * tau_sat, 0.5).thrust_sigma_n == pytest.approx(0.0, abs=1e-9)
    e = spin(tau_sat, 0.5)
    d = tau_sat / kappa  # the thrust difference between the spin directions: the tighter side binds
    assert e.thrust_sigma_n == pytest.approx(max(T - (t_max - d), t_min + d - T), rel=0.02)
    assert e.thrust_sigma_n > 0.1 * T


# --------------------------------------------------------------------------- detector


def _est(f, m=(0.0, 0.0, 0.0), sigma=0.0, t=0.0, moment_valid=False):
    z = (0.0, 0.0, 0.0)
    return WrenchEstimate(t, f, m, f, z, z, 73.5, "command", True, True, moment_valid, "gyro", sigma)


def test_detector_force_only_without_esc_and_thrust_axis_uncertainty(veh):
    est, h, cal = _calibrated(veh, 0.9)
    det = ContactDetector(DetectorConfig(), 250.0, vehicle_scale(veh))
    det.set_noise(cal)
    assert not det.moment_enabled
    fa = det.implied_false_alarm_rate_per_h()
    assert fa["moment"] == 0.0 and fa["total"] == pytest.approx(fa["force"]) and fa["moment_enabled"] is False
    # a huge gyro-channel moment flagged valid still does not detect (channel off)
    for k in range(5):
        out = det.update(_est((0.0, 0.0, 0.0), (50.0, 50.0, 50.0), t=k * DT, moment_valid=True))
    assert not out.in_contact and out.stat_moment == 0.0
    # 12 N along body z: a contact with no thrust uncertainty, none while the FC torques hard
    thr = det.threshold_force
    s_quiet = det.update(_est((0.0, 0.0, 12.0), t=1.0)).stat_force
    det.reset()
    s_torque = det.update(_est((0.0, 0.0, 12.0), sigma=12.0, t=2.0)).stat_force
    det.reset()
    s_x = det.update(_est((12.0, 0.0, 0.0), sigma=12.0, t=3.0)).stat_force
    assert s_quiet > thr > s_torque and s_x == pytest.approx(s_quiet, rel=1e-6)  # x is unaffected


# --------------------------------------------------------------------------- closed loop against the shim


def _write_cfg(tmp_path: Path, esc_hz: float) -> Path:
    p = tmp_path / f"companion_esc_{esc_hz:g}.yaml"
    p.write_text(f"streams:\n  esc_status_hz: {esc_hz}\n")
    return p


@pytest.mark.parametrize("esc_hz,state", [(0, "absent"), (10, "slow")])
def test_hover_without_esc_is_calibrated_and_quiet(tmp_path, esc_hz, state):
    from companion.evaluation.sim import SimOptions, run_sim

    path = ROOT / "missions" / "hover.yaml"
    scenario, vehicle = load_scenario(path)
    cfg = load_companion_config(_write_cfg(tmp_path, esc_hz))
    out = tmp_path / "run"
    rep = asyncio.run(run_sim(SimOptions(path, out, quiet=True), scenario, vehicle, cfg))
    assert rep["success"] and rep["false_positives"] == 0
    assert rep["thrust_source"] == "command" and rep["esc_state"] == state and rep["calibration_ok"]
    assert rep["moment_detection"] is False and rep["thrust_source_changes"] == 0
    assert 0.4 < rep["hover_thrust_norm"] < 0.6
    assert rep["force_rmse_free_n"] < 0.3  # ground truth: the calibrated command model, not the 85-false-alarm one
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    cal = [e for e in events if e["kind"] == "calibration"][0]
    assert cal["calibration_source"] == "command" and cal["samples_esc"] == 0
    assert all(e["kind"] != "contact" for e in events)
    # the command model is calibrated in MISSION (the FC flies the companion's commands only from then on): the
    # mission waits at its start for it, so no metre of it is flown with the contact detection unarmed
    wait = [e for e in events if e["kind"] == "mission_wait"]
    start = [e for e in events if e["kind"] == "mission_start"]
    assert len(wait) == 1 and len(start) == 1
    assert wait[0]["t_fc_s"] < cal["t_fc_s"] <= start[0]["t_fc_s"] <= cal["t_fc_s"] + 0.1


def test_observer_resumes_after_dropout_not_from_the_gyro_channel(veh):
    from companion.maths.vehicle import hover_rotor_speed_rad_s

    est = WrenchEstimator(veh, EstimatorConfig())
    W = veh.mass_kg * GRAVITY_M_S2
    w = (hover_rotor_speed_rad_s(veh),) * len(veh.rotors)
    q, acc = (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -GRAVITY_M_S2)
    t = 0.0
    for _ in range(100):
        t += DT
        e = est.update(t, acc, (0.0, 0.0, 0.0), q, None, w, W)
    assert e.moment_source == "esc" and np.linalg.norm(e.m_ext_frd) < 1e-9
    g = 0.0
    for k in range(25):  # dropout, then the FC rolls hard: the gyro channel sees the control torque
        t += DT
        g += 20.0 * DT if k >= 5 else 0.0
        e = est.update(t, acc, (g, 0.0, 0.0), q, None, None, W)
    assert e.moment_source == "gyro" and abs(e.m_ext_frd[0]) > 0.1
    t += DT
    e = est.update(t, acc, (g, 0.0, 0.0), q, None, w, W)  # ESC back, no acceleration, no torque
    t += DT
    e = est.update(t, acc, (g, 0.0, 0.0), q, None, w, W)
    assert e.moment_source == "esc" and e.moment_valid
    assert np.linalg.norm(e.m_ext_frd) < 1e-6  # the observer's own last estimate, no gyro-channel step
