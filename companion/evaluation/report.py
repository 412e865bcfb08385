"""report.json from the simulator's ground truth (never from the companion's beliefs).

The companion's run log supplies only what the companion *intended* (its reference path,
its phase, its tick timings); every error is computed against the ground-truth state and
contact forces logged by the shim at physics rate. This module is part of the simulation
harness (``companion sim``); the flight code never imports it.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.config import Scenario, Vehicle
from companion.io.runlog import TICK_VECTORS
from companion.maths.rotations import q_rotate

CONTACT_MERGE_GAP_S = 0.02
TILT_LIMIT_DEG = 45.0
LIFTOFF_HEIGHT_M = 0.05

# contact metrics (definitions in contact_metrics)
ONSET_FORCE_N = 1.0  # a true contact episode starts counting once its force exceeds this
FP_GRACE_S = 0.05  # a detection within this long after a true contact ended is not a false positive
SUSTAINED_SKIP_S = 0.2  # sustained contact: contact windows minus their first 0.2 s ...
SUSTAINED_PEAK_RATIO = 2.0  # ... where the true force stayed within a factor 2 over the last 0.2 s
FREE_MARGIN_S = 0.2  # free flight: no true contact within +-0.2 s
# modes in which the companion touches the obstacle on purpose: a touch then is not a missed detection
DELIBERATE_CONTACT_MODES = frozenset({"RETREAT", "APPROACH", "SLIDE", "RESUME"})
POINT_WINDOW_S = 0.05  # true contact point: force-weighted mean over the first 50 ms of the episode
PEAK_TILT_WINDOW_S = 5.0
RECOVERY_TILT_DEG = 5.0
RECOVERY_RATE_DEG_S = 10.0
RECOVERY_HOLD_S = 0.5

# keys that later capabilities fill; null until then
LATER_KEYS = ("detection_time_s", "detection_latency_ms", "false_positives", "force_rmse_n", "torque_rmse_nm",
              "peak_tilt_deg_after_contact", "recovery_time_s", "wall_estimates", "phases", "resumed",
              "max_cross_track_after_resume_m")


def window_indices(t: np.ndarray, active: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) row indices of runs of ``active``, merging gaps shorter than 20 ms."""
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return []
    # a new run starts wherever the time since the previous active row exceeds the merge gap
    breaks = np.flatnonzero(np.diff(t[idx]) > CONTACT_MERGE_GAP_S)
    starts = np.concatenate(([idx[0]], idx[breaks + 1]))
    ends = np.concatenate((idx[breaks], [idx[-1]]))
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def contact_windows(t: np.ndarray, active: np.ndarray, force: np.ndarray) -> list[tuple[float, float, float]]:
    """(t_start, t_end, peak |force|) for runs of ``active``, merging gaps shorter than 20 ms."""
    return [(float(t[a]), float(t[b]), float(force[a:b + 1].max())) for a, b in window_indices(t, active)]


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


def mission_end_fc_s(events: list[dict[str, Any]], companion: dict[str, Any]) -> float | None:
    """FC time (s) of the event that ended the mission, from the companion's ``events.jsonl``: by the
    ``run_end`` event's reason, the first ``mission_complete`` event ("mission_complete"), the phase
    event entering the terminal phase ("finished: PHASE"), else the ``run_end`` event itself (the tick
    that passed the time limit, ...); without a ``run_end`` event the companion's last FC time
    (``companion["fc_time_s"]``); None if neither is known (the whole ground truth counts)."""
    end = next((ev for ev in reversed(events) if ev.get("kind") == "run_end"), None)
    reason = str(end.get("text", "")) if end is not None else ""
    found: dict[str, Any] | None = None
    if reason == "mission_complete":
        found = next((ev for ev in events if ev.get("kind") == "mission_complete"), None)
    elif reason.startswith("finished: "):
        phase = reason[len("finished: "):]
        found = next((ev for ev in events if ev.get("kind") == "phase" and ev.get("phase") == phase), None)
    for cand in (found, end):
        if cand is not None and isinstance(cand.get("t_fc_s"), (int, float)) and math.isfinite(cand["t_fc_s"]):
            return float(cand["t_fc_s"])
    t = companion.get("fc_time_s")
    return float(t) if isinstance(t, (int, float)) and math.isfinite(t) else None


