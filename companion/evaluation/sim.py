"""``companion sim SCENARIO``: fly a scenario against the pybullet shim and write a report.

Starts ``sitl_shim`` as a child process (lockstep by default), runs the same companion app
that flies a real vehicle against it over UDP, keeps a .tlog of the MAVLink traffic, and
writes ``report.json`` computed from the shim's ground truth. This is simulation harness:
the flight code (app, core) never imports it.

Run directory: scenario.yaml and vehicle.yaml (copies), groundtruth.{json,f64},
shim_events.jsonl, shim.log, events.jsonl, ticks.csv, mavlink.tlog, report.json, and map.json
(the online wall map, from the companion's ``wall_map`` events) when the run mapped a wall.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import os
import shutil
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from companion.config import CompanionConfig, Scenario, Vehicle, scenario_vehicle_path

SHIM_EXIT_TIMEOUT_S = 15.0
# in lockstep the FC clock stops when the machine is busy: only a shim silent this long (wall) is dead
LOCKSTEP_SILENCE_S = 2.0


@dataclass(frozen=True)
class SimOptions:
    scenario_path: Path
    out_dir: Path
    controller: str = "contact"
    seed: int | None = None
    realtime: bool = False
    gui: bool = False
    quiet: bool = False
    until: str = "complete"  # "complete": stop at mission completion; "landed": fly the mission's end (land) too
    signing_key: Path | None = None  # MAVLink 2 signing key file, for both sides
    # lockstep waits: False blocks in the kernel on both sides, True spins (sched_yield), None spins
    # only with two idle cores to spare (tests/bench_lockstep.py: spinning is ~1.7x faster on an
    # idle machine, blocking ~1.2-1.5x faster and steadier with two CPU hogs on two cores)
    busy_poll: bool | None = None
    shim_spin_wait_us: float | None = None  # the shim's poll before it blocks (None: 1000 with busy_poll, else 0)


def _say(opts: SimOptions, text: str) -> None:
    if not opts.quiet:
        print(text, flush=True)


def _busy_poll(opts: SimOptions) -> bool:
    if opts.busy_poll is not None:
        return opts.busy_poll
    try:
        load = os.getloadavg()[0]
    except (OSError, AttributeError):
        return False
    return load + 2.0 <= (os.cpu_count() or 1)  # two spinning processes need two idle cores


async def _start_shim(opts: SimOptions, port: int, log_path: Path, cfg: CompanionConfig) -> asyncio.subprocess.Process:
    # the shim takes commands from this companion's (system, component) only; the companion shares the
    # FC's system id (the shim's is 1) unless its settings fix one
    cmd = [sys.executable, "-m", "sitl_shim", str(opts.scenario_path), "--target", f"127.0.0.1:{port}",
           "--bind", "127.0.0.1:0", "--out", str(opts.out_dir), "--parent-pid", str(os.getpid()),
           "--allow-sender", f"{cfg.system_id or 1}:{cfg.component_id}"]
    if opts.signing_key is not None:
        cmd += ["--signing-key", str(opts.signing_key)]
    if opts.realtime:
        cmd.append("--realtime")
    if opts.gui:
        cmd.append("--gui")
    if opts.seed is not None:
        cmd += ["--seed", str(opts.seed)]
    spin_us = opts.shim_spin_wait_us if opts.shim_spin_wait_us is not None else (1000 if _busy_poll(opts) else 0)
    if spin_us and not opts.realtime:
        cmd += ["--spin-wait-us", str(spin_us)]
    log = open(log_path, "wb")
    try:
        proc = await asyncio.create_subprocess_exec(*cmd, stdout=log, stderr=asyncio.subprocess.STDOUT)
    finally:
        log.close()
    return proc


async def _stop_shim(proc: asyncio.subprocess.Process) -> int:
    if proc.returncode is None:
        try:
            proc.send_signal(2)  # SIGINT: the shim flushes its ground truth and exits
        except ProcessLookupError:
            pass
        try:
            await asyncio.wait_for(proc.wait(), SHIM_EXIT_TIMEOUT_S)
        except asyncio.TimeoutError:
            proc.kill()
            await proc.wait()
    return proc.returncode if proc.returncode is not None else -1


async def run_sim(opts: SimOptions, scenario: Scenario, vehicle: Vehicle, cfg: CompanionConfig) -> dict[str, Any]:
    opts = dataclasses.replace(opts, busy_poll=_busy_poll(opts))  # decided once per run
    out = opts.out_dir
    _prepare_run_dir(opts, scenario, out)
    seed = scenario.sim.seed if opts.seed is None else opts.seed
    from companion.io.codec import load_signing_key

    signing_key = load_signing_key(opts.signing_key) if opts.signing_key is not None else None  # SigningKeyError
    _say(opts, f"[sim] {scenario.name}: seed {seed}, {'realtime' if opts.realtime else 'lockstep'}, "
               f"controller {opts.controller}, time limit {scenario.sim.time_limit_s:.0f} s -> {out}")

    # Bind the companion's socket first so nothing the shim sends is lost, start the shim, and
    # load the companion's own modules while the shim starts up.
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    wall0 = time.perf_counter()
    result, error, interrupted = await _fly(opts, scenario, vehicle, cfg, sock, signing_key)
    wall = time.perf_counter() - wall0
    report = _write_report(opts, scenario, vehicle, seed, wall, result, error)
    if interrupted:
        raise asyncio.CancelledError
    return report


def _prepare_run_dir(opts: SimOptions, scenario: Scenario, out: Path) -> None:
    """The run directory with the scenario's and vehicle's copies, without an earlier run's outputs."""
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(opts.scenario_path, out / "scenario.yaml")
    shutil.copyfile(scenario_vehicle_path(opts.scenario_path, scenario), out / "vehicle.yaml")
    for stale in ("report.json", "groundtruth.f64", "groundtruth.json"):
        (out / stale).unlink(missing_ok=True)


