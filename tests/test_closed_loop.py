"""Scenario tests: missions from missions/ flown closed loop over MAVLink against the shim, in lockstep.

Every figure asserted here comes from the shim's ground truth (report.json), not from the
companion's own state.
"""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest

from companion.config import CompanionConfig, load_scenario
from companion.evaluation.sim import SimOptions, run_sim
from sitl_shim.physics.groundtruth import read_groundtruth

ROOT = Path(__file__).resolve().parents[1]

# Stated bounds for free flight of the first (contact-unaware) version, in calm air with the
# default IMU noise: the Lee controller with the default gains tracks a trapezoidal reference.
TRACKING_BOUND_M = 0.35
FINAL_ERROR_BOUND_M = 0.15
HOVER_ERROR_BOUND_M = 0.10

pytestmark = pytest.mark.slow


def fly(scenario_file: str, out: Path, seed: int | None = None) -> dict:
    path = ROOT / "missions" / scenario_file
    scenario, vehicle = load_scenario(path)
    opts = SimOptions(path, out, seed=seed, quiet=True)
    return asyncio.run(run_sim(opts, scenario, vehicle, CompanionConfig()))


def test_free_flight_mission_tracks_within_bound(tmp_path: Path) -> None:
    r = fly("demo.yaml", tmp_path / "demo")
    assert r["mission_completed"], r["companion_end_reason"]
    assert r["success"]
    assert r["max_tracking_error_m"] < TRACKING_BOUND_M
    assert r["final_position_error_m"] < FINAL_ERROR_BOUND_M
    assert r["hover_position_error_m"] < HOVER_ERROR_BOUND_M
    assert r["max_tilt_deg"] < 30.0
    assert r["contacts"] == []  # the far wall is never reached
    assert r["floor_contact_after_takeoff"] is False
    # the report keys fixed for later work and outside tools
    for key in ("success", "mission_completed", "sim_time_s", "wall_time_s", "realtime_factor",
                "final_position_error_m", "max_tracking_error_m", "contacts", "companion_tick_us",
                "detection_time_s", "detection_latency_ms", "false_positives", "force_rmse_n", "torque_rmse_nm",
                "peak_tilt_deg_after_contact", "recovery_time_s", "wall_estimates", "phases", "resumed",
                "max_cross_track_after_resume_m"):
        assert key in r
    assert set(r["companion_tick_us"]) == {"median", "p99", "max"}
    # the run directory keeps the MAVLink traffic and the logs
    for name in ("mavlink.tlog", "events.jsonl", "ticks.csv", "groundtruth.f64", "groundtruth.json", "report.json"):
        assert (tmp_path / "demo" / name).stat().st_size > 0, name


def test_lockstep_same_seed_same_run(tmp_path: Path) -> None:
    a = fly("hover.yaml", tmp_path / "a", seed=11)
    b = fly("hover.yaml", tmp_path / "b", seed=11)
    c = fly("hover.yaml", tmp_path / "c", seed=12)
    assert a["mission_completed"] and b["mission_completed"]
    skip = {"wall_time_s", "realtime_factor", "companion_tick_us"}
    assert {k: v for k, v in a.items() if k not in skip} == {k: v for k, v in b.items() if k not in skip}
    assert {k: v for k, v in a.items() if k not in skip | {"seed"}} != {k: v for k, v in c.items() if k not in skip | {"seed"}}
    gt_a, gt_b = read_groundtruth(tmp_path / "a"), read_groundtruth(tmp_path / "b")
    # the run is up to the companion's last tick (the shim may step once more before its stop
    # signal lands: a race outside the run, which the report excludes too)
    t_end = json.loads((tmp_path / "a" / "result.json").read_text())["fc_time_s"]
    assert t_end == json.loads((tmp_path / "b" / "result.json").read_text())["fc_time_s"]
    da, db = (g.data[g["t_s"] <= t_end + 1e-9] for g in (gt_a, gt_b))
    assert da.shape == db.shape and len(da) > 1000
    assert np.array_equal(da, db, equal_nan=True)
    # and the seed matters: another seed gives another (noise) trajectory
    gt_c = read_groundtruth(tmp_path / "c")
    n = min(len(gt_a), len(gt_c))
    assert not np.array_equal(gt_a.data[:n], gt_c.data[:n], equal_nan=True)
    assert a["hover_position_error_m"] < HOVER_ERROR_BOUND_M


def test_quadrotor_vehicle_flies_the_same_stack(tmp_path: Path) -> None:
    r = fly("quad_square.yaml", tmp_path / "quad")
    assert r["success"], r["companion_end_reason"]
    assert r["max_tracking_error_m"] < TRACKING_BOUND_M


def test_ctrl_c_stops_everything_and_keeps_the_run(tmp_path: Path) -> None:
    """Ctrl-C mid-flight: exit 130 at once, the shim stopped, logs flushed, report written."""
    import json
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "int"
    proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "sim", str(ROOT / "missions/freeflight_aggressive.yaml"),
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    events_path = out / "events.jsonl"
    while time.time() < deadline and not (events_path.exists() and '"phase":"MISSION"' in events_path.read_text()):
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=30)
    assert proc.returncode == 130, stdout
    report = json.loads((out / "report.json").read_text())
    assert report["companion_end_reason"] == "interrupted" and report["sim_time_s"] > 1.0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert events[-1]["kind"] == "run_end"
    shim_events = [json.loads(line) for line in (out / "shim_events.jsonl").read_text().splitlines()]
    assert shim_events[-1]["event"] == "shim_exit"  # the shim flushed its ground truth and exited
    modes = [e["mode"] for e in shim_events if e["event"] == "fc_mode"]
    assert "OFFBOARD" in modes and modes[-1] == "AUTO.LOITER"  # handed back to the FC's hold mode
    assert any(e["kind"] == "handover" for e in events)
    assert (out / "groundtruth.f64").stat().st_size > 0