def _events_until(events: list[dict[str, Any]], t_end: float | None) -> list[dict[str, Any]]:
    """The events up to the mission's end (all if ``t_end`` is None)."""
    if t_end is None:
        return events
    return [ev for ev in events if not (isinstance(ev.get("t_fc_s"), (int, float)) and ev["t_fc_s"] > t_end + 1e-9)]


def _ticks_until(ticks: dict[str, np.ndarray], t_end: float | None) -> dict[str, np.ndarray]:
    """ticks.csv's rows up to the mission's end (all if ``t_end`` is None or the times are unreadable)."""
    tt = ticks.get("t_fc_s")
    if t_end is None or tt is None or tt.dtype == object:
        return ticks
    keep = tt <= t_end + 1e-9
    return ticks if keep.all() else {k: v[keep] for k, v in ticks.items()}


def build_report(run_dir: Path, scenario: Scenario, vehicle: Vehicle, *, controller: str, seed: int, wall_time_s: float,
                 companion: dict[str, Any]) -> dict[str, Any]:
    from sitl_shim.physics.groundtruth import read_groundtruth  # harness-only dependency

    gt = read_groundtruth(run_dir)
    t_end = mission_end_fc_s(read_events(run_dir / "events.jsonl"), companion)
    if t_end is not None and len(gt):
        # every metric ends at the FC time of the event that ended the mission: what the shim and the
        # companion did after it (the stop signal's race, the hand-over, waiting on the wall clock)
        # differs between same-seed runs
        keep = gt["t_s"] <= t_end + 1e-9
        if keep.any():
            gt.data = gt.data[keep]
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
        ticks = _ticks_until(read_ticks(ticks_path), t_end)
        if ticks and "t_fc_s" in ticks and len(ticks["t_fc_s"]):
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
    phases: list[dict[str, Any]] = []
    if start or modes:
        t0 = float(start[0]["t_fc_s"]) if start else float(modes[0]["t_fc_s"])
        cur, cur_t = "NOMINAL", t0
        for ev in modes:
            te = float(ev["t_fc_s"])
            phases.append({"name": cur, "t_start_s": _r(cur_t), "t_end_s": _r(te)})
            cur, cur_t = str(ev.get("mode")), te
        phases.append({"name": cur, "t_start_s": _r(cur_t), "t_end_s": _r(max(t_end, cur_t))})
    out["phases"] = phases
    resume_t = [float(ev["t_fc_s"]) for ev in modes if ev.get("prev") == "RESUME" and ev.get("mode") == "NOMINAL"]
    out["resumed"] = bool(resume_t)

    t = gt["t_s"]
    p = gt.cols("p_n", "p_e", "p_d") if len(t) else np.zeros((0, 3))
    walls = [ob for ob in gt.obstacles if ob.get("kind") == "wall"]
    estimates = []
    for ev in events:
        if ev.get("kind") != "wall_map" or not ev.get("valid"):
            continue
        n_est = _vec3(ev.get("normal_ned"))
        ends = ev.get("end_points_ned")
        if n_est is None or not isinstance(ends, list) or len(ends) != 2:
            continue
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
        estimates.append(est)
    out["wall_estimates"] = estimates

    if resume_t and len(t):
        path = [np.array(ev["p0_ned"], dtype=float) for ev in start[:1] if _vec3(ev.get("p0_ned")) is not None]
        path += [np.array(wp.position_m, dtype=float) for wp in scenario.mission.waypoints]
        after = t >= resume_t[0]
        if after.any() and len(path) >= 1:
            out["max_cross_track_after_resume_m"] = _r(float(_polyline_distance(p[after], path).max()))
    return out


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


