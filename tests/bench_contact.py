"""Contact benchmark (not a test): thesis cases and the impact grid, contact vs baseline controller,
plus aggressive free flight for the false-alarm rate.

    python tests/bench_contact.py [--out runs/bench_contact] [--seeds 3] [--jobs 1] [--ff-seeds 10]
                                  [--config config/esc/no_esc.yaml]

Runs every missions/contact/*.yaml over seeds 1..N with both controllers (same seeds), and
missions/freeflight_aggressive.yaml over --ff-seeds seeds (>= 10 minutes of flight with the
default 10) with the contact controller and, because a contact controller that raises a false
alarm stops and holds (so flies the rest of the mission gently), also with the baseline, whose
detector runs open loop over the whole aggressive profile, each run in its own worker process (ProcessPoolExecutor,
one task per process). A run that crashes is recorded as a failure row with its error, never
dropped. Writes OUT/summary.json (the rows and the aggregates) and prints a table. Every figure
comes from the runs' report.json (ground truth against the companion's log).

Machine note: each sim is two processes (shim and companion) in lockstep; on a 2-core machine
--jobs 2 is the most that makes sense, and it is slower: measured on 2 cores, 8 impact runs took
30 s with --jobs 1 and 43 s with --jobs 2 (two lockstep pairs contend for the cores). Default 1.
The full default set (126 impact runs + 20 free-flight runs) takes about 6-7 minutes with --jobs 1.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchlib import run_job, stats as sweep_stats  # noqa: E402

CONTACT_DIR = ROOT / "missions" / "contact"
FREEFLIGHT = ROOT / "missions" / "freeflight_aggressive.yaml"
RECOVERY_CASE = "thesis_perpendicular"  # 1.5 m/s perpendicular: contact vs baseline tilt and recovery
MIN_IMPACT_SPEED_M_S = 0.5

KEEP = ("success", "mission_completed", "sim_time_s", "wall_time_s", "max_tilt_deg", "floor_contact_after_takeoff",
        "airborne_at_end", "detection_time_s", "detection_latency_ms", "false_positives", "missed_detections",
        "force_rmse_n", "force_rmse_rel", "torque_rmse_nm", "force_rmse_free_n", "torque_rmse_free_nm",
        "contact_point_error_m", "contact_normal_error_deg", "contact_normal_error_xy_deg",
        "peak_tilt_deg_after_contact", "recovery_time_s", "companion_end_reason", "thrust_source", "hover_thrust_norm",
        "hover_thrust_norm_end", "thrust_source_changes")


def _contact_extra(row: dict[str, Any], rep: dict[str, Any], job: dict[str, Any]) -> None:
    first = (rep.get("detections") or [None])[0]
    row["channel"] = first.get("channel") if first else None


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One simulation in this worker process; never raises."""
    return run_job(job, KEEP, _contact_extra)


def impact_speed(path: Path) -> float | None:
    import yaml

    try:
        wps = yaml.safe_load(path.read_text())["mission"]["waypoints"]
        return float(wps[-1].get("speed_m_s", 1.0))
    except (OSError, KeyError, TypeError, ValueError):
        return None


def make_jobs(out: Path, seeds: int, ff_seeds: int, controllers: list[str],
              ff_controllers: list[str]) -> list[dict[str, Any]]:
    jobs = []
    for path in sorted(CONTACT_DIR.glob("*.yaml")):
        group = "thesis" if path.stem.startswith(("thesis_", "pole_")) else "grid"
        for ctl in controllers:
            for seed in range(1, seeds + 1):
                jobs.append({"scenario": path.stem, "group": group, "path": str(path), "controller": ctl, "seed": seed,
                             "out": str(out / "runs" / f"{path.stem}__{ctl}__s{seed}"),
                             "speed_m_s": impact_speed(path)})
    for ctl in ff_controllers:
        for seed in range(1, ff_seeds + 1):
            jobs.append({"scenario": FREEFLIGHT.stem, "group": "freeflight", "path": str(FREEFLIGHT),
                         "controller": ctl, "seed": seed,
                         "out": str(out / "runs" / f"{FREEFLIGHT.stem}__{ctl}__s{seed}"), "speed_m_s": None})
    return jobs


