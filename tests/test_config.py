"""Config files: every shipped file loads; bad files give one clear line and exit code 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion.config import (ApproachConfig, CompanionConfig, ConfigError, OutputStageConfig, ResumeConfig,
                              RetreatConfig, SlideConfig, TrackingGains, load_companion_config, load_scenario,
                              load_vehicle, parse_model)
from companion.maths.vehicle import GRAVITY_M_S2, allocation_matrix, check_allocation, hover_rotor_speed_rad_s, thrust_curve, vehicle_scale

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = sorted((ROOT / "config").glob("*.yaml"))
VEHICLES = [v for v in VEHICLES if not v.name.startswith("companion")]  # companion settings, not vehicles
SCENARIOS = sorted((ROOT / "missions").glob("*.yaml"))


@pytest.mark.parametrize("path", VEHICLES, ids=lambda p: p.name)
def test_vehicle_files_load_and_are_fully_actuated(path: Path) -> None:
    v = load_vehicle(path)
    check_allocation(v)
    A = allocation_matrix(v)
    assert A.shape == (4, len(v.rotors))
    # hover: equal rotor speeds give thrust = weight and zero torque
    w2 = np.full(len(v.rotors), hover_rotor_speed_rad_s(v) ** 2)
    wrench = A @ w2
    assert wrench[0] == pytest.approx(v.mass_kg * GRAVITY_M_S2, rel=1e-9)
    assert np.allclose(wrench[1:], 0.0, atol=1e-9 * wrench[0])
    # round trip through the pseudo-inverse for an arbitrary feasible wrench
    target = np.array([wrench[0], 0.3, -0.2, 0.1])
    w2_sol = np.linalg.pinv(A) @ target
    assert np.allclose(A @ w2_sol, target)
    # thrust-to-weight near 2 (DESIGN.md 3)
    tw = thrust_curve(v).max_thrust_n / (v.mass_kg * GRAVITY_M_S2)
    assert 1.5 < tw < 3.0


def test_thesis_vehicle_numbers() -> None:
    v = load_vehicle(ROOT / "config/x8_coaxial.yaml")
    assert v.mass_kg == 7.5 and len(v.rotors) == 8
    assert all(r.k_f == 5.7658e-7 and r.k_m == 0.07 for r in v.rotors)
    assert hover_rotor_speed_rad_s(v) == pytest.approx(3994, abs=5)  # "about 4000 rad/s"
    assert v.cage.size_m == (0.8, 0.8, 0.4)
    assert math.degrees(v.autopilot.max_tilt_rad) == pytest.approx(45.0)


def test_thrust_curve_inverse_and_limits() -> None:
    v = load_vehicle(ROOT / "config/x8_coaxial.yaml")
    for kind in ("linear", "quadratic"):
        c = thrust_curve(v).__class__(kind, 100.0)
        for u in (0.0, 0.2, 0.5, 0.99):
            assert c.normalized(c.thrust_n(u)) == pytest.approx(u)
        assert c.normalized(1e6) == 1.0
        assert c.normalized(-5.0) == 0.0
        assert c.normalized(float("nan")) == 0.0


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_scenario_files_load(path: Path) -> None:
    scenario, vehicle = load_scenario(path)
    assert scenario.mission.waypoints
    assert scenario.sim.physics_hz % scenario.sim.imu_hz == 0


def test_companion_config_loads() -> None:
    cfg = load_companion_config(ROOT / "config/companion.yaml")
    assert cfg.component_id == 191
    assert cfg.tracking.max_tilt_rad == pytest.approx(math.radians(30))


def _write(tmp: Path, name: str, text: str) -> Path:
    p = tmp / name
    p.write_text(text)
    return p


DEMO = (ROOT / "missions/demo.yaml").read_text().replace("../config/", str(ROOT / "config") + "/")


@pytest.mark.parametrize("mutate, field, what", [
    (lambda s: s.replace("speed_m_s: 1.5, yaw_deg: 0}", "speed_m_s: -1.5, yaw_deg: 0}", 1),
     "mission.waypoints[0].speed_m_s", "greater than 0"),
    (lambda s: s.replace("  seed: 1", "  seed: 1\n  sede: 2"), "sim.sede", "unknown key"),
    (lambda s: s.replace("  imu_hz: 250", "  imu_hz: 300"), "sim", "must divide physics_hz"),
    (lambda s: s.replace("start: {position_m: [0.0, 0.0], yaw_deg: 0}", "start: {yaw_deg: 0}"),
     "start.position_m", "required field is missing"),
    (lambda s: s.replace("yaw_deg: 90, length_m: 8.0", "yaw_deg: ninety, length_m: 8.0"),
     "world.walls[0].yaw_deg", "valid number"),
])
def test_bad_scenario_rejected_with_file_field_and_reason(tmp_path: Path, mutate, field: str, what: str) -> None:
    bad = _write(tmp_path, "bad.yaml", mutate(DEMO))
    with pytest.raises(ConfigError) as err:
        load_scenario(bad)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(str(bad))
    assert field in msg and what in msg


def test_bad_vehicle_file_names_the_vehicle_file(tmp_path: Path) -> None:
    text = (ROOT / "config/x8_coaxial.yaml").read_text().replace("spin: ccw", "spin: sideways", 1)
    veh = _write(tmp_path, "veh.yaml", text)
    scen = _write(tmp_path, "s.yaml", DEMO.replace(str(ROOT / "config/x8_coaxial.yaml"), str(veh)))
    with pytest.raises(ConfigError) as err:
        load_scenario(scen)
    assert str(err.value).startswith(str(veh)) and "rotors[0].spin" in str(err.value)


def test_missing_file_and_broken_yaml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_scenario(tmp_path / "nope.yaml")
    broken = _write(tmp_path, "broken.yaml", "name: x\nmission: [1, 2\n")
    with pytest.raises(ConfigError, match=r"line \d+, column \d+: invalid YAML"):
        load_scenario(broken)


def test_cli_exit_code_2_and_one_line(tmp_path: Path) -> None:
    bad = _write(tmp_path, "bad.yaml", DEMO.replace("  imu_hz: 250", "  imu_hz: 0"))
    proc = subprocess.run([sys.executable, "-m", "companion.cli", "sim", str(bad), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0] and "sim.imu_hz" in lines[0]
    proc = subprocess.run([sys.executable, "-m", "sitl_shim", str(bad)], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "sim.imu_hz" in proc.stderr


# --------------------------------------------------------------------------- contact-mode sections


def test_contact_sections_defaults_match_the_mode_laws() -> None:
    """The CompanionConfig sections carry the contact modes' historical defaults (radians stored)."""
    cfg = CompanionConfig()
    assert cfg.retreat.d_s_cage == 2.5 and cfg.retreat.hold_s == 0.2
    assert cfg.retreat.max_yaw_lead_rad == math.radians(20.0) and cfg.retreat.yaw_k_1_rad == 3.0
    assert cfg.approach.yaw_align_rad == math.radians(4.0) and cfg.approach.w_min_s == 0.24
    assert cfg.approach.k_yaw_adm_rad == 14.7 and cfg.approach.force_normal_fallback is False
    assert cfg.slide.psi_alpha_rad == math.radians(16.0) and cfg.slide.k_alpha_psi_1_rad == 40.0
    assert cfg.slide.max_tilt_rad == math.radians(20.0) and cfg.slide.f_contact_mg == 0.0544 and cfg.slide.pass_s == 0.02
    assert cfg.resume.t_blend_s == 1.0 and cfg.resume.yaw_rate_max_rad_s == math.radians(30.0)
    assert cfg.wall_map.capacity == 256 and cfg.wall_map.normal_gate_rad == math.radians(40.0)
    assert cfg.impact.pre_s == 0.032 and cfg.impact.mu_max == 0.6
    p = cfg.pipeline
    assert p.map_face_align_rad == math.radians(4.0) and p.resume_ahead_m == 1.0
    assert p.resume_wall_thickness_m == 0.3 and p.face_normal_margin_cage == 0.25
    assert (p.slide_timeout_s, p.approach_timeout_s, p.resume_timeout_s) == (60.0, 20.0, 15.0)
    # the shipped file sets none of them
    assert load_companion_config(ROOT / "config/companion.yaml").slide == cfg.slide


