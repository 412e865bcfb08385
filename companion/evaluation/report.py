"""report.json from the simulator's ground truth (never from the companion's beliefs).

The companion's run log supplies only what the companion *intended* (its reference path,
its phase, its tick timings); every error is computed against the ground-truth state and
contact forces logged by the shim at physics rate. This module is part of the simulation
harness (``companion sim``); the flight code never imports it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.config import Scenario, Vehicle
from companion.evaluation.report_base import (  # noqa: F401 (re-exported: the report's readers, used by plot and tests)
    CONTACT_MERGE_GAP_S,
    LIFTOFF_HEIGHT_M,
    _angle_deg,
    _events_until,
    _r,
    _ticks_until,
    _vec3,
    contact_windows,
    mission_end_fc_s,
    read_events,
    read_ticks,
    tilt_deg,
    true_normal_ned,
    window_indices,
)
from companion.evaluation.report_contact import _quasi_static, _window_mean, contact_metrics  # noqa: F401
from companion.io.runlog import TICK_VECTORS

TILT_LIMIT_DEG = 45.0

# keys that later capabilities fill; null until then
LATER_KEYS = ("detection_time_s", "detection_latency_ms", "false_positives", "force_rmse_n", "torque_rmse_nm",
              "peak_tilt_deg_after_contact", "recovery_time_s", "wall_estimates", "phases", "resumed",
              "max_cross_track_after_resume_m")


def build_report(run_dir: Path, scenario: Scenario, vehicle: Vehicle, *, controller: str, seed: int, wall_time_s: float,
                 companion: dict[str, Any]) -> dict[str, Any]:
    from sitl_shim.physics.groundtruth import read_groundtruth  # harness-only dependency

    gt = read_groundtruth(run_dir)
    t_end = mission_end_fc_s(read_events(run_dir / "events.jsonl"), companion)
    _trim_to(gt, t_end)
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

    contacts, floor_after_takeoff = _true_contacts(gt, t, t_liftoff)

    tilt = tilt_deg(q) if len(t) else np.array([0.0])
    airborne = t >= t_liftoff
    max_tilt = float(tilt[airborne].max()) if airborne.any() else 0.0

    max_track, rms_track, hover_err = _tracking_errors(run_dir, t, p, t_end, final_wp)

    mission_completed = bool(companion.get("mission_completed")) and final_err <= scenario.mission.acceptance_radius_m
    # success (issue 4): the companion completed the mission before the time limit (its sequencer
    # saw the vehicle within the acceptance radius, 0.3 m by default, of the final waypoint) and the
    # true final position is within that radius, tilt never above 45 deg, no floor contact after take-off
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
    report.update(contact_metrics(run_dir, gt, t_liftoff, height, tilt if len(t) else np.zeros(0), t_end=t_end))
    report.update(mission_phase_metrics(run_dir, gt, scenario, sim_time, t_stop=t_end))
    report.update(thrust_source_metrics(run_dir, t_end=t_end))
    return report


def _trim_to(gt: Any, t_end: float | None) -> None:
    """Drop the ground truth after ``t_end`` (None: keep it all)."""
    if t_end is not None and len(gt):
        # every metric ends at the FC time of the event that ended the mission: what the shim and the
        # companion did after it (the stop signal's race, the hand-over, waiting on the wall clock)
        # differs between same-seed runs
        keep = gt["t_s"] <= t_end + 1e-9
        if keep.any():
            gt.data = gt.data[keep]


def _true_contacts(gt: Any, t: np.ndarray, t_liftoff: float) -> tuple[list[dict[str, Any]], bool]:
    """The true contact episodes (floor contacts before the lift-off left out), in time order, and
    whether the floor was touched after the lift-off."""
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
    return contacts, floor_after_takeoff


def _tracking_errors(run_dir: Path, t: np.ndarray, p: np.ndarray, t_end: float | None,
                     final_wp: np.ndarray) -> tuple[float, float, float]:
    """(max, rms) tracking error: true position against the companion's reference (its plan) in
    MISSION/DONE; the mean hover error in DONE (NaN where not computed)."""
    max_track = rms_track = hover_err = math.nan
    ticks_path = run_dir / "ticks.csv"
    if not (ticks_path.exists() and len(t)):
        return max_track, rms_track, hover_err
    ticks = _ticks_until(read_ticks(ticks_path), t_end)
    if not (ticks and "t_fc_s" in ticks and len(ticks["t_fc_s"])):
        return max_track, rms_track, hover_err
    tt = ticks["t_fc_s"]
    phase = ticks.get("phase", np.array([""] * len(tt), dtype=object))
    mode = ticks.get("mode", np.array([""] * len(tt), dtype=object))
    # tracking is judged where the tracking controller follows the mission (not in the
    # contact modes, which fly their own references)
    mission = np.array([str(ph) in ("MISSION", "DONE") and str(md) in ("", "NOMINAL", "nan")
                        for ph, md in zip(phase, mode)])
    if mission.any():
        ref = np.stack([ticks[c] for c in TICK_VECTORS["ref_p"]], axis=1)[mission]
        # the reference is in the FC's local frame, whose z on the ground is the simulated
        # EKF's offset (sim.estimator): the plan is heights above the ground at home, so it
        # is put back on the world's floor with the frame's ground z the mission started from
        # (the FC's drift after that stays in the error: the vehicle really is off)
        ref[:, 2] -= _mission_ground_z(run_dir)
        k = np.clip(np.searchsorted(t, tt[mission]), 0, len(t) - 1)
        err = np.linalg.norm(p[k] - ref, axis=1)
        max_track = float(err.max())
        rms_track = float(np.sqrt(np.mean(err ** 2)))
    done = np.array([str(ph) == "DONE" for ph in phase])
    if done.any():
        k = np.clip(np.searchsorted(t, tt[done]), 0, len(t) - 1)
        hover_err = float(np.mean(np.linalg.norm(p[k] - final_wp, axis=1)))
    return max_track, rms_track, hover_err


def thrust_source_metrics(run_dir: Path, *, t_end: float | None = None) -> dict[str, Any]:
    """Where the force channel's thrust came from (companion.modes.manager's ``calibration``,
    ``thrust_source`` and ``hover_thrust`` events).

    - ``thrust_source``: "esc" | "command" at the end of the hover calibration (None: no calibration);
    - ``calibration_source``: the source the calibration's offsets and noise are from, and
      ``calibration_ok`` (False: the detector fell back to fixed thresholds);
    - ``esc_state``: the ESC stream as judged from what arrived ("full" | "slow" | "absent") and its
      measured rate ``esc_rate_hz``, at the calibration;
    - ``hover_thrust_norm``: the normalized command that balances the weight, estimated at the
      calibration, and ``hover_thrust_norm_end`` the last estimate (refined in free flight);
    - ``thrust_source_changes``: thrust-source switches after the calibration;
    - ``threshold_force`` / ``moment_detection``: the detector's force threshold (its statistic's
      units) and whether the moment channel detects.
    """
    events = _events_until(read_events(run_dir / "events.jsonl"), t_end)
    cal = [ev for ev in events if ev.get("kind") == "calibration"]
    out: dict[str, Any] = {k: None for k in ("thrust_source", "calibration_source", "calibration_ok", "esc_state",
                                             "esc_rate_hz", "hover_thrust_norm", "hover_thrust_norm_end",
                                             "thrust_source_changes", "threshold_force", "moment_detection")}
    if not cal:
        return out
    c = cal[0]
    t_cal = float(c["t_fc_s"])
    out.update(thrust_source=c.get("thrust_source"), calibration_source=c.get("calibration_source"),
               calibration_ok=c.get("ok"), esc_state=c.get("esc_state"), esc_rate_hz=c.get("esc_rate_hz"),
               hover_thrust_norm=_r(c.get("hover_thrust_norm")), threshold_force=_r(c.get("threshold_force")),
               moment_detection=c.get("moment_detection"))
    hov = [ev for ev in events if ev.get("kind") == "hover_thrust" and float(ev["t_fc_s"]) >= t_cal]
    out["hover_thrust_norm_end"] = _r((hov[-1] if hov else c).get("hover_thrust_norm"))
    out["thrust_source_changes"] = sum(1 for ev in events if ev.get("kind") == "thrust_source"
                                       and float(ev["t_fc_s"]) > t_cal)
    return out


# --------------------------------------------------------------------------- full-mission metrics


def _mission_ground_z(run_dir: Path) -> float:
    """``ground_z_ned_m`` of the first ``mission_start`` event (0 when absent)."""
    path = run_dir / "events.jsonl"
    if not path.exists():
        return 0.0
    with open(path) as f:
        for line in f:
            if '"mission_start"' in line:
                try:
                    return float(json.loads(line).get("ground_z_ned_m") or 0.0)
                except (ValueError, TypeError):
                    return 0.0
    return 0.0


def mission_phase_metrics(run_dir: Path, gt: Any, scenario: Scenario, t_end: float, *,
                          t_stop: float | None = None) -> dict[str, Any]:
    """Phases, resumption, wall estimates and cross-track after the resumption (issue 4).

    - ``phases``: the contact mode manager's phases in order, ``{name, t_start_s, t_end_s}``: NOMINAL
      from the ``mission_start`` event (or the first mode event) and then one entry per ``mode``
      event, each ending where the next begins (the last at the end of the run).
    - ``resumed``: a RESUME -> NOMINAL transition happened.
    - ``wall_estimates``: per ``wall_map`` event with a valid line, the estimated wall yaw (the line
      tangent's direction, deg) and offset (``n·x = d``, n from the wall into the vehicle side), and
      their errors against the true face of the nearest ground-truth wall on the vehicle's side
      (``true_yaw_deg``; ``yaw_error_deg`` the line angle error modulo 180 deg; ``offset_error_m``
      the signed distance of the estimate's mid point from the true face along the true normal:
      positive on the vehicle's side).
    - ``max_cross_track_after_resume_m``: max distance of the true position from the mission path
      polyline (mission start point through the waypoints) after the first RESUME -> NOMINAL.
    """
    out: dict[str, Any] = {}
    events = _events_until(read_events(run_dir / "events.jsonl"), t_stop)
    if not events:
        return out
    modes = [ev for ev in events if ev.get("kind") == "mode"]
    start = [ev for ev in events if ev.get("kind") == "mission_start"]
    out["phases"] = _phases(modes, start, t_end)
    resume_t = [float(ev["t_fc_s"]) for ev in modes if ev.get("prev") == "RESUME" and ev.get("mode") == "NOMINAL"]
    out["resumed"] = bool(resume_t)

    t = gt["t_s"]
    p = gt.cols("p_n", "p_e", "p_d") if len(t) else np.zeros((0, 3))
    walls = [ob for ob in gt.obstacles if ob.get("kind") == "wall"]
    estimates = []
    for ev in events:
        if ev.get("kind") != "wall_map" or not ev.get("valid"):
            continue
        est = _wall_estimate(ev, t, p, walls)
        if est is not None:
            estimates.append(est)
    out["wall_estimates"] = estimates

    if resume_t and len(t):
        path = [np.array(ev["p0_ned"], dtype=float) for ev in start[:1] if _vec3(ev.get("p0_ned")) is not None]
        path += [np.array(wp.position_m, dtype=float) for wp in scenario.mission.waypoints]
        after = t >= resume_t[0]
        if after.any() and len(path) >= 1:
            out["max_cross_track_after_resume_m"] = _r(float(_polyline_distance(p[after], path).max()))
    return out


def _phases(modes: list[dict[str, Any]], start: list[dict[str, Any]], t_end: float) -> list[dict[str, Any]]:
    """mission_phase_metrics' ``phases`` from the ``mode`` and ``mission_start`` events."""
    phases: list[dict[str, Any]] = []
    if start or modes:
        t0 = float(start[0]["t_fc_s"]) if start else float(modes[0]["t_fc_s"])
        cur, cur_t = "NOMINAL", t0
        for ev in modes:
            te = float(ev["t_fc_s"])
            phases.append({"name": cur, "t_start_s": _r(cur_t), "t_end_s": _r(te)})
            cur, cur_t = str(ev.get("mode")), te
        phases.append({"name": cur, "t_start_s": _r(cur_t), "t_end_s": _r(max(t_end, cur_t))})
    return phases


def _wall_estimate(ev: dict[str, Any], t: np.ndarray, p: np.ndarray,
                   walls: list[dict[str, Any]]) -> dict[str, Any] | None:
    """One valid ``wall_map`` event against the nearest true wall face (None: no usable line)."""
    n_est = _vec3(ev.get("normal_ned"))
    ends = ev.get("end_points_ned")
    if n_est is None or not isinstance(ends, list) or len(ends) != 2:
        return None
    mid = 0.5 * (np.array(ends[0], dtype=float) + np.array(ends[1], dtype=float))
    est = {"t_s": _r(float(ev["t_fc_s"])), "reason": ev.get("reason"),
           "yaw_deg": _r(ev.get("wall_yaw_deg"), 3), "offset_m": _r(ev.get("offset_m")),
           "confidence": _r(ev.get("confidence")), "length_m": _r(ev.get("length_m")),
           "points_used": ev.get("points_used"), "true_wall": None, "true_yaw_deg": None,
           "yaw_error_deg": None, "offset_error_m": None}
    k = int(np.clip(np.searchsorted(t, float(ev["t_fc_s"])), 0, max(len(t) - 1, 0))) if len(t) else None
    pv = p[k] if k is not None else mid
    best = None
    for ob in walls:
        n = true_normal_ned(ob, None, pv)
        c = np.array(ob["center_ned_m"], dtype=float)
        d_face = float(np.dot(c, n)) + 0.5 * float(ob.get("thickness_m", 0.0))  # face on the vehicle side
        err = float(np.dot(mid, n)) - d_face
        if best is None or abs(err) < abs(best[2]):
            best = (ob, n, err, d_face)
    if best is not None:
        ob, n, err, d_face = best
        tan_true = (-n[1], n[0])
        true_yaw = math.degrees(math.atan2(tan_true[1], tan_true[0]))
        th_err = math.degrees(math.atan2(n_est[0] * n[1] - n_est[1] * n[0], n_est[0] * n[0] + n_est[1] * n[1]))
        th_err = (th_err + 90.0) % 180.0 - 90.0
        est.update(true_wall=ob["name"], true_yaw_deg=_r(true_yaw, 3), true_offset_m=_r(d_face),
                   yaw_error_deg=_r(abs(th_err), 3), offset_error_m=_r(err))
    return est


def _polyline_distance(pts: np.ndarray, path: list[np.ndarray]) -> np.ndarray:
    """Distance of each row of ``pts`` to the polyline through ``path``."""
    if len(path) == 1:
        return np.linalg.norm(pts - path[0], axis=1)
    best = np.full(len(pts), np.inf)
    for a, b in zip(path[:-1], path[1:]):
        ab = b - a
        L2 = float(np.dot(ab, ab))
        u = np.clip(((pts - a) @ ab) / L2, 0.0, 1.0) if L2 > 1e-12 else np.zeros(len(pts))
        best = np.minimum(best, np.linalg.norm(pts - (a + u[:, None] * ab), axis=1))
    return best


# --------------------------------------------------------------------------- contact metrics