def stats(xs: list[float]) -> dict[str, Any]:
    return sweep_stats(xs, p95=True)


def summarize(rows: list[dict[str, Any]], jobs: list[dict[str, Any]]) -> dict[str, Any]:
    speed = {j["out"]: j["speed_m_s"] for j in jobs}
    ok = [r for r in rows if r["ok"]]
    impacts = [r for r in ok if r["group"] != "freeflight" and r["controller"] == "contact"
               and (speed.get(r["out"]) or 0.0) >= MIN_IMPACT_SPEED_M_S - 1e-9]
    lat = [r["detection_latency_ms"] for r in impacts if r.get("detection_latency_ms") is not None]
    missed = [r["scenario"] + f" s{r['seed']}" for r in impacts if r.get("contacts") and r.get("detection_latency_ms") is None]
    ff = [r for r in ok if r["group"] == "freeflight" and r["controller"] == "contact"]
    ff_fp = sum(r.get("false_positives") or 0 for r in ff)
    ff_hours = sum(r.get("sim_time_s") or 0.0 for r in ff) / 3600.0
    ffb = [r for r in ok if r["group"] == "freeflight" and r["controller"] == "baseline"]
    ffb_fp = sum(r.get("false_positives") or 0 for r in ffb)
    ffb_hours = sum(r.get("sim_time_s") or 0.0 for r in ffb) / 3600.0
    contact_runs = [r for r in ok if r["controller"] == "contact" and r["group"] != "freeflight"] + ff
    all_fp = sum(r.get("false_positives") or 0 for r in contact_runs)
    rel = [r["force_rmse_rel"] for r in impacts if r.get("force_rmse_rel") is not None]
    base = [r for r in ok if r["group"] != "freeflight" and r["controller"] == "baseline"
            and (speed.get(r["out"]) or 0.0) >= MIN_IMPACT_SPEED_M_S - 1e-9]
    rel_base = [r["force_rmse_rel"] for r in base if r.get("force_rmse_rel") is not None]
    nrm = [r["contact_normal_error_deg"] for r in impacts if r.get("contact_normal_error_deg") is not None]
    nrm_xy = [r["contact_normal_error_xy_deg"] for r in impacts if r.get("contact_normal_error_xy_deg") is not None]
    free_f = [r["force_rmse_free_n"] for r in contact_runs if r.get("force_rmse_free_n") is not None]
    rec: dict[str, Any] = {}
    for ctl in ("contact", "baseline"):
        rs = [r for r in ok if r["scenario"] == RECOVERY_CASE and r["controller"] == ctl]
        tilts = [r["peak_tilt_deg_after_contact"] for r in rs if r.get("peak_tilt_deg_after_contact") is not None]
        recs = [r["recovery_time_s"] for r in rs if r.get("recovery_time_s") is not None]
        rec[ctl] = {"runs": len(rs), "peak_tilt_deg": stats(tilts), "recovery_time_s": stats(recs),
                    "recovered": len(recs)}
    channels: dict[str, dict[str, int]] = {}
    for r in ok:
        if r["group"] == "thesis" and r["controller"] == "contact":
            channels.setdefault(r["scenario"], {})
            ch = str(r.get("channel"))
            channels[r["scenario"]][ch] = channels[r["scenario"]].get(ch, 0) + 1
    return {
        "runs": len(rows), "failures": [{k: r.get(k) for k in ("scenario", "controller", "seed", "error")}
                                        for r in rows if not r["ok"]],
        "detection_latency_ms": stats(lat), "impacts_scored": len(impacts), "impacts_missed": missed,
        "false_positives_total": all_fp, "freeflight_false_positives": ff_fp,
        "freeflight_hours": round(ff_hours, 4),
        "false_positives_per_hour": round(ff_fp / ff_hours, 3) if ff_hours > 0 else None,
        "freeflight_runs_with_false_positive": sum(1 for r in ff if (r.get("false_positives") or 0) > 0),
        "freeflight_runs": len(ff),
        "baseline_freeflight_false_positives": ffb_fp, "baseline_freeflight_hours": round(ffb_hours, 4),
        "baseline_false_positives_per_hour": round(ffb_fp / ffb_hours, 3) if ffb_hours > 0 else None,
        "force_rmse_rel": stats(rel), "force_rmse_rel_baseline": stats(rel_base), "force_rmse_free_n": stats(free_f),
        "contact_normal_error_deg": stats(nrm), "contact_normal_error_xy_deg": stats(nrm_xy),
        "recovery_case": RECOVERY_CASE, "recovery": rec, "thesis_channels": channels,
    }


