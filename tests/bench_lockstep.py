"""Lockstep pacing under load: blocking waits against busy-polling, idle and with CPU hogs.

    python tests/bench_lockstep.py [--scenario missions/hover.yaml] [--repeats 2] [--hogs 2]

For each load (idle, ``--hogs`` processes running ``while True: pass``) and each way of waiting
(``block``: both sides sleep in the kernel until a datagram arrives; ``spin``: the shim polls
1 ms with sched_yield before sleeping and the companion spins its event loop, as before issue 12)
or ``shim-spin`` (the shim polls 200 us, the companion blocks)
it flies the scenario in lockstep ``--repeats`` times and reports the wall time, the shim's
lockstep figures (timeouts, resends, share of wall time spent waiting for the companion) and
whether the outcome is the one of the first idle blocking run (report.json without wall-clock
keys). Prints a table and writes ``OUT/bench_lockstep.json``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.config import CompanionConfig, load_scenario  # noqa: E402
from companion.evaluation.sim import SimOptions, run_sim  # noqa: E402

WALL_KEYS = {"wall_time_s", "realtime_factor", "companion_tick_us"}


def shim_exit(run_dir: Path) -> dict:
    for line in (run_dir / "shim_events.jsonl").read_text().splitlines():
        ev = json.loads(line)
        if ev["event"] == "shim_exit":
            return ev
    return {}


MODES = {"block": {"busy_poll": False}, "spin": {"busy_poll": True}, "shim-spin": {"shim_spin_wait_us": 200.0}}


def fly(scenario_path: Path, out: Path, mode: str) -> dict:
    scenario, vehicle = load_scenario(scenario_path)
    t0 = time.perf_counter()
    r = asyncio.run(run_sim(SimOptions(scenario_path, out, quiet=True, **MODES[mode]), scenario, vehicle,
                            CompanionConfig()))
    wall = time.perf_counter() - t0
    ex = shim_exit(out)
    return {"wall_s": round(wall, 2), "sim_s": r["sim_time_s"], "success": r["success"],
            "tick_p99_us": r["companion_tick_us"]["p99"],
            "lockstep_timeouts": ex.get("lockstep_timeouts"), "lockstep_resends": ex.get("lockstep_resends"),
            "shim_wait_fraction": round(ex.get("lockstep_wait_s", 0.0) / max(ex.get("wall_time_s", 1.0), 1e-9), 3),
            "outcome": {k: v for k, v in r.items() if k not in WALL_KEYS}}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=ROOT / "missions" / "hover.yaml")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--hogs", type=int, default=2)
    p.add_argument("--out", type=Path, default=ROOT / "runs" / "bench_lockstep")
    args = p.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rows, reference = [], None
    for load in ("idle", f"{args.hogs} hogs"):
        hogs = [] if load == "idle" else [subprocess.Popen([sys.executable, "-c", "while True: pass"])
                                          for _ in range(args.hogs)]
        try:
            for mode in MODES:
                for i in range(args.repeats):
                    run = fly(args.scenario, args.out / f"{load.replace(' ', '_')}_{mode}_{i}", mode)
                    if reference is None:
                        reference = run["outcome"]
                    run["same_outcome"] = run.pop("outcome") == reference
                    rows.append({"load": load, "mode": mode, **run})
                    print(json.dumps(rows[-1]), flush=True)
        finally:
            for h in hogs:
                h.kill()
                h.wait()
    print(f"\n{'load':<8} {'mode':<6} {'wall s (median)':>16} {'sim/wall':>9} {'timeouts':>9} {'resends':>8} "
          f"{'same outcome':>13}")
    for load in dict.fromkeys(r["load"] for r in rows):
        for mode in MODES:
            sel = [r for r in rows if r["load"] == load and r["mode"] == mode]
            wall = statistics.median(r["wall_s"] for r in sel)
            print(f"{load:<8} {mode:<6} {wall:>16.2f} {sel[0]['sim_s'] / wall:>9.2f} "
                  f"{sum(r['lockstep_timeouts'] or 0 for r in sel):>9} {sum(r['lockstep_resends'] or 0 for r in sel):>8} "
                  f"{sum(r['same_outcome'] for r in sel):>10}/{len(sel)}")
    (args.out / "bench_lockstep.json").write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
