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
        success: report                # report | safe | recovered | detected (see below)
        companion_config: ../../config/streams/px4_default_rates.yaml   # optional: this scenario's settings

``success`` says what a successful run is: ``report`` is report.json's ``success`` (mission
completed, tilt <= 45 deg, no floor contact after take-off). ``safe`` is for scenarios that cannot
be completed by design (a wall too long to pass in the time limit; tests/bench_mission.py's rule
for the ``longwall_*`` cases): the run did not crash, tilt stayed below 45 deg, no floor contact
after take-off, airborne at the end. ``recovered`` is for the impact scenarios (contact policy
``hold``, the waypoint lies beyond the obstacle): safe, and the vehicle recovered after the first
contact (report.json's ``recovery_time_s``: tilt < 5 deg and |omega| < 10 deg/s held for 0.5 s).
``detected`` is for the light-touch scenarios (missions/light: scripted pushes, no obstacle in reach): safe, a
contact detected, no true contact missed and no false positive.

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
import contextlib
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable


from companion.config import ConfigError
from companion.evaluation.sweep_suite import (  # noqa: F401 (re-exported: the sweep's public names)
    CONTROLLERS,
    EXIT_CONFIG,
    EXIT_FAILED_JOBS,
    EXIT_INTERRUPTED,
    EXIT_OK,
    HARD_TIMEOUT_GRACE_S,
    MAX_BYSTANDER_REQUEUES,
    STOP_GRACE_S,
    WORKER_PID,
    LoadedSuite,
    Suite,
    code_sha256,
    load_suite,
    make_jobs,
    parse_seeds,
)
from companion.evaluation.sweep_summary import (  # noqa: F401
    _f,
    _status,
    aggregate,
    pct,
    stats,
    summarize,
    summary_lines,
    summary_markdown,
    write_summary,
)
from companion.evaluation.sweep_pool import _Pool
from companion.evaluation.sweep_worker import (  # noqa: F401
    JobStopped,
    Runner,
    _worker_init,
    failure_row,
    fly,
    judge_success,
    load_result,
    run_in_worker,
    write_result,
)


def run_sweep(suite_path: str | Path, out: Path | None = None, *, jobs: int | None = None,
              controller: str | None = None, seeds: list[int] | None = None, timeout_s: float | None = None,
              rerun_failed: bool = False, progress: bool | None = None, runner: Runner | None = None,
              log: Callable[[str], None] | None = None, hard_grace_s: float = HARD_TIMEOUT_GRACE_S) -> int:
    """Run a suite; returns the exit code (0 every job ran, 1 some crashed, 130 interrupted).
    Raises ConfigError for a bad suite. ``runner`` (a picklable module-level function, default
    :func:`fly`) flies one job; ``progress`` None shows the bar on a terminal only."""
    sw = _Sweep.start(suite_path, out, jobs=jobs, controller=controller, seeds=seeds, timeout_s=timeout_s,
                      rerun_failed=rerun_failed, progress=progress, log=log, hard_grace_s=hard_grace_s)
    pool = _Pool(sw, runner)
    interrupted = False
    try:
        pool.run()
    except KeyboardInterrupt:
        interrupted = True
        pool.interrupt()
    finally:
        sw.bar.close()
        if pool.ex is not None and not interrupted:
            pool.ex.shutdown(wait=True)
    summary = sw.summary(interrupted)
    write_summary(sw.out, summary)
    for line in summary_lines(summary):
        sw.say(line)
    sw.say(f"[sweep] summary: {sw.out / 'summary.json'}, {sw.out / 'summary.md'}")
    if interrupted:
        return EXIT_INTERRUPTED
    return EXIT_FAILED_JOBS if summary["failures"] else EXIT_OK


@dataclass
class _Sweep:
    """One invocation's jobs and progress: the rows known so far (reused and flown), the bar and the log."""

    ls: LoadedSuite
    out: Path
    controllers: list[str]
    all_jobs: list[dict[str, Any]]
    rows: dict[str, dict[str, Any]]
    todo: list[dict[str, Any]]
    earlier: list[dict[str, Any]]
    started: str
    n_jobs: int
    n_workers: int
    bar: Any = None
    say: Callable[[str], None] = print
    t0: float = 0.0
    executed: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def start(cls, suite_path: str | Path, out: Path | None, *, jobs: int | None, controller: str | None,
              seeds: list[int] | None, timeout_s: float | None, rerun_failed: bool, progress: bool | None,
              log: Callable[[str], None] | None, hard_grace_s: float) -> _Sweep:
        """Load the suite, prepare ``out``, split the jobs into reused rows and jobs to fly, open the bar."""
        ls = load_suite(suite_path)
        ctl = controller or ls.suite.controller
        controllers = list(CONTROLLERS) if ctl == "both" else [ctl]
        out = Path(out) if out is not None else Path("runs") / ls.suite.name
        out.mkdir(parents=True, exist_ok=True)
        with contextlib.suppress(shutil.SameFileError):
            shutil.copyfile(ls.file, out / "suite.yaml")
        all_jobs = make_jobs(ls, out, controllers=controllers, seeds=seeds, timeout_s=timeout_s,
                             hard_grace_s=hard_grace_s)
        rows: dict[str, dict[str, Any]] = {}
        todo = []
        for j in all_jobs:
            row = load_result(j, rerun_failed)
            if row is None:
                todo.append(j)
            else:
                rows[j["id"]] = row
        earlier = _earlier_invocations(out, ls.suite.name)
        started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        n_jobs = max(1, jobs or os.cpu_count() or 1)
        n_workers = max(1, min(n_jobs, len(todo)))
        sw = cls(ls, out, controllers, all_jobs, rows, todo, earlier, started, n_jobs, n_workers)
        sw._open_bar(progress, log)
        return sw

    def _open_bar(self, progress: bool | None, log: Callable[[str], None] | None) -> None:
        """The progress bar and the log function, then the header line; starts the wall clock."""
        from tqdm import tqdm

        bar = tqdm(total=len(self.todo), unit="run", desc=f"sweep {self.ls.suite.name}", dynamic_ncols=True,
                   smoothing=0.1, disable=(None if progress is None else not progress), file=sys.stderr)
        self.bar = bar
        self.say = log or (lambda text: bar.write(text, file=sys.stderr) if not bar.disable else print(text, flush=True))
        self.say(f"[sweep] {self.ls.suite.name}: {len(self.all_jobs)} jobs ({len(self.ls.scenarios)} scenarios x seeds x "
                 f"{'/'.join(self.controllers)}), {len(self.rows)} already done, {len(self.todo)} to fly on "
                 f"{self.n_workers} worker(s) -> {self.out}")
        self.t0 = time.perf_counter()

    def summary(self, interrupted: bool) -> dict[str, Any]:
        """The summary of every row known now."""
        return summarize(self.ls, self.all_jobs, self.rows, controllers=self.controllers, n_jobs=self.n_jobs,
                         n_workers=self.n_workers, wall_time_s=time.perf_counter() - self.t0, executed=self.executed,
                         interrupted=interrupted, earlier=self.earlier, started=self.started)

    def record(self, row: dict[str, Any]) -> None:
        """A finished job: its row, the bar, one log line and the summary files rewritten."""
        self.rows[row["id"]] = row
        self.executed.append(row)
        self.bar.update(1)
        n_succ = sum(1 for r in self.executed if r.get("success"))
        n_crash = sum(1 for r in self.executed if not r.get("ok"))
        self.bar.set_postfix_str(f"success {n_succ}/{len(self.executed)}, crashed {n_crash}", refresh=False)
        self.say(f"[sweep] {len(self.executed):4d}/{len(self.todo)} {row['id']:<44} {_status(row)} "
                 f"({_f(row.get('job_wall_s'), 1)} s)")
        write_summary(self.out, self.summary(False))


def _earlier_invocations(out: Path, suite_name: str) -> list[dict[str, Any]]:
    """The earlier invocations (that flew something) of the same suite, from ``out``'s summary.json."""
    earlier: list[dict[str, Any]] = []
    with contextlib.suppress(OSError, ValueError, TypeError, AttributeError):
        old_summary = json.loads((out / "summary.json").read_text())
        if old_summary.get("suite") == suite_name:
            earlier = [x for x in old_summary.get("invocations") or [] if isinstance(x, dict) and x.get("runs_executed")]
    return earlier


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
