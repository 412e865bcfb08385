"""``companion sweep SUITE``: fly every (scenario, seed, controller) of a suite and summarize.

    companion sweep missions/suites/smoke.yaml [--out DIR] [--jobs N] [--controller contact|baseline|both]
                    [--seeds 1-20 | --seeds 1 2 3] [--timeout S] [--rerun-failed] [--no-progress]

Suite file (YAML, validated like the scenario files: unknown keys rejected, one-line
``FILE: FIELD: problem`` errors, scenario paths relative to the suite file and checked to exist,
every scenario file loaded and validated before anything flies)::

    name: sweep                        # [A-Za-z0-9_.-]+, the default output directory runs/<name>
    description: "..."
    seeds: [1, 2, 3]                   # default seeds (ints 0 .. 2**32-1, unique)
    controller: both                   # contact | baseline | both (default contact)
    companion_config: ../../config/companion.yaml   # optional companion settings for every run
    timeout_s: 300                     # optional per-run wall-clock limit (default 120 s + 2 x time limit)
    scenarios:
      - path: ../contact/impact_v10_i30.yaml
        name: impact_v10_i30           # optional, default the file stem; unique in the suite
        params: {speed_m_s: 1.0, incidence_deg: 30, obstacle: wall}   # numbers/strings for plot axes
        seeds: [1]                     # optional override of the suite's seeds
        success: report                # report | safe | recovered (see below)

``success`` says what a successful run is: ``report`` is report.json's ``success`` (mission
completed, tilt <= 45 deg, no floor contact after take-off). ``safe`` is for scenarios that cannot
be completed by design (a wall too long to pass in the time limit; tests/bench_mission.py's rule
for the ``longwall_*`` cases): the run did not crash, tilt stayed below 45 deg, no floor contact
after take-off, airborne at the end. ``recovered`` is for the impact scenarios (contact policy
``hold``, the waypoint lies beyond the obstacle): safe, and the vehicle recovered after the first
contact (report.json's ``recovery_time_s``: tilt < 5 deg and |omega| < 10 deg/s held for 0.5 s).

Execution. Jobs run on a local ``ProcessPoolExecutor`` (spawn context, ``--jobs`` workers, default
``os.cpu_count()``), each job flying ``companion sim`` *in-process* in a worker (``run_sim``, as
tests/benchlib.run_job did) while the sim itself starts its shim subprocess. In-process rather than
one ``companion sim`` subprocess per job because the workers are reused: importing the companion
(numpy, scipy, pymavlink, pydantic) costs about 0.9 s of CPU per interpreter, 15-25 % of a typical
4-6 s run, and the worker gets the report and an exception's traceback directly. What a subprocess
would give, we get otherwise: a per-run wall-clock timeout cancels the run's asyncio task (the
sim's cancellation path stops the shim and still writes report.json), a watchdog thread
``os._exit``s a worker whose run ignores the cancellation (after writing the failure row), and a
dead worker (``BrokenProcessPool``) is recorded as a failure row, the pool restarted and the jobs
that were merely running beside it flown again. Which job a dead worker was flying is known from
its pid (``sweep_worker.pid`` in the run directory while the job runs) and its exit code: killed by
a signal (``kill -9``, the OOM killer, a segfault): a failure row at once, naming the signal;
exited otherwise: one more try, then a failure row; terminated by the executor because another
worker died (SIGTERM), or not started yet: flown again (at most ``MAX_BYSTANDER_REQUEUES`` times). Each worker is its own process group, so a
terminal Ctrl-C reaches only this process, which then stops the pool cleanly (the workers cancel
their runs, the shims are stopped by the sims), writes the summary of what finished and exits
with 130. Note on a 2-core machine: each sim is a lockstep pair of processes, so ``--jobs 2``
already saturates it.

Output, under DIR (default runs/<suite name>)::

    suite.yaml                             copy of the suite file
    runs/<scenario>__<controller>__s<seed>/   the run directory of ``companion sim`` plus
        result.json                        the job's row (written atomically when the job ends)
        companion_result.json              the companion app's own result.json, moved aside for the row
        sweep_job.log                      the job's stdout/stderr in the worker
    summary.json, summary.md               rewritten after every job

Resumable: a job whose result.json exists and matches (same scenario, vehicle and companion-config
file hashes, same code (``code_sha256``: the companion and sitl_shim sources), seed, controller) is
not flown again; a crashed job's failure row counts as finished
unless ``--rerun-failed``. An interrupted job (Ctrl-C, SIGTERM) stores no row, also when it failed
because of the interruption (its shim got the signal too, or it failed while the sweep was
stopping), so the next invocation flies it again. A run that crashes (exception, shim died, timeout, worker died) is a
failure row (``ok: false`` with ``error``), never dropped; its metrics are null.

summary.json::

    {"suite", "suite_file", "description", "machine": {cpu_count, python, platform, ...}, "jobs" (--jobs),
     "workers" (pool size: at most the jobs left to fly), "wall_time_s" (this invocation), "controllers",
     "interrupted", "jobs_total", "jobs_finished",
     "throughput": {runs_executed, runs_reused, sim_time_executed_s, sim_seconds_per_wall_second,
                    runs_per_minute} (this invocation),
     "invocations": [every invocation into DIR, oldest first: started, controllers, jobs, workers,
                     wall_time_s, runs_executed, sim_time_executed_s, interrupted] (a resumed or
                     re-summarized sweep keeps the timing of the runs that flew earlier),
     "rows": [one per job, in suite order: ROW_KEYS below],
     "scenarios": [per scenario: scenario, scenario_file, params, seeds, success_criterion,
                   "contact": {...} | null, "baseline": {...} | null (see scenario_row)],
     "aggregates": {"contact": {...}, "baseline": {...}} (see aggregate; null if not in the sweep),
     "failures": [{id, scenario, controller, seed, error}]}

Row (per job): ``scenario``, ``seed``, ``controller``, ``params``, ``ok``, ``error``, ``run_dir``
(absolute), the report.json scalars (``mission_completed``, ``detection_latency_ms``,
``false_positives``, ``peak_tilt_deg_after_contact``, ``recovery_time_s``, ``max_tilt_deg``,
``contact_normal_error_deg``, ``force_rmse_n``, ``max_cross_track_after_resume_m``,
``sim_time_s``, ``wall_time_s``, ``realtime_factor``, ``resumed``, ...), ``success`` (by the
scenario's success criterion; ``report_success`` is report.json's own), ``wall_yaw_error_deg`` and
``wall_offset_error_m`` (max |error| over the report's wall_estimates, null without one; every
estimate's error in ``wall_yaw_errors_deg``/``wall_offset_errors_m``), ``flight_time_s`` (ground
truth: end of run minus the first lift-off, the cage bottom 5 cm above the floor), and
bookkeeping (``id``, ``scenario_file``, ``inputs`` hashes, ``job_wall_s``, ``traceback``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import hashlib
import json
import math
import multiprocessing as mp
import os
import platform
import re
import shutil
import signal
import sys
import threading
import time
import traceback
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Annotated, Any, Callable, Iterator, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from companion.config import ConfigError, load_companion_config, load_scenario, parse_model, read_yaml, scenario_vehicle_path

CONTROLLERS = ("contact", "baseline")
TILT_LIMIT_DEG = 45.0  # report.TILT_LIMIT_DEG (not imported: the report pulls in numpy at parse time)
LIFTOFF_HEIGHT_M = 0.05  # report.LIFTOFF_HEIGHT_M
DEFAULT_TIMEOUT_BASE_S = 120.0
DEFAULT_TIMEOUT_PER_LIMIT = 2.0  # wall seconds per second of the scenario's time limit (0.5x real time)
HARD_TIMEOUT_GRACE_S = 60.0  # after the timeout, a worker whose run did not stop exits
POLL_S = 0.2
STOP_GRACE_S = 30.0  # Ctrl-C: how long to wait for the running jobs to stop
EXIT_OK, EXIT_FAILED_JOBS, EXIT_CONFIG, EXIT_INTERRUPTED = 0, 1, 2, 130
NAME_RE = r"^[A-Za-z0-9_.-]+$"
COMPANION_RESULT = "companion_result.json"  # where the app's result.json goes: result.json is the sweep's row
WORKER_PID = "sweep_worker.pid"  # the pid of the worker flying the job (which job a dead worker took with it)
MAX_BYSTANDER_REQUEUES = 3  # a job torn down with a broken pool (another worker died) is flown again this often

# report.json scalars copied into every row (null in a failure row)
REPORT_KEYS = ("mission_completed", "detection_time_s", "detection_latency_ms", "missed_detections",
               "false_positives", "peak_tilt_deg_after_contact", "recovery_time_s", "max_tilt_deg",
               "contact_normal_error_deg", "contact_point_error_m", "force_rmse_n", "force_rmse_rel",
               "torque_rmse_nm", "force_rmse_free_n", "max_cross_track_after_resume_m", "sim_time_s", "wall_time_s",
               "realtime_factor", "resumed", "final_position_error_m", "max_tracking_error_m",
               "rms_tracking_error_m", "floor_contact_after_takeoff", "airborne_at_end", "companion_end_reason",
               "companion_final_phase")
ROW_KEYS = ("id", "scenario", "seed", "controller", "params", "ok", "error", "run_dir", "scenario_file",
            "success_criterion", "success", "report_success", *REPORT_KEYS, "wall_yaw_error_deg",
            "wall_offset_error_m", "wall_yaw_errors_deg", "wall_offset_errors_m", "contacts", "flight_time_s",
            "phases", "inputs", "job_wall_s", "traceback")


# --------------------------------------------------------------------------- suite file


def _param_value(v: Any) -> Any:
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ValueError(f"must be a number or a string, got {type(v).__name__}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


def _unique_seeds(v: list[int] | None) -> list[int] | None:
    if v is not None and len(set(v)) != len(v):
        raise ValueError(f"seeds must be unique, repeated: {sorted({s for s in v if v.count(s) > 1})}")
    return v


Seed = Annotated[int, Field(strict=True, ge=0, lt=2 ** 32)]
Seeds = Annotated[list[Seed], Field(min_length=1), AfterValidator(_unique_seeds)]
ParamValue = Annotated[Any, AfterValidator(_param_value)]


class _SuiteModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SuiteScenario(_SuiteModel):
    path: str
    name: Annotated[str, Field(pattern=NAME_RE)] | None = None
    params: dict[str, ParamValue] = {}
    seeds: Seeds | None = None
    success: Literal["report", "safe", "recovered"] = "report"


class Suite(_SuiteModel):
    name: Annotated[str, Field(pattern=NAME_RE)]
    description: str = ""
    seeds: Seeds
    controller: Literal["contact", "baseline", "both"] = "contact"
    companion_config: str | None = None
    timeout_s: Annotated[float, Field(gt=0.0)] | None = None
    scenarios: Annotated[list[SuiteScenario], Field(min_length=1)]


class LoadedScenario(BaseModel):
    """A suite scenario with its path resolved and its file validated."""

    model_config = ConfigDict(frozen=True)
    name: str
    path: Path
    params: dict[str, Any]
    seeds: list[int]
    success: str
    time_limit_s: float
    inputs: dict[str, str | None]


class LoadedSuite(BaseModel):
    model_config = ConfigDict(frozen=True)
    file: Path
    suite: Suite
    scenarios: list[LoadedScenario]
    companion_config: Path | None


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_sha256() -> str:
    """Fingerprint of the flight and simulator code (every .py of ``companion``, ``sitl_shim`` and
    ``scenario_schema``):
    part of a job's inputs, so a sweep re-run after a code change flies again instead of reusing
    results of the old code."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for pkg in ("companion", "sitl_shim", "scenario_schema"):
        for p in sorted((root / pkg).rglob("*.py")):
            h.update(p.relative_to(root).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def _resolve(base: Path, rel: str) -> Path:
    p = Path(rel)
    return p if p.is_absolute() else (base.parent / p).resolve()


def load_suite(path: str | Path) -> LoadedSuite:
    """Read and validate a suite file; every scenario file (and its vehicle) is loaded too, so a bad
    input stops the sweep before anything flies. Raises ConfigError ``FILE: FIELD: problem``."""
    path = Path(path)
    suite: Suite = parse_model(Suite, read_yaml(path), str(path))
    cfg_path = None
    cfg_hash = None
    if suite.companion_config is not None:
        cfg_path = _resolve(path, suite.companion_config)
        if not cfg_path.is_file():
            raise ConfigError(f"{path}: companion_config: file not found: {suite.companion_config} "
                              f"(looked for {cfg_path})")
        load_companion_config(cfg_path)
        cfg_hash = _sha256(cfg_path)
    loaded: list[LoadedScenario] = []
    seen: dict[str, int] = {}
    code = code_sha256()
    for i, sc in enumerate(suite.scenarios):
        spath = _resolve(path, sc.path)
        if not spath.is_file():
            raise ConfigError(f"{path}: scenarios[{i}].path: file not found: {sc.path} (looked for {spath})")
        name = sc.name or spath.stem
        if not re.match(NAME_RE, name):
            raise ConfigError(f"{path}: scenarios[{i}].name: {name!r} is not a valid run name; set name: "
                              f"(letters, digits, _ . -)")
        if name in seen:
            raise ConfigError(f"{path}: scenarios[{i}].name: duplicate scenario name {name!r} (also "
                              f"scenarios[{seen[name]}]); set a distinct name:")
        seen[name] = i
        scenario, _vehicle = load_scenario(spath)  # ConfigError names the scenario (or vehicle) file
        loaded.append(LoadedScenario(
            name=name, path=spath, params=dict(sc.params), seeds=list(sc.seeds or suite.seeds), success=sc.success,
            time_limit_s=scenario.sim.time_limit_s,
            inputs={"scenario_sha256": _sha256(spath),
                    "vehicle_sha256": _sha256(scenario_vehicle_path(spath, scenario)),
                    "config_sha256": cfg_hash, "code_sha256": code}))
    return LoadedSuite(file=path.resolve(), suite=suite, scenarios=loaded, companion_config=cfg_path)


def parse_seeds(items: list[str]) -> list[int]:
    """``--seeds`` values: ints, comma lists and inclusive ranges (``1-20``, ``1..20``)."""
    out: list[int] = []
    for item in items:
        for part in item.split(","):
            part = part.strip()
            if not part:
                continue
            m = re.fullmatch(r"(\d+)(?:-|\.\.)(\d+)", part)
            if m:
                a, b = int(m.group(1)), int(m.group(2))
                if b < a:
                    raise argparse.ArgumentTypeError(f"empty seed range {part!r}")
                out.extend(range(a, b + 1))
            elif part.isdigit():
                out.append(int(part))
            else:
                raise argparse.ArgumentTypeError(f"expected seeds like 1 2 3, 1,2,3 or 1-20, got {part!r}")
    if not out:
        raise argparse.ArgumentTypeError("no seeds given")
    if any(s >= 2 ** 32 for s in out):
        raise argparse.ArgumentTypeError("seeds must be below 2**32")
    return list(dict.fromkeys(out))


def make_jobs(ls: LoadedSuite, out: Path, *, controllers: list[str], seeds: list[int] | None = None,
              timeout_s: float | None = None, hard_grace_s: float = HARD_TIMEOUT_GRACE_S) -> list[dict[str, Any]]:
    """Every (scenario, seed, controller) in suite order: per scenario, per controller, per seed."""
    jobs = []
    runs = (out / "runs").resolve()
    for sc in ls.scenarios:
        limit = timeout_s or ls.suite.timeout_s or DEFAULT_TIMEOUT_BASE_S + DEFAULT_TIMEOUT_PER_LIMIT * sc.time_limit_s
        for ctl in controllers:
            for seed in (seeds or sc.seeds):
                jid = f"{sc.name}__{ctl}__s{seed}"
                jobs.append({"id": jid, "scenario": sc.name, "path": str(sc.path), "seed": seed, "controller": ctl,
                             "params": sc.params, "success_criterion": sc.success, "run_dir": str(runs / jid),
                             "timeout_s": float(limit), "hard_grace_s": float(hard_grace_s), "inputs": sc.inputs,
                             "companion_config": str(ls.companion_config) if ls.companion_config else None})
    return jobs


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
    if criterion in ("safe", "recovered"):
        safe = bool((row.get("max_tilt_deg") if row.get("max_tilt_deg") is not None else math.inf) < TILT_LIMIT_DEG
                    and not row.get("floor_contact_after_takeoff") and row.get("airborne_at_end"))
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


def summary_markdown(s: dict[str, Any]) -> str:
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
    lines += [
        "",
        "## Per controller",
        "",
    ]
    ctls = s["controllers"]
    ag = s["aggregates"]
    metric_rows = [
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
    lines.append("| metric | " + " | ".join(ctls) + " |")
    lines.append("|---|" + "---|" * len(ctls))
    for label, fn in metric_rows:
        lines.append(f"| {label} | " + " | ".join(fn(ag[c]) for c in ctls) + " |")
    lines += ["", "## Per scenario", "",
              "Per controller: successes/runs, detection latency ms, peak tilt deg, recovery s, wall yaw error deg, "
              "wall offset error m, cross-track after resume m, false positives (median / max over seeds).", ""]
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
    if s["failures"]:
        lines += ["", "## Crashed runs", ""]
        for f in s["failures"]:
            lines.append(f"- `{f['id']}`: {f['error']}")
    return "\n".join(lines) + "\n"


def write_summary(out: Path, summary: dict[str, Any]) -> None:
    _atomic_write(out / "summary.json", json.dumps(summary, indent=1))
    _atomic_write(out / "summary.md", summary_markdown(summary))


# --------------------------------------------------------------------------- the sweep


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


def _status(row: dict[str, Any]) -> str:
    if not row.get("ok"):
        return f"CRASH {row.get('error')}"
    return "success" if row.get("success") else f"fail ({row.get('companion_end_reason')})"


def _signal_groups(pids: set[int], sig: int) -> None:
    """Signal the process groups of our workers (each worker leads its own group, with its shims)."""
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, sig)


def run_sweep(suite_path: str | Path, out: Path | None = None, *, jobs: int | None = None,  # noqa: C901 (over the complexity target of 15: to split, issue 13)
              controller: str | None = None, seeds: list[int] | None = None, timeout_s: float | None = None,
              rerun_failed: bool = False, progress: bool | None = None, runner: Runner | None = None,
              log: Callable[[str], None] | None = None, hard_grace_s: float = HARD_TIMEOUT_GRACE_S) -> int:
    """Run a suite; returns the exit code (0 every job ran, 1 some crashed, 130 interrupted).
    Raises ConfigError for a bad suite. ``runner`` (a picklable module-level function, default
    :func:`fly`) flies one job; ``progress`` None shows the bar on a terminal only."""
    ls = load_suite(suite_path)
    ctl = controller or ls.suite.controller
    controllers = list(CONTROLLERS) if ctl == "both" else [ctl]
    out = Path(out) if out is not None else Path("runs") / ls.suite.name
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.suppress(shutil.SameFileError):
        shutil.copyfile(ls.file, out / "suite.yaml")
    all_jobs = make_jobs(ls, out, controllers=controllers, seeds=seeds, timeout_s=timeout_s, hard_grace_s=hard_grace_s)
    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for j in all_jobs:
        row = load_result(j, rerun_failed)
        if row is None:
            todo.append(j)
        else:
            rows[j["id"]] = row
    earlier: list[dict[str, Any]] = []
    with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
        old_summary = json.loads((out / "summary.json").read_text())
        if old_summary.get("suite") == ls.suite.name:
            earlier = [x for x in old_summary.get("invocations") or [] if isinstance(x, dict) and x.get("runs_executed")]
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    n_jobs = max(1, jobs or os.cpu_count() or 1)
    n_workers = max(1, min(n_jobs, len(todo)))

    from tqdm import tqdm

    bar = tqdm(total=len(todo), unit="run", desc=f"sweep {ls.suite.name}", dynamic_ncols=True, smoothing=0.1,
               disable=(None if progress is None else not progress), file=sys.stderr)
    say = log or (lambda text: bar.write(text, file=sys.stderr) if not bar.disable else print(text, flush=True))
    say(f"[sweep] {ls.suite.name}: {len(all_jobs)} jobs ({len(ls.scenarios)} scenarios x seeds x "
        f"{'/'.join(controllers)}), {len(rows)} already done, {len(todo)} to fly on {n_workers} worker(s) -> {out}")
    t0 = time.perf_counter()
    executed: list[dict[str, Any]] = []
    interrupted = False

    def record(row: dict[str, Any]) -> None:
        rows[row["id"]] = row
        executed.append(row)
        bar.update(1)
        n_succ = sum(1 for r in executed if r.get("success"))
        n_crash = sum(1 for r in executed if not r.get("ok"))
        bar.set_postfix_str(f"success {n_succ}/{len(executed)}, crashed {n_crash}", refresh=False)
        say(f"[sweep] {len(executed):4d}/{len(todo)} {row['id']:<44} {_status(row)} ({_f(row.get('job_wall_s'), 1)} s)")
        write_summary(out, summarize(ls, all_jobs, rows, controllers=controllers, n_jobs=n_jobs, n_workers=n_workers,
                                     wall_time_s=time.perf_counter() - t0, executed=executed, interrupted=False,
                                     earlier=earlier, started=started))

    ctx = mp.get_context("spawn")
    stop = ctx.Event()
    pending = deque(todo)
    attempts: dict[str, int] = {}
    bystander: dict[str, int] = {}
    inflight: dict[Future, dict[str, Any]] = {}
    pids: set[int] = set()
    procs: dict[int, Any] = {}  # pid -> multiprocessing Process of every worker started (exit codes)

    def new_pool() -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_worker_init, initargs=(stop,))

    ex = new_pool() if todo else None
    try:
        while pending or inflight:
            broken = False
            while pending and len(inflight) < n_workers and not broken:
                j = pending.popleft()
                try:
                    inflight[ex.submit(run_in_worker, j, runner)] = j
                except BrokenProcessPool:
                    pending.appendleft(j)
                    broken = True
                procs.update(getattr(ex, "_processes", None) or {})
                pids.update(procs)
            if inflight and not broken:
                done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            else:
                done = set()
            for fut in done:
                j = inflight.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    broken = True
                    inflight[fut] = j  # handled below with the others that were running
                    continue
                except BaseException as e:  # noqa: BLE001 - e.g. the job could not be sent to the worker
                    row = failure_row(j, f"worker failed: {type(e).__name__}: {e}")
                    write_result(row)
                if row.get("interrupted"):
                    continue
                record(row)
            if broken:
                # every job that was running died with the pool. The one whose worker timed out left
                # its row. The one whose worker was killed by a signal (kill -9, the OOM killer, a
                # segfault) gets a failure row now; one whose worker exited otherwise gets one more
                # try, then a failure row; the others were only torn down with the pool (SIGTERM from
                # the executor) and fly again
                wait(list(inflight))
                ex.shutdown(wait=True, cancel_futures=True)  # workers joined: their exit codes are known
                for fut, j in list(inflight.items()):
                    del inflight[fut]
                    row = load_result(j)
                    if row is not None:
                        record(row)
                        continue
                    code = _worker_exit_code(j, procs)
                    if code is None or code == -signal.SIGTERM:
                        bystander[j["id"]] = bystander.get(j["id"], 0) + 1
                        if bystander[j["id"]] <= MAX_BYSTANDER_REQUEUES:
                            pending.appendleft(j)
                            continue
                        error = "worker pool broke repeatedly while this job ran (BrokenProcessPool)"
                    elif code < 0:
                        error = f"worker process died (killed by {_signal_name(-code)}) while this job ran"
                    elif attempts.get(j["id"], 0) < 1:
                        attempts[j["id"]] = attempts.get(j["id"], 0) + 1
                        pending.appendleft(j)
                        continue
                    else:
                        error = f"worker process died (exit code {code}) while this job ran (BrokenProcessPool)"
                    row = failure_row(j, error)
                    write_result(row)
                    record(row)
                _signal_groups(pids, signal.SIGINT)  # shims of killed workers
                pids.clear()
                procs.clear()
                ex = new_pool()
    except KeyboardInterrupt:
        interrupted = True
        say(f"[sweep] interrupted: stopping {len(inflight)} running job(s)")
        stop.set()  # the workers cancel their runs (each sim stops its shim and writes its report)
        not_done: set[Future] = set(inflight)
        try:
            done, not_done = wait(list(inflight), timeout=STOP_GRACE_S)
            for fut in done:
                with contextlib.suppress(BaseException):
                    row = fut.result()
                    if row.get("ok") and not row.get("interrupted"):
                        record(row)  # finished just before the stop
                    else:  # failed or stopped by the interrupt (its shim may have had the Ctrl-C): fly it again
                        with contextlib.suppress(OSError):
                            (Path(row["run_dir"]) / "result.json").unlink(missing_ok=True)
        except KeyboardInterrupt:
            pass
        if ex is not None:
            pids.update(getattr(ex, "_processes", None) or {})
            ex.shutdown(wait=False, cancel_futures=True)
        if not_done:  # runs that did not stop in time: interrupt their workers and shims
            _signal_groups({p for p in pids if _alive(p)}, signal.SIGINT)
    finally:
        bar.close()
        if ex is not None and not interrupted:
            ex.shutdown(wait=True)
    wall = time.perf_counter() - t0
    summary = summarize(ls, all_jobs, rows, controllers=controllers, n_jobs=n_jobs, n_workers=n_workers,
                        wall_time_s=wall, executed=executed, interrupted=interrupted, earlier=earlier, started=started)
    write_summary(out, summary)
    for line in summary_lines(summary):
        say(line)
    say(f"[sweep] summary: {out / 'summary.json'}, {out / 'summary.md'}")
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_FAILED_JOBS if summary["failures"] else EXIT_OK


