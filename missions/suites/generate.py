"""Generate the sweep suites in this folder (the YAML files are committed; rerun after a change).

    python missions/suites/generate.py            # rewrites missions/suites/*.yaml

The scenario parameters (``params``, the x-axes of the plots) come from the scenario generators'
own parameter tables (missions/contact/generate.py: THESIS, GRID_SPEEDS x GRID_INCIDENCES, SURFACES x
SURFACE_INCIDENCES, the pole; missions/mission/generate.py: SPEEDS, INCIDENCES, SIDES, WALL_YAWS and its
suite loop, SURFACES x SURFACE_CASES),
replayed here with the same naming, and every generated name must exist as a scenario file, every
scenario file of those folders must be covered, and every ``speed_m_s`` must equal the scenario's
final-waypoint speed, so a change in a generator that this script does not follow fails loudly.

Params, where they apply: ``family`` (thesis_contact, impact, impact_surface, pole, thesis_mission,
mission, mission_surface, longwall, freeflight, hover), ``obstacle`` (wall, pole, none), ``speed_m_s`` (commanded approach
speed), ``incidence_deg`` (path direction to the inward wall normal, 0 = perpendicular),
``vehicle_yaw_deg`` (vehicle yaw relative to the path: 0 a face leads, 45 a corner), ``wall_yaw_deg``
(world yaw of the wall's length axis), ``direction`` (full mission: side of the wall's nearer end in
the wall frame, L or R, i.e. which way SLIDE goes), ``goal`` (full mission: oblique, dogleg, or
tie_break = straight behind the wall), ``policy`` (the scenario's contact_policy), ``offset_m``
(pole: lateral offset of the hit from the cage centre), ``near_end_m`` (long walls), ``friction`` and
``restitution`` (sweep suite, every entry: the obstacle's surface, 0.4 / 0.1 except the surface
families), ``surface`` (surface families: slick, grippy, bouncy).

Success criteria (companion/evaluation/sweep.py): the impact cases (contact policy hold: their waypoint lies
beyond the obstacle, the mission cannot complete) are judged ``recovered`` (safe, and level and
still again after the impact), the long walls ``safe``, everything else by report.json's success.

Suites:

- ``smoke``: missions/contact/thesis_perpendicular and missions/hover, seed 1, both controllers
  (4 short runs, a test runs it in well under a minute on 2 cores).
- ``thesis``: the thesis contact cases (missions/contact/thesis_*, seeds 1-5) and the 20-trial
  full-mission protocol (missions/thesis_full_mission.yaml, seeds 1-20, as tests/bench_mission.py's
  ``thesis`` group), both controllers.
- ``sweep``: the full-mission suite (every missions/mission/*.yaml: the 48-case grid over wall yaw,
  approach speed, incidence, both slide directions and vehicle yaw, the thesis variants and the
  long walls, judged ``safe``; the surface variants missions/mission/s_*), the impact grid
  missions/contact/impact_v??_i?? (speed x incidence), the surface family
  missions/contact/impact_v10_i??_{slick,grippy,bouncy} and the off-centre pole; seed 1, both controllers by default (``--controller contact`` for the
  contact controller alone).
- ``vehicles``: missions/vehicles/<vehicle>/ for every vehicle file besides the X8: the contact suite
  (seed 1) and the thesis full mission (seeds 1-10), contact controller (issue 14: no per-vehicle settings).
- ``wind``: missions/wind/ (3 m/s wind, 1.5 m/s gusts): the aggressive free flight toward each compass
  direction (seeds 1-15 each) and the thesis mission in a crosswind either way (seeds 1-10 each), contact controller.
- ``px4_rates``: missions/rates/ (the FC keeps PX4's onboard default rates): the contact suite (seeds 1-3)
  and the aggressive free flight (seeds 1-10), contact controller.
- ``light``: missions/light/ (issue 14's light touches): the X8 in calm air pushed by 1.5-3 N while cruising or
  hovering (seeds 1-3, judged ``detected``) and the calm flights without a push (seeds 1-6, judged ``safe``; any
  contact a false positive), contact controller.
- ``freeflight``: missions/freeflight_aggressive.yaml over seeds 1-12 (about 12.7 minutes of
  flight per controller), both controllers, for the false-positive rate.
"""

