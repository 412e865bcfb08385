"""The sweep's summary: aggregates per controller and scenario, summary.json and summary.md,
the closing console lines. See :mod:`companion.evaluation.sweep` for the fields."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path
from typing import Any
from companion.evaluation.sweep_suite import CONTROLLERS, LoadedSuite
from companion.evaluation.sweep_worker import _atomic_write


# --------------------------------------------------------------------------- aggregation


def pct(xs: list[float], q: float) -> float | None:
    """The q-th percentile (linear interpolation) of ``xs``, rounded; None when empty."""
    if not xs:
        return None
    xs = sorted(xs)
    k = (len(xs) - 1) * q / 100.0
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return round(xs[lo] + (xs[hi] - xs[lo]) * (k - lo), 4)


def stats(xs: list[float], *, p95: bool = False) -> dict[str, Any]:
    """{n, median, [p95,] max} of ``xs`` (None entries must be dropped by the caller)."""
    out: dict[str, Any] = {"n": len(xs), "median": pct(xs, 50)}
    if p95:
        out["p95"] = pct(xs, 95)
    out["max"] = round(max(xs), 4) if xs else None
    return out


def _vals(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [float(r[key]) for r in rows if r.get("ok") and r.get(key) is not None]


def aggregate(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One controller's figures over its rows. Metrics are over the rows that ran (``ok``);
    success rate over all rows (a crash is not a success). Detection latency is each run's first
    impact (report.json's ``detection_latency_ms``); ``impacts_missed`` counts runs with an obstacle
    contact whose first impact was not detected; ``missed_detections`` sums report.json's undetected
    episodes (light re-touches while leaning on the obstacle included). False positives per hour:
    sum of false positives over the sum of flight time. Wall errors are over every wall estimate."""
    ok = [r for r in rows if r.get("ok")]
    n_succ = sum(1 for r in rows if r.get("success"))
    fp = sum(int(r.get("false_positives") or 0) for r in ok)
    flight_h = sum(float(r.get("flight_time_s") or 0.0) for r in ok) / 3600.0
    rec = _vals(rows, "recovery_time_s")
    with_contact = [r for r in ok if r.get("peak_tilt_deg_after_contact") is not None]
    rtf = _vals(rows, "realtime_factor")
    return {
        "runs": len(rows), "ok": len(ok), "crashed": len(rows) - len(ok), "successes": n_succ,
        "success_rate": round(n_succ / len(rows), 4) if rows else None,
        "detection_latency_ms": stats(_vals(rows, "detection_latency_ms"), p95=True),
        "impacts_missed": sum(1 for r in ok if (r.get("contacts") or 0) > 0 and r.get("detection_latency_ms") is None),
        "missed_detections": sum(int(r.get("missed_detections") or 0) for r in ok),
        "false_positives": fp, "flight_time_h": round(flight_h, 4),
        "false_positives_per_hour": round(fp / flight_h, 3) if flight_h > 0 else None,
        "peak_tilt_deg_after_contact": stats(_vals(rows, "peak_tilt_deg_after_contact")),
        "recovery_time_s": {**stats(rec), "recovered": len(rec), "of": len(with_contact)},
        "max_tilt_deg": stats(_vals(rows, "max_tilt_deg")),
        "contact_normal_error_deg": stats(_vals(rows, "contact_normal_error_deg")),
        "force_rmse_n": stats(_vals(rows, "force_rmse_n")),
        "wall_yaw_error_deg": stats([float(x) for r in ok for x in (r.get("wall_yaw_errors_deg") or [])]),
        "wall_offset_error_m": stats([float(x) for r in ok for x in (r.get("wall_offset_errors_m") or [])]),
        "max_cross_track_after_resume_m": stats(_vals(rows, "max_cross_track_after_resume_m")),
        "resumed": sum(1 for r in ok if r.get("resumed")),
        "realtime_factor": {"n": len(rtf), "median": pct(rtf, 50), "min": min(rtf) if rtf else None,
                            "max": max(rtf) if rtf else None},
        "sim_time_s": round(sum(_vals(rows, "sim_time_s")), 2),
        "run_wall_time_s": round(sum(_vals(rows, "wall_time_s")), 2),
    }