def fmt(x: Any, nd: int = 1) -> str:
    return "-" if x is None else (f"{x:.{nd}f}" if isinstance(x, float) else str(x))


def print_table(s: dict[str, Any]) -> None:
    lat, rel, nrm = s["detection_latency_ms"], s["force_rmse_rel"], s["contact_normal_error_deg"]
    relb, nxy, ff = s["force_rmse_rel_baseline"], s["contact_normal_error_xy_deg"], s["force_rmse_free_n"]
    lines = [
        f"{'metric':<44} value",
        f"{'runs (failures)':<44} {s['runs']} ({len(s['failures'])})",
        f"{'detection latency ms, impacts >= 0.5 m/s':<44} median {fmt(lat['median'])} / p95 {fmt(lat['p95'])} / "
        f"max {fmt(lat['max'])} (n={lat['n']}, missed {len(s['impacts_missed'])})",
        f"{'false positives, all contact-controller runs':<44} {s['false_positives_total']}",
        f"{'false positives, free flight':<44} {s['freeflight_false_positives']} in "
        f"{s['freeflight_hours'] * 60:.1f} min = {fmt(s['false_positives_per_hour'], 2)} per hour "
        f"({s['freeflight_runs_with_false_positive']}/{s['freeflight_runs']} runs with one)",
        f"{'false positives, free flight, baseline':<44} {s['baseline_freeflight_false_positives']} in "
        f"{s['baseline_freeflight_hours'] * 60:.1f} min = {fmt(s['baseline_false_positives_per_hour'], 2)} per hour",
        f"{'force RMSE relative (sustained contact)':<44} median {fmt(rel['median'], 3)} / max {fmt(rel['max'], 3)}"
        f" (n={rel['n']})",
        f"{'force RMSE relative, baseline (pushing)':<44} median {fmt(relb['median'], 3)} / max "
        f"{fmt(relb['max'], 3)} (n={relb['n']})",
        f"{'force RMSE free flight N':<44} median {fmt(ff['median'], 3)} / max {fmt(ff['max'], 3)} (n={ff['n']})",
        f"{'contact normal error deg':<44} median {fmt(nrm['median'])} / max {fmt(nrm['max'])} (n={nrm['n']})",
        f"{'contact normal error, horizontal, deg':<44} median {fmt(nxy['median'])} / max {fmt(nxy['max'])}",
    ]
    for ctl in ("contact", "baseline"):
        r = s["recovery"][ctl]
        lines.append(f"{s['recovery_case'] + ' ' + ctl:<44} peak tilt median {fmt(r['peak_tilt_deg']['median'])} "
                     f"max {fmt(r['peak_tilt_deg']['max'])} deg; recovery median "
                     f"{fmt(r['recovery_time_s']['median'], 2)} s ({r['recovered']}/{r['runs']} recovered)")
    for name, ch in sorted(s["thesis_channels"].items()):
        lines.append(f"{'channel ' + name:<44} {ch}")
    for f in s["failures"][:10]:
        lines.append(f"FAILED {f['scenario']} {f['controller']} s{f['seed']}: {f['error']}")
    print("\n".join(lines))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_contact")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per contact scenario and controller")
    ap.add_argument("--ff-seeds", type=int, default=10, help="seeds of the aggressive free-flight mission")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (each sim uses 2 processes)")
    ap.add_argument("--controllers", default="contact,baseline")
    ap.add_argument("--ff-controllers", default="contact,baseline",
                    help="free flight: the contact controller (the spec'd rate; after a false alarm it stops and "
                         "holds) and the baseline (flies the whole aggressive profile, detector running open loop)")
    ap.add_argument("--only", default="", help="comma-separated scenario stems to run (default: all)")
    ap.add_argument("--resummarize", action="store_true", help="recompute OUT/summary.json from its rows, no runs")
    ap.add_argument("--config", type=Path, default=None,
                    help="companion settings for every run (e.g. config/esc/no_esc.yaml: no ESC telemetry)")
    args = ap.parse_args()
    out: Path = args.out
    if args.resummarize:
        old = json.loads((out / "summary.json").read_text())
        speeds = {r["out"]: impact_speed(CONTACT_DIR / f"{r['scenario']}.yaml") if r["group"] != "freeflight"
                  else None for r in old["rows"]}
        jobs = [{"out": k, "speed_m_s": v} for k, v in speeds.items()]
        summary = summarize(old["rows"], jobs)
        summary["bench"] = old["summary"].get("bench")
        (out / "summary.json").write_text(json.dumps({"summary": summary, "rows": old["rows"]}, indent=1))
        print_table(summary)
        return 0
    out.mkdir(parents=True, exist_ok=True)
    jobs = make_jobs(out, args.seeds, args.ff_seeds, [c for c in args.controllers.split(",") if c],
                     [c for c in args.ff_controllers.split(",") if c])
    if args.only:
        keep = set(args.only.split(","))
        jobs = [j for j in jobs if j["scenario"] in keep]
    if args.config is not None:
        for j in jobs:
            j["companion_config"] = str(args.config.resolve())
    print(f"[bench_contact] {len(jobs)} runs, {args.jobs} worker(s) -> {out}", flush=True)
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs), mp_context=mp.get_context("spawn"),
                             max_tasks_per_child=1) as ex:
        futs = {ex.submit(run_one, j): j for j in jobs}
        for fut in as_completed(futs):
            j = futs[fut]
            try:
                row = fut.result()
            except BaseException as e:  # noqa: BLE001 - the worker died: record it
                row = {k: j[k] for k in ("scenario", "group", "controller", "seed", "out")}
                row.update(ok=False, error=f"worker failed: {type(e).__name__}: {e}")
            rows.append(row)
            status = "ok" if row["ok"] else f"FAILED ({row['error']})"
            print(f"[bench_contact] {len(rows):4d}/{len(jobs)} {row['scenario']:<26} {row['controller']:<8} "
                  f"s{row['seed']} {status} lat={fmt(row.get('detection_latency_ms'))} ms "
                  f"fp={row.get('false_positives')} ch={row.get('channel')} "
                  f"({fmt(row.get('job_wall_s'))} s)", flush=True)
    wall = time.perf_counter() - t0
    rows.sort(key=lambda r: (r["group"], r["scenario"], r["controller"], r["seed"]))
    summary = summarize(rows, jobs)
    sim_total = sum(r.get("sim_time_s") or 0.0 for r in rows)
    summary["bench"] = {"wall_time_s": round(wall, 1), "sim_time_s": round(sim_total, 1), "jobs": args.jobs,
                        "companion_config": str(args.config) if args.config else None,
                        "seeds": args.seeds, "ff_seeds": args.ff_seeds,
                        "sim_per_wall": round(sim_total / wall, 2) if wall > 0 else None,
                        "machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                                    "platform": platform.platform()}}
    (out / "summary.json").write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print(f"[bench_contact] {len(rows)} runs, {sim_total:.0f} s simulated in {wall:.0f} s wall "
          f"({summary['bench']['sim_per_wall']}x) -> {out / 'summary.json'}")
    print_table(summary)
    return 0 if not summary["failures"] else 1


if __name__ == "__main__":
    sys.exit(main())
