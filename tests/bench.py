"""Benchmarks (not tests): full-loop speed, companion tick cost, sweep throughput, hover and
tracking error.

    python tests/bench.py [--out runs/bench] [--repeats 3] [--sweep-suite S] [--jobs N]   (or: make bench)

Writes OUT/bench.json and prints a summary. Every accuracy figure comes from the shim's
ground truth (report.json); the tick cost is measured twice: inside the running app
(report.json, core.step + encoding) and by replaying the demo run's recorded telemetry
(mavlink.tlog) through the pure core without sockets, for the free-flight demo and for the
thesis full mission (impact, retreat, approach, slide, resume: the contact pipeline's whole path).
The per-sample pieces (estimator, detector, wind disturbance, velocity channel) are timed alone on
synthetic inputs (``hot_path``). Sweep throughput: ``companion sweep`` of ``--sweep-suite`` (default the thesis suite, contact
controller) from scratch on ``--jobs`` workers (default the CPU count). The machine is in the output.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from companion.io import codec as C  # noqa: E402
from companion import types as T  # noqa: E402
from companion.config import CompanionConfig, load_scenario  # noqa: E402
from companion.core import CompanionCore  # noqa: E402
from companion.evaluation.sim import SimOptions, run_sim  # noqa: E402
from companion.telemetry import TelemetryStore  # noqa: E402


def machine() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform()}


def fly(scenario: str, out: Path, seed: int | None = None) -> dict:
    path = ROOT / "missions" / scenario
    sc, veh = load_scenario(path)
    return asyncio.run(run_sim(SimOptions(path, out, seed=seed, quiet=True), sc, veh, CompanionConfig()))


def shim_exit(run_dir: Path) -> dict:
    for line in (run_dir / "shim_events.jsonl").read_text().splitlines()[::-1]:
        ev = json.loads(line)
        if ev["event"] == "shim_exit":
            return ev
    return {}


def read_tlog(path: Path) -> list[bytes]:
    data = path.read_bytes()
    out, i = [], 0
    while i + 8 < len(data):
        i += 8  # timestamp
        frames = C.split_packets(data[i:i + 300])
        if not frames:
            break
        out.append(frames[0])
        i += len(frames[0])
    return out


def replay_core(run_dir: Path, scenario: str) -> dict:
    """core.step per HIGHRES_IMU on the recorded FC telemetry, no sockets, no asyncio."""
    sc, veh = load_scenario(ROOT / "missions" / scenario)
    codec = C.Codec()
    frames = [f for f in read_tlog(run_dir / "mavlink.tlog") if len(f) > 6 and f[6] == 1]  # from compid 1
    core = CompanionCore(veh, sc.mission, CompanionConfig())
    store = TelemetryStore()
    times = []
    for f in frames:
        for m in codec.parse(f):
            store.update(m)
            if isinstance(m, T.ImuMsg):
                t0 = time.perf_counter_ns()
                out = core.step(m.t_fc_s, store)
                sp = out.setpoint
                if sp is not None:
                    codec.encode_setpoint(m, sp.q_ned_frd, sp.thrust_norm)
                times.append((time.perf_counter_ns() - t0) / 1000.0)
    times.sort()
    return {"ticks": len(times), "median_us": round(statistics.median(times), 1),
            "p99_us": round(times[int(0.99 * len(times))], 1), "max_us": round(times[-1], 1),
            "final_phase": core.phase.value}


def _median_us(fn, n: int = 5000) -> float:
    ts = []
    for i in range(n):
        t0 = time.perf_counter_ns()
        fn(i)
        ts.append(time.perf_counter_ns() - t0)
    return round(statistics.median(ts) / 1000.0, 2)


def hot_path() -> dict:
    """Per-IMU-sample cost (median, µs) of the per-sample pieces on the X8, synthetic steady inputs: the wrench
    estimator, the detector, the world-frame disturbance (remove + learn) and the velocity channel (IMU sample)."""
    from companion.config import load_vehicle
    from companion.contact.detector import ContactDetector
    from companion.contact.velocity_jump import VelocityJump
    from companion.estimation.disturbance import WindCap, WorldDisturbance
    from companion.estimation.wrench import WrenchEstimator
    from companion.maths.vehicle import hover_rotor_speed_rad_s, vehicle_scale

    veh = load_vehicle(ROOT / "config" / "x8_coaxial.yaml")
    cfg = CompanionConfig()
    est = WrenchEstimator(veh, cfg.estimator)
    w_h = hover_rotor_speed_rad_s(veh)
    rotors = tuple(w_h for _ in veh.rotors)
    q, acc, gyro, v = (1.0, 0.0, 0.0, 0.0), (0.01, -0.02, -9.81), (0.001, 0.0, -0.002), (1.0, 0.5, 0.0)
    dt = 0.004
    e_last = [est.update(0.0, acc, gyro, q, v, rotors, None)]

    def step_est(i: int) -> None:
        e_last[0] = est.update((i + 1) * dt, acc, gyro, q, v, rotors, None)

    out = {"estimator_update_us": _median_us(step_est)}
    det = ContactDetector(cfg.detector, 250.0, vehicle_scale(veh))
    e = e_last[0]
    out["detector_update_us"] = _median_us(lambda i: det.update(e))
    dist = WorldDisturbance(cfg.estimator.disturbance_tau_s, cfg.estimator.disturbance_delay_s)
    dist.start((0.0, 0.0, 0.0))
    cap = WindCap.for_vehicle(veh, cfg.estimator)

    def step_dist(i: int) -> None:  # as the pipeline: the estimate less d, and the sample learned within the cap
        e.t_s = i * dt
        dist.remove(e, q)
        dist.learn(dt, e, q, cap.at(v[0], v[1]))

    out["disturbance_us"] = _median_us(step_dist)
    vj = VelocityJump(cfg.detector.velocity_jump_m_s)
    out["velocity_jump_imu_us"] = _median_us(lambda i: vj.imu(i * dt, acc, q))
    return out


def sweep_throughput(suite: Path, out: Path, jobs: int) -> dict:
    """``companion sweep SUITE --controller contact`` from scratch (no reused runs); its throughput."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    cmd = [sys.executable, "-m", "companion.cli", "sweep", str(suite), "--controller", "contact", "--jobs", str(jobs),
           "--out", str(out), "--no-progress"]
    rc = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL).returncode
    wall = time.perf_counter() - t0
    s = json.loads((out / "summary.json").read_text())
    tp = s["throughput"]
    agg = (s.get("aggregates") or {}).get("contact") or {}
    return {"suite": str(suite.relative_to(ROOT)) if suite.is_relative_to(ROOT) else str(suite), "jobs": jobs,
            "exit_code": rc, "runs": tp.get("runs_executed"), "wall_time_s": round(wall, 1),
            "sim_seconds_per_wall_second": tp.get("sim_seconds_per_wall_second"),
            "runs_per_minute": tp.get("runs_per_minute"), "success_rate": agg.get("success_rate")}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "bench")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sweep-suite", type=Path, default=ROOT / "missions" / "suites" / "thesis.yaml")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    result: dict = {"machine": machine(), "demo": [], "hover": None}
    print(f"machine: {result['machine']}")
    for k in range(args.repeats):
        d = args.out / f"demo{k}"
        r = fly("demo.yaml", d)
        ex = shim_exit(d)
        loop_rtf = r["sim_time_s"] / ex["wall_time_s"] if ex.get("wall_time_s") else None
        row = {"sim_time_s": r["sim_time_s"], "wall_time_s": r["wall_time_s"], "realtime_factor": r["realtime_factor"],
               "loop_realtime_factor": round(loop_rtf, 2) if loop_rtf else None,
               "shim_wait_fraction": round(ex.get("lockstep_wait_s", 0) / ex["wall_time_s"], 3),
               "tick_us": r["companion_tick_us"], "max_tracking_error_m": r["max_tracking_error_m"],
               "rms_tracking_error_m": r["rms_tracking_error_m"], "final_position_error_m": r["final_position_error_m"],
               "max_tilt_deg": r["max_tilt_deg"], "success": r["success"]}
        result["demo"].append(row)
        print(f"demo run {k}: {row}")
    result["hot_path"] = hot_path()
    print(f"per-sample hot path (median us): {result['hot_path']}")
    result["core_replay"] = replay_core(args.out / "demo0", "demo.yaml")
    print(f"core.step on recorded telemetry: {result['core_replay']}")
    th = fly("thesis_full_mission.yaml", args.out / "thesis_full_mission")
    result["thesis_full_mission"] = {"realtime_factor": th["realtime_factor"], "tick_us": th["companion_tick_us"],
                                     "success": th["success"]}
    print(f"thesis full mission: {result['thesis_full_mission']}")
    result["core_replay_contact"] = replay_core(args.out / "thesis_full_mission", "thesis_full_mission.yaml")
    print(f"core.step on the thesis mission's recorded telemetry: {result['core_replay_contact']}")
    result["sweep"] = sweep_throughput(args.sweep_suite, args.out / "sweep", args.jobs)
    print(f"sweep: {result['sweep']}")
    h = fly("hover.yaml", args.out / "hover")
    result["hover"] = {"hover_position_error_m": h["hover_position_error_m"], "max_tracking_error_m": h["max_tracking_error_m"],
                       "final_position_error_m": h["final_position_error_m"], "realtime_factor": h["realtime_factor"]}
    print(f"hover: {result['hover']}")
    rtf = [r["realtime_factor"] for r in result["demo"]]
    result["summary"] = {"demo_realtime_factor_median": statistics.median(rtf),
                         "demo_loop_realtime_factor_median": statistics.median(r["loop_realtime_factor"] for r in result["demo"]),
                         "tick_median_us_median": statistics.median(r["tick_us"]["median"] for r in result["demo"]),
                         "core_replay_contact_median_us": result["core_replay_contact"]["median_us"],
                         "core_replay_contact_p99_us": result["core_replay_contact"]["p99_us"],
                         "sweep_sim_seconds_per_wall_second": result["sweep"]["sim_seconds_per_wall_second"],
                         "sweep_runs_per_minute": result["sweep"]["runs_per_minute"]}
    (args.out / "bench.json").write_text(json.dumps(result, indent=2))
    print(f"summary: {result['summary']}")
    print(f"written: {args.out / 'bench.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