def test_commented_contact_example_in_companion_yaml_states_the_defaults() -> None:
    text = (ROOT / "config/companion.yaml").read_text()
    lines = text[text.index("# approach:"):].splitlines()
    example = "\n".join(ln[2:] for ln in lines if ln.startswith("# "))
    cfg = parse_model(CompanionConfig, yaml.safe_load(example), "example")
    assert set(yaml.safe_load(example)) == {"approach", "slide", "pipeline"}
    assert cfg == CompanionConfig()


def test_contact_section_deg_key_is_converted(tmp_path: Path) -> None:
    f = _write(tmp_path, "c.yaml", "approach: {yaw_align_deg: 3}\nslide: {psi_reset_deg: 30, k_adm_1_rad: 7}\n"
                                   "pipeline: {map_face_align_deg: 6, slide_timeout_s: 45}\n")
    cfg = load_companion_config(f)
    assert cfg.approach.yaw_align_rad == math.radians(3)
    assert cfg.slide.psi_reset_rad == math.radians(30)
    assert cfg.slide.k_adm_1_rad == 7.0  # a gain per radian, not an angle: not converted
    assert cfg.pipeline.map_face_align_rad == math.radians(6) and cfg.pipeline.slide_timeout_s == 45.0
    assert cfg.approach.w_min_s == CompanionConfig().approach.w_min_s  # the rest keeps its defaults


