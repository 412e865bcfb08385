"""Wall surfaces: the committed scenario files are the generators' output, the surface families exist and load,
and the sweep suite's ``friction`` / ``restitution`` params match each scenario's obstacle (no flight)."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

from companion.config import load_scenario
from companion.evaluation.sweep import load_suite

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"


def _load(name: str, path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("folder", ["contact", "mission"])
def test_committed_scenarios_are_the_generator_output(folder: str, tmp_path: Path) -> None:
    gen = _load(f"{folder}_generate_test", MISSIONS / folder / "generate.py")
    gen.HERE = tmp_path  # main() writes (and the mission generator first clears) HERE/*.yaml
    gen.main()
    made = {p.name: p.read_text() for p in tmp_path.glob("*.yaml")}
    committed = {p.name: p.read_text() for p in (MISSIONS / folder).glob("*.yaml")}
    assert sorted(made) == sorted(committed)
    assert [n for n in made if made[n] != committed[n]] == []


def test_surface_families() -> None:
    contact = _load("contact_generate_test", MISSIONS / "contact" / "generate.py")
    mission = _load("mission_generate_test", MISSIONS / "mission" / "generate.py")
    assert contact.SURFACES == mission.SURFACES == {"slick": (0.15, 0.1), "grippy": (0.8, 0.1), "bouncy": (0.4, 0.4)}
    names = [(MISSIONS / "contact" / f"impact_v10_i{th:02d}_{s}.yaml", s) for s in contact.SURFACES for th in (30, 60)]
    names += [(MISSIONS / "mission" / f"s_{s}_{tail}.yaml", s) for s in mission.SURFACES
              for tail in ("w30_v10_i30_L_y00", "w60_v15_i60_R_y45")]
    for path, surface in names:
        scenario, _ = load_scenario(path)
        (wall,) = scenario.world.walls
        assert (wall.friction, wall.restitution) == contact.SURFACES[surface], path.name
        assert surface in scenario.description, path.name
    # the defaults are unchanged: the grid's walls keep friction 0.4, restitution 0.1
    for path in [MISSIONS / "contact" / "impact_v10_i30.yaml", MISSIONS / "mission" / "m_w30_v10_i30_R_y45.yaml"]:
        (wall,) = load_scenario(path)[0].world.walls
        assert (wall.friction, wall.restitution) == (0.4, 0.1)


def test_sweep_params_carry_the_obstacle_surface() -> None:
    sweep = load_suite(MISSIONS / "suites" / "sweep.yaml")
    families = set()
    for sc in sweep.scenarios:
        assert {"friction", "restitution"} <= set(sc.params), sc.name
        scenario, _ = load_scenario(sc.path)
        (obstacle,) = scenario.world.walls + scenario.world.cylinders
        assert (obstacle.friction, obstacle.restitution) == (sc.params["friction"], sc.params["restitution"]), sc.name
        families.add(sc.params["family"])
    assert {"impact_surface", "mission_surface"} <= families
    surf = [sc for sc in sweep.scenarios if "surface" in sc.params]
    assert len(surf) == 12 and {sc.params["surface"] for sc in surf} == {"slick", "grippy", "bouncy"}