def read_events(path: Path) -> list[dict[str, Any]]:
    """events.jsonl as dicts; unreadable lines (a run killed mid-write) are skipped."""
    out: list[dict[str, Any]] = []
    if not path.exists():
        return out
    for line in path.read_text(errors="replace").splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            ev = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(ev, dict) and isinstance(ev.get("t_fc_s"), (int, float)):
            out.append(ev)
    return out


def _vec3(x: Any) -> np.ndarray | None:
    if not isinstance(x, (list, tuple)) or len(x) != 3:
        return None
    try:
        v = np.array([float(c) if c is not None else math.nan for c in x])
    except (TypeError, ValueError):
        return None
    return v if np.all(np.isfinite(v)) else None


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float | None:
    na, nb = float(np.linalg.norm(a)), float(np.linalg.norm(b))
    if na < 1e-9 or nb < 1e-9:
        return None
    return math.degrees(math.acos(max(-1.0, min(1.0, float(np.dot(a, b)) / (na * nb)))))


def true_normal_ned(ob: dict[str, Any], point_ned: np.ndarray | None, p_vehicle: np.ndarray) -> np.ndarray | None:
    """True surface normal at a contact, pointing from the obstacle into the vehicle (unit, NED)."""
    kind = ob.get("kind")
    if kind == "floor":
        return np.array([0.0, 0.0, -1.0])
    if kind == "wall":
        n = np.array(ob["normal_ned"], dtype=float)
        side = float(np.dot(p_vehicle - np.array(ob["center_ned_m"], dtype=float), n))
        return n if side >= 0.0 else -n
    if kind == "cylinder":
        c = np.array(ob["center_ned_m"], dtype=float)
        if ob.get("axis") == "horizontal":
            yaw = math.radians(float(ob.get("yaw_deg", 0.0)))
            a = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        else:
            a = np.array([0.0, 0.0, 1.0])
        r = (point_ned if point_ned is not None else p_vehicle) - c
        radial = r - float(np.dot(r, a)) * a
        nr = float(np.linalg.norm(radial))
        return radial / nr if nr > 1e-9 else None
    return None