@pytest.mark.parametrize("text, field, what", [
    ("slide: {v_slide: 0.3}", "slide.v_slide", "unknown key"),
    ("slide: {psi_reset_rad: 0.4}", "slide.psi_reset_rad", "unknown key"),  # angles are given in degrees
    ("approach: {v_app_m_s: -0.1}", "approach.v_app_m_s", "greater than 0"),
    ("retreat: {yaw_tol_deg: -5}", "retreat.yaw_tol_deg", "greater than 0"),
    ("slide: {max_tilt_deg: 95}", "slide.max_tilt_deg", "(0, 90) deg"),
    ("resume: {t_blend_s: .inf}", "resume.t_blend_s", "finite"),
    ("wall_map: {capacity: 2}", "wall_map.capacity", "greater than or equal to 3"),
    ("wall_map: {normal_gate_deg: 190}", "wall_map.normal_gate_deg", "at most 180 deg"),
    ("impact: {decay_ratio: 1.5}", "impact.decay_ratio", "less than 1"),
    ("pipeline: {approach_timeout_s: 0}", "pipeline.approach_timeout_s", "greater than 0"),
    ("slide: {tau_dec_s: 2.0}", "slide", "tau_dec_s must be <= tau_acc_s"),
    ("slide: {f_contact_mg: 0.5}", "slide", "f_contact_mg must be <= f_n_max_mg"),
    ("wall_map: {capacity: 4}", "wall_map", "n_establish (8) must be <= capacity (4)"),
])
def test_bad_contact_section_rejected_with_file_field_and_reason(tmp_path: Path, text: str, field: str,
                                                                   what: str) -> None:
    f = _write(tmp_path, "c.yaml", text + "\n")
    with pytest.raises(ConfigError) as err:
        load_companion_config(f)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{f}: {field}: ") and what in msg


def test_contact_models_by_attribute_name() -> None:
    """Non-angle fields construct by name (tests do); angle fields only through their degree key."""
    assert SlideConfig(pass_s=0.012).pass_s == 0.012
    assert ApproachConfig.model_validate({"yaw_align_deg": 2.0}).yaw_align_rad == math.radians(2.0)
    with pytest.raises(ValueError):
        ApproachConfig(yaw_align_rad=0.1)
    with pytest.raises(ValueError):
        SlideConfig(pass_s=0.0)


# --------------------------------------------------------------------------- issue 13: same defaults, units in names
# attribute names before issue 13 -> now (tests/data/companion_defaults_before_issue13.json is
# CompanionConfig().model_dump(mode="json") of the tree before the restructuring)
_RENAMED_ATTRS = {("tracking", "kp"): "kp_1_s2", ("tracking", "kv"): "kv_1_s", ("tracking", "ki"): "ki_1_s3",
                  ("retreat", "n_hold"): "hold_s", ("approach", "w_min"): "w_min_s", ("slide", "n_pass"): "pass_s"}


