"""The flight app on its own: flight plans, and `pip install .` without the `sim` extra.

The flight app (companion run, companion check) must work on a companion computer that has neither
pybullet, matplotlib nor tqdm: a subprocess hides them (an import of any raises ImportError) and
imports every flight module, validates files, and asks for `companion sim`, which must say what to
install instead of failing with a traceback.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from companion.config import ConfigError
from companion.flight_plan import load_flight_plan

ROOT = Path(__file__).resolve().parents[1]
PLANS = sorted((ROOT / "missions" / "flight").glob("*.yaml"))
HIDE = "import sys\nfor m in ('pybullet', 'matplotlib', 'tqdm'):\n    sys.modules[m] = None\n"


def test_there_are_flight_plans() -> None:
    assert {p.name for p in PLANS} >= {"px4_hover.yaml", "px4_square.yaml"}


@pytest.mark.parametrize("path", PLANS, ids=lambda p: p.name)
def test_flight_plans_load_with_their_vehicle(path: Path) -> None:
    plan = load_flight_plan(path)
    assert plan.mission.waypoints and plan.vehicle.mass_kg > 0


def test_a_scenario_is_a_flight_plan_too_and_vehicle_overrides() -> None:
    plan = load_flight_plan(ROOT / "missions" / "px4" / "hover.yaml")
    assert plan.name == "px4_hover" and plan.vehicle.name == "px4_sih_quadx"
    other = load_flight_plan(ROOT / "missions" / "flight" / "px4_hover.yaml", ROOT / "config" / "quad_x.yaml")
    assert other.vehicle.name != "px4_sih_quadx"


def test_bad_flight_plans_name_the_file_and_field(tmp_path: Path) -> None:
    no_vehicle = tmp_path / "a.yaml"
    no_vehicle.write_text("name: a\nmission: {takeoff_altitude_m: 1.5, waypoints: [{position_m: [0, 0, -1.5]}]}\n")
    with pytest.raises(ConfigError, match=r"a\.yaml: vehicle: no vehicle file"):
        load_flight_plan(no_vehicle)
    missing = tmp_path / "b.yaml"
    missing.write_text("name: b\nvehicle: nope.yaml\nmission: {takeoff_altitude_m: 1.5, waypoints: [{position_m: [0, 0, -1.5]}]}\n")
    with pytest.raises(ConfigError, match=r"b\.yaml: vehicle: file not found"):
        load_flight_plan(missing)
    unknown = tmp_path / "c.yaml"
    unknown.write_text("name: c\nvehicle: x.yaml\nmision: {}\n")
    with pytest.raises(ConfigError, match=r"c\.yaml: mision"):
        load_flight_plan(unknown)


def _flight_only(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", HIDE + code], capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_every_flight_module_imports_without_the_sim_extra() -> None:
    code = ("import importlib, pkgutil, companion\n"
            "for m in pkgutil.walk_packages(companion.__path__, 'companion.'):\n"
            "    if '.evaluation' not in m.name:\n"
            "        importlib.import_module(m.name)\n"
            "print('ok')\n")
    proc = _flight_only(code)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-2000:]
    # the hiding works: the simulator itself cannot be imported
    proc = _flight_only("import sitl_shim.runner\n")
    assert proc.returncode != 0 and "pybullet" in proc.stderr


def test_companion_check_and_run_help_without_the_sim_extra() -> None:
    files = [str(p) for p in PLANS] + ["config/px4_sih_quadx.yaml", "config/companion_px4.yaml"]
    proc = _flight_only(f"from companion.cli import main\nsys.exit(main(['check', *{files!r}]))\n")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count(": ok") == len(files)
    proc = _flight_only("from companion.cli import main\nsys.exit(main(['run', '--help']))\n")
    assert proc.returncode == 0 and "--vehicle" in proc.stdout


@pytest.mark.parametrize("argv", [["sim", "missions/demo.yaml"], ["plot", "runs/none"],
                                  ["sweep", "missions/suites/thesis.yaml"]], ids=lambda a: a[0])
def test_evaluation_commands_say_what_to_install(argv: list[str]) -> None:
    proc = _flight_only(f"from companion.cli import main\nsys.exit(main({argv!r}))\n")
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "pip install 'bumpfly[sim]'" in proc.stderr and "Traceback" not in proc.stderr