from __future__ import annotations

import importlib.util
import itertools
import json
import re
import sys
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
MISSIONS = HERE.parent
ROOT = MISSIONS.parent


def _load(name: str, path: Path) -> Any:
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


contact_gen = _load("contact_generate", MISSIONS / "contact" / "generate.py")
mission_gen = _load("mission_generate", MISSIONS / "mission" / "generate.py")
vehicles_gen = _load("vehicles_generate", MISSIONS / "vehicles" / "generate.py")
wind_gen = _load("wind_generate", MISSIONS / "wind" / "generate.py")
rates_gen = _load("rates_generate", MISSIONS / "rates" / "generate.py")
light_gen = _load("light_generate", MISSIONS / "light" / "generate.py")


def _yaml_scalar(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        raise TypeError(f"params must be numbers or strings, got {v!r}")
    if isinstance(v, (int, float)):
        return repr(v)
    s = str(v)
    return s if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_.-]*", s) and s not in ("yes", "no", "on", "off", "null",
                                                                          "true", "false") else json.dumps(s)


def _flow(d: dict[str, Any]) -> str:
    return "{" + ", ".join(f"{k}: {_yaml_scalar(v)}" for k, v in d.items()) + "}"


def entry(path: Path, params: dict[str, Any], *, seeds: list[int] | None = None, success: str | None = None,
          name: str | None = None) -> dict[str, Any]:
    if success is None and params.get("policy") == "hold":
        success = "recovered"  # the impact cases cannot complete (waypoint beyond the obstacle): recover and hold
    e: dict[str, Any] = {"path": path, "params": params}
    if name:
        e["name"] = name
    if seeds:
        e["seeds"] = seeds
    if success:
        e["success"] = success
    return e


