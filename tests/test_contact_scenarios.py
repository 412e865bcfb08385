"""Closed-loop contact scenarios (missions/contact/): detection channel, no false alarms, stabilization.

Every figure asserted here comes from report.json, i.e. from the shim's ground truth against the
companion's logged decisions (companion.evaluation.report.contact_metrics). Each run takes 1.5-8 s of wall time.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
import yaml

from companion.config import CompanionConfig, load_scenario
from companion.evaluation.sim import SimOptions, run_sim

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"

MAX_LATENCY_MS = 100.0  # generous bound: the point here is the channel, not the speed
MOMENT_DOMINANCE = 2.0  # graze: moment statistic at least this multiple of the force statistic at detection
STABILIZE_MAX_TILT_DEG = 30.0

pytestmark = pytest.mark.slow


def fly(scenario_file: str, out: Path, seed: int | None = None, controller: str = "contact") -> dict:
    path = MISSIONS / scenario_file
    scenario, vehicle = load_scenario(path)
    opts = SimOptions(path, out, controller=controller, seed=seed, quiet=True)
    return asyncio.run(run_sim(opts, scenario, vehicle, CompanionConfig()))


def first_detection(r: dict) -> dict:
    assert r["detections"], f"no true contact episode above 1 N: contacts {r['contacts']}"
    d = r["detections"][0]
    assert d["t_detect_s"] is not None, f"impact at {d['t_true_s']} s not detected; onsets {r['detection_onsets']}"
    return d


@pytest.mark.parametrize("scenario, channels", [
    ("contact/thesis_perpendicular.yaml", {"force", "both"}),
    ("contact/thesis_perpendicular_yaw45.yaml", {"force", "both"}),
    ("contact/thesis_oblique.yaml", {"force", "both"}),
    ("contact/thesis_graze.yaml", {"moment", "both"}),
    ("contact/pole_offcentre.yaml", {"force", "moment", "both"}),
])
def test_thesis_case_detected_by_its_channel(tmp_path: Path, scenario: str, channels: set[str]) -> None:
    r = fly(scenario, tmp_path / "run")
    d = first_detection(r)
    assert d["obstacle"] != "floor"
    assert d["channel"] in channels, d
    assert 0.0 <= d["latency_ms"] < MAX_LATENCY_MS, d
    assert r["false_positives"] == 0, r["detection_onsets"]
    if "graze" in scenario:
        assert d["stat_m"] is not None and d["stat_f"] is not None, "ticks.csv lacks det_stat_f/det_stat_m"
        assert d["stat_m"] >= MOMENT_DOMINANCE * d["stat_f"], d


def test_no_detection_in_aggressive_free_flight(tmp_path: Path) -> None:
    r = fly("freeflight_aggressive.yaml", tmp_path / "ff", seed=1)
    assert r["contacts"] == []  # nothing was touched: any detection is false
    assert r["false_positives"] == 0, r["detection_onsets"]
    assert r["detection_time_s"] is None
    assert r["sim_time_s"] > 60.0


def test_stabilization_survives_2m_s_perpendicular_impact(tmp_path: Path) -> None:
    r = fly("contact/impact_v20_i00.yaml", tmp_path / "run", controller="contact")
    first_detection(r)
    assert r["max_tilt_deg"] < STABILIZE_MAX_TILT_DEG
    assert r["peak_tilt_deg_after_contact"] < STABILIZE_MAX_TILT_DEG
    assert r["floor_contact_after_takeoff"] is False
    assert r["airborne_at_end"] is True
    assert r["recovery_time_s"] is not None
    assert any(m["mode"] == "STABILIZE" for m in r["mode_changes"]), r["mode_changes"]


def test_accelerometer_clipping_is_reported_not_hidden(tmp_path: Path) -> None:
    """With a +-16 g accelerometer the 1.5 m/s impact clips it: the FC's VIBRATION count rises, the
    companion logs `accel_clipping` and flags the impact normal, the report says so, and the impact is
    still detected and survived. Without the range nothing is flagged."""
    src = MISSIONS / "contact" / "thesis_perpendicular.yaml"
    results = {}
    for name, rng in (("clip", 156.9), ("free", None)):
        data = yaml.safe_load(src.read_text())  # the shim reads the file: write the variant
        data["vehicle"] = str((src.parent / data["vehicle"]).resolve())
        if rng is not None:
            data.setdefault("sim", {}).setdefault("sensors", {}).setdefault("imu", {})["accel_range_m_s2"] = rng
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False))
        scenario, vehicle = load_scenario(path)
        out = tmp_path / name
        r = asyncio.run(run_sim(SimOptions(path, out, controller="contact", quiet=True), scenario, vehicle,
                                CompanionConfig()))
        events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
        results[name] = (r, events)
    r, events = results["clip"]
    first_detection(r)
    assert r["accel_clipped"] is True
    assert any(e["kind"] == "accel_clipping" and e["delta"] > 0 for e in events)
    assert r["recovery_time_s"] is not None
    r, events = results["free"]
    first_detection(r)
    assert r["accel_clipped"] is False
    assert not any(e["kind"] == "accel_clipping" for e in events)


def test_hold_times_out_into_a_handback(tmp_path: Path) -> None:
    """A safe hover (HOLD) cannot finish the mission: after pipeline.hold_timeout_s the companion stops
    commanding and hands the vehicle to the FC's hold mode, instead of hovering in OFFBOARD forever."""
    path = MISSIONS / "contact/thesis_perpendicular.yaml"
    scenario, vehicle = load_scenario(path)
    cfg = CompanionConfig.model_validate({"pipeline": {"hold_timeout_s": 2.0}})
    out = tmp_path / "run"
    asyncio.run(run_sim(SimOptions(path, out, seed=1, quiet=True), scenario, vehicle, cfg))
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    hold = next(e["t_fc_s"] for e in events if e["kind"] == "mode" and e["mode"] == "HOLD")
    back = next(e for e in events if e["kind"] == "handback")
    assert 2.0 <= back["t_fc_s"] - hold <= 2.1, (hold, back)
    assert any(e["kind"] == "phase" and e["phase"] == "FAILSAFE" and e["t_fc_s"] == back["t_fc_s"] for e in events)
    loiter = [e for e in events if e["kind"] == "command" and e["t_fc_s"] >= back["t_fc_s"]]
    assert loiter and loiter[0]["command"] == 176, "AUTO.LOITER must be requested (MAV_CMD_DO_SET_MODE)"