# issue 14: (section, former key) -> (key now, what it is relative to)
_RELATIVE = {
    ("retreat", "d_s_m"): ("d_s_cage", "cage"),
    ("approach", "f_push_max_n"): ("f_push_max_mg", "mg"), ("approach", "f_touch_n"): ("f_touch_mg", "mg"),
    ("approach", "m_flush_nm"): ("m_flush_mg_cage", "mg_cage"), ("approach", "f_fric_max_n"): ("f_fric_max_mg", "mg"),
    ("approach", "k_yaw_adm_rad_nm"): ("k_yaw_adm_rad", "per_mg_cage"), ("approach", "max_travel_m"): ("max_travel_cage", "cage"),
    ("slide", "k_n_n_m"): ("k_n_1_s2", "mass"), ("slide", "d_n_n_s_m"): ("d_n_1_s", "mass"),
    ("slide", "f_contact_n"): ("f_contact_mg", "mg"), ("slide", "f_n_max_n"): ("f_n_max_mg", "mg"),
    ("slide", "k_t_n_m"): ("k_t_1_s2", "mass"), ("slide", "d_t_n_s_m"): ("d_t_1_s", "mass"),
    ("slide", "c_damp_n_s_m"): ("c_damp_1_s", "mass"), ("slide", "f_dist_max_n"): ("f_dist_max_mg", "mg"),
    ("detector", "force_threshold_n"): ("force_threshold_mg", "mg"),
    ("detector", "moment_threshold_nm"): ("moment_threshold_mg_cage", "mg_cage"),
    ("detector", "noise_floor_n"): ("noise_floor_mg", "mg"), ("detector", "noise_floor_nm"): ("noise_floor_mg_cage", "mg_cage"),
    ("impact", "pre_samples"): ("pre_s", "samples"), ("impact", "corner_snap_m"): ("corner_snap_cage", "cage"),
    ("pipeline", "face_normal_margin_m"): ("face_normal_margin_cage", "cage"),
}


_CHANGED_IN_14 = {("slide", "v_slide_m_s"): (0.3, 0.4), ("resume", "a_max_m_s2"): (0.5, 1.0)}
_NEW_IN_14 = (("estimator", "world_disturbance"), ("estimator", "wind_max_m_s"), ("estimator", "disturbance_margin_mg"),
              ("retreat", "integral_tau_s"), ("estimator", "disturbance_tau_s"), ("estimator", "disturbance_delay_s"), ("estimator", "disturbance_feedforward"),
              ("detector", "velocity_jump_m_s"), ("detector", "flight_noise_tau_s"), ("detector", "flight_noise_margin"),
              ("detector", "flight_noise_period_s"), ("tracking", "wind_feedforward"),
              ("estimator", "disturbance_ff_deadband_mg"), ("pipeline", "stabilize_timeout_s"),
              ("pipeline", "detour_margin_m"), ("pipeline", "detour_radius_m"), ("pipeline", "detour_speed_m_s"),
              ("pipeline", "max_detours"), ("slide", "stall_s"), ("slide", "stall_progress_m"),
              ("estimator", "calibration_extend_max_s"), ("approach", "push_integral_tau_s"),
              ("retreat", "min_clear_cage"), ("resume", "v_rejoin_m_s"), ("approach", "touch_noise_sigma"),
              ("approach", "push_noise_sigma"), ("slide", "contact_noise_sigma"), ("slide", "t_integral_tau_s"),
              ("slide", "f_t_int_max_mg"), ("slide", "pass_force_frac"), ("slide", "pass_force_tau_s"),
              ("slide", "trust_confidence"), ("slide", "psi_reset_trusted_rad"), ("approach", "kinematic_normal"),
              ("approach", "yaw_mean_tau_s"), ("approach", "kin_travel_cage"), ("approach", "kin_max_dev_rad"),
              ("approach", "v_far_m_s"), ("approach", "slow_gap_cage"), ("approach", "pass_gap_cage"), ("approach", "learn_gap_cage"), ("approach", "stall_s"), ("approach", "stall_progress_cage"),
              ("pipeline", "held_error_cage"), ("pipeline", "held_speed_m_s"), ("pipeline", "held_s"),
              ("detector", "noise_floor_min_mg"), ("detector", "flight_noise_hold_s"))