def _worker_exit_code(job: dict[str, Any], procs: dict[int, Any]) -> int | None:
    """Exit code of the worker that flew ``job`` (its pid file), None when unknown."""
    try:
        pid = int((Path(job["run_dir"]) / WORKER_PID).read_text())
    except (OSError, ValueError):
        return None
    proc = procs.get(pid)
    return proc.exitcode if proc is not None else None


def _signal_name(sig: int) -> str:
    try:
        return signal.Signals(sig).name
    except ValueError:
        return f"signal {sig}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except (ProcessLookupError, PermissionError):
        return False
    return True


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


# --------------------------------------------------------------------------- command line


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("suite", type=Path, help="suite file (missions/suites/*.yaml)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default runs/<suite name>)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: the CPU count)")
    p.add_argument("--controller", choices=("contact", "baseline", "both"), default=None,
                   help="override the suite's controller")
    p.add_argument("--seeds", nargs="+", default=None, metavar="SEED",
                   help="override every scenario's seeds: 1 2 3, 1,2,3 or 1-20")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="per-run wall-clock limit in s (default: the suite's, else 120 + 2 x the time limit)")
    p.add_argument("--rerun-failed", action="store_true", help="fly crashed jobs again instead of keeping their row")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (one line per finished run)")


def main_sweep(args: argparse.Namespace) -> int:
    """``companion sweep`` dispatch (ConfigError propagates to the CLI: exit 2)."""
    if args.jobs is not None and args.jobs < 1:
        raise ConfigError(f"--jobs: must be at least 1, got {args.jobs}")
    if args.timeout is not None and not args.timeout > 0:
        raise ConfigError(f"--timeout: must be positive, got {args.timeout}")
    try:
        seeds = parse_seeds(args.seeds) if args.seeds else None
    except argparse.ArgumentTypeError as e:
        raise ConfigError(f"--seeds: {e}") from None
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(f"--out {args.out}: cannot create the output directory: {e.strerror or e}") from None
    try:
        return run_sweep(args.suite, args.out, jobs=args.jobs, controller=args.controller, seeds=seeds,
                         timeout_s=args.timeout, rerun_failed=args.rerun_failed,
                         progress=False if args.no_progress else None)
    except KeyboardInterrupt:  # before the pool started (the pool's own Ctrl-C handling returns 130)
        print("companion: sweep interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
