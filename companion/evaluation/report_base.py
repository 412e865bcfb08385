"""Reading a run's logs for the report: ticks.csv, events.jsonl, the mission's end, true contact windows.

Shared by :mod:`companion.evaluation.report` (the report and its flight metrics) and
:mod:`companion.evaluation.report_contact` (the contact metrics), with the small geometry both use.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from companion.maths.rotations import q_rotate

CONTACT_MERGE_GAP_S = 0.02
LIFTOFF_HEIGHT_M = 0.05  # airborne: cage bottom this far above the floor
POINT_WINDOW_S = 0.05  # true contact point: force-weighted mean over the first 50 ms of the episode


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
    if kind == "push":  # a scripted push (simulator): the force's own direction
        f = np.array(ob["force_ned_n"], dtype=float)
        nf = float(np.linalg.norm(f))
        return f / nf if nf > 0.0 else None
    return None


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


def _r(x: Any, nd: int = 4) -> Any:
    if x is None:
        return None
    x = float(x)
    return round(x, nd) if math.isfinite(x) else None