def test_defaults_are_the_ones_before_the_restructuring() -> None:
    old = json.loads((ROOT / "tests/data/companion_defaults_before_issue13.json").read_text())
    new = CompanionConfig().model_dump(mode="json")
    for (section, key), new_key in _RENAMED_ATTRS.items():
        old[section][new_key] = old[section].pop(key)
    # counts now given in seconds: the same counts at the default 250 Hz IMU stream
    rate = CompanionConfig().streams.highres_imu_hz
    assert rate == 250.0
    assert round(new["retreat"]["hold_s"] * rate) == old["retreat"]["hold_s"] == 50
    assert new["approach"]["w_min_s"] * rate == old["approach"]["w_min_s"] == 60.0
    assert round(new["slide"]["pass_s"] * rate) == old["slide"]["pass_s"] == 5
    for section, key in (("retreat", "hold_s"), ("approach", "w_min_s"), ("slide", "pass_s")):
        old[section][key] = new[section][key]
    # the face offset is derived from the cage when not set: 0.4 m was half the X8's 0.8 m cage
    assert old["slide"]["face_offset_m"] == 0.4 == 0.5 * load_vehicle(ROOT / "config/x8_coaxial.yaml").cage.size_m[0]
    assert new["slide"]["face_offset_m"] is None
    old["slide"]["face_offset_m"] = None
    # issue 14: forces, moments, distances and gains relative to the vehicle give the former values on the X8
    sc = vehicle_scale(load_vehicle(ROOT / "config/x8_coaxial.yaml"))
    unit = {"mg": sc.weight_n, "mg_cage": sc.moment_scale_nm, "cage": sc.cage_half_m, "mass": sc.mass_kg,
            "per_mg_cage": 1.0 / sc.moment_scale_nm}
    for (section, old_key), (new_key, kind) in _RELATIVE.items():
        was = old[section].pop(old_key)
        now = new[section][new_key] * unit[kind] if kind != "samples" else round(new[section][new_key] * rate)
        assert now == pytest.approx(was, rel=0.01, abs=1e-12), (section, old_key)
        old[section][new_key] = new[section][new_key]
    for section, key in _NEW_IN_14:  # settings that did not exist before
        new[section].pop(key)
    for (section, key), (was, now) in _CHANGED_IN_14.items():  # defaults changed on purpose (their comments say why)
        assert old[section][key] == was and new[section][key] == now, (section, key)
        old[section][key] = now
    assert new == old  # every other value, bit for bit (JSON floats round-trip exactly)


@pytest.mark.parametrize("model, mode", [(RetreatConfig, "retreat"), (ApproachConfig, "approach"),
                                         (SlideConfig, "slide")])
def test_output_stage_block_defined_once_with_each_modes_defaults(model, mode: str) -> None:
    old = json.loads((ROOT / "tests/data/companion_defaults_before_issue13.json").read_text())[mode]
    assert issubclass(model, OutputStageConfig)
    cfg = model()
    for name in OutputStageConfig.model_fields:
        assert getattr(cfg, name) == old[name], name
    # the file keys are the same in every mode's section
    f = model.model_validate({"max_tilt_deg": 12, "yaw_rate_max_deg_s": 25, "max_yaw_lead_deg": 11, "kp_z_1_s2": 5})
    assert (f.max_tilt_rad, f.yaw_rate_max_rad_s, f.max_yaw_lead_rad, f.kp_z_1_s2) == (
        math.radians(12), math.radians(25), math.radians(11), 5.0)
    assert not issubclass(ResumeConfig, OutputStageConfig)  # RESUME has the tracking controller's output


@pytest.mark.parametrize("text, field, old, new", [
    ("tracking: {kp: [4, 4, 6]}", "tracking", "kp", "kp_1_s2"),
    ("tracking: {kv: [3.5, 3.5, 4.5]}", "tracking", "kv", "kv_1_s"),
    ("tracking: {ki: [0, 0, 0.8]}", "tracking", "ki", "ki_1_s3"),
    ("retreat: {n_hold: 50}", "retreat", "n_hold", "hold_s"),
    ("approach: {w_min: 60}", "approach", "w_min", "w_min_s"),
    ("slide: {n_pass: 5}", "slide", "n_pass", "pass_s"),
    ("tracking: {kp: [4, 4, 6], kp_1_s2: [4, 4, 6]}", "tracking", "kp", "kp_1_s2"),  # not both either
])
def test_renamed_key_is_refused_with_its_new_name(tmp_path: Path, text: str, field: str, old: str, new: str) -> None:
    f = _write(tmp_path, "c.yaml", text + "\n")
    with pytest.raises(ConfigError) as err:
        load_companion_config(f)
    msg = str(err.value)
    assert "\n" not in msg and msg == f"{f}: {field}: {old!r} was renamed: use {new!r} (the unit is in its name)"


def test_tracking_gains_by_their_new_names(tmp_path: Path) -> None:
    f = _write(tmp_path, "c.yaml", "tracking: {kp_1_s2: [1, 2, 3], kv_1_s: [4, 5, 6], ki_1_s3: [0, 0, 0.5]}\n")
    t = load_companion_config(f).tracking
    assert (t.kp_1_s2, t.kv_1_s, t.ki_1_s3) == ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (0.0, 0.0, 0.5))
    assert load_companion_config(ROOT / "config/companion.yaml").tracking == TrackingGains()
