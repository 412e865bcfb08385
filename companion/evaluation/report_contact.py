"""Contact metrics of a run: detection, wrench-estimate, contact point/normal and recovery errors.

Every error is computed against the shim's ground truth (true contact episodes, the external
wrench the engine applied); the companion's log gives only what it decided (events.jsonl) and
estimated (ticks.csv).

Definitions:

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

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from companion.evaluation.report_base import (
    LIFTOFF_HEIGHT_M,
    _angle_deg,
    _point_normal_errors,
    _events_until,
    _r,
    _ticks_until,
    _vec3,
    read_events,
    read_ticks,
    window_indices,
)
from companion.io.runlog import TICK_VECTORS

# contact metrics (definitions in contact_metrics)
ONSET_FORCE_N = 1.0  # a true contact episode starts counting once its force exceeds this
FP_GRACE_S = 0.05  # a detection within this long after a true contact ended is not a false positive
SUSTAINED_SKIP_S = 0.2  # sustained contact: contact windows minus their first 0.2 s ...
SUSTAINED_PEAK_RATIO = 2.0  # ... where the true force stayed within a factor 2 over the last 0.2 s
FREE_MARGIN_S = 0.2  # free flight: no true contact within +-0.2 s
# modes in which the companion touches the obstacle on purpose: a touch then is not a missed detection
DELIBERATE_CONTACT_MODES = frozenset({"RETREAT", "APPROACH", "SLIDE", "RESUME"})
PEAK_TILT_WINDOW_S = 5.0
RECOVERY_TILT_DEG = 5.0
RECOVERY_RATE_DEG_S = 10.0
RECOVERY_HOLD_S = 0.5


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


def contact_metrics(run_dir: Path, gt: Any, t_liftoff: float, height: np.ndarray,
                    tilt: np.ndarray, *, t_end: float | None = None) -> dict[str, Any]:
    """Detection, wrench-estimate and recovery metrics from ground truth against the companion's log
    (definitions in the module docstring)."""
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
    t_end = float(t[-1])  # the ground truth's end (build_report cut it at the mission's end already)
    p = gt.cols("p_n", "p_e", "p_d")
    truth = _TrueContacts.from_groundtruth(gt, t_liftoff)
    log = _CompanionLog.read(run_dir, t_end)
    out["mode_changes"] = [{"t_s": round(float(ev["t_fc_s"]), 4), "mode": ev.get("mode"), "prev": ev.get("prev")}
                           for ev in log.events if ev.get("kind") == "mode"]
    _score_onsets(out, log, truth)
    _score_episodes(out, gt, truth.scored, log, p)
    _score_wrench(out, gt, truth, log, t_liftoff, t_end)
    _score_recovery(out, gt, truth.scored, tilt, t_end)
    if len(height):
        out["airborne_at_end"] = bool(height[-1] > LIFTOFF_HEIGHT_M and not truth.floor_at_end and t_end > t_liftoff)
    return out


@dataclass
class _TrueContacts:
    """The ground truth's contact episodes (the scored ones sorted by true onset) and every contact window."""

    episodes: list[dict[str, Any]]
    scored: list[dict[str, Any]]
    all_windows: list[tuple[float, float]]  # every true contact, floor at rest included
    floor_at_end: bool

    @classmethod
    def from_groundtruth(cls, gt: Any, t_liftoff: float) -> _TrueContacts:
        """Per obstacle, runs of ``<name>.in_contact``; floor runs before lift-off are windows, not episodes."""
        t = gt["t_s"]
        episodes: list[dict[str, Any]] = []
        all_windows: list[tuple[float, float]] = []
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
        return cls(episodes, scored, all_windows, floor_at_end)

    def near(self, tq: float, before: float, after: float) -> bool:
        """Whether a true contact (any) is active within [-before, +after] of ``tq``."""
        return any(t0 - before - 1e-9 <= tq <= t1 + after + 1e-9 for t0, t1 in self.all_windows)