async def _fly(opts: SimOptions, scenario: Scenario, vehicle: Vehicle, cfg: CompanionConfig, sock: socket.socket,
               signing_key: bytes | None) -> tuple[Any, str | None, bool]:
    """Start the shim, run the companion on ``sock`` until either ends, stop both: (the companion's
    result or None, an error or None, interrupted)."""
    out = opts.out_dir
    proc: asyncio.subprocess.Process | None = None
    result = None
    error: str | None = None
    comp: asyncio.Future | None = None
    interrupted = False
    try:
        proc = await _start_shim(opts, sock.getsockname()[1], out / "shim.log", cfg)
        from companion.app import run_companion

        comp = asyncio.ensure_future(run_companion(
            vehicle, scenario.mission, cfg, bind=sock, out_dir=out, tlog=True,
            stop_when="mission_complete" if opts.until == "complete" else None, time_limit_s=scenario.sim.time_limit_s, busy_poll=_busy_poll(opts) and not opts.realtime,
            contact_handling=opts.controller == "contact",
            silence_timeout_s=None if opts.realtime else LOCKSTEP_SILENCE_S, signing_key=signing_key))
        shim_wait = asyncio.ensure_future(proc.wait())
        done, _ = await asyncio.wait({comp, shim_wait}, return_when=asyncio.FIRST_COMPLETED)
        if comp in done:
            result = comp.result()
        else:
            error = f"shim exited early with code {proc.returncode}; see {out / 'shim.log'}"
            comp.cancel()
            try:
                result = await comp
            except asyncio.CancelledError:
                result = None
        shim_wait.cancel()
    except asyncio.CancelledError:  # Ctrl-C: stop everything, still write the report, then propagate
        interrupted = True
        error = "interrupted"
    finally:
        await _stop_all(comp, sock, proc)
    return result, error, interrupted


async def _stop_all(comp: asyncio.Future | None, sock: socket.socket, proc: asyncio.subprocess.Process | None) -> None:
    """Cancel the companion if it still runs (it closes its socket; without it, close it here), stop the shim."""
    if comp is not None and not comp.done():
        comp.cancel()
        try:
            await comp
        except (asyncio.CancelledError, Exception):
            pass
    if comp is None:
        sock.close()
    if proc is not None:
        await _stop_shim(proc)


def _write_report(opts: SimOptions, scenario: Scenario, vehicle: Vehicle, seed: int, wall: float, result: Any,
                  error: str | None) -> dict[str, Any]:
    """map.json and report.json (from the ground truth) of the run just flown; the report."""
    from companion.evaluation.report import build_report

    out = opts.out_dir
    companion = {"mission_completed": getattr(result, "mission_completed", False),
                 "reason": error or getattr(result, "reason", "unknown"),
                 "final_phase": getattr(result, "final_phase", None),
                 "tick_us": getattr(result, "tick_us", None),
                 "fc_time_s": getattr(result, "fc_time_s", None)}
    link_stats = getattr(result, "link_stats", None)
    write_map(out)
    report = build_report(out, scenario, vehicle, controller=opts.controller, seed=seed, wall_time_s=wall,
                          companion=companion)
    report["link_stats"] = link_stats  # what the companion's link dropped (README "Trust on the link")
    tmp = out / "report.json.tmp"
    tmp.write_text(json.dumps(report, indent=2))
    tmp.replace(out / "report.json")
    return report


def write_map(out: Path) -> Path | None:
    """map.json from the companion's ``wall_map`` events (the core has no I/O): every logged wall
    estimate in order, the last one also as ``wall``. Nothing is written without such an event."""
    from companion.evaluation.report import read_events

    maps = [{"t_s": ev["t_fc_s"], **{k: v for k, v in ev.items() if k not in ("t_fc_s", "kind", "text")}}
            for ev in read_events(out / "events.jsonl") if ev.get("kind") == "wall_map"]
    if not maps:
        return None
    path = out / "map.json"
    path.write_text(json.dumps({"frame": "NED", "walls": maps, "wall": maps[-1]}, indent=2))
    return path


def summary_lines(report: dict[str, Any]) -> list[str]:
    tick = report["companion_tick_us"]
    lines = [
        f"[sim] {report['scenario']}: success={report['success']} mission_completed={report['mission_completed']}"
        f" ({report['companion_end_reason']})",
        f"[sim] sim {report['sim_time_s']:.1f} s in {report['wall_time_s']:.1f} s wall: "
        f"{report['realtime_factor']}x real time",
        f"[sim] final position error {report['final_position_error_m']} m, max tracking error "
        f"{report['max_tracking_error_m']} m (rms {report['rms_tracking_error_m']}), hover error "
        f"{report['hover_position_error_m']} m, max tilt {report['max_tilt_deg']} deg",
        f"[sim] companion tick median {tick['median']} us, p99 {tick['p99']} us, max {tick['max']} us",
        "[sim] contacts: " + (", ".join(f"{c['obstacle']} {c['t_start_s']:.2f}-{c['t_end_s']:.2f} s "
                                          f"peak {c['peak_force_n']:.0f} N" for c in report["contacts"]) or "none"),
    ]
    return lines
