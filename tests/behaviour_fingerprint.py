"""Behaviour fingerprint of lockstep runs: shows a refactoring changed nothing the vehicle does.

Not a pytest test. Flies a few scenarios in lockstep (``companion sim``) and prints, per scenario, a
SHA-256 of the simulator's ground truth (every physics row up to the FC time of the mission's end,
written by the shim, not by the companion) and of the companion's events (kind, FC time and data;
wall-clock fields left out). Two trees give the same fingerprints when the vehicle flew the same
trajectory bit for bit and the companion took the same decisions at the same FC times.

    python tests/behaviour_fingerprint.py --out /tmp/fp_new               # this tree
    PYTHONPATH=/path/to/old python tests/behaviour_fingerprint.py --out /tmp/fp_old
    python tests/behaviour_fingerprint.py --compare /tmp/fp_old/fingerprints.json /tmp/fp_new/fingerprints.json
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = [  # the full mission with slide and wall end, an oblique impact, a graze, a short free flight
    "missions/thesis_full_mission.yaml",
    "missions/contact/impact_v10_i60.yaml",
    "missions/contact/thesis_graze.yaml",
    "missions/short_hop.yaml",
]
WALL_FIELDS = {"wall_s", "wall_time_s", "tick_us", "elapsed_s", "realtime_factor", "out_dir", "cpu_s", "t_wall_s"}
END_KINDS = ("mission_complete", "run_end", "failsafe")


def _strip(d):
    if isinstance(d, dict):
        return {k: _strip(v) for k, v in sorted(d.items()) if k not in WALL_FIELDS}
    if isinstance(d, list):
        return [_strip(v) for v in d]
    return d


def fingerprint(run: Path) -> dict:
    events = [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines() if line.strip()]
    t_end = None
    for e in events:
        if e.get("kind") in END_KINDS:
            t_end = float(e["t_fc_s"])
            break
    kept = [_strip(e) for e in events if t_end is None or float(e["t_fc_s"]) <= t_end]
    # link artefacts, not decisions: a lockstep resend on a loaded machine duplicates an IMU datagram,
    # which the companion drops and reports (time_rejected); the end-of-run summaries
    kept = [e for e in kept if e.get("kind") not in ("run_end", "tlog", "link_stats", "time_rejected")]
    meta = json.loads((run / "groundtruth.json").read_text())
    gt = np.fromfile(run / "groundtruth.f64", dtype="<f8").reshape(-1, len(meta["columns"]))
    if t_end is not None:
        gt = gt[gt[:, 0] <= t_end + 1e-9]
    return {"t_end_fc_s": t_end, "groundtruth_rows": int(gt.shape[0]),
            "groundtruth_sha256": hashlib.sha256(np.ascontiguousarray(gt).tobytes()).hexdigest(),
            "events": len(kept),
            "events_sha256": hashlib.sha256(json.dumps(kept, sort_keys=True).encode()).hexdigest()}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path)
    ap.add_argument("--scenarios", nargs="+", default=SCENARIOS)
    ap.add_argument("--compare", nargs=2, type=Path)
    a = ap.parse_args()
    if a.compare:
        x, y = (json.loads(p.read_text()) for p in a.compare)
        same = True
        for k in sorted(set(x) | set(y)):
            ok = x.get(k) == y.get(k)
            same &= ok
            print(f"{'same' if ok else 'DIFFERENT'}  {k}")
            if not ok:
                print(f"    {x.get(k)}\n    {y.get(k)}")
        return 0 if same else 1
    a.out.mkdir(parents=True, exist_ok=True)
    fps = {}
    for s in a.scenarios:
        run = a.out / Path(s).stem
        cmd = [str(Path(sys.executable).parent / "companion"), "sim", str(ROOT / s), "--out", str(run), "--quiet"]
        subprocess.run(cmd, check=False, env=os.environ.copy(), stdout=subprocess.DEVNULL)
        fps[s] = fingerprint(run)
        print(s, fps[s], flush=True)
    (a.out / "fingerprints.json").write_text(json.dumps(fps, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
