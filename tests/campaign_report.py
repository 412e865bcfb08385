"""Census of a randomized campaign (issue 14) from a ``companion sweep`` output directory.

    python tests/campaign_report.py runs/random [--md FILE]

Everything comes from the rows of ``summary.json`` (the simulator's ground truth: success, tilt, floor
contact, false positives, flight time) and, for why a run failed, from the companion's own
``events.jsonl`` (its last escalation, else the last mode change and how the run ended). Prints, per
controller: success, safety (no floor contact after take-off, tilt at most 45 deg), false positives per
flight hour, then success by obstacle, vehicle, wind, stream rates and ESC, and the failure classes
with their runs.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

SAFE_TILT_DEG = 45.0


def load_rows(out: Path) -> list[dict]:
    f = out / "summary.json"
    if not f.is_file():
        raise SystemExit(f"campaign_report: {f}: no sweep summary (run companion sweep first)")
    return json.loads(f.read_text())["rows"]


def safe(row: dict) -> bool:
    tilt = row.get("max_tilt_deg")
    return bool(row.get("ok")) and not row.get("floor_contact_after_takeoff") and tilt is not None and tilt <= SAFE_TILT_DEG


def failure_class(row: dict) -> str:
    """Why a run did not succeed, in the companion's words (events.jsonl), shortened to a class."""
    if not row.get("ok"):
        return f"run error: {str(row.get('error'))[:60]}"
    run_dir = Path(row.get("run_dir") or "")
    esc, last_mode = None, None
    ev_file = run_dir / "events.jsonl"
    if ev_file.is_file():
        for line in ev_file.read_text().splitlines():
            try:
                e = json.loads(line)
            except json.JSONDecodeError:
                continue
            if e.get("kind") == "escalation" and esc is None:  # the first: the cause (HOLD's hand-back follows it)
                esc = e.get("text", "")
            elif e.get("kind") == "mode":
                last_mode = e.get("text", "")
    if esc:
        return "escalation: " + esc.split(":")[0] + ": " + ":".join(esc.split(":")[1:2]).strip()[:50]
    if not row.get("mission_completed"):
        return f"not completed ({row.get('companion_end_reason')}; last mode change: {(last_mode or 'none')[:50]})"
    return "completed, judged unsuccessful (criterion)"


def pct(a: int, b: int) -> str:
    return f"{a}/{b} ({100.0 * a / b:.1f} %)" if b else "0/0"


def bucket_wind(p: dict) -> str:
    w = float(p.get("wind_m_s", 0.0) or 0.0)
    return "calm (<1 m/s)" if w < 1.0 else "1-2 m/s" if w < 2.0 else "2-3 m/s"


def report(rows: list[dict]) -> str:
    lines: list[str] = []
    by_ctrl: dict[str, list[dict]] = defaultdict(list)
    for r in rows:
        by_ctrl[r.get("controller", "?")].append(r)
    for ctrl, rs in sorted(by_ctrl.items()):
        n = len(rs)
        ok = sum(bool(r.get("success")) for r in rs)
        sf = sum(safe(r) for r in rs)
        fp = sum(int(r.get("false_positives") or 0) for r in rs)
        fly_min = sum(float(r.get("flight_time_s") or 0.0) for r in rs) / 60.0
        lines += [f"## {ctrl}", "", f"- success: {pct(ok, n)}", f"- safe (no floor contact, tilt <= {SAFE_TILT_DEG:.0f} deg): "
                  f"{pct(sf, n)}", f"- false positives: {fp} in {fly_min:.1f} min of flight", ""]
        for title, key in (("obstacle", lambda p: p.get("obstacle")), ("vehicle", lambda p: p.get("vehicle")),
                           ("wind", bucket_wind), ("stream rates", lambda p: p.get("rates")),
                           ("ESC", lambda p: p.get("esc")), ("cage", lambda p: p.get("cage"))):
            groups: dict[str, list[dict]] = defaultdict(list)
            for r in rs:
                groups[str(key(r.get("params") or {}))].append(r)
            cells = ", ".join(f"{g} {sum(bool(r.get('success')) for r in v)}/{len(v)}" for g, v in sorted(groups.items()))
            lines.append(f"- by {title}: {cells}")
        unsafe = [r for r in rs if not safe(r)]
        if unsafe:
            lines += ["", "Unsafe runs:"]
            lines += [f"- {r['id']}: tilt {r.get('max_tilt_deg')} deg, floor contact {r.get('floor_contact_after_takeoff')}"
                      for r in unsafe]
        fails = [r for r in rs if not r.get("success")]
        classes = Counter(failure_class(r) for r in fails)
        if classes:
            lines += ["", "Failure classes:"]
            for c, k in classes.most_common():
                ids = [r["id"].split("__")[0] for r in fails if failure_class(r) == c]
                lines.append(f"- {k} x {c}: {', '.join(ids[:8])}{' ...' if len(ids) > 8 else ''}")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("out", type=Path, help="companion sweep output directory")
    ap.add_argument("--md", type=Path, help="also write the report to this file")
    a = ap.parse_args(argv)
    text = report(load_rows(a.out))
    print(text)
    if a.md:
        a.md.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
