"""Shared pieces of the benchmark scripts (tests/bench_contact.py, tests/bench_mission.py).

Not a test module (pytest collects test_*.py only). The flying and the statistics are
``companion sweep``'s (companion/evaluation/sweep.py: :func:`~companion.evaluation.sweep.fly`, :func:`~companion.evaluation.sweep.pct`,
:func:`~companion.evaluation.sweep.stats`); ``companion sweep missions/suites/*.yaml`` is the general tool,
these scripts keep their own groups and tables.
"""

from __future__ import annotations

import time
import traceback
from typing import Any, Callable

from companion.evaluation.sweep import fly, pct, stats  # noqa: F401 - pct and stats are used by the bench scripts


def run_job(job: dict[str, Any], keep: tuple[str, ...],
            extra: Callable[[dict[str, Any], dict[str, Any], dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Fly one scenario (``job``: scenario, group, controller, seed, out, path, optional
    companion_config: a companion settings file) in this process and
    return a row of the report's ``keep`` keys plus ``extra(row, report, job)``; never raises: a
    crash becomes a row with ok=False and its error."""
    row: dict[str, Any] = {k: job[k] for k in ("scenario", "group", "controller", "seed", "out")}
    t0 = time.perf_counter()
    try:
        rep = fly({"path": job["path"], "run_dir": job["out"], "controller": job["controller"], "seed": job["seed"],
                   "companion_config": job.get("companion_config")}, lambda: None)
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
