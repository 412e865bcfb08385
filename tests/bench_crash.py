"""Benchmark (not a test): SIGKILL of ``companion run`` in flight, repeated; ticks lost and the tlog.

    python tests/bench_crash.py [--repeats 10] [--code-root DIR] [--out runs/bench_crash]

Each repeat flies tests/test_crash_safety.py's fast hover with ``python -m sitl_shim --realtime`` +
``companion run`` through its UDP proxy (which injects malformed datagrams toward the companion),
SIGKILLs the companion at a random moment after 6 s of FC time and reports: ticks lost (FC time
of the last HIGHRES_IMU handed to the companion minus the last whole row of ticks.csv), whether
pymavlink reads mavlink.tlog to its end, and its BAD_DATA records. ``--code-root`` flies another
checkout's shim and companion (e.g. the code before a change) with the same harness.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from test_crash_safety import kill_run  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--code-root", type=Path, default=ROOT)
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_crash")
    args = ap.parse_args()
    rows = []
    for k in range(args.repeats):
        d = args.out / f"r{k}"
        shutil.rmtree(d, ignore_errors=True)
        d.mkdir(parents=True)
        try:
            r = kill_run(d, seed=k, kill_at_fc_s=6.0 + 0.37 * k, code_root=args.code_root.resolve())
        except Exception as e:  # noqa: BLE001 - e.g. the old tlog crashes pymavlink's reader
            r = {"error": f"{type(e).__name__}: {e}"}
        row = {k2: r.get(k2) for k2 in ("lost_ticks_ms", "lost_after_setpoint_ms", "tick_rows", "imu_handed",
                                        "tlog_bytes_read", "tlog_size", "tlog_records_sequential", "tlog_records_indexed",
                                        "injected_bytes", "tlog_error", "error")}
        counts = r.get("tlog_counts") or {}
        row.update(tlog_highres_imu=counts.get("HIGHRES_IMU"), tlog_bad_data=counts.get("BAD_DATA", 0),
                   tlog_read_to_end=r.get("tlog_bytes_read") == r.get("tlog_size") if "tlog_size" in r else None)
        rows.append(row)
        print(json.dumps(row), flush=True)
    lost = [r["lost_ticks_ms"] for r in rows if r.get("lost_ticks_ms") is not None]
    summary = {"code_root": str(args.code_root.resolve()), "repeats": args.repeats,
               "lost_ticks_ms": {"n": len(lost), "median": statistics.median(lost) if lost else None,
                                 "max": max(lost) if lost else None},
               "tlog_read_to_end": sum(1 for r in rows if r["tlog_read_to_end"]),
               "tlog_bad_data_total": sum(r["tlog_bad_data"] or 0 for r in rows),
               "tlog_index_agrees": sum(1 for r in rows if r["tlog_records_indexed"] is not None
                                        and r["tlog_records_indexed"] == r["tlog_records_sequential"]),
               "tlog_imu_records_vs_handed": [(r["tlog_highres_imu"], r["imu_handed"]) for r in rows]}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_crash.json").write_text(json.dumps({"rows": rows, "summary": summary}, indent=1))
    print(f"summary: {json.dumps(summary)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