def _nearest(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Index of the nearest sample of sorted ``t`` for each of ``x``."""
    k = np.clip(np.searchsorted(t, x), 1, max(len(t) - 1, 1))
    if len(t) < 2:
        return np.zeros(len(x), dtype=int)
    left_closer = (x - t[k - 1]) <= (t[k] - x)
    return np.where(left_closer, k - 1, k)


def _rmse(err: np.ndarray) -> float | None:
    if err.size == 0:
        return None
    return float(np.sqrt(np.mean(np.sum(err ** 2, axis=1))))


def contact_metrics(run_dir: Path, gt: Any, t_liftoff: float, height: np.ndarray,  # noqa: C901 (over the complexity target of 15: to split, issue 13)
                    tilt: np.ndarray, *, t_end: float | None = None) -> dict[str, Any]:
    """Detection, wrench-estimate and recovery metrics from ground truth against the companion's log.

    True contact episodes: per obstacle, runs of ``<name>.in_contact`` (gaps < 20 ms merged); floor
    episodes that begin before lift-off are not episodes. An episode's true onset ``t_true`` is its
    first row with |force| > 1 N (episodes that never exceed 1 N have none and are not scored).

    - ``detection_time_s``: FC time of the first confirmed ``contact`` event (any).
    - ``detections``: per episode with an onset (in order of ``t_true``), the first ``contact`` event
      not yet used from the episode's start to 50 ms after its end (the window in which it is not a
      false positive); ``latency_ms`` = ``t_detect - t_true`` (negative only if the detector fired
      while the true force was still below 1 N). An episode that starts while the companion is still in a contact it
      confirmed earlier (no ``contact_end`` since) is ``covered`` (no latency, not a miss); one that starts
      while the companion is in RETREAT, APPROACH, SLIDE or RESUME (it seeks or keeps the wall on purpose)
      is ``deliberate`` (not a miss either).
    - ``detection_latency_ms``: that of the first episode; ``missed_detections``: episodes neither
      detected nor covered.
    - ``false_positives``: ``contact`` events at a time when no true contact (any obstacle, floor
      included, any force) is active and none ended within the previous 50 ms.
    - ``force_rmse_n`` / ``torque_rmse_nm``: RMS of |estimate - true contact wrench| (body FRD, ticks
      matched to the nearest ground-truth row) over ticks in sustained contact: every episode window
      minus its first 0.2 s. ``force_rmse_rel`` = force RMSE / mean |F_true| over the same ticks.
    - ``force_rmse_free_n`` / ``torque_rmse_free_nm``: RMS |estimate| (the truth is zero) over ticks
      after lift-off (and after the ``calibration`` event, if any) with no true contact within 0.2 s.
    - ``contact_point_error_m``: |estimated ``point_ned`` - true point|, the true point being the
      force-weighted mean of ``<obstacle>.r`` over the first 50 ms of the episode;
      ``contact_normal_error_deg``: 3D angle between the estimated ``normal_ned`` and the true normal
      (wall: face normal on the vehicle's side; cylinder: radial through the true point; floor: up);
      ``contact_normal_error_xy_deg``: the same angle between horizontal projections. When the
      companion refined the normal after the impact (a ``contact_normal`` event after the detection and
      before the next one, :mod:`companion.contact.impact`) these score the refined normal, the one it acts
      on, and ``contact_normal_initial_error_deg`` keeps the detection-time ``f̂`` error;
      ``contact_normal_method`` says which ("force" or the refinement's method); ``accel_clipped``:
      the FC reported accelerometer clipping (an ``accel_clipping`` event from VIBRATION, or the flag
      on the ``contact_normal`` event) within 0.2 s of the detection;
      ``true_impulse_normal_angle_xy_deg``: the angle between the horizontal projections of the
      impulse the engine applied over the same 50 ms (from the motion) and of the true normal, the
      error a horizontal normal equal to the true force direction would have (friction's share).
      The headline
      values are those of the first detected episode; every detection carries its own.
    - ``peak_tilt_deg_after_contact``: max tilt from the first episode's ``t_true`` to 5 s later or the
      end of the run; ``recovery_time_s``: from that ``t_true`` to the start of the first 0.5 s
      during which tilt < 5 deg and |omega| < 10 deg/s throughout (null if never).
    """
    out: dict[str, Any] = {k: None for k in (
        "detection_time_s", "detection_latency_ms", "false_positives", "force_rmse_n", "torque_rmse_nm",
        "force_rmse_rel", "force_rmse_free_n", "torque_rmse_free_nm", "contact_point_error_m",
        "contact_normal_error_deg", "contact_normal_error_xy_deg", "contact_normal_initial_error_deg",
        "contact_normal_method", "accel_clipped", "true_impulse_normal_angle_xy_deg", "peak_tilt_deg_after_contact",
        "recovery_time_s", "missed_detections")}
    out["detections"] = []
    out["detection_onsets"] = []
    out["mode_changes"] = []
    out["airborne_at_end"] = None
    t = gt["t_s"]
    if len(t) == 0:
        return out
    t_end = float(t[-1])
    p = gt.cols("p_n", "p_e", "p_d")

    # ------------------------------------------------------------------ true contact episodes
    episodes: list[dict[str, Any]] = []
    all_windows: list[tuple[float, float]] = []  # every true contact, floor at rest included
    floor_at_end = False
    for ob in gt.obstacles:
        name = ob["name"]
        if f"{name}.in_contact" not in gt.index:
            continue
        active = gt[f"{name}.in_contact"] > 0.5
        f_ob = gt.cols(f"{name}.f_n", f"{name}.f_e", f"{name}.f_d")
        fmag = np.linalg.norm(f_ob, axis=1)
        if name == "floor":
            floor_at_end = bool(active[-1])
        for a, b in window_indices(t, active):
            t0, t1 = float(t[a]), float(t[b])
            all_windows.append((t0, t1))
            if name == "floor" and t0 < t_liftoff:
                continue
            above = np.flatnonzero(fmag[a:b + 1] > ONSET_FORCE_N)
            episodes.append({"obstacle": name, "ob": ob, "a": a, "b": b, "t0": t0, "t1": t1,
                             "t_true": float(t[a + above[0]]) if above.size else None})
    scored = sorted((e for e in episodes if e["t_true"] is not None), key=lambda e: e["t_true"])

    def true_contact_near(tq: float, before: float, after: float) -> bool:
        return any(t0 - before - 1e-9 <= tq <= t1 + after + 1e-9 for t0, t1 in all_windows)

    # ------------------------------------------------------------------ companion events and ticks
    events = _events_until(read_events(run_dir / "events.jsonl"), t_end)
    have_events = (run_dir / "events.jsonl").exists()
    onsets = [ev for ev in events if ev.get("kind") == "contact"]
    refined = [ev for ev in events if ev.get("kind") == "contact_normal"]
    clip_events = [ev for ev in events if ev.get("kind") == "accel_clipping"]
    ends = sorted(float(ev["t_fc_s"]) for ev in events if ev.get("kind") == "contact_end")
    calib = [float(ev["t_fc_s"]) for ev in events if ev.get("kind") == "calibration"]
    out["mode_changes"] = [{"t_s": round(float(ev["t_fc_s"]), 4), "mode": ev.get("mode"), "prev": ev.get("prev")}
                           for ev in events if ev.get("kind") == "mode"]
    ticks: dict[str, np.ndarray] = {}
    if (run_dir / "ticks.csv").exists():
        ticks = _ticks_until(read_ticks(run_dir / "ticks.csv"), t_end)
    tt = ticks.get("t_fc_s", np.zeros(0))
    tt = tt.astype(float) if tt.dtype != object else np.zeros(0)

    def tick_value(col: str, tq: float) -> float | None:
        arr = ticks.get(col)
        if arr is None or arr.dtype == object or len(tt) == 0:
            return None
        i = int(_nearest(tt, np.array([tq]))[0])
        return _r(arr[i], 4) if abs(tt[i] - tq) < 0.02 else None

    if have_events:
        out["false_positives"] = 0
    if onsets:
        out["detection_time_s"] = _r(float(onsets[0]["t_fc_s"]))
    for ev in onsets:
        td = float(ev["t_fc_s"])
        fp = not true_contact_near(td, 0.0, FP_GRACE_S)
        if fp:
            out["false_positives"] += 1
        out["detection_onsets"].append({"t_s": _r(td), "channel": ev.get("channel"), "false_positive": fp,
                                        "stat_f": tick_value("det_stat_f", td),
                                        "stat_m": tick_value("det_stat_m", td)})

    # ------------------------------------------------------------------ per-episode detection
    mode_evs = sorted((float(ev["t_fc_s"]), str(ev.get("mode"))) for ev in events if ev.get("kind") == "mode")

    def mode_at(tq: float) -> str:
        m = "NOMINAL"
        for tm, name in mode_evs:
            if tm > tq:
                break
            m = name
        return m

    used: set[int] = set()
    n_missed = 0
    for ep in scored:
        t_true = ep["t_true"]
        match = None
        for j, ev in enumerate(onsets):
            td = float(ev["t_fc_s"])
            if j not in used and ep["t0"] - 1e-9 <= td <= ep["t1"] + FP_GRACE_S + 1e-9:
                match = j
                break
        covered = False
        deliberate = False
        if match is None:
            prior = [float(ev["t_fc_s"]) for ev in onsets if float(ev["t_fc_s"]) < ep["t0"]]
            if prior:
                last_on = prior[-1]
                covered = not any(last_on <= te <= ep["t0"] for te in ends)
            # a touch while the companion seeks or keeps the wall on purpose (RETREAT to RESUME) is
            # not an unplanned contact for the detector to find: the mode itself handles it
            deliberate = not covered and mode_at(ep["t0"]) in DELIBERATE_CONTACT_MODES
            if not covered and not deliberate:
                n_missed += 1
        det: dict[str, Any] = {"obstacle": ep["obstacle"], "t_true_s": _r(t_true), "t_detect_s": None,
                               "latency_ms": None, "channel": None, "covered": covered, "deliberate": deliberate}
        if match is not None:
            used.add(match)
            ev = onsets[match]
            td = float(ev["t_fc_s"])
            det.update(t_detect_s=_r(td), latency_ms=_r((td - t_true) * 1000.0, 2), channel=ev.get("channel"),
                       stat_f=tick_value("det_stat_f", td), stat_m=tick_value("det_stat_m", td))
            det.update(_point_normal_errors(gt, ep, ev, p))
            # the companion's refined impact normal (companion.contact.impact): the first contact_normal
            # event after this detection and before the next one
            nxt = [float(o["t_fc_s"]) for o in onsets if float(o["t_fc_s"]) > td]
            t_next = nxt[0] if nxt else math.inf
            ref = next((e for e in refined if td <= float(e["t_fc_s"]) < t_next), None)
            det["contact_normal_initial_error_deg"] = det.get("contact_normal_error_deg")
            det["contact_normal_method"] = ev.get("normal_method") or "force"
            # the FC reported accelerometer clipping (VIBRATION) within 0.2 s of the detection
            det["accel_clipped"] = bool(ref.get("accel_clipped")) if ref is not None else False
            det["accel_clipped"] |= any(td - 0.05 <= float(e["t_fc_s"]) <= td + 0.2 for e in clip_events)
            if ref is not None and det.get("true_normal_ned") is not None and _vec3(ref.get("normal_ned")) is not None:
                n_true = np.array(det["true_normal_ned"], dtype=float)
                n_ref = _vec3(ref.get("normal_ned"))
                det["contact_normal_method"] = ref.get("method")
                det["contact_normal_error_deg"] = _r(_angle_deg(n_ref, n_true), 2)
                det["contact_normal_error_xy_deg"] = _r(_angle_deg(n_ref[:2], n_true[:2]), 2)
        out["detections"].append(det)
    if have_events and scored:
        out["missed_detections"] = n_missed
    if scored:
        first = out["detections"][0]
        out["detection_latency_ms"] = first["latency_ms"]
        for key in ("contact_point_error_m", "contact_normal_error_deg", "contact_normal_error_xy_deg",
                    "contact_normal_initial_error_deg", "contact_normal_method", "accel_clipped",
                    "true_impulse_normal_angle_xy_deg"):
            out[key] = first.get(key)

    # ------------------------------------------------------------------ wrench estimate errors
    est_cols = TICK_VECTORS["f_ext"] + TICK_VECTORS["m_ext"]
    # truth: the external wrench the engine applied (f_ext/m_ext, from the body's motion) averaged
    # over the IMU sample's window, as the accelerometer integrates it; older runs: contact reports
    truth = "ext" if "f_ext_x" in gt.index else "contact"
    if len(tt) and all(c in ticks and ticks[c].dtype != object for c in est_cols) and \
            all(c in gt.index for c in (f"f_{truth}_x", f"m_{truth}_z")):
        window = float(np.median(np.diff(tt))) if len(tt) > 1 else 0.0
        f_est = np.stack([ticks[c] for c in est_cols[:3]], axis=1)
        m_est = np.stack([ticks[c] for c in est_cols[3:]], axis=1)
        f_true = _window_mean(t, gt.cols(f"f_{truth}_x", f"f_{truth}_y", f"f_{truth}_z"), tt, window)
        m_true = _window_mean(t, gt.cols(f"m_{truth}_x", f"m_{truth}_y", f"m_{truth}_z"), tt, window)
        inside = (tt >= t[0] - 1e-9) & (tt <= t_end + 1e-9)
        sustained = np.zeros(len(tt), dtype=bool)
        for ep in episodes:
            sustained |= (tt >= ep["t0"] + SUSTAINED_SKIP_S - 1e-9) & (tt <= ep["t1"] + 1e-9)
        sustained &= _quasi_static(tt, np.linalg.norm(f_true, axis=1), SUSTAINED_SKIP_S)
        near = np.zeros(len(tt), dtype=bool)
        for t0, t1 in all_windows:
            near |= (tt >= t0 - FREE_MARGIN_S - 1e-9) & (tt <= t1 + FREE_MARGIN_S + 1e-9)
        t_free0 = max([t_liftoff] + calib)
        free = inside & ~near & (tt >= t_free0)
        fin_f = np.all(np.isfinite(f_est), axis=1)
        fin_m = np.all(np.isfinite(m_est), axis=1)
        s_f, s_m = inside & sustained & fin_f, inside & sustained & fin_m
        out["force_rmse_n"] = _r(_rmse(f_est[s_f] - f_true[s_f]))
        out["torque_rmse_nm"] = _r(_rmse(m_est[s_m] - m_true[s_m]))
        if s_f.any():
            mean_f = float(np.mean(np.linalg.norm(f_true[s_f], axis=1)))
            if mean_f > 1e-6 and out["force_rmse_n"] is not None:
                out["force_rmse_rel"] = _r(_rmse(f_est[s_f] - f_true[s_f]) / mean_f)
        out["force_rmse_free_n"] = _r(_rmse(f_est[free & fin_f]))
        out["torque_rmse_free_nm"] = _r(_rmse(m_est[free & fin_m]))
        out["wrench_samples"] = {"sustained": int(s_f.sum()), "free": int((free & fin_f).sum())}

    # ------------------------------------------------------------------ attitude after the first contact
    if scored and len(tilt) == len(t):
        t_first = scored[0]["t_true"]
        win = (t >= t_first) & (t <= min(t_end, t_first + PEAK_TILT_WINDOW_S))
        if win.any():
            out["peak_tilt_deg_after_contact"] = _r(float(tilt[win].max()), 2)
        omega = np.degrees(np.linalg.norm(gt.cols("omega_x", "omega_y", "omega_z"), axis=1))
        after = np.flatnonzero(t >= t_first)
        ok = (tilt[after] < RECOVERY_TILT_DEG) & (omega[after] < RECOVERY_RATE_DEG_S)
        for a, b in _runs(ok):
            if t[after[b]] - t[after[a]] >= RECOVERY_HOLD_S - 1e-9:
                out["recovery_time_s"] = _r(float(t[after[a]]) - t_first, 3)
                break
    if len(height):
        out["airborne_at_end"] = bool(height[-1] > LIFTOFF_HEIGHT_M and not floor_at_end and t_end > t_liftoff)
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of the runs of True in ``mask``."""
    if mask.size == 0:
        return []
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _point_normal_errors(gt: Any, ep: dict[str, Any], ev: dict[str, Any], p: np.ndarray) -> dict[str, Any]:
    name, a, b = ep["obstacle"], ep["a"], ep["b"]
    t = gt["t_s"]
    sl = slice(a, b + 1)
    win = (t[sl] <= ep["t0"] + POINT_WINDOW_S + 1e-9) & (gt[f"{name}.in_contact"][sl] > 0.5)
    r = gt.cols(f"{name}.r_n", f"{name}.r_e", f"{name}.r_d")[sl][win]
    w = np.linalg.norm(gt.cols(f"{name}.f_n", f"{name}.f_e", f"{name}.f_d")[sl][win], axis=1)
    ok = np.all(np.isfinite(r), axis=1)
    r, w = r[ok], w[ok]
    true_point = None
    if len(r):
        true_point = (r * w[:, None]).sum(axis=0) / w.sum() if w.sum() > 0 else r.mean(axis=0)
    res: dict[str, Any] = {"true_point_ned": [_r(x) for x in true_point] if true_point is not None else None,
                           "contact_point_error_m": None, "contact_normal_error_deg": None,
                           "contact_normal_error_xy_deg": None}
    est_point = _vec3(ev.get("point_ned"))
    if est_point is not None and true_point is not None:
        res["contact_point_error_m"] = _r(float(np.linalg.norm(est_point - true_point)))
    n_true = true_normal_ned(ep["ob"], true_point, p[a])
    est_n = _vec3(ev.get("normal_ned"))
    if n_true is not None:
        res["true_normal_ned"] = [_r(x) for x in n_true]
    if est_n is not None and n_true is not None:
        res["contact_normal_error_deg"] = _r(_angle_deg(est_n, n_true), 2)
        res["contact_normal_error_xy_deg"] = _r(_angle_deg(est_n[:2], n_true[:2]), 2)
    res["true_impulse_normal_angle_xy_deg"] = _true_impulse_angle(gt, ep, n_true)
    return res


def _true_impulse_angle(gt: Any, ep: dict[str, Any], n_true: np.ndarray | None) -> float | None:
    """Angle between the horizontal projections of the impulse the engine applied over the
    episode's first ``POINT_WINDOW_S`` (the external force from the body's motion, rotated to NED)
    and of the true normal: the error of a horizontal normal that is exactly the impulse's
    direction, i.e. friction's share that no force-direction estimate can see. None for a normal
    that is not mostly horizontal (floor), when another obstacle touches in that window, or when the
    log lacks f_ext."""
    if n_true is None or "f_ext_x" not in gt.index:
        return None
    t = gt["t_s"]
    sl = slice(ep["a"], ep["b"] + 1)
    win = t[sl] <= ep["t0"] + POINT_WINDOW_S + 1e-9
    for ob in gt.obstacles:
        col = f"{ob['name']}.in_contact"
        if ob["name"] != ep["obstacle"] and col in gt.index and np.any(gt[col][sl][win] > 0.5):
            return None
    f_frd = gt.cols("f_ext_x", "f_ext_y", "f_ext_z")[sl][win]
    q = gt.cols("q_w", "q_x", "q_y", "q_z")[sl][win]
    # sum of R_ned_frd f over the window's uniform steps: the impulse's direction
    j = np.sum([q_rotate(tuple(qi), tuple(fi)) for qi, fi in zip(q, f_frd)], axis=0) if len(q) else np.zeros(3)
    if not np.linalg.norm(j[:2]) > 0.0 or not np.linalg.norm(n_true[:2]) > 0.5:
        return None
    return _r(_angle_deg(j[:2], n_true[:2]), 2)


def _quasi_static(tt: np.ndarray, fmag: np.ndarray, window: float, ratio: float = SUSTAINED_PEAK_RATIO) -> np.ndarray:
    """True where the force magnitude over the preceding ``window`` stayed within a factor ``ratio``
    (max <= ratio * min): steady pushing, not an impact, a bounce or its ringing."""
    out = np.zeros(len(tt), dtype=bool)
    j = 0
    for i in range(len(tt)):
        while tt[j] < tt[i] - window - 1e-9:
            j += 1
        w = fmag[j:i + 1]
        out[i] = np.nanmax(w) <= ratio * np.nanmin(w)
    return out


def _window_mean(t: np.ndarray, x: np.ndarray, tq: np.ndarray, window: float) -> np.ndarray:
    """Mean of rows of ``x`` (sampled at ``t``) over (tq - window, tq] for each query time."""
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(np.nan_to_num(x), axis=0)])
    hi = np.searchsorted(t, tq + 1e-9, side="right")
    lo = np.minimum(np.searchsorted(t, tq - window + 1e-9, side="right"), hi - 1)
    lo = np.clip(lo, 0, len(t))
    n = np.maximum(hi - lo, 1)[:, None]
    return (c[hi] - c[lo]) / n


def _r(x: Any, nd: int = 4) -> Any:
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None
