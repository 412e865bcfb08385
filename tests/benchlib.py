"""Shared pieces of the benchmark scripts (tests/bench_contact.py, tests/bench_mission.py).

Not a test module (pytest collects test_*.py only).
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path
from typing import Any, Callable


def run_job(job: dict[str, Any], keep: tuple[str, ...],
            extra: Callable[[dict[str, Any], dict[str, Any], dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Fly one scenario (``job``: scenario, group, controller, seed, out, path) in this process and
    return a row of the report's ``keep`` keys plus ``extra(row, report, job)``; never raises: a
    crash becomes a row with ok=False and its error."""
    row: dict[str, Any] = {k: job[k] for k in ("scenario", "group", "controller", "seed", "out")}
    t0 = time.perf_counter()
    try:
        import asyncio

        from companion.config import CompanionConfig, load_scenario
        from companion.sim import SimOptions, run_sim

        path = Path(job["path"])
        sc, veh = load_scenario(path)
        opts = SimOptions(path, Path(job["out"]), controller=job["controller"], seed=job["seed"], quiet=True)
        rep = asyncio.run(run_sim(opts, sc, veh, CompanionConfig()))
        row.update({k: rep.get(k) for k in keep})
        row["contacts"] = len([c for c in rep.get("contacts", []) if c["obstacle"] != "floor"])
        if extra is not None:
            extra(row, rep, job)
        row["ok"] = True
        row["error"] = None
    except BaseException as e:  # noqa: BLE001 - a crash is a result
        row["ok"] = False
        row["error"] = f"{type(e).__name__}: {e}"
        row["traceback"] = traceback.format_exc(limit=8)
    row["job_wall_s"] = round(time.perf_counter() - t0, 2)
    return row


def pct(xs: list[float], q: float) -> float | None:
    """The q-th percentile (linear interpolation) of ``xs``, rounded; None when empty."""
    if not xs:
        return None
    xs = sorted(xs)
    k = (len(xs) - 1) * q / 100.0
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return round(xs[lo] + (xs[hi] - xs[lo]) * (k - lo), 4)