@dataclass
class _CompanionLog:
    """What the companion logged up to the run's end: its events by kind and its ticks."""

    have_events: bool
    events: list[dict[str, Any]]
    onsets: list[dict[str, Any]]
    refined: list[dict[str, Any]]
    clip_events: list[dict[str, Any]]
    ends: list[float]
    calib: list[float]
    mode_evs: list[tuple[float, str]]
    ticks: dict[str, np.ndarray]
    tt: np.ndarray

    @classmethod
    def read(cls, run_dir: Path, t_end: float) -> _CompanionLog:
        """events.jsonl and ticks.csv of ``run_dir`` cut at ``t_end`` (FC time, s)."""
        events = _events_until(read_events(run_dir / "events.jsonl"), t_end)
        have_events = (run_dir / "events.jsonl").exists()
        onsets = [ev for ev in events if ev.get("kind") == "contact"]
        refined = [ev for ev in events if ev.get("kind") == "contact_normal"]
        clip_events = [ev for ev in events if ev.get("kind") == "accel_clipping"]
        ends = sorted(float(ev["t_fc_s"]) for ev in events if ev.get("kind") == "contact_end")
        calib = [float(ev["t_fc_s"]) for ev in events if ev.get("kind") == "calibration"]
        ticks: dict[str, np.ndarray] = {}
        if (run_dir / "ticks.csv").exists():
            ticks = _ticks_until(read_ticks(run_dir / "ticks.csv"), t_end)
        tt = ticks.get("t_fc_s", np.zeros(0))
        tt = tt.astype(float) if tt.dtype != object else np.zeros(0)
        mode_evs = sorted((float(ev["t_fc_s"]), str(ev.get("mode"))) for ev in events if ev.get("kind") == "mode")
        return cls(have_events, events, onsets, refined, clip_events, ends, calib, mode_evs, ticks, tt)

    def tick_value(self, col: str, tq: float) -> float | None:
        """Tick column ``col`` at the tick nearest FC time ``tq`` (None if none within 20 ms)."""
        arr = self.ticks.get(col)
        if arr is None or arr.dtype == object or len(self.tt) == 0:
            return None
        i = int(_nearest(self.tt, np.array([tq]))[0])
        return _r(arr[i], 4) if abs(self.tt[i] - tq) < 0.02 else None

    def mode_at(self, tq: float) -> str:
        """The companion's contact mode at FC time ``tq``."""
        m = "NOMINAL"
        for tm, name in self.mode_evs:
            if tm > tq:
                break
            m = name
        return m


def _score_onsets(out: dict[str, Any], log: _CompanionLog, truth: _TrueContacts) -> None:
    """``detection_time_s``, ``false_positives`` and ``detection_onsets`` from the ``contact`` events."""
    if log.have_events:
        out["false_positives"] = 0
    if log.onsets:
        out["detection_time_s"] = _r(float(log.onsets[0]["t_fc_s"]))
    for ev in log.onsets:
        td = float(ev["t_fc_s"])
        fp = not truth.near(td, 0.0, FP_GRACE_S)
        if fp:
            out["false_positives"] += 1
        out["detection_onsets"].append({"t_s": _r(td), "channel": ev.get("channel"), "false_positive": fp,
                                        "stat_f": log.tick_value("det_stat_f", td),
                                        "stat_m": log.tick_value("det_stat_m", td)})


def _score_episodes(out: dict[str, Any], gt: Any, scored: list[dict[str, Any]], log: _CompanionLog,
                    p: np.ndarray) -> None:
    """One ``detections`` entry per scored episode, ``missed_detections`` and the first episode's headline keys."""
    used: set[int] = set()
    n_missed = 0
    for ep in scored:
        match = _match_onset(ep, log.onsets, used)
        covered = deliberate = False
        if match is None:
            covered, deliberate = _unmatched_status(ep, log)
            if not covered and not deliberate:
                n_missed += 1
        det: dict[str, Any] = {"obstacle": ep["obstacle"], "t_true_s": _r(ep["t_true"]), "t_detect_s": None,
                               "latency_ms": None, "channel": None, "covered": covered, "deliberate": deliberate}
        if match is not None:
            used.add(match)
            _detection_details(det, gt, ep, log.onsets[match], log, p)
        out["detections"].append(det)
    if log.have_events and scored:
        out["missed_detections"] = n_missed
    if scored:
        first = out["detections"][0]
        out["detection_latency_ms"] = first["latency_ms"]
        for key in ("contact_point_error_m", "contact_normal_error_deg", "contact_normal_error_xy_deg",
                    "contact_normal_initial_error_deg", "contact_normal_method", "accel_clipped",
                    "true_impulse_normal_angle_xy_deg"):
            out[key] = first.get(key)


def _match_onset(ep: dict[str, Any], onsets: list[dict[str, Any]], used: set[int]) -> int | None:
    """Index of the first unused ``contact`` event from the episode's start to ``FP_GRACE_S`` after its end."""
    for j, ev in enumerate(onsets):
        td = float(ev["t_fc_s"])
        if j not in used and ep["t0"] - 1e-9 <= td <= ep["t1"] + FP_GRACE_S + 1e-9:
            return j
    return None


def _unmatched_status(ep: dict[str, Any], log: _CompanionLog) -> tuple[bool, bool]:
    """(covered, deliberate) of an episode no ``contact`` event matched."""
    covered = False
    prior = [float(ev["t_fc_s"]) for ev in log.onsets if float(ev["t_fc_s"]) < ep["t0"]]
    if prior:
        last_on = prior[-1]
        covered = not any(last_on <= te <= ep["t0"] for te in log.ends)
    # a touch while the companion seeks or keeps the wall on purpose (RETREAT to RESUME) is
    # not an unplanned contact for the detector to find: the mode itself handles it
    deliberate = not covered and log.mode_at(ep["t0"]) in DELIBERATE_CONTACT_MODES
    return covered, deliberate


