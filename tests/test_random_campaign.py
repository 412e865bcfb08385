"""The randomized campaign (missions/random/generate.py, issue 14): deterministic per seed, the two seeds
differ, >= 300 scenarios each, the committed files are what the generator writes, every file loads, the
parameters stay in the documented ranges, every obstacle type and vehicle appears."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import yaml

from companion.config import load_scenario

ROOT = Path(__file__).resolve().parents[1]
RANDOM = ROOT / "missions" / "random"
SUITES = ROOT / "missions" / "suites"


def _load_gen():
    spec = importlib.util.spec_from_file_location("random_generate", RANDOM / "generate.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


gen = _load_gen()


@pytest.fixture(scope="module")
def campaigns():
    return {seed: gen.campaign(seed) for seed in gen.CAMPAIGNS}


def test_deterministic_and_seeds_differ(campaigns):
    again = gen.campaign(1)
    assert again[0] == campaigns[1][0] and again[1] == campaigns[1][1]
    files1, files2 = campaigns[1][0], campaigns[2][0]
    assert set(files1.values()).isdisjoint(files2.values())
    assert [e["params"] for e in campaigns[1][1]] != [e["params"] for e in campaigns[2][1]]


def test_committed_files_match_generator(campaigns):
    for seed, (suite, folder) in gen.CAMPAIGNS.items():
        files, entries, _ = campaigns[seed]
        on_disk = {p.name: p.read_text() for p in (RANDOM / folder).glob("*.yaml")}
        assert on_disk == files, f"missions/random/{folder}/ is stale: rerun missions/random/generate.py"
        assert (SUITES / f"{suite}.yaml").read_text() == gen.suite_text(seed, entries)
    for vehicle in gen.VEHICLES:
        assert (RANDOM / "vehicles" / f"{vehicle}_compliant.yaml").read_text() == gen.compliant_vehicle_text(vehicle)


def test_counts_and_coverage(campaigns):
    for seed, (_files, entries, _) in campaigns.items():
        assert len(entries) >= 300
        assert {e["params"]["obstacle"] for e in entries} == set(gen.OBSTACLE_WEIGHTS)
        assert {e["params"]["vehicle"] for e in entries} == set(gen.VEHICLES)
        for key, values in (("esc", gen.ESC), ("rates", gen.RATES), ("cage", ("rigid", "compliant")),
                            ("accel_range_g", (0.0, 16.0))):
            assert {e["params"][key] for e in entries} == set(values), (seed, key)


def test_parameter_ranges(campaigns):
    for _seed, (files, entries, _) in campaigns.items():
        for e in entries:
            p = e["params"]
            assert p["family"] == "random"
            assert all(isinstance(v, (int, float, str)) for v in p.values())
            assert 0.3 <= p["speed_m_s"] <= 3.0
            assert 0.0 <= p["incidence_deg"] <= 75.0
            assert 0.0 <= p["wall_yaw_deg"] < 360.0
            assert 0.0 <= p["vehicle_yaw_deg"] <= 90.0
            assert 0.0 <= p["wind_m_s"] <= 3.0 and 0.0 <= p["wind_dir_deg"] < 360.0
            assert 0.0 <= p["gust_std_m_s"] <= 1.0
            assert 1.0 <= p["imu_noise_scale"] <= 2.0
            assert e["success"] == ("safe" if p["obstacle"] == "branch" else "report")
            if p["obstacle"] in ("pole", "branch"):
                assert 0.05 <= p["radius_m"] <= 0.15
            if p["obstacle"] in ("wall", "corner", "twowalls"):
                assert p["near_end_m"] >= 0.5
            s = yaml.safe_load(files[Path(e["path"]).name])
            wps = s["mission"]["waypoints"]
            assert all(w["speed_m_s"] == p["speed_m_s"] for w in wps)
            assert s["start"]["position_m"] == [0.0, 0.0] and s["sim"]["seed"] == 1
            assert s["mission"]["contact_policy"] == "slide"
            sim = s["sim"]
            assert sim["esc_telemetry"] == p["esc"]
            assert sim["sensors"]["imu"]["scale"] == p["imu_noise_scale"]
            assert (sim["sensors"]["imu"].get("accel_range_m_s2") == 156.9) == (p["accel_range_g"] == 16.0)
            assert math.isclose(math.hypot(*sim["wind"]["mean_ned_m_s"][:2]), p["wind_m_s"], abs_tol=2e-3)
            assert sim["wind"]["gust_std_m_s"] == p["gust_std_m_s"]
            assert ("compliant" in s["vehicle"]) == (p["cage"] == "compliant")
            world = s["world"]
            n_walls, n_cyl = len(world.get("walls") or []), len(world.get("cylinders") or [])
            assert (n_walls, n_cyl) == {"wall": (1, 0), "corner": (2, 0), "twowalls": (2, 0), "pole": (0, 1),
                                        "branch": (0, 1)}[p["obstacle"]]
            if p["obstacle"] == "corner":
                yaws = [w["yaw_deg"] for w in world["walls"]]
                assert math.isclose(abs(yaws[0] - yaws[1]) % 180.0, 90.0, abs_tol=0.01)


def test_every_file_loads():
    suites = {seed: yaml.safe_load((SUITES / f"{suite}.yaml").read_text()) for seed, (suite, _f) in gen.CAMPAIGNS.items()}
    for seed, suite in suites.items():
        assert suite["controller"] == "both" and suite["seeds"] == [1]
        folder = gen.CAMPAIGNS[seed][1]
        assert len(list((RANDOM / folder).glob("*.yaml"))) == len(suite["scenarios"]) >= 300
        for sc in suite["scenarios"]:
            path = (SUITES / sc["path"]).resolve()
            scenario, vehicle = load_scenario(path)  # schema and geometry (start and waypoints clear)
            assert scenario.name == path.stem
            if sc["params"]["rates"] == "px4":
                assert (SUITES / sc["companion_config"]).resolve() == ROOT / "config" / "streams" / "px4_default_rates.yaml"
            else:
                assert "companion_config" not in sc
            if sc["params"]["cage"] == "compliant":
                k, c = vehicle.cage.contact_stiffness_n_m, vehicle.cage.contact_damping_n_s_m
                assert math.isclose(math.pi * math.sqrt(vehicle.mass_kg / k), 0.01, rel_tol=1e-3)
                assert 0 < c < 2 * math.sqrt(k * vehicle.mass_kg)
            else:
                assert vehicle.cage.contact_stiffness_n_m is None