def scenario_row(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One controller's figures on one scenario over its seeds."""
    ok = [r for r in rows if r.get("ok")]
    n_succ = sum(1 for r in rows if r.get("success"))
    return {
        "runs": len(rows), "ok": len(ok), "successes": n_succ,
        "success_rate": round(n_succ / len(rows), 4) if rows else None,
        "detection_latency_ms": stats(_vals(rows, "detection_latency_ms")),
        "peak_tilt_deg_after_contact": stats(_vals(rows, "peak_tilt_deg_after_contact")),
        "recovery_time_s": stats(_vals(rows, "recovery_time_s")),
        "max_tilt_deg": stats(_vals(rows, "max_tilt_deg")),
        "wall_yaw_error_deg": stats(_vals(rows, "wall_yaw_error_deg")),
        "wall_offset_error_m": stats(_vals(rows, "wall_offset_error_m")),
        "max_cross_track_after_resume_m": stats(_vals(rows, "max_cross_track_after_resume_m")),
        "false_positives": sum(int(r.get("false_positives") or 0) for r in ok),
        "resumed": sum(1 for r in ok if r.get("resumed")),
    }


def machine_info() -> dict[str, Any]:
    return {"cpu_count": os.cpu_count(), "python": platform.python_version(),
            "implementation": platform.python_implementation(), "platform": platform.platform(),
            "processor": platform.processor() or platform.machine()}


def summarize(ls: LoadedSuite, jobs: list[dict[str, Any]], rows_by_id: dict[str, dict[str, Any]], *,
              controllers: list[str], n_jobs: int, n_workers: int, wall_time_s: float, executed: list[dict[str, Any]],
              interrupted: bool, earlier: list[dict[str, Any]] | None = None,
              started: str | None = None) -> dict[str, Any]:
    rows = [rows_by_id[j["id"]] for j in jobs if j["id"] in rows_by_id]
    sim_exec = sum(float(r.get("sim_time_s") or 0.0) for r in executed)
    this = {"started": started, "controllers": controllers, "jobs": n_jobs, "workers": n_workers,
            "wall_time_s": round(wall_time_s, 2), "runs_executed": len(executed),
            "sim_time_executed_s": round(sim_exec, 2), "interrupted": interrupted}
    scen_rows = []
    for sc in ls.scenarios:
        mine = [r for r in rows if r["scenario"] == sc.name]
        entry: dict[str, Any] = {"scenario": sc.name, "scenario_file": str(sc.path), "params": sc.params,
                                 "seeds": sorted({r["seed"] for r in mine}), "success_criterion": sc.success}
        for ctl in CONTROLLERS:
            rs = [r for r in mine if r["controller"] == ctl]
            entry[ctl] = scenario_row(rs) if ctl in controllers else None
        scen_rows.append(entry)
    return {
        "suite": ls.suite.name, "suite_file": str(ls.file), "description": ls.suite.description,
        "machine": machine_info(), "jobs": n_jobs, "workers": n_workers, "wall_time_s": round(wall_time_s, 2),
        "controllers": controllers, "interrupted": interrupted, "jobs_total": len(jobs), "jobs_finished": len(rows),
        "throughput": {
            "runs_executed": len(executed), "runs_reused": len(rows) - len(executed),
            "sim_time_executed_s": round(sim_exec, 2),
            "sim_seconds_per_wall_second": round(sim_exec / wall_time_s, 3) if wall_time_s > 0 and executed else None,
            "runs_per_minute": round(60.0 * len(executed) / wall_time_s, 3) if wall_time_s > 0 and executed else None,
        },
        "invocations": [*(earlier or []), this],
        "rows": rows,
        "scenarios": scen_rows,
        "aggregates": {ctl: aggregate([r for r in rows if r["controller"] == ctl]) if ctl in controllers else None
                       for ctl in CONTROLLERS},
        "failures": [{k: r.get(k) for k in ("id", "scenario", "controller", "seed", "error")}
                     for r in rows if not r.get("ok")],
    }


def _f(x: Any, nd: int = 2) -> str:
    if x is None:
        return "–"
    if isinstance(x, float):
        return f"{x:.{nd}f}"
    return str(x)


def _ms(s: dict[str, Any], nd: int = 2) -> str:
    """median / max of a stats dict, or a dash."""
    if not s or not s.get("n"):
        return "–"
    if s["n"] == 1:
        return _f(s["median"], nd)
    return f"{_f(s['median'], nd)} / {_f(s['max'], nd)}"


# the per-controller table: (label, cell of an aggregate)
_METRIC_ROWS = [
    ("runs (crashed)", lambda a: f"{a['runs']} ({a['crashed']})"),
    ("success rate", lambda a: f"{a['successes']}/{a['runs']} = {100 * a['success_rate']:.0f} %"
     if a["runs"] else "–"),
    ("detection latency ms, median / p95 / max (n)",
     lambda a: "–" if not a["detection_latency_ms"]["n"] else
     f"{_f(a['detection_latency_ms']['median'], 1)} / {_f(a['detection_latency_ms']['p95'], 1)} / "
     f"{_f(a['detection_latency_ms']['max'], 1)} ({a['detection_latency_ms']['n']})"),
    ("first impact not detected (runs with an obstacle contact)", lambda a: str(a["impacts_missed"])),
    ("undetected contact episodes (report.json, re-touches included)", lambda a: str(a["missed_detections"])),
    ("false positives (per flight hour)",
     lambda a: f"{a['false_positives']} in {60 * a['flight_time_h']:.1f} min "
               f"({_f(a['false_positives_per_hour'])}/h)"),
    ("peak tilt after contact deg, median / max", lambda a: _ms(a["peak_tilt_deg_after_contact"], 1)),
    ("recovery time s, median / max (recovered)",
     lambda a: f"{_ms(a['recovery_time_s'])} ({a['recovery_time_s']['recovered']}/{a['recovery_time_s']['of']})"),
    ("wall yaw error deg, median / max", lambda a: _ms(a["wall_yaw_error_deg"])),
    ("wall offset error m, median / max", lambda a: _ms(a["wall_offset_error_m"], 3)),
    ("cross-track after resume m, median / max", lambda a: _ms(a["max_cross_track_after_resume_m"], 3)),
    ("resumed", lambda a: str(a["resumed"])),
    ("realtime factor per run, median", lambda a: _f(a["realtime_factor"]["median"], 1)),
    ("simulated time s", lambda a: _f(a["sim_time_s"], 0)),
]


def summary_markdown(s: dict[str, Any]) -> str:
    lines = _md_header(s)
    lines += [
        "",
        "## Per controller",
        "",
    ]
    ctls = s["controllers"]
    ag = s["aggregates"]
    lines.append("| metric | " + " | ".join(ctls) + " |")
    lines.append("|---|" + "---|" * len(ctls))
    for label, fn in _METRIC_ROWS:
        lines.append(f"| {label} | " + " | ".join(fn(ag[c]) for c in ctls) + " |")
    lines += ["", "## Per scenario", "",
              "Per controller: successes/runs, detection latency ms, peak tilt deg, recovery s, wall yaw error deg, "
              "wall offset error m, cross-track after resume m, false positives (median / max over seeds).", ""]
    lines += _md_scenarios(s)
    if s["failures"]:
        lines += ["", "## Crashed runs", ""]
        for f in s["failures"]:
            lines.append(f"- `{f['id']}`: {f['error']}")
    return "\n".join(lines) + "\n"


def _md_header(s: dict[str, Any]) -> list[str]:
    """summary.md's title, description and the invocations' lines."""
    tp = s["throughput"]
    m = s["machine"]
    lines = [f"# Sweep `{s['suite']}`", ""]
    if s.get("description"):
        lines += [s["description"], ""]
    lines += [
        f"- suite file: `{s['suite_file']}`",
        f"- machine: {m['cpu_count']} CPUs, Python {m['python']}, {m['platform']}",
        f"- {s['jobs_finished']}/{s['jobs_total']} jobs finished"
        + (" (**interrupted**)" if s["interrupted"] else "")
        + f"; {tp['runs_executed']} flown now, {tp['runs_reused']} reused from earlier result.json",
        (f"- wall time {_f(s['wall_time_s'], 1)} s with {s['workers']} worker(s) (--jobs {s['jobs']}); throughput "
         f"{_f(tp['sim_seconds_per_wall_second'])} sim-s per wall-s, {_f(tp['runs_per_minute'], 1)} runs/min"
         if tp["runs_executed"] else "- nothing flown in this invocation (summary rebuilt from the result.json files)"),
    ]
    for inv in s.get("invocations", [])[:-1]:
        if inv.get("runs_executed") and inv.get("wall_time_s"):
            lines.append(f"- earlier: {inv['started']}: {inv['runs_executed']} runs flown in "
                         f"{_f(inv['wall_time_s'], 1)} s with {inv['workers']} worker(s), "
                         f"{_f(inv['sim_time_executed_s'] / inv['wall_time_s'])} sim-s per wall-s"
                         + (" (interrupted)" if inv.get("interrupted") else ""))
    return lines


def _md_scenarios(s: dict[str, Any]) -> list[str]:
    """summary.md's per-scenario table (the parameters that vary across the scenarios only)."""
    lines: list[str] = []
    ctls = s["controllers"]
    # only the parameters that vary across the suite's scenarios (the rest is the same everywhere and
    # is listed once above the table)
    keys: list[str] = []
    for sc in s["scenarios"]:
        keys += [k for k in sc["params"] if k not in keys]
    values = {k: {repr(sc["params"].get(k)) for sc in s["scenarios"]} for k in keys}
    varying = [k for k in keys if len(values[k]) > 1]
    common = {k: s["scenarios"][0]["params"].get(k) for k in keys if len(values[k]) == 1}
    if common:
        lines += ["Same in every scenario: " + ", ".join(f"{k}={v}" for k, v in common.items()) + ".", ""]
    head = ["scenario", "params"]
    for c in ctls:
        head += [f"{c} ok", "lat", "tilt", "rec", "yaw err", "off err", "xtrack", "fp"]
    lines.append("| " + " | ".join(head) + " |")
    lines.append("|" + "---|" * len(head))
    for sc in s["scenarios"]:
        cells = [sc["scenario"], ", ".join(f"{k}={sc['params'][k]}" for k in varying if k in sc["params"])]
        for c in ctls:
            e = sc.get(c)
            if not e or not e["runs"]:
                cells += ["–"] * 8
                continue
            cells += [f"{e['successes']}/{e['runs']}", _ms(e["detection_latency_ms"], 0),
                      _ms(e["peak_tilt_deg_after_contact"], 1), _ms(e["recovery_time_s"]),
                      _ms(e["wall_yaw_error_deg"]), _ms(e["wall_offset_error_m"], 3),
                      _ms(e["max_cross_track_after_resume_m"], 3), str(e["false_positives"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    _atomic_write(out / "summary.json", json.dumps(summary, indent=1))
    _atomic_write(out / "summary.md", summary_markdown(summary))


# --------------------------------------------------------------------------- the sweep


def _status(row: dict[str, Any]) -> str:
    if not row.get("ok"):
        return f"CRASH {row.get('error')}"
    return "success" if row.get("success") else f"fail ({row.get('companion_end_reason')})"


def summary_lines(s: dict[str, Any]) -> list[str]:
    tp = s["throughput"]
    lines = [f"[sweep] {s['suite']}: {s['jobs_finished']}/{s['jobs_total']} jobs in {s['wall_time_s']:.1f} s wall "
             f"({tp['runs_executed']} flown, {tp['runs_reused']} reused); throughput "
             f"{_f(tp['sim_seconds_per_wall_second'])} sim-s/wall-s, {_f(tp['runs_per_minute'], 1)} runs/min"]
    for ctl in s["controllers"]:
        a = s["aggregates"][ctl]
        lat = a["detection_latency_ms"]
        lines.append(f"[sweep] {ctl:<8} success {a['successes']}/{a['runs']}"
                     f" (crashed {a['crashed']}), latency ms median {_f(lat['median'], 1)} p95 {_f(lat['p95'], 1)}"
                     f" max {_f(lat['max'], 1)}, fp {a['false_positives']} ({_f(a['false_positives_per_hour'])}/h), "
                     f"wall yaw err {_ms(a['wall_yaw_error_deg'])} deg, rt factor "
                     f"{_f(a['realtime_factor']['median'], 1)}x")
    return lines


