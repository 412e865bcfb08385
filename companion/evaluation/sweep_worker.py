"""One sweep job in a pool worker: flying it (``companion sim`` in-process), its timeout and stop,
its result row (written atomically, read back to resume). See :mod:`companion.evaluation.sweep`."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Callable, Iterator


from companion.config import load_companion_config, load_scenario
from companion.evaluation.sweep_suite import (
    COMPANION_RESULT,
    HARD_TIMEOUT_GRACE_S,
    LIFTOFF_HEIGHT_M,
    POLL_S,
    REPORT_KEYS,
    ROW_KEYS,
    TILT_LIMIT_DEG,
    WORKER_PID,
)


# --------------------------------------------------------------------------- one job (in a worker)


class JobStopped(Exception):
    """The job was stopped from outside: ``reason`` is ``interrupted`` or ``timeout after N s``."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


Check = Callable[[], None]  # raises JobStopped when the job must stop
Runner = Callable[[dict[str, Any], Check], dict[str, Any]]  # (job, check) -> report dict

_STOP: Any = None  # the pool's stop event, set in each worker by _worker_init


def _worker_init(stop_event: Any) -> None:
    global _STOP
    _STOP = stop_event
    with contextlib.suppress(OSError):
        os.setpgrp()  # own process group (with its shims): a terminal Ctrl-C reaches only the parent


def fly(job: dict[str, Any], check: Check) -> dict[str, Any]:
    """The default runner: ``companion sim`` in this process (the shim is its child process). The
    returned report also carries ``flight_time_s`` from the ground truth."""
    from companion.evaluation.sim import SimOptions, run_sim

    path = Path(job["path"])
    scenario, vehicle = load_scenario(path)
    cfg = load_companion_config(job.get("companion_config"))
    opts = SimOptions(path, Path(job["run_dir"]), controller=job["controller"], seed=job["seed"], quiet=True)

    async def _run() -> dict[str, Any]:
        task = asyncio.ensure_future(run_sim(opts, scenario, vehicle, cfg))
        while True:
            done, _ = await asyncio.wait({task}, timeout=POLL_S)
            if done:
                return task.result()
            try:
                check()
            except JobStopped:
                task.cancel()  # run_sim stops the shim and still writes report.json
                with contextlib.suppress(asyncio.CancelledError):
                    await task
                raise

    report = asyncio.run(_run())
    report["flight_time_s"] = flight_time_s(Path(job["run_dir"]), vehicle.cage)
    return report


def flight_time_s(run_dir: Path, cage: Any) -> float | None:
    """Ground truth: end of the run minus the first lift-off (cage bottom > 5 cm above the floor)."""
    try:
        import numpy as np

        from sitl_shim.physics.groundtruth import read_groundtruth

        gt = read_groundtruth(run_dir)
        t = gt["t_s"]
        if len(t) == 0:
            return 0.0
        height = -(gt["p_d"] + cage.center_m[2] + cage.size_m[2] / 2.0)
        lifted = np.flatnonzero(height > LIFTOFF_HEIGHT_M)
        return round(float(t[-1] - t[lifted[0]]), 3) if lifted.size else 0.0
    except (OSError, ValueError, KeyError):
        return None


