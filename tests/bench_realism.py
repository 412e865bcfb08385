"""Benchmark: how the contact figures depend on the contact model and the accelerometer's range.

Flies the 27 contact scenarios of ``missions/contact/`` (not the free flights) x 3 seeds with the
contact controller in four variants: Bullet's rigid contact and an unclipped accelerometer (the
headline setting), a +-16 g accelerometer (ICM-42688-P at PX4's setting), a compliant cage
(Bullet's soft contact), and both. The variant files are written under ``--out`` (copies of the
scenarios with ``sim.sensors.imu.accel_range_m_s2`` and/or a vehicle file whose cage has
``contact_stiffness_n_m`` / ``contact_damping_n_s_m``); every run is a ``companion sweep`` run
directory. Prints and writes ``summary.json``: detection latency, contact normal error (mu 0.4
walls and pole / other surfaces), the 1.5 m/s perpendicular impact's peak tilt and recovery,
the angle between the true impulse and the true normal (report ``true_impulse_normal_angle_xy_deg``:
the error of a normal that is exactly the force's direction) and the companion's error minus it,
the clipping count per run (from the shim's ``shim_exit`` event), and how many impacts the
companion flagged as clipped (report ``accel_clipped``, from the FC's VIBRATION) with the normal
error of flagged and unflagged impacts. Ground truth only.

    python tests/bench_realism.py [--out runs/realism] [--jobs N] [--seeds 1 2 3]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
RANGE_16G_M_S2 = 156.9
SOFT_CAGE = {"contact_stiffness_n_m": 740000.0, "contact_damping_n_s_m": 1500.0}
VARIANTS = {"rigid": (False, False), "clip16g": (True, False), "soft": (False, True), "soft_clip16g": (True, True)}
OTHER_SURFACES = ("slick", "grippy", "bouncy")


def _scenarios() -> list[Path]:
    return sorted(p for p in (ROOT / "missions" / "contact").glob("*.yaml") if "freeflight" not in p.name)


def write_variant(out: Path, name: str, clip: bool, soft: bool, seeds: list[int]) -> Path:
    d = out / name
    d.mkdir(parents=True, exist_ok=True)
    vehicle = ROOT / "config" / "x8_coaxial.yaml"
    if soft:
        veh = yaml.safe_load(vehicle.read_text())
        veh["cage"] = {**veh["cage"], **SOFT_CAGE}
        vehicle = d / "x8_coaxial_soft.yaml"
        vehicle.write_text(yaml.safe_dump(veh, sort_keys=False))
    rows = []
    for src in _scenarios():
        sc = yaml.safe_load(src.read_text())
        sc["vehicle"] = str(vehicle.resolve())
        if clip:
            sc.setdefault("sim", {}).setdefault("sensors", {}).setdefault("imu", {})["accel_range_m_s2"] = RANGE_16G_M_S2
        (d / src.name).write_text(yaml.safe_dump(sc, sort_keys=False))
        rows.append(f"  - {{path: {src.name}}}\n")
    suite = d / "suite.yaml"
    suite.write_text(f"name: realism_{name}\ndescription: \"contact scenarios, {name}\"\n"
                     f"seeds: {seeds}\ncontroller: contact\nscenarios:\n" + "".join(rows))
    return suite


def _stats(xs) -> dict:
    a = np.array([x for x in xs if x is not None], dtype=float)
    if not len(a):
        return {"n": 0, "median": None, "p95": None, "max": None}
    return {"n": int(len(a)), "median": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2),
            "max": round(float(a.max()), 2)}


def summarize(run_root: Path) -> dict:
    lat, n_mu4, n_other, tilt, rec, clipped = [], [], [], [], [], []
    n_flag, n_unflag = [], []
    floor_mu4, floor_other, excess = [], [], []
    undetected = 0
    for rep in sorted(run_root.glob("runs/*/report.json")):
        r = json.loads(rep.read_text())
        name = rep.parent.name
        lat.append(r.get("detection_latency_ms"))
        undetected += r.get("detection_latency_ms") is None
        other = any(s in name for s in OTHER_SURFACES)
        (n_other if other else n_mu4).append(r.get("contact_normal_error_deg"))
        fl = r.get("true_impulse_normal_angle_xy_deg")  # a force-direction normal's error (physics)
        (floor_other if other else floor_mu4).append(fl)
        if fl is not None and r.get("contact_normal_error_deg") is not None:
            excess.append(r["contact_normal_error_deg"] - fl)
        (n_flag if r.get("accel_clipped") else n_unflag).append(r.get("contact_normal_error_deg"))
        if name.startswith("thesis_perpendicular__"):
            tilt.append(r.get("peak_tilt_deg_after_contact"))
            rec.append(r.get("recovery_time_s"))
        ev = rep.parent / "shim_events.jsonl"
        for line in ev.read_text().splitlines() if ev.exists() else []:
            e = json.loads(line)
            if e.get("event") == "shim_exit":
                clipped.append(sum(e.get("accel_clipping") or [0]))
    return {"runs": len(lat), "undetected": undetected, "detection_latency_ms": _stats(lat),
            "contact_normal_error_deg_mu04": _stats(n_mu4), "contact_normal_error_deg_other": _stats(n_other),
            "true_impulse_normal_angle_xy_deg_mu04": _stats(floor_mu4),
            "true_impulse_normal_angle_xy_deg_other": _stats(floor_other),
            "normal_error_minus_impulse_angle_deg": _stats(excess),
            "perpendicular_peak_tilt_deg": _stats(tilt), "perpendicular_recovery_s": _stats(rec),
            "accel_clipping_per_run": _stats(clipped),
            "flagged_accel_clipped": len(n_flag), "contact_normal_error_deg_flagged": _stats(n_flag),
            "contact_normal_error_deg_unflagged": _stats(n_unflag)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "runs" / "realism")
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--variants", nargs="+", choices=sorted(VARIANTS), default=list(VARIANTS))
    args = ap.parse_args(argv)
    result = {}
    for name in args.variants:
        clip, soft = VARIANTS[name]
        suite = write_variant(args.out / "scenarios", name, clip, soft, args.seeds)
        cmd = [sys.executable, "-m", "companion.cli", "sweep", str(suite), "--out", str(args.out / name)]
        if args.jobs:
            cmd += ["--jobs", str(args.jobs)]
        rc = subprocess.call(cmd, cwd=ROOT)
        if rc != 0:
            print(f"[bench_realism] sweep of {name} exited {rc}", file=sys.stderr)
            return rc
        result[name] = summarize(args.out / name)
        print(f"[bench_realism] {name}: {json.dumps(result[name])}")
    (args.out / "summary.json").write_text(json.dumps(result, indent=1))
    print(f"[bench_realism] {args.out / 'summary.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