def suite_text(name: str, description: str, seeds: list[int], controller: str, entries: list[dict[str, Any]],
               comment: str = "") -> str:
    lines = ["# Generated by missions/suites/generate.py: do not edit by hand, rerun it."]
    if comment:
        lines += [f"# {c}" if c else "#" for c in comment.splitlines()]
    lines += [f"name: {name}", f"description: {json.dumps(description)}", f"seeds: {json.dumps(seeds)}",
              f"controller: {controller}", "scenarios:"]
    for e in entries:
        rel = Path("..") / e["path"].relative_to(MISSIONS)
        parts = [f"path: {rel.as_posix()}"]
        if "name" in e:
            parts.append(f"name: {e['name']}")
        parts.append(f"params: {_flow(e['params'])}")
        if "seeds" in e:
            parts.append(f"seeds: {json.dumps(e['seeds'])}")
        if "success" in e:
            parts.append(f"success: {e['success']}")
        lines.append("  - {" + ", ".join(parts) + "}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- scenario tables


def contact_thesis() -> list[dict[str, Any]]:
    out = []
    for name, (v, th, yaw, _desc) in contact_gen.THESIS.items():
        out.append(entry(MISSIONS / "contact" / f"{name}.yaml",
                         {"family": "thesis_contact", "obstacle": "wall", "speed_m_s": float(v),
                          "incidence_deg": float(th), "vehicle_yaw_deg": float(yaw), "wall_yaw_deg": float(90 + th),
                          "policy": "hold"}))
    return out


def impact_grid() -> list[dict[str, Any]]:
    out = []
    for v in contact_gen.GRID_SPEEDS:
        for th in contact_gen.GRID_INCIDENCES:
            name = f"impact_v{round(v * 10):02d}_i{th:02d}"
            out.append(entry(MISSIONS / "contact" / f"{name}.yaml",
                             {"family": "impact", "obstacle": "wall", "speed_m_s": float(v),
                              "incidence_deg": float(th), "vehicle_yaw_deg": 0.0, "wall_yaw_deg": float(90 + th),
                              "policy": "hold"}))
    return out


def impact_surfaces() -> list[dict[str, Any]]:
    out = []
    v = contact_gen.SURFACE_SPEED
    for surface, (mu, e) in contact_gen.SURFACES.items():
        for th in contact_gen.SURFACE_INCIDENCES:
            name = f"impact_v{round(v * 10):02d}_i{th:02d}_{surface}"
            out.append(entry(MISSIONS / "contact" / f"{name}.yaml",
                             {"family": "impact_surface", "obstacle": "wall", "speed_m_s": float(v),
                              "incidence_deg": float(th), "vehicle_yaw_deg": 0.0, "wall_yaw_deg": float(90 + th),
                              "policy": "hold", "surface": surface, "friction": float(mu),
                              "restitution": float(e)}))
    return out


def pole() -> list[dict[str, Any]]:
    # contact/generate.py main(): pole_case("pole_offcentre", 1.0, 0.25)
    return [entry(MISSIONS / "contact" / "pole_offcentre.yaml",
                  {"family": "pole", "obstacle": "pole", "speed_m_s": 1.0, "incidence_deg": 0.0,
                   "vehicle_yaw_deg": 0.0, "offset_m": 0.25, "policy": "hold"})]


def _mission_params(family: str, wall_yaw: float, v: float, theta: float, side: str, yaw_rel: float,
                    goal: str, **extra: Any) -> dict[str, Any]:
    return {"family": family, "obstacle": "wall", "speed_m_s": float(v), "incidence_deg": float(theta),
            "vehicle_yaw_deg": float(yaw_rel), "wall_yaw_deg": float(wall_yaw), "direction": side, "goal": goal,
            "policy": "slide", **extra}


def mission_suite() -> list[dict[str, Any]]:
    """Every missions/mission/*.yaml, in mission/generate.py's order (thesis variants, grid, long walls)."""
    g = mission_gen
    d = MISSIONS / "mission"
    out = []
    for wy in g.WALL_YAWS:
        out.append(entry(d / f"thesis_w{wy:02d}.yaml", _mission_params("thesis_mission", wy, 1.0, 0, "L", 0,
                                                                      "tie_break")))
    out.append(entry(d / "thesis_mirror.yaml", _mission_params("thesis_mission", 90, 1.0, 0, "R", 0, "tie_break")))
    out.append(entry(d / "thesis_yaw45.yaml", _mission_params("thesis_mission", 90, 1.0, 0, "L", 45, "tie_break")))
    for j, (v, th) in enumerate(itertools.product(g.SPEEDS, g.INCIDENCES)):
        for si, side in enumerate(g.SIDES):
            for k in range(2):
                wy = g.WALL_YAWS[(j + si + 2 * k) % 4]
                yaw_rel = 45 if (j + k + si) % 2 else 0
                name = f"m_w{wy:02d}_v{round(v * 10):02d}_i{th:02d}_{side}_y{yaw_rel:02d}"
                out.append(entry(d / f"{name}.yaml", _mission_params("mission", wy, v, th, side, yaw_rel,
                                                                    "dogleg" if th == 0 else "oblique")))
    out.append(entry(d / "longwall_w30.yaml", _mission_params("longwall", 30, 1.0, 0, "R", 0, "dogleg",
                                                              near_end_m=40.0), success="safe"))
    out.append(entry(d / "longwall_timeout_w60.yaml", _mission_params("longwall", 60, 1.0, 0, "L", 0, "dogleg",
                                                                      near_end_m=40.0), success="safe"))
    for surface, (mu, e) in g.SURFACES.items():
        for wy, v, th, side, yaw_rel in g.SURFACE_CASES:
            name = f"s_{surface}_w{wy:02d}_v{round(v * 10):02d}_i{th:02d}_{side}_y{yaw_rel:02d}"
            out.append(entry(d / f"{name}.yaml", _mission_params("mission_surface", wy, v, th, side, yaw_rel,
                                                                "dogleg" if th == 0 else "oblique", surface=surface,
                                                                friction=float(mu), restitution=float(e))))
    return out


def with_surface(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The sweep's entries with ``friction`` and ``restitution`` in every params (the default surface, friction
    0.4 and restitution 0.1 of the generators' WALL and the pole, where an entry does not set them); checked
    against the scenario files by _check_surfaces."""
    mu, e = contact_gen.WALL["friction"], contact_gen.WALL["restitution"]
    return [{**x, "params": {**x["params"], "friction": x["params"].get("friction", float(mu)),
                             "restitution": x["params"].get("restitution", float(e))}} for x in entries]


def _check_covered(entries: list[dict[str, Any]], folder: Path, pattern: str) -> None:
    files = {p.resolve() for p in folder.glob(pattern)}
    named = {e["path"].resolve() for e in entries}
    missing = sorted(str(p) for p in named - files)
    extra = sorted(str(p) for p in files - named)
    if missing or extra:
        raise SystemExit(f"suite tables out of step with {folder}: no file for {missing}; not covered: {extra}")


def _check_speeds(entries: list[dict[str, Any]]) -> None:
    import yaml

    for e in entries:
        if "speed_m_s" not in e["params"] or e["params"].get("family") in ("freeflight", "hover"):
            continue  # the approach speed is the final waypoint's (free flight: the segments' top speed)
        wps = yaml.safe_load(e["path"].read_text())["mission"]["waypoints"]
        v = float(wps[-1].get("speed_m_s", 1.0))
        if abs(v - e["params"]["speed_m_s"]) > 1e-9:
            raise SystemExit(f"{e['path']}: final waypoint speed {v} != params.speed_m_s {e['params']['speed_m_s']}")


def _check_surfaces(entries: list[dict[str, Any]]) -> None:
    import yaml

    for e in entries:
        world = yaml.safe_load(e["path"].read_text()).get("world") or {}
        obstacles = (world.get("walls") or []) + (world.get("cylinders") or [])
        if len(obstacles) != 1:
            raise SystemExit(f"{e['path']}: expected one obstacle for params.friction/restitution, "
                             f"found {len(obstacles)}")
        for key in ("friction", "restitution"):
            if abs(float(obstacles[0][key]) - e["params"][key]) > 1e-9:
                raise SystemExit(f"{e['path']}: obstacle {key} {obstacles[0][key]} != params.{key} "
                                 f"{e['params'][key]}")


def vehicles_suite(contact_entries: list[dict[str, Any]], full: dict[str, Any]) -> list[dict[str, Any]]:
    """missions/vehicles/<vehicle>/: the contact suite (seed 1) and the thesis full mission (seeds 1-10) per vehicle."""
    out = []
    for vehicle in vehicles_gen.VEHICLES:
        d = MISSIONS / "vehicles" / vehicle
        for e in contact_entries:
            out.append({**e, "path": d / e["path"].name, "name": f"{vehicle}.{e['path'].stem}",
                        "params": {**e["params"], "vehicle": vehicle}})
        out.append({**full, "path": d / "thesis_full_mission.yaml", "name": f"{vehicle}.thesis_full_mission",
                    "params": {**full["params"], "vehicle": vehicle}, "seeds": list(range(1, 11))})
    return out


def wind_suite() -> list[dict[str, Any]]:
    """missions/wind/: the windy free flights (seeds 1-15 each: about an hour in all) and the thesis mission in
    a crosswind either way (seeds 1-10 each)."""
    d = MISSIONS / "wind"
    wind = {"wind_m_s": wind_gen.WIND_M_S, "gust_std_m_s": wind_gen.GUST_STD_M_S}
    out = [entry(d / f"freeflight_wind_{k}.yaml", {"family": "freeflight_wind", "obstacle": "none", "speed_m_s": 3.0,
                                                   "wind_toward": k, **wind}, seeds=list(range(1, 16)))
           for k in wind_gen.TOWARD]
    out += [entry(d / f"thesis_crosswind_{k}.yaml", {**_mission_params("thesis_crosswind", 90, 1.0, 0, "L", 0,
                                                                       "tie_break"), "wind_toward": k, **wind},
                  seeds=list(range(1, 11))) for k in wind_gen.CROSS]
    return out


def rates_suite(contact_entries: list[dict[str, Any]], ff: dict[str, Any]) -> list[dict[str, Any]]:
    """missions/rates/: the contact suite (seeds 1-3) and the aggressive free flight (seeds 1-10) with the FC
    keeping PX4's onboard default rates (HIGHRES_IMU 50 Hz, LOCAL_POSITION_NED 30 Hz, ESC 10 Hz)."""
    d = MISSIONS / "rates"
    out = [{**e, "path": d / e["path"].name, "params": {**e["params"], "rates": "px4_default"}, "seeds": [1, 2, 3]}
           for e in contact_entries]
    out.append({**ff, "path": d / ff["path"].name, "params": {**ff["params"], "rates": "px4_default"},
                "seeds": list(range(1, 11))})
    return out


def light_suite() -> list[dict[str, Any]]:
    """missions/light/: the X8's light sustained touches (scripted pushes of 1.5-3 N, seeds 1-3) and the calm
    flights without one (seeds 1-6), judged ``detected`` / ``safe``."""
    d = MISSIONS / "light"
    out = []
    for c in light_gen.cases():
        push = c["params"]["obstacle"] == "push"
        out.append(entry(d / f"{c['name']}.yaml", c["params"], seeds=[1, 2, 3] if push else list(range(1, 7)),
                         success="detected" if push else "safe"))
    return out


def main() -> None:
    thesis_c = contact_thesis()
    impacts = impact_grid() + impact_surfaces() + pole()
    missions = mission_suite()
    _check_covered(thesis_c + impacts, MISSIONS / "contact", "*.yaml")
    _check_covered(missions, MISSIONS / "mission", "*.yaml")
    full = entry(MISSIONS / "thesis_full_mission.yaml",
                 _mission_params("thesis_mission", 90, 1.0, 0, "L", 0, "tie_break"))
    ff = entry(MISSIONS / "freeflight_aggressive.yaml",
               {"family": "freeflight", "obstacle": "none", "speed_m_s": 3.0, "max_accel_m_s2": 5.0,
                "max_yaw_rate_deg_s": 90.0, "gust_std_m_s": 1.0})
    rates_entries = rates_suite(thesis_c + impact_grid() + impact_surfaces() + pole(), ff)
    perp = next(e for e in thesis_c if e["path"].stem == "thesis_perpendicular")
    hover = entry(MISSIONS / "hover.yaml", {"family": "hover", "obstacle": "none", "speed_m_s": 0.5})
    sweep_entries = with_surface(missions + impacts)
    vehicle_entries = vehicles_suite(thesis_c + impacts, full)
    wind_entries = wind_suite()
    _check_covered(wind_entries, MISSIONS / "wind", "*.yaml")
    light_entries = light_suite()
    _check_covered(light_entries, MISSIONS / "light", "*.yaml")
    for vehicle in vehicles_gen.VEHICLES:
        _check_covered([e for e in vehicle_entries if e["params"]["vehicle"] == vehicle], MISSIONS / "vehicles" / vehicle,
                       "*.yaml")
    thesis_c5 = [{**e, "seeds": [1, 2, 3, 4, 5]} for e in thesis_c]
    suites = {
        "smoke": suite_text(
            "smoke", "Smoke test: one perpendicular 1.5 m/s impact (hold) and the hover step, seed 1, both "
                     "controllers.", [1], "both", [perp, hover]),
        "thesis": suite_text(
            "thesis", "Thesis cases: the four contact cases (perpendicular, yawed 45 deg, oblique 45 deg, graze) over "
                      "seeds 1-5 and the full-mission protocol (missions/thesis_full_mission.yaml, 20 trials, seeds "
                      "1-20), contact vs baseline on the same seeds.",
            list(range(1, 21)), "both", thesis_c5 + [full]),
        "sweep": suite_text(
            "sweep", "Parameter sweep: the full-mission suite (wall yaw 0/30/60/90, approach speed 0.5-2.0 m/s, "
                     "incidence 0/30/60 deg, both slide directions, vehicle yaw 0/45, thesis variants, long walls "
                     "judged safe, surface variants) and the impact grid (0.5-2.0 m/s x 0-80 deg) with the surface "
                     "family (slick / grippy / bouncy walls) and the off-centre pole; params friction and "
                     "restitution on every entry.",
            [1], "both", sweep_entries),
        "vehicles": suite_text(
            "vehicles", "Every vehicle file besides the X8 (quad X, octo X, PX4 SIH quad, small quad), the same "
                        "companion settings: the contact suite (thesis contact cases, impact grid, surface family, "
                        "off-centre pole; seed 1) and the thesis full mission (seeds 1-10) per vehicle "
                        "(missions/vehicles/generate.py).",
            [1], "contact", vehicle_entries),
        "wind": suite_text(
            "wind", "Wind (issue 14): the aggressive free flight in a 3 m/s wind with 1.5 m/s gusts toward each of "
                    "north, east, south and west (seeds 1-15 each, about an hour: false positives), and the thesis "
                    "full mission in that wind across the path either way (seeds 1-10 each).",
            [1], "contact", wind_entries),
        "px4_rates": suite_text(
            "px4_rates", "PX4's default onboard rates (issue 14): the FC ignores the rate requests and sends "
                         "HIGHRES_IMU at 50 Hz, LOCAL_POSITION_NED at 30 Hz, ESC telemetry at 10 Hz: the contact suite "
                         "(seeds 1-3) and the aggressive free flight (seeds 1-10).",
            [1], "contact", rates_entries),
        "light": suite_text(
            "light", "Light touches (issue 14): the X8 in calm air pushed by 1.5, 2 and 3 N (rising over 0.1 or 0.3 s, "
                     "held ~3.5 s) while cruising or hovering, after 100-140 s of flight (the noise floor learned in "
                     "flight), seeds 1-3, and the 3 N push in a 1 m/s breeze; the same calm flight, its path in a 3 m/s "
                     "gusty wind and the aggressive free flight without wind, no push, seeds 1-6 (false positives).",
            [1], "contact", light_entries),
        "freeflight": suite_text(
            "freeflight", "Aggressive free flight (5 m/s^2, 90 deg/s yaw, 3 m/s, gusty wind) over 12 seeds: "
                          "false positives per flight hour.", list(range(1, 13)), "both", [ff]),
    }
    _check_speeds(thesis_c + impacts + missions + [full, ff, hover] + vehicle_entries)
    _check_covered(rates_entries, MISSIONS / "rates", "*.yaml")
    _check_surfaces(sweep_entries)
    for name, text in suites.items():
        (HERE / f"{name}.yaml").write_text(text)
    sys.path.insert(0, str(ROOT))
    from companion.evaluation.sweep import load_suite

    for name in suites:
        ls = load_suite(HERE / f"{name}.yaml")
        print(f"{name}.yaml: {len(ls.scenarios)} scenarios, "
              f"{sum(len(s.seeds) for s in ls.scenarios)} (scenario, seed) pairs, controller {ls.suite.controller}")


if __name__ == "__main__":
    main()