@contextlib.contextmanager
def _fd_redirect(path: Path) -> Iterator[None]:
    """Send this process's stdout/stderr (fds 1 and 2, so C-level output too) to ``path``."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(path, "ab") as f:
        os.dup2(f.fileno(), 1)
        os.dup2(f.fileno(), 2)
    try:
        yield
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        os.close(saved[0])
        os.close(saved[1])


def _base_row(job: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {k: None for k in ROW_KEYS}
    row.update(id=job["id"], scenario=job["scenario"], seed=job["seed"], controller=job["controller"],
               params=dict(job["params"]), run_dir=job["run_dir"], scenario_file=job["path"],
               success_criterion=job["success_criterion"], inputs=job["inputs"], ok=False, success=False)
    return row


def failure_row(job: dict[str, Any], error: str, tb: str | None = None) -> dict[str, Any]:
    row = _base_row(job)
    row.update(ok=False, error=error, traceback=tb)
    return row


def judge_success(row: dict[str, Any], criterion: str) -> bool:
    if not row.get("ok"):
        return False
    if criterion in ("safe", "recovered", "detected"):
        safe = bool((row.get("max_tilt_deg") if row.get("max_tilt_deg") is not None else math.inf) < TILT_LIMIT_DEG
                    and not row.get("floor_contact_after_takeoff") and row.get("airborne_at_end"))
        if criterion == "detected":  # every true contact (a scripted push) found, nothing else
            return safe and row.get("detection_time_s") is not None and row.get("missed_detections") == 0 \
                and row.get("false_positives") == 0
        return safe and (criterion == "safe" or row.get("recovery_time_s") is not None)
    return bool(row.get("report_success"))


def row_from_report(job: dict[str, Any], rep: dict[str, Any]) -> dict[str, Any]:
    row = _base_row(job)
    row.update({k: rep.get(k) for k in REPORT_KEYS})
    row["report_success"] = bool(rep.get("success"))
    ests = [w for w in (rep.get("wall_estimates") or []) if isinstance(w, dict)]
    yaw = [abs(w["yaw_error_deg"]) for w in ests if w.get("yaw_error_deg") is not None]
    off = [abs(w["offset_error_m"]) for w in ests if w.get("offset_error_m") is not None]
    row.update(wall_yaw_errors_deg=yaw, wall_offset_errors_m=off, wall_yaw_error_deg=max(yaw) if yaw else None,
               wall_offset_error_m=max(off) if off else None)
    row["contacts"] = len([c for c in (rep.get("contacts") or []) if c.get("obstacle") != "floor"])
    row["phases"] = [p.get("name") for p in (rep.get("phases") or [])]
    row["flight_time_s"] = rep.get("flight_time_s")
    reason = str(rep.get("companion_end_reason") or "")
    if reason.startswith("shim exited early"):  # the simulator crashed: not a result
        row.update(ok=False, error=reason)
        row.update({k: None for k in REPORT_KEYS if k not in ("companion_end_reason",)})
    else:
        row.update(ok=True, error=None)
    row["success"] = judge_success(row, job["success_criterion"])
    return row


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_result(row: dict[str, Any]) -> None:
    _atomic_write(Path(row["run_dir"]) / "result.json", json.dumps(row, indent=1))


def _hard_timeout(job: dict[str, Any]) -> None:
    """Watchdog thread: the run ignored its cancellation; record the failure and end the worker."""
    with contextlib.suppress(BaseException):
        write_result(failure_row(job, f"timeout after {job['timeout_s']:g} s (run did not stop; worker killed)"))
    os._exit(70)


def run_in_worker(job: dict[str, Any], runner: Runner | None = None) -> dict[str, Any]:
    """One job in a pool worker; never raises. Writes the row to result.json unless interrupted
    (``row["interrupted"]``: the job did not finish and is run again next time)."""
    runner = runner or fly
    t0 = time.perf_counter()
    run_dir = Path(job["run_dir"])
    interrupted = False
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("result.json", COMPANION_RESULT):
            (run_dir / stale).unlink(missing_ok=True)
        (run_dir / WORKER_PID).write_text(f"{os.getpid()}\n")
    except OSError as e:
        row = failure_row(job, f"cannot create the run directory: {e}")
        row["job_wall_s"] = 0.0
        return row
    deadline = time.monotonic() + job["timeout_s"]

    def check() -> None:
        if _STOP is not None and _STOP.is_set():
            raise JobStopped("interrupted")
        if time.monotonic() > deadline:
            raise JobStopped(f"timeout after {job['timeout_s']:g} s")

    watchdog = threading.Timer(job["timeout_s"] + job.get("hard_grace_s", HARD_TIMEOUT_GRACE_S), _hard_timeout,
                               args=(job,))
    watchdog.daemon = True
    watchdog.start()
    try:
        with _fd_redirect(run_dir / "sweep_job.log"):
            try:
                row = row_from_report(job, runner(job, check))
            except JobStopped as e:
                interrupted = e.reason == "interrupted"
                row = failure_row(job, e.reason)
            except KeyboardInterrupt:
                interrupted = True
                row = failure_row(job, "interrupted")
            except BaseException as e:  # noqa: BLE001 - a crash is a result
                row = failure_row(job, f"{type(e).__name__}: {e}", traceback.format_exc(limit=12))
                print(row["traceback"], file=sys.stderr)
    finally:
        watchdog.cancel()
    if not row.get("ok") and _STOP is not None and _STOP.is_set():
        interrupted = True  # it failed while the sweep was stopping (e.g. its shim got the Ctrl-C): fly it again
    row["job_wall_s"] = round(time.perf_counter() - t0, 2)
    with contextlib.suppress(OSError):  # the companion app's own result.json: keep it beside the row
        os.replace(run_dir / "result.json", run_dir / COMPANION_RESULT)
    if interrupted:
        row["interrupted"] = True
    else:
        with contextlib.suppress(OSError):
            write_result(row)
    with contextlib.suppress(OSError):
        (run_dir / WORKER_PID).unlink(missing_ok=True)
    return row


def load_result(job: dict[str, Any], rerun_failed: bool = False) -> dict[str, Any] | None:
    """The job's earlier row if its result.json matches the job (inputs, seed, controller)."""
    try:
        row = json.loads((Path(job["run_dir"]) / "result.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(row, dict) or row.get("interrupted") or row.get("error") == "interrupted":
        return None  # an interrupted run is not a result: flown again
    if (row.get("inputs") != job["inputs"] or row.get("seed") != job["seed"]
            or row.get("controller") != job["controller"] or row.get("scenario") != job["scenario"]):
        return None
    if rerun_failed and not row.get("ok"):
        return None
    # what the suite says about the job may have changed without a new run
    row.update(params=dict(job["params"]), run_dir=job["run_dir"], scenario_file=job["path"], id=job["id"],
               success_criterion=job["success_criterion"])
    row["success"] = judge_success(row, job["success_criterion"])
    return row


