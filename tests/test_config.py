"""Config files: every shipped file loads; bad files give one clear line and exit code 2."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.config import ConfigError, load_companion_config, load_scenario, load_vehicle
from companion.vehicle import GRAVITY_M_S2, allocation_matrix, check_allocation, hover_rotor_speed_rad_s, thrust_curve

ROOT = Path(__file__).resolve().parents[1]
VEHICLES = sorted((ROOT / "config").glob("*.yaml"))
VEHICLES = [v for v in VEHICLES if v.name != "companion.yaml"]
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
