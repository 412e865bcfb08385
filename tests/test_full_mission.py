"""Thesis full mission (issue 4): a straight path north blocked by a finite wall.

impact -> STABILIZE -> RETREAT -> APPROACH -> SLIDE (online wall map) -> wall passed -> RESUME ->
NOMINAL to the final waypoint. Every figure comes from report.json (ground truth against the
companion's logged decisions). About 10 s of wall time.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

from companion.config import CompanionConfig, load_scenario
from companion.evaluation.sim import SimOptions, run_sim

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "missions" / "thesis_full_mission.yaml"

pytestmark = pytest.mark.slow

EXPECTED_PHASES = ["NOMINAL", "STABILIZE", "RETREAT", "APPROACH", "SLIDE", "RESUME", "NOMINAL"]


def test_full_mission_slides_around_the_wall_and_completes(tmp_path: Path) -> None:
    scenario, vehicle = load_scenario(SCENARIO)
    out = tmp_path / "full"
    r = asyncio.run(run_sim(SimOptions(SCENARIO, out, seed=1, quiet=True), scenario, vehicle, CompanionConfig()))
    assert r["success"], (r["companion_end_reason"], r["final_position_error_m"], r["phases"])
    assert r["max_tilt_deg"] <= 45.0 and not r["floor_contact_after_takeoff"]
    assert r["resumed"] is True
    assert [p["name"] for p in r["phases"]] == EXPECTED_PHASES
    est = [w for w in r["wall_estimates"] if w["yaw_error_deg"] is not None]
    assert est, r["wall_estimates"]
    assert est[-1]["yaw_error_deg"] < 5.0
    assert abs(est[-1]["offset_error_m"]) < 0.1
    assert r["max_cross_track_after_resume_m"] is not None
    m = json.loads((out / "map.json").read_text())
    assert m["wall"]["valid"] and m["wall"]["reason"] == "passed"


def test_abort_policy_stabilizes_then_requests_hold(tmp_path: Path) -> None:
    """contact_policy abort: STABILIZE, then an ``abort`` event (FC hold mode requested) and HOLD."""
    path = ROOT / "missions" / "contact" / "thesis_perpendicular.yaml"
    scenario, vehicle = load_scenario(path)
    scenario = scenario.model_copy(update={"mission": scenario.mission.model_copy(update={"contact_policy": "abort"})})
    out = tmp_path / "abort"
    r = asyncio.run(run_sim(SimOptions(path, out, quiet=True), scenario, vehicle, CompanionConfig()))
    assert [p["name"] for p in r["phases"]] == ["NOMINAL", "STABILIZE", "HOLD"]
    assert r["resumed"] is False and r["wall_estimates"] == []
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines() if line.strip()]
    assert any(ev["kind"] == "abort" for ev in events)
    assert any(ev["kind"] == "handback" for ev in events)
    shim = [json.loads(line) for line in (out / "shim_events.jsonl").read_text().splitlines() if line.strip()]
    modes = [e["mode"] for e in shim if e["event"] == "fc_mode"]
    assert "OFFBOARD" in modes and modes[-1] == "AUTO.LOITER"  # the FC holds the vehicle
