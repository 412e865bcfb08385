"""The sweep's worker pool: a spawn-context ``ProcessPoolExecutor`` whose dead workers become failure
rows (or a requeue), the pool restarted; Ctrl-C stops the workers. See :mod:`companion.evaluation.sweep`."""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
from collections import deque
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import TYPE_CHECKING, Any


from companion.evaluation.sweep_suite import MAX_BYSTANDER_REQUEUES, STOP_GRACE_S, WORKER_PID
from companion.evaluation.sweep_worker import Runner, _worker_init, failure_row, load_result, run_in_worker, write_result

if TYPE_CHECKING:
    from companion.evaluation.sweep import _Sweep


class _Pool:
    """The worker pool flying a sweep's jobs: submits, collects, survives dead workers, stops on Ctrl-C."""

    def __init__(self, sw: _Sweep, runner: Runner | None) -> None:
        self.sw, self.runner = sw, runner
        self.ctx = mp.get_context("spawn")
        self.stop = self.ctx.Event()
        self.pending = deque(sw.todo)
        self.attempts: dict[str, int] = {}
        self.bystander: dict[str, int] = {}
        self.inflight: dict[Future, dict[str, Any]] = {}
        self.pids: set[int] = set()
        self.procs: dict[int, Any] = {}  # pid -> multiprocessing Process of every worker started (exit codes)
        self.ex = self._new_pool() if sw.todo else None

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.sw.n_workers, mp_context=self.ctx, initializer=_worker_init,
                                   initargs=(self.stop,))

    def run(self) -> None:
        """Fly every pending job; a broken pool is recovered from and replaced."""
        while self.pending or self.inflight:
            broken = self._submit()
            if self.inflight and not broken:
                done, _ = wait(list(self.inflight), return_when=FIRST_COMPLETED)
            else:
                done = set()
            broken = self._collect(done) or broken
            if broken:
                self._recover()

    def _submit(self) -> bool:
        """Fill the free workers; True if the pool turned out broken."""
        broken = False
        while self.pending and len(self.inflight) < self.sw.n_workers and not broken:
            j = self.pending.popleft()
            try:
                self.inflight[self.ex.submit(run_in_worker, j, self.runner)] = j
            except BrokenProcessPool:
                self.pending.appendleft(j)
                broken = True
            self.procs.update(getattr(self.ex, "_processes", None) or {})
            self.pids.update(self.procs)
        return broken

    def _collect(self, done: set[Future]) -> bool:
        """Record the finished jobs; True if one of them found the pool broken (it stays in flight)."""
        broken = False
        for fut in done:
            j = self.inflight.pop(fut)
            try:
                row = fut.result()
            except BrokenProcessPool:
                broken = True
                self.inflight[fut] = j  # handled by _recover with the others that were running
                continue
            except BaseException as e:  # noqa: BLE001 - e.g. the job could not be sent to the worker
                row = failure_row(j, f"worker failed: {type(e).__name__}: {e}")
                write_result(row)
            if row.get("interrupted"):
                continue
            self.sw.record(row)
        return broken

    def _recover(self) -> None:
        """Every job that was running died with the pool. The one whose worker timed out left its row.
        The one whose worker was killed by a signal (kill -9, the OOM killer, a segfault) gets a failure
        row now; one whose worker exited otherwise gets one more try, then a failure row; the others were
        only torn down with the pool (SIGTERM from the executor) and fly again. Then a new pool."""
        wait(list(self.inflight))
        self.ex.shutdown(wait=True, cancel_futures=True)  # workers joined: their exit codes are known
        for fut, j in list(self.inflight.items()):
            del self.inflight[fut]
            row = load_result(j)
            if row is not None:
                self.sw.record(row)
                continue
            error = self._requeue_or_error(j)
            if error is None:
                continue
            row = failure_row(j, error)
            write_result(row)
            self.sw.record(row)
        _signal_groups(self.pids, signal.SIGINT)  # shims of killed workers
        self.pids.clear()
        self.procs.clear()
        self.ex = self._new_pool()

    def _requeue_or_error(self, j: dict[str, Any]) -> str | None:
        """A job that died with the pool: None if it is flown again (requeued), else its failure row's error."""
        code = _worker_exit_code(j, self.procs)
        if code is None or code == -signal.SIGTERM:
            self.bystander[j["id"]] = self.bystander.get(j["id"], 0) + 1
            if self.bystander[j["id"]] <= MAX_BYSTANDER_REQUEUES:
                self.pending.appendleft(j)
                return None
            return "worker pool broke repeatedly while this job ran (BrokenProcessPool)"
        if code < 0:
            return f"worker process died (killed by {_signal_name(-code)}) while this job ran"
        if self.attempts.get(j["id"], 0) < 1:
            self.attempts[j["id"]] = self.attempts.get(j["id"], 0) + 1
            self.pending.appendleft(j)
            return None
        return f"worker process died (exit code {code}) while this job ran (BrokenProcessPool)"

    def interrupt(self) -> None:
        """Ctrl-C: the workers cancel their runs; rows of runs that finished just before are kept."""
        self.sw.say(f"[sweep] interrupted: stopping {len(self.inflight)} running job(s)")
        self.stop.set()  # the workers cancel their runs (each sim stops its shim and writes its report)
        not_done: set[Future] = set(self.inflight)
        try:
            done, not_done = wait(list(self.inflight), timeout=STOP_GRACE_S)
            for fut in done:
                with contextlib.suppress(BaseException):
                    row = fut.result()
                    if row.get("ok") and not row.get("interrupted"):
                        self.sw.record(row)  # finished just before the stop
                    else:  # failed or stopped by the interrupt (its shim may have had the Ctrl-C): fly it again
                        with contextlib.suppress(OSError):
                            (Path(row["run_dir"]) / "result.json").unlink(missing_ok=True)
        except KeyboardInterrupt:
            pass
        if self.ex is not None:
            self.pids.update(getattr(self.ex, "_processes", None) or {})
            self.ex.shutdown(wait=False, cancel_futures=True)
        if not_done:  # runs that did not stop in time: interrupt their workers and shims
            _signal_groups({p for p in self.pids if _alive(p)}, signal.SIGINT)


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


def _signal_groups(pids: set[int], sig: int) -> None:
    """Signal the process groups of our workers (each worker leads its own group, with its shims)."""
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, sig)
