"""report.json from the simulator's ground truth (never from the companion's beliefs).

The companion's run log supplies only what the companion *intended* (its reference path,
its phase, its tick timings); every error is computed against the ground-truth state and
contact forces logged by the shim at physics rate. This module is part of the simulation
harness (``companion sim``); the flight code never imports it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from .config import Scenario, Vehicle

CONTACT_MERGE_GAP_S = 0.02
TILT_LIMIT_DEG = 45.0
LIFTOFF_HEIGHT_M = 0.05

# keys that later capabilities fill; null until then
LATER_KEYS = ("detection_time_s", "detection_latency_ms", "false_positives", "force_rmse_n", "torque_rmse_nm",
              "peak_tilt_deg_after_contact", "recovery_time_s", "wall_estimates", "phases", "resumed",
              "max_cross_track_after_resume_m")


def contact_windows(t: np.ndarray, active: np.ndarray, force: np.ndarray) -> list[tuple[float, float, float]]:
    """(t_start, t_end, peak |force|) for runs of ``active``, merging gaps shorter than 20 ms."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return []
    out: list[list[float]] = []
    start = prev = idx[0]
    for i in idx[1:]:
        if t[i] - t[prev] > CONTACT_MERGE_GAP_S:
            out.append([start, prev])
            start = i
        prev = i
    out.append([start, prev])
    return [(float(t[a]), float(t[b]), float(force[a:b + 1].max())) for a, b in out]


def tilt_deg(q: np.ndarray) -> np.ndarray:
    """Tilt of body z from world z for rows of (w, x, y, z)."""
    c = 1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2)
    return np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))


def read_ticks(path: Path) -> dict[str, np.ndarray]:
    """ticks.csv as columns; the ``phase`` column stays a string array."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        return {}
    header, body = rows[0], rows[1:]
    cols: dict[str, np.ndarray] = {}
    rows_ok = [r for r in body if len(r) == len(header)]
    for j, name in enumerate(header):
        vals = [r[j] for r in rows_ok]
        try:
            cols[name] = np.array([v if v != "" else "nan" for v in vals], dtype=float)  # empty: not computed
        except ValueError:
            cols[name] = np.array(vals, dtype=object)
    return cols


def build_report(run_dir: Path, scenario: Scenario, vehicle: Vehicle, *, controller: str, seed: int, wall_time_s: float,
                 companion: dict[str, Any]) -> dict[str, Any]:
    from sitl_shim.groundtruth import read_groundtruth  # harness-only dependency

    gt = read_groundtruth(run_dir)
    t = gt["t_s"]
    p = gt.cols("p_n", "p_e", "p_d")
    q = gt.cols("q_w", "q_x", "q_y", "q_z")
    sim_time = float(t[-1]) if len(t) else 0.0
    final_wp = np.array(scenario.mission.waypoints[-1].position_m)
    final_err = float(np.linalg.norm(p[-1] - final_wp)) if len(t) else math.nan

    # airborne from the first lift-off: cage bottom more than LIFTOFF_HEIGHT_M above the floor
    cage = vehicle.cage
    height = -(p[:, 2] + cage.center_m[2] + cage.size_m[2] / 2.0)
    lifted = np.flatnonzero(height > LIFTOFF_HEIGHT_M)
    t_liftoff = float(t[lifted[0]]) if lifted.size else math.inf

    contacts = []
    floor_after_takeoff = False
    for ob in gt.obstacles:
        name = ob["name"]
        active = gt[f"{name}.in_contact"] > 0.5
        fmag = np.linalg.norm(gt.cols(f"{name}.f_n", f"{name}.f_e", f"{name}.f_d"), axis=1)
        for t0, t1, peak in contact_windows(t, active, fmag):
            if name == "floor" and t0 < t_liftoff:
                continue  # resting on the ground before take-off
            if name == "floor":
                floor_after_takeoff = True
            contacts.append({"obstacle": name, "t_start_s": round(t0, 4), "t_end_s": round(t1, 4),
                             "peak_force_n": round(peak, 2)})
    contacts.sort(key=lambda c: c["t_start_s"])

    tilt = tilt_deg(q) if len(t) else np.array([0.0])
    airborne = t >= t_liftoff
    max_tilt = float(tilt[airborne].max()) if airborne.any() else 0.0

    # tracking error: true position against the companion's reference (its plan) in MISSION/DONE
    max_track = rms_track = hover_err = math.nan
    ticks_path = run_dir / "ticks.csv"
    if ticks_path.exists() and len(t):
        ticks = read_ticks(ticks_path)
        if ticks and "t_fc_s" in ticks and len(ticks["t_fc_s"]):
            tt = ticks["t_fc_s"]
            phase = ticks.get("phase", np.array([""] * len(tt), dtype=object))
            mission = np.array([str(ph) in ("MISSION", "DONE") for ph in phase])
            if mission.any():
                ref = np.stack([ticks["ref_n"], ticks["ref_e"], ticks["ref_d"]], axis=1)[mission]
                k = np.clip(np.searchsorted(t, tt[mission]), 0, len(t) - 1)
                err = np.linalg.norm(p[k] - ref, axis=1)
                max_track = float(err.max())
                rms_track = float(np.sqrt(np.mean(err ** 2)))
            done = np.array([str(ph) == "DONE" for ph in phase])
            if done.any():
                k = np.clip(np.searchsorted(t, tt[done]), 0, len(t) - 1)
                hover_err = float(np.mean(np.linalg.norm(p[k] - final_wp, axis=1)))

    mission_completed = bool(companion.get("mission_completed")) and final_err <= scenario.mission.acceptance_radius_m
    success = mission_completed and max_tilt <= TILT_LIMIT_DEG and not floor_after_takeoff
    tick = companion.get("tick_us") or {}
    report: dict[str, Any] = {
        "scenario": scenario.name,
        "controller": controller,
        "seed": seed,
        "success": success,
        "mission_completed": mission_completed,
        "sim_time_s": round(sim_time, 4),
        "wall_time_s": round(wall_time_s, 3),
        "realtime_factor": round(sim_time / wall_time_s, 2) if wall_time_s > 0 else None,
        "final_position_error_m": _r(final_err),
        "max_tracking_error_m": _r(max_track),
        "rms_tracking_error_m": _r(rms_track),
        "hover_position_error_m": _r(hover_err),
        "max_tilt_deg": _r(max_tilt, 2),
        "floor_contact_after_takeoff": floor_after_takeoff,
        "contacts": contacts,
        "companion_tick_us": {k: _r(tick.get(k), 1) for k in ("median", "p99", "max")},
        "companion_end_reason": companion.get("reason"),
        "companion_final_phase": companion.get("final_phase"),
    }
    for key in LATER_KEYS:
        report[key] = None
    return report


def _r(x: Any, nd: int = 4) -> Any:
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None