def _detection_details(det: dict[str, Any], gt: Any, ep: dict[str, Any], ev: dict[str, Any], log: _CompanionLog,
                       p: np.ndarray) -> None:
    """Latency, statistics, point/normal errors and clipping of a matched detection ``ev``, into ``det``."""
    td = float(ev["t_fc_s"])
    det.update(t_detect_s=_r(td), latency_ms=_r((td - ep["t_true"]) * 1000.0, 2), channel=ev.get("channel"),
               stat_f=log.tick_value("det_stat_f", td), stat_m=log.tick_value("det_stat_m", td))
    det.update(_point_normal_errors(gt, ep, ev, p))
    # the companion's refined impact normal (companion.contact.impact): the first contact_normal
    # event after this detection and before the next one
    nxt = [float(o["t_fc_s"]) for o in log.onsets if float(o["t_fc_s"]) > td]
    t_next = nxt[0] if nxt else math.inf
    ref = next((e for e in log.refined if td <= float(e["t_fc_s"]) < t_next), None)
    det["contact_normal_initial_error_deg"] = det.get("contact_normal_error_deg")
    det["contact_normal_method"] = ev.get("normal_method") or "force"
    # the FC reported accelerometer clipping (VIBRATION) within 0.2 s of the detection
    det["accel_clipped"] = bool(ref.get("accel_clipped")) if ref is not None else False
    det["accel_clipped"] |= any(td - 0.05 <= float(e["t_fc_s"]) <= td + 0.2 for e in log.clip_events)
    if ref is not None and det.get("true_normal_ned") is not None and _vec3(ref.get("normal_ned")) is not None:
        n_true = np.array(det["true_normal_ned"], dtype=float)
        n_ref = _vec3(ref.get("normal_ned"))
        det["contact_normal_method"] = ref.get("method")
        det["contact_normal_error_deg"] = _r(_angle_deg(n_ref, n_true), 2)
        det["contact_normal_error_xy_deg"] = _r(_angle_deg(n_ref[:2], n_true[:2]), 2)


def _score_wrench(out: dict[str, Any], gt: Any, truth: _TrueContacts, log: _CompanionLog, t_liftoff: float,
                  t_end: float) -> None:
    """Wrench-estimate RMS errors in sustained contact and in free flight (``force_rmse_*``, ``wrench_samples``)."""
    ticks, tt, t = log.ticks, log.tt, gt["t_s"]
    est_cols = TICK_VECTORS["f_ext"] + TICK_VECTORS["m_ext"]
    # truth: the external wrench the engine applied (f_ext/m_ext, from the body's motion) averaged
    # over the IMU sample's window, as the accelerometer integrates it; older runs: contact reports
    src = "ext" if "f_ext_x" in gt.index else "contact"
    if not (len(tt) and all(c in ticks and ticks[c].dtype != object for c in est_cols)
            and all(c in gt.index for c in (f"f_{src}_x", f"m_{src}_z"))):
        return
    window = float(np.median(np.diff(tt))) if len(tt) > 1 else 0.0
    f_est = np.stack([ticks[c] for c in est_cols[:3]], axis=1)
    m_est = np.stack([ticks[c] for c in est_cols[3:]], axis=1)
    f_true = _window_mean(t, gt.cols(f"f_{src}_x", f"f_{src}_y", f"f_{src}_z"), tt, window)
    m_true = _window_mean(t, gt.cols(f"m_{src}_x", f"m_{src}_y", f"m_{src}_z"), tt, window)
    inside = (tt >= t[0] - 1e-9) & (tt <= t_end + 1e-9)
    sustained = np.zeros(len(tt), dtype=bool)
    for ep in truth.episodes:
        sustained |= (tt >= ep["t0"] + SUSTAINED_SKIP_S - 1e-9) & (tt <= ep["t1"] + 1e-9)
    sustained &= _quasi_static(tt, np.linalg.norm(f_true, axis=1), SUSTAINED_SKIP_S)
    near = np.zeros(len(tt), dtype=bool)
    for t0, t1 in truth.all_windows:
        near |= (tt >= t0 - FREE_MARGIN_S - 1e-9) & (tt <= t1 + FREE_MARGIN_S + 1e-9)
    t_free0 = max([t_liftoff] + log.calib)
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


def _score_recovery(out: dict[str, Any], gt: Any, scored: list[dict[str, Any]], tilt: np.ndarray,
                    t_end: float) -> None:
    """``peak_tilt_deg_after_contact`` and ``recovery_time_s`` after the first scored episode's onset."""
    t = gt["t_s"]
    if not (scored and len(tilt) == len(t)):
        return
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


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) indices of the runs of True in ``mask``."""
    if mask.size == 0:
        return []
    d = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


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
